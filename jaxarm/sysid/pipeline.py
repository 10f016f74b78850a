"""The identification pipeline: from a ``jaxarm-sysid`` config to a run folder (``run``).

The config is YAML (examples in ``configs/sysid/``; keys documented in ``docs/sysid.md``,
validated by ``jaxarm.sysid.config``: unknown keys fail with the valid ones listed). The run
folder holds ``model.yaml`` (the identified robot; ``jaxarm.load_robot`` reads it),
``report.md`` (true vs estimated base parameters, held-out torque RMSE, free-simulation RMSE,
non-identifiable parameters, sample counts, the fit's convergence), ``metrics.json``,
``convergence.png`` and ``torque_prediction.png``; with ``coverage: {draws: K}`` (synthetic data)
also the standard errors' coverage over K fresh noise draws (``coverage.png``, ``coverage.npz``;
``jaxarm.sysid.coverage``). The command line is ``jaxarm.sysid.cli``; other applications (the
identify-then-deploy loop, ``jaxarm.deploy``) call ``run`` directly.

Stages of ``run`` (one function each, in this order): ``_models`` (true or initial model, prior)
-> ``_data`` (synthetic generation or logs) -> ``_linear`` (derivative filter, regressor, base
parameters, OLS/WLS, IDIM-IV, consistent fit, coverage) or ``_simulation_error`` -> ``_free_simulation``
-> ``_write``. Real logs with several files go to ``jaxarm.sysid.log_identification.identify``. A
config or log error is a ``ConfigError`` / ``LogFormatError`` (both ``ValueError``).

``run`` computes in float64, because least squares on badly scaled regressors needs it, inside a
scoped ``jax.enable_x64(True)`` (as ``jaxarm.derive`` does): neither importing this module nor
calling ``run`` changes the process's JAX configuration.

One idea over ~500 lines: the stages of one identification, in order, each a function of the
validated config and the previous stages' results (the estimators, filters and reports they call
live in their own modules).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import yaml

from jaxarm.sysid.config import LEAST_SQUARES, ConfigError, check_enough_rows, check_regressor_memory, validate
from jaxarm.sysid.config import regressor_bytes, run_memory_estimate
from jaxarm.sysid.config import load_model as _load_model

__all__ = ["run", "load_config", "ConfigError"]


def load_config(path) -> dict:
    """Read and validate a config file (``jaxarm.sysid.config.validate``)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config {str(path)!r} does not exist")
    from jaxarm.model_io import load_yaml

    config = load_yaml(path.read_text(), str(path), ConfigError)  # bounded aliases and messages
    validate(config, origin=str(path), warn=lambda text: None)  # fail before any work, naming the file
    return config


def run(config: dict, output: Path | None = None, progress: bool = True) -> dict:
    """Run one identification from a config dict; returns the metrics dict.

    The run computes in float64 inside ``jax.enable_x64(True)``; the caller's configuration is
    unchanged afterwards.

    Raises:
        ConfigError: an invalid config (unknown key, wrong type, a combination that does nothing).
        LogFormatError: an unreadable or invalid log.
    """
    import jax

    cfg = validate(config)
    with jax.enable_x64(True):
        return _run(cfg, output, progress)


@dataclasses.dataclass
class _Report:
    """What the stages write: report.md lines, metrics.json entries, convergence curves."""

    lines: list
    metrics: dict
    histories: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class _Models:
    base: object          # synthetic: the true model; a log: the initial model
    prior_theta: np.ndarray
    prior_source: str


@dataclasses.dataclass
class _Data:
    train: object
    heldout: object
    train_clean: object = None
    heldout_clean: object = None
    noise_floor: np.ndarray | None = None
    traj: object = None
    sim: dict = dataclasses.field(default_factory=dict)   # integrator, substeps, dynamics


def _run(cfg: dict, output: Path | None, progress: bool) -> dict:
    if cfg["_logs"]:  # real logs: several logs, joint models, cross-validated regularised fit
        from jaxarm.sysid.log_identification import identify

        return identify(cfg, Path(output or cfg["output"]), progress)
    started = time.perf_counter()
    synthetic = not cfg["_log"]
    models = _models(cfg)
    data = _data(cfg, models.base, progress)
    out = Path(output or cfg["output"])
    out.mkdir(parents=True, exist_ok=True)
    estimator = cfg["estimator"]
    report = _Report(lines=[f"# System identification: {models.base.name} ({estimator})", ""],
                     metrics={"robot": models.base.name, "estimator": estimator, "data": "synthetic" if synthetic
                              else str(cfg["data"]["path"]), "prior": models.prior_source})
    if estimator in LEAST_SQUARES:
        identified, initial = _linear(cfg, models, data, out, report, progress)
    else:
        identified, initial = _simulation_error(cfg, models, data, report, progress)
    _free_simulation(cfg, models, data, identified, initial, report)
    _write(cfg, models, identified, out, report, started)
    return report.metrics


# ---------------------------------------------------------------- stage 1: models

def _perturbed(theta, fraction, seed):
    rng = np.random.default_rng(seed)
    return np.asarray(theta) * (1.0 + fraction * rng.uniform(-1.0, 1.0, np.shape(theta)))


def _models(cfg) -> _Models:
    """The true model (synthetic) or the initial model (a log), and the prior of the consistent fit."""
    import jax.numpy as jnp

    from jaxarm.sysid.parameters import robot_to_theta

    key = "initial_model" if cfg["_log"] else "robot"
    base = _load_model(key, cfg[key])
    for field, value in (cfg.get("true_overrides") or {}).items():
        if not hasattr(base, field):
            raise ConfigError(f"true_overrides.{field}: not a robot field")
        try:
            base = base.replace(**{field: jnp.asarray(value, dtype=base.mass.dtype)})
        except (TypeError, ValueError) as err:
            raise ConfigError(f"true_overrides.{field}={value!r}: {err}") from None
    theta = np.asarray(robot_to_theta(base))
    pcfg = cfg["prior"]
    if pcfg["robot"] is not None:
        other = _load_model("prior.robot", pcfg["robot"])
        if other.dof != base.dof or other.joint_types != base.joint_types:
            raise ConfigError(f"prior.robot={pcfg['robot']!r}: joints {other.joint_types} differ from "
                              f"{key}'s {base.joint_types}")
        return _Models(base, np.asarray(robot_to_theta(other)), f"model {pcfg['robot']}")
    fraction = float(pcfg["perturbation"])
    if fraction == 0.0:
        return _Models(base, theta, f"the {'true' if key == 'robot' else 'initial'} model itself")
    source = (f"{'the truth' if key == 'robot' else 'the initial model'} with every parameter off by up to "
              f"+-{100 * fraction:g} % (uniform, seed {cfg['seed'] + 7})")
    return _Models(base, _perturbed(theta, fraction, cfg["seed"] + 7), source)


# ---------------------------------------------------------------- stage 2: data

def _data(cfg, true, progress) -> _Data:
    from jaxarm.sysid import data as sd
    from jaxarm.sysid.excitation import fit_to_limits, optimize_excitation, random_fourier
    from jaxarm.sysid.regressor import base_parameters

    dcfg = cfg["data"]
    sim = dict(integrator=dcfg["integrator"], substeps=int(dcfg["substeps"]), dynamics=dcfg["dynamics"])
    if cfg["_log"]:
        train = sd.load_log(dcfg["path"], dof=true.dof)
        heldout = sd.load_log(dcfg["heldout_path"], dof=true.dof) if dcfg["heldout_path"] else train
        if cfg["estimator"] == "simulation_error":  # the simulator steps at one fixed dt
            for key, log in (("data.path", train), ("data.heldout_path", heldout)):
                irregular = sd.uneven_steps(log.t)
                if irregular is not None:
                    raise ConfigError(f"{key}: the simulation-error fit steps the simulator at one fixed dt, but "
                                      f"{irregular.replace('; resample the log to a fixed rate', '')}; resample it "
                                      "first (jaxarm.sysid.data.resample)")
        return _Data(train=train, heldout=heldout, sim=sim)
    exc, seed = cfg["excitation"], cfg["seed"]
    try:
        traj = fit_to_limits(true, random_fourier(true, int(exc["harmonics"]), float(exc["period"]), seed),
                             margin=float(exc["margin"]))
    except ValueError as err:
        raise ConfigError(f"excitation: {err}") from None
    if int(exc["optimize_steps"]) > 0:
        bp0 = base_parameters(true, seed=seed)
        traj, _ = optimize_excitation(true, traj, bp0.independent, steps=int(exc["optimize_steps"]),
                                      margin=float(exc["margin"]), progress=progress)
    common = dict(rate=float(dcfg["rate"]), encoder_noise=float(dcfg["encoder_noise"]),
                  torque_noise=float(dcfg["torque_noise"]), method=dcfg["method"],
                  derivatives=dcfg["derivatives"], **sim)
    train, train_clean, noise_floor = sd.generate_data(true, traj, duration=float(dcfg["duration"]), seed=seed,
                                                       **common)
    h = cfg["heldout"]
    heldout, heldout_clean, _ = sd.generate_data(true, traj, duration=float(h["duration"]), start=float(h["start"]),
                                                 seed=seed + 1, **common)
    return _Data(train=train, heldout=heldout, train_clean=train_clean, heldout_clean=heldout_clean,
                 noise_floor=noise_floor, traj=traj, sim=sim)


def _prepare(data, cfg):
    """(prepared log, indices of the logged samples it keeps): ``jaxarm.sysid.data.prepare_logs``
    with ``data.filter`` (the derivative filter unless qd and qdd are logged, its one-sided ends
    trimmed, then every ``decimate``-th sample)."""
    from jaxarm.sysid.data import prepare_logs

    f = cfg["data"]["filter"]
    try:
        (prepared,) = prepare_logs([data], window=int(f["window"]), polyorder=int(f["polyorder"]),
                                   decimate=int(f["decimate"]), filter_torque=bool(f["filter_torque"]))
    except ValueError as err:
        raise ConfigError(f"data.filter: {err}") from None
    return prepared, np.searchsorted(data.t, prepared.t)


def _check_filter_use(cfg, log):
    """A log that carries qd/qdd runs no derivative filter: filter settings given for it would do nothing."""
    given = set(cfg.get("_filter_given", ())) & {"window", "polyorder", "filter_torque"}
    if log.qd is not None and log.qdd is not None and given:
        raise ConfigError(f"data.filter: {sorted(given)} set, but the log carries qd and qdd, so no derivative "
                          "filter runs; remove them (data.filter.decimate still applies)")


def _samples_line(what, logged, kept, cfg, filtered):
    f = cfg["data"]["filter"]
    how = []
    if filtered:
        how.append(f"the {f['window']}-sample derivative filter trims {f['window'] // 2} at each end")
    if f["decimate"] > 1:
        how.append(f"1 in {f['decimate']} kept")
    return f"{what}: {logged} samples logged, {kept} used" + (f" ({'; '.join(how)})" if how else "")


# ---------------------------------------------------------------- stage 3a: least squares, IV, consistent fit

def _compressed(W, y, dof, weights=None, rows=2**15):
    """(W', y') with ``|W' theta - y'|^2 = |w (W theta - y)|^2`` and ``|y'| = |w y|``, of
    ``p + 1`` rows padded with zero rows to a multiple of ``dof`` (``w``: ``weights`` tiled over
    the samples; None: ones).

    ``fit_consistent`` uses only the triangular factor of ``w W``, ``Q^T w y`` and ``|w y|``; this
    is the triangular factor of ``[w W, w y]``, built chunk by chunk (``R_k = qr([R_{k-1}; B_k])``:
    Demmel, Grigori, Hoemmen & Langou 2012, SIAM J. Sci. Comput. 34(1)), so the fit gets a
    (p + 1)-row problem with the same objective instead of copying, weighting and factoring the
    whole regressor (three regressor-sized arrays).
    """
    import scipy.linalg

    p = W.shape[1]
    w = np.ones(dof) if weights is None else np.asarray(weights, np.float64)
    R = np.zeros((0, p + 1))
    rows = max(1, rows // dof) * dof  # whole samples per chunk, so the joint weights tile it
    for start in range(0, W.shape[0], rows):
        stop = min(start + rows, W.shape[0])
        rw = np.tile(w, (stop - start) // dof)[:, None]
        block = np.concatenate([W[start:stop] * rw, y[start:stop, None] * rw], axis=1)
        R = scipy.linalg.qr(np.concatenate([R, block]), mode="r", check_finite=False)[0][: p + 1]
    pad = -R.shape[0] % dof
    R = np.concatenate([R, np.zeros((pad, p + 1))])
    return R[:, :p], R[:, p]


def _linear(cfg, models, data, out, report, progress):
    import jax.numpy as jnp

    from jaxarm.sysid import data as sd
    from jaxarm.sysid import estimators as est
    from jaxarm.sysid.parameters import is_physically_consistent, theta_to_robot, robot_to_theta
    from jaxarm.sysid.regressor import base_parameters, stacked_regressor
    from jaxarm.sysid.report import markdown_table, plot_torques, relative_errors, torque_rmse

    true, lines, metrics = models.base, report.lines, report.metrics
    synthetic = not cfg["_log"]
    estimator, fcfg, dof = cfg["estimator"], cfg["fit"], models.base.dof
    for log in (data.train, data.heldout):
        _check_filter_use(cfg, log)
    train_p, kept = _prepare(data.train, cfg)
    # No held-out log: the held-out figures are on the training log, whose regressor is built once.
    same = data.heldout is data.train
    held_p, held_kept = (train_p, kept) if same else _prepare(data.heldout, cfg)
    extra = 0 if same else len(held_p)
    check_regressor_memory("training log" if same else "training and held-out logs", len(train_p), dof,
                           extra_samples=extra)
    peak = run_memory_estimate(len(train_p), dof, extra)
    if progress:
        print(f"jaxarm-sysid: {len(train_p)}{'' if same else f' + {len(held_p)} held-out'} samples x {dof} joints: "
              f"regressor {regressor_bytes(len(train_p), dof) / 2**30:.2f} GiB, estimated peak memory "
              f"{peak / 2**30:.2f} GiB", file=sys.stderr, flush=True)
    bar = None if progress else False  # stacked_regressor's own rule: a bar from PROGRESS_FROM samples on
    W = stacked_regressor(true, train_p.q, train_p.qd, train_p.qdd, progress=bar)
    y = train_p.tau.reshape(-1)
    bp = base_parameters(true, W)
    check_enough_rows("training log", len(train_p), dof, bp.count)
    # The base columns once, as the JAX array the estimators take (no second, host copy of them
    # while the least-squares fit runs), shared with the held-out predictions below.
    Wb = jnp.asarray(bp.base_regressor(W))
    ls = est.least_squares(Wb, y, dof, weighted=estimator in ("wls", "iv"))
    ls_name = "WLS" if ls.weighted else "OLS"
    estimate, Zb, iv_fit = ls, None, None
    if estimator == "iv":
        icfg = cfg["iv"]
        prepare = lambda d: _prepare(d, cfg)[0]
        instruments = est.simulated_instruments(
            true, bp, models.prior_theta, data.traj, data.train.t, prepare, controller=true,
            positions_only=data.train.qd is None,
            frequency=float(icfg["frequency"]), damping_ratio=float(icfg["damping_ratio"]), **data.sim)
        iv_fit = est.idim_iv(Wb, y, dof, instruments, ls, weighted=True, iterations=int(icfg["iterations"]),
                             tol=float(icfg["tol"]))
        estimate, Zb = iv_fit.result, iv_fit.instruments
        metrics["iv"] = {"iterations": iv_fit.iterations, "converged": iv_fit.converged,
                         "largest_change_in_se": iv_fit.changes, "tol_in_se": float(icfg["tol"])}
    # The consistent fit minimises the same objective as the estimate: least squares, or for IV
    # the two-stage form |P_Z w (W theta - y)|^2 (P_Z: projection on the weighted instruments).
    weights = 1.0 / estimate.joint_sigma if estimate.weighted else None
    if Zb is None:
        (W_fit, y_fit), w_fit = _compressed(W, y, dof, weights), None
    else:
        w = np.tile(weights, len(train_p))
        Qz, _ = np.linalg.qr(Zb * w[:, None])
        W_fit, y_fit, w_fit = Qz @ (Qz.T @ (W * w[:, None])), Qz @ (Qz.T @ (y * w)), None
    # chi^2 rule only where the rows are weighted by 1 / noise std (WLS, IV): then the residual
    # sum of squares is chi^2.
    chi2_tol = float(fcfg["chi2_tol"]) if estimate.weighted and fcfg["chi2_tol"] > 0 else None
    fit = est.fit_consistent(W_fit, y_fit, dof, models.prior_theta, projection=bp.projection, weights=w_fit,
                             steps=int(fcfg["steps"]), tol=float(fcfg["tol"]), solver=fcfg["solver"],
                             chi2_tol=chi2_tol, progress=progress)
    report.histories[f"consistent fit ({fcfg['solver']})"] = fit.history
    theta_true = np.asarray(robot_to_theta(true)) if synthetic else None
    base_true = np.asarray(bp.base(theta_true)) if synthetic else None
    base_fit = np.asarray(bp.base(fit.theta))
    rse = estimate.std / np.maximum(np.abs(estimate.theta), 1e-300)
    identified = theta_to_robot(true, jnp.asarray(fit.theta))

    Wh = W if same else stacked_regressor(true, held_p.q, held_p.qd, held_p.qdd, progress=bar)
    Whb = Wb if same else bp.base_regressor(Wh)
    tau_meas = data.heldout.tau[held_kept]      # the logged (unfiltered) efforts at the kept samples
    pred_est = np.asarray(Whb @ estimate.theta).reshape(-1, dof)
    preds = {"least squares" if estimator != "iv" else "IV": pred_est}
    if estimator == "iv":
        preds["least squares"] = np.asarray(Whb @ ls.theta).reshape(-1, dof)
    preds["consistent"] = (Wh @ fit.theta).reshape(-1, dof)
    preds["prior"] = (Wh @ models.prior_theta).reshape(-1, dof)
    rmse = {name: torque_rmse(p, tau_meas) for name, p in preds.items()}
    conv = fit.convergence
    metrics["samples"] = {"train_logged": len(data.train), "train_fitted": len(train_p),
                          "heldout_logged": len(data.heldout), "heldout_compared": len(held_p),
                          "regressor_rows": int(W.shape[0])}
    metrics.update(base_count=bp.count, unidentifiable=list(bp.unidentifiable),
                   heldout_torque_rmse={k: v.tolist() for k, v in rmse.items()},
                   consistent=bool(is_physically_consistent(fit.theta).all()),
                   fit_iterations=conv.iterations, fit_convergence=conv.as_dict())
    if data.noise_floor is not None:
        metrics["noise_floor"] = data.noise_floor.tolist()
        if np.all(data.noise_floor > 0):
            metrics["rmse_over_noise"] = {k: (v / data.noise_floor).tolist() for k, v in rmse.items()}
    name = "IV" if estimator == "iv" else ls_name
    columns = {"true": base_true, ls_name: ls.theta, f"std. error ({ls_name})": ls.std}
    if estimator == "iv":
        columns.update({"IV": estimate.theta, "std. error (IV)": estimate.std})
    columns["consistent fit"] = base_fit
    filter_bias = None
    if synthetic and data.train.qd is None:
        # The filter's own distortion: noise-free positions and efforts through the same filter
        # and weights. What is left is bias, in units of the standard errors.
        clean_p, _ = _prepare(sd.SysIdData(t=data.train_clean.t, q=data.train_clean.q, tau=data.train_clean.tau), cfg)
        Wc = bp.base_regressor(stacked_regressor(true, clean_p.q, clean_p.qd, clean_p.qdd, progress=bar))
        wc = np.tile(1.0 / estimate.joint_sigma, len(clean_p))
        theta_c = np.linalg.lstsq(Wc * wc[:, None], clean_p.tau.reshape(-1) * wc, rcond=None)[0]
        filter_bias = (theta_c - base_true) / estimate.std
        worst = int(np.argmax(np.abs(filter_bias)))
        metrics.update(filter_bias_max_z=float(np.abs(filter_bias).max()), filter_bias_worst=bp.labels[worst])
    if base_true is not None:
        z = np.abs(estimate.theta - base_true) / estimate.std
        rel = relative_errors(estimate.theta, base_true)
        rel_fit = relative_errors(base_fit, base_true)
        well = rse < 0.01
        if estimator == "iv":
            columns[f"|err|/SE ({ls_name})"] = np.abs(ls.theta - base_true) / ls.std
            metrics["max_z_ls"] = float(np.max(np.abs(ls.theta - base_true) / ls.std))
        columns.update({f"|err|/SE ({name})": z, f"rel. err ({name})": rel, "rel. err (consistent)": rel_fit})
        metrics.update(max_z=float(z.max()), max_rel_err_ls=float(rel.max()),
                       max_rel_err_consistent=float(rel_fit.max()), well_excited=int(well.sum()),
                       max_rel_err_well_excited_ls=float(rel[well].max()) if well.any() else None,
                       max_rel_err_well_excited_consistent=float(rel_fit[well].max()) if well.any() else None)
    filtered = data.train.qd is None
    lines += [_samples_line("Training log", len(data.train), len(train_p), cfg, filtered) + "; "
              + _samples_line("held-out log", len(data.heldout), len(held_p), cfg, data.heldout.qd is None)
              + f". {bp.count} base parameters of {len(bp.names)} standard ones.", ""]
    if not synthetic and not cfg["data"]["heldout_path"]:
        lines += ["No data.heldout_path: the held-out figures below are on the training log itself.", ""]
    lines += [f"Prior (starting model of the consistent fit, and the values of what the data cannot see): "
              f"{models.prior_source}.", ""]
    if iv_fit is not None:
        lines += [f"IDIM-IV: {iv_fit.iterations} closed-loop simulation(s) of the estimate; largest change of a base "
                  f"parameter per iteration, in its standard errors: "
                  + ", ".join(f"{c:.3g}" for c in iv_fit.changes)
                  + (" (converged)." if iv_fit.converged else f" (not below {cfg['iv']['tol']:g}: not converged)."), ""]
    lines += [f"Consistent fit ({fcfg['solver']}): {conv.sentence()}.", "",
              markdown_table(bp.labels, columns), "",
              "Non-identifiable on their own (zero regressor column): " + (", ".join(bp.unidentifiable) or "none") + ".",
              "Every other standard parameter enters only through the combinations above; the model file's "
              "individual values for them are the consistent fit's, which follow the prior along directions the "
              "data cannot see -- they are not identified.", ""]
    if filter_bias is not None:
        lines += [f"Filter bias (noise-free positions and efforts through the same filter): largest "
                  f"{metrics['filter_bias_max_z']:.3f} SE, on `{metrics['filter_bias_worst']}`. A wider "
                  "window lowers the noise on the derivatives but distorts the signal itself.", ""]
    plot_torques(out / "torque_prediction.png", held_p.t, tau_meas,
                 {k: v for k, v in preds.items() if k != "prior"})
    if cfg["coverage"]["draws"] > 0:
        _coverage(cfg, models, data, bp, Whb, tau_meas, Zb, estimate.weighted, out, report, progress)
    return identified, theta_to_robot(true, jnp.asarray(models.prior_theta))


def _coverage(cfg, models, data, bp, Whb, tau_meas, Zb, weighted, out, report, progress):
    from jaxarm.sysid import coverage as cov
    from jaxarm.sysid import data as sd
    from jaxarm.sysid.estimators import instrumental_variables
    from jaxarm.sysid.parameters import robot_to_theta
    from jaxarm.sysid.regressor import stacked_regressor

    true, dcfg, draws = models.base, cfg["data"], cfg["coverage"]["draws"]
    base_true = np.asarray(bp.base(np.asarray(robot_to_theta(true))))

    def draw(noise_seed):  # new noise on the same noise-free log (generate_data's noise model)
        noisy, _ = sd.add_measurement_noise(data.train_clean, encoder_noise=float(dcfg["encoder_noise"]),
                                            torque_noise=float(dcfg["torque_noise"]), seed=noise_seed,
                                            derivatives=dcfg["derivatives"])
        d, _ = _prepare(noisy, cfg)
        return bp.base_regressor(stacked_regressor(true, d.q, d.qd, d.qdd, progress=False)), d.tau.reshape(-1)

    # IV: the run's own instruments for every draw (a simulation of the run's estimate: no
    # noise of any draw in it).
    estimate = None if Zb is None else (lambda Wb, y: instrumental_variables(Wb, y, Zb, true.dof, weighted=True))
    result = cov.standard_error_coverage(
        draw, base_true, cfg["seed"] + 1000 + np.arange(draws), heldout_regressor=Whb,
        heldout_tau=tau_meas, noise_floor=data.noise_floor, dof=true.dof, weighted=weighted, estimate=estimate,
        progress=progress)
    report.metrics["coverage"] = cov.summary(result)
    report.metrics["coverage"]["mean_z"] = dict(zip(bp.labels, result.z.mean(axis=0).tolist()))
    report.lines += cov.coverage_lines(result, bp.labels)
    cov.plot_coverage(out / "coverage.png", result, title=f"{true.name}: standard errors over noise draws")
    np.savez_compressed(out / "coverage.npz", z=result.z, seeds=result.seeds, labels=np.asarray(bp.labels),
                        rmse_over_noise=result.rmse_over_noise, well_excited_ok=result.well_excited_ok)


# ---------------------------------------------------------------- stage 3b: simulation-error fit

def _simulation_error(cfg, models, data, report, progress):
    from jaxarm.sysid import data as sd
    from jaxarm.sysid import estimators as est

    true, scfg, dcfg, lines = models.base, cfg["fit"], cfg["data"], report.lines
    try:
        free = [(str(f), int(j)) for f, j in scfg["free"]]
    except (TypeError, ValueError):
        raise ConfigError(f"fit.free={scfg['free']!r}; expected a list of [field, joint] pairs") from None
    # Synthetic: start off the truth (default +30 %); a log: start at the initial model itself.
    default = 1.0 if cfg["_log"] else 1.3
    factors = scfg["initial_factors"] if scfg["initial_factors"] is not None else [default] * len(free)
    if len(factors) != len(free):
        raise ConfigError(f"fit.initial_factors has {len(factors)} entries; fit.free has {len(free)}")
    init = true
    for (field, j), factor in zip(free, factors):
        if field not in est.shooting.SCALABLE or not 0 <= j < true.dof:
            raise ConfigError(f"fit.free: [{field}, {j}]; expected a field in {list(est.shooting.SCALABLE)} and a "
                              f"joint index 0..{true.dof - 1}")
        init = init.replace(**{field: getattr(init, field).at[j].multiply(factor)})
    f = dcfg["filter"]
    try:
        smooth = sd.with_derivatives(data.train, int(f["window"]), int(f["polyorder"]), filter_torque=False, trim=False)
    except ValueError as err:
        raise ConfigError(f"data.filter: {err}") from None
    fit = est.fit_simulation_error(init, data.train.t, data.train.q, data.train.tau, free, window=int(scfg["window"]),
                                   steps=int(scfg["steps"]), tol=float(scfg["tol"]),
                                   position_noise=1e-3 if cfg["_log"] else max(float(dcfg["encoder_noise"]), 1e-6),
                                   qd_init=smooth.qd, progress=progress, **data.sim)
    report.histories["simulation-error fit (LM)"] = fit.history
    identified = fit.robot
    windows = (len(data.train) - 1) // int(scfg["window"])
    report.metrics["samples"] = {"train_logged": len(data.train), "train_fitted": windows * int(scfg["window"]) + 1,
                                 "heldout_logged": len(data.heldout)}
    report.metrics.update(fit_iterations=fit.convergence.iterations, fit_convergence=fit.convergence.as_dict())
    rows = []
    for (field, j), factor in zip(free, factors):
        tv, iv, fv = (float(getattr(m, field)[j]) for m in (true, init, identified))
        if cfg["_log"]:  # no truth: the "true" column would be the initial model's value
            tv = None
        rows.append((f"{field}[{j + 1}]", tv, iv, fv, None if tv is None else abs(fv - tv) / abs(tv)))
    report.metrics["parameters"] = {r[0]: {"true": r[1], "initial": r[2], "identified": r[3], "rel_err": r[4]}
                                    for r in rows}
    cell = lambda x, f: "" if x is None else format(x, f)
    lines += [f"Training log: {len(data.train)} samples logged, {report.metrics['samples']['train_fitted']} used "
              f"({windows} shooting windows of {scfg['window']} steps).", "",
              f"Simulation-error fit (LM): {fit.convergence.sentence()}.", "",
              "| parameter | true | initial | identified | rel. err |", "|---|---|---|---|---|"]
    lines += [f"| {r[0]} | {cell(r[1], '.6g')} | {r[2]:.6g} | {r[3]:.6g} | {cell(r[4], '.3g')} |" for r in rows]
    lines += ["", "Only the listed parameters were fitted; every other parameter is the initial model's."]
    return identified, init


# ---------------------------------------------------------------- stage 4: free simulation

def _free_simulation(cfg, models, data, identified, initial, report):
    """Free simulation on the held-out log: restart from the logged state every ``horizon`` steps."""
    from jaxarm.sysid import estimators as est

    scfg, lines, dof = cfg["free_simulation"], report.lines, models.base.dof
    if scfg["enabled"] and data.heldout_clean is not None:
        horizon, stride = int(scfg["horizon"]), int(scfg["stride"])
        ref = data.heldout_clean if data.heldout.qd is None else data.heldout
        h_t, h_q, h_qd, h_tau = (x[::stride] for x in (ref.t, data.heldout.q, ref.qd, data.heldout.tau))
        sim_kw = dict(integrator=data.sim["integrator"], substeps=data.sim["substeps"] * stride,
                      dynamics=data.sim["dynamics"])
        q_ref = h_q[1: ((len(h_t) - 1) // horizon) * horizon + 1]
        free_rmse = {}
        compared = [("identified", identified), ("initial", initial)]
        if not cfg["_log"]:  # the truth's own error: restart noise and open-loop drift (the floor)
            compared.append(("true", models.base))
        for name, model in compared:
            sim_q = est.free_simulation(model, h_t, h_q, h_qd, h_tau, horizon, **sim_kw)
            free_rmse[name] = np.sqrt(np.mean((sim_q - q_ref) ** 2, axis=0)).tolist()
        m = report.metrics
        m["free_simulation_rmse"] = free_rmse
        m["free_simulation_improvement"] = float(np.linalg.norm(free_rmse["initial"]) /
                                                 max(np.linalg.norm(free_rmse["identified"]), 1e-300))
        lines += ["", f"Free simulation on the held-out log ({horizon}-step segments from logged states), "
                  "position RMSE per joint [rad | m]:", "",
                  "| model | " + " | ".join(f"q{j + 1}" for j in range(dof)) + " |", "|---" * (dof + 1) + "|"]
        lines += [f"| {k} | " + " | ".join(f"{x:.3g}" for x in v) + " |" for k, v in free_rmse.items()]
        lines += ["", f"Improvement (initial / identified, norm over joints): {m['free_simulation_improvement']:.3g}x"]
    if "heldout_torque_rmse" in report.metrics:
        lines += ["", "Held-out torque RMSE per joint [N m | N]:", "",
                  "| model | " + " | ".join(f"tau{j + 1}" for j in range(dof)) + " |", "|---" * (dof + 1) + "|"]
        lines += [f"| {k} | " + " | ".join(f"{x:.4g}" for x in v) + " |"
                  for k, v in report.metrics["heldout_torque_rmse"].items()]
        if data.noise_floor is not None:
            lines += ["| noise floor | " + " | ".join(f"{x:.4g}" for x in data.noise_floor) + " |"]


# ---------------------------------------------------------------- stage 5: run folder

def _write(cfg, models, identified, out, report, started):
    import jaxarm
    from jaxarm.sysid.parameters import parameter_names, robot_to_theta
    from jaxarm.sysid.report import plot_convergence

    plot_convergence(out / "convergence.png", report.histories)
    source = "synthetic data" if not cfg["_log"] else cfg["data"]["path"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = jaxarm.robot_to_dict(identified.replace(name=f"{models.base.name}_identified"),
                                    source=f"identified by jaxarm-sysid ({cfg['estimator']}) from {source}")
    (out / "model.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    m = report.metrics
    m["identified_theta"] = np.asarray(robot_to_theta(identified)).tolist()
    m["prior_theta"] = np.asarray(models.prior_theta).tolist()
    m["parameter_names"] = parameter_names(models.base)
    m["wall_time_s"] = time.perf_counter() - started
    report.lines += ["", f"Wall time: {m['wall_time_s']:.1f} s.", ""]
    (out / "report.md").write_text("\n".join(report.lines))
    (out / "metrics.json").write_text(json.dumps(m, indent=2))
