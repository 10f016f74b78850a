# configs/deploy/rrpr_jax_ppo_torque.yaml at a low control rate: the same torque-mode jax.PPO policy per
# model (nominal, identified, true), trained and evaluated at 10 Hz (each torque held for 0.1 s, 20
# physics sub-steps of 5 ms in jaxarm, 100 MuJoCo steps of 1 ms on the plant) with 10-step (1 s)
# episodes, success judged at the last step. At 50 Hz a learned policy corrects its model's errors by
# feedback every 20 ms and the models do not separate; with ten decisions per reach, what each held
# torque does over 0.1 s -- the inertia and gravity the policy learned from its model (feed-forward) --
# decides where the arm ends (docs/deploy.md).
# Run: jaxarm-deploy configs/deploy/rrpr_jax_ppo_10hz.yaml [--train-seed N --output DIR]
robot: rrpr
output: runs/deploy/rrpr_jax_ppo_10hz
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
    overrides: [env_kwargs.control_hz=10, env_kwargs.horizon=10, env_kwargs.substeps=20, total_timesteps=6144000,
                eval_freq=2048000, checkpoint_freq=2048000]
