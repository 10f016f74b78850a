"""The SBX backend (``algo: sbx.SAC``, stable-baselines in JAX) on JaxVecEnv: a tiny task that it
must learn (clearly closer than random on the held-out targets), and its run folder."""

from __future__ import annotations

import json

import pytest

from jaxarm.envs import register_envs
from jaxarm.train.config import load_config
from jaxarm.train.evaluate import evaluate, random_policy

register_envs()

TINY = """
env_id: jaxarm/Reach-v0
env_kwargs: {robot: planar2, action_mode: pd, horizon: 20, success_threshold: 0.2}
algo: sbx.SAC
n_envs: 8
total_timesteps: 4000
seed: 0
algo_kwargs: {learning_starts: 400, batch_size: 128, learning_rate: 0.001, gamma: 0.9, train_freq: 1,
              gradient_steps: 8, policy_kwargs: {net_arch: [64, 64]}}
eval_freq: 2000
checkpoint_freq: 2000
n_eval_targets: 64
gif_episodes: 1
progress_bar: false
"""


@pytest.mark.extended  # ~25 s; the SB3 SAC smoke test (test_training.py) runs by default, this in CI
def test_sbx_sac_learns_on_jaxvecenv(tmp_path):
    # Imported here, not at collection: sbx (with flax) takes ~3 s to import, which every xdist
    # worker would pay for a test that only the extended tier runs.
    pytest.importorskip("sbx", reason="the SBX backend needs sbx-rl (pip install sbx-rl)")
    from jaxarm.train.run import load_policy, train

    path = tmp_path / "tiny.yaml"
    path.write_text(TINY)
    config = load_config(path, [f"run_dir={tmp_path / 'run'}"])
    import jax

    # SBX's own networks broadcast by rank promotion, which this suite makes raise; float32 as users run it.
    with jax.numpy_rank_promotion("allow"), jax.enable_x64(False):
        run = train(config, verbose=False)
    for name in ("checkpoint.zip", "replay_buffer.pkl", "best_model.zip", "final_model.zip", "eval.json",
                 "learning_curve.png", "policy.gif", "monitor_0.monitor.csv"):
        assert (run / name).is_file(), name
    assert json.loads((run / "progress.json").read_text())["num_timesteps"] == 4000
    kw = config["env_kwargs"]
    with jax.numpy_rank_promotion("allow"), jax.enable_x64(False):
        policy = load_policy(run, config, "final_model.zip")
        learned = evaluate(lambda obs, batch: policy(obs), config["env_id"], kw, n_targets=64)
        rnd = evaluate(random_policy(0), config["env_id"], kw, n_targets=64)
    assert learned["distance_mean"] < 0.6 * rnd["distance_mean"], (learned["distance_mean"], rnd["distance_mean"])
