"""Identification from real logs: ``jaxarm-sysid`` with ``data.logs``.

One idea: identify a model from recorded joint logs and judge it the way a user would, on data
the fit has not seen, beside the models the user already has. Stages of ``identify``, in order:

1. **models** -- the initial model (``initial_model``: geometry, fixed constants, and the prior),
   the joint model (``joint_model``: offsets and friction law, ``jaxarm.sysid.joint_models``) and
   the models to compare with (``compare``: bundled names, YAML or URDF paths, each optionally with
   a joint model, e.g. Gaz et al.'s sigmoid friction).
2. **logs** -- every log read by ``jaxarm.sysid.readers.read_log`` (uneven time kept); held-out
   logs (``data.heldout_logs``) and/or a held-out time block of one log (``data.heldout_block``).
3. **folds** -- every training log cut into ``regularization.folds`` contiguous time blocks
   (``split_blocks``); block ``k`` of every log forms fold ``k``. Each block is filtered on its own
   (``prepare_logs``), so no derivative filter runs across a fold's edge or a log's seam.
4. **linear estimate** -- (weighted) least squares on the base regressor with the joint model's
   linear columns at its starting nonlinear values: the classical estimate, reported, not used.
5. **cross-validation** -- the regularised consistent fit (``fit_consistent_regularized``) on all
   folds but one, scored on the one left out, for each weight of the grid
   (``estimators.crossval``). The weight of the final model follows ``regularization.rule``
   (lowest mean held-out summed MSE, or the one-standard-error rule). With
   ``regularization.nested`` the reported figures are nested: for each outer fold the weight is
   chosen by the same rule on the other folds only, so the held-out fold never takes part in
   choosing its own weight (``K (K - 1) G`` more fits).
6. **final fit** -- on every training fold with the chosen weight; evaluated on the held-out
   data when there is any; ``model.yaml`` (what a ``Robot`` holds: rigid body, armature, friction
   projected onto ``viscous qd + coulomb tanh(qd / v_c)``) and ``joint_model.yaml`` (the full law,
   offsets included) written to the run folder with ``report.md``, ``metrics.json`` and plots
   (held-out torques, residuals over time, residual spectra, convergence).

Predictions of comparison models come from ``jaxarm.inverse_dynamics`` of the model itself, not
from the regressor, so the identified model's regressor is checked against the dynamics too.
"""

from __future__ import annotations

import dataclasses
import json
import time
import warnings
from pathlib import Path

import numpy as np
import yaml

from jaxarm.sysid.config import ConfigError, check_enough_rows, check_regressor_memory
from jaxarm.sysid.config import load_model as _load_robot

__all__ = ["identify", "DEFAULT_GRID"]

#: Regularisation weights tried when the config gives no ``regularization.grid``.
DEFAULT_GRID = (1e-7, 1e-6, 1e-5, 1e-4)


@dataclasses.dataclass(frozen=True)
class _Rows:
    """One prepared log (or block) as regressor rows."""

    t: np.ndarray          # (N,) [s]
    q: np.ndarray          # (N, n)
    qd: np.ndarray         # (N, n)
    qdd: np.ndarray        # (N, n)
    tau: np.ndarray        # (N, n) measured efforts at the kept samples
    W: np.ndarray          # (N n, 13 n) rigid-body regressor (sample-major)


@dataclasses.dataclass(frozen=True)
class _Compared:
    """A model to predict torques with: a robot, and optionally a joint law that replaces its friction."""

    name: str
    robot: object
    joint_spec: object = None
    joint_params: dict | None = None


def _joint_law(key, value, dof):
    """``(JointModel, params)`` from a mapping in ``to_dict``'s form, a published-coefficients
    mapping ``{model: gaz_sigmoid, phi1: [...], phi2: [...], phi3: [...]}``, or a YAML path to either."""
    import jax.numpy as jnp

    from jaxarm.sysid import joint_models as jm

    if isinstance(value, str):
        path = Path(value)
        if not path.is_file():
            raise ConfigError(f"{key}={value!r}: no such file")
        from jaxarm.model_io import load_yaml

        value = load_yaml(path.read_text(), str(path), ConfigError)
    if not isinstance(value, dict):
        raise ConfigError(f"{key}: expected a mapping; got {type(value).__name__}")
    try:
        if "spec" in value:
            spec, params = jm.from_dict(value)
        elif value.get("model") == "gaz_sigmoid":
            spec = jm.JointModel(offset=False, viscous=False, coulomb="gaz_sigmoid")
            params = {k: jnp.asarray(np.asarray(value[k], dtype=np.float64)) for k in ("phi1", "phi2", "phi3")}
        else:
            raise ConfigError(f"{key}: expected joint-model data ('spec' and 'parameters', as joint_model.yaml) or "
                              f"published coefficients ('model: gaz_sigmoid' with phi1, phi2, phi3); got keys "
                              f"{sorted(value)}")
    except (KeyError, TypeError, ValueError) as err:
        if isinstance(err, ConfigError):
            raise
        raise ConfigError(f"{key}: {err}") from None
    for name, p in params.items():
        if np.asarray(p).shape != (dof,):
            raise ConfigError(f"{key}.{name} has {np.asarray(p).size} value(s); the model has {dof} joints")
    return spec, params


def _compared_models(cfg, robot):
    out = [_Compared("initial", robot)]
    for k, entry in enumerate(cfg["compare"] or []):
        entry = {"robot": entry} if isinstance(entry, str) else entry
        other = _load_robot(f"compare[{k}].robot", entry["robot"])
        if other.dof != robot.dof:
            raise ConfigError(f"compare[{k}].robot={entry['robot']!r} has {other.dof} joints; the initial model has "
                              f"{robot.dof}")
        spec = params = None
        if entry.get("joint_model") is not None:
            spec, params = _joint_law(f"compare[{k}].joint_model", entry["joint_model"], robot.dof)
        out.append(_Compared(str(entry.get("name") or entry["robot"]), other, spec, params))
    return out


# ---------------------------------------------------------------- logs and folds

def _read(cfg, dof):
    from jaxarm.sysid import data as sd
    from jaxarm.sysid.readers import read_log

    dcfg = cfg["data"]
    names = dcfg["joint_names"]
    read = lambda source: read_log(source, dof, joint_names=names)
    logs = [read(s) for s in dcfg["logs"]]
    heldout = [read(s) for s in (dcfg["heldout_logs"] or [])]
    dropped = [0] * (len(logs) + len(heldout))
    if dcfg["drop_repeated"]:  # stale re-reads of the robot's state under the logger's later timestamp
        both = [sd.drop_repeated_states(log) for log in logs + heldout]
        logs, heldout = [b[0] for b in both[:len(logs)]], [b[0] for b in both[len(logs):]]
        dropped = [b[1] for b in both]
    block = dcfg["heldout_block"]
    if block is not None:
        index = int(block.get("log", 0))
        log, start, stop = logs[index], float(block["start"]), float(block["stop"])
        if not (log.t[0] <= start < log.t[-1]):
            raise ConfigError(f"data.heldout_block.start={start!r} lies outside log {index}'s time "
                              f"[{log.t[0]:.6g}, {log.t[-1]:.6g}] s")
        pieces = []
        for lo, hi in ((None, start), (stop, None)):
            try:
                piece = sd.time_slice(log, lo, hi)
            except ValueError:
                continue  # nothing of the log on that side of the block
            if len(piece) >= 2:
                pieces.append(piece)
        heldout.append(sd.time_slice(log, start, stop))
        logs = logs[:index] + pieces + logs[index + 1:]
    return logs, heldout, dropped


def _prepare(cfg, logs, what):
    from jaxarm.sysid.data import prepare_logs

    f = cfg["data"]["filter"]
    try:
        return prepare_logs(logs, window=int(f["window"]), polyorder=int(f["polyorder"]),
                            decimate=int(f["decimate"]), filter_torque=bool(f["filter_torque"]))
    except ValueError as err:
        raise ConfigError(f"data.filter ({what}): {err}") from None


def _rows(robot, prepared) -> list[_Rows]:
    from jaxarm.sysid.regressor import stacked_regressor

    check_regressor_memory("data.logs", sum(len(d) for d in prepared), robot.dof)
    out = []
    for d in prepared:
        W = stacked_regressor(robot, d.q, d.qd, d.qdd)  # numpy already: no copy
        out.append(_Rows(t=d.t, q=d.q, qd=d.qd, qdd=d.qdd, tau=d.tau, W=W))
    return out


def _folds(cfg, logs, robot):
    """Fold k = block k of every training log, each block prepared on its own: list of lists of _Rows."""
    from jaxarm.sysid.data import split_blocks

    folds = int(cfg["regularization"]["folds"])
    blocks = []
    for k, log in enumerate(logs):
        try:
            blocks.append(split_blocks(log, folds))
        except ValueError as err:
            raise ConfigError(f"regularization.folds={folds}: training log {k}: {err}") from None
    per_fold = [[b[k] for b in blocks] for k in range(folds)]
    return [_rows(robot, _prepare(cfg, fold, f"fold {k}")) for k, fold in enumerate(per_fold)]


def _stack(rows: list[_Rows]) -> _Rows:
    cat = lambda name: np.concatenate([getattr(r, name) for r in rows])
    return _Rows(t=cat("t"), q=cat("q"), qd=cat("qd"), qdd=cat("qdd"), tau=cat("tau"), W=cat("W"))


# ---------------------------------------------------------------- predictions

def _predict_compared(model: _Compared, rows: _Rows):
    """(N, n) efforts of a comparison model by its own inverse dynamics (+ its joint law)."""
    import jax
    import jax.numpy as jnp

    from jaxarm.dynamics import inverse_dynamics
    from jaxarm.sysid import joint_models as jm

    robot = model.robot
    if model.joint_spec is not None:  # the joint law replaces the model's own friction
        zero = jnp.zeros_like(robot.viscous)
        robot = robot.replace(viscous=zero, coulomb=zero)
    tau = np.asarray(_batched_id(robot, *(jnp.asarray(x, dtype=robot.mass.dtype) for x in (rows.q, rows.qd, rows.qdd))))
    if model.joint_spec is not None:
        tau = tau + np.asarray(jm.joint_torque(model.joint_spec, model.joint_params, jnp.asarray(rows.qd)))
    return tau


def _batched_id_impl(robot, q, qd, qdd):
    import jax

    from jaxarm.dynamics import inverse_dynamics

    return jax.vmap(inverse_dynamics, in_axes=(None, 0, 0, 0))(robot, q, qd, qdd)


_batched_id_jit = None


def _batched_id(robot, q, qd, qdd):
    global _batched_id_jit
    if _batched_id_jit is None:
        import jax

        _batched_id_jit = jax.jit(_batched_id_impl)
    return _batched_id_jit(robot, q, qd, qdd)


def _mse(pred, tau):
    return np.mean((np.asarray(pred) - np.asarray(tau)) ** 2, axis=0)


# ---------------------------------------------------------------- fits

@dataclasses.dataclass(frozen=True)
class _Problem:
    """What every fit of one run shares."""

    robot: object
    spec: object                 # JointModel
    prior_theta: np.ndarray      # (13 n,)
    joint_weights: np.ndarray    # (n,) row weights (1 / residual std of the linear estimate; ones for OLS)
    steps: int
    joint_prior: dict | None = None
    progress: bool = False


@dataclasses.dataclass(frozen=True)
class _Linear:
    """The classical estimate: least squares on the base regressor plus the joint model's linear columns."""

    result: object               # LeastSquaresResult
    base: object                 # BaseParameters of the rigid part
    names: list                  # parameter labels
    negative: list               # armature / friction entries that came out negative


def _linear_design(problem, bp, rows: _Rows):
    """[base rigid-body columns | joint linear columns at the starting nonlinear values]."""
    import jax.numpy as jnp

    from jaxarm.sysid import joint_models as jm

    n = problem.robot.dof
    spec = problem.spec
    rigid = np.asarray(bp.base_regressor(rows.W))
    start = jm.parameters_from_friction(spec, problem.prior_theta[11 * n: 12 * n], problem.prior_theta[12 * n:],
                                        spec.coulomb_velocity)
    cols = np.asarray(jm.stacked_columns(spec, start, jnp.asarray(rows.qd)))
    return np.concatenate([rigid, cols.reshape(rigid.shape[0], -1)], axis=1)


def _linear_estimate(problem, rows: _Rows, weighted: bool) -> _Linear:
    from jaxarm.sysid import joint_models as jm
    from jaxarm.sysid.estimators import least_squares
    from jaxarm.sysid.regressor import base_parameters

    n = problem.robot.dof
    columns = np.arange(11 * n)  # links and armature; friction comes from the joint model
    bp = base_parameters(problem.robot, rows.W, columns=columns)
    A = _linear_design(problem, bp, rows)
    check_enough_rows("data.logs (the training folds)", len(rows.t), n, A.shape[1])
    result = least_squares(A, rows.tau.reshape(-1), n, weighted=weighted)
    names = list(bp.labels) + jm.parameter_labels(problem.spec, n)[: A.shape[1] - len(bp.labels)]
    negative = [name for name, value in zip(names, result.theta)
                if (name.startswith(("Ia", "fv", "fc", "fs", "phi1"))) and value < 0]
    return _Linear(result=result, base=bp, names=names, negative=negative)


def _predict_linear(problem, linear: _Linear, rows: _Rows):
    return (_linear_design(problem, linear.base, rows) @ linear.result.theta).reshape(-1, problem.robot.dof)


def _joint_prior(problem, rows: _Rows):
    """The joint model's prior and start: the prior model's friction (``parameters_from_friction``),
    each non-negative level floored at 1 % of its joint's RMS effort. A level of exactly 0 (a model
    without friction) would start the fit where softplus is flat, and the data could not move it."""
    import jax.numpy as jnp

    from jaxarm.sysid import joint_models as jm

    n, spec, prior = problem.robot.dof, problem.spec, problem.prior_theta
    params = jm.parameters_from_friction(spec, prior[11 * n: 12 * n], prior[12 * n:], spec.coulomb_velocity)
    floor = 1e-2 * np.sqrt(np.mean(rows.tau ** 2, axis=0))
    kinds = jm.parameter_kinds(spec)
    return {k: jnp.maximum(v, floor) if kinds[k] == "nonnegative" else v for k, v in params.items()}


def _fit(problem, rows: _Rows, weight: float, init_x=None):
    from jaxarm.sysid.estimators.consistent import fit_consistent_regularized

    return fit_consistent_regularized(
        rows.W, rows.tau.reshape(-1), rows.qd, problem.robot.dof, problem.prior_theta, joint_model=problem.spec,
        prior_joint=problem.joint_prior, regularization=weight,
        weights=problem.joint_weights, steps=problem.steps, init_x=init_x, progress=problem.progress)


def _predict(fit, rows: _Rows):
    return np.asarray(fit.predict(rows.W, rows.qd)).reshape(-1, rows.q.shape[1])


@dataclasses.dataclass
class _CrossValidation:
    full: object                 # estimators.crossval.CrossValidation over all K folds (the final model's weight)
    nested_weights: list         # per outer fold, the weight chosen on the other folds only
    nested_mse: list             # per outer fold, (n,) held-out MSE of the fit with that weight
    seconds: tuple = (0.0, 0.0)  # wall time of the cross-validation with the final fit, and of the nested part


def _cross_validate(problem, folds, grid, rule, nested, on_fold) -> _CrossValidation:
    """Time-block cross-validation of the regularisation weight, and the final fit.

    ``estimators.crossval.cross_validate`` over all K folds gives, for every weight, the fit on
    K-1 folds scored on the fold left out, the weight of the final model (``rule``) and the final
    fit on every fold at that weight. The reported error of fold ``h`` is the chosen weight's entry
    of that table; with ``nested``, the weight for fold ``h`` is chosen by the same rule on the
    other folds only (an inner cross-validation, ``K (K - 1) G`` more fits), so the held-out fold
    never takes part in choosing its own weight.
    """
    from jaxarm.sysid.estimators.crossval import cross_validate

    K = len(folds)
    blocks = [(f.W, f.tau.reshape(-1), f.qd) for f in (_stack(fold) for fold in folds)]
    run = lambda chosen_blocks, refit: cross_validate(
        chosen_blocks, problem.robot.dof, problem.prior_theta, grid, joint_model=problem.spec,
        prior_joint=problem.joint_prior, weights=problem.joint_weights, steps=problem.steps, rule=rule,
        refit=refit)
    started = time.perf_counter()
    full = run(blocks, True)
    on_fold()
    full_s = time.perf_counter() - started
    weights = []
    for h in range(K):
        others = [b for k, b in enumerate(blocks) if k != h]
        inner = nested and len(others) >= 2 and len(grid) > 1
        weights.append(float(run(others, False).chosen) if inner else float(full.chosen))
        on_fold()
    rows = [int(np.flatnonzero(np.isclose(full.grid, w))[0]) for w in weights]
    return _CrossValidation(full=full, nested_weights=weights,
                            nested_mse=[full.mse[g, h] for h, g in enumerate(rows)],
                            seconds=(full_s, time.perf_counter() - started - full_s))


# ---------------------------------------------------------------- the pipeline

def identify(cfg: dict, out: Path, progress: bool = True) -> dict:
    """Run the real-log identification of a validated config (``jaxarm.sysid.config.validate``
    with ``data.logs``); write the run folder ``out``; return the metrics dict.

    Raises:
        ConfigError, LogFormatError: invalid config keys or logs, named.
    """
    from tqdm.auto import tqdm

    from jaxarm.sysid.parameters import robot_to_theta

    started = time.perf_counter()
    robot = _load_robot("initial_model", cfg["initial_model"])
    dof = robot.dof
    prior_theta = np.asarray(robot_to_theta(robot))
    prior_source = f"the initial model ({cfg['initial_model']})"
    if cfg["prior"]["robot"] is not None:
        other = _load_robot("prior.robot", cfg["prior"]["robot"])
        if other.joint_types != robot.joint_types:
            raise ConfigError(f"prior.robot={cfg['prior']['robot']!r}: joints {other.joint_types} differ from "
                              f"initial_model's {robot.joint_types}")
        prior_theta, prior_source = np.asarray(robot_to_theta(other)), f"model {cfg['prior']['robot']}"
    spec = _joint_spec(cfg, robot)
    compared = _compared_models(cfg, robot)
    timings = {}
    t0 = time.perf_counter()
    logs, heldout, dropped = _read(cfg, dof)
    timings["read"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    folds = _folds(cfg, logs, robot)
    held_rows = _rows(robot, _prepare(cfg, heldout, "held-out")) if heldout else []
    timings["filter_and_regressor"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    train = _stack([r for fold in folds for r in fold])
    weighted = cfg["estimator"] == "wls"
    problem = _Problem(robot=robot, spec=spec, prior_theta=prior_theta, joint_weights=np.ones(dof),
                       steps=int(cfg["fit"]["steps"]))
    linear = _linear_estimate(problem, train, weighted)
    problem = dataclasses.replace(problem, joint_prior=_joint_prior(problem, train))
    if weighted:
        problem = dataclasses.replace(problem, joint_weights=1.0 / np.maximum(linear.result.joint_sigma, 1e-12))
    timings["linear"] = time.perf_counter() - t0
    grid = _grid(cfg)
    nested = bool(cfg["regularization"]["nested"])
    bar = tqdm(total=1 + len(folds), desc="jaxarm-sysid: cross-validation and final fit"
               + (", then nested per fold" if nested else ""), disable=not progress)
    t0 = time.perf_counter()
    cv = _cross_validate(problem, folds, grid, cfg["regularization"]["rule"], nested, on_fold=lambda: bar.update(1))
    bar.close()
    timings["cross_validation_and_final_fit"], nested_s = cv.seconds
    if nested:
        timings["nested_cross_validation"] = nested_s
    weight, final = float(cv.full.chosen), cv.full.fit

    t0 = time.perf_counter()
    # Cross-validated comparison: the fold predictions beside every compared model.
    stacked = [_stack(fold) for fold in folds]
    cv_mse = {"identified": cv.nested_mse}
    cv_mse["linear (WLS)" if weighted else "linear (OLS)"] = [
        _mse(_predict_linear(problem, _linear_estimate(problem, _stack([stacked[k] for k in range(len(folds)) if k != h]),
                                                       weighted), stacked[h]), stacked[h].tau)
        for h in range(len(folds))]
    fold_preds = {}
    for model in compared:
        whole = _predict_compared(model, _stack(stacked))  # one compiled call for every fold
        fold_preds[model.name] = np.split(whole, np.cumsum([len(f.t) for f in stacked])[:-1])
        cv_mse[model.name] = [_mse(p, f.tau) for p, f in zip(fold_preds[model.name], stacked)]
    counts = [len(f.t) for f in stacked]
    pooled = {name: np.average(np.stack(v), axis=0, weights=counts) for name, v in cv_mse.items()}

    out.mkdir(parents=True, exist_ok=True)
    held = None
    if held_rows:
        h = _stack(held_rows)
        preds = {"identified": _predict(final, h),
                 "linear (WLS)" if weighted else "linear (OLS)": _predict_linear(problem, linear, h)}
        for model in compared:
            preds[model.name] = _predict_compared(model, h)
        held = (h, preds)
    else:  # the plots show the last time block, predicted by a fit on the others with its nested weight
        h = stacked[-1]
        others = _stack([f for k, f in enumerate(stacked) if k != len(stacked) - 1])
        last = (h, {"identified": _predict(_fit(problem, others, cv.nested_weights[-1], init_x=final.x), h),
                    **{name: p[-1] for name, p in fold_preds.items()}})

    identified_robot, law = _to_models(problem, final)
    timings["comparison"] = time.perf_counter() - t0
    metrics = _metrics(cfg, robot, spec, logs, heldout, folds, held_rows, cv, weight, final, linear, pooled,
                       cv_mse, counts, held, timings, prior_source, started)
    metrics["samples"]["repeated_rows_dropped"] = dropped
    _write(out, robot, identified_robot, law, metrics, final, held if held is not None else last,
           held is not None)
    return metrics


def _to_models(problem, fit):
    """(Robot with what it can hold, joint_model.yaml mapping with the full law and offsets)."""
    import jax.numpy as jnp

    from jaxarm.sysid import joint_models as jm
    from jaxarm.sysid.parameters import theta_to_robot

    robot = theta_to_robot(problem.robot, jnp.asarray(fit.theta))
    robot = jm.to_robot(problem.spec, fit.joint_params, robot)
    return robot, jm.to_dict(problem.spec, fit.joint_params)


def _joint_spec(cfg, robot):
    from jaxarm.sysid import joint_models as jm

    given = cfg["joint_model"]
    if given is None:  # what the Robot itself holds: viscous + tanh Coulomb at its own v_c
        return jm.JointModel(offset=False, viscous=True, coulomb="tanh",
                             coulomb_velocity=float(robot.coulomb_velocity))
    given = dict(given)
    if given.get("coulomb_velocity", None) is None:  # absent or null: the initial model's own v_c
        given["coulomb_velocity"] = float(robot.coulomb_velocity)
    try:
        return jm.JointModel(**given)
    except TypeError as err:
        raise ConfigError(f"joint_model: {err}; valid keys: "
                          f"{[f.name for f in dataclasses.fields(jm.JointModel)]}") from None
    except ValueError as err:
        raise ConfigError(f"joint_model: {err}") from None


def _grid(cfg):
    reg = cfg["regularization"]
    if reg["grid"] is not None:
        return sorted(float(x) for x in reg["grid"])
    if reg["weight"] != "cv":
        return [float(reg["weight"])]
    # Weights of the summed divergence relative to the normalised residual. 0 is left out: there the
    # links the data cannot see creep along the physical boundary and the fit need not converge.
    return list(DEFAULT_GRID)


def _metrics(cfg, robot, spec, logs, heldout, folds, held_rows, cv, weight, final, linear, pooled, cv_mse,
             counts, held, timings, prior_source, started):
    summed = {name: float(v.sum()) for name, v in pooled.items()}
    initial = summed["initial"]
    ls = linear.result
    m = {
        "robot": robot.name, "estimator": cfg["estimator"], "data": "logs", "prior": prior_source,
        "logs": [log.source or f"log {k}" for k, log in enumerate(logs)],
        "heldout_logs": [log.source or f"log {k}" for k, log in enumerate(heldout)],
        "samples": {"train_logged": int(sum(len(log) for log in logs)),
                    "train_fitted": int(sum(counts)), "fold_samples": [int(c) for c in counts],
                    "heldout_logged": int(sum(len(log) for log in heldout)),
                    "heldout_compared": int(sum(len(r.t) for r in held_rows))},
        "joint_model": dataclasses.asdict(spec),
        "regularization": {"grid": np.asarray(cv.full.grid).tolist(), "chosen": weight, "rule": cv.full.rule,
                           "cv_mean_summed_mse": np.asarray(cv.full.mean).tolist(),
                           "cv_fits_converged": np.asarray(cv.full.converged).tolist(),
                           "nested": bool(cfg["regularization"]["nested"]),
                           "nested_weights": [float(w) for w in cv.nested_weights]},
        "cv_folds": len(folds),
        "cv_mse": {name: [np.asarray(x).tolist() for x in v] for name, v in cv_mse.items()},
        "cv_pooled_mse": {name: v.tolist() for name, v in pooled.items()},
        "cv_pooled_rmse": {name: np.sqrt(v).tolist() for name, v in pooled.items()},
        "cv_summed_mse": summed,
        "cv_reduction_vs_initial": {name: 1.0 - v / initial for name, v in summed.items()},
        "identified_joint_parameters": {k: np.asarray(v).tolist() for k, v in final.joint_params.items()},
        "identified_theta": np.asarray(final.theta).tolist(),
        "fit_convergence": final.convergence.as_dict(),
        "fit_terms": {k: float(v) for k, v in final.terms.items()},
        "linear_estimate": {"parameters": len(ls.theta), "negative": linear.negative,
                            "joint_sigma": np.asarray(ls.joint_sigma).tolist()},
        "timings_s": timings,
    }
    from jaxarm.sysid.parameters import is_physically_consistent

    m["consistent"] = bool(np.all(is_physically_consistent(final.theta)))
    if held is not None:
        h, preds = held
        m["heldout_torque_rmse"] = {name: np.sqrt(_mse(p, h.tau)).tolist() for name, p in preds.items()}
    m["identification_time_s"] = float(sum(v for k, v in timings.items()
                                           if k not in ("comparison", "nested_cross_validation")))
    m["wall_time_s"] = time.perf_counter() - started
    return m


def _table(names, rows, fmt=".4g"):
    lines = ["| model | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for label, values in rows:
        lines.append(f"| {label} | " + " | ".join(format(float(v), fmt) for v in values) + " |")
    return lines


def _write(out, robot, identified_robot, law, m, final, shown, is_heldout):
    import jaxarm
    from jaxarm.sysid.report import plot_convergence, plot_residual_spectra, plot_residuals, plot_torques

    dof = robot.dof
    joints = [f"j{j + 1}" for j in range(dof)]
    lines = [f"# System identification of {robot.name} from {len(m['logs'])} log(s)", ""]
    lines += [f"Logs: {', '.join(m['logs'])}. {m['samples']['train_logged']} samples logged, "
              f"{m['samples']['train_fitted']} fitted in {m['cv_folds']} contiguous time blocks "
              f"({', '.join(str(c) for c in m['samples']['fold_samples'])} samples), each filtered on its own."
              + (f" Rows repeating the previous row's state dropped (data.drop_repeated), per log: "
                 f"{m['samples']['repeated_rows_dropped']}." if any(m["samples"]["repeated_rows_dropped"]) else ""), ""]
    lines += [f"Joint model: `{m['joint_model']}`. Prior: {m['prior']}.", ""]
    reg = m["regularization"]
    lines += [f"Regularisation toward the prior (log-det divergence of the pseudo-inertias): grid {reg['grid']}, "
              f"mean held-out summed MSE {[float(f'{x:.4g}') for x in reg['cv_mean_summed_mse']]}; chosen weight "
              f"{reg['chosen']:g} (rule '{reg['rule']}')."
              + (f" Nested choices, per outer fold: {reg['nested_weights']}." if reg["nested"] else ""), ""]
    lines += [f"Final fit: {final.convergence.sentence()}; physically consistent: {m['consistent']}.", ""]
    choice = ("its weight chosen on those blocks only (nested cross-validation)" if reg["nested"] else
              f"its weight the one chosen over all blocks (not nested: the held-out block took part in choosing it "
              f"among {len(reg['grid'])})")
    lines += ["## Cross-validated held-out torque RMSE per joint [N m | N]", "",
              f"Each of the {m['cv_folds']} time blocks held out in turn: the identified and linear models are fitted "
              f"on the other blocks, the identified model with {choice}; the other models are used as they are.", ""]
    lines += _table(joints + ["summed MSE", "change vs initial"],
                    [(name, list(np.sqrt(np.asarray(v))) + [m["cv_summed_mse"][name],
                                                            -m["cv_reduction_vs_initial"][name]])
                     for name, v in m["cv_pooled_mse"].items()])
    lines += ["", "(`change vs initial`: relative change of the summed MSE; negative is better.)", ""]
    if "heldout_torque_rmse" in m:
        lines += ["## Held-out logs: torque RMSE per joint [N m | N]", ""]
        lines += _table(joints, list(m["heldout_torque_rmse"].items()))
        lines += [""]
    le = m["linear_estimate"]
    lines += ["## Linear estimate (for comparison)", "",
              f"{m['estimator'].upper()} on the base regressor with the joint model's linear columns: "
              f"{le['parameters']} parameters; negative armature/friction: {', '.join(le['negative']) or 'none'}.", ""]
    t = m["timings_s"]
    lines += [f"Identification: {m['identification_time_s']:.1f} s; with the evaluation {m['wall_time_s']:.1f} s ("
              + ", ".join(f"{k} {v:.1f} s" for k, v in t.items()) + ").", ""]
    (out / "report.md").write_text("\n".join(lines))
    (out / "metrics.json").write_text(json.dumps(m, indent=2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec_dict = jaxarm.robot_to_dict(identified_robot.replace(name=f"{robot.name}_identified"),
                                         source=f"identified by jaxarm-sysid from {', '.join(m['logs'])}")
    (out / "model.yaml").write_text(yaml.safe_dump(spec_dict, sort_keys=False))
    (out / "joint_model.yaml").write_text(yaml.safe_dump(law, sort_keys=False))
    plot_convergence(out / "convergence.png", {"final fit": final.history})
    h, preds = shown
    where = "held-out logs" if is_heldout else "last time block, held out"
    plot_torques(out / "torque_prediction.png", h.t, h.tau, preds, title=f"torque prediction: {where}")
    plot_residuals(out / "residuals.png", h.t, h.tau, preds, title=f"residuals: {where}")
    plot_residual_spectra(out / "residual_spectrum.png", h.t, h.tau, preds, title=f"residual spectrum: {where}")
