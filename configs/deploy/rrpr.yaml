# Identify -> control -> deploy on a plant that is not jaxarm (docs/deploy.md).
# The plant: MuJoCo (implicitfast, 1 ms) running the MJCF of rrpr with masses, COMs and inertias off by
# up to 30 % (physically consistent), armature, damping and dry friction (frictionloss) off by up to 30 %.
# 20 s excitation log on the plant -> jaxarm-sysid (WLS + consistent fit, the nominal rrpr as the
# starting model and prior) -> the nominal, identified and true models each drive (a) computed-torque
# tracking of a held-out trajectory and (b) the model-based reach baselines of jaxarm.train on the 200
# held-out targets, on the plant.
# Run: jaxarm-deploy configs/deploy/rrpr.yaml   (writes runs/deploy/rrpr/table.md,
#      results.json, deploy.png)
robot: rrpr
output: runs/deploy/rrpr
seed: 0
plant: {perturbation: 0.3, friction_perturbation: 0.3, rotation: 0.2, timestep: 0.001, integrator: implicitfast}
excitation:
  harmonics: 5
  period: 10.0
  margin: 0.1
  duration: 20.0          # s of training log at 1 kHz
  heldout_duration: 10.0  # s of held-out log (the torque-prediction column)
  frequency: 20.0         # rad/s, the excitation run's computed-torque error dynamics (nominal model)
  encoder_noise: 1.0e-4   # rad (m on the prismatic joint)
  torque_noise: 0.01      # fraction of each joint's RMS torque
sysid:                    # passed to jaxarm-sysid (docs/sysid.md), with the log paths and initial_model set by the loop
  estimator: wls
  filter: {window: 251, polyorder: 4, decimate: 10}
  fit: {steps: 300}
tracking: {harmonics: 5, period: 10.0, margin: 0.2, duration: 10.0, frequency: 10.0, damping: 1.0, encoder_noise: 1.0e-4}
reach:
  controllers: [osc, ct_ik]             # jaxarm.train.baseline, torque action mode
  env_id: jaxarm/Reach-v0
  env_kwargs: {action_mode: torque, horizon: 100}
  n_targets: 200
