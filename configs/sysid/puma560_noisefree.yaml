# Noise-free PUMA 560 data with exact derivatives: the base parameters are recovered to rounding.
# Run: jaxarm-sysid configs/sysid/puma560_noisefree.yaml
robot: puma560
output: runs/sysid/puma560_noisefree
seed: 0
excitation: {harmonics: 5, period: 10.0, margin: 0.1}
data: {duration: 20.0, rate: 100.0, encoder_noise: 0.0, torque_noise: 0.0, derivatives: exact}
heldout: {duration: 10.0, start: 3.3}
estimator: ols
prior: {perturbation: 0.3}
fit: {steps: 1000}
free_simulation: {horizon: 50, stride: 1, enabled: false}
