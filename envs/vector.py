"""Native JAX-batched Gymnasium vector envs (the ``vector_entry_point`` of the reach envs).

``gymnasium.make_vec("jaxarm/Reach-v0", num_envs=N)`` returns a ``ReachVectorEnv`` (``Reach-v1``: a
``ReachVectorEnvV1``; the goal envs likewise): the
whole batch advances in one jitted call (vmap of ``core.step`` plus the autoreset) and one
device->host transfer per step. Autoreset is ``AutoresetMode.SAME_STEP``: an env whose
episode ended in this step is reset inside the same call, with ``jnp.where`` on fixed
shapes (every env's reset is computed and selected by mask, so the number of finished
episodes never changes a shape and the step never recompiles, unlike
``gymnasium.envs.functional_jax_env``'s ``split(rng, reset_count)``).

Returned per step: ``obs`` of the *next* episode for envs that ended, ``infos`` a dict of
(N,) arrays -- ``distance``, ``is_success``, ``diverged``, ``action_cost`` of this step
(each with its ``_key`` mask, all True) -- and, when some env ended, ``final_obs`` (an
(N,) object array, ``None`` where the env did not end, as ``SyncVectorEnv`` builds it),
``final_info`` (the same four arrays, masked to the ended envs) and their masks.

Seeds follow ``SyncVectorEnv`` / ``DummyVecEnv``: ``reset(seed=s)`` seeds env ``i`` with
``s + i``, and env ``i``'s key stream is the one ``ReachEnv.reset(seed=s + i)`` uses, so a
batch reproduces single envs step for step.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm._optional import optional_dependency

with optional_dependency("envs", "jaxarm.envs.vector"):
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode, VectorEnv
    from gymnasium.vector.utils import batch_space

from jaxarm import sim
from jaxarm.envs import core
from jaxarm.errors import ArgumentError
from jaxarm.envs.reach import ReachEnv, ReachEnvV1, ReachGoalEnv, ReachGoalEnvV1
from jaxarm.robot import Robot

__all__ = ["JaxBatch", "ReachVectorEnv", "ReachGoalVectorEnv", "ReachVectorEnvV1", "ReachGoalVectorEnvV1",
           "TRACE_COUNTS", "INFO_KEYS"]

INFO_KEYS = core.INFO_KEYS
# Incremented at trace time (a Python side effect runs only when JAX traces), so tests can
# assert that stepping never retraces.
TRACE_COUNTS = {"batch_reset": 0, "batch_step": 0}


def _batch_reset(keys, params):
    TRACE_COUNTS["batch_reset"] += 1
    split = jax.vmap(jax.random.split)(keys)  # (N, 2, 2): the same split ReachEnv.reset does
    obs, states = jax.vmap(core.reset, in_axes=(0, None))(split[:, 1], params)
    return split[:, 0], states, obs


def _batch_step(keys, states, actions, params):
    TRACE_COUNTS["batch_step"] += 1
    obs, nxt, reward, terminated, truncated, info = jax.vmap(core.step, in_axes=(0, 0, None))(states, actions, params)
    keys, states, next_obs = core.autoreset(keys, terminated | truncated, nxt, obs,
                                       lambda k: jax.vmap(core.reset, in_axes=(0, None))(k, params))
    return keys, states, jnp.concatenate([next_obs, core.pack_step(obs, reward, terminated, truncated, info)], axis=1)


class JaxBatch:
    """N reach envs on the device: the state, per-env keys and two functions jitted once.

    Shared by the Gymnasium ``ReachVectorEnv`` and the SB3 ``JaxVecEnv``.

    Args:
        num_envs: batch size N.
        params: the task (``core.EnvParams``).
    """

    def __init__(self, num_envs: int, params: core.EnvParams):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ArgumentError(f"num_envs={num_envs!r}; expected a positive int")
        self.num_envs = int(num_envs)
        self.params = params
        self.obs_size = core.observation_size(params.robot)
        self.slices = core.observation_slices(params.robot)
        self._reset = jax.jit(_batch_reset)
        self._step = jax.jit(_batch_step, compiler_options=sim.FAST_MATH)
        self.keys = None
        self.states = None

    def reset(self, seeds) -> np.ndarray:
        """Reset every env; ``seeds``: (N,) ints. Returns (N, obs_size) float array."""
        keys = jnp.stack([jax.random.PRNGKey(int(s)) for s in seeds])
        self.keys, self.states, obs = self._reset(keys, self.params)
        return np.asarray(obs)

    def step(self, actions: np.ndarray):
        """Step all envs (with autoreset). Returns numpy (next_obs, final_obs, reward, terminated, truncated, info)."""
        self.keys, self.states, packed = self._step(self.keys, self.states,
                                                    jnp.asarray(actions, dtype=self.params.robot.mass.dtype), self.params)
        packed = np.array(packed)  # the one device->host transfer (a writeable copy: SB3 edits rewards in place)
        m = self.obs_size
        next_obs, final_obs, out = packed[:, :m], packed[:, m:2 * m], core.unpack_step(packed)
        info = {k: out[k] for k in INFO_KEYS}
        return next_obs, final_obs, out["reward"], out["terminated"], out["truncated"], info

    def distance(self, flat: np.ndarray) -> np.ndarray:
        """(...) tip-target distances [m] of (..., obs_size) flat observations."""
        return core.target_distance(flat, self.slices)

    def check_actions(self, actions, name: str) -> np.ndarray:
        n = self.params.robot.dof
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ArgumentError(f"{name}.step: actions are not numeric; expected shape ({self.num_envs}, {n})") from None
        if a.shape != (self.num_envs, n):
            raise ArgumentError(f"{name}.step: actions have shape {a.shape}; expected ({self.num_envs}, {n})")
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1)).tolist()
            raise ArgumentError(f"{name}.step: actions of envs {bad} contain NaN or inf; expected finite values in [-1, 1]")
        return a


def seeds_for(seed, num_envs: int, rng: np.random.Generator) -> list[int]:
    """Per-env seeds: ``seed + i`` for an int, a list as given, fresh draws for None."""
    if seed is None:
        return [int(s) for s in rng.integers(2**31 - 1, size=num_envs)]
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(num_envs)]
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ArgumentError(f"seed has {len(seeds)} entries; expected {num_envs} (one per env) or an int")
    return [int(s) if s is not None else int(rng.integers(2**31 - 1)) for s in seeds]


class ReachVectorEnv(VectorEnv):
    """``num_envs`` copies of ``jaxarm/Reach-v0`` batched in JAX (same kwargs as ``ReachEnv``)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": ["rgb_array"], "render_fps": 50}
    _single_cls = ReachEnv

    def __init__(self, num_envs: int, robot: str | Path | Robot = "rrpr", render_mode: str | None = None, **kwargs):
        # One single env (never stepped) supplies validation, spaces, compute_reward and rendering.
        self.single_env = self._single_cls(robot, render_mode=render_mode, **kwargs)
        self.batch = JaxBatch(num_envs, self.single_env.params)
        self.num_envs = self.batch.num_envs
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=self.single_env.metadata["render_fps"])
        self.single_observation_space = self.single_env.observation_space
        self.single_action_space = self.single_env.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._np_rng = np.random.default_rng()

    def _format(self, flat: np.ndarray):
        return flat.astype(np.float32)

    def _rewards(self, final_obs, core_reward, info):
        return core_reward.astype(np.float64)

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self._np_rng = np.random.default_rng(seed if isinstance(seed, (int, np.integer)) else None)
        obs = self.batch.reset(seeds_for(seed, self.num_envs, self._np_rng))
        distance = self.batch.distance(obs)
        info = {"distance": distance, "is_success": distance < float(self.batch.params.success_threshold)}
        info.update({f"_{k}": np.ones(self.num_envs, bool) for k in list(info)})
        return self._format(obs), info

    def step(self, actions):
        if self.batch.states is None:
            raise RuntimeError("ReachVectorEnv.step called before reset()")
        a = self.batch.check_actions(actions, type(self).__name__)
        next_obs, final_obs, reward, terminated, truncated, info = self.batch.step(a)
        final = self._format(final_obs)
        rewards = self._rewards(final, reward, info)
        infos: dict[str, Any] = dict(info)
        infos.update({f"_{k}": np.ones(self.num_envs, bool) for k in info})
        done = terminated | truncated
        if done.any():
            final_list = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_list[i] = self._single_obs(final, i)
            infos["final_obs"] = final_list
            infos["_final_obs"] = done.copy()
            final_info = {k: np.where(done, v, np.zeros_like(v)) for k, v in info.items()}
            final_info.update({f"_{k}": done.copy() for k in info})
            infos["final_info"] = final_info
            infos["_final_info"] = done.copy()
        return self._format(next_obs), rewards, terminated, truncated, infos

    def _single_obs(self, batch_obs, i):
        return batch_obs[i]

    def render(self):
        """Frames of every env (rgb_array) as a tuple of (H, W, 3) arrays."""
        if self.render_mode != "rgb_array":
            gym.logger.warn("ReachVectorEnv.render needs render_mode='rgb_array'")
            return None
        from jaxarm.envs.render import ArmRenderer
        from jaxarm.envs.reach import _reach_radius

        if getattr(self, "_renderer", None) is None:
            self._renderer = ArmRenderer(self.single_env.robot, _reach_radius(self.single_env.robot))
        q = np.asarray(self.batch.states.sim.q)
        t = np.asarray(self.batch.states.target)
        return tuple(self._renderer.draw(q[i], t[i]) for i in range(self.num_envs))

    def close_extras(self, **kwargs):
        self.single_env.close()


class ReachGoalVectorEnv(ReachVectorEnv):
    """``num_envs`` copies of ``jaxarm/ReachGoal-v0`` batched in JAX; Dict observations of (N, .) arrays."""

    _single_cls = ReachGoalEnv

    def _format(self, flat):
        return core.goal_observation(flat.astype(np.float32), self.batch.slices)

    def _single_obs(self, batch_obs, i):
        return {k: v[i] for k, v in batch_obs.items()}

    def _rewards(self, final_obs, core_reward, info):
        return self.single_env.compute_reward(final_obs["achieved_goal"], final_obs["desired_goal"], info)

    def compute_reward(self, achieved_goal, desired_goal, info):
        """Batched goal reward (``ReachGoalEnv.compute_reward``)."""
        return self.single_env.compute_reward(achieved_goal, desired_goal, info)


class ReachVectorEnvV1(ReachVectorEnv):
    """``num_envs`` copies of ``jaxarm/Reach-v1`` batched in JAX (same kwargs as ``ReachEnvV1``)."""

    _single_cls = ReachEnvV1


class ReachGoalVectorEnvV1(ReachGoalVectorEnv):
    """``num_envs`` copies of ``jaxarm/ReachGoal-v1`` batched in JAX (same kwargs as ``ReachGoalEnvV1``)."""

    _single_cls = ReachGoalEnvV1
