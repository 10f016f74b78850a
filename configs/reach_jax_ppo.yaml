# PPO in one jitted update (train/jax_ppo.py) on jaxarm/Reach-v0 (rrpr, PD action mode): 1024 envs
# step inside the compiled program, 25 steps each per update (25 600 env steps), then GAE and
# 4 epochs of 16 minibatches. total_timesteps must be a multiple of n_envs * n_steps.
# 64x64 networks since 2026-12-17: >= 95 % on the held-out targets after 43 / 50 / 59 s over 3 seeds
# on the 2 cores (docs/envs.md); 128x128 nets ran half as many env steps/s for about the same curve.
env_id: jaxarm/Reach-v0
env_kwargs: {robot: rrpr, action_mode: pd, horizon: 50}
algo: jax.PPO
n_envs: 1024
total_timesteps: 4096000
seed: 0
algo_kwargs:
  n_steps: 25
  n_epochs: 4
  n_minibatches: 16
  learning_rate: 0.002
  anneal_lr: true
  gamma: 0.95
  gae_lambda: 0.9
  clip_range: 0.2
  max_grad_norm: 0.5
  net_arch: [64, 64]
  log_std_init: -1.2
eval_freq: 256000
checkpoint_freq: 512000
progress_bar: false
