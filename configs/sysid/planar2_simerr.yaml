# Simulation-error fit (multiple shooting through jaxarm.sim, Levenberg-Marquardt) from noisy
# position-only data: planar2 with joint friction; the initial model has m2 +30%, viscous -30%,
# Coulomb +30%. Run: jaxarm-sysid configs/sysid/planar2_simerr.yaml
# (configs/sysid/rrpr_simerr.yaml is the same fit on the 4-DOF rrpr arm.)
robot: planar2
true_overrides: {viscous: [0.5, 0.3], coulomb: [0.3, 0.2]}
output: runs/sysid/planar2_simerr
seed: 0
excitation: {harmonics: 3, period: 4.0, margin: 0.3}
data:
  duration: 3.0
  rate: 100.0
  encoder_noise: 1.0e-3
  torque_noise: 0.0       # commanded efforts are known exactly
  method: simulate        # PD + feed-forward tracking in jaxarm.sim; applied efforts are logged
  derivatives: none       # positions only
  integrator: semi_implicit_euler
  substeps: 1
  filter: {window: 21, polyorder: 3}   # only to initialise the shooting-node velocities
heldout: {duration: 3.0, start: 1.7}
estimator: simulation_error
fit:
  free: [[mass, 1], [viscous, 0], [viscous, 1], [coulomb, 0], [coulomb, 1]]
  initial_factors: [1.3, 0.7, 0.7, 1.3, 1.3]
  window: 25
  steps: 40               # Levenberg-Marquardt iterations
free_simulation: {horizon: 50, stride: 1}
