"""A stable-baselines3 ``VecEnv`` over the JAX-batched reach envs (``jaxarm.envs.sb3``).

``JaxVecEnv(num_envs, env_id="jaxarm/Reach-v0", **env_kwargs)`` behaves like
``DummyVecEnv([lambda: gymnasium.make(env_id, **env_kwargs)] * num_envs)`` -- same
observations, float32 rewards, bool dones, and infos carrying ``TimeLimit.truncated``
(``truncated and not terminated``) and, for an env whose episode ended,
``terminal_observation`` (its last observation; the returned one is already the next
episode's, SB3's same-step autoreset) -- but steps the whole batch in one jitted call with
one device->host transfer. Seeds follow ``VecEnv.seed``: env ``i`` gets ``seed + i``.

``env_method``/``get_attr`` are answered by one never-stepped single env of the same
configuration (enough for ``compute_reward``, which SB3's ``HerReplayBuffer`` calls).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from jaxarm._optional import optional_dependency

with optional_dependency("rl", "jaxarm.envs.sb3 (the stable-baselines3 VecEnv)"):
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from jaxarm.envs import core
from jaxarm.errors import ArgumentError, short_repr
from jaxarm.envs.reach import ReachEnv, ReachEnvV1, ReachGoalEnv, ReachGoalEnvV1
from jaxarm.envs.vector import JaxBatch, seeds_for

__all__ = ["JaxVecEnv", "ENV_CLASSES"]

ENV_CLASSES = {"jaxarm/Reach-v0": ReachEnv, "jaxarm/ReachGoal-v0": ReachGoalEnv,
               "jaxarm/Reach-v1": ReachEnvV1, "jaxarm/ReachGoal-v1": ReachGoalEnvV1}


class JaxVecEnv(VecEnv):
    """``num_envs`` reach envs batched in JAX, as an SB3 ``VecEnv``.

    Args:
        num_envs: batch size.
        env_id: one of ``ENV_CLASSES`` (``"jaxarm/Reach-v0"``, ``"jaxarm/Reach-v1"``, the goal envs).
        render_mode: None or ``"rgb_array"``.
        **env_kwargs: the env's kwargs (``robot=``, ``action_mode=``, ...).

    The configuration comes from ``gymnasium.make(env_id, **env_kwargs)`` (its unwrapped env, the
    never-stepped single env), so the batch is the registered env's task.
    """

    def __init__(self, num_envs: int, env_id: str = "jaxarm/Reach-v0", render_mode: str | None = None, **env_kwargs):
        if not isinstance(env_id, str) or env_id not in ENV_CLASSES:
            raise ArgumentError(f"JaxVecEnv: env_id={short_repr(env_id)}; expected one of {list(ENV_CLASSES)}")
        import gymnasium

        from jaxarm.envs import register_envs

        register_envs()
        own = sorted({"max_episode_steps", "disable_env_checker"} & set(env_kwargs))
        if own:  # gymnasium.make's own options: they would wrap the env, and the batch would ignore them
            raise TypeError(f"JaxVecEnv: {own} are options of gymnasium.make's wrappers, not of {env_id}; "
                            "the env's own horizon is `horizon`")
        self.env_id = env_id
        self.single_env = gymnasium.make(env_id, render_mode=render_mode, disable_env_checker=True,
                                         **env_kwargs).unwrapped
        self.batch = JaxBatch(num_envs, self.single_env.params)
        self._goal = isinstance(self.single_env, ReachGoalEnv)
        self._actions = None
        self._np_rng = np.random.default_rng()
        super().__init__(int(num_envs), self.single_env.observation_space, self.single_env.action_space)

    # --- formatting ---
    def _format(self, flat):
        flat = flat.astype(np.float32)
        if not self._goal:
            return flat
        return core.goal_observation(flat, self.batch.slices)

    def _single(self, obs, i):
        if self._goal:
            return {k: v[i].copy() for k, v in obs.items()}
        return obs[i].copy()

    # --- VecEnv API ---
    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else self._seeds
        flat = self.batch.reset(seeds_for(seeds, self.num_envs, self._np_rng))
        self._reset_seeds()
        self._reset_options()
        obs = self._format(flat)
        for i in range(self.num_envs):
            d = float(self.batch.distance(flat[i]))
            self.reset_infos[i] = {"distance": d, "is_success": d < float(self.batch.params.success_threshold),
                                   "diverged": False}
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self.batch.check_actions(actions, "JaxVecEnv")

    def step_wait(self):
        if self.batch.states is None:
            raise RuntimeError("JaxVecEnv.step called before reset()")
        next_obs, final_flat, reward, terminated, truncated, info = self.batch.step(self._actions)
        final = self._format(final_flat)
        if self._goal:
            reward = self.single_env.compute_reward(final["achieved_goal"], final["desired_goal"], info)
        dones = terminated | truncated
        infos = []
        for i in range(self.num_envs):
            d = {"distance": float(info["distance"][i]), "is_success": bool(info["is_success"][i]),
                 "diverged": bool(info["diverged"][i]), "action_cost": float(info["action_cost"][i]),
                 "TimeLimit.truncated": bool(truncated[i] and not terminated[i])}
            if dones[i]:
                d["terminal_observation"] = self._single(final, i)
                r = float(self.batch.distance(next_obs[i]))
                self.reset_infos[i] = {"distance": r, "is_success": r < float(self.batch.params.success_threshold),
                                       "diverged": False}
            infos.append(d)
        return self._format(next_obs), np.asarray(reward, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.single_env.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        from jaxarm.envs.reach import _reach_radius
        from jaxarm.envs.render import ArmRenderer

        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        if getattr(self, "_renderer", None) is None:
            self._renderer = ArmRenderer(self.single_env.robot, _reach_radius(self.single_env.robot))
        q = np.asarray(self.batch.states.sim.q)
        t = np.asarray(self.batch.states.target)
        return [self._renderer.draw(q[i], t[i]) for i in range(self.num_envs)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.single_env, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"JaxVecEnv.set_attr({attr_name!r}): the batched envs share one configuration; "
                             "build a new JaxVecEnv with the changed kwargs")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        method = getattr(self.single_env, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
