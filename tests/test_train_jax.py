"""The jitted trainers (jax.PPO, jax.APG) on a tiny task: they learn (clearly better than random on
the held-out targets), write the run folder, and their in-jit held-out evaluation sees the same
episodes as ``jaxarm.train.evaluate`` (JaxVecEnv seeded 1 000 000 …)."""

from __future__ import annotations

import json

import jax
import pytest

from jaxarm.envs import register_envs
from tiers import tiered
from jaxarm.train.config import ConfigError, load_config
from jaxarm.train.evaluate import HELD_OUT_SEED, evaluate, random_policy

register_envs()

# Brax's envs/fast.py idea: the 2-link planar arm, PD targets, 0.4 s episodes, a 20 cm threshold.
TASK = """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
seed: 0
n_eval_targets: 64
eval_freq: 51200
checkpoint_freq: 51200
gif_episodes: 0
progress_bar: false
"""
ALGOS = {
    "jax.PPO": "n_envs: 128\ntotal_timesteps: 153600\n"
               "algo_kwargs: {n_steps: 20, n_epochs: 8, n_minibatches: 4, learning_rate: 0.003, gamma: 0.9, net_arch: [64, 64]}\n",
    "jax.APG": "n_envs: 32\ntotal_timesteps: 25600\n"
               "algo_kwargs: {learning_rate: 0.003, net_arch: [64, 64]}\n",
}


def _config(tmp_path, algo, *overrides):
    path = tmp_path / "tiny.yaml"
    path.write_text(TASK + f"algo: {algo}\n" + ALGOS[algo])
    return load_config(path, [f"run_dir={tmp_path / 'run'}", *overrides])


# jax.APG's update back-propagates through 20 simulator steps: ~15 s to trace and ~15 s to compile on
# planar2 (README, "Tests"), the longest smoke test; -m extended (CI runs it). jax.PPO by default.
@pytest.mark.parametrize("algo", tiered(sorted(ALGOS), ("jax.PPO",)))
def test_jitted_trainer_learns_and_writes_its_run_folder(tmp_path, algo):
    from jaxarm.train.run import load_policy, train

    config = _config(tmp_path, algo)
    with jax.enable_x64(False):  # float32, as users (and the CLI) train
        run = train(config, verbose=False)
    for name in ("config.yaml", "checkpoint.npz", "best_model.npz", "final_model.npz", "eval.json",
                 "evaluations.json", "progress.json", "learning_curve.png", "train_log.csv"):
        assert (run / name).is_file(), name
    assert any((run / "tb").rglob("events.out.tfevents.*"))
    assert json.loads((run / "progress.json").read_text())["num_timesteps"] == config["total_timesteps"]

    kw = config["env_kwargs"]
    # float32 as in training: the held-out targets are drawn in the robot's dtype, so float64 draws
    # (this suite's default) would be different targets.
    with jax.enable_x64(False):
        policy = load_policy(run, config, "final_model.npz")
        learned = evaluate(lambda obs, batch: policy(obs), config["env_id"], kw, n_targets=64)
        rnd = evaluate(random_policy(0), config["env_id"], kw, n_targets=64)
    # The same held-out targets for both: a learned IK map must be far closer than random actions.
    # Measured 2026-12-15: PPO 0.48 m, APG 1.06 m against random 2.22 m (APG then with 128 envs). APG
    # since 2026-12-17: 32 envs, 40 updates, 1.04 m against 2.22 m (ratio 0.47), 44 s alone; each update
    # is ~1 s of back-propagation through the simulator (docs/simulator.md, "What gradients cost").
    ratio = 0.5 if algo == "jax.PPO" else 0.6
    assert learned["distance_mean"] < ratio * rnd["distance_mean"], (learned["distance_mean"], rnd["distance_mean"])
    if algo == "jax.PPO":  # APG's 40 updates shrink the distances but do not yet reach the 20 cm threshold
        assert learned["success_rate"] >= rnd["success_rate"] + 0.15, (learned["success_rate"], rnd["success_rate"])

    # The run's last evaluation (the in-jit one, of the final weights) saw the episodes evaluate() sees.
    last = json.loads((run / "evaluations.json").read_text())[-1]
    assert last["timesteps"] == config["total_timesteps"]
    assert abs(last["distance_mean"] - learned["distance_mean"]) < 1e-3, (last, learned["distance_mean"])
    assert abs(last["success_rate"] - learned["success_rate"]) <= 1 / 64


def test_jitted_trainer_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="must be a multiple of n_envs \\* n_steps = 2560"):
        _config(tmp_path, "jax.PPO", "total_timesteps=10000")
    with pytest.raises(ConfigError, match="not options of jax.PPO"):
        _config(tmp_path, "jax.PPO", "algo_kwargs.batch_size=64")
    with pytest.raises(ConfigError, match="must be a multiple of n_envs \\* horizon = 640"):
        _config(tmp_path, "jax.APG", "total_timesteps=10000")
    with pytest.raises(ConfigError, match="truncation=-1"):
        _config(tmp_path, "jax.APG", "algo_kwargs.truncation=-1")
    with pytest.raises(ConfigError, match="env_id must be one of \\['jaxarm/Reach-v0'"):
        _config(tmp_path, "jax.APG", "env_id=jaxarm/ReachGoal-v0")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["reach_jax_ppo_torque", "reach_jax_ppo", "reach_jax_ppo_fast", "reach_jax_ppo_ur5e",
                                  "reach_apg"])
def test_shipped_jitted_trainer_config_reaches_95_percent(tmp_path, name):
    """docs/envs.md's jitted-PPO rows (rrpr, torque and PD; the 6-DOF UR5e, PD) and the jax.APG row
    (rrpr, PD): >= 95 % on the 200 held-out targets.

    A few minutes each on 2 cores for the PPO configs (4.1M-8.2M env steps), ~43 min for APG (1.92M);
    float32, as the CLI runs them.
    """
    from pathlib import Path

    from jaxarm.train.run import train

    config = load_config(Path(__file__).parents[1] / "configs" / f"{name}.yaml",
                         [f"run_dir={tmp_path / 'run'}", "gif_episodes=0"])
    with jax.enable_x64(False):
        run = train(config, verbose=False)
    result = json.loads((run / "eval.json").read_text())
    assert result["success_rate"] >= 0.95 and result["first_95_timesteps"] is not None, result["success_rate"]


def test_ppo_shuffle_is_a_permutation_that_mixes():
    """jax.PPO's one-sort shuffle (train/jax_ppo.py): every index exactly once, different per key, and
    no index left in place more often than chance (1 of 25 600 per draw)."""
    import numpy as np

    from jaxarm.train.jax_ppo import _shuffle

    n = 25_600
    perms = [np.asarray(_shuffle(jax.random.PRNGKey(k), n)) for k in range(3)]
    for p in perms:
        assert np.array_equal(np.sort(p), np.arange(n))
        assert np.sum(p == np.arange(n)) < 10
    assert not np.array_equal(perms[0], perms[1])


def test_evaluate_ends_each_episode_where_the_simulator_diverged():
    """A diverged arm ends its episode early and the env auto-resets; ``evaluate`` keeps that
    episode's last info (the distance of its last finite state), not the info of the fresh episode
    that runs until the horizon (it used to assert that every final info was truncated or diverged,
    which a 7-DOF policy broke). 1 Hz control with one sub-step makes the joint-limit spring
    unstable (amplification ~1e4 per step), so every arm diverges within the horizon."""
    import warnings

    import numpy as np

    from jaxarm.envs.sb3 import JaxVecEnv
    from jaxarm.train.evaluate import HELD_OUT_SEED

    kw = {"robot": "planar2", "action_mode": "pd", "horizon": 10, "control_hz": 1.0, "substeps": 1}
    actions = np.full((16, 2), 0.9)
    with jax.enable_x64(False), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # StiffLimitWarning: the instability this test wants
        res = evaluate(lambda obs, batch: actions, "jaxarm/Reach-v0", kw, n_targets=16)
        env = JaxVecEnv(16, "jaxarm/Reach-v0", **kw)
        env.seed(HELD_OUT_SEED)
        env.reset()
        first_end, at_horizon = [None] * 16, None
        for _ in range(10):
            _, _, dones, infos = env.step(actions)
            for i in np.flatnonzero(dones):
                first_end[i] = first_end[i] or infos[i]
            at_horizon = infos
    assert res["diverged"] == 16 and all(info["diverged"] for info in first_end)
    assert res["distances"] == [info["distance"] for info in first_end]
    assert not any(info["diverged"] for info in at_horizon)  # the fresh episodes the old code read
