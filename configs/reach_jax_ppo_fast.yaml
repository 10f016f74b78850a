# The fastest trainer: reach_jax_ppo.yaml (jitted PPO, rrpr, PD action mode, 64x64 nets) with ONE epoch
# of 16 minibatches per update instead of four, learning rate 3e-3, and three times the env steps
# (12.3 M). Each update (1024 envs x 25 steps, then GAE and the epoch) is cheaper, so training ran at
# 264-329 k env steps/s against 103-124 k over 3 seeds; it needs more env steps to reach 95 % but fewer
# seconds (docs/envs.md, 2026-12-17). total_timesteps must be a multiple of n_envs * n_steps.
# Run: python -m jaxarm.train configs/reach_jax_ppo_fast.yaml
env_id: jaxarm/Reach-v0
env_kwargs: {robot: rrpr, action_mode: pd, horizon: 50}
algo: jax.PPO
n_envs: 1024
total_timesteps: 12288000
seed: 0
algo_kwargs:
  n_steps: 25
  n_epochs: 1
  n_minibatches: 16
  learning_rate: 0.003
  anneal_lr: true
  gamma: 0.95
  gae_lambda: 0.9
  clip_range: 0.2
  max_grad_norm: 0.5
  net_arch: [64, 64]
  log_std_init: -1.2
eval_freq: 512000
checkpoint_freq: 2048000
progress_bar: false
