"""How often a reach env's simulated arm diverges (non-finite state) under random actions.

    python scripts/env_divergence.py --robot panda            # PD and torque mode, 256 episodes each

Per action mode and kind of action (uniform in [-1, 1]; a random sign per joint and step;
one random sign per joint held for the episode): episodes of ``horizon`` control steps from the
env's own reset, and how many ended by divergence. Float32, the users' dtype.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np


def divergence_counts(robot: str, action_mode: str, n_envs: int, horizon: int, seed: int = 0) -> dict:
    from jaxarm.envs.sb3 import JaxVecEnv

    env = JaxVecEnv(n_envs, "jaxarm/Reach-v0", robot=robot, action_mode=action_mode, horizon=horizon)
    dof = env.action_space.shape[0]
    rng = np.random.default_rng(seed)
    kinds = {
        "uniform": lambda held: rng.uniform(-1.0, 1.0, (n_envs, dof)),
        "random sign": lambda held: np.sign(rng.uniform(-1.0, 1.0, (n_envs, dof))),
        "held sign": lambda held: held,
    }
    out = {}
    for kind, action in kinds.items():
        env.seed(seed + 1)
        env.reset()
        held = np.sign(rng.uniform(-1.0, 1.0, (n_envs, dof)))
        diverged = np.zeros(n_envs, bool)
        ended = np.zeros(n_envs, bool)
        for _ in range(horizon):
            _, _, dones, infos = env.step(action(held))
            for i in np.flatnonzero(dones & ~ended):
                diverged[i] = infos[i]["diverged"]
            ended |= dones
        out[kind] = int(diverged.sum())
    env.close()
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="panda")
    parser.add_argument("--modes", nargs="+", default=["pd", "torque"])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--horizon", type=int, default=50)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")  # the envs' own warnings (e.g. joint ranges) are not the point here
    print(f"| {args.robot}: action mode | uniform | random sign | held sign |  (diverged of {args.envs} episodes of {args.horizon} steps)")
    print("|---|---:|---:|---:|")
    for mode in args.modes:
        counts = divergence_counts(args.robot, mode, args.envs, args.horizon)
        print(f"| {mode} | " + " | ".join(str(counts[k]) for k in ("uniform", "random sign", "held sign")) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
