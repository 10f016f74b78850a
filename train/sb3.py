"""The stable-baselines3 backend of ``jaxarm-train`` (``algo: PPO | SAC | TD3``) on ``JaxVecEnv``.

Also serves the SBX backend (``algo: sbx.SAC`` ...): SBX's agents keep SB3's API (``learn``,
callbacks, ``save``/``load``, replay buffers), so only the class lookup differs.

Resume and ``total_timesteps``: SB3 collects whole rollouts (PPO: ``n_steps`` per env, off-policy:
``train_freq`` steps), so a run ends at the first rollout boundary at or past ``total_timesteps``.
Checkpoints are written only at rollout boundaries, after the updates of the rollout before, so a
resumed run follows the same rollout schedule and ends at the same step as an uninterrupted one.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["train", "load_model", "safe_load", "load_policy", "algo_class", "check_checkpoint", "check_saved_model", "MODEL_SUFFIX"]

MODEL_SUFFIX = ".zip"


def algo_class(name: str):
    """The agent class of ``name``: ``"PPO"`` (SB3) or ``"sbx.SAC"`` (SBX)."""
    from jaxarm._optional import optional_dependency

    if name.startswith("sbx."):
        with optional_dependency("sbx", f"algo={name!r}"):
            import sbx
        return getattr(sbx, name[4:])

    with optional_dependency("rl", f"algo={name!r}"):
        import stable_baselines3 as sb3

    return getattr(sb3, name)


def _atomic_save_model(model, path: Path) -> None:
    tmp = path.with_name(path.stem + ".tmp.zip")
    model.save(tmp)
    os.replace(tmp, path)


def _make_env(config: dict, run_dir: Path, segment: int):
    from stable_baselines3.common.vec_env import VecMonitor

    from jaxarm.envs.sb3 import JaxVecEnv

    env = JaxVecEnv(config["n_envs"], config["env_id"], **config["env_kwargs"])
    env.seed(int(config["seed"]) + 1000 * segment)
    return VecMonitor(env, filename=str(run_dir / f"monitor_{segment}"), info_keywords=("is_success", "distance"))


def _algo_kwargs(config: dict, env) -> dict:
    import copy

    kwargs = copy.deepcopy(config["algo_kwargs"])  # SB3 edits policy_kwargs in place (SAC adds use_sde)
    sigma = kwargs.pop("action_noise_sigma", None)
    if sigma is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        n = env.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n), float(sigma) * np.ones(n))
    if config["her"]:
        from stable_baselines3 import HerReplayBuffer

        kwargs["replay_buffer_class"] = HerReplayBuffer
        kwargs["replay_buffer_kwargs"] = dict(config["her_kwargs"])
    return kwargs


def check_saved_model(path: Path, algo: str = "PPO") -> None:
    """Raise ``CheckpointError`` unless ``path`` is an intact SB3/SBX save of ``algo``. Nothing is
    unpickled: the zip's CRCs, its ``data`` JSON and (SB3) its ``policy.pth`` member are read.

    This catches truncated and garbage files; it does not make a crafted file safe: ``safe_load``
    unpickles no code from an SB3 save, but SBX saves and replay buffers are pickles
    (docs/errors.md, "Trust boundaries").
    """
    import json
    import zipfile

    from jaxarm.errors import CheckpointError

    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            corrupt = archive.testzip()
            names = set(archive.namelist())
            data = archive.read("data") if "data" in names and corrupt is None else None
    except (OSError, zipfile.BadZipFile, EOFError, ValueError) as err:
        raise CheckpointError(f"{path}: not a readable SB3 save ({type(err).__name__}: {str(err)[:200]}); "
                              "expected a zip written by jaxarm-train") from None
    if corrupt is not None:
        raise CheckpointError(f"{path}: member {corrupt!r} is corrupt (CRC mismatch); the file is damaged")
    missing = sorted(({"data"} if algo.startswith("sbx.") else {"data", "policy.pth"}) - names)
    if missing:
        raise CheckpointError(f"{path}: missing member(s) {missing}; expected an SB3 save written by jaxarm-train")
    try:
        if not isinstance(json.loads(data), dict):
            raise ValueError("not a JSON object")
    except ValueError as err:
        raise CheckpointError(f"{path}: its 'data' member is not SB3's JSON ({str(err)[:200]})") from None


def check_checkpoint(path: Path, config: dict) -> None:
    """``check_saved_model(path)``, and ``replay_buffer.pkl`` beside it, if any, an intact pickle
    stream (its opcodes are read, nothing is unpickled). Raises ``CheckpointError``."""
    import pickletools

    from jaxarm.errors import CheckpointError

    check_saved_model(path, config["algo"])
    buffer = Path(path).with_name("replay_buffer.pkl")
    if buffer.exists():
        try:
            with buffer.open("rb") as f:
                for _ in pickletools.genops(f):
                    pass
        except Exception as err:  # noqa: BLE001 (genops raises ValueError, EOFError, ... on damage)
            raise CheckpointError(f"{buffer}: damaged replay buffer ({type(err).__name__}: {str(err)[:200]}); "
                                  "delete it to resume without the buffer, or restore it") from None


def load_model(path: Path, config: dict, env=None):
    """Load a saved SB3/SBX model of the config's algo (``safe_load``; HER models need an env: a 1-env
    batch by default).

    Raises:
        CheckpointError: the file is damaged, or (SB3) holds a pickled entry this run cannot rebuild.
    """
    if env is None and (config["her"] or not config["algo"].startswith("sbx.")):
        from jaxarm.envs.sb3 import JaxVecEnv

        env = JaxVecEnv(1, config["env_id"], **config["env_kwargs"])  # its spaces rebuild the saved ones
    return safe_load(path, config, env)


# An SB3 save's ``data`` member is JSON in which objects JSON cannot hold are cloudpickled
# (":serialized:"). SB3's own way round unpickling is ``custom_objects``: a value given there is used
# instead of the pickled one. ``safe_load`` gives one for every pickled entry it finds: the run's own
# values (a model built from config.yaml and the env, never set up), or the state SB3 rebuilds on
# load anyway (``_setup_model`` recomputes lr_schedule; ``force_reset`` drops _last_obs; ``learn``
# resets the episode starts); SB3 loads the ``.pth`` weights with ``torch.load(weights_only=True)``.
_RESET_ON_LOAD = {"lr_schedule": None, "_last_obs": None, "_last_original_obs": None}
# Plain data kept across a resume (the rollout/ep_* statistics' windows): read by an unpickler that
# builds nothing but these types, so a crafted entry cannot run code.
_DATA_ONLY = ("ep_info_buffer", "ep_success_buffer")
_DATA_GLOBALS = {("collections", "deque"), ("numpy", "dtype"), ("numpy._core.multiarray", "scalar"),
                 ("numpy.core.multiarray", "scalar"), ("numpy._core.numeric", "_frombuffer"),
                 ("numpy.core.numeric", "_frombuffer"), ("builtins", "float"), ("builtins", "int")}


def _data_only_loads(raw: bytes):
    """``pickle.loads`` that refuses any global but the plain-data ones of ``_DATA_GLOBALS``."""
    import io
    import pickle

    class DataOnly(pickle.Unpickler):
        def find_class(self, module, name):
            if (module, name) not in _DATA_GLOBALS:
                raise pickle.UnpicklingError(f"global {module}.{name} refused (not plain data)")
            return super().find_class(module, name)

    return DataOnly(io.BytesIO(raw)).load()


def safe_load(path: Path, config: dict, env):
    """``Algo.load(path, env)`` for the config's algo without unpickling any code from the file.

    SB3 (PPO/SAC/TD3, HER): every cloudpickled entry of the save's ``data`` JSON is replaced through
    SB3's ``custom_objects`` by the run's own value (policy class, spaces, schedules, buffer
    classes, train frequency, action noise from config.yaml and ``env``), by the state SB3
    rebuilds on load, or read by a plain-data unpickler (episode statistics); the weights load with
    ``torch.load(weights_only=True)`` (SB3's default). An entry none of these covers is refused.
    ``replay_buffer.pkl`` is a plain pickle and is not read here.

    SBX keeps its parameters (flax train states, with optax's functions) as cloudpickled entries
    of ``data``: nothing can rebuild them, so an SBX save is loaded by SBX and runs what it holds
    (docs/errors.md, "Trust boundaries"). Only load run folders you trust.

    Raises:
        CheckpointError: the file is not an intact save (``check_saved_model``), holds a pickled
            entry this function cannot rebuild, or SB3 cannot load it.
    """
    import base64
    import json
    import zipfile

    from jaxarm.errors import CheckpointError

    check_saved_model(path, config["algo"])
    Algo = algo_class(config["algo"])
    if config["algo"].startswith("sbx."):
        return Algo.load(str(path), env=env)
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    pickled = [key for key, value in data.items() if isinstance(value, dict) and ":serialized:" in value]
    import warnings

    with warnings.catch_warnings():  # its constructor's advice (batch size vs a 1-env batch) is not for this use
        warnings.simplefilter("ignore")
        fresh = Algo(config["policy"], env, seed=int(config["seed"]), device="cpu", _init_setup_model=False,
                     **_algo_kwargs(config, env))
    custom = {}
    for key in pickled:
        if key in _RESET_ON_LOAD:
            custom[key] = _RESET_ON_LOAD[key]
        elif key == "_last_episode_starts":
            custom[key] = np.ones((env.num_envs,), dtype=bool)
        elif key in _DATA_ONLY:
            try:
                custom[key] = _data_only_loads(base64.b64decode(data[key][":serialized:"]))
            except Exception as err:  # noqa: BLE001 (UnpicklingError, binascii.Error, EOFError, ...)
                raise CheckpointError(f"{path}: data entry {key!r} is not plain data ({str(err)[:200]}); "
                                      "not loaded (it could run code)") from None
        elif key in vars(fresh):
            custom[key] = getattr(fresh, key)
        else:
            raise CheckpointError(f"{path}: data entry {key!r} is pickled and this run cannot rebuild it from "
                                  "config.yaml; not loaded (unpickling it could run code). A save written by "
                                  "jaxarm-train with this SB3 version has none such")
    try:
        return Algo.load(str(path), env=env, device="cpu", custom_objects=custom)
    except Exception as err:  # intact zip (check_saved_model) but unusable content
        raise CheckpointError(f"{path}: cannot be loaded ({type(err).__name__}: {str(err)[:300]})") from err


def load_policy(path: Path, config: dict):
    """``policy(obs) -> actions``: the saved model's deterministic policy (numpy in, numpy out)."""
    model = load_model(path, config)
    return lambda obs: model.predict(obs, deterministic=True)[0]


def _callback(folder):
    from stable_baselines3.common.callbacks import BaseCallback

    from jaxarm.train.evaluate import evaluate

    config = folder.config

    class RunCallback(BaseCallback):
        def __init__(self):
            super().__init__()
            # The next multiples of the frequencies, as in an uninterrupted run (a resumed run starts at a
            # checkpoint, which need not be a multiple: start + eval_freq shifted every later evaluation).
            start = folder.progress["num_timesteps"]
            self.next_ckpt = (start // config["checkpoint_freq"] + 1) * config["checkpoint_freq"]
            self.next_eval = (start // config["eval_freq"] + 1) * config["eval_freq"]

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += config["eval_freq"]
                self.evaluate()
            return True

        def _on_rollout_start(self) -> None:
            # Checkpoints only here, after the previous rollout's updates: a checkpoint taken
            # inside a rollout would resume into a rollout schedule shifted by the partial
            # rollout and overshoot total_timesteps (a 6000-step PPO run killed at its
            # 5000-step checkpoint ended at 7000).
            if self.num_timesteps >= self.next_ckpt:
                while self.next_ckpt <= self.num_timesteps:
                    self.next_ckpt += config["checkpoint_freq"]
                self.checkpoint()

        def evaluate(self):
            model = self.model
            res = evaluate(lambda obs, batch: model.predict(obs, deterministic=True)[0], config["env_id"],
                           config["env_kwargs"], n_targets=config["n_eval_targets"])
            entry = folder.record_eval(int(self.num_timesteps), res,
                                       lambda: _atomic_save_model(model, folder.path / "best_model.zip"))
            if getattr(model, "_logger", None) is not None:  # set up by learn()
                self.logger.record("eval/success_rate", entry["success_rate"])
                self.logger.record("eval/distance_mean", entry["distance_mean"])

        def checkpoint(self):
            _atomic_save_model(self.model, folder.path / "checkpoint.zip")
            if getattr(self.model, "replay_buffer", None) is not None:
                tmp = folder.path / "replay_buffer.tmp.pkl"
                self.model.save_replay_buffer(tmp)
                os.replace(tmp, folder.path / "replay_buffer.pkl")
            folder.write_progress(int(self.num_timesteps))

    return RunCallback()


def train(folder) -> None:
    """Train (or resume) the run in ``folder`` (a ``jaxarm.train.run.RunFolder``) to ``total_timesteps``.

    Raises:
        ConfigError: the SB3/SBX constructor refused a value of ``algo_kwargs`` or ``policy``.
        CheckpointError: the checkpoint passed ``check_checkpoint`` but could not be loaded.
    """
    from jaxarm.errors import CheckpointError, ConfigError

    config, run_dir = folder.config, folder.path
    sbx_algo = config["algo"].startswith("sbx.")
    if not sbx_algo:
        import torch

        # One torch thread: SB3's small MLPs gain nothing from more, and extra OpenMP threads
        # fight the simulator's for the CPU (measured: 2 threads ran PPO 2.7x slower on 2 busy cores).
        torch.set_num_threads(int(config["torch_threads"]))
    env = _make_env(config, run_dir, folder.segment)
    # closed however training ends (an error, Ctrl-C, a kill test): VecMonitor flushes and closes its CSV
    try:
        Algo = algo_class(config["algo"])
        device = {} if sbx_algo else {"device": "cpu"}
        ckpt = run_dir / "checkpoint.zip"
        if folder.resumed:
            try:
                model = safe_load(ckpt, config, env)
                model.tensorboard_log = str(run_dir / "tb")
                if (run_dir / "replay_buffer.pkl").exists():
                    model.load_replay_buffer(run_dir / "replay_buffer.pkl")
            except CheckpointError:
                raise
            except Exception as err:  # intact zip (check_checkpoint) but unusable content
                raise CheckpointError(f"{ckpt}: cannot be resumed ({type(err).__name__}: {str(err)[:300]})") from err
        else:
            try:
                model = Algo(config["policy"], env, seed=int(config["seed"]), verbose=0,
                             tensorboard_log=str(run_dir / "tb"), **device, **_algo_kwargs(config, env))
            except (TypeError, ValueError, AssertionError, KeyError) as err:  # a bad value in algo_kwargs
                raise ConfigError(f"algo_kwargs/policy: {config['algo']} refused them ({type(err).__name__}: "
                                  f"{str(err)[:300]})") from err
        callback = _callback(folder)
        remaining = int(config["total_timesteps"]) - int(folder.progress["num_timesteps"])
        if remaining > 0:
            model.learn(remaining, callback=callback, progress_bar=bool(config["progress_bar"]),
                        reset_num_timesteps=not folder.resumed, tb_log_name="tb")
        if getattr(callback, "model", None) is None:  # nothing was left to learn (killed after the last checkpoint)
            callback.init_callback(model)
        if not folder.evals or folder.evals[-1]["timesteps"] != model.num_timesteps:
            callback.evaluate()  # an evaluation at the final step, so best_model exists
        callback.checkpoint()
        _atomic_save_model(model, run_dir / "final_model.zip")
        folder.write_progress(int(model.num_timesteps))
    finally:
        env.close()
