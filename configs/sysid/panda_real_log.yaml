# Identify the Franka Emika Panda from its real torque log: the excitation trajectory of Gaz et al.
# (IEEE RA-L 2019) with the joint torque sensors' readings, read from ../shared/data/panda-gaz2019
# (GPL-3.0: read in place, never copied into this repository; the paths are relative to the
# directory jaxarm-sysid runs in, the repository root).
# Run:  jaxarm-sysid configs/sysid/panda_real_log.yaml
#   or  python scripts/panda_real_log.py   (the same run, and it writes docs/sysid-panda-log.md)
initial_model: panda          # the bundled model: geometry, and the prior the regulariser pulls toward
output: runs/sysid/panda_real_log
estimator: wls                # the linear estimate reported beside the consistent fit; WLS row weights
data:
  logs:
    - format: text            # one value per line; sample k, joint j on line 7 k + j
      time: ../shared/data/panda-gaz2019/exciting_traj_time.txt
      q: ../shared/data/panda-gaz2019/exciting_traj_positions.txt
      qd: ../shared/data/panda-gaz2019/exciting_traj_velocity.txt     # logged: qdd is its derivative
      tau: ../shared/data/panda-gaz2019/exciting_traj_torques.txt
  drop_repeated: true         # 1238 rows re-read the previous state under a later host timestamp
  # A 201-sample (~0.2 s) cubic window: the excitation has little above 1 Hz and the logged qd is
  # noisy; a 51-sample window triples every model's error (docs/panda-published-models.md).
  filter: {window: 201, polyorder: 3, decimate: 20}
joint_model: {offset: true, viscous: true, coulomb: identified_smoothing, coulomb_velocity: 0.05}
regularization: {folds: 3, grid: [1.0e-6, 1.0e-5, 1.0e-4]}
fit: {steps: 200}
compare:
  - name: Gaz et al. 2019 (published)
    robot: configs/sysid/models/panda_gaz2019.yaml
    joint_model: configs/sysid/models/panda_gaz2019_friction.yaml
