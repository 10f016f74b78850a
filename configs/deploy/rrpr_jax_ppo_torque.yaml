# configs/deploy/rrpr.yaml plus a reach policy trained by jaxarm-train on each model (nominal,
# identified, true): configs/reach_jax_ppo_torque.yaml (jax.PPO, TORQUE action mode: the policy itself
# must learn gravity and inertia, so it inherits the training model's errors), cut to 3.072 M env steps,
# then evaluated on the MuJoCo plant on the 200 held-out targets (docs/deploy.md).
# Run: jaxarm-deploy configs/deploy/rrpr_jax_ppo_torque.yaml
robot: rrpr
output: runs/deploy/rrpr_jax_ppo_torque
seed: 0
plant: {perturbation: 0.3, friction_perturbation: 0.3, rotation: 0.2, timestep: 0.001, integrator: implicitfast}
excitation: {harmonics: 5, period: 10.0, margin: 0.1, duration: 20.0, heldout_duration: 10.0, frequency: 20.0,
             encoder_noise: 1.0e-4, torque_noise: 0.01}
sysid:
  estimator: wls
  filter: {window: 251, polyorder: 4, decimate: 10}
  fit: {steps: 300}
tracking: {harmonics: 5, period: 10.0, margin: 0.2, duration: 10.0, frequency: 10.0, damping: 1.0, encoder_noise: 1.0e-4}
reach:
  controllers: [osc]
  env_id: jaxarm/Reach-v0
  env_kwargs: {action_mode: torque, horizon: 100}
  n_targets: 200
  train:
    config: configs/reach_jax_ppo_torque.yaml
    overrides: [total_timesteps=3072000, eval_freq=1024000, checkpoint_freq=1024000]
