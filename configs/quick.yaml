# The README's main job: SAC + HER on the goal-conditioned reach task with the seed arm (rrpr), in the
# PD action mode (joint targets + gravity compensation from g(q)), so the policy only has to learn
# inverse kinematics. Same settings as reachgoal_sac_her.yaml, stopped at 80k env steps: the run
# logged in docs/envs.md crossed 95 % success on the 200 held-out targets at 80k steps.
# PPO (reach_ppo.yaml) learns this task far more slowly per env step: ~0.33 m mean distance after 50k.
env_id: jaxarm/ReachGoal-v0
env_kwargs: {robot: rrpr, action_mode: pd, horizon: 50}
algo: SAC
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
  # torch's fused Adam (all of a network's tensors updated in one call; CPU since torch 2.4): same SAC, 14 % less wall
  # time (2026-12-17, seed 0: 429 -> 370 s of training, 96.0 -> 96.5 %; docs/envs.md)
  policy_kwargs: {net_arch: [128, 128], optimizer_kwargs: {fused: true}}
eval_freq: 20000
checkpoint_freq: 20000
gif_episodes: 2
