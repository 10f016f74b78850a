"""What a gradient through the simulator costs, against its forward pass (docs/simulator.md,
"What gradients cost").

Times, in one process and float32: ``jax.grad`` of the summed squared final positions of
``vmap(rollout)`` against the forward pass, for ``dynamics="fast"`` and ``"reference"``; and 20
chained batched 4 x 4 products as a batched ``dot`` (with XLA:CPU's multi-threaded and
single-threaded Eigen) and as broadcast multiply-adds, the pattern the reference dynamics are made of.

    .venv/bin/python bench/gradient_cost.py [--robot planar2] [--batch 128] [--steps 80]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

import jaxarm
from jaxarm import sim
from jaxarm.structure import RobotStructure


def _time(fn, *args, repeats: int = 3):
    """(first call incl. compile [s], mean of ``repeats`` later calls [s])."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(fn(*args))
    return first, (time.perf_counter() - t0) / repeats


def rollout_rows(robot_name: str, batch: int, steps: int, dt: float = 5e-3):
    robot = jaxarm.load_robot(robot_name)
    q0 = jnp.asarray(jaxarm.sample_configurations(robot, batch, seed=0), jnp.float32)
    states = jax.vmap(lambda q: sim.init_state(robot, q))(q0)
    taus = jnp.full((batch, steps, robot.dof), 0.1, jnp.float32)
    rows = []
    for dynamics in ("fast", "reference"):
        structure = RobotStructure.of(robot) if dynamics == "fast" else None

        # The robot is an argument, as users pass it (a closed-over robot would be constant-folded).
        def loss(model, u, dynamics=dynamics, structure=structure):
            final = jax.vmap(lambda s, u_: sim.rollout(model, s, u_, dt, dynamics=dynamics, structure=structure)[0])
            return jnp.sum(final(states, u).q ** 2)

        for what, fn in (("forward", jax.jit(loss)), ("gradient", jax.jit(jax.grad(loss, argnums=1)))):
            first, per_call = _time(fn, robot, taus)
            rows.append((f"{robot_name} rollout, {dynamics}, {what}", first, per_call))
    return rows


def product_rows(batch: int, chain: int = 20):
    a = jnp.ones((batch, 4, 4), jnp.float32)

    def as_dot(x):
        for _ in range(chain):
            x = jnp.einsum("bij,bjk->bik", x, a) * 0.5
        return x

    def as_multiply_adds(x):
        for _ in range(chain):
            x = sum(x[..., :, j, None] * a[..., None, j, :] for j in range(4)) * 0.5
        return x

    cases = (("batched dot, multi-threaded Eigen (default)", jax.jit(as_dot)),
             ("batched dot, single-threaded Eigen", jax.jit(as_dot, compiler_options={"xla_cpu_multi_thread_eigen": False})),
             ("broadcast multiply-adds", jax.jit(as_multiply_adds)))
    return [(f"{chain} chained 4x4 products, batch {batch}: {name}", *_time(fn, a, repeats=200)) for name, fn in cases]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robot", default="planar2")
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--steps", type=int, default=80)
    args = parser.parse_args(argv)
    rows = rollout_rows(args.robot, args.batch, args.steps) + product_rows(args.batch)
    print(f"| case | first call [s] | per call [ms] |\n|---|---:|---:|")
    for name, first, per_call in rows:
        print(f"| {name} | {first:.1f} | {per_call * 1e3:.2f} |")


if __name__ == "__main__":
    main()
