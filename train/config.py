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
    seeds: 1                       # jitted backends: train seeds seed ... seed + seeds - 1 in one vmapped program
                                   # (run_dir/seed_K/ each, summary.json; train/seeds.py)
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

from jaxarm.envs import ENV_IDS as _ENV_IDS, FLAT_ENV_IDS, GOAL_ENV_IDS
from jaxarm.errors import ConfigError, short_repr

__all__ = ["DEFAULTS", "load_config", "apply_overrides", "validate", "with_defaults", "ConfigError", "ALGOS", "ENV_IDS"]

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
    "seeds": 1,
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


def with_defaults(config: dict) -> dict:
    """``DEFAULTS`` with ``config`` merged over them (nested mappings merged key by key): a saved
    run's config from before a key was added still validates."""
    return _merge(DEFAULTS, config)


def _float_or_yaml(text: str, item: str):
    from jaxarm.model_io import load_yaml

    value = load_yaml(text, f"override {short_repr(item)}", ConfigError)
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
            raise ConfigError(f"override {short_repr(item)}: expected key=value (e.g. total_timesteps=200000)")
        key, text = item.split("=", 1)
        parts = key.strip().split(".")
        if parts[0] not in DEFAULTS:
            raise ConfigError(f"override {short_repr(item)}: unknown key {short_repr(parts[0])}; valid: {sorted(DEFAULTS)}")
        node = config
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {short_repr(item)}: {short_repr(p)} is not a mapping")
        node[parts[-1]] = _float_or_yaml(text, item)
    return config


ENV_IDS = tuple(_ENV_IDS)  # jaxarm/Reach-v0, jaxarm/ReachGoal-v0 and their v1
# Keys jaxarm-train passes to the SB3/SBX constructor itself (algo_kwargs may not set them).
_SET_BY_TRAINER = ("policy", "env", "seed", "verbose", "tensorboard_log", "device")
# Options of jaxarm-train's SB3 backend that are not constructor arguments (train/sb3.py).
_SB3_EXTRA_KWARGS = ("action_noise_sigma",)


def _int(config: dict, key: str, minimum: int) -> int:
    value = config[key]
    if isinstance(value, float) and value.is_integer():
        config[key] = value = int(value)
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        expected = "a positive int" if minimum == 1 else f"an int >= {minimum}"
        raise ConfigError(f"{key}={short_repr(value)}; expected {expected}")
    return value


def _mapping(config: dict, key: str) -> dict:
    """A mapping option; ``null`` (``key:`` with nothing after it) is the empty mapping."""
    value = config[key]
    if value is None:
        config[key] = value = {}
    if not isinstance(value, dict):
        raise ConfigError(f"{key}={short_repr(value)}; expected a mapping (e.g. {key}: {{}})")
    bad = [k for k in value if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"{key} has non-string key(s) {short_repr(bad)}; expected option names")
    return value


def _closest(name: str, valid) -> str:
    import difflib

    match = difflib.get_close_matches(name, list(valid), n=1)
    return f" (did you mean {match[0]!r}?)" if match else ""


def _check_sb3_options(config: dict) -> None:
    """``policy``, ``algo_kwargs`` and ``her_kwargs`` checked against the SB3/SBX classes' own
    signatures and policy names, so a typo is a ConfigError before a run folder exists."""
    import inspect

    from jaxarm.train.sb3 import algo_class

    try:
        cls = algo_class(config["algo"])
    except ModuleNotFoundError:  # training names the extra to install; nothing to check against here
        return
    aliases = dict(getattr(cls, "policy_aliases", {}))
    policy = config["policy"]
    if isinstance(policy, type):  # a policy class, from Python (SB3 takes those too)
        pass
    elif not isinstance(policy, str) or (aliases and policy not in aliases):
        raise ConfigError(f"policy={short_repr(policy)}; expected one of {sorted(aliases)} for "
                          f"algo={config['algo']!r}{_closest(policy, aliases) if isinstance(policy, str) else ''}")
    params = {p for p in inspect.signature(cls.__init__).parameters if not p.startswith("_")} - {"self", "args", "kwargs"}
    valid = (params - set(_SET_BY_TRAINER)) | set(_SB3_EXTRA_KWARGS)
    for key in config["algo_kwargs"]:
        if key in _SET_BY_TRAINER:
            raise ConfigError(f"algo_kwargs.{key}: set by jaxarm-train itself (from the config's "
                              f"{'policy' if key == 'policy' else key} handling); remove it")
        if key not in valid:
            raise ConfigError(f"algo_kwargs.{key}: not an option of {config['algo']}{_closest(key, valid)}; "
                              f"valid: {sorted(valid)}")
    if config["her"]:
        from stable_baselines3 import HerReplayBuffer

        her_params = set(inspect.signature(HerReplayBuffer.__init__).parameters) - {
            "self", "buffer_size", "observation_space", "action_space", "env", "device", "n_envs"}
        for key in config["her_kwargs"]:
            if key not in her_params:
                raise ConfigError(f"her_kwargs.{key}: not an option of HerReplayBuffer"
                                  f"{_closest(key, her_params)}; valid: {sorted(her_params)}")


def validate(config: dict) -> dict:
    """Check every key of a merged config (types, ranges, names); returns it normalised
    (integral floats made ints, ``null`` mappings made ``{}``).

    Raises:
        ConfigError: naming the key, its value (truncated) and what was expected.
    """
    unknown = sorted(set(config) - set(DEFAULTS), key=str)
    if unknown:
        raise ConfigError(f"unknown config key(s) {short_repr(unknown)}; valid: {sorted(DEFAULTS)}")
    if not isinstance(config["algo"], str) or config["algo"] not in ALGOS:
        raise ConfigError(f"algo={short_repr(config['algo'])}; expected one of {list(ALGOS)}")
    if not isinstance(config["env_id"], str) or config["env_id"] not in ENV_IDS:
        raise ConfigError(f"env_id={short_repr(config['env_id'])}; expected one of {list(ENV_IDS)}")
    for key in ("n_envs", "total_timesteps", "eval_freq", "checkpoint_freq", "n_eval_targets", "torch_threads"):
        _int(config, key, 1)
    _int(config, "seed", 0)
    _int(config, "seeds", 1)
    if config["seeds"] > 1 and config["algo"] not in JAX_ALGOS:
        raise ConfigError(f"seeds={config['seeds']} trains seeds in one vmapped program, which only the jitted "
                          f"backends {list(JAX_ALGOS)} do; algo={config['algo']!r}: run one seed per process "
                          "(seed=0, seed=1, ...) instead")
    _int(config, "gif_episodes", 0)
    for key in ("her", "progress_bar"):
        if not isinstance(config[key], bool):
            raise ConfigError(f"{key}={short_repr(config[key])}; expected true or false")
    for key in ("env_kwargs", "algo_kwargs", "her_kwargs"):
        _mapping(config, key)
    for key in ("name", "run_dir"):
        if config[key] is not None and not isinstance(config[key], str):
            raise ConfigError(f"{key}={short_repr(config[key])}; expected a string (or null)")
    if config["run_dir"] is not None and Path(config["run_dir"]).exists() and not Path(config["run_dir"]).is_dir():
        raise ConfigError(f"run_dir={short_repr(config['run_dir'])} is a file; expected a folder (new or a run's)")
    if config["her"] and config["algo"] not in ("SAC", "TD3", "sbx.SAC", "sbx.TQC", "sbx.CrossQ", "sbx.TD3"):
        raise ConfigError(f"her=true needs an off-policy SB3/SBX algo (SAC, TD3, sbx.SAC, ...), not {config['algo']!r}")
    if config["algo"] in JAX_ALGOS:
        if config["env_id"] not in FLAT_ENV_IDS:
            raise ConfigError(f"algo={config['algo']!r} trains on the flat task; env_id must be one of {list(FLAT_ENV_IDS)}, "
                              f"got {config['env_id']!r}")
        from jaxarm.train.run import backend

        config["algo_kwargs"] = backend(config).validate_kwargs(config)
    if config["her"] and config["env_id"] not in GOAL_ENV_IDS:
        raise ConfigError(f"her=true needs env_id in {list(GOAL_ENV_IDS)}; got {config['env_id']!r}")
    _check_env_kwargs(config)
    if config["algo"] not in JAX_ALGOS:
        _check_sb3_options(config)
    return config


def _check_env_kwargs(config: dict) -> None:
    """env_kwargs checked on the host before a run folder exists (no env built, nothing compiled):
    ``action_mode: pdd`` is a ConfigError with the env's own message, not a traceback."""
    from jaxarm.envs.reach import env_defaults, make_core_params

    kwargs = dict(config["env_kwargs"])
    robot = kwargs.pop("robot", "rrpr")
    defaults = env_defaults(config["env_id"])  # the id's own kwargs (v1 adds divergence_penalty, ...)
    if config["env_id"] in GOAL_ENV_IDS:
        reward_type = kwargs.pop("reward_type", "dense")
        if reward_type not in ("dense", "sparse"):
            raise ConfigError(f"env_kwargs.reward_type={short_repr(reward_type)}; expected 'dense' or 'sparse'")
    try:
        make_core_params(config["env_id"], robot, kwargs, defaults)
    except (TypeError, ValueError) as err:  # RobotSpecError is a ValueError
        message = str(err)
        raise ConfigError(f"env_kwargs: {message if len(message) <= 600 else message[:600] + ' ...'}") from None


def load_config(path: str | Path, overrides: list[str] = ()) -> dict:
    """Defaults <- YAML file <- overrides, validated. ``name`` defaults to the file's stem."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config {short_repr(str(path))} does not exist (or is not a file)")
    from jaxarm.model_io import load_yaml

    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"config {short_repr(str(path))}: cannot be read as text ({type(err).__name__})") from None
    data = load_yaml(text, str(path), ConfigError) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level; got {type(data).__name__}")
    unknown = sorted(set(data) - set(DEFAULTS), key=str)
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {short_repr(unknown)}; valid: {sorted(DEFAULTS)}")
    config = apply_overrides(_merge(DEFAULTS, data), list(overrides))
    config["name"] = config["name"] or path.stem
    return validate(config)
