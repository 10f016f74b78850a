# Identify the PUMA 560 (RTB/Armstrong parameters) from synthetic data with 1% torque noise and
# 1e-4 rad encoder noise; derivatives from the zero-phase Savitzky-Golay filter.
# Run: jaxarm-sysid configs/sysid/puma560.yaml
robot: puma560
output: runs/sysid/puma560
seed: 0
excitation: {harmonics: 5, period: 10.0, margin: 0.1}
data:
  duration: 20.0
  rate: 1000.0
  encoder_noise: 1.0e-4
  torque_noise: 0.01
  method: inverse_dynamics
  derivatives: none
  filter: {window: 251, polyorder: 4, decimate: 10}   # 0.25 s window (docs/sysid.md: 0.4 s biased the best-determined parameter by 0.5 SE, 0.2 s let the held-out RMSE reach 1.2x noise), then every 10th sample
heldout: {duration: 10.0, start: 3.3}
estimator: wls
prior: {perturbation: 0.3}
fit: {steps: 1000}
free_simulation: {horizon: 500, stride: 1}   # 0.5 s open-loop segments; logged efforts held 1 ms
coverage: {draws: 200}   # the standard errors' coverage over 200 fresh noise draws (report.md, coverage.png)
