"""How often a reach env's simulated arm diverges (non-finite state) under random actions.

    python scripts/env_divergence.py                                   # Reach-v1: panda, ur5e, so101
    python scripts/env_divergence.py --env-id jaxarm/Reach-v0 --robots panda --no-extras   # v0, as before

Per robot, action mode and kind of action (uniform in [-1, 1]; a random sign per joint and step;
one random sign per joint held for the episode): ``--envs`` episodes of ``--horizon`` control steps
(4 sub-steps of 5 ms each, the env's default) from the env's own reset, and how many ended by
divergence. Float32, the users' dtype. Each cell is counted under three settings of the limits:

* ``as shipped``: the robot's joint ranges and the env's defaults (v1: velocity limits on);
* ``no joint ranges``: ``robot.without_limits()`` (no limit contact anywhere; the PD targets and
  the initial state are drawn in ``jaxarm.joint_ranges``' ranges for unbounded joints);
* ``no limits``: no joint ranges and ``velocity_limits=False`` (only friction and armature left).

Then (unless ``--no-extras``) two facts behind them: the coupling ``D_jj (D^-1)_jj`` over 2 000
random configurations (the factor by which scaling a joint's limit spring by ``D_jj`` instead of
its effective inertia ``1 / (D^-1)_jj`` overstates its stiffness), and how many of 128 arms diverge
under 1 s of uniform random torques (held 20 ms each, at the effort limits' scale) with the joint
limits removed, at a 5 ms and a 1 ms step (``jaxarm.Simulator`` with the env's integrator).
``--markdown`` prints one table (the one in docs/envs.md, "Stiff arms: Reach-v1").
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

PATTERNS = ("uniform", "random sign", "held sign")
SETTINGS = ("as shipped", "no joint ranges", "no limits")


def _robot(name: str, setting: str):
    import jaxarm

    robot = jaxarm.load_robot(name)
    return robot if setting == "as shipped" else robot.without_limits()


def divergence_counts(robot: str, action_mode: str, n_envs: int, horizon: int, seed: int = 0,
                      env_id: str = "jaxarm/Reach-v1", setting: str = "as shipped", **env_kwargs) -> dict:
    """{pattern: diverged episodes of ``n_envs``} for one robot, action mode and limits setting."""
    from jaxarm.envs.sb3 import JaxVecEnv

    if setting == "no limits":
        env_kwargs = dict(env_kwargs, velocity_limits=False)
    env = JaxVecEnv(n_envs, env_id, robot=_robot(robot, setting), action_mode=action_mode, horizon=horizon,
                    **env_kwargs)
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


def diverged_without_limits(robot: str, dt: float, n_arms: int = 128, seconds: float = 1.0,
                            integrator: str = "semi_implicit_euler", velocity_limits=None) -> int:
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
    options = {} if velocity_limits is None else {"velocity_limits": velocity_limits}
    sim = jaxarm.Simulator(free, dt=dt, integrator=integrator, **options)
    final, _ = sim.rollout(free, states, taus, keep_trajectory=False)
    return int(np.sum(np.asarray(final.diverged)))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env-id", default="jaxarm/Reach-v1")
    parser.add_argument("--robots", nargs="*", default=["panda", "ur5e", "so101"])
    parser.add_argument("--robot", help="one robot (the script's earlier form; same as --robots NAME)")
    parser.add_argument("--modes", nargs="*", default=["pd", "torque"])
    parser.add_argument("--settings", nargs="*", default=list(SETTINGS), choices=SETTINGS)
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--horizon", type=int, default=50)
    parser.add_argument("--integrator", help="override the env's integrator")
    parser.add_argument("--markdown", action="store_true", help="one table (docs/envs.md), no extras")
    parser.add_argument("--no-extras", action="store_true", help="skip the coupling and free-arm facts")
    args = parser.parse_args(argv)
    robots = [args.robot] if args.robot else args.robots
    warnings.simplefilter("ignore")  # the envs' own warnings (e.g. joint ranges) are not the point here
    from jaxarm.envs.reach import env_defaults

    kwargs = {} if args.integrator is None else {"integrator": args.integrator}
    integrator = kwargs.get("integrator", env_defaults(args.env_id)["integrator"])
    print(f"{args.env_id}, integrator {integrator}: diverged of {args.envs} episodes of {args.horizon} steps "
          f"(4 x 5 ms sub-steps each), per action pattern ({' / '.join(PATTERNS)})\n")
    print("| robot | action mode | " + " | ".join(args.settings) + " |")
    print("|---|---|" + "---:|" * len(args.settings))
    start = time.perf_counter()
    total = 0
    for robot in robots:
        for mode in args.modes:
            cells = []
            for setting in args.settings:
                counts = divergence_counts(robot, mode, args.envs, args.horizon, env_id=args.env_id,
                                           setting=setting, **kwargs)
                total += sum(counts.values())
                cells.append(" / ".join(str(counts[k]) for k in PATTERNS))
            print(f"| {robot} | {mode} | " + " | ".join(cells) + " |", flush=True)
    print(f"\n{total} diverged episodes in all ({time.perf_counter() - start:.0f} s)")
    if args.markdown or args.no_extras:
        return 0
    for robot in robots:
        median, largest = coupling(robot)
        print(f"\n{robot}: D_jj (D^-1)_jj over 2000 configurations, per joint: median {np.round(median, 1).tolist()}, "
              f"max {np.round(largest, 1).tolist()}")
        for dt in (5e-3, 1e-3):
            print(f"{robot}: random torques for 1 s, no joint limits, {integrator}, dt {dt * 1e3:g} ms: "
                  f"{diverged_without_limits(robot, dt, integrator=integrator)} of 128 arms diverged", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
