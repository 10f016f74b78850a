"""One arm, a long open-loop rollout, called the ways a user calls it, beside MuJoCo in one run.

Run from the repository root (tooling, not installed with the package)::

    python bench/single_arm.py                       # rrpr and panda, float32, 2 000 steps of 1 ms
    python bench/single_arm.py --models rrpr --steps 5000

The README's first example rolls one arm out with ``jaxarm.rollout``, whose default is the reference
dynamics (``dynamics="reference"``: the array route, ``jacfwd`` Christoffel symbols and a Cholesky
solve -- the path every other one is checked against), while ``jaxarm.Simulator`` and
``jaxarm.batched_rollout`` default to the row path. This script times, for one arm (batch 1) and the
robot an argument of the jitted function (traced, as a user's function of the robot has it):

* ``rollout (reference)`` -- ``jax.jit(lambda r, s, u: jaxarm.rollout(r, s, u, dt))``, the default;
* ``rollout (fast)`` -- the same with ``dynamics="fast"`` (the row path, nothing folded);
* ``Simulator`` -- ``jaxarm.Simulator(robot, dt=dt).rollout(robot, states, taus)`` with a batch of 1
  (the row path, the robot's structural zeros folded);
* ``MuJoCo`` -- ``mujoco.rollout.rollout`` of ``jaxarm.to_mjcf``'s model, one thread, one arm, the
  same dt and integrator, without joint ranges and ``frictionloss`` and with them (``MuJoCo+c``,
  its constraint solver); the ratio column is against the faster of the two.

Each: steps/s of the compiled call (best of ``--repeats`` after a warm-up), its compile time and the
ratio to MuJoCo. Semi-implicit Euler from a configuration inside the limits, the torques swinging
about its gravity torque (``_case``), the same for every call; the three jaxarm calls' final states
are compared (printed: the largest difference). Writes ``results.json`` and ``table.md`` to ``--out`` (default
``runs/bench_single_arm/``). Float32, JAX's default (this script does not turn x64 on).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxarm
from _timing import best_time
from jaxarm import sim
from simulator import bench_mujoco as batch_mujoco  # bench/simulator.py: the batched MuJoCo anchor

CALLS = ("rollout (reference)", "rollout (fast)", "Simulator")


def _jitted(call, robot, dt):
    """The jitted function of (robot, states, taus) for one labelled call; states (1, n), taus (T, 1, n)."""
    if call == "Simulator":
        simulator = jaxarm.Simulator(robot, dt=dt)
        return lambda r, s, u: simulator.rollout(r, s, u, keep_trajectory=False)[0]
    dynamics = "fast" if call == "rollout (fast)" else "reference"
    one = lambda r, s, u: jaxarm.rollout(r, jax.tree.map(lambda x: x[0], s), u[:, 0], dt, dynamics=dynamics)[0]
    return jax.jit(one)


def _case(robot, steps, dt):
    """(q0, taus): a configuration inside the limits and (T, n) torques swinging about its gravity
    torque, ``g(q0) (1 + 0.5 sin(2 pi t / 1 s))``, so that the arm keeps moving."""
    q0 = np.asarray(jaxarm.sample_configurations(robot, 1, seed=0)[0], np.float32)
    swing = 1.0 + 0.5 * np.sin(2 * np.pi * dt * np.arange(steps))
    taus = np.asarray(jaxarm.gravity_vector(robot, jnp.asarray(q0)))[None, :] * swing[:, None]
    return q0, taus.astype(np.float32)


def bench_jax(call, robot, steps, dt, repeats):
    q0, taus = _case(robot, steps, dt)
    states = sim.init_state(robot, jnp.asarray(q0)[None])
    taus = jnp.asarray(taus)[:, None]
    fn = _jitted(call, robot, dt)
    t0 = time.perf_counter()
    final = jax.block_until_ready(fn(robot, states, taus))
    compile_s = time.perf_counter() - t0
    seconds = best_time(lambda: fn(robot, states, taus), repeats)
    return dict(steps_per_s=steps / seconds, compile_s=compile_s, q_final=np.asarray(final.q).ravel().tolist(),
                diverged=bool(np.asarray(final.diverged).any()))


def bench_mujoco(robot, steps, dt, repeats, constraints):
    """steps/s of ``mujoco.rollout`` of one arm, one thread, the same start and torques (``_case``)."""
    _, taus = _case(robot, steps, dt)
    return batch_mujoco(robot, "semi_implicit_euler", 1, steps, dt, repeats, nthread=1, constraints=constraints,
                        control=taus[None])["steps_per_s"]


def _table(rows, meta):
    lines = [f"{meta['date']}; {meta['machine']}; JAX {meta['jax']}, MuJoCo {meta['mujoco']}; load average "
             f"{meta['load_before']} before, {meta['load_after']} after; one arm, {meta['steps']} steps of "
             f"{meta['dt']} s per call, float32, semi-implicit Euler, best of {meta['repeats']}.", "",
             f"Command: `{meta['command']}`", "",
             "| model | call | k steps/s | compile s | MuJoCo k/s | MuJoCo+c k/s | × best MuJoCo |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        best = max(r["mujoco_steps_per_s"], r["mujoco_constrained_steps_per_s"])
        lines.append(f"| {r['model']} | {r['call']} | {r['steps_per_s'] / 1e3:.1f} | {r['compile_s']:.1f} | "
                     f"{r['mujoco_steps_per_s'] / 1e3:.1f} | {r['mujoco_constrained_steps_per_s'] / 1e3:.1f} | "
                     f"{r['steps_per_s'] / best:.2f} |")
    lines += ["", "Largest difference of the final q between the jaxarm calls (float32 round-off, grown over the "
              "rollout): " + ", ".join(f"{k} {v:.1e}" for k, v in meta.get("final_q_spread", {}).items())]
    return "\n".join(lines) + "\n"


def _load():
    return os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["rrpr", "panda"])
    parser.add_argument("--calls", nargs="+", default=list(CALLS), choices=list(CALLS))
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--dt", type=float, default=1e-3)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", type=Path, default=Path("runs/bench_single_arm"))
    args = parser.parse_args(argv)
    if jax.config.jax_enable_x64:
        raise SystemExit("bench/single_arm.py times float32, JAX's default: run it without JAX_ENABLE_X64")
    import mujoco

    meta = dict(date=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                machine=f"{platform.machine()}, {os.cpu_count()} CPUs", jax=jax.__version__, mujoco=mujoco.__version__,
                load_before=f"{_load()[0]:.2f}", steps=args.steps, dt=args.dt, repeats=args.repeats,
                command=" ".join(["python bench/single_arm.py", *(argv if argv is not None else os.sys.argv[1:])]))
    rows = []
    for name in args.models:
        robot = jaxarm.load_robot(name)
        mj = bench_mujoco(robot, args.steps, args.dt, args.repeats, constraints=False)
        mj_c = bench_mujoco(robot, args.steps, args.dt, args.repeats, constraints=True)
        for call in args.calls:
            row = dict(model=name, call=call, **bench_jax(call, robot, args.steps, args.dt, args.repeats),
                       mujoco_steps_per_s=mj, mujoco_constrained_steps_per_s=mj_c)
            rows.append(row)
            print(f"{name:8s} {call:20s} {row['steps_per_s'] / 1e3:9.1f} k steps/s  compile {row['compile_s']:5.1f} s"
                  f"  x MuJoCo {row['steps_per_s'] / max(mj, mj_c):.2f}", flush=True)
        finals = [np.asarray(r["q_final"]) for r in rows if r["model"] == name]
        spread = max(float(np.max(np.abs(f - finals[0]))) for f in finals)
        meta.setdefault("final_q_spread", {})[name] = spread
        print(f"{name:8s} largest difference of the final q between the jaxarm calls: {spread:.2e}", flush=True)
    meta["load_after"] = f"{_load()[0]:.2f}"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(dict(meta=meta, rows=rows), indent=1))
    table = _table(rows, meta)
    (args.out / "table.md").write_text(table)
    print(table)
    return rows


if __name__ == "__main__":
    main()
