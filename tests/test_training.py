"""Training: config handling, a short PPO run on planar2 that must beat a random policy, the run
folder's contents, resume from checkpoint, jaxarm-eval, and the operational-space baseline."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import jaxarm
from jaxarm.envs import register_envs
from jaxarm.train.config import ConfigError, apply_overrides, load_config
from jaxarm.train.evaluate import evaluate, random_policy

register_envs()

# A tiny task (Brax's envs/fast.py idea): the 2-link planar arm, PD targets, 0.4 s episodes.
TINY = """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: PPO
n_envs: 16
total_timesteps: 6400
seed: 0
algo_kwargs: {n_steps: 20, batch_size: 160, n_epochs: 10, learning_rate: 0.003, gamma: 0.9,
              policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}}
eval_freq: 3200
checkpoint_freq: 3200
n_eval_targets: 64
gif_episodes: 1
progress_bar: false
"""


def _config(tmp_path, **changes):
    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    overrides = [f"{k}={v}" for k, v in changes.items()]
    return load_config(path, [f"run_dir={tmp_path / 'run'}"] + overrides)


def test_config_overrides_and_errors(tmp_path):
    config = _config(tmp_path, total_timesteps="2e4")
    assert config["total_timesteps"] == 20000 and config["name"] == "tiny"
    config = apply_overrides(config, ["algo_kwargs.learning_rate=1e-4", "env_kwargs.horizon=30"])
    assert config["algo_kwargs"]["learning_rate"] == 1e-4 and config["env_kwargs"]["horizon"] == 30
    with pytest.raises(ConfigError, match="unknown key 'lerning_rate'"):
        apply_overrides(config, ["lerning_rate=1"])
    with pytest.raises(ConfigError, match="expected key=value"):
        apply_overrides(config, ["total_timesteps"])
    with pytest.raises(ConfigError, match="algo='DQN'"):
        _config(tmp_path, algo="DQN")
    with pytest.raises(ConfigError, match="her=true needs an off-policy"):
        _config(tmp_path, her="true")


_CONFIGS = Path(__file__).parents[1] / "configs"


@pytest.mark.parametrize("name", sorted(p.stem for p in _CONFIGS.glob("*.yaml")))
def test_shipped_configs_load(name):
    """Every training config in configs/ validates (configs/sysid and configs/deploy have their own tests)."""
    config = load_config(_CONFIGS / f"{name}.yaml")
    assert config["env_kwargs"]["robot"] in jaxarm.list_robots()


@pytest.mark.slow
def test_demo_config_reaches_95_percent(tmp_path):
    """configs/quick.yaml, what `make demo` trains (SB3 SAC + HER, rrpr, PD mode, 80 000 env steps):
    >= 95 % on the 200 held-out targets, the README's figure. ~6-7 min on 2 cores; float32, as the
    CLI runs it."""
    import jax

    from jaxarm.train.run import train

    config = load_config(_CONFIGS / "quick.yaml", [f"run_dir={tmp_path / 'run'}", "gif_episodes=0",
                                                   "progress_bar=false"])
    with jax.enable_x64(False):
        run = train(config, verbose=False)
    result = json.loads((run / "eval.json").read_text())
    assert result["success_rate"] >= 0.95, result["success_rate"]


def test_short_training_beats_random_and_resumes(tmp_path):
    from jaxarm.train.cli import eval_main
    from jaxarm.train.run import RunExistsError, train

    config = _config(tmp_path)
    run = train(config, verbose=False)
    for name in ("config.yaml", "checkpoint.zip", "best_model.zip", "final_model.zip", "eval.json",
                 "evaluations.json", "progress.json", "learning_curve.png", "policy.gif", "monitor_0.monitor.csv"):
        assert (run / name).is_file(), name
    assert any((run / "tb").iterdir())
    from jaxarm.train.evaluate import sb3_policy
    from jaxarm.train.sb3 import load_model

    assert json.loads((run / "eval.json").read_text())["n_targets"] == 64
    final = evaluate(sb3_policy(load_model(run / "final_model.zip", config)), config["env_id"],
                     config["env_kwargs"], n_targets=64)
    random = evaluate(random_policy(0), config["env_id"], config["env_kwargs"], n_targets=64)
    # The same held-out targets for both; a learned IK map must be clearly closer.
    assert final["distance_mean"] < 0.75 * random["distance_mean"], (final["distance_mean"], random["distance_mean"])
    assert json.loads((run / "progress.json").read_text())["num_timesteps"] == 6400

    with pytest.raises(RunExistsError):
        train(config, verbose=False)
    train(dict(config, total_timesteps=9600), resume=True, verbose=False)
    progress = json.loads((run / "progress.json").read_text())
    assert progress["num_timesteps"] == 9600 and progress["segments"] == [0, 6400]
    assert (run / "monitor_1.monitor.csv").is_file()
    assert [e["timesteps"] for e in json.loads((run / "evaluations.json").read_text())] == [3200, 6400, 9600]

    assert eval_main([str(run), "--gif-episodes", "0"]) == 0


def test_operational_space_baseline_reaches_targets():
    """The model-based controller (D, C, g, J from jaxarm) puts the rrpr tip on most held-out targets.

    (It is not perfect: effort saturation and joint limits defeat a task-space law on a few.)
    """
    from jaxarm.train.baselines import make_batch_policy

    robot = jaxarm.load_robot("rrpr")
    policy = make_batch_policy(robot)
    kwargs = {"robot": "rrpr", "horizon": 100}
    res = evaluate(lambda obs, batch: policy(batch), "jaxarm/Reach-v0", kwargs, n_targets=16)
    rnd = evaluate(random_policy(0), "jaxarm/Reach-v0", kwargs, n_targets=16)
    assert res["success_rate"] >= 0.8 and res["distance_median"] < 0.01 and res["diverged"] == 0
    assert rnd["success_rate"] < 0.1
