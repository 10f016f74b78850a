"""Torque predictions of the published Panda models on Gaz et al.'s real log (a measurement, not a test).

Run::

    python bench/panda_published_models.py [DATA_DIR] [--gaz-exe EXE] [--out docs/panda-published-models.md]

``DATA_DIR`` (default ``<repo>/../shared/data/panda-gaz2019``) holds the excitation log that Gaz,
Cognetti, Oliva, Robuffo Giordano & De Luca (IEEE RA-L 2019) published in
``marcocognetti/FrankaEmikaPandaDynModel`` (``matlab/data/Exciting_Traj/Trajectory_1/rbt_log``):
``exciting_traj_{time,positions,velocity,torques}.txt``, one value per line, sample k joint j on
line 7 k + j. The log is GPL-3.0; this script reads it from there and copies nothing.

Models, each predicting the torque sensors' reading from the logged q, qd and a filtered qdd:

* ``panda``: the bundled model (supplementary Tables VIII/IX, p-hat), ``jaxarm.inverse_dynamics``
  with its own tanh friction (a refit of Gaz's sigmoid);
* ``panda + sigmoid``: the same rigid body, friction replaced by Gaz's sigmoid (what their paper
  validates, Table IV: N-E with p-hat);
* ``panda_gaz2019 + sigmoid``: Gaz et al.'s published code model, i.e. ``configs/sysid/models/panda_gaz2019.yaml``
  (their generated g, M as a jaxarm robot) plus ``panda_gaz2019_friction.yaml``;
* ``their compiled code`` (only with ``--gaz-exe``): the same model evaluated by their own C++
  (``M qdd + C qd + g + tau_f``). ``EXE`` reads lines of 14 numbers ``q_1..q_7 qd_1..qd_7`` on stdin
  and prints per line ``g`` (7), ``M`` (49, row-major), ``C qd`` (7), ``tau_f`` (7). Build it outside
  this repository from their ``cpp/panda_dyn_model_example/src/*.cpp`` and a small driver (their
  ``Eigen::Matrix7d``/``Vector7d`` need only element access); nothing of it belongs in this tree.

Time axis (the log's steps range from 0.7 to 8.8 ms; ``docs/panda-published-models.md`` reports
what the log holds). The timestamps are the host's, not the robot's: 1238 rows repeat the previous
row's q and qd exactly under a new timestamp, and between distinct rows the motion
``dq . qd / |qd|^2`` is an integer number of milliseconds (1 ms in 92 % of steps, 2 ms in 8 %, up to
16 ms) while the host's step jitters between 0.8 and 1.1 ms around it. So the robot sampled at 1 kHz
and the logger dropped and repeated samples. The tables use **robot time**: the repeats dropped,
every remaining sample placed on the robot's 1 kHz grid (step count = motion / (qd 1 ms), rounded;
where |qd| < 0.2 rad/s the host's step, rounded), the dropped grid points of qd filled by a cubic
spline, and a zero-phase Savitzky-Golay derivative (cubic, 201 samples = 201 ms, -3 dB near 6 Hz,
``scipy.signal.savgol_filter``, deriv=1) read at the samples. The excitation (5 harmonics of
0.075 Hz, a 1 Hz ramp at each end) has little above 1 Hz, while the logged qd is noisy: with 51 ms
the summed MSE of every model is about three times larger. A sensitivity table gives the whole-log
figures for 51, 101, 201 and 401 ms, and for 201 ms on **host time** (repeats dropped, qd
resampled onto a uniform 1 kHz grid by a cubic spline in host time, filtered the same way, the
derivative interpolated back to the sample times). Samples within half the longest window
(200 ms) of either end are left out of every error.

Errors: per joint, RMSE [N m] and MSE [N^2 m^2] of prediction - measurement, over the whole log,
its last 7 s, and three contiguous blocks of equal duration; the summed MSE over the 7 joints.
"""

from __future__ import annotations

import argparse
import datetime
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data" / "panda-gaz2019"
MODELS = REPO / "configs" / "sysid" / "models"
DOF = 7
RATE = 1000.0  # Hz, the Panda's control and logging rate (robot side)
SG_WINDOW, SG_ORDER = 201, 3  # 201 ms: -3 dB near 6 Hz; the trajectory's highest harmonic is 0.375 Hz
SENSITIVITY_WINDOWS = (51, 101, 401)
# Gaz et al., supplementary material Table IV (column p-hat): torque MSE on 10 validation trajectories
# of 10 s each, which are not published. Quoted, for context only.
QUOTED_MSE = [0.4068, 1.0282, 0.5951, 0.4231, 0.1749, 0.0403, 0.0267]


def read_log(folder: Path) -> dict:
    """(N,) time [s] and (N, 7) q [rad], qd [rad/s], tau [N m] from the one-value-per-line files.

    Raises:
        FileNotFoundError: a file is missing, named with the folder.
        ValueError: a 7-value file whose line count is not 7 times the number of timestamps.
    """
    names = dict(t="exciting_traj_time.txt", q="exciting_traj_positions.txt",
                 qd="exciting_traj_velocity.txt", tau="exciting_traj_torques.txt")
    log = {}
    for key, name in names.items():
        path = folder / name
        if not path.is_file():
            raise FileNotFoundError(f"{path}: missing; expected the Gaz et al. log files {sorted(names.values())}")
        log[key] = np.loadtxt(path, dtype=np.float64)
    count = log["t"].shape[0]
    for key in ("q", "qd", "tau"):
        if log[key].shape != (DOF * count,):
            raise ValueError(f"{folder / names[key]}: {log[key].shape[0]} values, expected 7 x {count} "
                             f"(one per line, 7 per timestamp)")
        log[key] = log[key].reshape(count, DOF)
    if not np.all(np.diff(log["t"]) > 0):
        raise ValueError(f"{folder / names['t']}: timestamps are not strictly increasing")
    return log


def drop_repeats(log: dict) -> tuple[dict, int, int]:
    """The log without rows whose q and qd equal the previous row's (a state read twice).

    Returns:
        the log, the number of rows dropped, and how many of those had a torque that differed from
        the previous row's in some joint (the torque channels are not read atomically with q, qd).
    """
    same = np.r_[False, np.all(np.diff(log["q"], axis=0) == 0, axis=1)
                 & np.all(np.diff(log["qd"], axis=0) == 0, axis=1)]
    torque_same = np.r_[False, np.all(np.diff(log["tau"], axis=0) == 0, axis=1)]
    return {k: v[~same] for k, v in log.items()}, int(same.sum()), int((same & ~torque_same).sum())


def robot_steps(log: dict, min_speed: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Whole robot periods between consecutive samples, and the unrounded estimate.

    The motion over a step divided by the mean velocity, ``dq . v / |v|^2`` with ``v`` the mean of the
    two logged velocities, in units of 1 / RATE; where ``|v| < min_speed`` the host's step instead.

    Returns:
        (N - 1,) int steps >= 1 and (N - 1,) float estimates.
    """
    dq = np.diff(log["q"], axis=0)
    v = 0.5 * (log["qd"][1:] + log["qd"][:-1])
    speed2 = np.sum(v * v, axis=1)
    moving = speed2 > min_speed ** 2
    estimate = np.where(moving, np.sum(dq * v, axis=1) / np.where(moving, speed2, 1.0) * RATE,
                        np.diff(log["t"]) * RATE)
    return np.maximum(1, np.rint(estimate)).astype(int), estimate


def accelerations(times: np.ndarray, qd: np.ndarray, grid_index: np.ndarray | None,
                  window: int = SG_WINDOW) -> np.ndarray:
    """(N, 7) qdd [rad/s^2]: zero-phase Savitzky-Golay derivative on a uniform 1 kHz grid.

    Args:
        times: (N,) sample times [s] (host time; used when ``grid_index`` is None).
        qd: (N, 7) logged velocities.
        grid_index: (N,) increasing integer robot periods of the samples, or None to resample qd in
            host time.
        window: Savitzky-Golay window [samples at 1 kHz], odd.
    """
    from scipy.interpolate import CubicSpline
    from scipy.signal import savgol_filter

    if grid_index is not None:
        grid = np.arange(grid_index[0], grid_index[-1] + 1)
        filled = CubicSpline(grid_index, qd, axis=0)(grid)
        qdd_grid = savgol_filter(filled, window, SG_ORDER, deriv=1, delta=1.0 / RATE, axis=0)
        return qdd_grid[grid_index - grid_index[0]]
    grid = np.arange(times[0], times[-1], 1.0 / RATE)
    filled = CubicSpline(times, qd, axis=0)(grid)
    qdd_grid = savgol_filter(filled, window, SG_ORDER, deriv=1, delta=1.0 / RATE, axis=0)
    return CubicSpline(grid, qdd_grid, axis=0)(times)


def load_friction(path: Path) -> dict:
    """phi1, phi2, phi3 (7,) each from a ``model: gaz_sigmoid`` friction file."""
    import yaml

    spec = yaml.safe_load(path.read_text())
    if not isinstance(spec, dict) or spec.get("model") != "gaz_sigmoid":
        raise ValueError(f"{path}: expected a mapping with model: gaz_sigmoid, got {str(spec)[:80]!r}")
    out = {}
    for key in ("phi1", "phi2", "phi3"):
        value = np.asarray(spec.get(key), dtype=np.float64)
        if value.shape != (DOF,) or not np.all(np.isfinite(value)):
            raise ValueError(f"{path}: {key} = {spec.get(key)!r}, expected {DOF} finite numbers")
        out[key] = value
    return out


def gaz_sigmoid(qd: np.ndarray, phi1, phi2, phi3) -> np.ndarray:
    """Gaz et al.'s friction ``phi1 / (1 + e^{-phi2 (qd + phi3)}) - phi1 / (1 + e^{-phi2 phi3})`` [N m].

    Written with ``scipy.special.expit`` (the logistic function), which does not overflow for large |qd|.
    """
    from scipy.special import expit

    return phi1 * (expit(phi2 * (qd + phi3)) - expit(phi2 * phi3))


def jaxarm_torques(robot, q, qd, qdd, chunk: int = 4096) -> np.ndarray:
    """(N, 7) ``jaxarm.inverse_dynamics`` in float64, in chunks of one compiled size."""
    import jax
    import jax.numpy as jnp

    import jaxarm

    f = jax.jit(jax.vmap(lambda a, b, c: jaxarm.inverse_dynamics(robot, a, b, c)))
    count = q.shape[0]
    pad = (-count) % chunk
    parts = [np.concatenate([x, np.repeat(x[-1:], pad, axis=0)]) for x in (q, qd, qdd)]
    out = [np.asarray(f(*(jnp.asarray(x[k:k + chunk]) for x in parts))) for k in range(0, count + pad, chunk)]
    return np.concatenate(out)[:count]


def compiled_torques(exe: str, q, qd, qdd) -> np.ndarray:
    """(N, 7) ``M qdd + C qd + g + tau_f`` from their compiled code (protocol in the module docstring)."""
    lines = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in np.concatenate([q, qd], axis=1)) + "\n"
    result = subprocess.run([exe], input=lines, capture_output=True, text=True, check=True)
    values = np.array([[float(x) for x in line.split()] for line in result.stdout.strip().splitlines()])
    if values.shape != (q.shape[0], 70):
        raise ValueError(f"{exe}: printed {values.shape}, expected ({q.shape[0]}, 70) (g, M, C qd, tau_f per line)")
    g, M, c, f = values[:, :7], values[:, 7:56].reshape(-1, 7, 7), values[:, 56:63], values[:, 63:70]
    return np.einsum("nij,nj->ni", M, qdd) + c + g + f


def rigid_body_differences(models: dict, exe: str | None, count: int = 300, seed: int = 11) -> list[str]:
    """Markdown rows: largest differences of g(q) and M(q) between the models, over random q in the limits."""
    import jax
    import jax.numpy as jnp

    import jaxarm

    first = next(iter(models.values()))
    qs = np.asarray(jaxarm.sample_configurations(first, count, seed=seed))
    values = {}
    for name, robot in models.items():
        g = jax.jit(jax.vmap(lambda q, r=robot: jaxarm.gravity_vector(r, q)))(jnp.asarray(qs))
        M = jax.jit(jax.vmap(lambda q, r=robot: jaxarm.mass_matrix(r, q)))(jnp.asarray(qs))
        values[name] = (np.asarray(g), np.asarray(M))
    if exe:
        zeros = np.zeros_like(qs)
        lines = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in np.concatenate([qs, zeros], axis=1)) + "\n"
        out = subprocess.run([exe], input=lines, capture_output=True, text=True, check=True).stdout
        arr = np.array([[float(x) for x in line.split()] for line in out.strip().splitlines()])
        values["their compiled code"] = (arr[:, :7], arr[:, 7:56].reshape(-1, 7, 7))
    names = list(values)
    reference = names[-1]
    rows = [f"Over {count} configurations inside the limits (`jaxarm.sample_configurations(panda, {count}, seed={seed})`), "
            f"against {reference}:", "",
            "| model | max abs Δg per joint [N m] | ‖Δg‖/‖g‖ median / max | max abs ΔM entry [kg m²] | "
            "‖ΔM‖_F/‖M‖_F median / max |", "|---|---|---|---|---|"]
    g_ref, M_ref = values[reference]
    for name in names[:-1]:
        g, M = values[name]
        dg = np.abs(g - g_ref).max(axis=0)
        rel_g = np.linalg.norm(g - g_ref, axis=1) / np.linalg.norm(g_ref, axis=1)
        rel_M = np.linalg.norm(M - M_ref, axis=(1, 2)) / np.linalg.norm(M_ref, axis=(1, 2))
        rows.append(f"| {name} | {', '.join(f'{v:.2g}' for v in dg)} | {_pct(np.median(rel_g))} / {_pct(rel_g.max())} | "
                    f"{np.abs(M - M_ref).max():.2g} | {_pct(np.median(rel_M))} / {_pct(rel_M.max())} |")
    rows.append(f"| (size) max abs g per joint [N m] | {', '.join(f'{v:.3g}' for v in np.abs(g_ref).max(axis=0))} | | "
                f"{np.abs(M_ref).max():.3g} | |")
    return rows


def errors(pred: np.ndarray, meas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint RMSE and MSE of ``pred - meas`` over the rows given."""
    mse = np.mean((pred - meas) ** 2, axis=0)
    return np.sqrt(mse), mse


def _row(name, values, digits=3, extra=None):
    cells = " | ".join(f"{v:.{digits}f}" for v in values)
    return f"| {name} | {cells} |" + (f" {extra} |" if extra is not None else "")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("data", nargs="?", default=str(DEFAULT_DATA), help="folder of the Gaz et al. log")
    parser.add_argument("--gaz-exe", default=None, help="their compiled model (module docstring); optional")
    parser.add_argument("--out", default=None, help="write the markdown report here (default: print only)")
    args = parser.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)  # a script, not the library: float64 for the comparison
    import jaxarm

    start = time.perf_counter()
    raw = read_log(Path(args.data))
    log, repeats, torque_changed = drop_repeats(raw)
    steps, estimate = robot_steps(log)
    index = np.r_[0, np.cumsum(steps)]
    speed_ok = np.sum((0.5 * (log["qd"][1:] + log["qd"][:-1])) ** 2, axis=1) > 0.2 ** 2
    off_grid = np.abs(estimate - np.rint(estimate))[speed_ok]
    host_dt = np.diff(raw["t"])

    # Accelerations on both time axes; errors on the samples away from the filter's edges.
    qdd = {("robot", SG_WINDOW): accelerations(log["t"], log["qd"], index),
           ("host", SG_WINDOW): accelerations(log["t"], log["qd"], None)}
    for window in SENSITIVITY_WINDOWS:
        qdd[("robot", window)] = accelerations(log["t"], log["qd"], index, window)
    robot_time = index / RATE
    half = max((SG_WINDOW,) + SENSITIVITY_WINDOWS) // 2 / RATE
    keep = (robot_time >= robot_time[0] + half) & (robot_time <= robot_time[-1] - half)
    q, qd, tau = log["q"], log["qd"], log["tau"]

    friction = load_friction(MODELS / "panda_gaz2019_friction.yaml")
    tau_f = gaz_sigmoid(qd, friction["phi1"], friction["phi2"], friction["phi3"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", jaxarm.PhysicalConsistencyWarning)  # panda_gaz2019: documented in its header
        panda = jaxarm.load_robot("panda")
        gaz = jaxarm.load_robot(str(MODELS / "panda_gaz2019.yaml"))
    rigid_panda = panda.replace(viscous=panda.viscous * 0, coulomb=panda.coulomb * 0)

    predictions = {}
    for variant, a in qdd.items():
        predictions[variant] = {
            "`panda` (bundled, its tanh friction)": jaxarm_torques(panda, q, qd, a),
            "`panda` rigid body + Gaz sigmoid": jaxarm_torques(rigid_panda, q, qd, a) + tau_f,
            "`panda_gaz2019` + Gaz sigmoid (their published model)": jaxarm_torques(gaz, q, qd, a) + tau_f,
        }
        if args.gaz_exe and variant == ("robot", SG_WINDOW):
            predictions[variant]["their compiled C++ (cross-check)"] = compiled_torques(args.gaz_exe, q, qd, a)

    t_end = robot_time[keep][-1]
    t0 = robot_time[keep][0]
    edges = np.linspace(t0, t_end, 4)
    segments = {"whole log": keep, "last 7 s": keep & (robot_time >= t_end - 7.0)}
    for b in range(3):
        upper = robot_time <= edges[b + 1] if b == 2 else robot_time < edges[b + 1]
        segments[f"block {b + 1} of 3"] = keep & (robot_time >= edges[b]) & upper
    rigid_rows = rigid_body_differences({"`panda`": panda, "`panda_gaz2019`": gaz}, args.gaz_exe)
    elapsed = time.perf_counter() - start

    joints = " | ".join(f"j{j + 1}" for j in range(DOF))
    rule = "|---" * (DOF + 2) + "|"
    out = ["# Published Panda models on Gaz et al.'s real log", "",
           "Generated by `bench/panda_published_models.py`; do not edit by hand. Command:", "",
           "```", " ".join(["python bench/panda_published_models.py"] + list(argv if argv is not None else sys.argv[1:])),
           "```", "",
           f"Run {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, jaxarm "
           f"{_git_commit()}, float64 on the CPU, {elapsed:.0f} s. Data: `{Path(args.data).name}/` "
           "(Gaz et al.'s `rbt_log`, GPL-3.0, read in place, not copied).", "",
           "## Models", "",
           "| model | rigid body | friction |", "|---|---|---|",
           "| `panda` | bundled `panda`: supplementary Tables VIII/IX, p̂ (the retrieved feasible parameters) | "
           "jaxarm's `b qd + f_c tanh(qd / 0.22)`, a refit of Gaz's sigmoid (`docs/models.md`) |",
           "| `panda` rigid body + Gaz sigmoid | same | Gaz's sigmoid, Table I (`panda_gaz2019_friction.yaml`) |",
           "| `panda_gaz2019` + Gaz sigmoid | their generated code's g, M (Table III π̂_R-E, g0 = 9.80665), as a jaxarm "
           "robot (`configs/sysid/models/panda_gaz2019.yaml`) | Gaz's sigmoid |"]
    if args.gaz_exe:
        out.append("| their compiled C++ | their `MassMatrix`, `CoriolisMatrix`, `GravityVector` compiled from their "
                   "repository outside this tree (cross-check of the row above) | their `Friction` |")
    out += ["", "### Rigid bodies compared", ""] + rigid_rows + [
        "", "The bundled `panda` holds Tables VIII/IX (p̂). Their generated code was built from the "
        "reverse-engineered coefficients π̂_R-E of Table III instead (its g equals 9.80665 × π̂_R-E to the four "
        "printed digits); `panda_gaz2019.yaml` is a standard-parameter realisation of it (its header says how).",
        "", "Each predicts the torque sensors' reading from the logged q, qd and qdd filtered from the "
            "logged qd (below). No offsets, no refit: the published numbers as they are.", "",
            "## What the log holds", "",
            f"* {raw['t'].shape[0]} rows, host time {raw['t'][0]:.3f}-{raw['t'][-1]:.4f} s; host steps "
            f"{host_dt.min() * 1e3:.2f}-{host_dt.max() * 1e3:.2f} ms (median {np.median(host_dt) * 1e3:.3f}).",
            f"* {repeats} rows repeat the previous row's q and qd exactly under a later timestamp: the logger read "
            f"the same robot state twice. In {torque_changed} of them some torque channels changed and others did not "
            "(the torques are not read atomically with q, qd). Dropped, keeping the first row of each run.",
            f"* Between the {log['t'].shape[0]} distinct rows the motion dq·qd/|qd|² is a whole number of "
            f"milliseconds: {_histogram(steps)}. Where |qd| > 0.2 rad/s, the estimate is within "
            f"{np.percentile(off_grid, 99):.2f} ms of an integer in 99 % of steps (median "
            f"{np.median(off_grid):.3f} ms), while the host's step varies from 0.8 to 1.1 ms. The robot sampled at 1 kHz; the "
            "host's clock adds jitter and the logger dropped samples.",
            f"* Robot time spans {robot_time[-1]:.3f} s ({index[-1] + 1} periods, {log['t'].shape[0]} present); "
            f"host time {log['t'][-1] - log['t'][0]:.3f} s.",
            "* Torque: the joint torque sensors (τ_J). Their readings are quantised: smallest step per joint "
            f"[N m] {_list(_quantum(raw['tau']))} (RMS quantisation error step/√12, at most "
            f"{_quantum(raw['tau']).max() / np.sqrt(12):.3f} N m). q and qd are printed to 6 significant digits. "
            f"RMS measured torque per joint [N m]: {_list(np.sqrt(np.mean(tau[keep] ** 2, axis=0)))}; "
            f"mean: {_list(np.mean(tau[keep], axis=0))}.", "",
            "## Accelerations", "",
            f"Zero-phase Savitzky–Golay derivative of the logged qd (cubic, {SG_WINDOW} samples at 1 kHz; other "
            "windows in the sensitivity table). "
            "**Robot time** (used for every table below): repeats dropped, each sample placed on the 1 kHz grid "
            "by the step count above, dropped grid points of qd filled by a cubic spline, derivative read at the "
            "samples. **Host time** (only in the sensitivity table): the logged timestamps, qd resampled onto a "
            "uniform 1 kHz grid by a cubic spline, the derivative interpolated back. "
            f"Samples within {half * 1e3:.0f} ms of either end are left out "
            f"({int(keep.sum())} samples evaluated).", ""]
    for name, mask in segments.items():
        span = robot_time[mask]
        out += [f"## {name[0].upper() + name[1:]}: {span[0]:.2f}-{span[-1]:.2f} s robot time, {int(mask.sum())} samples", "",
                f"| RMSE [N m] | {joints} | ΣMSE [N² m²] |", rule]
        table_mse = []
        for model, pred in predictions[("robot", SG_WINDOW)].items():
            rmse, mse = errors(pred[mask], tau[mask])
            out.append(_row(model, rmse, 3, f"{mse.sum():.3f}"))
            table_mse.append(_row(model, mse, 3, f"{mse.sum():.3f}"))
        out += ["", f"| MSE [N² m²] | {joints} | Σ |", rule] + table_mse + [""]
    # Offsets: the mean error per joint on the whole log.
    out += ["## Mean error (prediction − measurement) on the whole log [N m]", "",
            f"| model | {joints} |", "|---" * (DOF + 1) + "|"]
    for model, pred in predictions[("robot", SG_WINDOW)].items():
        out.append(_row(model, np.mean(pred[keep] - tau[keep], axis=0), 3))
    out.append("")
    variants = [("robot", w) for w in sorted(SENSITIVITY_WINDOWS + (SG_WINDOW,))] + [("host", SG_WINDOW)]
    out += ["## Sensitivity to the acceleration filter and the time axis: summed MSE [N² m²], whole log", "",
            "| model | " + " | ".join(f"{ax} time, {w} ms" for ax, w in variants) + " |",
            "|---" * (len(variants) + 1) + "|"]
    for model in predictions[("robot", SG_WINDOW)]:
        sums = [errors(predictions[v][model][keep], tau[keep])[1].sum() if model in predictions[v] else np.nan
                for v in variants]
        out.append(f"| {model} | " + " | ".join("—" if np.isnan(x) else f"{x:.3f}" for x in sums) + " |")
    out += ["", f"The logged qd is noisy; a short window passes that noise into qdd and, through M(q), into "
            f"every torque (joints 1-4 above all), so the window changes the error more than the choice of model. The tables use "
            f"{SG_WINDOW} ms (cubic, -3 dB near {4 / (3.2 * SG_WINDOW - 4.6) * RATE:.1f} Hz); the trajectory "
            "(5 harmonics of 0.075 Hz after a 1 Hz start ramp, `gen_params.txt`) has little above 1 Hz.", ""]
    out += ["", "## For context: Gaz et al.'s own validation (quoted, not measured here)", "",
            "Supplementary material, Table IV, p̂ parameters: torque MSE on 10 validation trajectories "
            "of 10 s each (not published), per joint [N² m²]:", "",
            f"| quoted | {joints} | Σ |", "|---" * (DOF + 2) + "|",
            _row("Gaz et al., Table IV (p̂)", QUOTED_MSE, 4, f"{sum(QUOTED_MSE):.3f}"), "",
            "Those are other trajectories, filtered their way, with their N-E routine; they are not the log "
            "above. The tables above are the figures measured here.", ""]
    text = "\n".join(out)
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


def _histogram(steps: np.ndarray) -> str:
    values, counts = np.unique(steps, return_counts=True)
    return ", ".join(f"{c} × {v} ms" for v, c in zip(values, counts))


def _quantum(x: np.ndarray) -> np.ndarray:
    """(7,) smallest positive difference between distinct values of each column (a reading's step)."""
    return np.array([np.diff(np.unique(col)).min() for col in x.T])


def _pct(x: float) -> str:
    return f"{100 * x:.2g} %"


def _list(values) -> str:
    return ", ".join(f"{v:.3g}" for v in values)


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "(unknown commit)"


if __name__ == "__main__":
    sys.exit(main())
