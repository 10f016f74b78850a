"""The public physics functions called from Python outside any jit, as a notebook or a controls course
calls them (a benchmark script, not a test).

``python bench/eager_calls.py [--robots rrpr panda] [--repeats 20]``

For each function: the first call (tracing and compiling included) and the median of ``--repeats``
later calls with new states, as the functions are (each one jitted program), and the same calls under
``jax.disable_jit()`` -- op by op, what the functions were before they were jitted. float32 (JAX's
default, the users' dtype).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxarm

FUNCTIONS = {
    "mass_matrix": lambda r, q, qd: jaxarm.mass_matrix(r, q),
    "bias_force": lambda r, q, qd: jaxarm.bias_force(r, q, qd),
    "inverse_dynamics": lambda r, q, qd: jaxarm.inverse_dynamics(r, q, qd, qd),
    "forward_dynamics": lambda r, q, qd: jaxarm.forward_dynamics(r, q, qd, qd),
    "geometric_jacobian": lambda r, q, qd: jaxarm.geometric_jacobian(r, q),
}


def time_calls(fn, robot, states, repeats):
    """(first call [s], median of the later calls [s]), a new state each call."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(robot, *states[0]))
    first = time.perf_counter() - t0
    later = []
    for k in range(1, repeats + 1):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(robot, *states[k % len(states)]))
        later.append(time.perf_counter() - t0)
    return first, float(np.median(later))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=["rrpr", "panda"])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args(argv)
    print("| robot | function | jitted: first call | jitted: later calls | op by op: first call | op by op: later calls | ratio |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in args.robots:
        robot = jaxarm.load_robot(name)
        qs = jnp.asarray(jaxarm.sample_configurations(robot, 8, seed=0), robot.mass.dtype)
        states = [(q, 0.1 * q) for q in qs]
        for label, fn in FUNCTIONS.items():
            jit_first, jit_later = time_calls(fn, robot, states, args.repeats)
            with jax.disable_jit():
                eager_first, eager_later = time_calls(fn, robot, states, max(3, args.repeats // 5))
            print(f"| {name} | {label} | {jit_first:.2f} s | {jit_later * 1e3:.3f} ms | {eager_first:.2f} s "
                  f"| {eager_later * 1e3:.1f} ms | {eager_later / jit_later:.0f}x |", flush=True)


if __name__ == "__main__":
    main()
