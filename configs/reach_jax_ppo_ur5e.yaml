# reach_jax_ppo.yaml on the 6-DOF UR5e (PD action mode), with twice the budget. PPO in one jitted
# update (train/jax_ppo.py) on jaxarm/Reach-v0: 1024 envs
# step inside the compiled program, 25 steps each per update (25 600 env steps), then GAE and
# 4 epochs of 16 minibatches. total_timesteps must be a multiple of n_envs * n_steps.
env_id: jaxarm/Reach-v0
env_kwargs: {robot: ur5e, action_mode: pd, horizon: 50}
algo: jax.PPO
n_envs: 1024
total_timesteps: 8192000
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
eval_freq: 256000
checkpoint_freq: 512000
progress_bar: false
