"""Throughput of the reach task's batched step as the jitted trainers run it (a benchmark script, not a test).

``python bench/task_steps.py [--robot rrpr] [--num-envs 1024] [--steps 25] [--repeats 5]``

For each action mode (torque, PD), in one run: a ``lax.scan`` of ``--steps`` autoresetting steps of
``--num-envs`` envs with uniform random actions (``jaxarm.train._jax.BatchTask``, what ``jax.PPO``
and ``jax.APG`` call inside their update), jitted with ``jaxarm.sim.FAST_MATH`` like the trainers;
and the action layer alone (``jaxarm.envs.core.effort`` vmapped over the envs). Reported: compile
seconds and env steps (or efforts) per second, best of ``--repeats`` after a warm-up. float32, the
trainers' dtype.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

import jaxarm
from _timing import best_time
from jaxarm.envs import core
from jaxarm.train._jax import BatchTask


def measure(robot, action_mode, num_envs, steps, repeats):
    params = core.make_params(robot, action_mode=action_mode, horizon=50)
    task = BatchTask(params)
    keys, states, _ = jax.jit(task.reset_keys)(jax.random.split(jax.random.PRNGKey(0), num_envs))

    def run(keys, states, key):
        def body(carry, k):
            keys_, states_ = carry
            actions = jax.random.uniform(k, (num_envs, robot.dof), minval=-1.0, maxval=1.0)
            keys_, states_, next_obs, _, reward, _, _, _ = task.step(keys_, states_, actions)
            # Consume the observations as the trainers do: unused, XLA would drop their kinematics.
            return (keys_, states_), reward.sum() + next_obs.sum()
        (keys, states), sums = jax.lax.scan(body, (keys, states), jax.random.split(key, steps))
        return keys, states, sums.sum()

    scan = jax.jit(run, compiler_options=jaxarm.sim.FAST_MATH)
    t0 = time.perf_counter()
    keys, states, _ = jax.block_until_ready(scan(keys, states, jax.random.PRNGKey(1)))
    compile_s = time.perf_counter() - t0
    step_s = best_time(lambda: scan(keys, states, jax.random.PRNGKey(2)), repeats)

    effort = jax.jit(jax.vmap(lambda s, a: core.effort(params, s, a)), compiler_options=jaxarm.sim.FAST_MATH)
    actions = jnp.zeros((num_envs, robot.dof), jnp.float32)
    jax.block_until_ready(effort(states.sim, actions))
    effort_s = best_time(lambda: effort(states.sim, actions), repeats)
    return dict(compile_s=compile_s, env_steps_per_s=num_envs * steps / step_s, efforts_per_s=num_envs / effort_s)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="rrpr")
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=25)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    robot = jaxarm.load_robot(args.robot)
    for mode in ("torque", "pd"):
        r = measure(robot, mode, args.num_envs, args.steps, args.repeats)
        print(f"{args.robot} {mode}: compile {r['compile_s']:.1f} s, {r['env_steps_per_s'] / 1e3:.0f} k env steps/s "
              f"(autoreset, {args.num_envs} envs, {args.steps}-step scans), effort alone "
              f"{r['efforts_per_s'] / 1e3:.0f} k/s", flush=True)


if __name__ == "__main__":
    main()
