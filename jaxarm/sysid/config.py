"""The ``jaxarm-sysid`` config: schema, defaults and validation (every key, at every level).

A config is a YAML mapping (examples in ``configs/sysid/``, keys in ``docs/sysid.md``). Unknown
keys are rejected at every level with the key's dotted path and the valid names (as
``jaxarm-train`` does), so ``fit: {step: 5}`` or ``data: {filter: {decimat: 10}}`` fail before any
work instead of being ignored; so are keys that do nothing for the chosen data or estimator
(``data.rate`` with a log, ``fit.free`` with least squares, ``iv`` without ``estimator: iv``).

Two kinds of data, and the model key says which model it is:

* synthetic (no ``data.path``): ``robot`` is the true model the data are generated from; the
  starting model of the consistent fit is the prior (``prior.perturbation``: the truth off by up
  to this fraction, default 0.3; or ``prior.robot``: a model file).
* a log (``data.path``): ``initial_model`` is the model whose parameters are re-estimated
  (geometry, the fixed constants, and the prior that holds what the data cannot see). The prior
  is that model itself unless ``prior`` says otherwise. The old spelling ``robot`` still works
  with a log and prints a deprecation note.
"""

from __future__ import annotations

import copy
import math
import sys

from jaxarm import errors as _errors
from jaxarm.errors import short_repr

__all__ = ["ConfigError", "validate", "check_enough_rows", "check_regressor_memory", "REGRESSOR_BYTES_LIMIT", "run_memory_estimate",
           "regressor_bytes", "PEAK_FACTOR", "load_model",
           "ESTIMATORS", "LEAST_SQUARES", "SOLVERS"]

ESTIMATORS = ("ols", "wls", "iv", "simulation_error")
LEAST_SQUARES = ("ols", "wls", "iv")          # followed by the consistent fit
SOLVERS = ("lm", "lbfgs", "optimistix_lm")

NUMBER = (int, float)

# section -> {key: (types, default)}; a nested mapping is given as a dict instead of a tuple.
_FILTER = {"window": (int, 31), "polyorder": (int, 4), "decimate": (int, 1), "filter_torque": (bool, False)}
_DATA_SYNTHETIC = {
    "duration": (NUMBER, 20.0), "rate": (NUMBER, 200.0), "encoder_noise": (NUMBER, 0.0),
    "torque_noise": (NUMBER, 0.0), "method": (str, "inverse_dynamics"), "derivatives": (str, "exact"),
}
_DATA_LOG = {"path": (str, None), "heldout_path": (str, None)}
# Real logs (jaxarm.sysid.log_identification): several logs, held-out logs or a held-out time block.
_DATA_LOGS = {"logs": (list, None), "heldout_logs": (list, None), "heldout_block": (dict, None),
              "joint_names": (list, None), "drop_repeated": (bool, False)}
_DATA_COMMON = {"integrator": (str, "rk4"), "substeps": (int, 4), "dynamics": (str, "reference"), "filter": _FILTER}
_FIT_LINEAR = {"steps": (int, 300), "solver": (str, "lm"), "tol": (NUMBER, 1e-14), "chi2_tol": (NUMBER, 1e-4)}
_FIT_SHOOTING = {"steps": (int, 50), "free": (list, None), "initial_factors": (list, None), "window": (int, 20),
                 "tol": (NUMBER, 1e-10)}
SCHEMA = {
    "robot": (str, None),
    "initial_model": (str, None),
    "true_overrides": (dict, None),
    "output": (str, "runs/sysid"),
    "seed": (int, 0),
    "estimator": (str, "wls"),
    "excitation": {"harmonics": (int, 5), "period": (NUMBER, 10.0), "margin": (NUMBER, 0.1),
                   "optimize_steps": (int, 0)},
    "data": {**_DATA_SYNTHETIC, **_DATA_LOG, **_DATA_LOGS, **_DATA_COMMON},
    "heldout": {"duration": (NUMBER, 10.0), "start": (NUMBER, 3.3)},
    "prior": {"perturbation": (NUMBER, None), "robot": (str, None)},
    "fit": {**_FIT_LINEAR, **_FIT_SHOOTING},
    "iv": {"iterations": (int, 3), "tol": (NUMBER, 0.05), "frequency": (NUMBER, 20.0), "damping_ratio": (NUMBER, 1.0)},
    "free_simulation": {"enabled": (bool, True), "horizon": (int, 50), "stride": (int, 1)},
    "coverage": {"draws": (int, 0)},
    # Real logs only (data.logs):
    "joint_model": (dict, None),
    "regularization": {"weight": ((int, float, str), "cv"), "grid": (list, None), "folds": (int, 3),
                       "rule": (str, "min"), "nested": (bool, False)},
    "compare": (list, None),
}
_LOGS_ONLY = ("joint_model", "regularization", "compare")


class ConfigError(_errors.ConfigError):
    """A ``jaxarm-sysid`` config is invalid (the message names the key and what was expected)."""


def _type_name(types) -> str:
    types = types if isinstance(types, tuple) else (types,)
    names = {int: "an integer", float: "a number", bool: "true/false", str: "a string", list: "a list",
             dict: "a mapping"}
    if types == NUMBER:
        return "a number"
    if set(types) == {int, float, str}:
        return "a number or a string"
    return " or ".join(names[t] for t in types)


def _check_leaf(path, value, types):
    types = types if isinstance(types, tuple) else (types,)
    if value is None:
        return value
    if bool in types:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{path}={short_repr(value)}; expected {_type_name(types)}")
    if isinstance(value, bool):  # YAML true/false is not a number
        raise ConfigError(f"{path}={short_repr(value)}; expected {_type_name(types)}")
    if int in types and float not in types and isinstance(value, float) and value.is_integer():
        return int(value)
    if not isinstance(value, types):
        raise ConfigError(f"{path}={short_repr(value)}; expected {_type_name(types)}")
    return value


def _walk(section: dict, schema: dict, prefix: str) -> dict:
    if not isinstance(section, dict):
        raise ConfigError(f"{prefix or 'config'}={short_repr(section)}; expected a mapping with keys {sorted(schema)}")
    unknown = sorted(set(section) - set(schema), key=str)
    if unknown:
        where = f"{prefix}: " if prefix else ""
        raise ConfigError(f"{where}unknown key(s) {[str(k) for k in unknown]}; valid: {sorted(schema)}")
    out = {}
    for key, value in section.items():
        spec, path = schema[key], f"{prefix}.{key}" if prefix else key
        out[key] = _walk(value if value is not None else {}, spec, path) if isinstance(spec, dict) \
            else _check_leaf(path, value, spec[0])
    return out


def _reject(section: dict, keys, prefix: str, why: str):
    present = [k for k in keys if k in section]
    if present:
        raise ConfigError(f"{', '.join(f'{prefix}.{k}' for k in present)}: {why}")


def _fill(section: dict, schema: dict) -> dict:
    out = dict(section)
    for key, spec in schema.items():
        if isinstance(spec, dict):
            out[key] = _fill(out.get(key) or {}, spec)
        elif key not in out or out[key] is None:
            out[key] = spec[1]
    return out


def validate(config, origin: str = "config", warn=None) -> dict:
    """A validated copy of ``config`` with every default filled in.

    Args:
        origin: the file name, for messages.
        warn: called with a deprecation note (default: print to stderr).

    Raises:
        ConfigError: naming the key (dotted path), the value and what is valid.
    """
    warn = warn or (lambda text: print(f"jaxarm-sysid: {text}", file=sys.stderr))
    if not isinstance(config, dict):
        raise ConfigError(f"{origin}: expected a mapping at the top level; got {type(config).__name__}")
    cfg = _walk(copy.deepcopy(config), SCHEMA, "")
    data = cfg.get("data", {})
    logs = data.get("logs") is not None
    if logs and data.get("path") is not None:
        raise ConfigError("give data.logs (a list of logs) or data.path (one log), not both")
    if not logs:
        _reject(data, _DATA_LOGS, "data", "goes with data.logs (a list of logs: jaxarm.sysid.log_identification); "
                "data.path is the single-log form without it")
        for key in _LOGS_ONLY:
            if key in cfg:
                raise ConfigError(f"{key}: goes with data.logs (real logs: jaxarm.sysid.log_identification)")
    log = data.get("path") is not None or logs
    estimator = cfg.get("estimator", "wls")
    if estimator not in ESTIMATORS:
        raise ConfigError(f"estimator={estimator!r}; expected one of {list(ESTIMATORS)}")
    if logs and estimator == "simulation_error":
        raise ConfigError(f"estimator={estimator!r}: with data.logs use 'wls' or 'ols' (the linear estimate "
                          "reported beside the regularised consistent fit); the simulation-error fit takes one "
                          "uniformly sampled log as data.path")

    # Which model is which.
    if log:
        if cfg.get("robot") is not None and cfg.get("initial_model") is not None:
            raise ConfigError("give 'initial_model' (the starting model) and not 'robot' as well; with a log "
                              "(data.path) both would name the model to re-estimate")
        if cfg.get("robot") is not None:
            warn("deprecated: with a log (data.path) the model is the starting model whose parameters are "
                 "re-estimated; call the key 'initial_model' instead of 'robot'")
            cfg["initial_model"] = cfg.pop("robot")
        if cfg.get("initial_model") is None:
            raise ConfigError(f"{origin}: with a log (data.path) give 'initial_model': the model (bundled name or "
                              "YAML path) whose parameters are re-estimated")
        _reject(data, _DATA_SYNTHETIC, "data", "for synthetic data only; with data.path the log's own samples are used")
        for key, why in (("heldout", "synthetic held-out log; with data.path give data.heldout_path"),
                         ("excitation", "synthetic excitation; with data.path the log is the excitation"),
                         ("true_overrides", "changes the true model of synthetic data; with data.path there is none")):
            if key in cfg:
                raise ConfigError(f"{key}: {why}")
        if estimator == "iv":
            raise ConfigError("estimator='iv' simulates the experiment (its reference trajectory and control law), "
                              "which jaxarm-sysid knows for synthetic data only; with a log (data.path, data.logs) use 'wls'")
    else:
        if cfg.get("initial_model") is not None:
            raise ConfigError("initial_model is the starting model of a log (data.path); for synthetic data 'robot' "
                              "is the true model and 'prior' the starting point of the fit")
        if cfg.get("robot") is None:
            raise ConfigError(f"{origin}: expected at least a 'robot' key (the true model of synthetic data), "
                              "or data.path and 'initial_model' for a log")
        _reject(data, ("heldout_path",), "data", "a held-out log goes with data.path (a log); synthetic data "
                "generate their held-out set (heldout.duration, heldout.start)")

    # What the estimator uses.
    fit = cfg.get("fit", {})
    if estimator == "simulation_error":
        _reject(fit, set(_FIT_LINEAR) - set(_FIT_SHOOTING), "fit", "for the least-squares estimators (ols, wls, iv); "
                "the simulation-error fit is Levenberg-Marquardt over fit.free")
        if fit.get("free") is None:
            raise ConfigError("fit.free: the simulation-error fit needs a list of [field, joint] pairs, "
                              "e.g. [[mass, 1], [viscous, 0]]")
        _reject(cfg.get("coverage", {}), ("draws",), "coverage", "repeats a least-squares fit (ols, wls, iv)")
        _reject(data.get("filter", {}), ("decimate", "filter_torque"), "data.filter",
                "the simulation-error fit uses every logged sample and the raw efforts (the filter only "
                "initialises the shooting nodes' velocities: window, polyorder)")
    else:
        _reject(fit, set(_FIT_SHOOTING) - set(_FIT_LINEAR), "fit",
                f"for estimator 'simulation_error' (this config's estimator is {estimator!r})")
        solver = fit.get("solver", "lm")
        if solver not in SOLVERS:
            raise ConfigError(f"fit.solver={solver!r}; expected one of {list(SOLVERS)}")
    if "iv" in cfg and estimator != "iv":
        raise ConfigError(f"iv: settings of estimator 'iv' (this config's estimator is {estimator!r})")
    if not log and data.get("derivatives", "exact") == "exact" and estimator != "simulation_error":
        _reject(data.get("filter", {}), ("window", "polyorder", "filter_torque"), "data.filter",
                "data.derivatives is 'exact' (qd, qdd logged), so no derivative filter runs; only "
                "data.filter.decimate applies")

    cfg = _fill(cfg, SCHEMA)
    if cfg["prior"]["perturbation"] is None:
        cfg["prior"]["perturbation"] = 0.0 if log else 0.3
    given_fit = (config.get("fit") or {}) if isinstance(config.get("fit"), dict) else {}
    given_filter = ((config.get("data") or {}).get("filter") or {})
    defaults = _FIT_SHOOTING if cfg["estimator"] == "simulation_error" else _FIT_LINEAR
    for key in ("steps", "tol"):
        if given_fit.get(key) is None:
            cfg["fit"][key] = defaults[key][1]
    if cfg["estimator"] == "simulation_error":  # the shooting nodes' velocity filter: short by default
        for key, value in (("window", 21), ("polyorder", 3)):
            if key not in given_filter:
                cfg["data"]["filter"][key] = value
    _check_values(cfg)
    if logs:
        _check_logs(cfg)
    cfg["_log"] = log
    cfg["_logs"] = logs
    cfg["_filter_given"] = sorted(given_filter)
    return cfg


def _check_values(cfg):
    data, f = cfg["data"], cfg["data"]["filter"]
    for key in ("window", "polyorder", "decimate", "substeps"):
        section = f if key != "substeps" else data
        value = section[key]
        if value < (0 if key == "polyorder" else 1):
            raise ConfigError(f"data{'.filter' if key != 'substeps' else ''}.{key}={value!r}; expected a positive integer")
    if f["window"] % 2 == 0 or f["window"] <= f["polyorder"]:
        raise ConfigError(f"data.filter.window={f['window']}: expected an odd number of samples > "
                          f"data.filter.polyorder={f['polyorder']}")
    for key in ("method",):
        if data[key] not in ("inverse_dynamics", "simulate"):
            raise ConfigError(f"data.method={data[key]!r}; expected 'inverse_dynamics' or 'simulate'")
    from jaxarm.sim import DYNAMICS  # the simulator's own list (imports jax, which validation needs anyway)

    if data["dynamics"] not in DYNAMICS:
        raise ConfigError(f"data.dynamics={data['dynamics']!r}; expected one of {list(DYNAMICS)}")
    if data["derivatives"] not in ("exact", "none"):
        raise ConfigError(f"data.derivatives={data['derivatives']!r}; expected 'exact' or 'none'")
    draws = cfg["coverage"]["draws"]
    if draws < 0:
        raise ConfigError(f"coverage.draws={draws!r}; expected a non-negative integer")
    if draws > 0 and (cfg["data"]["path"] is not None or float(data["torque_noise"]) <= 0):
        raise ConfigError(f"coverage.draws={draws} needs synthetic data (no data.path), data.torque_noise > 0 "
                          f"(got {float(data['torque_noise'])!r}) and estimator 'ols', 'wls' or 'iv' (got "
                          f"{cfg['estimator']!r}): the truth and the noise floor must be known")


_HELDOUT_BLOCK = ("log", "start", "stop")


def _check_logs(cfg):
    """The real-log keys (``data.logs`` and what goes with it)."""
    data = cfg["data"]
    for key in ("logs", "heldout_logs"):
        entries = data[key]
        if entries is None:
            continue
        if key == "logs" and not entries:
            raise ConfigError("data.logs=[]: expected at least one log (a path or a mapping with 'format')")
        for k, entry in enumerate(entries):
            if not isinstance(entry, (str, dict)):
                raise ConfigError(f"data.{key}[{k}]={short_repr(entry)}; expected a path or a mapping "
                                  "(e.g. {format: text, time: ..., q: ..., tau: ...})")
    block = data["heldout_block"]
    if block is not None:
        unknown = sorted(set(block) - set(_HELDOUT_BLOCK), key=str)
        if unknown:
            raise ConfigError(f"data.heldout_block: unknown key(s) {unknown}; valid: {list(_HELDOUT_BLOCK)}")
        for key in ("start", "stop"):
            value = block.get(key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"data.heldout_block.{key}={short_repr(value)}; expected a time [s]")
        if not block["stop"] > block["start"]:
            raise ConfigError(f"data.heldout_block: stop={block['stop']!r} must be after start={block['start']!r}")
        index = block.get("log", 0)
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(data["logs"]):
            raise ConfigError(f"data.heldout_block.log={short_repr(index)}; expected an index 0..{len(data['logs']) - 1} "
                              "into data.logs")
    names = data["joint_names"]
    if names is not None and (not names or not all(isinstance(x, str) for x in names)):
        raise ConfigError(f"data.joint_names={short_repr(names)}; expected a list of joint names in the model's order")
    reg = cfg["regularization"]
    weight = reg["weight"]
    if isinstance(weight, str) and weight != "cv":
        raise ConfigError(f"regularization.weight={weight!r}; expected a number >= 0 or 'cv' (chosen by "
                          "cross-validation on time blocks)")
    if not isinstance(weight, str) and not weight >= 0:
        raise ConfigError(f"regularization.weight={weight!r}; expected a number >= 0 or 'cv'")
    if reg["rule"] not in ("min", "1se"):
        raise ConfigError(f"regularization.rule={reg['rule']!r}; expected 'min' (lowest mean held-out MSE) or "
                          "'1se' (the largest weight within one standard error of it)")
    if reg["folds"] < 2:
        raise ConfigError(f"regularization.folds={reg['folds']!r}; expected at least 2 contiguous time blocks")
    grid = reg["grid"]
    if grid is not None and (not grid or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and x >= 0
                                                  for x in grid)):
        raise ConfigError(f"regularization.grid={short_repr(grid)}; expected a list of weights >= 0")
    for k, entry in enumerate(cfg["compare"] or []):
        if isinstance(entry, str):
            continue
        if not isinstance(entry, dict) or "robot" not in entry or set(entry) - {"name", "robot", "joint_model"}:
            raise ConfigError(f"compare[{k}]={short_repr(entry)}; expected a model name/path or a mapping with "
                              "'robot' (name or path) and optional 'name', 'joint_model' (a mapping or a YAML path)")


def check_enough_rows(what, samples, dof, parameters):
    """Refuse a fit with no more samples than identifiable parameters. Each sample gives ``dof``
    rows, but of one instant: with fewer samples than parameters least squares fits the noise
    (estimates of any size, standard errors from a handful of residual degrees of freedom)."""
    if samples <= parameters:
        raise ConfigError(f"{what}: {samples} sample(s) (x {dof} joint(s) = {samples * dof} regressor rows) for "
                          f"{parameters} identifiable parameters; a fit needs more samples than parameters "
                          "(a longer log, less decimation, or a shorter filter window)")


#: Largest estimated peak memory of a run [bytes] (``run_memory_estimate``); above it the run is
#: refused up front with the estimate.
REGRESSOR_BYTES_LIMIT = 8 * 2**30
#: Peak resident memory of a least-squares run per byte of its training regressor, from
#: ``/usr/bin/time -v jaxarm-sysid`` on rrpr CSV logs (docs/errors.md, "Limits on work": 3.6 at
#: 2e5 samples, 3.9 at 1e6), rounded up to cover both: the regressor, its base columns and the
#: least-squares fit's weighted, scaled and factored copies of them.
PEAK_FACTOR = 4.0
#: What a run holds besides the regressors [bytes]: the interpreter, JAX, the compiled code and
#: the plots (0.55-0.66 GiB measured on small logs).
BASE_BYTES = 3 * 2**28


def regressor_bytes(samples, dof) -> int:
    """Size of the float64 stacked regressor of ``samples`` samples: ``samples * dof * 13 dof * 8`` bytes."""
    return int(samples) * dof * 13 * dof * 8


def run_memory_estimate(samples, dof, extra_samples=0) -> int:
    """Estimated peak memory [bytes] of a run whose training regressor has ``samples`` samples,
    plus ``extra_samples`` in regressors built besides it (a separate held-out log):
    ``BASE_BYTES + PEAK_FACTOR * regressor + held-out regressor``."""
    return int(BASE_BYTES + PEAK_FACTOR * regressor_bytes(samples, dof) + regressor_bytes(extra_samples, dof))


def check_regressor_memory(what, samples, dof, limit=None, extra_samples=0) -> int:
    """The float64 stacked regressor's size [bytes] (``regressor_bytes``); the run is refused up
    front, with its estimated peak (``run_memory_estimate``), when that estimate is above ``limit``,
    instead of running out of memory after minutes. ``limit``: default ``REGRESSOR_BYTES_LIMIT``.

    Raises:
        ConfigError: naming ``what``, the sample count, the regressor's size, the estimated peak,
            the limit and the fix (``data.filter.decimate``).
    """
    limit = REGRESSOR_BYTES_LIMIT if limit is None else limit
    size = regressor_bytes(samples, dof)
    peak = run_memory_estimate(samples, dof, extra_samples)
    if peak > limit:
        held = f" (+ {extra_samples} held-out)" if extra_samples else ""
        raise ConfigError(f"{what}: {samples}{held} samples after the filter and data.filter.decimate need a "
                          f"{size / 2**30:.1f} GiB regressor ({samples} x {dof} rows x {13 * dof} columns, float64) "
                          f"and an estimated {peak / 2**30:.1f} GiB peak memory for the run, above the "
                          f"{limit / 2**30:.3g} GiB limit (jaxarm.sysid.config.REGRESSOR_BYTES_LIMIT); raise "
                          f"data.filter.decimate to at least {_decimation_needed(samples, dof, extra_samples, limit)}x "
                          "its value or shorten the log")
    return size


def _decimation_needed(samples, dof, extra_samples, limit) -> int:
    """Smallest factor k such that ``samples / k`` (and ``extra_samples / k``) fit under ``limit``."""
    room = limit - BASE_BYTES
    need = PEAK_FACTOR * regressor_bytes(samples, dof) + regressor_bytes(extra_samples, dof)
    return math.ceil(need / room) if room > 0 else 0


def load_model(key, value):
    """``jaxarm.load_robot(value)`` for the config key ``key``; its errors as one ``ConfigError``."""
    import warnings

    import jaxarm

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return jaxarm.load_robot(value)
    except (ValueError, OSError) as err:
        raise ConfigError(f"{key}={value!r}: {err}") from None
