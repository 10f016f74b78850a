"""The sysid simulations on the reference and the fast dynamics (a benchmark, not a test).

Run from the repository root::

    python bench/sysid_simulations.py                 # rrpr and puma560; a 20 s log at 200 Hz, RK4 x 4
    python bench/sysid_simulations.py --duration 60 --models rrpr

``jaxarm.sysid``'s simulations -- ``generate_data(method="simulate")`` (a synthetic log),
``closed_loop_log`` (what IDIM-IV simulates at every iteration) and ``free_simulation`` (the
held-out check) -- take ``dynamics="reference"`` (default) or ``"fast"``. For each, this times the
first call (trace, compile and run) and the best of ``--repeats`` further calls (run only), in
float64 as the ``jaxarm-sysid`` CLI computes, with the CLI's default simulation settings (RK4, 4
substeps), and prints the largest difference of the simulated positions between the two paths.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import jax
import numpy as np


def _timed(call, repeats):
    t0 = time.perf_counter()
    first = call()
    first_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - t0)
    return first, first_s, best


def _bench(name, duration, rate, repeats):
    import jaxarm
    from jaxarm.sysid import closed_loop_log, fit_to_limits, generate_data, random_fourier
    from jaxarm.sysid.estimators import free_simulation

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = jaxarm.load_robot(name)
    traj = fit_to_limits(robot, random_fourier(robot, 5, 10.0, seed=0), margin=0.1)
    sim = dict(integrator="rk4", substeps=4)
    rows, logs = [], {}
    for dynamics in ("reference", "fast"):
        log, first_s, run_s = _timed(lambda: generate_data(robot, traj, duration=duration, rate=rate, method="simulate",
                                                           dynamics=dynamics, **sim)[1], repeats)
        logs[dynamics] = log
        rows.append(("generate_data(method='simulate')", dynamics, first_s, run_s, log.q))
        heavier = robot.replace(mass=robot.mass * 1.1)
        loop, first_s, run_s = _timed(lambda: closed_loop_log(heavier, robot, traj, log.t, dynamics=dynamics, **sim),
                                      repeats)
        rows.append(("closed_loop_log (one IDIM-IV iteration)", dynamics, first_s, run_s, loop.q))
        d = logs["reference"]
        free, first_s, run_s = _timed(lambda: free_simulation(robot, d.t, d.q, d.qd, d.tau, horizon=50,
                                                              dynamics=dynamics, **sim), repeats)
        rows.append(("free_simulation (horizon 50)", dynamics, first_s, run_s, free))
    print(f"\n{name}: {len(logs['reference'].t)} samples ({duration:g} s at {rate:g} Hz), RK4 x 4, float64, "
          f"load {os.getloadavg()[0]:.2f}")
    print(f"| call | dynamics | first call s | run s | run x reference | max |q_fast - q_ref| |")
    print("|---|---|---:|---:|---:|---:|")
    by_call = {}
    for call, dynamics, first_s, run_s, q in rows:
        by_call.setdefault(call, {})[dynamics] = (first_s, run_s, np.asarray(q))
    for call, entries in by_call.items():
        ref_run, ref_q = entries["reference"][1], entries["reference"][2]
        for dynamics, (first_s, run_s, q) in entries.items():
            diff = float(np.max(np.abs(q - ref_q)))
            print(f"| {call} | {dynamics} | {first_s:.2f} | {run_s:.3f} | {ref_run / run_s:.1f} | {diff:.1e} |")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", nargs="+", default=["rrpr", "puma560"])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--rate", type=float, default=200.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    with jax.enable_x64(True):  # as jaxarm-sysid computes; scoped, nothing global changes
        for name in args.models:
            _bench(name, args.duration, args.rate, args.repeats)


if __name__ == "__main__":
    main()
