# Analytic policy gradients through the simulator (train/apg.py) on jaxarm/Reach-v0 (rrpr, PD mode):
# each update rolls 32 fresh 50-step episodes of the deterministic policy and follows the exact
# gradient of their mean return through the dynamics (no critic, no sampling noise), the gradient
# through the state stopped every 10 control steps (truncation). 1 200 updates.
# docs/envs.md, "Policies trained through the simulator" (2026-12-17, 2 cores): >= 95 % on the 200
# held-out targets after 960 000 env steps and 1 384 s, 98.5 % (0.7 cm mean distance) at the end, 2 563 s.
# Before 2026-12-17 this config had 256 envs per update and no truncation (1 % after 10 updates).
env_id: jaxarm/Reach-v0
env_kwargs: {robot: rrpr, action_mode: pd, horizon: 50}
algo: jax.APG
n_envs: 32
total_timesteps: 1920000
seed: 0
algo_kwargs:
  learning_rate: 0.001
  anneal_lr: true
  truncation: 10
  max_grad_norm: 1.0
  net_arch: [128, 128]
eval_freq: 192000
checkpoint_freq: 384000
progress_bar: false
