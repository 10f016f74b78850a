"""The controllers run on the plant, and what they score: tracking, torque prediction, reach.

* ``track``: computed-torque tracking of a trajectory, the law using one model's dynamics;
* ``torque_prediction_rmse``: a model's inverse dynamics against a logged effort;
* ``reach_params`` / ``heldout_episodes`` / ``baseline_policy`` / ``evaluate_reach``: the reach task
  of ``jaxarm-train`` (its environment, its 200 held-out episodes, its model-based baselines or a
  trained policy), the episodes run on the plant instead of in jaxarm;
* ``parameter_errors``: each model's base parameters against the true model's.

Every model is renamed to one common name before it reaches a jitted function (``_structural``):
the name is static pytree metadata, so the nominal, identified and true models share one compiled
program per function.
"""

from __future__ import annotations

import dataclasses
import functools
import types

import jax
import jax.numpy as jnp
import numpy as np

import jaxarm
from jaxarm import controllers
from jaxarm.envs import core
from jaxarm.envs.reach import ENV_KWARGS, GOAL_KWARGS, make_core_params
from jaxarm.sysid.data import with_derivatives
from jaxarm.sysid.excitation import evaluate as evaluate_trajectory
from jaxarm.sysid import base_parameters, robot_to_theta
from jaxarm.train.baselines import ct_ik_torque, osc_torque
from jaxarm.train.evaluate import HELD_OUT_SEED, N_TARGETS, summary

from jaxarm.deploy.mujoco_plant import MujocoPlant

__all__ = ["TrackingResult", "track", "torque_prediction_rmse", "reach_params", "baseline_policy",
           "heldout_episodes", "evaluate_reach", "parameter_errors", "BASELINES"]

BASELINES = {"osc": osc_torque, "ct_ik": ct_ik_torque}  # operational space; computed torque to DLS IK
REACH_ENVS = ("jaxarm/Reach-v0", "jaxarm/ReachGoal-v0")


def _structural(model):
    """``model`` under a common name, so that every model shares the compiled programs."""
    return model.replace(name="controller_model")


@functools.lru_cache(maxsize=None)
def _programs():
    """The jitted functions of the loop, built once; each takes the model as an argument."""

    def state(q, qd):
        return jaxarm.SimState(q=q, qd=qd, t=jnp.zeros((), q.dtype), diverged=jnp.zeros((), bool))

    def observe(params, q, qd, target):
        return core.observation(params, state(q, qd), target), jaxarm.end_effector_position(params.robot, q)

    def effort(params, q, qd, action):
        return core.effort(params, state(q, qd), jnp.clip(action, -1.0, 1.0))

    return types.SimpleNamespace(
        computed_torque=jax.jit(lambda robot, gains, q, qd, r, rd, rdd: controllers.computed_torque(
            robot, q, qd, controllers.Reference(q=r, qd=rd, qdd=rdd), gains)),
        tips=jax.jit(jax.vmap(jaxarm.end_effector_position, in_axes=(None, 0))),
        inverse_dynamics=jax.jit(jax.vmap(jaxarm.inverse_dynamics, in_axes=(None, 0, 0, 0))),
        reset=jax.jit(jax.vmap(core.reset, in_axes=(0, None))),
        observe=jax.jit(jax.vmap(observe, in_axes=(None, 0, 0, 0))),
        effort=jax.jit(jax.vmap(effort, in_axes=(None, 0, 0, 0))),
    )


@functools.lru_cache(maxsize=None)
def _baseline_program(controller: str):
    """The batched torque-mode action of a ``jaxarm.train.baselines`` controller, jitted once."""
    torque = BASELINES[controller]
    return jax.jit(jax.vmap(lambda robot, q, qd, x: jnp.clip(torque(robot, q, qd, x) / robot.effort_limit, -1.0, 1.0),
                            in_axes=(None, 0, 0, 0)))


# ---------------------------------------------------------------- tracking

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
        duration, start: [s]; frequency: error-dynamics natural frequency [rad/s]; damping: its ratio.
        encoder_noise: std of the encoder noise [rad | m]; seed: its draw.

    Raises:
        FloatingPointError: the law returned a non-finite effort (named with the time and model).
    """
    dt = plant.timestep
    count = int(round(duration / dt))
    dtype = model.mass.dtype
    t = start + dt * np.arange(count)
    q_des, qd_des, qdd_des = (np.asarray(x, dtype=np.float64) for x in evaluate_trajectory(traj, jnp.asarray(t, dtype)))
    robot = _structural(model)
    gains = controllers.gains(robot, float(frequency) ** 2, 2.0 * float(damping) * float(frequency))
    programs = _programs()
    rng = np.random.default_rng(seed)
    noise = encoder_noise * rng.standard_normal(q_des.shape)
    data = plant.data(q_des[0], qd_des[0])
    n = model.dof
    q_log, tau_log = np.empty((count, n)), np.empty((count, n))
    for k in range(count):
        q_log[k] = data.qpos
        q_meas = data.qpos + noise[k]
        tau = plant.applied(programs.computed_torque(robot, gains, q_meas, data.qvel.copy(), q_des[k], qd_des[k],
                                                     qdd_des[k]))
        if not np.all(np.isfinite(tau)):
            raise FloatingPointError(f"track: non-finite effort at t={t[k]:.4f} s (model {model.name!r})")
        tau_log[k] = tau
        plant.step(data, tau)
    tip_error = np.linalg.norm(np.asarray(programs.tips(robot, q_log)) - np.asarray(programs.tips(robot, q_des)),
                               axis=1)
    return TrackingResult(t=t, q_des=q_des, q=q_log, q_meas=q_log + noise, tau=tau_log,
                          joint_rmse=np.sqrt(np.mean((q_log - q_des) ** 2, axis=0)),
                          tip_rmse=float(np.sqrt(np.mean(tip_error ** 2))), tip_error=tip_error)


def torque_prediction_rmse(model, log, *, window: int = 251, polyorder: int = 4, decimate: int = 10) -> np.ndarray:
    """(n,) RMSE of ``model``'s inverse dynamics against a log's efforts [N m | N].

    qd, qdd from the same zero-phase Savitzky-Golay filter ``jaxarm-sysid`` uses
    (``with_derivatives``), then every ``decimate``-th sample.
    """
    d = with_derivatives(log, window, polyorder, filter_torque=False)
    q, qd, qdd, tau = (x[::decimate] for x in (d.q, d.qd, d.qdd, d.tau))
    pred = _programs().inverse_dynamics(_structural(model), q, qd, qdd)
    return np.sqrt(np.mean((np.asarray(pred) - tau) ** 2, axis=0))


# ---------------------------------------------------------------- reach on the held-out targets

def reach_params(model, env_id: str = "jaxarm/Reach-v0", env_kwargs: dict | None = None):
    """``EnvParams`` of the reach task with ``model`` as the controller's model (as ``jaxarm-train`` builds them).

    Raises:
        ValueError: ``env_id`` is not one of the two reach tasks.
    """
    kwargs = dict(env_kwargs or {})
    kwargs.pop("robot", None)
    if env_id == "jaxarm/ReachGoal-v0":
        kwargs.pop("reward_type", None)
        defaults = {k: v for k, v in GOAL_KWARGS.items() if k != "reward_type"}
    elif env_id == "jaxarm/Reach-v0":
        defaults = ENV_KWARGS
    else:
        raise ValueError(f"reach_params: env_id={env_id!r}; expected one of {list(REACH_ENVS)}")
    return make_core_params(env_id, _structural(model), kwargs, defaults)


def baseline_policy(model, controller: str = "osc"):
    """``policy(obs, q, qd, target) -> (N, n)`` torque-mode actions in [-1, 1] of a model-based baseline
    (``jaxarm.train.baselines``: ``"osc"`` operational space, ``"ct_ik"`` computed torque to DLS IK).

    Raises:
        ValueError: an unknown ``controller``.
    """
    if controller not in BASELINES:
        raise ValueError(f"baseline_policy: controller={controller!r}; expected one of {sorted(BASELINES)}")
    act, robot = _baseline_program(controller), _structural(model)
    return lambda obs, q, qd, target: np.asarray(act(robot, q, qd, target))


def heldout_episodes(params, n_targets: int | None = None, seed: int | None = None):
    """(q0, qd0, target) of the held-out episodes of ``jaxarm.train.evaluate``, each (N, n) / (N, 3).

    ``evaluate`` seeds env ``i`` with ``seed + i``; the batched reset (``jaxarm.envs.vector``) splits
    ``PRNGKey(seed + i)`` as ``ReachEnv.reset`` does and resets ``core.reset`` with the second half.
    Defaults: ``N_TARGETS`` (200) episodes from ``HELD_OUT_SEED``.
    """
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

    Raises:
        ValueError: ``params.control_dt`` is not a multiple of the plant's timestep.
    """
    n_targets = N_TARGETS if n_targets is None else int(n_targets)
    seed = HELD_OUT_SEED if seed is None else int(seed)
    nstep = int(round(params.control_dt / plant.timestep))
    if not np.isclose(nstep * plant.timestep, params.control_dt):
        raise ValueError(f"evaluate_reach: control_dt={params.control_dt} s is not a multiple of the plant's "
                         f"timestep {plant.timestep} s")
    prog = _programs()
    q0, qd0, target = heldout_episodes(params, n_targets, seed)
    datas = [plant.data(q, qd) for q, qd in zip(q0, qd0)]
    diverged = np.zeros(n_targets, bool)
    cast = lambda x: jnp.asarray(x, params.robot.mass.dtype)

    def read():
        return np.stack([d.qpos for d in datas]), np.stack([d.qvel for d in datas])

    for _ in range(params.horizon):
        q, qd = read()
        obs, tip = (np.asarray(x) for x in prog.observe(params, cast(q), cast(qd), cast(target)))
        pobs = obs.astype(np.float32)
        if goal_obs:
            pobs = {"observation": pobs, "achieved_goal": tip.astype(np.float32),
                    "desired_goal": target.astype(np.float32)}
        actions = np.asarray(policy(pobs, q, qd, target), dtype=np.float64)
        tau = np.asarray(prog.effort(params, cast(q), cast(qd), cast(actions)), dtype=np.float64)
        for i, d in enumerate(datas):
            if diverged[i]:
                continue
            plant.step(d, plant.applied(tau[i]), nstep)
            if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
                diverged[i] = True
    q, qd = read()
    q = np.where(np.isfinite(q), q, 0.0)
    _, tip = (np.asarray(x) for x in prog.observe(params, cast(q), cast(qd * 0), cast(target)))
    distances = np.linalg.norm(tip - target, axis=1)
    # A diverged episode counts as a failure at 1 km (its distance is listed as None).
    out = summary(np.where(diverged, 1e3, distances), float(params.success_threshold))
    out.update(distances=[None if bad else float(x) for x, bad in zip(distances, diverged)],
               diverged=int(diverged.sum()), seed=seed)
    return out


# ---------------------------------------------------------------- the models' parameters

def parameter_errors(models: dict) -> dict:
    """Relative error of each model's base parameters (inertial, armature, friction) against ``models["true"]``.

    The base parameters are the true model's (``jaxarm.sysid.base_parameters``); each error is
    ``|b - b_true| / max(|b_true|, 1e-3 max|b_true|)``. Returns ``{name: {median, max, count}}``.
    """
    bp = base_parameters(models["true"], seed=0)
    theta_true = np.asarray(bp.base(np.asarray(robot_to_theta(models["true"]))))
    scale = np.maximum(np.abs(theta_true), 1e-3 * np.abs(theta_true).max())
    out = {}
    for name, model in models.items():
        b = np.asarray(bp.base(np.asarray(robot_to_theta(model))))
        rel = np.abs(b - theta_true) / scale
        out[name] = {"median": float(np.median(rel)), "max": float(rel.max()), "count": int(rel.size)}
    return out
