"""Training configs: YAML files keyed by env id and algorithm, with ``key=value`` overrides.

A config (see ``configs/*.yaml``)::

    env_id: jaxarm/Reach-v0
    env_kwargs: {robot: rrpr, action_mode: pd, horizon: 50}
    algo: PPO                      # PPO | SAC | TD3 (SB3); sbx.SAC | sbx.TQC | sbx.CrossQ | sbx.PPO | sbx.TD3 (SBX);
                                   # jax.PPO (train/jax_ppo.py, one jitted loop); jax.APG (train/apg.py)
    policy: MlpPolicy              # MultiInputPolicy for ReachGoal-v0
    n_envs: 32
    total_timesteps: 500000
    seed: 0
    algo_kwargs: {...}             # passed to the SB3/SBX constructor; the jitted backends' own options
    her: false                     # true: HerReplayBuffer (ReachGoal-v0, off-policy algos)
    her_kwargs: {n_sampled_goal: 4, goal_selection_strategy: future}
    eval_freq: 50000               # env steps between held-out evaluations (best model)
    checkpoint_freq: 50000         # env steps between checkpoints
    n_eval_targets: 200
    gif_episodes: 2
    torch_threads: 1               # torch.set_num_threads
    run_dir: null                  # default runs/<config name>

Overrides use dotted keys and YAML values: ``total_timesteps=2e5 algo_kwargs.learning_rate=1e-3``.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml

from jaxarm.errors import ConfigError

__all__ = ["DEFAULTS", "load_config", "apply_overrides", "ConfigError", "ALGOS"]

SB3_ALGOS = ("PPO", "SAC", "TD3")
SBX_ALGOS = ("sbx.SAC", "sbx.TQC", "sbx.CrossQ", "sbx.PPO", "sbx.TD3")
JAX_ALGOS = ("jax.PPO", "jax.APG")
ALGOS = SB3_ALGOS + SBX_ALGOS + JAX_ALGOS


DEFAULTS: dict[str, Any] = {
    "env_id": "jaxarm/Reach-v0",
    "env_kwargs": {},
    "algo": "PPO",
    "policy": "MlpPolicy",
    "n_envs": 16,
    "total_timesteps": 100_000,
    "seed": 0,
    "algo_kwargs": {},
    "her": False,
    "her_kwargs": {"n_sampled_goal": 4, "goal_selection_strategy": "future"},
    "eval_freq": 50_000,
    "checkpoint_freq": 50_000,
    "n_eval_targets": 200,
    "gif_episodes": 2,
    "progress_bar": True,
    "torch_threads": 1,
    "run_dir": None,
    "name": None,
}


def _merge(base: dict, extra: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _float_or_yaml(text: str):
    value = yaml.safe_load(text)
    if isinstance(value, str):
        try:  # YAML 1.1 reads "2e5" as a string
            return float(value)
        except ValueError:
            return value
    return value


def apply_overrides(config: dict, overrides: list[str]) -> dict:
    """Apply ``dotted.key=value`` strings (values parsed as YAML)."""
    config = copy.deepcopy(config)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r}: expected key=value (e.g. total_timesteps=200000)")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        if parts[0] not in DEFAULTS:
            raise ConfigError(f"override {item!r}: unknown key {parts[0]!r}; valid: {sorted(DEFAULTS)}")
        node = config
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r}: {p!r} is not a mapping")
        node[parts[-1]] = _float_or_yaml(text)
    return config


def validate(config: dict) -> dict:
    unknown = sorted(set(config) - set(DEFAULTS))
    if unknown:
        raise ConfigError(f"unknown config key(s) {unknown}; valid: {sorted(DEFAULTS)}")
    if config["algo"] not in ALGOS:
        raise ConfigError(f"algo={config['algo']!r}; expected one of {list(ALGOS)}")
    for key in ("n_envs", "total_timesteps", "eval_freq", "checkpoint_freq", "n_eval_targets"):
        value = config[key]
        if isinstance(value, float) and value.is_integer():
            config[key] = value = int(value)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ConfigError(f"{key}={value!r}; expected a positive int")
    if config["her"] and config["algo"] not in ("SAC", "TD3", "sbx.SAC", "sbx.TQC", "sbx.CrossQ", "sbx.TD3"):
        raise ConfigError(f"her=true needs an off-policy SB3/SBX algo (SAC, TD3, sbx.SAC, ...), not {config['algo']!r}")
    if config["algo"] in JAX_ALGOS:
        if config["env_id"] != "jaxarm/Reach-v0":
            raise ConfigError(f"algo={config['algo']!r} trains on the flat task; env_id must be 'jaxarm/Reach-v0', "
                              f"got {config['env_id']!r}")
        from jaxarm.train.run import backend

        config["algo_kwargs"] = backend(config).validate_kwargs(config)
    if config["her"] and config["env_id"] != "jaxarm/ReachGoal-v0":
        raise ConfigError(f"her=true needs env_id='jaxarm/ReachGoal-v0'; got {config['env_id']!r}")
    _check_env_kwargs(config)
    return config


def _check_env_kwargs(config: dict) -> None:
    """env_kwargs checked on the host before a run folder exists (no env built, nothing compiled):
    ``action_mode: pdd`` is a ConfigError with the env's own message, not a traceback."""
    from jaxarm.envs.reach import ENV_KWARGS, GOAL_KWARGS, make_core_params

    kwargs = dict(config["env_kwargs"] or {})
    robot = kwargs.pop("robot", "rrpr")
    defaults = ENV_KWARGS
    if config["env_id"] == "jaxarm/ReachGoal-v0":
        reward_type = kwargs.pop("reward_type", "dense")
        if reward_type not in ("dense", "sparse"):
            raise ConfigError(f"env_kwargs.reward_type={reward_type!r}; expected 'dense' or 'sparse'")
        defaults = {k: v for k, v in GOAL_KWARGS.items() if k != "reward_type"}
    try:
        make_core_params(config["env_id"], robot, kwargs, defaults)
    except (TypeError, ValueError) as err:  # RobotSpecError is a ValueError
        raise ConfigError(f"env_kwargs: {err}") from None


def load_config(path: str | Path, overrides: list[str] = ()) -> dict:
    """Defaults <- YAML file <- overrides, validated. ``name`` defaults to the file's stem."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config {str(path)!r} does not exist")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level; got {type(data).__name__}")
    unknown = sorted(set(data) - set(DEFAULTS))
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {unknown}; valid: {sorted(DEFAULTS)}")
    config = apply_overrides(_merge(DEFAULTS, data), list(overrides))
    config["name"] = config["name"] or path.stem
    return validate(config)
