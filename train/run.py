"""One training run and its folder, for every backend (SB3, SBX, the jitted PPO, APG).

Run folder (``runs/<name>`` unless ``run_dir`` is set)::

    config.yaml            the resolved config
    tb/                    tensorboard scalars
    monitor_<k>.monitor.csv   SB3/SBX: VecMonitor episodes of segment k (one per start/resume)
    train_log.csv          jitted backends: per-update training statistics (steps, wall, success, return)
    checkpoint.*           latest checkpoint (written to a temp file, then os.replace)
    replay_buffer.pkl      off-policy SB3/SBX algos: the replay buffer of the checkpoint (atomic too)
    progress.json          env steps, cumulative wall time and segment starts at the checkpoint
    evaluations.json       held-out evaluations during training (steps, wall time, success, distance)
    best_model.*           the model with the best held-out success rate (ties: mean distance)
    final_model.*          the model at the end of training
    eval.json              held-out evaluation of the best model (200 fixed targets)
    learning_curve.png     training success / return and held-out success vs env steps
    policy.gif             the best model reaching held-out targets

``*`` is ``zip`` for SB3/SBX and ``npz`` for the jitted backends (``BACKENDS``). A run of the
jitted backends with ``seeds: N > 1`` keeps the config, progress and (stacked) checkpoint here and
one such folder per seed in ``seed_K/``, with ``summary.json`` and ``success_vs_wall_time.png``
(train/seeds.py). Over several processes (``jax.distributed``) only process 0 writes.

Resume: ``train(config, resume=True)`` continues from the checkpoint and stops at the config's
``total_timesteps`` exactly where an uninterrupted run stops (each backend documents its
granularity: SB3 whole rollouts, the jitted backends whole updates).
"""

from __future__ import annotations

import importlib
import json
import os
import time
from pathlib import Path

import numpy as np
import yaml

__all__ = ["train", "RunExistsError", "RunFolder", "resume_conflicts", "RESUME_MAY_CHANGE", "backend", "load_policy", "model_file", "write_eval",
           "plot_learning_curve", "write_gif", "BACKENDS"]

# algo prefix -> backend module (each has train(folder), load_policy(path, config), MODEL_SUFFIX)
BACKENDS = {"": "jaxarm.train.sb3", "sbx.": "jaxarm.train.sb3", "jax.PPO": "jaxarm.train.jax_ppo",
            "jax.APG": "jaxarm.train.apg"}


class RunExistsError(FileExistsError):
    """The run folder already holds a run (resume it or choose another run_dir)."""


def backend(config: dict):
    """The backend module for ``config["algo"]``."""
    algo = config["algo"]
    for prefix in ("jax.PPO", "jax.APG", "sbx."):
        if algo.startswith(prefix):
            return importlib.import_module(BACKENDS[prefix])
    return importlib.import_module(BACKENDS[""])


def model_file(config: dict, stem: str) -> str:
    """``best_model.zip`` / ``best_model.npz``: the file name of a saved model for the config's backend."""
    return stem + backend(config).MODEL_SUFFIX


def load_policy(run_dir: Path, config: dict, model_name: str | None = None):
    """``policy(obs) -> actions`` (numpy, batched) from a saved model (default: the best model)."""
    return backend(config).load_policy(Path(run_dir) / (model_name or model_file(config, "best_model")), config)


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


# Keys a resume may change: where the run is, and options that do not change what is trained.
RESUME_MAY_CHANGE = ("run_dir", "name", "progress_bar", "gif_episodes", "torch_threads")


def _plain(value):
    """``value`` as YAML stores it (tuples -> lists), so saved and given configs compare."""
    return yaml.safe_load(yaml.safe_dump(value))


def resume_conflicts(saved: dict, given: dict) -> list[str]:
    """The keys in which ``given`` (a validated config) would change the run ``saved`` describes,
    each as ``"key: saved X, given Y"``; empty when the resume is allowed.

    Allowed: the keys in ``RESUME_MAY_CHANGE``, and a ``total_timesteps`` at least the saved one
    (a larger total extends the run). Everything else (n_envs, seed, algo_kwargs.learning_rate,
    env_kwargs, the schedule of evaluations and checkpoints, ...) is fixed by the checkpoint.
    """
    from jaxarm.errors import short_repr

    saved, given = _plain(saved), _plain(given)
    conflicts = []

    def walk(prefix, a, b):
        if isinstance(a, dict) and isinstance(b, dict):
            for key in sorted(set(a) | set(b), key=str):
                walk(f"{prefix}{key}.", a.get(key, "<unset>"), b.get(key, "<unset>"))
        elif a != b:
            conflicts.append(f"{prefix[:-1]}: saved {short_repr(a, 80)}, given {short_repr(b, 80)}")

    for key in sorted(set(saved) | set(given), key=str):
        if key in RESUME_MAY_CHANGE:
            continue
        a, b = saved.get(key, "<unset>"), given.get(key, "<unset>")
        if key == "total_timesteps" and isinstance(a, int) and isinstance(b, int):
            if b < a:
                conflicts.append(f"total_timesteps: saved {a}, given {b} (a resume may extend a run, not shorten it)")
            continue
        walk(f"{key}.", a, b)
    return conflicts


def _read_json(path: Path, what: str):
    from jaxarm.errors import CheckpointError

    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise CheckpointError(f"{path}: unreadable {what} ({type(err).__name__}: {str(err)[:200]}); "
                              "the run folder was left as it is") from None


def _read_progress(path: Path) -> dict:
    from jaxarm.errors import CheckpointError, short_repr

    progress = _read_json(path, "progress file")
    ok = (isinstance(progress, dict) and isinstance(progress.get("num_timesteps"), int)
          and progress["num_timesteps"] >= 0 and isinstance(progress.get("wall_time_s"), (int, float))
          and isinstance(progress.get("segments"), list)
          and all(isinstance(k, int) for k in progress["segments"]))
    if not ok:
        raise CheckpointError(f"{path}: {short_repr(progress)}; expected {{num_timesteps: int >= 0, "
                              "wall_time_s: number, segments: [int, ...]}} as jaxarm-train writes it")
    return progress


def _read_evaluations(path: Path) -> list:
    from jaxarm.errors import CheckpointError

    if not path.exists():
        return []
    evals = _read_json(path, "evaluations file")
    keys = ("timesteps", "success_rate", "distance_mean")
    if not isinstance(evals, list) or not all(isinstance(e, dict) and all(k in e for k in keys) for e in evals):
        raise CheckpointError(f"{path}: expected a list of evaluations with keys {list(keys)}")
    return evals


def _config_text(config: dict) -> str:
    # seeds: 1 (the default) is left out, so a one-seed run writes the config.yaml it always wrote.
    saved = {k: v for k, v in config.items() if not (k == "seeds" and v == 1)}
    return yaml.safe_dump(saved, sort_keys=False)


class RunFolder:
    """The run folder of one start or resume: config, progress, evaluations, wall clock, tensorboard.

    Over several processes every process builds it (each reads a resumed run's files, so ``run_dir``
    must be on a filesystem they share) and only process 0 (``writer``) writes anything.

    Args:
        config: the validated config.
        resume: continue the run in ``config["run_dir"]`` from its checkpoint. The saved config is
            used; ``config`` may differ from it only as ``resume_conflicts`` allows (a larger
            ``total_timesteps`` extends the run).

    Raises:
        ConfigError: ``run_dir`` is a file, or (resume) ``config`` conflicts with the saved run,
            naming each conflicting key.
        CheckpointError: (resume) the checkpoint, ``config.yaml``, ``progress.json`` or
            ``evaluations.json`` is damaged. Nothing in the folder is written before these checks.
        RunExistsError: (no resume) the folder already holds a run.
        FileNotFoundError: (resume) there is no checkpoint.
    """

    def __init__(self, config: dict, resume: bool = False):
        from jaxarm.errors import CheckpointError, ConfigError
        from jaxarm.train.distributed import is_writer

        self.writer = is_writer()
        self.label = "eval"
        run_dir = Path(config["run_dir"] or Path("runs") / config["name"])
        if run_dir.exists() and not run_dir.is_dir():
            raise ConfigError(f"run_dir={str(run_dir)!r} is a file; expected a folder (new or a run's)")
        suffix = backend(config).MODEL_SUFFIX
        ckpt = run_dir / f"checkpoint{suffix}"
        self._new_entries_of = None
        if resume:
            if not ckpt.exists():
                raise FileNotFoundError(f"--resume: no checkpoint at {ckpt}; start the run without --resume")
            from jaxarm.model_io import load_yaml
            from jaxarm.train.config import validate

            try:
                saved = load_yaml((run_dir / "config.yaml").read_text(), str(run_dir / "config.yaml"), CheckpointError)
            except (OSError, UnicodeDecodeError) as err:
                raise CheckpointError(f"{run_dir / 'config.yaml'}: unreadable ({type(err).__name__})") from None
            if not isinstance(saved, dict):
                raise CheckpointError(f"{run_dir / 'config.yaml'}: expected the run's config (a mapping)")
            from jaxarm.train.config import with_defaults

            try:
                saved = validate(with_defaults(saved))
            except ConfigError as err:
                raise CheckpointError(f"{run_dir / 'config.yaml'}: the saved config is invalid: {err}") from None
            given = dict(config, run_dir=str(run_dir))
            conflicts = resume_conflicts(saved, given)
            if conflicts:
                raise ConfigError(f"--resume: the config conflicts with the saved run in {run_dir} "
                                  f"({'; '.join(conflicts)}); a resume continues the saved run as it was "
                                  "configured: start a new run (another run_dir) to change these")
            saved["total_timesteps"] = max(int(saved["total_timesteps"]), int(config["total_timesteps"]))
            for key in RESUME_MAY_CHANGE[2:]:
                saved[key] = config[key]
            config = validate(saved)  # a larger total must still suit the backend (whole updates)
            progress = _read_progress(run_dir / "progress.json")
            evals = _read_evaluations(run_dir / "evaluations.json")
            backend(config).check_checkpoint(ckpt, config)
        else:
            if ckpt.exists() or (run_dir / f"final_model{suffix}").exists():
                raise RunExistsError(f"{run_dir} already holds a run; pass --resume to continue it or set run_dir=...")
            self._new_entries_of = set(os.listdir(run_dir)) if run_dir.exists() else None
            self._created = not run_dir.exists()
            if self.writer:
                run_dir.mkdir(parents=True, exist_ok=True)
            config = dict(config, run_dir=str(run_dir))
            progress = {"num_timesteps": 0, "wall_time_s": 0.0, "segments": []}
            evals = []
            self._new_entries_of = self._new_entries_of or set()  # a new folder: everything in it is ours
        self.path = run_dir
        self.config = config
        self.resumed = bool(resume)
        self.segment = len(progress["segments"])
        progress["segments"] = progress["segments"] + [progress["num_timesteps"]]
        self.progress = progress
        # Evaluations past the checkpoint (a killed run) are redone by the resumed run.
        self.evals = [e for e in evals if e["timesteps"] <= progress["num_timesteps"]]
        if self.writer:
            _atomic_write_text(run_dir / "config.yaml", _config_text(config))
        self.t_start = time.time()
        self._tb = None

    def member(self, k: int) -> "RunFolder":
        """The one-seed folder ``seed_K`` of seed ``config["seed"] + k`` of this multi-seed run.

        It shares this run's wall clock and segments; its evaluations past this run's checkpoint
        (a killed run) are dropped, like the run's own. Its ``config.yaml`` is the one-seed config of
        that seed, so ``jaxarm-eval`` reads the folder as a run.
        """
        from jaxarm.errors import CheckpointError

        path = self.path / f"seed_{k}"
        m = object.__new__(RunFolder)
        m.writer, m.label, m.path, m.resumed, m.segment = self.writer, f"eval seed {k}", path, self.resumed, self.segment
        m.config = dict(self.config, seed=int(self.config["seed"]) + k, seeds=1, run_dir=str(path),
                        name=f"{self.config.get('name') or self.path.name}/seed_{k}")
        m.progress, m.t_start, m._tb, m._new_entries_of = dict(self.progress), self.t_start, None, None
        evals = _read_evaluations(path / "evaluations.json") if self.resumed else []
        if self.resumed and self.progress["num_timesteps"] and not evals:
            raise CheckpointError(f"{path}: missing the evaluations of seed {k} of the run in {self.path}")
        m.evals = [e for e in evals if e["timesteps"] <= self.progress["num_timesteps"]]
        if self.writer:
            path.mkdir(parents=True, exist_ok=True)
            _atomic_write_text(path / "config.yaml", _config_text(m.config))
        return m

    def discard_if_empty(self) -> bool:
        """Remove what this (new) run wrote when it failed before saving anything of value (no
        checkpoint, progress, evaluation or model): a config or setup error leaves no run folder.
        Entries that were in the folder before the run are kept. Returns True if it removed."""
        import shutil

        if self.resumed or self._new_entries_of is None or not self.writer:  # only process 0 wrote anything
            return False
        valuable = ("progress.json", "evaluations.json")
        if any((self.path / name).exists() for name in valuable) or any(self.path.glob("*_model.*")) \
                or any(self.path.glob("checkpoint.*")):
            return False
        for entry in set(os.listdir(self.path)) - self._new_entries_of:
            target = self.path / entry
            shutil.rmtree(target) if target.is_dir() and not target.is_symlink() else target.unlink()
        if self._created and not any(self.path.iterdir()):
            self.path.rmdir()
        return True

    def wall(self) -> float:
        """Training wall time [s], summed over segments."""
        return self.progress["wall_time_s"] + (time.time() - self.t_start)

    def write_progress(self, timesteps: int) -> None:
        """progress.json at a checkpoint (call after the checkpoint files are in place)."""
        if not self.writer:
            return
        state = dict(self.progress, num_timesteps=int(timesteps), wall_time_s=round(self.wall(), 1))
        _atomic_write_text(self.path / "progress.json", json.dumps(state, indent=1))

    def record_eval(self, timesteps: int, res: dict, save_best) -> dict:
        """Append a held-out evaluation; call ``save_best()`` when it is the best so far."""
        entry = {"timesteps": int(timesteps), "wall_time_s": round(self.wall(), 1),
                 "success_rate": res["success_rate"], "distance_mean": res["distance_mean"]}
        key = lambda e: (e["success_rate"], -e["distance_mean"])
        best = max(self.evals, key=key, default=None)
        if best is None or key(entry) > key(best):
            save_best()
            entry["best"] = True
        self.evals.append(entry)
        if not self.writer:
            return entry
        _atomic_write_text(self.path / "evaluations.json", json.dumps(self.evals, indent=1))
        print(f"[{self.label}] steps {entry['timesteps']}  wall {entry['wall_time_s']:.0f}s  "
              f"success {entry['success_rate']:.3f}  mean distance {entry['distance_mean']:.4f} m", flush=True)
        return entry

    def scalars(self, step: int, values: dict) -> None:
        """Tensorboard scalars for the backends that do not log through SB3 (tb/)."""
        from tensorboard.compat.proto.event_pb2 import Event
        from tensorboard.compat.proto.summary_pb2 import Summary
        from tensorboard.summary.writer.event_file_writer import EventFileWriter

        if not self.writer:
            return
        if self._tb is None:
            self._tb = EventFileWriter(str(self.path / "tb" / f"segment_{self.segment}"))
        summary = Summary(value=[Summary.Value(tag=k, simple_value=float(v)) for k, v in values.items()])
        self._tb.add_event(Event(wall_time=time.time(), step=int(step), summary=summary))

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
            self._tb = None


def train(config: dict, resume: bool = False, verbose: bool = True) -> Path:
    """Train per ``config`` (see ``jaxarm.train.config``) with the backend its ``algo`` names; returns the run folder."""
    folder = RunFolder(config, resume)
    try:
        backend(folder.config).train(folder)
    except Exception:
        folder.close()
        folder.discard_if_empty()
        raise
    finally:
        folder.close()
    run_dir, config = folder.path, folder.config
    if not folder.writer:
        return run_dir
    if int(config["seeds"]) > 1:
        return _finish_seeds(folder, verbose)
    result = write_eval(run_dir, config)
    plot_learning_curve(run_dir)
    if config["gif_episodes"]:
        write_gif(run_dir, config, episodes=int(config["gif_episodes"]))
    if verbose:
        print(f"success rate on {result['n_targets']} held-out targets: {result['success_rate']:.1%} "
              f"(mean distance {result['distance_mean'] * 100:.1f} cm) after {result['train_timesteps']} env steps, "
              f"{result['train_wall_time_s']:.0f} s")
        gif = f"policy GIF: {run_dir / 'policy.gif'}\n" if config["gif_episodes"] else ""
        print(f"run folder: {run_dir}\nlearning curve: {run_dir / 'learning_curve.png'}\n{gif}eval: {run_dir / 'eval.json'}")
    return run_dir


def _finish_seeds(folder: RunFolder, verbose: bool) -> Path:
    """A multi-seed run's outputs: every seed's eval.json and learning curve (GIF of the first
    seed), then summary.json and success_vs_wall_time.png (train/seeds.py)."""
    from jaxarm.train.seeds import plot_seeds, write_summary

    run_dir, config = folder.path, folder.config
    for k in range(int(config["seeds"])):
        sub = run_dir / f"seed_{k}"
        sub_config = dict(config, seed=int(config["seed"]) + k, seeds=1, run_dir=str(sub))
        write_eval(sub, sub_config)
        plot_learning_curve(sub)
        if config["gif_episodes"] and k == 0:
            write_gif(sub, sub_config, episodes=int(config["gif_episodes"]))
    summary = write_summary(run_dir, config)
    plot_seeds(run_dir, config)
    if verbose:
        s = summary["final_success_rate"]
        print(f"{len(summary['seeds'])} seeds, held-out success of the final weights: mean {s['mean']:.1%}, "
              f"std {s['std']:.1%}, min {s['min']:.1%}, max {s['max']:.1%} after {summary['train_timesteps_per_seed']} "
              f"env steps each, {summary['train_wall_time_s']:.0f} s in all\n"
              f"run folder: {run_dir}\nsummary: {run_dir / 'summary.json'}\n"
              f"plot: {run_dir / 'success_vs_wall_time.png'}")
    return run_dir


def write_eval(run_dir: Path, config: dict, model_name: str | None = None) -> dict:
    """Evaluate a saved model (default: the best) on the held-out targets and write ``eval.json``."""
    from jaxarm.train.evaluate import HELD_OUT_SEED, evaluate

    model_name = model_name or model_file(config, "best_model")
    policy = load_policy(run_dir, config, model_name)
    res = evaluate(lambda obs, batch: policy(obs), config["env_id"], config["env_kwargs"],
                   n_targets=config["n_eval_targets"])
    progress = json.loads((run_dir / "progress.json").read_text())
    evals = json.loads((run_dir / "evaluations.json").read_text()) if (run_dir / "evaluations.json").exists() else []
    first95 = next((e for e in evals if e["success_rate"] >= 0.95), None)
    res.update(model=model_name, env_id=config["env_id"], env_kwargs=config["env_kwargs"], algo=config["algo"],
               her=bool(config["her"]), seed=int(config["seed"]),
               held_out_seeds=[HELD_OUT_SEED, HELD_OUT_SEED + config["n_eval_targets"] - 1],
               train_timesteps=progress["num_timesteps"], train_wall_time_s=progress["wall_time_s"],
               first_95_timesteps=first95 and first95["timesteps"], first_95_wall_time_s=first95 and first95["wall_time_s"])
    _atomic_write_text(run_dir / "eval.json", json.dumps(res, indent=1))
    return res


def _read_monitors(run_dir: Path, segments: list[int]):
    import csv

    steps, success, returns = [], [], []
    for k, start in enumerate(segments):
        path = run_dir / f"monitor_{k}.monitor.csv"
        if not path.exists():
            continue
        with path.open() as f:
            f.readline()  # the JSON header line
            rows = list(csv.DictReader(f))
        lengths = np.array([float(r["l"]) for r in rows])
        # A segment killed after its last checkpoint logged episodes the next segment repeats from
        # that checkpoint: they are kept in the file but not counted twice.
        end = segments[k + 1] if k + 1 < len(segments) else np.inf
        keep = start + np.cumsum(lengths) <= end
        steps.append((start + np.cumsum(lengths))[keep])
        success.append(np.array([r["is_success"] in ("True", "1", "1.0") for r in rows], dtype=float)[keep])
        returns.append(np.array([float(r["r"]) for r in rows])[keep])
    if not steps:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    return np.concatenate(steps), np.concatenate(success), np.concatenate(returns)


def read_train_log(run_dir: Path):
    """(steps, success, return) arrays of ``train_log.csv`` (the jitted backends), empty if absent."""
    path = Path(run_dir) / "train_log.csv"
    if not path.exists():
        return np.zeros(0), np.zeros(0), np.zeros(0)
    data = np.atleast_2d(np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2))
    # Rows of updates in which no episode ended (return exactly 0: rewards are -distance < 0)
    # carry no episode statistics; logs written before such rows were skipped still hold them.
    data = data[data[:, 3] != 0.0] if data.size else data
    if data.size == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    return data[:, 0], data[:, 2], data[:, 3]


def plot_learning_curve(run_dir: Path) -> Path:
    """learning_curve.png: training-episode success and return and held-out success vs env steps."""
    from jaxarm._optional import optional_dependency

    with optional_dependency("rl", "jaxarm.train's learning curve"):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.ticker import FuncFormatter

    run_dir = Path(run_dir)
    progress = json.loads((run_dir / "progress.json").read_text())
    steps, success, returns = _read_monitors(run_dir, progress["segments"])
    label = "training episodes (mean of {w})"
    if not steps.size:
        steps, success, returns = read_train_log(run_dir)
        label = "training episodes (per update)"
    evals = json.loads((run_dir / "evaluations.json").read_text()) if (run_dir / "evaluations.json").exists() else []
    fig = Figure(figsize=(9, 3.6))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    if steps.size:
        w = max(1, min(200, steps.size // 20)) if "mean of" in label else 1
        kernel = np.ones(w) / w
        ax1.plot(steps[w - 1:], np.convolve(success, kernel, mode="valid"), label=label.format(w=w))
        ax2.plot(steps[w - 1:], np.convolve(returns, kernel, mode="valid"))
    if evals:
        ax1.plot([e["timesteps"] for e in evals], [e["success_rate"] for e in evals], "o-", label="held-out targets")
    for ax in (ax1, ax2):
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1e3:g}k"))
    ax1.axhline(0.95, color="gray", ls=":", lw=1)
    ax1.set_xlabel("env steps")
    ax1.set_ylabel("success rate (final distance < threshold)")
    ax1.set_ylim(-0.02, 1.02)
    ax1.legend(fontsize=8)
    ax2.set_xlabel("env steps")
    ax2.set_ylabel("episode return")
    fig.suptitle(f"{run_dir.name}: {progress['num_timesteps']} steps, {progress['wall_time_s']:.0f} s")
    fig.tight_layout()
    out = run_dir / "learning_curve.png"
    fig.savefig(out, dpi=100)
    return out


def write_gif(run_dir: Path, config: dict, episodes: int = 2, model_name: str | None = None,
              every: int = 2) -> Path:
    """policy.gif: the model on the first held-out targets (every ``every``-th control step)."""
    from jaxarm._optional import optional_dependency

    with optional_dependency("rl", "jaxarm.train's policy GIF"):
        import imageio.v2 as imageio

    from jaxarm.envs import GOAL_ENV_IDS
    from jaxarm.envs.sb3 import ENV_CLASSES
    from jaxarm.train.evaluate import HELD_OUT_SEED

    policy = load_policy(run_dir, config, model_name)
    goal = config["env_id"] in GOAL_ENV_IDS
    env = ENV_CLASSES[config["env_id"]](render_mode="rgb_array", **config["env_kwargs"])
    frames = []
    for ep in range(episodes):
        obs, _ = env.reset(seed=HELD_OUT_SEED + ep)
        frames.append(env.render())
        done, t = False, 0
        while not done:
            batch = {k: v[None] for k, v in obs.items()} if goal else obs[None]
            action = np.asarray(policy(batch))[0]
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            t += 1
            if t % every == 0 or done:
                frames.append(env.render())
    env.close()
    out = Path(run_dir) / "policy.gif"
    imageio.mimsave(out, frames, duration=every * env.params.control_dt * 1000, loop=0)
    return out
