"""Held-out evaluation: success rate and distance statistics on a fixed set of targets.

The held-out set is ``n_targets`` episodes whose reset keys come from seeds
``seed, seed + 1, ...`` (default 1_000_000..1_000_199): the same targets and initial states
for every policy and every action mode, since ``core.reset`` depends only on the key, the
robot and the noise settings. Training episodes draw their keys from a different stream.
An episode is a success when the tip is within ``success_threshold`` at its *last* step.
"""

from __future__ import annotations

import numpy as np

__all__ = ["evaluate", "HELD_OUT_SEED", "N_TARGETS", "random_policy", "sb3_policy", "summary"]

HELD_OUT_SEED = 1_000_000
N_TARGETS = 200


def summary(distances: np.ndarray, threshold: float) -> dict:
    d = np.asarray(distances, dtype=float)
    return {
        "success_rate": float(np.mean(d < threshold)),
        "n_targets": int(d.size),
        "distance_mean": float(np.mean(d)),
        "distance_median": float(np.median(d)),
        "distance_p90": float(np.percentile(d, 90)),
        "distance_max": float(np.max(d)),
        "threshold": float(threshold),
    }


def evaluate(policy, env_id: str, env_kwargs: dict, n_targets: int = N_TARGETS, seed: int = HELD_OUT_SEED,
             frames: bool = False) -> dict:
    """Run ``policy`` for one episode on each held-out target (batched).

    Args:
        policy: ``policy(obs, batch) -> (N, n) actions``; ``batch`` is the ``JaxBatch``.
        env_id, env_kwargs: the env.
        n_targets: episodes (one per target).
        seed: first held-out seed.

    Returns:
        ``summary`` dict plus ``distances`` (list) and ``seed``.
    """
    # Imported here: the jitted trainers read HELD_OUT_SEED and summary from this module, and
    # stable-baselines3 (with torch) takes ~3 s to import.
    from jaxarm.envs.sb3 import JaxVecEnv

    env = JaxVecEnv(n_targets, env_id, **env_kwargs)
    env.seed(seed)
    obs = env.reset()
    horizon = env.batch.params.horizon
    # Each episode's last info: at the horizon, or where the simulator diverged (the env then ends
    # the episode and auto-resets; the info holds the distance of the last finite state, the one
    # the in-jit evaluation of the jitted trainers keeps: train/_jax.py HeldOut).
    final = [None] * n_targets
    for _ in range(horizon):
        obs, _, dones, infos = env.step(np.asarray(policy(obs, env.batch)))
        for i in np.flatnonzero(dones):
            if final[i] is None:
                final[i] = infos[i]
    unfinished = [i for i, info in enumerate(final) if info is None]
    if unfinished:
        raise RuntimeError(f"evaluate: episodes {unfinished[:5]} did not end within the horizon ({horizon} steps)")
    distances = np.array([i["distance"] for i in final])
    out = summary(distances, float(env.batch.params.success_threshold))
    out.update(seed=int(seed), distances=distances.tolist(),
               diverged=int(sum(i["diverged"] for i in final)))
    env.close()
    return out


def random_policy(seed: int = 0):
    """Uniform actions in [-1, 1]^n."""
    rng = np.random.default_rng(seed)

    def policy(obs, batch):
        return rng.uniform(-1.0, 1.0, (batch.num_envs, batch.params.robot.dof))

    return policy


def sb3_policy(model):
    """An SB3 model's deterministic policy."""
    def policy(obs, batch):
        return model.predict(obs, deterministic=True)[0]

    return policy
