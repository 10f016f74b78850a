"""The deploy loop's config: its schema (``DEFAULTS``), its validation, and the ``jaxarm-sysid`` config
it derives for the identification stage.

Keys: ``docs/deploy.md``; examples: ``configs/deploy/``. The ``sysid`` section is free-form here and
validated by ``jaxarm.sysid.config`` (it is a ``jaxarm-sysid`` config without the log paths, the
starting model and the output, which the loop sets).
"""

from __future__ import annotations

import copy

from jaxarm.errors import ConfigError
from jaxarm.sysid.config import validate as validate_sysid_config

__all__ = ["DEFAULTS", "DeployConfigError", "validate_config", "sysid_config"]


class DeployConfigError(ConfigError):
    """A deploy-loop config is invalid (the message names the key); a ``jaxarm.errors.ConfigError``."""


DEFAULTS = {
    "robot": None,                 # the nominal model (bundled name or YAML path)
    "output": "runs/deploy",
    "seed": 0,
    "plant": {"perturbation": 0.3, "friction_perturbation": 0.3, "rotation": 0.2, "seed": None,
              "timestep": 1e-3, "integrator": "implicitfast"},
    "excitation": {"harmonics": 5, "period": 10.0, "margin": 0.1, "duration": 20.0, "heldout_duration": 10.0,
                   "frequency": 20.0, "encoder_noise": 1e-4, "torque_noise": 0.01},
    "sysid": {"estimator": "wls", "filter": {"window": 251, "polyorder": 4, "decimate": 10},
              "fit": {"steps": 300}},
    "tracking": {"harmonics": 5, "period": 10.0, "margin": 0.2, "duration": 10.0, "frequency": 10.0,
                 "damping": 1.0, "encoder_noise": 1e-4},
    "reach": {"enabled": True, "controllers": ["osc", "ct_ik"], "env_id": "jaxarm/Reach-v0",
              "env_kwargs": {"action_mode": "torque", "horizon": 100}, "n_targets": 200, "tight_threshold": 0.01,
              "train": None},
}
_TRAIN = {"config": None, "overrides": []}
_FREE_FORM = {("sysid",)}          # passed on to jaxarm-sysid, which validates it
_CONTROLLERS = ("osc", "ct_ik")    # jaxarm.deploy.evaluation.BASELINES
_SET_BY_THE_LOOP = ("robot", "initial_model", "output")


def _validate(section, defaults, prefix):
    if not isinstance(section, dict):
        raise DeployConfigError(f"{prefix or 'config'}={section!r}; expected a mapping")
    unknown = sorted(set(section) - set(defaults), key=str)
    if unknown:
        raise DeployConfigError(f"{prefix + ': ' if prefix else ''}unknown key(s) {unknown}; valid: {sorted(defaults)}")
    out = copy.deepcopy(defaults)
    for key, value in section.items():
        path = f"{prefix}.{key}" if prefix else key
        if tuple(path.split(".")) in _FREE_FORM:
            if not isinstance(value, dict):
                raise DeployConfigError(f"{path}={value!r}; expected a mapping (a jaxarm-sysid config section)")
            if "filter" in ((value.get("data") or {}) if isinstance(value.get("data"), dict) else {}):
                out[key].pop("filter")                 # given as data.filter instead of the shorthand
            out[key].update(copy.deepcopy(value))     # the defaults' keys stay unless given
        elif path == "reach.train":
            out[key] = None if value is None else _validate(value, _TRAIN, path)
        elif key == "env_kwargs":
            if not isinstance(value, dict):
                raise DeployConfigError(f"{path}={value!r}; expected a mapping of env keyword arguments")
            out[key] = dict(value)
        elif isinstance(defaults[key], dict):
            out[key] = _validate(value or {}, defaults[key], path)
        else:
            d = defaults[key]
            if d is not None and value is not None:
                if isinstance(d, bool) != isinstance(value, bool) or (
                        isinstance(d, (int, float)) and not isinstance(value, (int, float))) or (
                        isinstance(d, (str, list)) and not isinstance(value, type(d))):
                    raise DeployConfigError(f"{path}={value!r}; expected {type(d).__name__} like {d!r}")
            out[key] = value
    return out


def validate_config(config: dict) -> dict:
    """A copy of ``config`` with defaults filled in.

    Raises:
        DeployConfigError: an unknown key or a wrong type (naming the dotted key), no ``robot``, a
            non-positive excitation duration, an unknown reach controller, a ``sysid`` section that
            sets what the loop sets, or ``reach.train`` without a config.
    """
    cfg = _validate(config, DEFAULTS, "")
    if cfg["robot"] is None:
        raise DeployConfigError("robot: give the nominal model (a bundled name such as 'rrpr' or a YAML path)")
    for key in ("duration", "heldout_duration"):
        if not cfg["excitation"][key] > 0:
            raise DeployConfigError(f"excitation.{key}={cfg['excitation'][key]!r}; expected a positive duration [s]")
    for name in cfg["reach"]["controllers"]:
        if name not in _CONTROLLERS:
            raise DeployConfigError(f"reach.controllers: {name!r}; expected 'osc' and/or 'ct_ik'")
    bad = {"path", "heldout_path"} & set((cfg["sysid"].get("data") or {}))
    bad |= set(_SET_BY_THE_LOOP) & set(cfg["sysid"])
    if bad:
        raise DeployConfigError("sysid: the loop sets the log paths, the starting model and the output itself; "
                                "remove " + ", ".join(sorted(bad)))
    train = cfg["reach"]["train"]
    if train is not None and train["config"] is None:
        raise DeployConfigError("reach.train.config: give a jaxarm-train config (e.g. configs/quick.yaml)")
    return cfg


def sysid_config(cfg: dict, nominal_ref: str, train_csv, heldout_csv) -> dict:
    """The ``jaxarm-sysid`` config of the identification stage: ``cfg["sysid"]`` (a validated deploy
    config's) with the plant's logs as ``data.path`` / ``data.heldout_path`` and the nominal model as
    ``initial_model``; ``sysid.filter`` is the shorthand of ``data.filter``.

    Raises:
        DeployConfigError: the filter given twice.
        jaxarm.sysid.config.ConfigError: the result is not a valid ``jaxarm-sysid`` config.
    """
    sysid = copy.deepcopy(cfg["sysid"])
    data = dict(sysid.pop("data", None) or {})
    data.update(path=str(train_csv), heldout_path=str(heldout_csv))
    if "filter" in sysid:
        if "filter" in data:
            raise DeployConfigError("sysid: give the derivative filter once, as sysid.filter or sysid.data.filter")
        data["filter"] = sysid.pop("filter")
    out = {"initial_model": nominal_ref, "data": data, **sysid}
    validate_sysid_config(out, warn=lambda text: None)
    return out
