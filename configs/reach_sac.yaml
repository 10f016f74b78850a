# SAC on jaxarm/Reach-v0 (rrpr, PD action mode). SB3's SAC update loop (~60-90 gradient steps/s on
# one core) bounds the run, so 8 envs share 2 gradient steps per vector step (0.25 per env step).
# Logged 2026-12-13 (docs/envs.md): 98.5 % success on the 200 held-out targets (best model); first
# >= 95 % at 130k env steps; 88 % at 100k, so 200k steps.
env_id: jaxarm/Reach-v0
env_kwargs: {robot: rrpr, action_mode: pd, horizon: 50}
algo: SAC
policy: MlpPolicy
n_envs: 8
total_timesteps: 200000
seed: 0
algo_kwargs:
  learning_starts: 1000
  buffer_size: 200000
  batch_size: 256
  learning_rate: 0.001
  gamma: 0.95
  tau: 0.05
  train_freq: 1
  gradient_steps: 2
  policy_kwargs: {net_arch: [128, 128]}
eval_freq: 10000
checkpoint_freq: 10000
