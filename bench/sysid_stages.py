"""Wall time of the identification stages and of the shipped configs (a benchmark, not a test).

Run::

    python bench/sysid_stages.py [robot ...]            # stages, default rrpr puma560
    python bench/sysid_stages.py --configs [CONFIG ...]  # whole runs, default configs/sysid/*.yaml
    python bench/sysid_stages.py --solvers [CONFIG ...]  # consistent-fit solvers, default rrpr, puma560

Stages, per robot: regressor compilation + first evaluation, evaluation of 2000 samples once
compiled, base parameters, WLS, and the consistent fit with each solver (Levenberg-Marquardt
and whitened optax L-BFGS, 300 iterations at most). ``--configs`` runs ``jaxarm-sysid`` on each
config (into a temporary folder) and prints its wall time. ``--solvers`` builds the consistent
fit of each config exactly as ``jaxarm-sysid`` does (same data, filter, WLS weights, prior) and
runs it with our Levenberg-Marquardt (``lm``) and ``optimistix.LevenbergMarquardt``
(``optimistix_lm``), 1000 iterations at most, and ours with the chi^2 stop rule of
``jaxarm-sysid`` (``lm+chi2=TOL``: stop when 10 iterations in a row lower chi^2 by <= TOL), twice
each (the first call compiles): iterations, whether and how each stopped, final loss and its excess over numpy's
unconstrained least-squares bound, wall time cold and warm. Pin the cores to compare machines,
e.g. ``taskset -c 0,1 python bench/sysid_stages.py``; the load average is printed because
the figures are only comparable on a quiet machine.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
import warnings
from pathlib import Path


def _bench(name: str) -> dict:
    import jax
    import numpy as np

    import jaxarm
    from jaxarm.sysid import (
        base_parameters, fit_consistent, fit_to_limits, generate_data, least_squares,
        random_fourier, robot_to_theta, stacked_regressor)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = jaxarm.load_robot(name)
    traj = fit_to_limits(robot, random_fourier(robot, 5, 10.0, seed=0))
    data, _, _ = generate_data(robot, traj, duration=20.0, rate=100.0, torque_noise=0.01, seed=1)
    times = {}
    start = time.perf_counter()
    jax.block_until_ready(stacked_regressor(robot, data.q[:8], data.qd[:8], data.qdd[:8]))
    times["regressor compile"] = time.perf_counter() - start
    start = time.perf_counter()
    W = np.asarray(stacked_regressor(robot, data.q, data.qd, data.qdd))
    times[f"regressor {len(data)} samples"] = time.perf_counter() - start
    y = data.tau.reshape(-1)
    start = time.perf_counter()
    bp = base_parameters(robot, W)
    times["base parameters"] = time.perf_counter() - start
    start = time.perf_counter()
    ls = least_squares(bp.base_regressor(W), y, robot.dof, weighted=True)
    times["WLS"] = time.perf_counter() - start
    theta = np.asarray(robot_to_theta(robot))
    prior = theta * (1 + 0.3 * np.random.default_rng(0).uniform(-1, 1, theta.shape))
    for solver in ("lm", "lbfgs"):
        start = time.perf_counter()
        fit = fit_consistent(W, y, robot.dof, prior, projection=bp.projection, weights=1 / ls.joint_sigma,
                             steps=300, solver=solver)
        times[f"consistent fit, {solver} ({len(fit.history) - 1} it)"] = time.perf_counter() - start
    return times


def _configs(paths) -> dict:
    from jaxarm.sysid.pipeline import load_config, run

    times = {}
    for path in paths:
        with tempfile.TemporaryDirectory() as out:
            metrics = run(load_config(path), Path(out), progress=False)
        times[Path(path).name] = metrics["wall_time_s"]
    return times


def _chi2_tol(name: str):
    """``"lm+chi2"`` -> 1e-4 (jaxarm-sysid's default), ``"lm+chi2=1e-3"`` -> 1e-3, else None."""
    if "+chi2" not in name:
        return None
    return float(name.split("=", 1)[1]) if "=" in name else 1e-4


def _solvers(paths, steps: int = 1000, names=("lm", "optimistix_lm", "lm+chi2=1e-3", "lm+chi2=1e-4")) -> None:
    import numpy as np

    from jaxarm.sysid import pipeline
    from jaxarm.sysid.config import validate
    from jaxarm.sysid.estimators import fit_consistent, least_squares
    from jaxarm.sysid.regressor import base_parameters, stacked_regressor

    print(f"{'config':14s} {'solver':14s} {'iterations':>10s} {'stopped':20s} {'final loss':>12s} "
          f"{'chi^2 - bound':>14s} {'excess':>9s} {'cold s':>7s} {'warm s':>7s}")
    for path in paths:
        cfg = validate(pipeline.load_config(path), warn=lambda text: None)
        models = pipeline._models(cfg)
        data = pipeline._data(cfg, models.base, progress=False)
        train, _ = pipeline._prepare(data.train, cfg)
        robot = models.base
        W = np.asarray(stacked_regressor(robot, train.q, train.qd, train.qdd))
        y = train.tau.reshape(-1)
        bp = base_parameters(robot, W)
        ls = least_squares(np.asarray(bp.base_regressor(W)), y, robot.dof, weighted=True)
        w = np.tile(1 / ls.joint_sigma, len(train))
        Q, R = np.linalg.qr(W * w[:, None])
        c = Q.T @ (w * y)
        bound = np.sum((R @ np.linalg.lstsq(R, c, rcond=1e-13)[0] - c) ** 2) / np.sum((w * y) ** 2)
        for solver in names:
            seconds = []
            for _ in range(2):
                start = time.perf_counter()
                fit = fit_consistent(W, y, robot.dof, models.prior_theta, projection=bp.projection,
                                     weights=1 / ls.joint_sigma, steps=steps, solver=solver.split("+")[0],
                                     chi2_tol=_chi2_tol(solver))
                seconds.append(time.perf_counter() - start)
            conv, final = fit.convergence, fit.history[-1]
            rule = (f"converged at {conv.iteration}" if conv.converged else "budget ran out")
            chi2 = final * float(np.sum((w * y) ** 2))
            print(f"{Path(path).stem:14s} {solver:14s} {conv.iterations:10d} {rule:20s} {final:12.6e} "
                  f"{chi2 - bound * float(np.sum((w * y) ** 2)):14.3f} {(final - bound) / bound:9.2e} "
                  f"{seconds[0]:7.1f} {seconds[1]:7.1f}", flush=True)


def main(argv=None) -> int:
    import jax

    with jax.enable_x64(True):
        return _main(argv)


def _main(argv=None) -> int:
    args = list(argv if argv is not None else sys.argv[1:])
    if args and args[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"cores available: {cores}; load average (1 min) at start: {load:.2f}")
    if args and args[0] == "--solvers":
        _solvers(args[1:] or ["configs/sysid/rrpr.yaml", "configs/sysid/puma560.yaml"])
    elif args and args[0] == "--configs":
        paths = args[1:] or sorted(str(p) for p in Path("configs/sysid").glob("*.yaml"))
        for name, seconds in _configs(paths).items():
            print(f"{name:28s} {seconds:8.1f} s")
    else:
        for name in args or ["rrpr", "puma560"]:
            for stage, seconds in _bench(name).items():
                print(f"{name:10s} {stage:40s} {seconds:8.2f} s")
    if hasattr(os, "getloadavg"):
        print(f"load average (1 min) at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
