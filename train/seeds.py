"""Many seeds in one program, and one program over many devices and processes, for the jitted
trainers (``jax.PPO``, ``jax.APG``): the host loop of both, with its run folder.

**Seeds** (``seeds: N`` in the config, ``jaxarm-train CONFIG seeds=8``): the agent's ``init`` and
``update`` are ``jax.vmap``-ped over a leading seed axis of the whole training state (networks,
optimiser, observation statistics, env keys and states, PRNG key), as PureJaxRL trains its seeds
(C. Lu et al., "Discovered Policy Optimisation", NeurIPS 2022; ``purejaxrl/ppo.py``'s
``jax.vmap(train_jit)(rngs)``). Seed ``K`` starts from ``PRNGKey(seed + K)``, the key the
one-seed run with ``seed: seed + K`` starts from, so it trains that run (to the rounding of
batched matrix products). The run folder then holds::

    config.yaml, progress.json   the run (seeds: N)
    checkpoint.npz               the stacked state of every seed (one file: one atomic write)
    seed_K/                      a one-seed run folder per seed (config.yaml with seed + K,
                                 evaluations.json, train_log.csv, tb/, best_model.npz,
                                 final_model.npz, eval.json, learning_curve.png): jaxarm-eval reads it
    summary.json                 the held-out success rate of every seed, mean and spread
    success_vs_wall_time.png     the held-out success of every seed against training wall time

``seeds: 1`` is the one-seed run as it always was (no vmap, the agent's own jitted functions).

**Devices and processes**: when ``jax.device_count() > 1`` (several local devices, or several
processes after ``jax.distributed.initialize``: train/distributed.py) the state lives on a 1-D
mesh (``jaxarm.sharding.batch_mesh``) over every device of every process, and ``jit`` with
explicit ``in_shardings`` / ``out_shardings`` partitions the same update (GSPMD): with
``seeds`` a multiple of the device count the *seed* axis is split (each device trains whole
seeds; no communication); otherwise the *env* axis of the env keys, states and observations is
split and the networks, optimiser state, observation statistics and PRNG keys are replicated. The
env rollout (each device stepping its own envs, ``_jax.per_device``), GAE and each minibatch's
forward and backward pass then run on each device's share of the envs and samples, and the
collectives ``jit`` inserts (one all-reduce of the flattened gradient per minibatch, of the
statistics once per update; the gather of the shuffled batch) combine them, so an update computes
what one device computes, to float rounding (tests/test_multiprocess.py). Process 0 writes the run folder;
a checkpoint holds the whole (gathered) state, so it resumes on any device count that divides the
batch.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from jaxarm import sim
from jaxarm._xla import ONE_OFF
from jaxarm.train import _jax

__all__ = ["Layout", "layout", "Program", "state_like", "run", "write_summary", "plot_seeds"]


class Layout:
    """How a run's state is laid out: ``mesh`` (None: one device) and ``split`` ("seed" | "env" | None)."""

    def __init__(self, mesh=None, split: str | None = None):
        self.mesh, self.split = mesh, split

    @property
    def env_mesh(self):
        """The mesh an agent constrains its env / sample axis on (the "env" split only)."""
        return self.mesh if self.split == "env" else None


def layout(config: dict, devices=None) -> Layout:
    """The layout of ``config``'s run over ``devices`` (default ``jax.devices()``: every process's).

    Raises:
        ConfigError: more than one device, ``seeds`` not a multiple of the device count, and
            ``n_envs`` (or jax.PPO's minibatch size) not one either.
    """
    from jaxarm import sharding
    from jaxarm.errors import ConfigError

    devices = jax.devices() if devices is None else list(devices)
    n_dev, n_seeds = len(devices), int(config["seeds"])
    if n_dev == 1:
        return Layout()
    mesh = sharding.batch_mesh(devices)
    if n_seeds > 1 and n_seeds % n_dev == 0:
        return Layout(mesh, "seed")
    kw = config["algo_kwargs"]
    if config["n_envs"] % n_dev:
        raise ConfigError(f"n_envs={config['n_envs']} cannot be split over {n_dev} devices "
                          f"({jax.process_count()} process(es)); expected a multiple of {n_dev}"
                          + (f" (or seeds={n_seeds} a multiple of it)" if n_seeds > 1 else ""))
    if config["algo"] == "jax.PPO":
        minibatch = config["n_envs"] * kw["n_steps"] // kw["n_minibatches"]
        if minibatch % n_dev:
            raise ConfigError(f"jax.PPO's minibatch n_envs * n_steps / n_minibatches = {minibatch} cannot be split "
                              f"over {n_dev} devices; expected a multiple of {n_dev}")
    return Layout(mesh, "env")


def _seed_keys(seed: int, n_seeds: int):
    if n_seeds == 1:
        return jax.random.PRNGKey(seed)
    return jnp.stack([jax.random.PRNGKey(seed + k) for k in range(n_seeds)])


def state_like(agent, n_seeds: int = 1):
    """The shapes and dtypes of ``agent``'s training state for ``n_seeds`` (stacked when > 1)."""
    init = agent.init if n_seeds == 1 else jax.vmap(agent._init)
    return jax.eval_shape(init, _seed_keys(0, n_seeds))


class Program:
    """``agent``'s jitted ``init`` / ``update`` / held-out evaluation for ``n_seeds`` on ``lay``.

    One seed on one device uses the agent's own jitted functions unchanged. Otherwise ``init`` and
    ``update`` are vmapped over seeds (``n_seeds > 1``) and jitted with the shardings of ``lay``.
    Every method is called by every process at the same point (they run collectives).
    """

    def __init__(self, agent, n_seeds: int = 1, lay: Layout | None = None):
        self.agent, self.n_seeds, self.layout = agent, int(n_seeds), lay or Layout()
        mesh = self.layout.mesh
        if self.n_seeds == 1 and mesh is None:
            self._init, self.update = agent.init, agent.update
            self.shardings = None
            return
        init, update = agent._init, agent._update
        if self.n_seeds > 1:
            init, update = jax.vmap(init), jax.vmap(update)
        if mesh is None:
            self._init = jax.jit(init, compiler_options=ONE_OFF)
            self.update = jax.jit(update, donate_argnums=0, compiler_options=sim.FAST_MATH)
            self.shardings = None
            return
        like = jax.eval_shape(init, _seed_keys(0, self.n_seeds))
        self.shardings = self._state_shardings(like)
        metrics_like = jax.eval_shape(update, like)[1]
        per_seed = self._spec(0) if self.layout.split == "seed" else NamedSharding(mesh, PartitionSpec())
        metric_shardings = jax.tree.map(lambda _: per_seed, metrics_like)
        replicated = NamedSharding(mesh, PartitionSpec())
        self._init = jax.jit(init, in_shardings=(replicated,), out_shardings=self.shardings, compiler_options=ONE_OFF)
        self.update = jax.jit(update, in_shardings=(self.shardings,), out_shardings=(self.shardings, metric_shardings),
                              donate_argnums=0, compiler_options=sim.FAST_MATH)

    def _spec(self, axis: int):
        from jaxarm.sharding import batch_sharding

        return batch_sharding(self.layout.mesh, axis)

    def _state_shardings(self, like):
        replicated = NamedSharding(self.layout.mesh, PartitionSpec())
        if self.layout.split == "seed":
            return jax.tree.map(lambda _: self._spec(0), like)
        env_axis = 1 if self.n_seeds > 1 else 0
        return {k: jax.tree.map(lambda _: self._spec(env_axis) if k in self.agent.ENV_LEAVES else replicated, v)
                for k, v in like.items()}

    def init(self, seed: int):
        """The initial state of seeds ``seed ... seed + n_seeds - 1``."""
        keys = _seed_keys(seed, self.n_seeds)
        return self._init(np.asarray(keys) if self.shardings is not None else keys)

    def like(self):
        return state_like(self.agent, self.n_seeds)

    def load(self, path: Path):
        """The state saved in ``path`` (``_jax.save_tree`` of ``to_host(state)``), laid out on the mesh."""
        from jaxarm.sharding import place

        tree = _jax.load_tree(path, self.like())
        return tree if self.shardings is None else place(jax.tree.map(np.asarray, tree), self.shardings)

    @staticmethod
    def host(tree):
        """``tree`` as numpy arrays on every process (``jaxarm.sharding.to_host``)."""
        from jaxarm.sharding import to_host

        return to_host(tree)

    def evaluate(self, heldout: _jax.HeldOut, policy_params) -> list[dict]:
        """The held-out summary of every seed's policy (a list of ``n_seeds``)."""
        if self.n_seeds == 1:
            return [heldout(self.agent.policy, policy_params)]
        return heldout.many(self.agent.policy, policy_params)


def _seed(tree, k: int):
    return jax.tree.map(lambda x: x[k], tree)


def run(folder, agent) -> None:
    """Train (or resume) ``folder``'s run: updates, logs, held-out evaluations, checkpoints.

    ``agent`` has ``init``/``_init``, ``update``/``_update``, ``policy_params``, ``policy``,
    ``per_update``, ``n_updates``, ``task`` and ``ENV_LEAVES`` (the state's keys with an env axis);
    built on ``layout(folder.config).env_mesh``. Only process 0 writes (``folder.writer``).
    """
    from jaxarm.train.evaluate import HELD_OUT_SEED

    config, run_dir = folder.config, folder.path
    n_seeds = int(config["seeds"])
    prog = Program(agent, n_seeds, getattr(agent, "layout", None))
    members = [folder] if n_seeds == 1 else [folder.member(k) for k in range(n_seeds)]
    writer = folder.writer
    ckpt, per = run_dir / "checkpoint.npz", agent.per_update
    state = prog.load(ckpt) if folder.resumed else prog.init(int(config["seed"]))
    done_updates = int(folder.progress["num_timesteps"]) // per
    logs = [_jax.TrainLog(m.path, done_updates * per) if writer else None for m in members]
    heldout = _jax.HeldOut(agent.task, int(config["n_eval_targets"]), HELD_OUT_SEED)
    # The next multiples of the frequencies, so a resumed run keeps the uninterrupted schedule.
    next_eval = (done_updates * per // config["eval_freq"] + 1) * config["eval_freq"]
    next_ckpt = (done_updates * per // config["checkpoint_freq"] + 1) * config["checkpoint_freq"]

    def policies():
        pp = prog.host(agent.policy_params(state))
        return [pp] if n_seeds == 1 else [_seed(pp, k) for k in range(n_seeds)]

    def evaluate(steps):
        pp = agent.policy_params(state)
        results = prog.evaluate(heldout, pp)
        host_pp = policies()
        for m, res, p in zip(members, results, host_pp):
            save = (lambda m=m, p=p: _jax.save_tree(m.path / "best_model.npz", p)) if writer else (lambda: None)
            entry = m.record_eval(steps, res, save)
            m.scalars(steps, {"eval/success_rate": entry["success_rate"], "eval/distance_mean": entry["distance_mean"]})

    def checkpoint(steps):
        host_state = prog.host(state)
        if writer:
            _jax.save_tree(ckpt, host_state)
        for log in logs:
            if log is not None:
                log.flush()
        # Members first: the run's progress.json (what a resume reads) is written last.
        for m in members[1:] if n_seeds == 1 else members:
            m.write_progress(steps)
        folder.write_progress(steps)

    try:
        while done_updates < agent.n_updates:
            state, metrics = prog.update(state)
            done_updates += 1
            steps = done_updates * per
            host_metrics = prog.host(metrics)
            wall = folder.wall()
            for k, (m, log) in enumerate(zip(members, logs)):
                mk = {name: float(v if n_seeds == 1 else v[k]) for name, v in host_metrics.items()}
                if log is not None and mk["episodes"] > 0:  # updates in which no episode ended have no statistics
                    log.add(steps, wall, mk["episode_success"], mk["episode_return"])
                m.scalars(steps, {f"train/{name}": v for name, v in mk.items()}
                          | {"time/wall_s": wall, "time/env_steps_per_s": steps / max(wall, 1e-9)})
            if steps >= next_eval:
                next_eval = (steps // config["eval_freq"] + 1) * config["eval_freq"]
                evaluate(steps)
            if steps >= next_ckpt and done_updates < agent.n_updates:
                next_ckpt = (steps // config["checkpoint_freq"] + 1) * config["checkpoint_freq"]
                checkpoint(steps)
        steps = agent.n_updates * per
        if not members[0].evals or members[0].evals[-1]["timesteps"] != steps:
            evaluate(steps)
        checkpoint(steps)
        finals = policies()
        if writer:
            for m, p in zip(members, finals):
                _jax.save_tree(m.path / "final_model.npz", p)
    finally:
        for log in logs:
            if log is not None:
                log.close()
        if n_seeds > 1:
            for m in members:
                m.close()


def _spread(values: list[float]) -> dict:
    a = np.asarray(values, float)
    return {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
            "min": float(a.min()), "max": float(a.max()), "per_seed": [float(v) for v in a]}


def write_summary(run_dir: Path, config: dict) -> dict:
    """summary.json of a multi-seed run: the held-out success rate of every seed's final weights
    (its last in-training evaluation) and best model (its eval.json), mean, sample std, min, max;
    the wall time and env steps of training; and when each seed first reached 95 %."""
    run_dir = Path(run_dir)
    n = int(config["seeds"])
    evals = [json.loads((run_dir / f"seed_{k}" / "evaluations.json").read_text()) for k in range(n)]
    best = [json.loads((run_dir / f"seed_{k}" / "eval.json").read_text()) for k in range(n)]
    progress = json.loads((run_dir / "progress.json").read_text())
    out = {"seeds": [int(config["seed"]) + k for k in range(n)], "n_eval_targets": int(config["n_eval_targets"]),
           "train_timesteps_per_seed": progress["num_timesteps"], "train_wall_time_s": progress["wall_time_s"],
           "final_success_rate": _spread([e[-1]["success_rate"] for e in evals]),
           "final_distance_mean": _spread([e[-1]["distance_mean"] for e in evals]),
           "best_model_success_rate": _spread([b["success_rate"] for b in best]),
           "first_95_wall_time_s": [b["first_95_wall_time_s"] for b in best]}
    _jax.write_json(run_dir / "summary.json", out)
    return out


def plot_seeds(run_dir: Path, config: dict) -> Path:
    """success_vs_wall_time.png: every seed's held-out success rate against training wall time."""
    from jaxarm._optional import optional_dependency

    with optional_dependency("rl", "jaxarm.train's seeds plot"):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

    run_dir = Path(run_dir)
    n = int(config["seeds"])
    fig = Figure(figsize=(6.4, 4))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for k in range(n):
        evals = json.loads((run_dir / f"seed_{k}" / "evaluations.json").read_text())
        ax.plot([e["wall_time_s"] for e in evals], [e["success_rate"] for e in evals], "o-", ms=3, lw=1,
                label=f"seed {int(config['seed']) + k}")
    ax.axhline(0.95, color="gray", ls=":", lw=1)
    ax.set_xlabel("training wall time [s] (all seeds in one program)")
    ax.set_ylabel(f"held-out success rate ({config['n_eval_targets']} targets)")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(f"{config.get('name') or run_dir.name}: {config['algo']}, {n} seeds")
    fig.tight_layout()
    out = run_dir / "success_vs_wall_time.png"
    fig.savefig(out, dpi=100)
    return out
