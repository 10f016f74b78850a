# Simulation-error fit (multiple shooting through jaxarm.sim, Levenberg-Marquardt) from noisy
# position-only data on the rrpr arm: the initial model has the rod's mass (link 3) +30%, every
# joint's viscous friction -30% and Coulomb friction +30%; 9 parameters are fitted.
# Run: jaxarm-sysid configs/sysid/rrpr_simerr.yaml   (results quoted in docs/sysid.md)
robot: rrpr
output: runs/sysid/rrpr_simerr
seed: 0
excitation: {harmonics: 3, period: 4.0, margin: 0.3}
data:
  duration: 3.0
  rate: 100.0
  encoder_noise: 1.0e-3   # rad (m on the prismatic joint)
  torque_noise: 0.0       # commanded efforts are known exactly
  method: simulate        # feed-forward + PD tracking, gains scaled by each joint's inertia
  derivatives: none       # positions only
  integrator: rk4
  substeps: 2             # 5 ms RK4 steps: the wrist's Coulomb slope fc4 / v_c over D44 is ~460 1/s
  filter: {window: 21, polyorder: 3}   # only to initialise the shooting-node velocities
heldout: {duration: 3.0, start: 1.7}
estimator: simulation_error
fit:
  free: [[mass, 2], [viscous, 0], [viscous, 1], [viscous, 2], [viscous, 3],
         [coulomb, 0], [coulomb, 1], [coulomb, 2], [coulomb, 3]]
  initial_factors: [1.3, 0.7, 0.7, 0.7, 0.7, 1.3, 1.3, 1.3, 1.3]
  window: 25
  steps: 40               # Levenberg-Marquardt iterations
free_simulation: {horizon: 50, stride: 1}
