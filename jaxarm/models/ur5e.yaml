# Universal Robots UR5e (6 DOF), standard DH.
#
# Where each number comes from (docs/models.md has the details):
#   * DH table (theta, a, d, alpha), link masses and centres of mass: Universal Robots, "DH Parameters
#     for calculations of kinematics and dynamics", https://www.universal-robots.com/articles/ur/
#     application-installation/dh-parameters-for-calculations-of-kinematics-and-dynamics/ (UR5e table).
#     UR's table is standard DH (A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)) and its centres of
#     mass are given in DH frame i, exactly this schema's convention, so they are copied unchanged.
#     UR publishes no inertia tensors for the UR5e (the page says "the inertia matrix values for UR3e
#     and UR5e are negligible due to their smaller size").
#   * Inertias: ROS-Industrial / Universal Robots' ROS 2 description,
#     github.com/UniversalRobots/Universal_Robots_ROS2_Description (commit 2221ec0 of 14 October 2024),
#     config/ur5e/physical_parameters.yaml, blocks inertia_parameters.tensor (diagonal tensors,
#     "generated using cylinder approximation") and inertia_parameters.rotation (the rpy of each
#     tensor's axes in its URDF link frame), used by urdf/ur_macro.xacro as
#     <inertial><origin rpy="rotation" xyz="cog"/><inertia .../></inertial>.
#     Converted to DH frame i as I_dh = R (R_rpy diag(tensor) R_rpy^T) R^T, where R is the
#     (constant) rotation of the URDF link frame in DH frame i, found from the chain of
#     config/ur5e/default_kinematics.yaml with base_link_inertia as DH frame 0:
#       link 1 shoulder:  R = Rx(-90 deg)     (URDF z = DH y1), URDF origin at DH origin 1
#       link 2 upper arm: R = I, origin at (0.425, 0, 0) in DH frame 2 (the URDF frame is at the shoulder)
#       link 3 forearm:   R = I, origin at (0.3922, 0, 0) in DH frame 3 (at the elbow)
#       link 4 wrist 1:   R = Rx(-90 deg);  link 5 wrist 2: R = Rx(90 deg);  link 6 wrist 3: R = I
#     The same transform maps the ROS file's center_of_mass block back onto UR's published COMs
#     exactly (tests/test_real_arms.py checks both). The result is diagonal in every DH frame.
#     These are cylinder approximations (ROS-I's "manually measured" radii), not identified values.
#   * Limits: UR5e User Manual / technical specifications, as cited in the same repository's
#     config/ur5e/joint_limits.yaml: position +-360 deg on every joint, speed 180 deg/s on every joint,
#     torque 150 N m (joints 1-3) and 28 N m (joints 4-6) ("Max. joint torques" article). The ROS file
#     halves the elbow's range to +-180 deg for planning only; the hardware range +-360 deg is used.
#   * Friction, armature (reflected rotor inertia): not published by UR; 0 here (not invented). MuJoCo
#     Menagerie's universal_robots_ur5e/ur5e.xml (github.com/google-deepmind/mujoco_menagerie, commit
#     1b428b0) sets armature="0.1" (kg m^2) on every joint, with damping 200 (joints 1-3) and 15 (4-6)
#     N m s/rad: simulation choices for its position actuators, not UR's numbers. For a Menagerie-like
#     arm: robot.replace(armature=jnp.full(6, 0.1)).
#   * Base: DH frame 0 is UR's base frame (ROS base_link_inertia), which is ROS base_link rotated by
#     180 deg about z. Tool: DH frame 6 is the tool flange (ROS tool0); tool = identity.
#   * The base link itself (ROS base_mass 4.0 kg, "might be incorrect") does not move and is not modelled.
name: ur5e
source: "Universal Robots, 'DH Parameters for calculations of kinematics and dynamics' (UR5e: DH, masses, COMs); inertias: UniversalRobots/Universal_Robots_ROS2_Description config/ur5e/physical_parameters.yaml (cylinder approximations) converted to DH frames; limits: UR5e user manual via config/ur5e/joint_limits.yaml"
notes: "standard DH; DH frame 0 = UR base frame (ROS base_link_inertia); DH frame 6 = tool flange (tool0); no friction or armature published"
convention: standard
gravity: [0.0, 0.0, -9.81]
links:
  - name: shoulder             # URDF shoulder_link; cylinder axis URDF z = DH y1
    joint: R
    dh: {theta: 0.0, a: 0.0, d: 0.1625, alpha: 90.0}
    mass: 3.761
    com: [0.0, -0.02561, 0.00193]
    inertia: [0.010267499999999999, 0.00666, 0.010267499999999999, 0.0, 0.0, 0.0]
    limits: [-360.0, 360.0]
    velocity_limit: 180.0
    effort_limit: 150.0
  - name: upper_arm            # URDF upper_arm_link; cylinder axis (rpy pitch 90 deg) = DH x2
    joint: R
    dh: {theta: 0.0, a: -0.425, d: 0.0, alpha: 0.0}
    mass: 8.058
    com: [0.2125, 0.0, 0.11336]
    inertia: [0.0151074, 0.13388583541666665, 0.13388583541666665, 0.0, 0.0, 0.0]
    limits: [-360.0, 360.0]
    velocity_limit: 180.0
    effort_limit: 150.0
  - name: forearm              # URDF forearm_link; cylinder axis = DH x3
    joint: R
    dh: {theta: 0.0, a: -0.3922, d: 0.0, alpha: 0.0}
    mass: 2.846
    com: [0.15, 0.0, 0.0265]
    inertia: [0.004095, 0.03120936758333333, 0.03120936758333333, 0.0, 0.0, 0.0]
    limits: [-360.0, 360.0]
    velocity_limit: 180.0
    effort_limit: 150.0
  - name: wrist_1              # URDF wrist_1_link; cylinder axis URDF z = DH y4
    joint: R
    dh: {theta: 0.0, a: 0.0, d: 0.1333, alpha: 90.0}
    mass: 1.37
    com: [0.0, -0.0018, 0.01634]
    inertia: [0.0025599, 0.0021942, 0.0025599, 0.0, 0.0, 0.0]
    limits: [-360.0, 360.0]
    velocity_limit: 180.0
    effort_limit: 28.0
  - name: wrist_2              # URDF wrist_2_link; cylinder axis URDF z = DH y5
    joint: R
    dh: {theta: 0.0, a: 0.0, d: 0.0997, alpha: -90.0}
    mass: 1.3
    com: [0.0, 0.0018, 0.01634]
    inertia: [0.0025599, 0.0021942, 0.0025599, 0.0, 0.0, 0.0]
    limits: [-360.0, 360.0]
    velocity_limit: 180.0
    effort_limit: 28.0
  - name: wrist_3              # URDF wrist_3_link; cylinder axis URDF z = DH z6
    joint: R
    dh: {theta: 0.0, a: 0.0, d: 0.0996, alpha: 0.0}
    mass: 0.365
    com: [0.0, 0.0, -0.001159]
    inertia: [9.890414008333333e-05, 9.890414008333333e-05, 0.0001321171875, 0.0, 0.0, 0.0]
    limits: [-360.0, 360.0]
    velocity_limit: 180.0
    effort_limit: 28.0
