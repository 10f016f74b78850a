"""Identify, then deploy: system identification on a plant that is not jaxarm, closing the loop to control.

The "real robot" is MuJoCo running the MJCF (``jaxarm.to_mjcf``) of a *perturbed* copy of the
nominal model: masses, centres of mass and inertias off by up to ``perturbation`` (physically
consistent by construction), armature, viscous damping and dry friction off by up to
``friction_perturbation``, simulated by MuJoCo's own integrator (``implicitfast`` at 1 kHz by
default) with its own joint damping, ``frictionloss`` (a constraint, not our ``tanh``) and
``armature``. The loop (``run_loop``, ``python -m jaxarm.sysid.deploy CONFIG``):

1. **Excitation run on the plant.** The sysid excitation (``random_fourier`` + ``fit_to_limits``
   on the nominal model) is tracked at 1 kHz by computed torque from the *nominal* model (what
   an engineer has before identification). Logged: ``t``, ``q`` with encoder noise, the applied
   (clipped) ``tau`` with torque-sensor noise, as the CSV ``jaxarm-sysid`` reads.
2. **Identification** with ``jaxarm-sysid`` (``jaxarm.sysid.cli.run``) from that log, the nominal
   model as the starting model and prior.
3. **Deployment** of three models -- nominal (wrong), identified, true (the model the plant was
   built from) -- on the MuJoCo plant: (a) computed-torque tracking of a held-out trajectory,
   (b) reach controllers on the 200 held-out targets of ``jaxarm-train``'s evaluation
   (``jaxarm.train.evaluate``: same reset keys, targets and initial states), either the
   model-based baselines of ``jaxarm.train.baselines`` (operational space, computed torque to
   DLS IK) or policies trained by ``jaxarm-train`` on each model.
4. A table (``table.md``, ``results.json``) and ``deploy.png``.

The plant functions (``perturbed_robot``, ``MujocoPlant``, ``track``, ``evaluate_reach``) are
the library part: with a real arm, ``MujocoPlant`` is what gets replaced. Config keys:
``docs/deploy.md``; configs in ``configs/deploy/``. Needs the ``sysid`` extra and ``mujoco``
(``pip install mujoco``; it is in ``jaxarm[dev]``).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import json
import sys
import time
import types
import warnings
from pathlib import Path

import numpy as np
import yaml

__all__ = ["perturbed_robot", "MujocoPlant", "TrackingResult", "track", "reach_params", "heldout_episodes",
           "evaluate_reach", "transfer_gap", "pool_transfer_gaps",
           "baseline_policy", "torque_prediction_rmse", "DeployConfigError", "validate_config", "run_loop", "main",
           "DEFAULTS"]


class DeployConfigError(ValueError):
    """A deploy-loop config is invalid (the message names the key)."""


# ---------------------------------------------------------------- the plant

def _rotation(axis_angle: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(axis_angle))
    if angle == 0.0:
        return np.eye(3)
    k = axis_angle / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def perturbed_robot(robot, fraction: float = 0.3, seed: int = 0, *, friction_fraction: float | None = None,
                    rotation: float = 0.2, name: str | None = None):
    """A physically consistent copy of ``robot`` with every inertial parameter off by up to ``fraction``.

    Per link ``i`` (``u`` uniform in [-1, 1], drawn from ``numpy.random.default_rng(seed)``):

    * mass ``m (1 + fraction u)``;
    * each COM coordinate moves by ``fraction u rho``, ``rho = max(|c|, r_g)`` with the radius of
      gyration ``r_g = sqrt(tr(I_C) / (2 m))`` (a COM at the joint axis still moves);
    * the inertia about the COM through its second moments ``S = tr(I_C)/2 1 - I_C`` (the
      covariance of the mass distribution, positive semi-definite for any body): each principal
      second moment scaled by ``1 + fraction u``, the principal axes turned by a random angle of
      at most ``rotation`` [rad], and ``I_C = tr(S) 1 - S``. Any positive second moments give an
      inertia that meets the triangle inequality (``I_x + I_y - I_z = 2 s_z``), so the result is a
      rigid body whatever the draw.
    * armature, viscous and Coulomb friction ``x (1 + friction_fraction u)`` (default ``fraction``).

    Geometry, limits, gravity and the tool are unchanged (the same arm, other mass properties).

    Args:
        robot: a rigid model (no telescoping link).
        fraction: largest relative change of the inertial parameters, in [0, 1).
        seed: the draw.
        friction_fraction: largest relative change of armature and friction (default ``fraction``).
        rotation: largest rotation of each link's principal axes of inertia [rad].
        name: the new model's name (default ``<name>_perturbed``).

    Returns:
        A ``Robot`` (same dtype as ``robot``).
    """
    import jax.numpy as jnp

    ff = fraction if friction_fraction is None else friction_fraction
    for key, value in (("fraction", fraction), ("friction_fraction", ff)):
        if not (isinstance(value, (int, float)) and 0.0 <= value < 1.0):
            raise ValueError(f"perturbed_robot: {key}={value!r}; expected a number in [0, 1)")
    if any(robot.telescoping):
        raise ValueError(f"perturbed_robot: robot {robot.name!r} has a telescoping link; a rigid-body plant "
                         "cannot express it (use e.g. 'rrpr', not 'rrpr_seed')")
    rng = np.random.default_rng(seed)
    n = robot.dof
    u = lambda *shape: rng.uniform(-1.0, 1.0, shape)
    mass, com, inertia = (np.asarray(x, dtype=np.float64) for x in (robot.mass, robot.com, robot.inertia))
    new_mass = mass * (1.0 + fraction * u(n))
    new_com, new_inertia = com.copy(), inertia.copy()
    for i in range(n):
        I = inertia[i]
        r_g = np.sqrt(max(np.trace(I), 0.0) / (2.0 * mass[i])) if mass[i] > 0 else 0.0
        new_com[i] = com[i] + fraction * u(3) * max(np.linalg.norm(com[i]), r_g)
        S = 0.5 * np.trace(I) * np.eye(3) - I
        s, V = np.linalg.eigh(0.5 * (S + S.T))
        s = np.clip(s, 0.0, None) * (1.0 + fraction * u(3))
        direction = rng.standard_normal(3)
        R = _rotation(direction / np.linalg.norm(direction) * rotation * rng.uniform(0.0, 1.0))
        S_new = R @ V @ np.diag(s) @ V.T @ R.T
        new_inertia[i] = np.trace(S_new) * np.eye(3) - S_new
    scale = lambda x: np.asarray(x, dtype=np.float64) * (1.0 + ff * u(n))
    dtype = robot.mass.dtype
    f = lambda x: jnp.asarray(x, dtype=dtype)
    return robot.replace(mass=f(new_mass), com=f(new_com), inertia=f(new_inertia),
                         armature=f(scale(robot.armature)), viscous=f(scale(robot.viscous)),
                         coulomb=f(scale(robot.coulomb)), name=name or f"{robot.name}_perturbed")


def _mujoco():
    try:
        import mujoco
    except ModuleNotFoundError:
        raise ModuleNotFoundError("jaxarm.sysid.deploy needs 'mujoco' (the plant), which is not installed. "
                                  'Install it with: pip install mujoco  (or pip install "jaxarm[dev]")') from None
    return mujoco


class MujocoPlant:
    """The stand-in for the real arm: MuJoCo running ``jaxarm.to_mjcf(robot)``.

    Joint damping, ``frictionloss`` (the Coulomb coefficient as MuJoCo's dry-friction
    constraint), ``armature``, joint-range constraints and the actuators' effort clipping
    (``ctrlrange``) are MuJoCo's; so is the integrator.

    Args:
        robot: the model the plant is built from (the "true" model).
        timestep: MuJoCo's step [s].
        integrator: one of ``jaxarm.mjcf.MJCF_INTEGRATORS``.
    """

    def __init__(self, robot, *, timestep: float = 1e-3, integrator: str = "implicitfast"):
        from jaxarm.mjcf import to_mjcf

        mujoco = _mujoco()
        self.robot = robot
        self.timestep = float(timestep)
        self.integrator = integrator
        self.xml = to_mjcf(robot, timestep=timestep, integrator=integrator, eulerdamp=True)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.effort_limit = np.asarray(robot.effort_limit, dtype=np.float64)
        self._mujoco = mujoco

    def data(self, q, qd=None):
        """A fresh ``MjData`` at joint positions ``q`` and velocities ``qd`` (default 0)."""
        d = self._mujoco.MjData(self.model)
        d.qpos[:] = np.asarray(q, dtype=np.float64)
        d.qvel[:] = 0.0 if qd is None else np.asarray(qd, dtype=np.float64)
        self._mujoco.mj_forward(self.model, d)
        return d

    def applied(self, tau) -> np.ndarray:
        """(n,) the effort the actuators apply for a command ``tau`` (clipped to the effort limits)."""
        return np.clip(np.asarray(tau, dtype=np.float64), -self.effort_limit, self.effort_limit)

    def step(self, data, tau, nstep: int = 1) -> None:
        """Hold the command ``tau`` for ``nstep`` MuJoCo steps."""
        data.ctrl[:] = np.asarray(tau, dtype=np.float64)
        self._mujoco.mj_step(self.model, data, nstep=int(nstep))


# ---------------------------------------------------------------- (a) tracking

def _structural(model):
    """``model`` under a common name: the name is static pytree metadata, so the nominal,
    identified and true models then share one compiled program per function."""
    return model.replace(name="controller_model")


@functools.lru_cache(maxsize=None)
def _programs():
    """The jitted functions of the loop, built once; each takes the model as an argument."""
    import jax
    import jax.numpy as jnp

    from jaxarm import controllers, sim
    from jaxarm.dynamics import inverse_dynamics
    from jaxarm.envs import core
    from jaxarm.kinematics import end_effector_position

    def state(q, qd):
        return sim.SimState(q=q, qd=qd, t=jnp.zeros((), q.dtype), diverged=jnp.zeros((), bool))

    def observe(params, q, qd, target):
        return core.observation(params, state(q, qd), target), end_effector_position(params.robot, q)

    def effort(params, q, qd, action):
        return core.effort(params, state(q, qd), jnp.clip(action, -1.0, 1.0))

    return types.SimpleNamespace(
        computed_torque=jax.jit(lambda robot, gains, q, qd, r, rd, rdd: controllers.computed_torque(
            robot, q, qd, controllers.Reference(q=r, qd=rd, qdd=rdd), gains)),
        tips=jax.jit(jax.vmap(end_effector_position, in_axes=(None, 0))),
        inverse_dynamics=jax.jit(jax.vmap(inverse_dynamics, in_axes=(None, 0, 0, 0))),
        reset=jax.jit(jax.vmap(core.reset, in_axes=(0, None))),
        observe=jax.jit(jax.vmap(observe, in_axes=(None, 0, 0, 0))),
        effort=jax.jit(jax.vmap(effort, in_axes=(None, 0, 0, 0))),
    )


@functools.lru_cache(maxsize=None)
def _baseline_program(controller: str):
    """The batched torque-mode action of a ``jaxarm.train.baselines`` controller, jitted once."""
    import jax
    import jax.numpy as jnp

    from jaxarm.train.baselines import ct_ik_torque, osc_torque

    torque = {"osc": osc_torque, "ct_ik": ct_ik_torque}[controller]
    return jax.jit(jax.vmap(lambda robot, q, qd, x: jnp.clip(torque(robot, q, qd, x) / robot.effort_limit, -1.0, 1.0),
                            in_axes=(None, 0, 0, 0)))


@dataclasses.dataclass(frozen=True)
class TrackingResult:
    """A closed-loop run on the plant.

    Attributes:
        t: (N,) [s]; q_des: (N, n) reference; q: (N, n) plant positions (noise-free);
        q_meas: (N, n) what the encoders read; tau: (N, n) applied efforts [N m | N];
        joint_rmse: (n,) RMS of ``q - q_des`` [rad | m]; tip_rmse: RMS tool-tip distance to the
        reference's tip [m]; tip_error: (N,) that distance [m].
    """

    t: np.ndarray
    q_des: np.ndarray
    q: np.ndarray
    q_meas: np.ndarray
    tau: np.ndarray
    joint_rmse: np.ndarray
    tip_rmse: float
    tip_error: np.ndarray


def track(plant: MujocoPlant, model, traj, *, duration: float, start: float = 0.0, frequency: float = 10.0,
          damping: float = 1.0, encoder_noise: float = 0.0, seed: int = 0) -> TrackingResult:
    """Computed-torque tracking of ``traj`` on the plant, the law using ``model``'s dynamics.

    ``tau = D(q) (qdd_d + kp e + kd de) + C qd + g + tau_f`` (``jaxarm.controllers.computed_torque``,
    ``kp = frequency^2``, ``kd = 2 damping frequency``) at every plant step, held over it. The law
    reads the encoder (``q`` plus white noise of std ``encoder_noise``) and the plant's velocity.
    The plant starts on the reference (``q_d(start)``, ``qd_d(start)``).

    Args:
        plant: the plant; model: the controller's ``Robot``; traj: a ``FourierTrajectory``.
        duration, start: [s]; frequency: error-dynamics natural frequency [rad/s].
    """
    import jax.numpy as jnp

    from jaxarm import controllers
    from jaxarm.sysid.excitation import evaluate

    dt = plant.timestep
    count = int(round(duration / dt))
    dtype = model.mass.dtype
    t = start + dt * np.arange(count)
    q_des, qd_des, qdd_des = (np.asarray(x, dtype=np.float64) for x in evaluate(traj, jnp.asarray(t, dtype)))
    robot = _structural(model)
    gains = controllers.gains(robot, float(frequency) ** 2, 2.0 * float(damping) * float(frequency))
    law = lambda q, qd, r, rd, rdd: _programs().computed_torque(robot, gains, q, qd, r, rd, rdd)
    rng = np.random.default_rng(seed)
    noise = encoder_noise * rng.standard_normal(q_des.shape)
    data = plant.data(q_des[0], qd_des[0])
    n = model.dof
    q_log, tau_log = np.empty((count, n)), np.empty((count, n))
    for k in range(count):
        q_log[k] = data.qpos
        q_meas = data.qpos + noise[k]
        tau = plant.applied(law(q_meas, data.qvel.copy(), q_des[k], qd_des[k], qdd_des[k]))
        if not np.all(np.isfinite(tau)):
            raise FloatingPointError(f"track: non-finite effort at t={t[k]:.4f} s (model {model.name!r})")
        tau_log[k] = tau
        plant.step(data, tau)
    tip_error = np.linalg.norm(np.asarray(_programs().tips(robot, q_log)) - np.asarray(_programs().tips(robot, q_des)), axis=1)
    return TrackingResult(t=t, q_des=q_des, q=q_log, q_meas=q_log + noise, tau=tau_log,
                          joint_rmse=np.sqrt(np.mean((q_log - q_des) ** 2, axis=0)),
                          tip_rmse=float(np.sqrt(np.mean(tip_error ** 2))), tip_error=tip_error)


def torque_prediction_rmse(model, log, *, window: int = 251, polyorder: int = 4, decimate: int = 10) -> np.ndarray:
    """(n,) RMSE of ``model``'s inverse dynamics against a log's efforts [N m | N].

    qd, qdd from the same zero-phase Savitzky-Golay filter ``jaxarm-sysid`` uses
    (``with_derivatives``), then every ``decimate``-th sample.
    """
    from jaxarm.sysid.data import with_derivatives

    d = with_derivatives(log, window, polyorder, filter_torque=False)
    q, qd, qdd, tau = (x[::decimate] for x in (d.q, d.qd, d.qdd, d.tau))
    pred = _programs().inverse_dynamics(_structural(model), q, qd, qdd)
    return np.sqrt(np.mean((np.asarray(pred) - tau) ** 2, axis=0))


# ---------------------------------------------------------------- (b) reach on the held-out targets

def reach_params(model, env_id: str = "jaxarm/Reach-v0", env_kwargs: dict | None = None):
    """``EnvParams`` of the reach task with ``model`` as the controller's model (as ``jaxarm-train`` builds them).

    The model is renamed (``_structural``) so that every model shares the compiled programs."""
    from jaxarm.envs.reach import ENV_KWARGS, GOAL_KWARGS, make_core_params

    kwargs = dict(env_kwargs or {})
    kwargs.pop("robot", None)
    if env_id == "jaxarm/ReachGoal-v0":
        kwargs.pop("reward_type", None)
        defaults = {k: v for k, v in GOAL_KWARGS.items() if k != "reward_type"}
    elif env_id == "jaxarm/Reach-v0":
        defaults = ENV_KWARGS
    else:
        raise ValueError(f"reach_params: env_id={env_id!r}; expected 'jaxarm/Reach-v0' or 'jaxarm/ReachGoal-v0'")
    return make_core_params(env_id, _structural(model), kwargs, defaults)


def baseline_policy(model, controller: str = "osc"):
    """``policy(obs, q, qd, target) -> (N, n)`` torque-mode actions of a model-based baseline
    (``jaxarm.train.baselines``: ``"osc"`` operational space, ``"ct_ik"`` computed torque to DLS IK)."""
    if controller not in ("osc", "ct_ik"):
        raise ValueError(f"baseline_policy: controller={controller!r}; expected 'osc' or 'ct_ik'")
    act, robot = _baseline_program(controller), _structural(model)
    return lambda obs, q, qd, target: np.asarray(act(robot, q, qd, target))


def heldout_episodes(params, n_targets: int | None = None, seed: int | None = None):
    """(q0, qd0, target) of the held-out episodes of ``jaxarm.train.evaluate``, each (N, n) / (N, 3).

    ``evaluate`` seeds env ``i`` with ``seed + i``; the batched reset (``jaxarm.envs.vector``) splits
    ``PRNGKey(seed + i)`` as ``ReachEnv.reset`` does and resets ``core.reset`` with the second half.
    Defaults: ``N_TARGETS`` (200) episodes from ``HELD_OUT_SEED``.
    """
    import jax
    import jax.numpy as jnp

    from jaxarm.train.evaluate import HELD_OUT_SEED, N_TARGETS

    n_targets = N_TARGETS if n_targets is None else int(n_targets)
    seed = HELD_OUT_SEED if seed is None else int(seed)
    keys = jnp.stack([jax.random.split(jax.random.PRNGKey(seed + i))[1] for i in range(n_targets)])
    _, states = _programs().reset(keys, params)
    return tuple(np.asarray(x, dtype=np.float64) for x in (states.sim.q, states.sim.qd, states.target))


def evaluate_reach(plant: MujocoPlant, params, policy, *, n_targets: int | None = None, seed: int | None = None,
                   goal_obs: bool = False) -> dict:
    """Success on the held-out reach targets, the episodes run on the MuJoCo plant.

    The episodes are those of ``jaxarm.train.evaluate`` (``heldout_episodes``: the same targets
    and initial states). Each control step (``params.control_dt``)
    the policy sees the env's observation of the plant's state, ``core.effort`` turns its action
    into a joint effort (in the ``pd`` mode with the PD law and gravity compensation of
    ``params.robot``, the controller's model), and the plant holds it for
    ``control_dt / plant.timestep`` MuJoCo steps. Success: tip within ``success_threshold`` of the
    target at the last step.

    Args:
        params: ``reach_params(model, ...)``.
        policy: ``policy(obs, q, qd, target) -> (N, n)`` actions in [-1, 1].
        goal_obs: give the policy ``ReachGoal-v0``'s dict observation.

    Returns:
        ``jaxarm.train.evaluate.summary`` plus ``distances`` (per target [m]; None where the
        plant diverged), ``diverged`` (count), ``seed``.
    """
    import jax.numpy as jnp

    from jaxarm.train.evaluate import HELD_OUT_SEED, N_TARGETS, summary

    n_targets = N_TARGETS if n_targets is None else int(n_targets)
    seed = HELD_OUT_SEED if seed is None else int(seed)
    nstep = int(round(params.control_dt / plant.timestep))
    if not np.isclose(nstep * plant.timestep, params.control_dt):
        raise ValueError(f"evaluate_reach: control_dt={params.control_dt} s is not a multiple of the plant's "
                         f"timestep {plant.timestep} s")
    prog = _programs()
    q0, qd0, target = heldout_episodes(params, n_targets, seed)
    obs_fn = lambda q, qd, x: prog.observe(params, q, qd, x)
    effort_fn = lambda q, qd, x, a: prog.effort(params, q, qd, a)
    datas = [plant.data(q, qd) for q, qd in zip(q0, qd0)]
    diverged = np.zeros(n_targets, bool)
    cast = lambda x: jnp.asarray(x, params.robot.mass.dtype)

    def read():
        q = np.stack([d.qpos for d in datas])
        qd = np.stack([d.qvel for d in datas])
        return q, qd

    for _ in range(params.horizon):
        q, qd = read()
        obs, tip = (np.asarray(x) for x in obs_fn(cast(q), cast(qd), cast(target)))
        pobs = obs.astype(np.float32)
        if goal_obs:
            pobs = {"observation": pobs, "achieved_goal": tip.astype(np.float32),
                    "desired_goal": target.astype(np.float32)}
        actions = np.asarray(policy(pobs, q, qd, target), dtype=np.float64)
        tau = np.asarray(effort_fn(cast(q), cast(qd), cast(target), cast(actions)), dtype=np.float64)
        for i, d in enumerate(datas):
            if diverged[i]:
                continue
            plant.step(d, plant.applied(tau[i]), nstep)
            if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
                diverged[i] = True
    q, qd = read()
    q = np.where(np.isfinite(q), q, 0.0)
    _, tip = (np.asarray(x) for x in obs_fn(cast(q), cast(qd * 0), cast(target)))
    distances = np.linalg.norm(tip - target, axis=1)
    # A diverged episode counts as a failure at 1 km (its distance is listed as None).
    out = summary(np.where(diverged, 1e3, distances), float(params.success_threshold))
    out.update(distances=[None if bad else float(x) for x, bad in zip(distances, diverged)],
               diverged=int(diverged.sum()), seed=seed)
    return out


# ---------------------------------------------------------------- the loop: config

DEFAULTS = {
    "robot": None,                 # the nominal model (bundled name or YAML path)
    "output": "runs/deploy",
    "seed": 0,
    "plant": {"perturbation": 0.3, "friction_perturbation": 0.3, "rotation": 0.2, "seed": None,
              "timestep": 1e-3, "integrator": "implicitfast"},
    "excitation": {"harmonics": 5, "period": 10.0, "margin": 0.1, "duration": 20.0, "heldout_duration": 10.0,
                   "frequency": 20.0, "encoder_noise": 1e-4, "torque_noise": 0.01},
    "sysid": {"estimator": "wls", "filter": {"window": 251, "polyorder": 4, "decimate": 10},
              "fit": {"steps": 300}},
    "tracking": {"harmonics": 5, "period": 10.0, "margin": 0.2, "duration": 10.0, "frequency": 10.0,
                 "damping": 1.0, "encoder_noise": 1e-4},
    "reach": {"enabled": True, "controllers": ["osc", "ct_ik"], "env_id": "jaxarm/Reach-v0",
              "env_kwargs": {"action_mode": "torque", "horizon": 100}, "n_targets": 200, "tight_threshold": 0.01,
              "train": None},
}
_TRAIN = {"config": None, "overrides": []}
_FREE_FORM = {("sysid",)}          # passed on to jaxarm-sysid, which validates it


def _standard_error(values: np.ndarray) -> float:
    """Standard error of the mean of ``values`` (sample std, ddof=1); NaN below two values."""
    return float(values.std(ddof=1) / np.sqrt(values.size)) if values.size > 1 else float("nan")


def transfer_gap(sim_distances, plant_distances, threshold: float) -> dict:
    """What moving one policy from jaxarm (its training model) to the plant costs, target by target.

    ``sim_distances`` and ``plant_distances``: final tip distances [m] of the same held-out episodes
    (``heldout_episodes``: the targets, q0 and qd0 of jaxarm-train's evaluation), in jaxarm and on the
    plant; ``None`` or non-finite on the plant = diverged (a failure). Paired, so each policy's own
    imprecision -- the same in both -- cancels, and what is left is the model's (and the engines')
    difference. Returns the paired change in success (plant - jaxarm) with its standard error, the
    targets lost and gained, and the median and mean paired change in distance [m] over the targets
    finite in both.
    """
    n = min(len(sim_distances), len(plant_distances))
    to_array = lambda xs: np.array([np.inf if x is None else float(x) for x in xs[:n]])
    sim_d, plant_d = to_array(sim_distances), to_array(plant_distances)
    sim_ok, plant_ok = sim_d < threshold, plant_d < threshold
    change = plant_ok.astype(float) - sim_ok.astype(float)
    finite = np.isfinite(sim_d) & np.isfinite(plant_d)
    delta = plant_d[finite] - sim_d[finite]
    return {"n_targets": int(n), "success_change": float(change.mean()),
            "success_change_se": _standard_error(change),
            "lost": int(np.sum(sim_ok & ~plant_ok)), "gained": int(np.sum(~sim_ok & plant_ok)),
            "distance_change_median_m": float(np.median(delta)) if delta.size else float("nan"),
            "distance_change_mean_m": float(np.mean(delta)) if delta.size else float("nan"),
            "distance_change_mean_se_m": _standard_error(delta)}


def _validate(section, defaults, prefix):
    if not isinstance(section, dict):
        raise DeployConfigError(f"{prefix or 'config'}={section!r}; expected a mapping")
    unknown = sorted(set(section) - set(defaults), key=str)
    if unknown:
        raise DeployConfigError(f"{prefix + ': ' if prefix else ''}unknown key(s) {unknown}; valid: {sorted(defaults)}")
    out = copy.deepcopy(defaults)
    for key, value in section.items():
        path = f"{prefix}.{key}" if prefix else key
        if tuple(path.split(".")) in _FREE_FORM:
            if not isinstance(value, dict):
                raise DeployConfigError(f"{path}={value!r}; expected a mapping (a jaxarm-sysid config section)")
            if "filter" in ((value.get("data") or {}) if isinstance(value.get("data"), dict) else {}):
                out[key].pop("filter")                 # given as data.filter instead of the shorthand
            out[key].update(copy.deepcopy(value))     # the defaults' keys stay unless given
        elif path == "reach.train":
            out[key] = None if value is None else _validate(value, _TRAIN, path)
        elif key == "env_kwargs":
            if not isinstance(value, dict):
                raise DeployConfigError(f"{path}={value!r}; expected a mapping of env keyword arguments")
            out[key] = dict(value)
        elif isinstance(defaults[key], dict):
            out[key] = _validate(value or {}, defaults[key], path)
        else:
            d = defaults[key]
            if d is not None and value is not None:
                if isinstance(d, bool) != isinstance(value, bool) or (
                        isinstance(d, (int, float)) and not isinstance(value, (int, float))) or (
                        isinstance(d, (str, list)) and not isinstance(value, type(d))):
                    raise DeployConfigError(f"{path}={value!r}; expected {type(d).__name__} like {d!r}")
            out[key] = value
    return out


def validate_config(config: dict) -> dict:
    """A copy of ``config`` with defaults filled in; unknown keys and wrong types raise ``DeployConfigError``.

    The ``sysid`` section is passed to ``jaxarm-sysid`` (merged with the log's paths and the
    starting model) and validated there.
    """
    cfg = _validate(config, DEFAULTS, "")
    if cfg["robot"] is None:
        raise DeployConfigError("robot: give the nominal model (a bundled name such as 'rrpr' or a YAML path)")
    for key in ("duration", "heldout_duration"):
        if not cfg["excitation"][key] > 0:
            raise DeployConfigError(f"excitation.{key}={cfg['excitation'][key]!r}; expected a positive duration [s]")
    for name in cfg["reach"]["controllers"]:
        if name not in ("osc", "ct_ik"):
            raise DeployConfigError(f"reach.controllers: {name!r}; expected 'osc' and/or 'ct_ik'")
    bad = {"path", "heldout_path"} & set((cfg["sysid"].get("data") or {}))
    if bad or {"robot", "initial_model", "output"} & set(cfg["sysid"]):
        raise DeployConfigError("sysid: the loop sets the log paths, the starting model and the output itself; "
                                "remove " + ", ".join(sorted(bad | ({"robot", "initial_model", "output"}
                                                                    & set(cfg["sysid"])))))
    train = cfg["reach"]["train"]
    if train is not None and train["config"] is None:
        raise DeployConfigError("reach.train.config: give a jaxarm-train config (e.g. configs/quick.yaml)")
    return cfg


# ---------------------------------------------------------------- the loop: stages

def _sysid_config(cfg, nominal_ref, train_csv, heldout_csv):
    """The jaxarm-sysid config for the plant's log. The starting-model key is ``initial_model``
    (``jaxarm.sysid.config``); a jaxarm-sysid that predates it calls it ``robot``."""
    from jaxarm.sysid.cli import ConfigError

    sysid = copy.deepcopy(cfg["sysid"])
    data = dict(sysid.pop("data", None) or {})
    data.update(path=str(train_csv), heldout_path=str(heldout_csv))
    if "filter" in sysid:   # shorthand for data.filter
        if "filter" in data:
            raise DeployConfigError("sysid: give the derivative filter once, as sysid.filter or sysid.data.filter")
        data["filter"] = sysid.pop("filter")
    out = {"initial_model": nominal_ref, "data": data, **sysid}
    try:
        from jaxarm.sysid.config import validate
    except ImportError:
        validate = None
    if validate is None:
        out["robot"] = out.pop("initial_model")
    else:
        try:
            validate(out, warn=lambda text: None)
        except ConfigError as err:
            if "initial_model" in str(err) and "unknown" in str(err):
                out["robot"] = out.pop("initial_model")
            else:
                raise
    return out


def _excitation_logs(cfg, nominal, plant, out):
    from jaxarm.sysid.data import SysIdData, save_log
    from jaxarm.sysid.excitation import fit_to_limits, random_fourier

    e, seed = cfg["excitation"], int(cfg["seed"])
    traj = fit_to_limits(nominal, random_fourier(nominal, int(e["harmonics"]), float(e["period"]), seed),
                         margin=float(e["margin"]))
    total = float(e["duration"]) + float(e["heldout_duration"])
    run = track(plant, nominal, traj, duration=total, frequency=float(e["frequency"]),
                encoder_noise=float(e["encoder_noise"]), seed=seed + 11)
    rng = np.random.default_rng(seed + 13)
    tau_rms = np.sqrt(np.mean(run.tau ** 2, axis=0))
    tau_noise = float(e["torque_noise"]) * tau_rms
    tau_meas = run.tau + tau_noise * rng.standard_normal(run.tau.shape)
    split = int(round(float(e["duration"]) / plant.timestep))
    logs = {}
    for name, sl in (("train", slice(0, split)), ("heldout", slice(split, None))):
        log = SysIdData(t=run.t[sl], q=run.q_meas[sl], tau=tau_meas[sl])
        logs[name] = (save_log(out / f"excitation_{name}.csv", log), log)
    return logs, run, tau_noise


def _load(ref):
    import jaxarm

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return jaxarm.load_robot(ref)


def _trained_policies(cfg, refs, out):
    """Train one policy per model with jaxarm-train (outside float64), returning loaders and env settings."""
    from jaxarm.train.config import load_config
    from jaxarm.train.run import load_policy, train

    tcfg = cfg["reach"]["train"]
    policies = {}
    for name, ref in refs.items():
        config = load_config(tcfg["config"], list(tcfg["overrides"]) + [
            f"env_kwargs.robot={ref}", f"run_dir={out / ('train_' + name)}", "gif_episodes=0", "progress_bar=false"])
        if config["env_id"] not in ("jaxarm/Reach-v0", "jaxarm/ReachGoal-v0"):
            raise DeployConfigError(f"reach.train.config: env_id {config['env_id']!r} is not a reach task")
        started = time.perf_counter()
        run_dir = out / ("train_" + name)
        if not (run_dir / "eval.json").is_file():
            run_dir = train(config, verbose=False)
        sim_eval = json.loads((run_dir / "eval.json").read_text())
        policies[name] = dict(policy=load_policy(run_dir, config), env_id=config["env_id"],
                              env_kwargs={k: v for k, v in config["env_kwargs"].items() if k != "robot"},
                              algo=config["algo"], timesteps=int(config["total_timesteps"]),
                              train_wall_s=time.perf_counter() - started, sim_eval=sim_eval)
    return policies


def run_loop(config: dict, output: str | Path | None = None, progress: bool = True) -> dict:
    """Run the whole loop (module docstring) and write the run folder; returns the results dict.

    Writes ``true_model.yaml`` and ``plant.xml`` (the plant), ``excitation_{train,heldout}.csv``
    (the logs), ``sysid/`` (the jaxarm-sysid run folder, ``sysid/model.yaml`` the identified
    model), ``table.md``, ``results.json`` and ``deploy.png``.
    """
    import jax

    import jaxarm
    from jaxarm.sysid.pipeline import run as sysid_run

    cfg = validate_config(config)
    out = Path(output or cfg["output"])
    out.mkdir(parents=True, exist_ok=True)
    say = (lambda text: print(f"[deploy {time.strftime('%H:%M:%S')}] {text}", flush=True)) if progress else \
        (lambda text: None)
    started = time.perf_counter()
    times = {}
    p = cfg["plant"]
    seed = int(cfg["seed"])
    plant_seed = seed + 101 if p["seed"] is None else int(p["seed"])

    with jax.enable_x64(True):
        nominal = _load(cfg["robot"])
        true = perturbed_robot(nominal, float(p["perturbation"]), plant_seed,
                               friction_fraction=float(p["friction_perturbation"]), rotation=float(p["rotation"]))
        true_path = out / "true_model.yaml"
        spec = jaxarm.robot_to_dict(true, source=f"jaxarm.sysid.deploy.perturbed_robot({nominal.name!r}, "
                                    f"{p['perturbation']}, seed={plant_seed}): the plant's model")
        true_path.write_text(yaml.safe_dump(spec, sort_keys=False))
        plant = MujocoPlant(true, timestep=float(p["timestep"]), integrator=p["integrator"])
        (out / "plant.xml").write_text(plant.xml)

        say(f"excitation run on the MuJoCo plant ({p['integrator']}, {plant.timestep * 1e3:g} ms)")
        t0 = time.perf_counter()
        logs, exc_run, tau_noise = _excitation_logs(cfg, nominal, plant, out)
        times["excitation_run_s"] = time.perf_counter() - t0

    say("identification with jaxarm-sysid")
    t0 = time.perf_counter()
    sysid_cfg = _sysid_config(cfg, cfg["robot"], logs["train"][0], logs["heldout"][0])
    (out / "sysid_config.yaml").write_text(yaml.safe_dump(sysid_cfg, sort_keys=False))
    sysid_metrics = sysid_run(sysid_cfg, out / "sysid", progress=progress)
    times["sysid_s"] = time.perf_counter() - t0
    refs = {"nominal": str(cfg["robot"]), "identified": str(out / "sysid" / "model.yaml"), "true": str(true_path)}

    trained = None
    if cfg["reach"]["enabled"] and cfg["reach"]["train"] is not None:
        say("training one reach policy per model with jaxarm-train")
        t0 = time.perf_counter()
        trained = _trained_policies(cfg, refs, out)
        times["training_s"] = time.perf_counter() - t0

    rows = {}
    with jax.enable_x64(True):
        models = {name: _load(ref) for name, ref in refs.items()}
        f = cfg["sysid"].get("filter") or (cfg["sysid"].get("data") or {}).get("filter") or {}
        filt = dict(window=int(f.get("window", 251)), polyorder=int(f.get("polyorder", 4)),
                    decimate=int(f.get("decimate", 10)))
        tr = cfg["tracking"]
        from jaxarm.sysid.excitation import fit_to_limits, random_fourier

        traj = fit_to_limits(nominal, random_fourier(nominal, int(tr["harmonics"]), float(tr["period"]), seed + 1),
                             margin=float(tr["margin"]))
        runs = {}
        for name, model in models.items():
            row = {}
            say(f"{name}: computed-torque tracking of the held-out trajectory")
            t0 = time.perf_counter()
            res = track(plant, model, traj, duration=float(tr["duration"]), frequency=float(tr["frequency"]),
                        damping=float(tr["damping"]), encoder_noise=float(tr["encoder_noise"]), seed=seed + 17)
            times[f"tracking_{name}_s"] = time.perf_counter() - t0
            runs[name] = res
            row["tracking"] = {"tip_rmse_m": res.tip_rmse, "joint_rmse": res.joint_rmse.tolist(),
                               "tip_max_m": float(res.tip_error.max())}
            row["heldout_torque_rmse"] = torque_prediction_rmse(model, logs["heldout"][1], **filt).tolist()
            if cfg["reach"]["enabled"]:
                rc = cfg["reach"]
                row["reach"] = {}
                for ctrl in rc["controllers"]:
                    say(f"{name}: {ctrl} on {rc['n_targets']} held-out targets")
                    t0 = time.perf_counter()
                    params = reach_params(model, rc["env_id"], rc["env_kwargs"])
                    r = evaluate_reach(plant, params, baseline_policy(model, ctrl), n_targets=rc["n_targets"])
                    times[f"reach_{ctrl}_{name}_s"] = time.perf_counter() - t0
                    row["reach"][ctrl] = {k: v for k, v in r.items() if k != "distances"}
                    row["reach"][ctrl]["distances"] = r["distances"]
                if trained is not None:
                    tp = trained[name]
                    say(f"{name}: trained {tp['algo']} policy on {rc['n_targets']} held-out targets")
                    params = reach_params(model, tp["env_id"], tp["env_kwargs"])
                    pol = tp["policy"]
                    r = evaluate_reach(plant, params, lambda obs, q, qd, x, pol=pol: pol(obs), n_targets=rc["n_targets"],
                                       goal_obs=tp["env_id"] == "jaxarm/ReachGoal-v0")
                    row["reach"]["policy"] = {k: v for k, v in r.items() if k != "distances"}
                    row["reach"]["policy"].update(distances=r["distances"], algo=tp["algo"],
                                                  timesteps=tp["timesteps"],
                                                  success_in_jaxarm=tp["sim_eval"]["success_rate"],
                                                  env_kwargs=tp["env_kwargs"],
                                                  distances_in_jaxarm=tp["sim_eval"]["distances"],
                                                  transfer=transfer_gap(tp["sim_eval"]["distances"], r["distances"],
                                                                        r["threshold"]),
                                                  transfer_tight=transfer_gap(tp["sim_eval"]["distances"],
                                                                              r["distances"], rc["tight_threshold"]))
            rows[name] = row

        param_err = _parameter_errors(models)

    results = {
        "robot": str(cfg["robot"]), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "config": cfg, "plant": {"integrator": p["integrator"], "timestep": plant.timestep, "seed": plant_seed,
                                 "true_model": str(true_path)},
        "excitation": {"tracking_tip_rmse_m": exc_run.tip_rmse, "torque_noise_std": tau_noise.tolist()},
        "sysid": {k: sysid_metrics.get(k) for k in ("samples", "base_count", "heldout_torque_rmse", "consistent",
                                                    "fit_iterations", "fit_convergence", "wall_time_s")},
        "base_parameter_error": param_err,
        "models": rows, "times_s": times,
    }
    results["times_s"]["total_s"] = time.perf_counter() - started
    (out / "results.json").write_text(json.dumps(results, indent=1))
    (out / "table.md").write_text(_table(results))
    _plot(out / "deploy.png", runs, rows, cfg)
    say(f"wrote {out / 'table.md'}, {out / 'results.json'}, {out / 'deploy.png'}")
    return results


def _parameter_errors(models):
    """Relative error of the base parameters (inertial, armature, friction) of each model against the true one."""
    from jaxarm.sysid.parameters import robot_to_theta
    from jaxarm.sysid.regressor import base_parameters

    bp = base_parameters(models["true"], seed=0)
    theta_true = np.asarray(bp.base(np.asarray(robot_to_theta(models["true"]))))
    scale = np.maximum(np.abs(theta_true), 1e-3 * np.abs(theta_true).max())
    out = {}
    for name, model in models.items():
        b = np.asarray(bp.base(np.asarray(robot_to_theta(model))))
        rel = np.abs(b - theta_true) / scale
        out[name] = {"median": float(np.median(rel)), "max": float(rel.max()), "count": int(rel.size)}
    return out


def _fmt_joint(values, digits=3):
    return ", ".join(f"{v:.{digits}g}" for v in values)


def _table(results) -> str:
    rows = results["models"]
    names = list(rows)
    reach_cols = list(next(iter(rows.values())).get("reach", {}))
    label = {"osc": "reach, operational space", "ct_ik": "reach, computed torque to IK", "policy": "reach, trained policy"}
    head = ["model used by the controller", "tracking: tip RMSE [mm]", "tracking: joint RMSE [rad | m]",
            "held-out torque RMSE [N m | N]", "base parameters: median / max rel. err"]
    tight = float(results["config"]["reach"]["tight_threshold"])
    for c in reach_cols:
        first = rows[names[0]]["reach"][c]
        head.append(f"{label[c]}: success within {100 * first['threshold']:g} cm / {100 * tight:g} cm, median distance")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in names:
        r = rows[name]
        pe = results["base_parameter_error"][name]
        cells = [name, f"{1e3 * r['tracking']['tip_rmse_m']:.3g}", _fmt_joint(r["tracking"]["joint_rmse"]),
                 _fmt_joint(r["heldout_torque_rmse"]), f"{pe['median']:.2%} / {pe['max']:.0%}"]
        for c in reach_cols:
            e = r["reach"][c]
            d = np.array([np.inf if x is None else x for x in e["distances"]])
            cells.append(f"{e['success_rate']:.1%} / {np.mean(d < tight):.1%}, {100 * e['distance_median']:.2g} cm"
                         + (f", {e['diverged']} diverged" if e["diverged"] else ""))
        lines.append("| " + " | ".join(cells) + " |")
    cfg = results["config"]
    p = results["plant"]
    tr, e = cfg["tracking"], cfg["excitation"]
    notes = [
        "", f"Plant: MuJoCo ({p['integrator']}, {p['timestep'] * 1e3:g} ms) running the MJCF of `{cfg['robot']}` "
        f"perturbed by up to {cfg['plant']['perturbation']:.0%} (masses, COMs, inertias; armature and friction "
        f"{cfg['plant']['friction_perturbation']:.0%}; seed {p['seed']}).",
        f"Identification: {e['duration']:g} s excitation log at {1 / p['timestep']:g} Hz on the plant, tracked by "
        f"computed torque from the nominal model (encoder noise {e['encoder_noise']:g}, torque noise "
        f"{e['torque_noise']:.0%} of RMS); jaxarm-sysid ({cfg['sysid'].get('estimator', 'wls')} + consistent fit), "
        f"held-out log {e['heldout_duration']:g} s.",
        f"Tracking: computed torque at {1 / p['timestep']:g} Hz, error dynamics {tr['frequency']:g} rad/s, "
        f"held-out {tr['duration']:g} s Fourier trajectory (seed {cfg['seed'] + 1}).",
    ]
    if reach_cols:
        rc = cfg["reach"]
        notes.append(f"Reach: {rc['n_targets']} held-out targets of jaxarm-train's evaluation, episodes run on the "
                     f"plant; baselines in {rc['env_kwargs']}" + ("; trained policy: " + ", ".join(
                         f"{n}: {rows[n]['reach']['policy']['algo']} {rows[n]['reach']['policy']['timesteps']} steps, "
                         f"{rows[n]['reach']['policy']['success_in_jaxarm']:.1%} in jaxarm"
                         for n in names) if "policy" in reach_cols else "") + ".")
    transfer = [(n, rows[n]["reach"]["policy"].get("transfer")) for n in names if "policy" in rows[n].get("reach", {})]
    if transfer and all(t for _, t in transfer):
        first = rows[transfer[0][0]]["reach"]["policy"]
        thresholds = f"{100 * first['threshold']:g} cm" + (f" / {100 * tight:g} cm" if "transfer_tight" in first else "")
        notes += ["", "Trained policy, paired on the same held-out episodes, jaxarm (its training model) -> plant:", "",
                  f"| model the policy was trained on | success change within {thresholds} (SE) | targets lost / "
                  "gained | distance change: median, mean (SE) [mm] |", "|---|---|---|---|"]
        change = lambda g: f"{100 * g['success_change']:+.1f} ({100 * g['success_change_se']:.1f})"
        lost = lambda g: f"{g['lost']} / {g['gained']}"
        for n, t in transfer:
            t_tight = rows[n]["reach"]["policy"].get("transfer_tight")
            notes.append(f"| {n} | {change(t)}" + (f" / {change(t_tight)}" if t_tight else "") + " points | "
                         f"{lost(t)}" + (f" ({100 * first['threshold']:g} cm), {lost(t_tight)} ({100 * tight:g} cm)"
                                         if t_tight else "") + " | "
                         f"{1e3 * t['distance_change_median_m']:+.2f}, "
                         f"{1e3 * t['distance_change_mean_m']:+.2f} ({1e3 * t['distance_change_mean_se_m']:.2f}) |")
        notes.append("")
    notes.append(f"Total wall time {results['times_s']['total_s']:.0f} s ({results['date']}).")
    return "\n".join(lines + notes) + "\n"


def _plot(path, runs, rows, cfg):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"nominal": "tab:red", "identified": "tab:blue", "true": "tab:green"}
    reach = [c for c in next(iter(rows.values())).get("reach", {})]
    fig, axes = plt.subplots(1, 1 + len(reach), figsize=(5.5 * (1 + len(reach)), 4.0), squeeze=False)
    ax = axes[0, 0]
    for name, res in runs.items():
        ax.semilogy(res.t, np.maximum(res.tip_error, 1e-7) * 1e3, color=colours.get(name), lw=0.8,
                    label=f"{name} ({res.tip_rmse * 1e3:.3g} mm RMS)")
    ax.set(xlabel="t [s]", ylabel="tip error [mm]", title="computed-torque tracking on the MuJoCo plant")
    ax.legend(fontsize=8)
    for k, c in enumerate(reach):
        ax = axes[0, k + 1]
        for name, row in rows.items():
            d = np.sort([np.inf if x is None else x for x in row["reach"][c]["distances"]]) * 100
            ax.plot(d, np.arange(1, d.size + 1) / d.size, color=colours.get(name),
                    label=f"{name} ({row['reach'][c]['success_rate']:.1%})")
        ax.axvline(100 * float(next(iter(rows.values()))["reach"][c]["threshold"]), color="k", ls=":", lw=0.8)
        ax.axvline(100 * float(cfg["reach"]["tight_threshold"]), color="k", ls="--", lw=0.6)
        ax.set_xscale("log")
        ax.set(xlabel="final tip distance [cm]", ylabel="fraction of targets", title=f"reach ({c}) on the plant")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------- command line

def pool_transfer_gaps(results: list[dict]) -> dict:
    """The paired transfer gaps of several loops (e.g. one per training seed), per model.

    ``results``: ``results.json`` dicts of loops with a trained policy. For each model (nominal,
    identified, true): every loop's success change [points] and mean distance change [m], and
    their mean over the loops with the standard error of that mean (spread between loops: each
    seed's policy is one draw of what training gives).
    """
    pooled = {}
    tight = all("transfer_tight" in m["reach"]["policy"] for r in results for m in r["models"].values())
    for name in results[0]["models"]:
        policies = [r["models"][name]["reach"]["policy"] for r in results]
        entry = {}
        keys = [("success_change", "transfer", "success_change"), ("distance_change_mean_m", "transfer",
                                                                   "distance_change_mean_m")]
        if tight:  # newer loops also carry the change in success within reach.tight_threshold
            keys.append(("success_change_tight", "transfer_tight", "success_change"))
        for label, section, key in keys:
            values = np.array([p[section][key] for p in policies], dtype=float)
            entry[label] = {"per_loop": values.tolist(), "mean": float(values.mean()),
                            "se_between_loops": _standard_error(values)}
        pooled[name] = entry
    return pooled


def _pool_table(pooled: dict, folders) -> str:
    tight = all("success_change_tight" in e for e in pooled.values())
    head = ["model the policy was trained on", "success change per loop [points]", "mean (SE)"]
    head += ["success change within the tight threshold per loop [points]", "mean (SE)"] if tight else []
    head += ["mean distance change per loop [mm]", "mean (SE)"]
    lines = [f"Paired transfer gap (jaxarm -> plant) over {len(folders)} loops: {', '.join(map(str, folders))}", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    cells = lambda e, scale: [" / ".join(f"{scale * v:+.1f}" for v in e["per_loop"]),
                              f"{scale * e['mean']:+.1f} ({scale * e['se_between_loops']:.1f})"]
    for name, e in pooled.items():
        row = [name, *cells(e["success_change"], 100)]
        row += cells(e["success_change_tight"], 100) if tight else []
        row += cells(e["distance_change_mean_m"], 1e3)
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxarm.sysid.deploy", description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", help="YAML config (see configs/deploy/)")
    parser.add_argument("--output", help="run folder (default: the config's 'output')")
    parser.add_argument("--train-seed", type=int, default=None,
                        help="seed of the trained policies (appended to reach.train.overrides as seed=N)")
    parser.add_argument("--pool", nargs="+", metavar="RUN_DIR",
                        help="instead of running: pool the paired transfer gaps of finished loops (run folders "
                             "or their results.json files)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    from jaxarm.sysid.cli import ConfigError

    if args.pool:
        files = [Path(d) if Path(d).is_file() else Path(d) / "results.json" for d in args.pool]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            print(f"jaxarm.sysid.deploy: error: --pool: no such results file {missing}", file=sys.stderr)
            return 2
        results = [json.loads(f.read_text()) for f in files]
        if not all(all("transfer" in m.get("reach", {}).get("policy", {}) for m in r["models"].values()) for r in results):
            print("jaxarm.sysid.deploy: error: --pool: every loop needs a trained policy (reach.train)", file=sys.stderr)
            return 2
        print(_pool_table(pool_transfer_gaps(results), args.pool))
        return 0
    if args.config is None:
        parser.error("a config is required (or --pool RUN_DIR ...)")
    try:
        path = Path(args.config)
        if not path.is_file():
            raise DeployConfigError(f"config {str(path)!r} does not exist")
        config = yaml.safe_load(path.read_text()) or {}
        if args.train_seed is not None:
            train = (config.get("reach") or {}).get("train")
            if not isinstance(train, dict):
                raise DeployConfigError(f"--train-seed={args.train_seed}: the config has no reach.train section")
            train["overrides"] = list(train.get("overrides") or []) + [f"seed={args.train_seed}"]
        results = run_loop(config, args.output, progress=not args.no_progress)
    except (DeployConfigError, ConfigError) as err:
        print(f"jaxarm.sysid.deploy: error: {err}", file=sys.stderr)
        return 2
    print((Path(args.output or results["config"]["output"]) / "table.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
