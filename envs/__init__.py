"""Gymnasium environments of jaxarm (installed as ``jaxarm.envs``; needs ``jaxarm[envs]``).

* ``jaxarm/Reach-v0`` -- ``jaxarm.envs.reach.ReachEnv``: put the tool tip on a 3-D target.
* ``jaxarm/ReachGoal-v0`` -- ``jaxarm.envs.reach.ReachGoalEnv``: the same task with
  Dict goal observations and ``compute_reward`` (SB3's ``HerReplayBuffer``).
* ``jaxarm/Reach-v1``, ``jaxarm/ReachGoal-v1`` -- ``ReachEnvV1``, ``ReachGoalEnvV1``: the same
  tasks where divergence never pays (``jaxarm.envs.core``, "Divergence penalty").

Both have a ``vector_entry_point`` (``jaxarm.envs.vector``): ``gymnasium.make_vec(id,
num_envs=N)`` returns one JAX-batched ``VectorEnv``. ``jaxarm.envs.sb3.JaxVecEnv`` is the
same batch as a stable-baselines3 ``VecEnv``. The pure task is ``jaxarm.envs.core`` (JAX only).

Registration (``docs/envs.md``, "Registration"): ``import jaxarm`` calls
``register_envs_lazily()``, which imports nothing heavy. If Gymnasium is already imported, the
ids are registered at once; if it is installed but not imported yet, they are registered right
after its import completes (a one-shot import hook, removed when it fires); if it is not
installed, nothing happens. So ``import jaxarm; gymnasium.make("jaxarm/Reach-v0")`` works and
``import jaxarm`` never imports Gymnasium. Gymnasium's own form
``gymnasium.make("jaxarm.envs:jaxarm/Reach-v0")`` imports this module first, which registers.
Gymnasium 1.x has no entry-point plugin mechanism (0.26-0.29's ``gymnasium.envs`` entry points
were removed in 1.0), hence the hook.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
import warnings

__all__ = ["register_envs", "register_envs_lazily", "ENV_IDS", "FLAT_ENV_IDS", "GOAL_ENV_IDS", "SPEC_OPTIONS"]

ENV_IDS = {
    "jaxarm/Reach-v0": ("jaxarm.envs.reach:ReachEnv", "jaxarm.envs.vector:ReachVectorEnv"),
    "jaxarm/ReachGoal-v0": ("jaxarm.envs.reach:ReachGoalEnv", "jaxarm.envs.vector:ReachGoalVectorEnv"),
    "jaxarm/Reach-v1": ("jaxarm.envs.reach:ReachEnvV1", "jaxarm.envs.vector:ReachVectorEnvV1"),
    "jaxarm/ReachGoal-v1": ("jaxarm.envs.reach:ReachGoalEnvV1", "jaxarm.envs.vector:ReachGoalVectorEnvV1"),
}
#: The ids with the flat observation (the jitted trainers' task) and the goal-conditioned ones.
FLAT_ENV_IDS = ("jaxarm/Reach-v0", "jaxarm/Reach-v1")
GOAL_ENV_IDS = ("jaxarm/ReachGoal-v0", "jaxarm/ReachGoal-v1")

#: Extra ``gymnasium.register`` options per id. ``gymnasium.make`` wraps an env in
#: ``PassiveEnvChecker`` and ``OrderEnforcing`` by default, and Gymnasium 1.x wrappers no longer
#: forward attributes, so a made goal env would hide ``compute_reward`` from tools that call it
#: on the made env (SB3's ``check_env``). The goal env is therefore made bare: it enforces
#: reset-before-step and reset-before-render itself (``RuntimeError``), and the tests run both
#: Gymnasium's and SB3's ``check_env`` on it. ``max_episode_steps`` or
#: ``disable_env_checker=False`` passed to ``make`` still add their wrappers (and hide it again).
SPEC_OPTIONS = {
    "jaxarm/ReachGoal-v0": {"order_enforce": False, "disable_env_checker": True},
    "jaxarm/ReachGoal-v1": {"order_enforce": False, "disable_env_checker": True},
}


def register_envs() -> None:
    """Register the jaxarm env ids with Gymnasium now (idempotent: registered ids are skipped).

    Raises:
        ModuleNotFoundError: Gymnasium is not installed (``pip install "jaxarm[envs]"``).
    """
    from jaxarm._optional import optional_dependency

    with optional_dependency("envs", "registering the jaxarm Gymnasium environments"):
        import gymnasium

    for env_id, (entry_point, vector_entry_point) in ENV_IDS.items():
        if env_id in gymnasium.registry:
            continue
        # No max_episode_steps: the env truncates itself after `horizon` steps (a kwarg), so
        # the single and the vector env share one horizon.
        gymnasium.register(id=env_id, entry_point=entry_point, vector_entry_point=vector_entry_point,
                           **SPEC_OPTIONS.get(env_id, {}))


class _RegisterAfterGymnasiumImport(importlib.abc.MetaPathFinder):
    """One-shot import hook: lets the import of ``gymnasium`` run, then calls ``register_envs``."""

    def find_spec(self, fullname, path, target=None):
        if fullname != "gymnasium":
            return None
        _remove_hook()
        spec = importlib.util.find_spec("gymnasium")  # the other finders; this one is gone
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        loader, exec_module = spec.loader, spec.loader.exec_module

        def exec_then_register(module):
            exec_module(module)
            del loader.exec_module  # the loader is gymnasium's own again
            try:
                register_envs()
            except Exception as err:  # never break the user's `import gymnasium`
                warnings.warn(f"jaxarm: registering the Gymnasium envs failed ({err!r}); "
                              "call jaxarm.envs.register_envs() to see why", RuntimeWarning, stacklevel=2)

        loader.exec_module = exec_then_register  # this spec's loader instance only
        return spec


def _remove_hook() -> None:
    sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, _RegisterAfterGymnasiumImport)]


def register_envs_lazily() -> None:
    """Register the env ids without importing Gymnasium (``import jaxarm`` calls this).

    Registers now if ``gymnasium`` is already imported, after its import if it is installed
    but not imported, and not at all if it is not installed.
    """
    if sys.modules.get("gymnasium") is not None:  # None: an import blocked on purpose
        register_envs()
    elif importlib.util.find_spec("gymnasium") is not None:  # a path lookup, no import
        _remove_hook()
        sys.meta_path.insert(0, _RegisterAfterGymnasiumImport())
