"""Seeds in one program (train/seeds.py): ``seeds=2`` trains two independent seeds of jax.PPO in one
vmapped program; each seed's folder holds what the one-seed run of that seed holds, its weights are
the weights the one-seed trainer reaches from that seed's key (to float32 rounding), the seeds
differ, and the summary's mean and spread are those of the seeds' own evaluations. A killed
multi-seed run resumes from its stacked checkpoint (extended)."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

from jaxarm.envs import register_envs
from jaxarm.train.config import ConfigError, load_config

register_envs()

# tests/test_train_resume.py's tiny jax.PPO task: 32 envs x 10 steps = 320 env steps per update, 6 updates.
TINY = """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: jax.PPO
n_envs: 32
total_timesteps: 1920
seed: 3
algo_kwargs: {n_steps: 10, n_minibatches: 2, n_epochs: 1, net_arch: [16]}
eval_freq: 960
checkpoint_freq: 1000
n_eval_targets: 8
gif_episodes: 0
progress_bar: false
"""


def _config(tmp_path, *overrides):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    return load_config(path, [f"run_dir={tmp_path / 'run'}", *overrides])


def _leaves(path):
    with np.load(path) as data:
        return [data[k] for k in sorted(data.files)]


# Compiles the vmapped update and the one-seed reference: ~25 s of CPU, -m extended.
@pytest.mark.extended
def test_two_seeds_in_one_program_train_the_one_seed_runs(tmp_path):
    from jaxarm.train import _jax
    from jaxarm.train.jax_ppo import PPO
    from jaxarm.train.run import train

    config = _config(tmp_path, "seeds=2")
    with jax.enable_x64(False):
        run = train(config, verbose=False)
        # The reference: the one-seed trainer's own jitted update (no vmap), from seed 3 + 1's key,
        # for the run's 6 updates (evaluations and checkpoints do not touch the state).
        one = PPO(dict(config, seeds=1, seed=4))
        state = one.init(jax.random.PRNGKey(4))
        for _ in range(one.n_updates):
            state, _ = one.update(state)
        ref = [np.asarray(x) for x in jax.tree.leaves(one.policy_params(state))]
    for name in ("config.yaml", "checkpoint.npz", "progress.json", "summary.json", "success_vs_wall_time.png"):
        assert (run / name).is_file(), name
    for k in range(2):
        for name in ("config.yaml", "best_model.npz", "final_model.npz", "eval.json", "evaluations.json",
                     "progress.json", "train_log.csv", "learning_curve.png"):
            assert (run / f"seed_{k}" / name).is_file(), (k, name)
        assert any((run / f"seed_{k}" / "tb").rglob("events.out.tfevents.*"))
    # seed_1 is the run of seed 4: its config says so, and its weights are the one-seed trainer's.
    assert "seed: 4" in (run / "seed_1" / "config.yaml").read_text()
    assert "seeds:" not in (run / "seed_1" / "config.yaml").read_text()  # a one-seed config, as it always was
    got = _leaves(run / "seed_1" / "final_model.npz")
    assert len(got) == len(ref)
    for a, b in zip(got, ref):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
    other = _leaves(run / "seed_0" / "final_model.npz")
    assert not np.allclose(other[0], got[0]), "two seeds trained the same weights"
    # The summary is the seeds' own last evaluations.
    summary = json.loads((run / "summary.json").read_text())
    finals = [json.loads((run / f"seed_{k}" / "evaluations.json").read_text())[-1] for k in range(2)]
    assert [e["timesteps"] for e in finals] == [1920, 1920]
    d = [e["distance_mean"] for e in finals]
    assert summary["seeds"] == [3, 4]
    assert summary["final_distance_mean"]["per_seed"] == d
    assert summary["final_distance_mean"]["mean"] == pytest.approx(np.mean(d))
    assert summary["final_distance_mean"]["std"] == pytest.approx(np.std(d, ddof=1))
    assert d[0] != d[1]


def test_seeds_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="seeds=0; expected a positive int"):
        _config(tmp_path, "seeds=0")
    path = tmp_path / "sb3.yaml"
    path.write_text("algo: PPO\n")
    with pytest.raises(ConfigError, match="seeds=4 trains seeds in one vmapped program"):
        load_config(path, ["seeds=4"])


class Killed(BaseException):
    pass


# Compiles the vmapped update twice (the killed run and the resumed one): ~30 s of CPU, -m extended.
@pytest.mark.extended
def test_killed_multi_seed_run_resumes_from_its_stacked_checkpoint(tmp_path, monkeypatch):
    from jaxarm.train.run import RunFolder, train

    config = _config(tmp_path, "seeds=2")
    run = tmp_path / "run"
    original = RunFolder.write_progress

    def write_then_die(self, timesteps):  # killed right after the run's own progress.json (the last write)
        original(self, timesteps)
        if self.path == run:
            raise Killed(timesteps)

    monkeypatch.setattr(RunFolder, "write_progress", write_then_die)
    with jax.enable_x64(False), pytest.raises(Killed):
        train(config, verbose=False)
    monkeypatch.setattr(RunFolder, "write_progress", original)
    killed_at = json.loads((run / "progress.json").read_text())["num_timesteps"]
    assert killed_at == 1280  # the first update at or past checkpoint_freq 1000 (320-step updates)
    assert not (run / "summary.json").exists()
    with jax.enable_x64(False):
        train(config, resume=True, verbose=False)
    progress = json.loads((run / "progress.json").read_text())
    assert progress["num_timesteps"] == 1920 and progress["segments"] == [0, killed_at], progress
    for k in range(2):
        evals = [e["timesteps"] for e in json.loads((run / f"seed_{k}" / "evaluations.json").read_text())]
        assert evals == [960, 1920], (k, evals)  # the uninterrupted schedule: 960 (3 updates), then the end
        assert json.loads((run / f"seed_{k}" / "eval.json").read_text())["train_timesteps"] == 1920
    assert json.loads((run / "summary.json").read_text())["seeds"] == [3, 4]
