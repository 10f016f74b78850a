"""How often a reach env's simulated arm diverges (non-finite state) under random actions.

    python scripts/env_divergence.py --robot panda            # PD and torque mode, 256 episodes each

Per action mode and kind of action (uniform in [-1, 1]; a random sign per joint and step;
one random sign per joint held for the episode): episodes of ``horizon`` control steps from the
env's own reset, and how many ended by divergence. Float32, the users' dtype.

Then two facts behind them: the coupling ``D_jj (D^-1)_jj`` over 2 000 random configurations
(the factor by which scaling a joint's limit spring by ``D_jj`` instead of its effective inertia
``1 / (D^-1)_jj`` overstates its stiffness), and how many of 128 arms diverge under 1 s of
uniform random torques (held 20 ms each, at the effort limits' scale) with the joint limits
removed, at a 5 ms and a 1 ms step (``jaxarm.Simulator``, semi-implicit Euler).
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


def coupling(robot: str, n: int = 2000) -> tuple:
    """(median, max) per joint of ``D_jj (D^-1)_jj`` over ``n`` configurations of the joint ranges."""
    import jax
    import jax.numpy as jnp

    import jaxarm

    model = jaxarm.load_robot(robot)
    qs = jnp.asarray(jaxarm.sample_configurations(model, n, seed=0), model.mass.dtype)
    D = np.asarray(jax.vmap(lambda q: jaxarm.mass_matrix(model, q))(qs), np.float64)
    ratio = np.einsum("bii->bi", D) * np.einsum("bii->bi", np.linalg.inv(D))
    return np.median(ratio, axis=0), ratio.max(axis=0)


def diverged_without_limits(robot: str, dt: float, n_arms: int = 128, seconds: float = 1.0) -> int:
    """Arms of ``n_arms`` that diverge under random torques with the joint limits removed."""
    import jax
    import jax.numpy as jnp

    import jaxarm

    model = jaxarm.load_robot(robot)
    free = model.without_limits()
    rng = np.random.default_rng(0)
    held = int(round(0.02 / dt))
    u = rng.uniform(-1.0, 1.0, (int(round(seconds / 0.02)), n_arms, model.dof)) * np.asarray(model.effort_limit)
    taus = jnp.asarray(np.repeat(u, held, axis=0), model.mass.dtype)
    q0 = jnp.asarray(jaxarm.sample_configurations(model, n_arms, seed=1), model.mass.dtype)
    states = jax.vmap(lambda q: jaxarm.init_state(free, q))(q0)
    final, _ = jaxarm.Simulator(free, dt=dt).rollout(free, states, taus, keep_trajectory=False)
    return int(np.sum(np.asarray(final.diverged)))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="panda")
    parser.add_argument("--modes", nargs="*", default=["pd", "torque"])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--horizon", type=int, default=50)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")  # the envs' own warnings (e.g. joint ranges) are not the point here
    print(f"| {args.robot}: action mode | uniform | random sign | held sign |  (diverged of {args.envs} episodes of {args.horizon} steps)")
    print("|---|---:|---:|---:|")
    for mode in args.modes:
        counts = divergence_counts(args.robot, mode, args.envs, args.horizon)
        print(f"| {mode} | " + " | ".join(str(counts[k]) for k in ("uniform", "random sign", "held sign")) + " |", flush=True)
    median, largest = coupling(args.robot)
    print(f"\nD_jj (D^-1)_jj over 2000 configurations, per joint: median {np.round(median, 1).tolist()}, "
          f"max {np.round(largest, 1).tolist()}")
    for dt in (5e-3, 1e-3):
        print(f"random torques for 1 s, no joint limits, dt {dt * 1e3:g} ms: "
              f"{diverged_without_limits(args.robot, dt)} of 128 arms diverged", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
