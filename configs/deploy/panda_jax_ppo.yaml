# configs/deploy/panda.yaml plus a reach policy trained by jaxarm-train on each model (nominal,
# identified, true): configs/reach_jax_ppo_ur5e.yaml (jax.PPO, PD action mode, 128x128 nets) with the
# Panda as its robot, then evaluated on the MuJoCo plant on the 200 held-out targets (docs/deploy.md).
# In the PD mode the model sits in the action layer (gravity compensation g(q) and inertia scaling).
# Run: jaxarm-deploy configs/deploy/panda_jax_ppo.yaml
robot: panda
output: runs/deploy/panda_jax_ppo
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
    config: configs/reach_jax_ppo_ur5e.yaml
    overrides: [eval_freq=1024000, checkpoint_freq=2048000]   # 8.192 M env steps per policy (~3 min each)
