# jax.PPO on jaxarm/Reach-v1 with the 5-DOF SO-101 in the PD action mode (issue 30): the velocity-implicit
# integrator with velocity limits, the PD's derivative term implicit, divergence never pays.
# 100-step (2 s) episodes, as for the other arms of issue 30 (the Panda and the UR5e need them: a 1 s episode cannot
# turn their bases to every target). PPO in one jitted update (train/jax_ppo.py); total_timesteps must be
# a multiple of n_envs * n_steps.
env_id: jaxarm/Reach-v1
env_kwargs: {robot: so101, action_mode: pd, horizon: 100}
algo: jax.PPO
n_envs: 1024
total_timesteps: 6144000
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
