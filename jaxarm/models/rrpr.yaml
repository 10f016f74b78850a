# The seed's RRPR arm (same DH table as rrpr_seed) made physically consistent for simulation and learning.
# Differences from rrpr_seed, and why (docs/models.md):
#  * every link is a rigid body whose inertia (solid-cylinder formulas, e.g. Spong 2006 Table 7.1 /
#    any statics text) is about its own COM on the axes it really has: the hub and shoulder cylinders are
#    coaxial with the joint they turn on (z0 = y1, z1 = -y2), the sliding rod's axis is z2 = y3, the
#    wrist's axis is z4; the seed put every moment on z_i, so link 1's own moment never enters D and
#    joint 4 moves no inertia at all (D singular for every q);
#  * link 3 is a rigid rod of fixed length 0.7 m that slides through the shoulder (COM 0.35 m behind o3;
#    its rear end stays behind the shoulder axis over the whole 0.25-0.65 m stroke),
#    not a rod that stretches with q3, so MuJoCo/Pinocchio can express it;
#  * the wrist carries mass off its axis (COM 0.05 m along z4) and a 0.1 m tool, so joint 4 moves the tip;
#  * D(q) is positive definite inside the limits (checked at sampled configurations and every corner of
#    the limit box in tests/test_pinocchio.py; the hub's moment about z0 keeps D11 > 0 even when the rod
#    is aligned with z0);
#  * stroke limits on the prismatic joint, position/velocity/effort limits, armature and friction;
#  * gravity along -z0 (a floor-mounted arm; the seed's -x0 is a wall mount). Numbers chosen here.
name: rrpr
source: "DH table: the seed derivation rrpr-arm-derivation.md (audited in docs/seed.md); inertial parameters: solid cylinders, values chosen for jaxarm (docs/models.md)"
convention: standard
gravity: [0.0, 0.0, -9.81]
coulomb_velocity: 0.01
tool: {xyz: [0.0, 0.0, 0.1], rpy: [0.0, 0.0, 0.0]}
links:
  - name: hub            # cylinder m=2.0 kg, r=0.06 m, h=0.12 m, axis y1 (= z0)
    joint: R
    dh: {a: 0.0, alpha: 90.0, d: 0.0, theta: 0.0}
    mass: 2.0
    com: [0.0, 0.0, 0.0]
    inertia: [0.0042, 0.0036, 0.0042, 0.0, 0.0, 0.0]
    armature: 0.01
    viscous: 0.1
    coulomb: 0.05
    limits: [-170.0, 170.0]
    velocity_limit: 180.0
    effort_limit: 30.0
  - name: shoulder       # cylinder m=1.5 kg, r=0.05 m, h=0.10 m, axis y2 (= -z1)
    joint: R
    dh: {a: 0.0, alpha: -90.0, d: 0.0, theta: 0.0}
    mass: 1.5
    com: [0.0, 0.0, 0.0]
    inertia: [0.0021875, 0.001875, 0.0021875, 0.0, 0.0, 0.0]
    armature: 0.01
    viscous: 0.1
    coulomb: 0.05
    limits: [-120.0, 120.0]
    velocity_limit: 180.0
    effort_limit: 30.0
  - name: rod            # rod m=1.0 kg, r=0.02 m, L=0.7 m, axis y3 (= z2), COM 0.35 m behind o3
    joint: P
    dh: {a: 0.0, alpha: 90.0, d: 0.0, theta: 0.0}
    mass: 1.0
    com: [0.0, -0.35, 0.0]
    inertia: [0.04093333333333333, 0.0002, 0.04093333333333333, 0.0, 0.0, 0.0]
    armature: 0.02
    viscous: 1.0
    coulomb: 0.2
    limits: [0.25, 0.65]           # stroke [m]
    velocity_limit: 1.0            # m/s
    effort_limit: 60.0             # N
  - name: wrist          # cylinder m=0.5 kg, r=0.03 m, h=0.10 m, axis z4, COM 0.05 m along z4
    joint: R
    dh: {a: 0.0, alpha: -90.0, d: 0.0, theta: 0.0}
    mass: 0.5
    com: [0.0, 0.0, 0.05]
    inertia: [0.0005291666666666667, 0.0005291666666666667, 0.000225, 0.0, 0.0, 0.0]
    armature: 0.002
    viscous: 0.02
    coulomb: 0.01
    limits: [-170.0, 170.0]
    velocity_limit: 360.0
    effort_limit: 5.0
