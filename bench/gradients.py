"""Gradients through a batched rollout: what they cost against the forward rollout, old rule vs new.

Run from the repository root (tooling, not installed with the package)::

    python bench/gradients.py                                  # rrpr, puma560, panda, panda_urdf; B 256, 100 steps
    python bench/gradients.py --models rrpr panda_urdf --routes new --write docs/gradients.md

For each model, in one process and float32: ``Simulator(robot, dt).rollout(robot, states, taus,
keep_trajectory=False)`` (the robot an argument, its structure folded), the loss ``sum(final q)``:

* ``forward`` -- the loss itself;
* ``d/d q0`` -- ``jax.grad`` with respect to the initial positions (B, n);
* ``d/d mass`` -- with respect to the link masses (n,) (``robot.replace(mass=m)``);
* ``d/d actions`` -- with respect to every effort (T, B, n).

Each is one ``Simulator.jit`` program (the simulator's compiler options). Routes (``--routes``):

* ``new`` -- the library as it is: the fast route's own derivative (``jaxarm.sim._accel_rows_jvp``,
  the implicit-function rule over the maximal-coordinates inverse dynamics);
  with each step of the scan checkpointed (``jaxarm.simulator.CHECKPOINT_STEPS``);
* ``new-no-checkpoint`` -- the same rule, the step's intermediates stored for the reverse pass;
* ``old`` -- the rule the fast route had before, rebuilt here: the same fast forward, tangents from
  the reference route (``jax.jvp`` of ``jaxarm.sim._reference_acceleration``), no checkpoint.

Columns: the first call (trace + compile + one run) [s], the best of ``--repeats`` later calls [ms]
(rounds interleaved across routes and cases, so a load change hits all of them alike), and the
ratio of each gradient to the same route's forward. ``panda_urdf`` is example-robot-data's Panda
cut to its 7 joints (``tip_link="panda_hand"``, fingers locked), as ``tests/test_urdf.py`` loads it.

jaxsim (the peer of issue 33) is not a dependency: if ``import jaxsim`` fails the script says so and
times jaxarm alone. ``--write PATH`` writes the table and the command to a Markdown page.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import os
import platform
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxarm
from jaxarm import sim, simulator as simulator_module

CASES = ("forward", "d/d q0", "d/d mass", "d/d actions")
DT = 1e-3


def _cast(robot, dtype):
    return jax.tree.map(lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, robot)


def load(name: str):
    if name == "panda_urdf":
        from jaxarm.robot_data import example_robot_data_path

        path = example_robot_data_path("robots/panda_description/urdf/panda.urdf")
        return jaxarm.load_urdf(path, tip_link="panda_hand")
    return jaxarm.load_robot(name)


# ---- the previous derivative rule of the fast route, for the comparison -----------------------------
@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 7))
def _old_accel_rows(structure, robot, qs, vs, taus, w, zeta, formulation):
    return sim._accel_rows_value(structure, robot, qs, vs, taus, w, zeta, formulation)


@_old_accel_rows.defjvp
def _old_accel_rows_jvp(structure, formulation, primals, tangents):
    robot = primals[0]
    stacked = lambda r, q, v, u, w_, z_: sim._reference_acceleration(r, jnp.stack(q), jnp.stack(v), jnp.stack(u),
                                                                      w_, z_)
    primal, tangent = jax.jvp(stacked, primals, tangents)
    return tuple(primal[j] for j in range(robot.dof)), tuple(tangent[j] for j in range(robot.dof))


def _old_rule(structure, robot, qs, vs, taus, w, zeta, formulation=None):
    return _old_accel_rows(structure, robot, tuple(qs), tuple(vs), tuple(taus), w, zeta, formulation)


class _route:
    """Trace under the given rule (``sim.accel_rows`` is looked up when a program is traced)."""

    def __init__(self, name):
        self.name, self.saved = name, None

    def __enter__(self):
        self.saved = sim.accel_rows, simulator_module.CHECKPOINT_STEPS
        if self.name == "old":
            sim.accel_rows = _old_rule
        simulator_module.CHECKPOINT_STEPS = self.name == "new"

    def __exit__(self, *exc):
        sim.accel_rows, simulator_module.CHECKPOINT_STEPS = self.saved


def programs(robot, batch: int, steps: int):
    """(simulator, args, {case: jitted fn of args}) for one model."""
    simulator = jaxarm.Simulator(robot, dt=DT)
    dtype = robot.mass.dtype
    q0 = jnp.asarray(jaxarm.sample_configurations(robot, batch, seed=0), dtype)
    states = sim.init_state(robot, q0)
    taus = jnp.asarray(np.random.default_rng(0).normal(scale=0.1, size=(steps, batch, robot.dof)), dtype)

    def loss(q, mass, u):
        s = sim.SimState(q=q, qd=states.qd, t=states.t, diverged=states.diverged)
        final, _ = simulator.rollout(robot.replace(mass=mass), s, u, keep_trajectory=False)
        return jnp.sum(final.q)

    fns = {"forward": loss, "d/d q0": jax.grad(loss, 0), "d/d mass": jax.grad(loss, 1),
           "d/d actions": jax.grad(loss, 2)}
    return (q0, robot.mass, taus), fns, simulator


def run(models, routes, batch, steps, repeats):
    rows = []
    for name in models:
        robot = _cast(load(name), jnp.float32)
        args, fns, simulator = programs(robot, batch, steps)
        compiled, firsts, results = {}, {}, {}
        for route in routes:
            for case, fn in fns.items():
                if case == "forward" and route != routes[0]:
                    continue  # one forward program: the routes differ only in the derivative
                # a new function object per route: jit caches compiled programs by the function traced
                program = simulator.jit(lambda *a, fn=fn: fn(*a))
                with _route(route):
                    t0 = time.perf_counter()
                    results[route, case] = jax.block_until_ready(program(*args))
                    firsts[route, case] = time.perf_counter() - t0
                compiled[route, case] = program
                print(f"{name} {route} {case}: first call {firsts[route, case]:.1f} s", file=sys.stderr, flush=True)
        best = {key: float("inf") for key in compiled}
        for _ in range(repeats):  # interleaved rounds
            for key, program in compiled.items():
                t0 = time.perf_counter()
                jax.block_until_ready(program(*args))
                best[key] = min(best[key], time.perf_counter() - t0)
        forward = best[routes[0], "forward"]
        for (route, case), seconds in best.items():
            agree = ""
            if route != "new" and ("new", case) in results and case != "forward":
                a, b = np.asarray(results[route, case]), np.asarray(results["new", case])
                agree = f"{np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-30):.1e}"
            rows.append(dict(model=name, dof=robot.dof, route=route if case != "forward" else "-", case=case,
                             first_s=firsts[route, case], ms=seconds * 1e3, ratio=seconds / forward, agree=agree))
    return rows


def table(rows):
    lines = ["| model | DOF | case | route | first call [s] | per call [ms] | / forward | rel. diff. to new |",
             "|---|---:|---|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['model']} | {r['dof']} | {r['case']} | {r['route']} | {r['first_s']:.1f} | "
                     f"{r['ms']:.1f} | {r['ratio']:.1f} | {r['agree']} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["rrpr", "puma560", "panda", "panda_urdf"])
    parser.add_argument("--routes", nargs="+", default=["new", "old"], choices=["new", "new-no-checkpoint", "old"])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--write", default=None, help="write the table to this Markdown file")
    args = parser.parse_args(argv)
    try:
        import jaxsim  # noqa: F401
        peer = "jaxsim is importable but not timed by this script yet"
    except ImportError:
        peer = "jaxsim is not installed in this environment: jaxarm alone"
    print(peer, file=sys.stderr)
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    rows = []
    for model in args.models:  # the page is rewritten after each model, so a long run leaves its rows
        rows += run([model], args.routes, args.batch, args.steps, args.repeats)
        load_after = os.getloadavg()
        text = table(rows)
        print(text, flush=True)
        if args.write:
            command = "python bench/gradients.py " + " ".join(argv if argv is not None else sys.argv[1:])
            meta = (f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.node()}, "
                    f"{os.cpu_count()} CPUs, jax {jax.__version__}, load average {load_before[0]:.1f} before / "
                    f"{load_after[0]:.1f} after, {time.perf_counter() - t0:.0f} s in all; {peer}")
            with open(args.write, "w") as f:
                f.write(_PAGE.format(command=command, meta=meta, table=text, batch=args.batch, steps=args.steps))
    return rows


_PAGE = """# Gradients through rollouts

What a gradient through `jaxarm.Simulator.rollout` costs against the forward rollout: float32,
B = {batch} arms, {steps} steps of 1 ms, loss `sum(final q)`, each case one `Simulator.jit` program
with the robot an argument (its structure folded). `new` is the fast route's own derivative (the
implicit-function rule `d qdd = D^-1 (d rhs - d tau_id|qdd)` over the maximal-coordinates inverse
dynamics, `jaxarm.sim`); `old` the rule it replaced (the same forward, tangents from the reference
route). Rounds interleaved across routes and cases; per call is the best round. The machine is shared:
compare rows of one run, not runs.

Written by

    {command}

({meta})

{table}
"""

if __name__ == "__main__":
    main()
