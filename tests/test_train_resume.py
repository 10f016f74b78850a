"""Resume stops at total_timesteps, for every backend: a run killed right after a checkpoint and
resumed with ``resume=True`` ends at the step an uninterrupted run ends at.

The kill is simulated by raising (a ``BaseException``, so no library swallows it) right after the
first ``progress.json`` is written: the folder is then what a ``kill -9`` after the checkpoint leaves.
The SB3 case is the reported one: PPO checkpointing inside a rollout resumed into a shifted rollout
schedule (a 6000-step run killed at its 5000-step checkpoint ended at 7000).
"""

from __future__ import annotations

import gc
import json
import warnings

import pytest

from jaxarm.envs import register_envs
from tiers import tiered
from jaxarm.train.config import load_config
from jaxarm.train.run import RunFolder, train

register_envs()


class Killed(BaseException):
    pass


CONFIGS = {
    # 16 envs x 20 steps = 320-step rollouts; checkpoint_freq 3000 falls inside the 10th rollout.
    "sb3_ppo": """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: PPO
n_envs: 16
total_timesteps: 6400
algo_kwargs: {n_steps: 20, batch_size: 160, n_epochs: 2, policy_kwargs: {net_arch: [16]}}
eval_freq: 3200
checkpoint_freq: 3000
""",
    # fused Adam as in configs/quick.yaml (the demo): its optimizer state is saved and resumed too.
    "sb3_sac": """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: SAC
n_envs: 8
total_timesteps: 1600
algo_kwargs: {learning_starts: 200, batch_size: 32, policy_kwargs: {net_arch: [16], optimizer_kwargs: {fused: true}}}
eval_freq: 800
checkpoint_freq: 1000
""",
    # 32 envs x 10 steps = 320 per update; checkpoint_freq 1000 is not a multiple of it.
    "jax_ppo": """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: jax.PPO
n_envs: 32
total_timesteps: 1920
algo_kwargs: {n_steps: 10, n_minibatches: 2, n_epochs: 1, net_arch: [16]}
eval_freq: 960
checkpoint_freq: 1000
""",
}


def _config(tmp_path, text):
    path = tmp_path / "c.yaml"
    path.write_text(text + "n_eval_targets: 8\ngif_episodes: 0\nprogress_bar: false\n")
    return load_config(path, [f"run_dir={tmp_path / 'run'}"])


# jax.PPO's resume compiles its trainer for a second config (~14 s): -m extended (CI runs it); the
# SB3 cases run by default.
@pytest.mark.parametrize("name", tiered(sorted(CONFIGS), ("sb3_ppo", "sb3_sac")))
def test_resume_after_kill_stops_at_total_timesteps(tmp_path, monkeypatch, name):
    config = _config(tmp_path, CONFIGS[name])
    original = RunFolder.write_progress

    def write_then_die(self, timesteps):
        original(self, timesteps)
        raise Killed(timesteps)

    monkeypatch.setattr(RunFolder, "write_progress", write_then_die)
    with pytest.raises(Killed):
        train(config, verbose=False)
    monkeypatch.setattr(RunFolder, "write_progress", original)
    # The killed run closed its env (SB3's VecMonitor CSV): nothing left open for the collector to find.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ResourceWarning)
        gc.collect()
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)], [str(w.message) for w in caught]
    run = tmp_path / "run"
    killed_at = json.loads((run / "progress.json").read_text())["num_timesteps"]
    assert 0 < killed_at < config["total_timesteps"]

    train(config, resume=True, verbose=False)
    progress = json.loads((run / "progress.json").read_text())
    assert progress["num_timesteps"] == config["total_timesteps"], progress
    assert progress["segments"] == [0, killed_at]
    evals = [e["timesteps"] for e in json.loads((run / "evaluations.json").read_text())]
    assert evals == sorted(set(evals)) and evals[-1] == config["total_timesteps"], evals
    assert json.loads((run / "eval.json").read_text())["train_timesteps"] == config["total_timesteps"]
