"""The pure reach-task core (gymnax style): ``reset(key, params)`` and ``step(state, action, params)``.

Everything here is a pure function of pytrees, so it jits once and vmaps over
environments (``in_axes=(0, 0, None)``) or over parameter sets (``in_axes=(0, 0, 0)``).
The Gymnasium and SB3 adapters (``reach.py``, ``vector.py``, ``sb3.py``) only move
arrays between host and device around these two functions.

Task: put the tool tip of ``params.robot`` on a 3-D target. The target is the tip
position of joint values drawn uniformly inside the joint limits, so it is always
reachable (for unbounded joints the ranges of ``jaxarm.joint_ranges``, which
``jaxarm.sample_configurations`` samples in too).

Observation, for ``r`` revolute and ``p`` prismatic joints (``n = r + p``), in this order:

    ======================  =========  ===============================
    slice                   size       content
    ======================  =========  ===============================
    ``sin(q_R)``            r          sines of revolute angles
    ``cos(q_R)``            r          cosines of revolute angles
    ``q_P``                 p          prismatic positions [m]
    ``qd``                  n          joint velocities [rad/s | m/s]
    ``tip``                 3          tool-tip position, base frame [m]
    ``target``              3          target position, base frame [m]
    ``tip - target``        3          [m]
    ======================  =========  ===============================

(rrpr: 3 + 3 + 1 + 4 + 3 + 3 + 3 = 20 values.)

Action ``a`` in [-1, 1]^n (clipped), two modes:

* ``"torque"``: ``tau = a * effort_limit``.
* ``"pd"``: joint targets ``q* = lo + (a + 1)/2 (hi - lo)`` inside the (sampling) limits,
  tracked by a decoupled PD law with gravity compensation from the *nominal* model
  (the controller's model, not the randomised plant):
  ``tau = diag(D(q)) (w^2 (q* - q) - 2 zeta w qd) + g(q)``, ``w = pd_frequency`` [rad/s],
  ``zeta = pd_damping``. Scaling by the joint's own inertia makes one ``w`` suit every
  joint (the simulator's joint-limit model uses the same idea). The simulator saturates
  ``tau`` at the effort limits.

Reward ``-distance_weight * ||tip - target|| - action_weight * ||a||^2``.
Success ``||tip - target|| < success_threshold`` (0.05 m, FetchReach's convention).
Termination: only when the simulator flags a diverged (non-finite) state; the state is
then the last finite one, so observations stay finite. Truncation after ``horizon`` steps.

Divergence penalty (``divergence_penalty=True``, the default of ``jaxarm/Reach-v1``): with a
negative per-step reward, an episode that ends early by divergence would pay. With the penalty
the per-step reward is floored at ``worst_reward = -distance_weight * distance_bound -
action_weight * n`` (``distance_bound = 2 reach_bound``; the floor is active only where a
prismatic joint is pushed far past its limit), and the step that diverges is rewarded
``horizon * worst_reward``. Every reward is <= 0 and >= ``worst_reward``, so a diverging episode
returns at most ``horizon * worst_reward``, no more than the worst return of any episode that
does not diverge (``horizon`` rewards, each >= ``worst_reward``), and from any state diverging
returns no more than any continuation (discounted or not: ``sum_j gamma^j r_j >= (horizon - k)
worst_reward >= horizon * worst_reward`` for ``0 <= gamma <= 1``). ``worst_reward(params)``.

Physics: ``substeps`` integrator steps of ``control_dt / substeps`` per control step
(50 Hz control, 4 sub-steps by default), with ``jaxarm.sim.step``.

Domain randomisation (per episode, in ``reset``): each link's mass and inertia tensor
are multiplied by factors drawn from ``mass_range`` / ``inertia_range`` and the
friction coefficients (viscous and Coulomb) by a factor from ``friction_range``. The
randomised ``Robot`` travels in the state, so batches of differently-parameterised
arms are one vmap; ranges of (1, 1) switch it off.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm import controllers, sim
from jaxarm.joint_ranges import joint_ranges
from jaxarm.kinematics import end_effector_position, joint_placements
from jaxarm.errors import ArgumentError, short_repr
from jaxarm.robot import Robot
from jaxarm.structure import RobotStructure

__all__ = ["EnvParams", "EnvState", "make_params", "reset", "step", "autoreset", "observation",
           "observation_size", "observation_slices", "goal_observation", "target_distance", "observation_bounds", "reach_bound",
           "sampling_limits", "worst_reward", "effort", "effort_and_damping", "pack_step", "unpack_step", "STEP_OUTPUTS", "INFO_KEYS", "ACTION_MODES", "OBS_LAYOUT"]

ACTION_MODES = ("torque", "pd")
OBS_LAYOUT = ("sin_q_revolute", "cos_q_revolute", "q_prismatic", "qd", "tip", "target", "tip_minus_target")
INFO_KEYS = ("distance", "is_success", "diverged", "action_cost")
# What ``pack_step`` appends after the observation, in order (the adapters' one device->host array).
STEP_OUTPUTS = ("reward", "terminated", "truncated") + INFO_KEYS
_BOOL_OUTPUTS = frozenset({"terminated", "truncated", "is_success", "diverged"})


@dataclasses.dataclass(frozen=True)
class EnvParams:
    """Task parameters (a pytree: array fields traced, the rest static).

    Traced:
        robot: the nominal model.
        distance_weight, action_weight: () reward weights.
        success_threshold: () [m].
        q_noise: () half-width of the uniform initial joint noise around mid-range [rad | m].
        qd_noise: () half-width of the uniform initial velocity noise [rad/s | m/s].
        mass_range, inertia_range, friction_range: (2,) [low, high] scale factors.
        pd_frequency: () PD natural frequency [rad/s]; pd_damping: () damping ratio.
        obs_low, obs_high: (observation_size,) observation bounds (``observation_bounds``).
    Static:
        horizon: steps per episode; control_dt: [s]; substeps; integrator; action_mode;
        limit_frequency: the simulator's joint-limit spring frequency [rad/s];
        dynamics: ``"fast"`` (the row form with ``structure`` folded) or ``"reference"``;
        structure: the ``jaxarm.RobotStructure`` of the nominal robot (``"fast"`` only);
        divergence_penalty: floor the per-step reward and penalise divergence (module docstring);
        distance_bound: an upper bound on the tip-target distance [m] (``2 reach_bound``);
        velocity_limits: ``jaxarm.sim.step``'s switch (None: the simulator's default for the integrator);
        pd_implicit_damping: the PD's derivative term as the simulator's implicit damping (``effort_and_damping``).
    """

    robot: Robot
    distance_weight: jax.Array
    action_weight: jax.Array
    success_threshold: jax.Array
    q_noise: jax.Array
    qd_noise: jax.Array
    mass_range: jax.Array
    inertia_range: jax.Array
    friction_range: jax.Array
    pd_frequency: jax.Array
    pd_damping: jax.Array
    obs_low: jax.Array
    obs_high: jax.Array
    horizon: int = 100
    control_dt: float = 0.02
    substeps: int = 4
    integrator: str = "semi_implicit_euler"
    action_mode: str = "torque"
    limit_frequency: float = 100.0
    dynamics: str = "fast"
    structure: RobotStructure | None = None
    divergence_penalty: bool = False
    distance_bound: float = float("inf")
    velocity_limits: bool | None = None
    pd_implicit_damping: bool = False


jax.tree_util.register_dataclass(
    EnvParams,
    data_fields=["robot", "distance_weight", "action_weight", "success_threshold", "q_noise", "qd_noise",
                 "mass_range", "inertia_range", "friction_range", "pd_frequency", "pd_damping",
                 "obs_low", "obs_high"],
    meta_fields=["horizon", "control_dt", "substeps", "integrator", "action_mode", "limit_frequency", "dynamics",
                 "structure", "divergence_penalty", "distance_bound", "velocity_limits", "pd_implicit_damping"],
)


@dataclasses.dataclass(frozen=True)
class EnvState:
    """One episode's state (add a leading axis for a batch).

    Attributes:
        sim: the simulator state (q, qd, t, diverged).
        robot: this episode's (possibly randomised) plant.
        target: (3,) target position [m].
        steps: () int32 control steps taken this episode.
    """

    sim: sim.SimState
    robot: Robot
    target: jax.Array
    steps: jax.Array


jax.tree_util.register_dataclass(EnvState, data_fields=["sim", "robot", "target", "steps"], meta_fields=[])


def _range(name: str, value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ArgumentError(f"{name}={short_repr(value)}; expected [low, high] with 0 < low <= high") from None
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or arr[0] <= 0 or arr[1] < arr[0]:
        raise ArgumentError(f"{name}={short_repr(value)}; expected [low, high] with 0 < low <= high")
    return arr


def _positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ArgumentError(f"{name}={short_repr(value)}; expected a number") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ArgumentError(f"{name}={short_repr(value)}; expected a finite number {'>= 0' if allow_zero else '> 0'}")
    return v


def _count(name: str, value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ArgumentError(f"{name}={short_repr(value)}; expected a positive int{what}")
    return int(value)


def make_params(robot: Robot, *, distance_weight: float = 1.0, action_weight: float = 0.01,
                success_threshold: float = 0.05, horizon: int = 100, control_hz: float = 50.0,
                substeps: int = 4, integrator: str = "semi_implicit_euler", action_mode: str = "torque",
                q_noise: float = 0.1, qd_noise: float = 0.1, mass_range=(1.0, 1.0),
                inertia_range=(1.0, 1.0), friction_range=(1.0, 1.0), pd_frequency: float = 10.0,
                pd_damping: float = 1.0, limit_frequency: float = 100.0, dynamics: str | None = None,
                divergence_penalty: bool = False, velocity_limits: bool | None = None,
                pd_implicit_damping: bool = False) -> EnvParams:
    """Validated ``EnvParams`` (host-side checks; every error names the argument).

    Args:
        robot: the nominal model.
        control_hz: control rate [Hz]; ``control_dt = 1 / control_hz``.
        substeps: physics steps per control step.
        limit_frequency: joint-limit spring frequency passed to ``jaxarm.sim.step``; the
            defaults (4 sub-steps of 5 ms, 100 rad/s) keep the explicit limit spring-damper
            stable (``w h = 0.5``, ``2 zeta w h = 1``) while a static 10 N load sinks only
            ~1 mm into a limit of a joint of 1 kg effective inertia (``F / (m_j w^2)``, ``jaxarm.sim``).
        dynamics: ``"fast"`` (the scalar row form, with the nominal robot's structure folded:
            ``jaxarm.RobotStructure``; randomised masses, inertias and friction keep its zeros) or
            ``"reference"`` (``jaxarm.dynamics``: Christoffel-free energy route, ``cho_solve``). Both are
            the same Lagrangian (tests tie them). Default ``None``: ``"fast"`` for every robot (a 7-DOF
            env step compiles in ~20 s and runs ~50x the reference path's speed; docs/envs.md).
        divergence_penalty: floor the per-step reward at ``worst_reward`` and reward the step that
            diverges ``horizon * worst_reward`` (module docstring; ``jaxarm/Reach-v1``'s default).
        velocity_limits: enforce ``robot.velocity_limit`` (``jaxarm.sim.step``); None (default): the
            simulator's default, on under ``integrator="implicitfast"`` and off under the explicit ones.
        pd_implicit_damping: in the ``"pd"`` mode, the derivative gain acts as the simulator's implicit
            per-joint damping (``effort_and_damping``; ``jaxarm/Reach-v1``'s default).
        Other arguments: see ``EnvParams``.

    Raises:
        TypeError: ``robot`` is not a ``jaxarm.Robot``.
        ValueError: an argument is out of range; the message names it, echoes its value (cut with
            ``reprlib``, ``jaxarm.errors.short_repr``) and says what was expected.
    """
    if not isinstance(robot, Robot):
        raise TypeError(f"robot must be a jaxarm.Robot; got {type(robot).__name__}")
    if not _hashable_in(action_mode, ACTION_MODES):
        raise ArgumentError(f"action_mode={short_repr(action_mode)}; expected one of {list(ACTION_MODES)}")
    if not _hashable_in(integrator, sim.INTEGRATORS):
        raise ArgumentError(f"integrator={short_repr(integrator)}; expected one of {list(sim.INTEGRATORS)}")
    horizon = _count("horizon", horizon, " (steps per episode)")
    substeps = _count("substeps", substeps, " (physics steps per control step)")
    for name, value in (("divergence_penalty", divergence_penalty), ("pd_implicit_damping", pd_implicit_damping)):
        if not isinstance(value, (bool, np.bool_)):
            raise ArgumentError(f"{name}={short_repr(value)}; expected True or False")
    if velocity_limits is not None and not isinstance(velocity_limits, (bool, np.bool_)):
        raise ArgumentError(f"velocity_limits={short_repr(velocity_limits)}; expected None (the simulator's default "
                         "for the integrator), True or False")
    if action_mode == "torque" and not np.all(np.isfinite(np.asarray(robot.effort_limit))):
        raise ArgumentError(
            f"action_mode='torque' scales actions to effort limits, but robot {robot.name!r} has "
            f"effort_limit={short_repr(np.asarray(robot.effort_limit))}; give finite limits or use action_mode='pd'"
        )
    if dynamics is None:
        dynamics = "fast"
    if not _hashable_in(dynamics, sim.DYNAMICS):
        raise ArgumentError(f"dynamics={short_repr(dynamics)}; expected one of {list(sim.DYNAMICS)} or None")
    dtype = robot.mass.dtype
    f = lambda v: jnp.asarray(v, dtype=dtype)
    obs_low, obs_high = observation_bounds(robot)
    return EnvParams(
        robot=robot,
        distance_weight=f(_positive("distance_weight", distance_weight)),
        action_weight=f(_positive("action_weight", action_weight, allow_zero=True)),
        success_threshold=f(_positive("success_threshold", success_threshold)),
        q_noise=f(_positive("q_noise", q_noise, allow_zero=True)),
        qd_noise=f(_positive("qd_noise", qd_noise, allow_zero=True)),
        mass_range=f(_range("mass_range", mass_range)),
        inertia_range=f(_range("inertia_range", inertia_range)),
        friction_range=f(_range("friction_range", friction_range)),
        pd_frequency=f(_positive("pd_frequency", pd_frequency)),
        pd_damping=f(_positive("pd_damping", pd_damping, allow_zero=True)),
        obs_low=f(obs_low),
        obs_high=f(obs_high),
        horizon=int(horizon),
        control_dt=1.0 / _positive("control_hz", control_hz),
        substeps=int(substeps),
        integrator=integrator,
        action_mode=action_mode,
        limit_frequency=_positive("limit_frequency", limit_frequency),
        dynamics=dynamics,
        structure=RobotStructure.of(robot) if dynamics == "fast" else None,
        divergence_penalty=bool(divergence_penalty),
        distance_bound=2.0 * reach_bound(robot) if divergence_penalty else float("inf"),
        velocity_limits=None if velocity_limits is None else bool(velocity_limits),
        pd_implicit_damping=bool(pd_implicit_damping),
    )


def _hashable_in(value: Any, options) -> bool:
    """``value in options`` for option names; False (not TypeError) for unhashable or array values."""
    return isinstance(value, str) and value in options


def worst_reward(params: EnvParams) -> jax.Array:
    """() the lowest per-step reward of a ``divergence_penalty`` task:
    ``-distance_weight * distance_bound - action_weight * n`` (actions are clipped to [-1, 1])."""
    return -params.distance_weight * params.distance_bound - params.action_weight * params.robot.dof


def observation_size(robot: Robot) -> int:
    """Length of the flat observation for ``robot`` (see the module table)."""
    r = int(np.sum(robot.is_revolute))
    return 2 * r + (robot.dof - r) + robot.dof + 9


def observation_slices(robot: Robot) -> dict[str, slice]:
    """``{name: slice}`` of each ``OBS_LAYOUT`` entry in the flat observation (the module table)."""
    r = int(np.sum(robot.is_revolute))
    sizes = dict(sin_q_revolute=r, cos_q_revolute=r, q_prismatic=robot.dof - r, qd=robot.dof,
                 tip=3, target=3, tip_minus_target=3)
    slices, start = {}, 0
    for name in OBS_LAYOUT:
        slices[name] = slice(start, start + sizes[name])
        start += sizes[name]
    assert start == observation_size(robot)
    return slices


def goal_observation(flat, slices: dict[str, slice]) -> dict:
    """The goal env's Dict observation of flat (..., observation_size) observations (numpy copies):
    ``observation`` (the flat one), ``achieved_goal`` (the tip) and ``desired_goal`` (the target);
    ``slices``: ``observation_slices(robot)``, computed once by the caller."""
    return {"observation": flat, "achieved_goal": flat[..., slices["tip"]].copy(),
            "desired_goal": flat[..., slices["target"]].copy()}


def target_distance(flat, slices: dict[str, slice]):
    """(...) tip-target distances [m] of flat (..., observation_size) numpy observations."""
    return np.linalg.norm(flat[..., slices["tip_minus_target"]], axis=-1)


def pack_step(obs, reward, terminated, truncated, info) -> jax.Array:
    """``core.step``'s outputs as one (..., observation_size + len(STEP_OUTPUTS)) array in the
    observation's dtype: the observation, then ``STEP_OUTPUTS`` (booleans as 0/1)."""
    values = dict(reward=reward, terminated=terminated, truncated=truncated, **info)
    # cast first: bool and float do not promote under strict dtype promotion
    scalars = jnp.stack([jnp.asarray(values[k], obs.dtype) for k in STEP_OUTPUTS], axis=-1)
    return jnp.concatenate([obs, scalars], axis=-1)


def unpack_step(tail: np.ndarray) -> dict[str, np.ndarray]:
    """The host side of ``pack_step``: ``{name: (...) array}`` of the last ``len(STEP_OUTPUTS)``
    columns of ``tail`` (booleans restored)."""
    tail = np.asarray(tail)[..., -len(STEP_OUTPUTS):]
    return {k: (tail[..., i] != 0 if k in _BOOL_OUTPUTS else tail[..., i]) for i, k in enumerate(STEP_OUTPUTS)}


def sampling_limits(robot: Robot):
    """(lower, upper), each (n,) jax arrays (traceable): the joint limits with unbounded sides replaced.

    ``jaxarm.joint_ranges.joint_ranges`` (the rule ``jaxarm.sample_configurations`` samples in),
    evaluated with ``jax.numpy`` in the robot's dtype.
    """
    return joint_ranges(robot, xp=jnp)


def reach_bound(robot: Robot) -> float:
    """An upper bound on the tip's distance from the base origin [m].

    In the joint model ``A_i = pre_i M(axis_i, q_i + offset_i) post_i``
    (``jaxarm.kinematics.joint_placements``) rotations keep lengths, so each joint moves the
    next frame by at most ``|p(pre_i)|_1 + |p(post_i)|_1`` (1-norms: for DH rows that is
    ``|a_i| + |d_i|``), plus ``|offset_i + q_i|`` on a prismatic joint; the tool adds its own offset.
    """
    lo, hi = (np.asarray(x, dtype=float) for x in sampling_limits(robot))
    pre, _, offset, post = (np.asarray(x, dtype=float) for x in joint_placements(robot))
    fixed = np.abs(pre[:, :3, 3]).sum(axis=-1) + np.abs(post[:, :3, 3]).sum(axis=-1)
    stroke = np.where(robot.is_revolute, 0.0, np.abs(offset) + np.maximum(np.abs(lo), np.abs(hi)))
    tool = float(np.linalg.norm(np.asarray(robot.tool, dtype=float)[:3, 3]))
    return float(np.sum(fixed) + np.sum(stroke) + tool)


def observation_bounds(robot: Robot):
    """(low, high) numpy bounds of the observation; ``observation`` clips into them.

    sin/cos: [-1, 1]; prismatic positions: the limits widened by 10 % of the stroke (the
    simulator's limits are springs); velocities: +-10x the velocity limit (100 where it is
    unbounded); tip and target: +-``reach_bound``; tip - target: +-2 ``reach_bound``.
    """
    rev = robot.is_revolute
    r, n = int(np.sum(rev)), robot.dof
    lo, hi = (np.asarray(x, dtype=float) for x in sampling_limits(robot))
    margin = 0.1 * (hi - lo) + 1e-3
    vmax = np.asarray(robot.velocity_limit, dtype=float)
    vmax = np.where(np.isfinite(vmax), 10.0 * vmax, 100.0)
    R = reach_bound(robot) + 1e-3
    low = np.concatenate([-np.ones(2 * r), (lo - margin)[~rev], -vmax, -R * np.ones(6), -2 * R * np.ones(3)])
    high = np.concatenate([np.ones(2 * r), (hi + margin)[~rev], vmax, R * np.ones(6), 2 * R * np.ones(3)])
    assert low.shape == (observation_size(robot),) and n == robot.dof
    return low, high


def observation(params: EnvParams, sim_state: sim.SimState, target: jax.Array) -> jax.Array:
    """(observation_size,) flat observation (module table), clipped into the bounds.

    Non-finite entries become 0 (the simulator keeps the last finite state, so this is a
    second line of defence only).
    """
    robot = params.robot
    rev = np.flatnonzero(robot.is_revolute)
    pri = np.flatnonzero(~robot.is_revolute)
    q, qd = sim_state.q, sim_state.qd
    tip = end_effector_position(robot, q)
    obs = jnp.concatenate([jnp.sin(q[rev]), jnp.cos(q[rev]), q[pri], qd, tip, target, tip - target])
    obs = jnp.where(jnp.isfinite(obs), obs, 0.0)
    return jnp.clip(obs, params.obs_low, params.obs_high)


def _randomise(key: jax.Array, params: EnvParams) -> Robot:
    robot = params.robot
    n = robot.dof
    k_m, k_i, k_f = jax.random.split(key, 3)
    dtype = robot.mass.dtype
    u = lambda k, rng, shape: jax.random.uniform(k, shape, dtype=dtype, minval=rng[0], maxval=rng[1])
    s_m = u(k_m, params.mass_range, (n,))
    s_i = u(k_i, params.inertia_range, (n,))
    s_f = u(k_f, params.friction_range, ())
    return robot.replace(
        mass=robot.mass * s_m,
        inertia=robot.inertia * s_i[:, None, None],
        inertia_per_q2=robot.inertia_per_q2 * s_i[:, None, None],
        viscous=robot.viscous * s_f,
        coulomb=robot.coulomb * s_f,
    )


def reset(key: jax.Array, params: EnvParams):
    """Start an episode.

    Args:
        key: a PRNG key.
        params: the task.

    Returns:
        (obs, state): obs (observation_size,), state ``EnvState``.
    """
    robot = params.robot
    n = robot.dof
    dtype = robot.mass.dtype
    k_q, k_qd, k_t, k_r = jax.random.split(key, 4)
    lo, hi = sampling_limits(robot)
    mid = 0.5 * (lo + hi)
    q0 = mid + params.q_noise * jax.random.uniform(k_q, (n,), dtype=dtype, minval=-1.0, maxval=1.0)
    q0 = jnp.clip(q0, lo, hi)
    qd0 = params.qd_noise * jax.random.uniform(k_qd, (n,), dtype=dtype, minval=-1.0, maxval=1.0)
    q_target = jax.random.uniform(k_t, (n,), dtype=dtype, minval=lo, maxval=hi)
    target = end_effector_position(robot, q_target)
    sim_state = sim.SimState(q=q0, qd=qd0, t=jnp.zeros((), dtype), diverged=jnp.zeros((), bool))
    state = EnvState(sim=sim_state, robot=_randomise(k_r, params), target=target,
                     steps=jnp.zeros((), jnp.int32))
    return observation(params, sim_state, target), state


def effort(params: EnvParams, sim_state: sim.SimState, action: jax.Array) -> jax.Array:
    """(n,) commanded effort [N m | N] for a clipped action in [-1, 1]^n (module docstring); with
    ``pd_implicit_damping`` the PD's derivative term is not in it (``effort_and_damping``)."""
    return effort_and_damping(params, sim_state, action)[0]


def effort_and_damping(params: EnvParams, sim_state: sim.SimState, action: jax.Array):
    """(tau, damping): the commanded effort (n,) [N m | N] held over the control step, and the (n,)
    per-joint damping [N m s/rad | N s/m] the simulator applies implicitly at every sub-step, or None.

    The damping is the PD's derivative gain ``kd = D_jj(q) 2 zeta w`` in the ``"pd"`` mode with
    ``pd_implicit_damping`` (``jaxarm/Reach-v1``): ``-kd qd'`` then acts on each sub-step's new
    velocity (``jaxarm.sim.step``'s ``damping``) instead of ``-kd qd`` held for the whole control step,
    so no gain or coupling between joints can make the derivative term unstable. It is a passive
    force, like MuJoCo's joint damping, so the effort limits saturate ``tau`` but not it.
    """
    robot = params.robot
    if params.action_mode == "torque":
        return action * robot.effort_limit, None
    lo, hi = sampling_limits(robot)
    q_star = lo + 0.5 * (action + 1.0) * (hi - lo)
    q, qd = sim_state.q, sim_state.qd
    inertia = gravity = None  # "reference": the controllers compute them from jaxarm.dynamics
    if params.dynamics == "fast":  # both from one pass of the row path's kinematics (docs/envs.md, throughput)
        inertia, gravity = sim.joint_inertia_and_gravity(params.structure, robot, q)
    gains = controllers.inertia_scaled_gains(robot, q, params.pd_frequency, params.pd_damping, joint_inertia=inertia)
    if not params.pd_implicit_damping:
        return controllers.pd_gravity(robot, q, qd, controllers.reference_at(q_star), gains, gravity=gravity), None
    stiffness = controllers.Gains(kp=gains.kp, kd=jnp.zeros_like(gains.kd))
    return controllers.pd_gravity(robot, q, qd, controllers.reference_at(q_star), stiffness, gravity=gravity), gains.kd


def step(state: EnvState, action: jax.Array, params: EnvParams):
    """Advance one control step.

    Args:
        state: the episode's state.
        action: (n,) in [-1, 1] (clipped here).
        params: the task.

    Returns:
        (obs, state, reward, terminated, truncated, info) with info a dict of arrays:
        ``distance`` [m], ``is_success``, ``diverged``, ``action_cost`` (the
        ``action_weight * ||a||^2`` term, for the goal env's ``compute_reward``).
    """
    a = jnp.clip(action.astype(state.target.dtype), -1.0, 1.0)
    tau, damping = effort_and_damping(params, state.sim, a)
    extra = {}  # v1's options, passed only when set, so v0's call is the one it always was
    if params.velocity_limits is not None:
        extra["velocity_limits"] = params.velocity_limits
    if damping is not None:
        extra["damping"] = damping
    sim_next = sim.step(state.robot, state.sim, tau, params.control_dt,
                        integrator=params.integrator, substeps=params.substeps,
                        limit_frequency=params.limit_frequency, dynamics=params.dynamics,
                        structure=params.structure, **extra)
    steps = state.steps + 1
    tip = end_effector_position(params.robot, sim_next.q)
    distance = jnp.sqrt(jnp.sum((tip - state.target) ** 2))
    # A non-finite action (only possible past the adapters' checks) diverges the simulator and
    # ends the episode; keep the reward finite so learners never see NaN.
    action_cost = params.action_weight * jnp.sum(jnp.where(jnp.isfinite(a), a, 1.0) ** 2)
    reward = -params.distance_weight * distance - action_cost
    terminated = sim_next.diverged
    if params.divergence_penalty:  # static: v0's program is unchanged
        worst = worst_reward(params)
        reward = jnp.where(terminated, params.horizon * worst, jnp.maximum(reward, worst))
    truncated = (steps >= params.horizon) & ~terminated
    next_state = EnvState(sim=sim_next, robot=state.robot, target=state.target, steps=steps)
    info = {
        "distance": distance,
        "is_success": distance < params.success_threshold,
        "diverged": sim_next.diverged,
        "action_cost": action_cost,
    }
    return observation(params, sim_next, state.target), next_state, reward, terminated, truncated, info


def autoreset(keys, done, states, obs, reset):
    """Fresh episodes where ``done``: (keys, states, next_obs) of a batch after one step.

    Env ``i`` with ``done[i]`` gets ``reset(split[i, 1])``'s episode and the key ``split[i, 0]``
    (``split = jax.random.split`` of its key: the split ``ReachEnv.reset`` does); the others keep
    their key, state and observation. ``reset``: (N, 2) keys -> (obs, states) of every env.
    Resetting costs several times a step (the key splits and draws dominate) and fixed-horizon
    episodes end together, so it runs only on a step where some episode ended (``lax.cond``); the
    result is the same as resetting every env and keeping the done ones.
    """
    def pick(a, b):
        return jnp.where(done.reshape(done.shape + (1,) * (a.ndim - 1)), a, b)

    def with_reset(_):
        split = jax.vmap(jax.random.split)(keys)
        reset_obs, fresh = reset(split[:, 1])
        return (jnp.where(done[:, None], split[:, 0], keys), jax.tree_util.tree_map(pick, fresh, states),
                pick(reset_obs, obs))

    return jax.lax.cond(jnp.any(done), with_reset, lambda _: (keys, states, obs), None)
