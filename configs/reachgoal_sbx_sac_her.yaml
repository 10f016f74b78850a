# SBX's SAC (stable-baselines in JAX, `pip install "jaxarm[sbx]"`) + HER on jaxarm/ReachGoal-v0 (rrpr, PD
# mode): configs/quick.yaml (SB3 SAC + HER, the demo) with only the algo changed, for a like-for-like
# comparison of the update loops on these 2 cores (docs/envs.md, "Learning at JAX speed").
env_id: jaxarm/ReachGoal-v0
env_kwargs: {robot: rrpr, action_mode: pd, horizon: 50}
algo: sbx.SAC
policy: MultiInputPolicy
her: true
her_kwargs: {n_sampled_goal: 4, goal_selection_strategy: future}
n_envs: 8
total_timesteps: 80000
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
eval_freq: 20000
checkpoint_freq: 20000
gif_episodes: 0
