"""Gymnasium adapters of the reach core: ``jaxarm/Reach-v0``, ``jaxarm/ReachGoal-v0`` and their v1
(``ReachEnvV1``, ``ReachGoalEnvV1``: divergence never pays).

The adapter holds the current ``EnvState``, a PRNG key and two functions jitted once in
``__init__`` (Brax's GymWrapper idea); each ``step`` is one jitted call and one
device->host transfer (the outputs are packed into one array on the device).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm._optional import optional_dependency

with optional_dependency("envs", "jaxarm.envs.reach"):
    import gymnasium as gym
    from gymnasium import spaces

from jaxarm import sim
from jaxarm.envs import core
from jaxarm.envs.render import display_available
from jaxarm.errors import ArgumentError, short_repr
from jaxarm.model_io import load_robot
from jaxarm.robot import Robot

__all__ = ["ReachEnv", "ReachGoalEnv", "ReachEnvV1", "ReachGoalEnvV1", "ResetNeededError", "resolve_robot",
           "make_core_params", "env_defaults", "ENV_KWARGS", "ENV_KWARGS_V1"]


class ResetNeededError(ArgumentError, RuntimeError, gym.error.ResetNeeded):
    """``step`` (or ``render``) was called before ``reset()``, or after the episode ended
    (terminated or truncated) without a ``reset()``: Gymnasium's ``ResetNeeded`` contract, also a
    ``RuntimeError`` (what ``step`` before ``reset`` raised before) and a ``jaxarm.errors.ArgumentError``."""

# kwarg -> default; the env's own options (everything else of make_params is spelled the same).
ENV_KWARGS = {
    "action_mode": "torque",
    "distance_weight": 1.0,
    "action_weight": 0.01,
    "success_threshold": 0.05,
    "horizon": 100,
    "control_hz": 50.0,
    "substeps": 4,
    "integrator": "semi_implicit_euler",
    "q_noise": 0.1,
    "qd_noise": 0.1,
    "mass_range": (1.0, 1.0),
    "inertia_range": (1.0, 1.0),
    "friction_range": (1.0, 1.0),
    "pd_frequency": 10.0,
    "pd_damping": 1.0,
    "limit_frequency": 100.0,
    "dynamics": None,
}


#: ``jaxarm/Reach-v1``'s kwargs and defaults: v0's, with the velocity-implicit integrator (velocity limits
#: on: ``velocity_limits=None`` is the simulator's default for it), the PD's derivative term implicit and
#: the divergence penalty (``jaxarm.envs.core``, "Divergence penalty").
ENV_KWARGS_V1 = dict(ENV_KWARGS, integrator="implicitfast", velocity_limits=None, pd_implicit_damping=True,
                     divergence_penalty=True)


def resolve_robot(robot: str | Path | Robot) -> Robot:
    """A ``Robot`` from a bundled name, a YAML path or a ``Robot``."""
    if isinstance(robot, Robot):
        return robot
    if isinstance(robot, (str, Path)):
        return load_robot(robot)
    raise TypeError(f"robot={short_repr(robot)} ({type(robot).__name__}); expected a bundled name, a YAML path or a jaxarm.Robot")


def env_defaults(env_id: str) -> dict[str, Any]:
    """The kwargs (name -> default) that ``make_core_params`` takes for a registered env id, e.g.
    ``"jaxarm/Reach-v1"`` (the ``jaxarm/`` prefix may be left out); a goal env's ``reward_type`` is
    its own option, not one of these.

    Raises:
        ValueError: ``env_id`` is not one of ``jaxarm.envs.ENV_IDS``.
    """
    name = env_id if not isinstance(env_id, str) or env_id.startswith("jaxarm/") else f"jaxarm/{env_id}"
    table = {"jaxarm/Reach-v0": ENV_KWARGS, "jaxarm/ReachGoal-v0": GOAL_CORE_KWARGS,
             "jaxarm/Reach-v1": ENV_KWARGS_V1, "jaxarm/ReachGoal-v1": GOAL_CORE_KWARGS_V1}
    if not isinstance(name, str) or name not in table:
        raise ArgumentError(f"env_id={short_repr(env_id)}; expected one of {sorted(table)}")
    return dict(table[name])


def make_core_params(env_name: str, robot, kwargs: dict[str, Any], defaults: dict[str, Any] | None = None):
    """Validate env kwargs (unknown names raise, listing the valid ones) and build ``EnvParams``.

    ``defaults`` (name -> default) are the valid kwargs; without them, those of ``env_name`` where it
    is a registered env id (``env_defaults``), else ``Reach-v0``'s ``ENV_KWARGS``.
    """
    if defaults is None:
        try:
            defaults = env_defaults(env_name)
        except ValueError:
            defaults = ENV_KWARGS
    valid = dict(defaults)
    unknown = sorted(set(kwargs) - set(valid))
    if unknown:
        hint = " (gymnasium.make's max_episode_steps wraps TimeLimit; the env's own horizon is `horizon`)" \
            if "max_episode_steps" in unknown else ""
        raise TypeError(f"{env_name}: unknown keyword argument(s) {unknown}; valid: {sorted(valid)}{hint}")
    valid.update(kwargs)
    return core.make_params(resolve_robot(robot), **valid)


def _reach_radius(robot: Robot) -> float:
    """Half-width of the drawing cube: the farthest of 512 sampled tips, plus a margin."""
    lo, hi = core.sampling_limits(robot)
    qs = jax.random.uniform(jax.random.PRNGKey(0), (512, robot.dof), minval=lo, maxval=hi, dtype=robot.mass.dtype)
    from jaxarm.kinematics import end_effector_position

    tips = jax.vmap(end_effector_position, in_axes=(None, 0))(robot, qs)
    return float(np.max(np.linalg.norm(np.asarray(tips), axis=1))) * 1.1 + 0.05


def _packed_step(state, action, params):
    obs, state, reward, terminated, truncated, info = core.step(state, action, params)
    return state, core.pack_step(obs, reward, terminated, truncated, info)


def _packed_reset(key, params):
    obs, state = core.reset(key, params)
    return state, obs


def check_action(action, n: int, env_name: str) -> np.ndarray:
    """Host-side validation: shape (n,) (or (1, n)), finite; returns float array."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ArgumentError(f"{env_name}.step: action={short_repr(action)} is not numeric; expected shape ({n},)") from None
    if a.shape != (n,):
        raise ArgumentError(f"{env_name}.step: action has shape {a.shape}; expected ({n},)")
    if not np.all(np.isfinite(a)):
        raise ArgumentError(f"{env_name}.step: action={a.tolist()} contains NaN or inf; expected finite values in [-1, 1]")
    return a


class ReachEnv(gym.Env):
    """Reach a 3-D target with the tool tip of a DH arm (``jaxarm/Reach-v0``).

    ## Action space
    ``Box(-1, 1, (n,), float32)``; values outside are clipped.

    | action_mode | meaning of ``a_j`` |
    |---|---|
    | ``"torque"`` (default) | ``tau_j = a_j * effort_limit_j`` [N m or N] |
    | ``"pd"`` | joint target ``q*_j = lo_j + (a_j + 1)/2 (hi_j - lo_j)`` tracked by ``tau = diag(D(q)) (w^2 (q* - q) - 2 zeta w qd) + g(q)`` (nominal model) |

    ## Observation space
    ``Box(-inf, inf, (2r + p + n + 9,), float32)`` for ``r`` revolute, ``p`` prismatic joints:

    | slice | size | content |
    |---|---|---|
    | sin(q_R) | r | sines of revolute joint angles |
    | cos(q_R) | r | cosines of revolute joint angles |
    | q_P | p | prismatic positions [m] |
    | qd | n | joint velocities [rad/s, m/s] |
    | tip | 3 | tool-tip position, base frame [m] |
    | target | 3 | target position [m] |
    | tip - target | 3 | [m] |

    ``rrpr``: 20 values.

    ## Reward
    ``-distance_weight * ||tip - target|| - action_weight * ||a||^2`` (defaults 1, 0.01).

    ## Starting state
    Joints at mid-range plus ``U(-q_noise, q_noise)`` (clipped to the limits), velocities
    ``U(-qd_noise, qd_noise)``; target = tool tip at joint values uniform inside the limits
    (always reachable). With randomisation ranges set, link masses, inertias and friction
    are scaled per episode.

    ## Episode end
    Truncation after ``horizon`` control steps (default 100 = 2 s at 50 Hz). Termination only
    when the simulated state diverges (non-finite); ``info["diverged"]`` is then True and the
    observation is the last finite state. ``info["is_success"]``: distance < ``success_threshold``
    (0.05 m). ``info["distance"]`` [m].

    ## Arguments
    ``robot`` (bundled name, YAML path or ``Robot``; default ``"rrpr"``), ``render_mode``
    (``"rgb_array"`` | ``"human"``), and ``ENV_KWARGS``: action_mode, distance_weight,
    action_weight, success_threshold, horizon, control_hz, substeps, integrator, q_noise,
    qd_noise, mass_range, inertia_range, friction_range, pd_frequency, pd_damping,
    limit_frequency, dynamics (``"fast"`` | ``"reference"`` | None: see
    ``jaxarm.envs.core.make_params``). Unknown names raise ``TypeError``.

    ## Version history
    * v0: first version (jaxarm 0.1).
    """

    # The class declares "human", so gymnasium.make passes it to __init__ (which says why it cannot
    # open a window on a headless machine) instead of wrapping HumanRendering (which needs pygame). An
    # instance declares "human" only where a window can open, so env checkers that try every declared
    # mode of the instance pass on headless machines too.
    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 50}
    _defaults = ENV_KWARGS

    def __init__(self, robot: str | Path | Robot = "rrpr", render_mode: str | None = None, **kwargs):
        name = type(self).__name__
        self.params = make_core_params(name, robot, kwargs, self._defaults)
        self.robot = self.params.robot
        n = self.robot.dof
        if render_mode == "human" and not display_available():
            raise RuntimeError(f"{name}: render_mode='human' needs a display to open a window, and this machine "
                               "has none (DISPLAY and WAYLAND_DISPLAY are unset); use render_mode='rgb_array' "
                               "and save the frames (env.render() returns them)")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ArgumentError(f"{name}: render_mode={short_repr(render_mode)}; expected None or one of "
                             f"{self.metadata['render_modes']}")
        self.render_mode = render_mode
        modes = ["rgb_array", "human"] if display_available() else ["rgb_array"]
        self.metadata = dict(self.metadata, render_modes=modes, render_fps=round(1.0 / self.params.control_dt))
        self.action_space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        self._obs_size = core.observation_size(self.robot)
        self._slices = core.observation_slices(self.robot)
        self.observation_space = self._make_observation_space()
        self._reset_fn = jax.jit(_packed_reset)
        self._step_fn = jax.jit(_packed_step, compiler_options=sim.FAST_MATH)
        self._key = None
        self._state = None
        self._renderer = None
        self._last = None
        self._ended = None  # "terminated" / "truncated" once the episode has ended, until reset()

    def _make_observation_space(self):
        return spaces.Box(*self._obs_bounds(), dtype=np.float32)

    def _obs_bounds(self):
        low, high = core.observation_bounds(self.robot)
        return low.astype(np.float32), high.astype(np.float32)

    # --- host-side pieces shared with the goal env ---
    def _format_obs(self, flat_obs: np.ndarray):
        return flat_obs.astype(np.float32)

    def _info(self, outputs: dict) -> dict:
        return {k: (bool(outputs[k]) if outputs[k].dtype == bool else float(outputs[k])) for k in core.INFO_KEYS}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; ``seed`` makes the episode sequence reproducible."""
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.PRNGKey(seed)
        elif self._key is None:
            self._key = jax.random.PRNGKey(int(self.np_random.integers(2**31 - 1)))
        self._key, sub = jax.random.split(self._key)
        self._state, obs = self._reset_fn(sub, self.params)
        self._ended = None
        flat = np.asarray(obs)
        self._last = flat
        info = {"distance": float(core.target_distance(flat, self._slices)), "is_success": False, "diverged": False}
        info["is_success"] = info["distance"] < float(self.params.success_threshold)
        return self._format_obs(flat), info

    def step(self, action):
        if self._state is None:
            raise ResetNeededError(f"{type(self).__name__}.step called before reset()")
        if self._ended is not None:
            raise ResetNeededError(
                f"{type(self).__name__}.step called after the episode {self._ended} "
                f"({'at its horizon of' if self._ended == 'truncated' else 'after'} {int(self._state.steps)} "
                "steps) without reset(); call reset() to start the next episode")
        a = check_action(action, self.robot.dof, type(self).__name__)
        self._state, packed = self._step_fn(self._state, jnp.asarray(a, dtype=self.robot.mass.dtype), self.params)
        packed = np.asarray(packed)
        flat, outputs = packed[: self._obs_size], core.unpack_step(packed)
        self._last = flat
        info = self._info(outputs)
        obs = self._format_obs(flat)
        reward = self._reward(obs, float(outputs["reward"]), info)
        if self.render_mode == "human":
            self.render()
        terminated, truncated = bool(outputs["terminated"]), bool(outputs["truncated"])
        if terminated or truncated:
            self._ended = "terminated" if terminated else "truncated"
        return obs, reward, terminated, truncated, info

    def _reward(self, obs, core_reward: float, info: dict) -> float:
        return core_reward

    @property
    def state(self) -> core.EnvState:
        """The current core state (on the device)."""
        return self._state

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array' to gymnasium.make")
            return None
        if self._state is None:
            raise RuntimeError(f"{type(self).__name__}.render called before reset()")
        if self._renderer is None:
            from jaxarm.envs.render import ArmRenderer

            self._renderer = ArmRenderer(self.robot, _reach_radius(self.robot),
                                         human=self.render_mode == "human")
        q = np.asarray(self._state.sim.q)
        target = np.asarray(self._state.target)
        return self._renderer.draw(q, target, distance=float(core.target_distance(self._last, self._slices)))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


GOAL_KWARGS = dict(ENV_KWARGS, action_weight=0.0, reward_type="dense")
GOAL_KWARGS_V1 = dict(ENV_KWARGS_V1, action_weight=0.0, reward_type="dense")
GOAL_CORE_KWARGS = {k: v for k, v in GOAL_KWARGS.items() if k != "reward_type"}
GOAL_CORE_KWARGS_V1 = {k: v for k, v in GOAL_KWARGS_V1.items() if k != "reward_type"}


class ReachGoalEnv(ReachEnv):
    """The reach task as a goal-conditioned env (``jaxarm/ReachGoal-v0``) for SB3's ``HerReplayBuffer``.

    Observation: ``Dict(observation=Box(2r+p+n+9), achieved_goal=Box(3), desired_goal=Box(3))``;
    ``observation`` is ``Reach-v0``'s flat observation, ``achieved_goal`` the tip, ``desired_goal``
    the target (float32). Everything else as ``Reach-v0``, plus ``reward_type``:

    * ``"dense"`` (default): ``-distance_weight * ||ag - dg|| - info["action_cost"]``
    * ``"sparse"``: ``-(||ag - dg|| >= success_threshold)`` minus the action cost.

    The step reward *is* ``compute_reward(obs["achieved_goal"], obs["desired_goal"], info)``
    (computed on the host from the float32 goals), so relabelled rewards equal real ones to
    the bit. ``action_weight`` defaults to 0 here because SB3's ``HerReplayBuffer`` passes
    empty infos unless ``copy_info_dict=True``; with ``action_weight > 0`` set
    ``copy_info_dict=True`` (``compute_reward`` raises otherwise).

    ## Version history
    * v0: first version (jaxarm 0.1).
    """

    _defaults = GOAL_CORE_KWARGS

    def __init__(self, robot: str | Path | Robot = "rrpr", render_mode: str | None = None, **kwargs):
        reward_type = kwargs.pop("reward_type", "dense")
        if not isinstance(reward_type, str) or reward_type not in ("dense", "sparse"):
            raise ArgumentError(f"{type(self).__name__}: reward_type={short_repr(reward_type)}; expected 'dense' or 'sparse'")
        self.reward_type = reward_type
        super().__init__(robot, render_mode, **kwargs)
        self._distance_weight = float(self.params.distance_weight)
        self._threshold = float(self.params.success_threshold)
        self._uses_action_cost = float(self.params.action_weight) > 0.0
        self._penalty = bool(self.params.divergence_penalty)
        if self._penalty:  # worst_reward for this reward type (core.worst_reward is the dense one)
            cost = float(self.params.action_weight) * self.robot.dof
            self._distance_bound = float(self.params.distance_bound)
            self._worst = -(self._distance_weight * self._distance_bound if reward_type == "dense" else 1.0) - cost

    def _make_observation_space(self):
        low, high = self._obs_bounds()
        tip = self._slices["tip"]  # tip and target share their bounds
        goal = spaces.Box(low[tip], high[tip], dtype=np.float32)
        return spaces.Dict({
            "observation": spaces.Box(low, high, dtype=np.float32),
            "achieved_goal": goal,
            "desired_goal": goal,
        })

    def _format_obs(self, flat_obs):
        return core.goal_observation(flat_obs.astype(np.float32), self._slices)

    def _reward(self, obs, core_reward, info):
        return float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))

    def compute_reward(self, achieved_goal, desired_goal, info):
        """Reward for (batches of) goals: ``(..., 3)`` arrays -> ``(...)`` float64.

        ``info`` is one info dict or a sequence/array of them (SB3's HER passes an array).
        """
        try:
            ag = np.asarray(achieved_goal, dtype=np.float64)
            dg = np.asarray(desired_goal, dtype=np.float64)
        except (TypeError, ValueError):
            raise ArgumentError(f"ReachGoalEnv.compute_reward: achieved_goal = {short_repr(achieved_goal)}, "
                                f"desired_goal = {short_repr(desired_goal)}; expected numeric (..., 3) arrays") from None
        if ag.shape != dg.shape or ag.shape[-1:] != (3,):
            raise ArgumentError(f"ReachGoalEnv.compute_reward: achieved_goal has shape {ag.shape} and desired_goal "
                                f"shape {dg.shape}; expected the same shape (..., 3) (one 3-D goal per row)")
        d = ag - dg
        # Elementwise, not a reduction, so a batch and a single goal round identically.
        dist = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2])
        if self.reward_type == "dense":
            reward = -self._distance_weight * (np.minimum(dist, self._distance_bound) if self._penalty else dist)
        else:
            reward = -(dist >= self._threshold).astype(np.float64)
        if self._uses_action_cost:
            reward = reward - self._action_cost(info, reward.shape)
        if self._penalty:
            reward = np.where(self._diverged(info, reward.shape), self.params.horizon * self._worst,
                              np.maximum(reward, self._worst))
        return reward

    def _diverged(self, info, shape):
        """``info["diverged"]`` per goal; False where the infos do not carry it (SB3's HER without
        ``copy_info_dict=True`` passes empty dicts, so a relabelled diverged step loses its penalty)."""
        if isinstance(info, dict):
            return np.broadcast_to(np.asarray(info.get("diverged", False), dtype=bool), shape)
        flags = [bool(i.get("diverged", False)) if isinstance(i, dict) else False
                 for i in np.ravel(np.asarray(info, dtype=object))]
        return np.asarray(flags, dtype=bool).reshape(shape) if len(flags) == int(np.prod(shape)) \
            else np.zeros(shape, bool)

    def _action_cost(self, info, shape):
        try:
            if isinstance(info, dict):
                cost = np.asarray(info["action_cost"], dtype=np.float64)
            else:
                cost = np.array([i["action_cost"] for i in np.ravel(np.asarray(info, dtype=object))],
                                dtype=np.float64).reshape(shape)
        except (KeyError, TypeError) as err:
            raise ArgumentError(
                "ReachGoalEnv.compute_reward: action_weight > 0 needs info['action_cost'] for every goal "
                "(use HerReplayBuffer(copy_info_dict=True) or action_weight=0)"
            ) from err
        return cost


class ReachEnvV1(ReachEnv):
    """``jaxarm/Reach-v1``: ``jaxarm/Reach-v0`` whose divergence never pays (``ENV_KWARGS_V1``).

    ## Reward
    As v0, floored at ``worst = -distance_weight * 2 reach_bound - action_weight * n``; the step on
    which the simulated state diverges (which ends the episode) is rewarded ``horizon * worst``,
    so a diverging episode returns no more than any episode that does not diverge
    (``jaxarm.envs.core``, "Divergence penalty"). ``divergence_penalty=False`` gives v0's reward.

    ## Version history
    * v1: the divergence penalty.
    * v0: first version (jaxarm 0.1).
    """

    _defaults = ENV_KWARGS_V1


class ReachGoalEnvV1(ReachGoalEnv):
    """``jaxarm/ReachGoal-v1``: ``jaxarm/ReachGoal-v0`` with ``jaxarm/Reach-v1``'s divergence penalty.

    ``compute_reward`` floors the reward at the worst step reward of its ``reward_type``
    (dense: ``-distance_weight * 2 reach_bound - action cost``; sparse: ``-1 - action cost``) and
    gives ``horizon * worst`` where ``info["diverged"]``; infos without the key (SB3's
    ``HerReplayBuffer`` unless ``copy_info_dict=True``) count as not diverged.

    ## Version history
    * v1: the divergence penalty.
    * v0: first version (jaxarm 0.1).
    """

    _defaults = GOAL_CORE_KWARGS_V1
