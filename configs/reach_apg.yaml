# Analytic policy gradients through the simulator (train/apg.py) on jaxarm/Reach-v0 (rrpr, PD mode):
# each update rolls 32 fresh 50-step episodes of the deterministic policy and follows the exact
# gradient of their mean return through the dynamics (no critic, no sampling noise), the gradient
# through the state stopped every 10 control steps (truncation). 300 updates.
# docs/envs.md, "Policies trained through the simulator": 29 % on the 200 held-out targets (13.2 cm
# mean distance) after 694 s on 2 cores (2026-12-17); without truncation 12 % (24.2 cm) in 719 s.
# Before 2026-12-17 this config had 256 envs per update and no truncation (1 % after 10 updates).
env_id: jaxarm/Reach-v0
env_kwargs: {robot: rrpr, action_mode: pd, horizon: 50}
algo: jax.APG
n_envs: 32
total_timesteps: 480000
seed: 0
algo_kwargs:
  learning_rate: 0.001
  anneal_lr: true
  truncation: 10
  max_grad_norm: 1.0
  net_arch: [128, 128]
eval_freq: 48000
checkpoint_freq: 96000
progress_bar: false
