# jax.PPO on jaxarm/Reach-v1 with the 7-DOF Panda in the torque action mode (issue 30): the velocity-implicit
# integrator with velocity limits, the PD's derivative term implicit, divergence never pays.
# 100-step (2 s) episodes: under the Panda's velocity limits (2.2-2.6 rad/s) a 1 s episode cannot
# turn the base to every target. PPO in one jitted update (train/jax_ppo.py); total_timesteps must be
# a multiple of n_envs * n_steps.
env_id: jaxarm/Reach-v1
env_kwargs: {robot: panda, action_mode: torque, horizon: 100}
algo: jax.PPO
n_envs: 1024
total_timesteps: 16384000   # 8.2 M reached 88 %; 16.4 M: 97.5 % held-out, first >= 95 % at 14.3 M (docs/envs.md)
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
  net_arch: [128, 128]
  log_std_init: -1.2
eval_freq: 512000
checkpoint_freq: 1024000
progress_bar: false
