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
    # 16 envs x 20 steps = 320-step rollouts; checkpoint_freq 3000 falls inside the 10th rollout, and
    # the checkpoint (3200) is no multiple of eval_freq (a resume once shifted later evaluations to 5200).
    "sb3_ppo": """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: PPO
n_envs: 16
total_timesteps: 6400
algo_kwargs: {n_steps: 20, batch_size: 160, n_epochs: 2, policy_kwargs: {net_arch: [16]}}
eval_freq: 2000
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


def _uninterrupted_evaluations(config):
    """The steps an uninterrupted run evaluates at: the first step at or past each multiple of
    eval_freq (SB3 steps n_envs at a time, the jitted backends a whole update), and the last step."""
    kw, total, freq = config["algo_kwargs"], config["total_timesteps"], config["eval_freq"]
    grain = config["n_envs"] * (kw["n_steps"] if config["algo"].startswith("jax.") else 1)
    steps = [-(-k * freq // grain) * grain for k in range(1, total // freq + 1)]
    return sorted({s for s in steps if s < total} | {total})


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
    assert evals == _uninterrupted_evaluations(config), evals
    assert json.loads((run / "eval.json").read_text())["train_timesteps"] == config["total_timesteps"]


def test_episodes_past_a_checkpoint_are_not_counted_twice(tmp_path):
    """A run killed at step 176 past its checkpoint (3200) logged episodes in monitor_0 that the
    resumed segment (monitor_1, from 3200) logs again: the learning curve counts them once."""
    from jaxarm.train.run import _read_monitors

    header = '#{"t_start": 0.0, "env_id": "x"}\nr,l,t,is_success,distance\n'
    (tmp_path / "monitor_0.monitor.csv").write_text(header + "".join(f"-1.0,{n},0.0,False,0.5\n" for n in [1600, 1600, 176]))
    (tmp_path / "monitor_1.monitor.csv").write_text(header + "-1.0,1600,0.0,True,0.01\n")
    steps, success, _ = _read_monitors(tmp_path, [0, 3200])
    assert steps.tolist() == [1600, 3200, 4800] and success.tolist() == [0, 0, 1]
