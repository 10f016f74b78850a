# The 4-DOF RRPR arm exactly as the seed derivation (rrpr-arm-derivation.md, audited in docs/seed.md) models it
# (DH table of the ECE893 lecture notes; link models of its Step 3; potential P = m g x of its Step 5).
# Purpose: reproduce the seed's derivation. Not for simulation -- joint 4 moves no inertia, so D(q)
# is singular for every q (see docs/seed.md); the model loads with a warning and forward dynamics refuse it.
#
# The seed gives symbols only (m_i, r_i). The numbers below are illustrative, chosen here:
#   m = [2.0, 1.5, 1.0, 0.5] kg, r = [0.05, 0.05, 0.04, 0.03] m.
# Links 1, 2, 4 are "point masses" at the frame origins carrying I_iz = m_i r_i^2 about z_i of frame i,
# as the seed assigns them (the seed's axis; the joint axes are z_{i-1}).
# Link 3 is a uniform cylinder of radius r3 whose length is the joint variable d3 = q3 (telescoping):
#   COM at the midpoint of o2-o3, i.e. -q3/2 along y3 (= z2) in frame 3;
#   I3x = I3y = m3 (3 r3^2 + q3^2) / 12, I3z = m3 r3^2 / 2, on frame-3 axes exactly as the seed writes them.
name: rrpr_seed
source: "the seed derivation rrpr-arm-derivation.md (DH table from ECE893 lecture notes; Spong's Robotica); masses/radii illustrative"
convention: standard
gravity: [-9.81, 0.0, 0.0]     # P = m g x  =>  gravity along -x0
links:
  - name: link1
    joint: R
    dh: {a: 0.0, alpha: 90.0, d: 0.0, theta: 0.0}
    mass: 2.0
    com: [0.0, 0.0, 0.0]
    inertia: [0.0, 0.0, 0.005, 0.0, 0.0, 0.0]          # I1z = m1 r1^2
  - name: link2
    joint: R
    dh: {a: 0.0, alpha: -90.0, d: 0.0, theta: 0.0}
    mass: 1.5
    com: [0.0, 0.0, 0.0]
    inertia: [0.0, 0.0, 0.00375, 0.0, 0.0, 0.0]        # I2z = m2 r2^2
  - name: link3
    joint: P
    dh: {a: 0.0, alpha: 90.0, d: 0.0, theta: 0.0}
    mass: 1.0
    com: [0.0, 0.0, 0.0]
    inertia: [0.0004, 0.0004, 0.0008, 0.0, 0.0, 0.0]   # m3 r3^2/4, m3 r3^2/4, m3 r3^2/2
    telescoping:
      com_per_q: [0.0, -0.5, 0.0]                        # COM = -(q3/2) y3: midpoint of the sliding link
      inertia_per_q2: [0.08333333333333333, 0.08333333333333333, 0.0, 0.0, 0.0, 0.0]  # m3 q3^2 / 12
  - name: link4
    joint: R
    dh: {a: 0.0, alpha: -90.0, d: 0.0, theta: 0.0}
    mass: 0.5
    com: [0.0, 0.0, 0.0]
    inertia: [0.0, 0.0, 0.00045, 0.0, 0.0, 0.0]        # I4z = m4 r4^2
