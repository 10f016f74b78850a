# Franka Emika Panda (7 DOF), Craig's modified DH, with the dynamic parameters identified by
#   C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic identification of the
#   Franka Emika Panda robot with retrieval of feasible parameters using penalty-based optimization",
#   IEEE Robotics and Automation Letters 4(4), 2019, pp. 4147-4154, doi:10.1109/LRA.2019.2931248,
# whose code and numbers are public in github.com/marcocognetti/FrankaEmikaPandaDynModel
# (commit 24d85ce). Where each block comes from (docs/models.md has the details):
#
#   * Kinematics: Franka's published modified-DH table ("Robot and interface specifications",
#     https://frankaemika.github.io/docs/control_parameters.html, section "Denavit-Hartenberg
#     parameters"), the same numbers as the repository's matlab/utils/Load_Franka_DH.m
#     (d, a, alpha; "Convention = 'modified'"). Row i holds alpha_{i-1}, a_{i-1}, d_i, theta_i, as
#     Craig prints it; the eighth row of that table (the flange: a = 0, d = 0.107 m, alpha = 0) is
#     the fixed `tool` below. These DH frames are the frames panda_link1..panda_link8 of Franka's URDF.
#   * Masses m_i, centres of mass c_i and inertias I_i: the "p-hat" columns (the authors' own
#     method, not the LMI-SDP "delta" column) of Tables VIII (masses, COMs) and IX (inertias) of the
#     supplementary material, pdf/RA-L_2019_PandaDynIdent_SUPPLEMENTARY_MATERIAL.pdf (revised
#     version of October 15th, 2019); the same numbers are the variables m, CoM_l and Il of
#     matlab/ConvertDynPars2VREP/DynPars2VREP.m. COMs are in DH frame i; each I_i is the inertia
#     about the COM ("barycentric", as DynPars2VREP.m reads Il) on the axes of DH frame i. Their
#     6-vectors are ordered [Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (Table IX); ours is
#     [ixx, iyy, izz, ixy, ixz, iyz]; the off-diagonal numbers are the matrix entries (URDF's sign), as
#     DynPars2VREP.m and franka_ros use them: the only reading under which every tensor meets the
#     triangle inequality the retrieval enforces (read with the other sign, links 2 and 3 violate it).
#     c1z is "*" (don't care) in Table VIII: it does not enter the dynamics of a link that turns about
#     z1 only. It is 0 here, as in DynPars2VREP.m (example-robot-data's URDF has -0.04762 m, the
#     LMI-SDP column -0.175 m).
#   * Friction: Table I of the supplementary material (= matlab/dyn_model_panda/get_FrictionTorque.m
#     and cpp/panda_dyn_model_example/include/franka_model.h),
#       tau_f,j = phi1/(1 + exp(-phi2 (qd + phi3))) - phi1/(1 + exp(-phi2 phi3)),
#     an asymmetric smooth Coulomb step that saturates (no viscous growth). jaxarm's friction is
#     b qd + f_c tanh(qd / v_c) with one v_c for all joints, so b and f_c below are the least-squares
#     fit of ours to theirs over each joint's velocity range [-qd_max, qd_max] (2001 points), with
#     b >= 0 (Coulomb only where the unconstrained fit gives b < 0) and v_c = 0.22 rad/s
#     (the value minimising the sum over joints of (RMS of the fit to the odd part / phi1)^2).
#     The offset phi3 (an asymmetry: unequal saturation levels for qd > 0 and qd < 0) is dropped;
#     per-joint residuals are in docs/models.md and tests/test_real_arms.py refits and checks them.
#       joint       1         2        3         4        5        6         7
#       phi1 [N m]  0.54615   0.87224  0.64068   1.2794   0.83904  0.30301   0.56489
#       phi2 [s/rad] 5.1181   9.0657   10.136    5.5903   8.3469   17.133    10.336
#       phi3 [rad/s] 0.039533 0.025882 -0.04607  0.036194 0.026226 -0.021047 0.0035526
#   * Armature: 0. The identified model has no rotor-inertia term (Gaz et al. identify from the
#     joint torque sensors' readings and their M(q) holds link inertia only). It also matches the
#     torque interface: Franka's FCI commands a desired link-side torque (tau_J_d, as the joint torque
#     sensors measure it) that the joint's own torque loop tracks, so a model of commanded torque to
#     link motion has no rotor term (our reading of frankaemika.github.io/docs). The one published
#     armature is MuJoCo Menagerie's
#     franka_emika_panda/panda.xml (github.com/google-deepmind/mujoco_menagerie, commit 1b428b0):
#     armature="0.1" (kg m^2) and damping="1" on every arm joint, a simulation choice for its position
#     actuators, not a measurement. For a Menagerie-like arm: robot.replace(armature=jnp.full(7, 0.1)).
#     The stiffness that made the bare model diverge (0.04 kg m^2 wrists under 12-87 N m) is handled by
#     integrator="implicitfast" and the velocity limits below (docs/simulator.md, "Implicit integrator
#     and velocity limits").
#   * Limits: Franka's "Limits for Panda" table on the same page: q_min, q_max, qd_max and
#     tau_j,max [87, 87, 87, 87, 12, 12, 12] N m (stored here in degrees; the loader converts).
#     q_min/q_max [rad]: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973] /
#     [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]; qd_max [rad/s]: 2.1750 (joints 1-4),
#     2.6100 (joints 5-7).
#   * No hand/gripper: link 7 and the flange as identified. The repository does not say whether a
#     Franka Hand was mounted during identification; example-robot-data's URDF adds one (0.73 kg).
#
# The repository's generated symbolic model (cpp/.../MassMatrix.cpp, GravityVector.cpp and
# matlab/dyn_model_panda/get_*.m) was produced from a slightly different parameter set than the
# revised tables: over 300 configurations it differs from the tables' g(q) by 0.4% (median) / 3.5%
# (max) and from their M(q) by 2.0% / 6.3% (Frobenius norm); see docs/models.md. The tables are used
# here, as franka_ros and example-robot-data do.
#
# Named poses (Franka's "ready" pose, used by franka_ros and MoveIt): q_ready = [0, -45, 0, -135, 0, 90, 45] deg.
name: panda
source: "Gaz, Cognetti, Oliva, Robuffo Giordano & De Luca, IEEE RA-L 2019 (github.com/marcocognetti/FrankaEmikaPandaDynModel: supplementary material Tables I, VIII, IX; matlab/utils/Load_Franka_DH.m; matlab/ConvertDynPars2VREP/DynPars2VREP.m); DH table and limits: Franka, frankaemika.github.io/docs/control_parameters.html"
notes: "modified DH (Craig); flange (d = 0.107 m) is the tool; friction fitted to Gaz's sigmoid model with v_c = 0.22 rad/s (asymmetry phi3 dropped); no hand; ready pose [0, -45, 0, -135, 0, 90, 45] deg"
convention: modified
gravity: [0.0, 0.0, -9.81]
coulomb_velocity: 0.22              # rad/s, see header (friction fit)
tool: {xyz: [0.0, 0.0, 0.107], rpy: [0.0, 0.0, 0.0]}   # flange (panda_link8) in frame 7
links:
  - name: panda_link1
    joint: R
    dh: {alpha: 0.0, a: 0.0, d: 0.333, theta: 0.0}
    mass: 4.970684
    com: [3.875e-03, 2.081e-03, 0.0]      # c1z = "*" in Table VIII: 0 here (does not enter the dynamics)
    inertia: [7.0337e-01, 7.0661e-01, 9.1170e-03, -1.3900e-04, 6.7720e-03, 1.9169e-02]
    viscous: 0.032323
    coulomb: 0.220708
    limits: [-166.00306198325342, 166.00306198325342]     # +-2.8973 rad
    velocity_limit: 124.61832044095404                    # 2.1750 rad/s
    effort_limit: 87.0
  - name: panda_link2
    joint: R
    dh: {alpha: -90.0, a: 0.0, d: 0.0, theta: 0.0}
    mass: 0.646926
    com: [-3.141e-03, -2.872e-02, 3.495e-03]
    inertia: [7.9620e-03, 2.8110e-02, 2.5995e-02, -3.9250e-03, 1.0254e-02, 7.0400e-04]
    viscous: 0.000804
    coulomb: 0.434861
    limits: [-101.00100012566152, 101.00100012566152]     # +-1.7628 rad
    velocity_limit: 124.61832044095404
    effort_limit: 87.0
  - name: panda_link3
    joint: R
    dh: {alpha: 90.0, a: 0.0, d: 0.316, theta: 0.0}
    mass: 3.228604
    com: [2.7518e-02, 3.9252e-02, -6.6502e-02]
    inertia: [3.7242e-02, 3.6155e-02, 1.0830e-02, -4.7610e-03, -1.1396e-02, -1.2805e-02]
    viscous: 0.0                          # unconstrained fit gives b < 0: Coulomb only
    coulomb: 0.321601
    limits: [-166.00306198325342, 166.00306198325342]
    velocity_limit: 124.61832044095404
    effort_limit: 87.0
  - name: panda_link4
    joint: R
    dh: {alpha: 90.0, a: 0.0825, d: 0.0, theta: 0.0}
    mass: 3.587895
    com: [-5.317e-02, 1.04419e-01, 2.7454e-02]
    inertia: [2.5853e-02, 1.9552e-02, 2.8323e-02, 7.7960e-03, -1.3320e-03, 8.6410e-03]
    viscous: 0.061686
    coulomb: 0.540356
    limits: [-176.00117550828628, -3.9992454100131463]    # [-3.0718, -0.0698] rad
    velocity_limit: 124.61832044095404
    effort_limit: 87.0
  - name: panda_link5
    joint: R
    dh: {alpha: -90.0, a: -0.0825, d: 0.384, theta: 0.0}
    mass: 1.225946
    com: [-1.1953e-02, 4.1065e-02, -3.8437e-02]
    inertia: [3.5549e-02, 2.9474e-02, 8.6270e-03, -2.1170e-03, -4.0370e-03, 2.2900e-04]
    viscous: 0.004272
    coulomb: 0.411539
    limits: [-166.00306198325342, 166.00306198325342]
    velocity_limit: 149.54198452914486                    # 2.6100 rad/s
    effort_limit: 12.0
  - name: panda_link6
    joint: R
    dh: {alpha: 90.0, a: 0.0, d: 0.0, theta: 0.0}
    mass: 1.666555
    com: [6.0149e-02, -1.4117e-02, -1.0517e-02]
    inertia: [1.9640e-03, 4.3540e-03, 5.4330e-03, 1.0900e-04, -1.1580e-03, 3.4100e-04]
    viscous: 0.0                          # unconstrained fit gives b < 0: Coulomb only
    coulomb: 0.154295
    limits: [-1.0026761414789407, 215.0024126228414]      # [-0.0175, 3.7525] rad
    velocity_limit: 149.54198452914486
    effort_limit: 12.0
  - name: panda_link7
    joint: R
    dh: {alpha: 90.0, a: 0.088, d: 0.0, theta: 0.0}
    mass: 0.735522
    com: [1.0517e-02, -4.252e-03, 6.1597e-02]
    inertia: [1.2516e-02, 1.0027e-02, 4.8150e-03, -4.2800e-04, -1.1960e-03, -7.4100e-04]
    viscous: 0.0                          # unconstrained fit gives b < 0: Coulomb only
    coulomb: 0.283965
    limits: [-166.00306198325342, 166.00306198325342]
    velocity_limit: 149.54198452914486
    effort_limit: 12.0
