# Joint friction of the Franka Emika Panda as identified by Gaz, Cognetti, Oliva, Robuffo Giordano &
# De Luca, "Dynamic identification of the Franka Emika Panda robot with retrieval of feasible parameters
# using penalty-based optimization", IEEE RA-L 4(4), 2019, doi:10.1109/LRA.2019.2931248: supplementary
# material Table I, the same numbers as FI_1j, FI_2j, FI_3j in cpp/panda_dyn_model_example/include/franka_model.h
# and fp in matlab/dyn_model_panda/get_FrictionTorque.m of github.com/marcocognetti/FrankaEmikaPandaDynModel
# (commit 24d85ce). Per joint j (1..7, from the base out):
#
#   tau_f,j(qd_j) = phi1_j / (1 + exp(-phi2_j (qd_j + phi3_j))) - phi1_j / (1 + exp(-phi2_j phi3_j))
#
# a smooth step of height phi1 [N m] and steepness phi2 [s/rad], centred at qd = -phi3 [rad/s], shifted
# so that tau_f(0) = 0. It saturates: +phi1 (1 - sigma(phi2 phi3)) for qd -> +inf and -phi1 sigma(phi2 phi3)
# for qd -> -inf, unequal where phi3 != 0; no viscous growth. Added to M qdd + C qd + g (it is a
# torque the motor supplies, same sign as qd). Pair it with panda_gaz2019.yaml (their rigid-body model,
# no friction of its own) or with the bundled `panda` rigid body (whose YAML friction is a tanh refit of this).
model: gaz_sigmoid
phi1: [0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489]          # N m
phi2: [5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336]                 # s/rad
phi3: [0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526]  # rad/s
source: "Gaz et al., IEEE RA-L 2019, supplementary Table I; = franka_model.h FI_1j, FI_2j, FI_3j and get_FrictionTorque.m of github.com/marcocognetti/FrankaEmikaPandaDynModel (commit 24d85ce)"
