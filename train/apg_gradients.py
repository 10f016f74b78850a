"""How the simulator's gradients behave along a rollout: the sensitivity of the tip distance at
step t to the policy's weights, ``|d distance_t / d theta . v|`` for a random unit direction ``v``.

``python -m jaxarm.train.apg_gradients [--robot rrpr] [--steps 200] [--envs 64] [--cases pd torque torque_no_coulomb]``

One forward-mode pass (``jax.jvp`` through the whole rollout: the same Jacobian APG back-propagates,
one direction of it) gives the derivative for every step t at once, so growth with t is explosion
and decay is vanishing. Cases: ``pd`` and ``torque`` action modes with the model's friction and
joint limits, ``torque_no_coulomb`` (Coulomb friction off: its ``tanh``-smoothed sign is the
stiffest term), ``torque_no_limits`` (joint limits at +-inf: no limit springs). The policy is
APG's initial network with its last layer at unit gain (actions that vary with the observation,
as in early training). Prints the median and 90th percentile over envs per step, the share of
envs with a non-finite derivative, and the share pressed against a joint limit.
"""

from __future__ import annotations

import argparse
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm import sim

__all__ = ["sensitivities", "main", "CASES"]

CASES = ("pd", "torque", "torque_no_coulomb", "torque_no_limits")


def sensitivities(robot: str = "rrpr", case: str = "torque", steps: int = 200, n_envs: int = 64, seed: int = 0):
    """(steps, n_envs) ``d distance_t / d theta . v`` and (steps, n_envs) at-a-limit flags."""
    from jaxarm.train import _jax
    from jaxarm.train.apg import APG, DEFAULTS

    mode = "pd" if case == "pd" else "torque"
    config = {"env_kwargs": {"robot": robot, "action_mode": mode, "horizon": steps}, "algo_kwargs": dict(DEFAULTS),
              "n_envs": n_envs, "total_timesteps": n_envs * steps}
    agent = APG(config)
    params = agent.task.params
    if case == "torque_no_coulomb":
        params = dataclasses.replace(params, robot=params.robot.replace(coulomb=0.0 * params.robot.coulomb))
    if case == "torque_no_limits":
        params = dataclasses.replace(params, robot=params.robot.without_limits())
    task = _jax.BatchTask(params)
    k_net, k_env, k_dir = jax.random.split(jax.random.PRNGKey(seed), 3)
    sizes = [task.obs_size] + list(DEFAULTS["net_arch"]) + [task.act_size]
    actor = _jax.mlp_init(k_net, sizes, 1.0)
    keys = jax.random.split(k_env, n_envs)
    _, _, obs0 = task.reset_keys(keys)
    stats = _jax.obs_stats_update(_jax.obs_stats_init(task.obs_size), obs0)
    lo, hi = params.robot.q_lower, params.robot.q_upper

    def distances(actor):
        _, states, obs = task.reset_keys(keys)

        def body(carry, _):
            states, obs = carry
            obs, states, _, _, _, info = task.step_no_reset(states, agent.policy({"actor": actor, "obs_stats": stats}, obs))
            q = states.sim.q
            at_limit = jnp.any((q <= _jax.lead(lo, q)) | (q >= _jax.lead(hi, q)), axis=-1)
            return (states, obs), (info["distance"], at_limit)

        _, out = jax.lax.scan(body, (states, obs), None, length=steps)
        return out

    leaves, treedef = jax.tree.flatten(actor)
    dirs = [jax.random.normal(k, x.shape, x.dtype) for k, x in zip(jax.random.split(k_dir, len(leaves)), leaves)]
    norm = jnp.sqrt(sum(jnp.sum(d**2) for d in dirs))
    v = jax.tree.unflatten(treedef, [d / norm for d in dirs])
    def jvp(a, t):
        (_, at_limit), (dd, _) = jax.jvp(distances, (a,), (t,))
        return dd, at_limit

    dd, at_limit = jax.jit(jvp, compiler_options=sim.FAST_MATH)(actor, v)
    return np.asarray(dd), np.asarray(at_limit)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxarm.train.apg_gradients", description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="rrpr")
    parser.add_argument("--steps", type=int, default=200, help="control steps (50 Hz, 4 physics sub-steps each)")
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    args = parser.parse_args(argv)
    marks = [t for t in (1, 2, 5, 10, 20, 50, 100, 150, 200, 400) if t <= args.steps]
    print(f"|d distance_t / d theta . v| (median / p90 over {args.envs} envs), robot {args.robot}; "
          f"'nan' = share of envs with a non-finite derivative; 'limit' = share at a joint limit")
    print(f"{'case':18s} " + " ".join(f"{'t=' + str(t):>17s}" for t in marks))
    for case in args.cases:
        dd, lim = sensitivities(args.robot, case, args.steps, args.envs)
        cells = []
        for t in marks:
            row = np.abs(dd[t - 1])
            ok = np.isfinite(row)
            med = np.median(row[ok]) if ok.any() else np.nan
            p90 = np.percentile(row[ok], 90) if ok.any() else np.nan
            cells.append(f"{med:8.1e}/{p90:8.1e}")
        print(f"{case:18s} " + " ".join(cells))
        nan = [f"{np.mean(~np.isfinite(dd[t - 1])):.2f}" for t in marks]
        print(f"{'  nan / limit':18s} " + " ".join(f"{n:>8s}/{np.mean(lim[t - 1]):8.2f}" for n, t in zip(nan, marks)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
