"""A run killed and resumed logs what the same run uninterrupted logs: the evaluation steps, the
final step, and the training episodes of its learning curve (the monitor CSVs of SB3, the
``train_log.csv`` of the jitted trainers), each episode counted once.

Both runs are real (same config, same seed); the kill is simulated as in ``test_train_resume``:
a ``BaseException`` raised right after a checkpoint's ``progress.json`` is written (what
``kill -9`` there leaves), or at the first evaluation past that checkpoint (the killed segment
then logged episodes past its checkpoint, which the resumed segment logs again). Episodes last
``horizon`` steps (a reach episode ends early only if the arm diverges) and the checkpoints
fall at episode boundaries: the resumed segment restarts its envs from a reset (SB3 loads with
``force_reset``), so an episode cut by a kill is not logged by either segment.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from jaxarm.envs import register_envs
from jaxarm.train.config import load_config
from jaxarm.train.run import RunFolder, _read_monitors, read_train_log, train

register_envs()


class Killed(BaseException):
    pass


CONFIGS = {
    # The envs of tests/test_train_resume.py (planar2, 20-step episodes, 8 eval targets: compiled once
    # for both files). SAC: 8 envs, a round of episodes every 160 steps; checkpoints at 480 (an
    # episode boundary), evaluations every 300 (not a multiple of the checkpoint's).
    "sb3_sac": """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: SAC
n_envs: 8
total_timesteps: 800
algo_kwargs: {learning_starts: 160, batch_size: 16, policy_kwargs: {net_arch: [8]}}
eval_freq: 300
checkpoint_freq: 480
""",
    # configs/quick.yaml shrunk: SAC + HER on ReachGoal, 4 envs x 10-step episodes (40 env steps per
    # round of episodes); a checkpoint at 200 (an episode boundary), evaluations every 160.
    "sb3_sac_her": """
env_id: jaxarm/ReachGoal-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 10}
algo: SAC
policy: MultiInputPolicy
her: true
her_kwargs: {n_sampled_goal: 2, goal_selection_strategy: future}
n_envs: 4
total_timesteps: 480
algo_kwargs: {learning_starts: 40, buffer_size: 1000, batch_size: 16, train_freq: 1, gradient_steps: 1,
              policy_kwargs: {net_arch: [8]}}
eval_freq: 160
checkpoint_freq: 200
""",
    # PPO: 16 envs x 20 steps = 320-step rollouts = one round of 20-step episodes.
    "sb3_ppo": """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: PPO
n_envs: 16
total_timesteps: 1280
algo_kwargs: {n_steps: 20, batch_size: 160, n_epochs: 1, policy_kwargs: {net_arch: [8]}}
eval_freq: 500
checkpoint_freq: 640
""",
    # The jitted PPO: 32 envs x 10 steps per update, 20-step episodes (two updates per round).
    "jax_ppo": """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: jax.PPO
n_envs: 32
total_timesteps: 1920
algo_kwargs: {n_steps: 10, n_minibatches: 2, n_epochs: 1, net_arch: [16]}
eval_freq: 700
checkpoint_freq: 640
""",
}

# Default tier: SAC killed past its checkpoint (the harder case: episodes logged twice). The rest
# (each run compiles its own envs or trainer: tens of seconds on 2 cores) in -m extended.
CASES = [pytest.param(name, kill, marks=() if (name, kill) == ("sb3_sac", "past_checkpoint") else pytest.mark.extended)
         for name in CONFIGS for kill in ("at_checkpoint", "past_checkpoint")]


def _config(tmp_path, name, run):
    path = tmp_path / f"{name}.yaml"
    path.write_text(CONFIGS[name] + "n_eval_targets: 8\ngif_episodes: 0\nprogress_bar: false\nseed: 3\n")
    return load_config(path, [f"run_dir={tmp_path / run}"])


def _logs(run_dir, config):
    """(evaluation steps, final step, episode end steps of the learning curve)."""
    progress = json.loads((run_dir / "progress.json").read_text())
    evals = [e["timesteps"] for e in json.loads((run_dir / "evaluations.json").read_text())]
    if config["algo"].startswith("jax."):
        episodes = read_train_log(run_dir)[0]
    else:
        episodes = _read_monitors(run_dir, progress["segments"])[0]
    return evals, progress["num_timesteps"], np.asarray(episodes).tolist(), progress["segments"]


@pytest.mark.parametrize("name, kill", CASES)
def test_resumed_run_logs_what_an_uninterrupted_run_logs(tmp_path, monkeypatch, name, kill):
    whole = _config(tmp_path, name, "whole")
    train(whole, verbose=False)
    expected = _logs(tmp_path / "whole", whole)

    config = _config(tmp_path, name, "killed")
    write_progress, record_eval = RunFolder.write_progress, RunFolder.record_eval
    checkpoints = []

    def write_then_die(self, timesteps):
        write_progress(self, timesteps)
        checkpoints.append(timesteps)
        if kill == "at_checkpoint":
            raise Killed(timesteps)

    def evaluate_then_die(self, timesteps, res, save_best):
        entry = record_eval(self, timesteps, res, save_best)
        if checkpoints:
            raise Killed(timesteps)
        return entry

    monkeypatch.setattr(RunFolder, "write_progress", write_then_die)
    if kill == "past_checkpoint":
        monkeypatch.setattr(RunFolder, "record_eval", evaluate_then_die)
    with pytest.raises(Killed):
        train(config, verbose=False)
    monkeypatch.setattr(RunFolder, "write_progress", write_progress)
    monkeypatch.setattr(RunFolder, "record_eval", record_eval)
    assert checkpoints and 0 < checkpoints[0] < config["total_timesteps"]

    train(config, resume=True, verbose=False)
    evals, final, episodes, segments = _logs(tmp_path / "killed", config)
    assert segments == [0, checkpoints[0]]
    assert final == expected[1] == config["total_timesteps"]
    assert evals == expected[0], (evals, expected[0])
    assert len(episodes) == len(expected[2]) and episodes == expected[2], (episodes, expected[2])
