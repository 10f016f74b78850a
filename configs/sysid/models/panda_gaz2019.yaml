# Franka Emika Panda (7 DOF) as Gaz et al.'s *published code* computes it: the rigid-body model of
#   C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic identification of the
#   Franka Emika Panda robot with retrieval of feasible parameters using penalty-based optimization",
#   IEEE Robotics and Automation Letters 4(4), 2019, pp. 4147-4154, doi:10.1109/LRA.2019.2931248,
# as generated in github.com/marcocognetti/FrankaEmikaPandaDynModel (commit 24d85ce),
# cpp/panda_dyn_model_example/src/{GravityVector,MassMatrix}.cpp (= matlab/dyn_model_panda/get_*.m).
# Their friction (the sigmoid of supplementary Table I) is in panda_gaz2019_friction.yaml, next to this
# file; this model has none (viscous = coulomb = 0), so jaxarm.inverse_dynamics gives M qdd + C qd + g.
#
# Why a second Panda: the bundled `panda` holds the retrieved feasible parameters p-hat of the
# supplementary Tables VIII/IX. The generated code was not built from those. Its g(q) equals
# g0 = 9.80665 m/s^2 times the reverse-engineered dynamic coefficients pi_R-E (Table III, second
# column) to the four digits printed there (all 12 gravity coefficients), not pi(p-hat). Over 300
# configurations it differs from the bundled `panda` by up to 0.20 N m in g and 0.049 kg m^2 in M
# (docs/panda-published-models.md). pi_R-E is a least-squares estimate of base parameters; the
# authors note it is not physically consistent.
#
# How these numbers were obtained (facts measured from their code, not their code): g, M and
# C qd of the compiled generated code at 60 configurations, and the 70 standard parameters
# [m, m c, I_O] of jaxarm's regressor (jaxarm.sysid.regressor, DH table below, g0 = 9.80665) fitted
# to them. [g; M] determine 43 base combinations. The remaining 27 null-space directions were fixed by
# a semidefinite program: the point closest (relative to each parameter of `panda`) to the bundled
# parameters with inertia about the COM positive semi-definite (smallest eigenvalue >= 1e-4 kg m^2),
# the LMI [[I_O, S(m c)^T], [S(m c), m 1]] >= 0. The result matches their code to 6e-4 (N m | kg m^2) at
# every sampled entry. Their g and M are not exactly one rigid-body model: the best common fit leaves 5.4e-4.
# Their C qd is not the Christoffel term of their M: 0.011 N m apart at most. Rounding to 7 digits
# adds < 1e-6.
#
# Not physically consistent, by necessity: no parameter set with PSD pseudo-inertias reproduces
# their g and M within 3e-3 (the SDP's best smallest pseudo-inertia eigenvalue is -0.007 kg m^2 at
# 6e-4, -0.005 at 3e-3); the closest consistent one is 0.0094 away with masses of 8 and 16 kg. Here links 2-7 violate
# the triangle inequality (loading warns: PhysicalConsistencyWarning). The individual numbers are
# one realization of the base parameters, not measurements of the links: only the base combinations (what
# the torques depend on) are meaningful.
#
# Kinematics, limits, tool: as the bundled `panda` (Franka's modified-DH table, the same numbers as
# the repository's matlab/utils/Load_Franka_DH.m; Franka's "Limits for Panda"). Armature 0.
name: panda_gaz2019
source: "Gaz, Cognetti, Oliva, Robuffo Giordano & De Luca, IEEE RA-L 2019: the generated model of github.com/marcocognetti/FrankaEmikaPandaDynModel (commit 24d85ce) cpp/panda_dyn_model_example/src/GravityVector.cpp, MassMatrix.cpp = supplementary Table III pi_R-E with g0 = 9.80665; one standard-parameter realization fitted by jaxarm (header); DH table and limits: Franka, frankaemika.github.io/docs/control_parameters.html"
notes: "modified DH (Craig); flange (d = 0.107 m) is the tool; no friction here (panda_gaz2019_friction.yaml: Gaz's sigmoid); not physically consistent (triangle inequality violated on links 2-7), as their pi_R-E is not"
convention: modified
gravity: [0.0, 0.0, -9.80665]
tool: {xyz: [0.0, 0.0, 0.107], rpy: [0.0, 0.0, 0.0]}   # flange (panda_link8) in frame 7
links:
  - name: panda_link1
    joint: R
    dh: {alpha: 0.0, a: 0.0, d: 0.333, theta: 0.0}
    mass: 4.970684
    com: [0.003875, 0.002081, 0.0]
    inertia: [0.70337, 0.70661, 0.006100586, -0.000139, 0.006772, 0.019169]
    limits: [-166.00306198325342, 166.00306198325342]     # +-2.8973 rad
    velocity_limit: 124.61832044095404                    # 2.1750 rad/s
    effort_limit: 87.0
  - name: panda_link2
    joint: R
    dh: {alpha: -90.0, a: 0.0, d: 0.0, theta: 0.0}
    mass: 0.6894322
    com: [-0.007733373, -0.02569524, 0.003285122]
    inertia: [0.0157952, 0.02289112, 0.05351029, -0.005194582, 0.0284031, -0.002892708]
    limits: [-101.00100012566152, 101.00100012566152]     # +-1.7628 rad
    velocity_limit: 124.61832044095404
    effort_limit: 87.0
  - name: panda_link3
    joint: R
    dh: {alpha: 90.0, a: 0.0, d: 0.316, theta: 0.0}
    mass: 3.576584
    com: [0.028736, 0.02176933, -0.07953733]
    inertia: [0.03952246, 0.03022668, 0.01361261, -0.002426656, -0.01858141, -0.01079366]
    limits: [-166.00306198325342, 166.00306198325342]
    velocity_limit: 124.61832044095404
    effort_limit: 87.0
  - name: panda_link4
    joint: R
    dh: {alpha: 90.0, a: 0.0825, d: 0.0, theta: 0.0}
    mass: 3.385011
    com: [-0.0542183, 0.1105451, 0.01609588]
    inertia: [0.02595114, 0.0140975, 0.04532179, 0.01895585, 0.001787925, 0.003409252]
    limits: [-176.00117550828628, -3.9992454100131463]    # [-3.0718, -0.0698] rad
    velocity_limit: 124.61832044095404
    effort_limit: 87.0
  - name: panda_link5
    joint: R
    dh: {alpha: -90.0, a: -0.0825, d: 0.384, theta: 0.0}
    mass: 1.329524
    com: [-0.007538899, 0.04205343, -0.05780582]
    inertia: [0.03891651, 0.02334038, 0.001515075, -0.003952111, -0.005500824, 0.004369514]
    limits: [-166.00306198325342, 166.00306198325342]
    velocity_limit: 149.54198452914486                    # 2.6100 rad/s
    effort_limit: 12.0
  - name: panda_link6
    joint: R
    dh: {alpha: 90.0, a: 0.0, d: 0.0, theta: 0.0}
    mass: 1.458625
    com: [0.0585214, -0.01875066, -0.01448576]
    inertia: [0.00065332, 0.00157233, 0.00630876, 0.0002601471, -0.001407459, 0.001221619]
    limits: [-1.0026761414789407, 215.0024126228414]      # [-0.0175, 3.7525] rad
    velocity_limit: 149.54198452914486
    effort_limit: 12.0
  - name: panda_link7
    joint: R
    dh: {alpha: 90.0, a: 0.088, d: 0.0, theta: 0.0}
    mass: 0.9126727
    com: [0.006858583, -0.0005387376, 0.04424879]
    inertia: [0.003003497, 0.004795336, 0.001823751, 0.001054686, 0.001949195, -0.0006297297]
    limits: [-166.00306198325342, 166.00306198325342]
    velocity_limit: 149.54198452914486
    effort_limit: 12.0
