"""The studies quoted in docs/sysid.md, as commands (tooling outside the library, not tests).

Run from the repository root, with jaxarm installed (``make venv``)::

    .venv/bin/python scripts/sysid_studies.py solvers   # consistent fit: LM vs whitened optax L-BFGS, two starts
    .venv/bin/python scripts/sysid_studies.py zscores [SEEDS] [DRAWS]   # PUMA 560: z-scores with and without the filter
    .venv/bin/python scripts/sysid_studies.py filters   # rrpr, PUMA 560: filter window vs bias and held-out RMSE

``solvers`` builds the noisy rrpr problem that ``tests/test_sysid_recovery.py`` used up to
2026-12-13 (20 s at 1 kHz, 1% torque noise, 1e-4 rad encoder noise, Savitzky-Golay 401/4, every
10th sample; the test and the shipped configs now use a 251 window) and prints,
per solver and start, the excess of the loss over numpy's unconstrained least-squares bound
after 10/30/100/300/1000 iterations, the time for 1000 and the base-parameter error in
standard-error units.

``zscores`` runs WLS on the ``puma560.yaml`` data for ``SEEDS`` noise seeds (default 6) with
(A) the noisy positions through the filter, (B) noise-free positions through the same filter
and (C) exact derivatives -- same torque noise in all three -- and prints the z-scores of
``fc1``, ``fv1`` and the largest over all base parameters; then, for ``DRAWS`` torque-noise draws
(default 200) with exact derivatives, the distribution of the largest |z|. If the encoder noise
through the filter biased ``fc1``, A would differ from C. (Window 401, the shipped value when
the study was made; ``filters`` is why it changed.)

``filters`` runs the shipped ``rrpr.yaml`` and ``puma560.yaml`` (seed 0, free simulation and
coverage off) with Savitzky-Golay windows 201, 251, 301 and 401 and prints, per window, the
filter's own bias (noise-free positions through the filter, in SE units), the largest |z| of
the seed-0 draw, the held-out torque RMSE over the noise floor and the largest relative error of
the well-excited parameters.
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np


def _load(name):
    import jaxarm

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return jaxarm.load_robot(name)


def _decimated(data, window, polyorder, decimate):
    from jaxarm.sysid import SysIdData, with_derivatives

    d = with_derivatives(data, window, polyorder, filter_torque=False)
    return SysIdData(t=d.t[::decimate], q=d.q[::decimate], tau=d.tau[::decimate],
                     qd=d.qd[::decimate], qdd=d.qdd[::decimate])


def solvers() -> None:
    from jaxarm.sysid import (
        base_parameters, fit_consistent, fit_to_limits, generate_data, least_squares, random_fourier,
        robot_to_theta, stacked_regressor)

    robot = _load("rrpr")
    traj = fit_to_limits(robot, random_fourier(robot, 5, 10.0, seed=0), margin=0.1)
    train, _, _ = generate_data(robot, traj, duration=20.0, rate=1000.0, encoder_noise=1e-4, torque_noise=0.01,
                                derivatives="none", seed=1)
    train = _decimated(train, 401, 4, 10)
    W = np.asarray(stacked_regressor(robot, train.q, train.qd, train.qdd))
    y = train.tau.reshape(-1)
    bp = base_parameters(robot, W)
    theta_true = np.asarray(robot_to_theta(robot))
    truth = np.asarray(bp.base(theta_true))
    ls = least_squares(bp.base_regressor(W), y, robot.dof, weighted=True)
    prior = theta_true * (1 + 0.3 * np.random.default_rng(7).uniform(-1, 1, theta_true.shape))
    w = np.tile(1 / ls.joint_sigma, W.shape[0] // robot.dof)
    Q, R = np.linalg.qr(W * w[:, None])
    c = Q.T @ (w * y)
    bound = np.sum((R @ np.linalg.lstsq(R, c, rcond=1e-13)[0] - c) ** 2) / np.sum((w * y) ** 2)
    print(f"rrpr, {len(train)} samples, {bp.count} base parameters; WLS base error / SE (norm) "
          f"{np.linalg.norm((ls.theta - truth) / ls.std):.4f}")
    checkpoints = (10, 30, 100, 300, 1000)
    print("solver  start           excess after " + " ".join(f"{k:>8d}" for k in checkpoints) + "   time   error/SE")
    for solver in ("lm", "lbfgs"):
        for start, init in (("prior", prior), ("projected LS", None)):
            t0 = time.perf_counter()
            fit = fit_consistent(W, y, robot.dof, prior, projection=bp.projection, weights=1 / ls.joint_sigma,
                                 init_theta=init, steps=1000, solver=solver)
            seconds = time.perf_counter() - t0
            h = fit.history
            excess = [(h[min(k, len(h) - 1)] - bound) / bound for k in checkpoints]
            z = np.linalg.norm((np.asarray(bp.base(fit.theta)) - truth) / ls.std)
            print(f"{solver:7s} {start:15s} {'':13s}" + " ".join(f"{e:8.1e}" for e in excess)
                  + f" {seconds:6.1f} s {z:8.4f}")


def zscores(seeds: int = 6, draws: int = 200) -> None:
    from jaxarm.sysid import (
        SysIdData, base_parameters, fit_to_limits, generate_data, least_squares, random_fourier,
        robot_to_theta, stacked_regressor)

    window, polyorder, decimate, half = 401, 4, 10, 200
    robot = _load("puma560")
    traj = fit_to_limits(robot, random_fourier(robot, 5, 10.0, seed=0), margin=0.1)
    _, clean, _ = generate_data(robot, traj, duration=20.0, rate=1000.0, seed=0)
    kept = slice(half, len(clean) - half)
    W_exact = np.asarray(stacked_regressor(robot, clean.q[kept][::decimate], clean.qd[kept][::decimate],
                                           clean.qdd[kept][::decimate]))
    f = _decimated(SysIdData(t=clean.t, q=clean.q, tau=clean.tau), window, polyorder, decimate)
    W_clean_filtered = np.asarray(stacked_regressor(robot, f.q, f.qd, f.qdd))
    bp = base_parameters(robot, W_exact)
    truth = np.asarray(bp.base(robot_to_theta(robot)))
    labels = list(bp.labels)
    fc1, fv1 = labels.index("fc1"), labels.index("fv1")
    print("noise seed: z(fc1) A/B/C | z(fv1) A/B/C | max|z| A/B/C | rms z A/B/C")
    for seed in range(seeds):
        noisy, _, _ = generate_data(robot, traj, duration=20.0, rate=1000.0, encoder_noise=1e-4, torque_noise=0.01,
                                    derivatives="none", seed=seed)
        y = noisy.tau[kept][::decimate].reshape(-1)
        a = _decimated(noisy, window, polyorder, decimate)
        W_noisy = np.asarray(stacked_regressor(robot, a.q, a.qd, a.qdd))
        zs = []
        for W in (W_noisy, W_clean_filtered, W_exact):
            ls = least_squares(bp.base_regressor(W), y, robot.dof, weighted=True)
            zs.append((ls.theta - truth) / ls.std)
        cols = lambda g: "/".join(g(z) for z in zs)
        print(f"{seed}: {cols(lambda z: f'{z[fc1]:+.2f}')} | {cols(lambda z: f'{z[fv1]:+.2f}')} | "
              f"{cols(lambda z: f'{np.abs(z).max():.2f}')} | {cols(lambda z: f'{np.sqrt(np.mean(z**2)):.2f}')}")
    tau_std = 0.01 * np.sqrt(np.mean(clean.tau**2, axis=0))
    y0 = clean.tau[kept][::decimate]
    zs = []
    for draw in range(draws):
        rng = np.random.default_rng(1000 + draw)
        y = (y0 + tau_std[None, :] * rng.standard_normal(y0.shape)).reshape(-1)
        ls = least_squares(bp.base_regressor(W_exact), y, robot.dof, weighted=True)
        zs.append((ls.theta - truth) / ls.std)
    zs = np.array(zs)
    largest = np.abs(zs).max(axis=1)
    print(f"{draws} torque-noise draws, exact derivatives: max|z| over {bp.count} base parameters: median "
          f"{np.median(largest):.2f}, 10/90% quantiles {np.quantile(largest, 0.1):.2f}/{np.quantile(largest, 0.9):.2f}, "
          f"fraction > 3: {np.mean(largest > 3):.2f}; z(fc1) mean {zs[:, fc1].mean():+.3f} spread {zs[:, fc1].std():.3f}; "
          f"spread of z over the {bp.count}: {zs.std(axis=0).min():.3f}..{zs.std(axis=0).max():.3f}")


def filters(windows=(201, 251, 301, 401)) -> None:
    from pathlib import Path
    import tempfile

    import yaml

    from jaxarm.sysid.pipeline import run

    configs = Path(__file__).resolve().parents[2] / "configs" / "sysid"
    print("config   window  filter bias [SE] (parameter)   max|z| seed 0   held-out RMSE / noise (max)   well-excited max rel. err")
    for name in ("rrpr", "puma560"):
        base = yaml.safe_load((configs / f"{name}.yaml").read_text())
        for window in windows:
            cfg = dict(base, free_simulation={"enabled": False})
            cfg.pop("coverage", None)
            cfg["data"] = dict(base["data"], filter=dict(base["data"]["filter"], window=int(window)))
            with tempfile.TemporaryDirectory() as folder:
                m = run(cfg, output=Path(folder), progress=False)
            rmse = max(m["rmse_over_noise"]["least squares"])
            print(f"{name:8s} {window:6d}  {m['filter_bias_max_z']:8.3f} ({m['filter_bias_worst']:18.18s})  "
                  f"{m['max_z']:12.2f}   {rmse:20.3f}          {m['max_rel_err_well_excited_ls']:10.4f}", flush=True)


def main(argv=None) -> int:
    import jax

    args = list(argv if argv is not None else sys.argv[1:])
    if not args or args[0] not in ("solvers", "zscores", "filters"):
        print(__doc__)
        return 2
    with jax.enable_x64(True):  # the studies compute in float64, as jaxarm-sysid does
        if args[0] == "solvers":
            solvers()
        elif args[0] == "filters":
            filters()
        else:
            zscores(*(int(a) for a in args[1:3]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
