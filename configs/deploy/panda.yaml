# Identify -> control -> deploy on the 7-DOF Franka Emika Panda (jaxarm/models/panda.yaml, Gaz et al. 2019
# parameters) as the nominal model; the plant is MuJoCo running the MJCF of a copy perturbed by up to 30 %
# (docs/deploy.md). Same protocol as configs/deploy/rrpr.yaml.
# Run: jaxarm-deploy configs/deploy/panda.yaml
robot: panda
output: runs/deploy/panda
seed: 0
plant: {perturbation: 0.3, friction_perturbation: 0.3, rotation: 0.2, timestep: 0.001, integrator: implicitfast}
excitation:
  harmonics: 5
  period: 10.0
  margin: 0.1
  duration: 20.0
  heldout_duration: 10.0
  frequency: 20.0
  encoder_noise: 1.0e-4
  torque_noise: 0.01
sysid:
  estimator: wls
  filter: {window: 251, polyorder: 4, decimate: 10}
  fit: {steps: 300}
tracking: {harmonics: 5, period: 10.0, margin: 0.2, duration: 10.0, frequency: 10.0, damping: 1.0, encoder_noise: 1.0e-4}
reach:
  controllers: [osc, ct_ik]
  env_id: jaxarm/Reach-v0
  env_kwargs: {action_mode: torque, horizon: 100}
  n_targets: 200
