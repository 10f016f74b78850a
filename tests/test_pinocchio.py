"""jaxarm against Pinocchio on rigid arms: PUMA 560, the Stanford-type arm, the rigid RRPR.

Pinocchio (``pin``) is the independent reference: its model is assembled in ``pin_reference.py``
from the robot's DH constants and inertial parameters only, and its recursive algorithms (CRBA,
RNEA, ABA, Coriolis by spatial algebra) share no code with jaxarm's Lagrangian-by-AD.

Also here: the bundled models load without warnings, their inertias are physically consistent,
their D(q) is positive definite inside the limits, the PUMA numbers are RTB's (with the documented
conversions), and the Stanford tip follows Spong's closed-form forward kinematics.
"""

from __future__ import annotations

import itertools
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest

import jaxarm
from pin_reference import dh_frame_ids, pinocchio_model
from tiers import tiered

# Absolute + relative: |jaxarm - pin| <= _ATOL + _RTOL |pin|. Torques here are O(1-100) N m, so
# this is ~1e-9 relative on the large entries; float64 round-off is ~1e-14.
_RTOL = 1e-9
_ATOL = 1e-9
_SAMPLES = 20
_MODIFIED = "stanford_as_modified_dh"
_MODELS = tiered(["puma560", "stanford", "rrpr", _MODIFIED], ("puma560", "rrpr"))  # the Stanford arm: -m extended


def _load(name: str) -> jaxarm.Robot:
    if name == _MODIFIED:
        # The Stanford table read as Craig's modified DH (row i = alpha_{i-1}, a_{i-1}, d_i, theta_i):
        # a different but valid RRPRRR arm that exercises both builders' modified convention.
        spec = jaxarm.robot_to_dict(jaxarm.load_robot("stanford"))
        spec.update(convention="modified", name=_MODIFIED)
        return jaxarm.robot_from_dict(spec)
    return jaxarm.load_robot(name)


def _jaxarm_outputs(robot, q, qd, qdd):
    frictionless = robot.replace(viscous=jnp.zeros_like(robot.viscous),
                                 coulomb=jnp.zeros_like(robot.coulomb))
    tau = jaxarm.inverse_dynamics(frictionless, q, qd, qdd)
    return {
        "D": jaxarm.mass_matrix(robot, q),
        "C": jaxarm.coriolis_matrix(robot, q, qd),
        "g": jaxarm.gravity_vector(robot, q),
        "tau": tau,
        "qdd_of_tau": jaxarm.forward_dynamics(frictionless, q, qd, tau),
        "frames": jaxarm.forward_kinematics(robot, q),
        "jacobian": jaxarm.geometric_jacobian(robot.replace(tool=jnp.eye(4, dtype=robot.tool.dtype)), q),
    }


# One compilation for all models of the same structure; vmapped over the samples.
_batched_outputs = jax.jit(jax.vmap(_jaxarm_outputs, in_axes=(None, 0, 0, 0)))


def _samples(robot, count: int, seed: int):
    """(q, qd, qdd), each (count, n): q inside the limits, qd inside the velocity limits (<= 2)."""
    rng = np.random.default_rng(seed)
    q = jaxarm.sample_configurations(robot, count, seed=seed)
    speed = np.minimum(np.asarray(robot.velocity_limit), 2.0)
    qd = rng.uniform(-1.0, 1.0, size=q.shape) * speed[None, :]
    qdd = rng.uniform(-2.0, 2.0, size=q.shape)
    return q, qd, qdd


_CACHE: dict = {}


def _case(name: str):
    """(robot, pin model, samples, jaxarm outputs as numpy), computed once per model."""
    if name not in _CACHE:
        robot = _load(name)
        q, qd, qdd = _samples(robot, _SAMPLES, seed=2)
        out = _batched_outputs(robot, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
        out = {key: np.asarray(value) for key, value in out.items()}
        _CACHE[name] = (robot, pinocchio_model(robot), (q, qd, qdd), out)
    return _CACHE[name]


def _assert_close(actual, expected, what: str):
    np.testing.assert_allclose(actual, expected, rtol=_RTOL, atol=_ATOL, err_msg=what)


def _crba(model, data, q):
    upper = pin.crba(model, data, q)  # Pinocchio fills the upper triangle only
    return np.triu(upper) + np.triu(upper, 1).T


# ---------------------------------------------------------------------------------------------
# The bundled models themselves


@pytest.mark.parametrize("name", ["puma560", "stanford", "rrpr"])
def test_bundled_model_loads_without_warnings(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot = jaxarm.load_robot(name)
    assert robot.name == name and robot.is_rigid and robot.singular_joints == ()


@pytest.mark.parametrize("name", ["puma560", "stanford"])
def test_inertias_are_physically_consistent(name):
    robot = jaxarm.load_robot(name)
    for i, inertia in enumerate(np.asarray(robot.inertia)):
        assert np.allclose(inertia, inertia.T, atol=0.0), f"{name} link {i + 1} inertia not symmetric"
        moments = np.sort(np.linalg.eigvalsh(inertia))
        assert moments[0] >= 0.0, f"{name} link {i + 1}: negative principal moment {moments}"
        assert moments[0] + moments[1] >= moments[2] * (1 - 1e-12), (
            f"{name} link {i + 1}: principal moments {moments} violate I1 + I2 >= I3")
    assert np.all(np.asarray(robot.mass) >= 0.0)


@pytest.mark.parametrize("name", ["puma560", "stanford", "rrpr"])
def test_mass_matrix_positive_definite_within_limits(name):
    """Pinocchio's D(q) at random points and at every corner of the joint-limit box."""
    robot = jaxarm.load_robot(name)
    model = pinocchio_model(robot)
    data = model.createData()
    lower, upper = np.asarray(robot.q_lower), np.asarray(robot.q_upper)
    corners = np.array(list(itertools.product(*zip(lower, upper))))
    configurations = np.concatenate([jaxarm.sample_configurations(robot, 500, seed=5), corners])
    smallest = min(np.linalg.eigvalsh(_crba(model, data, q))[0] for q in configurations)
    assert smallest > 1e-4, f"{name}: smallest eigenvalue of D inside the limits is {smallest}"


# ---------------------------------------------------------------------------------------------
# jaxarm == Pinocchio


@pytest.mark.parametrize("name", _MODELS)
def test_mass_matrix_matches_crba(name):
    robot, model, (q, _, _), out = _case(name)
    data = model.createData()
    for k in range(_SAMPLES):
        _assert_close(out["D"][k], _crba(model, data, q[k]), f"{name} D(q) sample {k}")


@pytest.mark.parametrize("name", _MODELS)
def test_coriolis_matrix_matches_pinocchio(name):
    """Pinocchio's C is the Christoffel one (not merely another factorisation with D_dot - 2C skew)."""
    robot, model, (q, qd, _), out = _case(name)
    data = model.createData()
    for k in range(_SAMPLES):
        expected = pin.computeCoriolisMatrix(model, data, q[k], qd[k])
        _assert_close(out["C"][k] @ qd[k], expected @ qd[k], f"{name} C(q, qd) qd sample {k}")
        _assert_close(out["C"][k], expected, f"{name} C(q, qd) sample {k}")


@pytest.mark.parametrize("name", _MODELS)
def test_gravity_vector_matches_pinocchio(name):
    robot, model, (q, _, _), out = _case(name)
    data = model.createData()
    for k in range(_SAMPLES):
        _assert_close(out["g"][k], pin.computeGeneralizedGravity(model, data, q[k]), f"{name} g(q) sample {k}")


@pytest.mark.parametrize("name", _MODELS)
def test_inverse_dynamics_matches_rnea(name):
    robot, model, (q, qd, qdd), out = _case(name)
    data = model.createData()
    for k in range(_SAMPLES):
        _assert_close(out["tau"][k], pin.rnea(model, data, q[k], qd[k], qdd[k]), f"{name} tau sample {k}")


@pytest.mark.parametrize("name", _MODELS)
def test_forward_dynamics_matches_aba(name):
    robot, model, (q, qd, qdd), out = _case(name)
    data = model.createData()
    for k in range(_SAMPLES):
        tau = pin.rnea(model, data, q[k], qd[k], qdd[k])
        expected = pin.aba(model, data, q[k], qd[k], tau)
        _assert_close(out["qdd_of_tau"][k], expected, f"{name} forward dynamics sample {k}")


@pytest.mark.parametrize("name", _MODELS)
def test_forward_kinematics_matches_pinocchio(name):
    robot, model, (q, _, _), out = _case(name)
    data = model.createData()
    ids = dh_frame_ids(model, robot.dof)
    for k in range(_SAMPLES):
        pin.forwardKinematics(model, data, q[k])
        pin.updateFramePlacements(model, data)
        _assert_close(out["frames"][k, 0], np.eye(4), f"{name} H_0^0 sample {k}")
        for i, frame_id in enumerate(ids):
            _assert_close(out["frames"][k, i + 1], data.oMf[frame_id].homogeneous,
                          f"{name} H_{i + 1}^0 sample {k}")


@pytest.mark.parametrize("name", _MODELS)
def test_geometric_jacobian_matches_pinocchio(name):
    """jaxarm's tip Jacobian (tool = identity) is Pinocchio's LOCAL_WORLD_ALIGNED Jacobian of DH frame n.

    In standard DH, frame n is offset from Pinocchio's joint-n frame by S_n, so the frame Jacobian
    (``getFrameJacobian``) is used, not ``getJointJacobian``; in modified DH the two coincide.
    """
    robot, model, (q, _, _), out = _case(name)
    data = model.createData()
    tip = dh_frame_ids(model, robot.dof)[-1]
    for k in range(_SAMPLES):
        pin.computeJointJacobians(model, data, q[k])
        pin.updateFramePlacements(model, data)
        expected = pin.getFrameJacobian(model, data, tip, pin.LOCAL_WORLD_ALIGNED)
        _assert_close(out["jacobian"][k], expected, f"{name} J(q) sample {k}")
        if robot.convention == "modified":
            joint = pin.getJointJacobian(model, data, robot.dof, pin.LOCAL_WORLD_ALIGNED)
            _assert_close(out["jacobian"][k], joint, f"{name} joint Jacobian sample {k}")


@pytest.mark.filterwarnings("ignore::jaxarm.model_io.PhysicalConsistencyWarning")
def test_pin_reference_refuses_a_telescoping_link():
    with pytest.warns(jaxarm.SingularMassMatrixWarning):
        seed_arm = jaxarm.load_robot("rrpr_seed")
    with pytest.raises(ValueError, match="telescoping"):
        pinocchio_model(seed_arm)


# ---------------------------------------------------------------------------------------------
# Provenance of the numbers

# Transcribed from roboticstoolbox-python, roboticstoolbox/models/DH/Puma560.py (same values in the
# MATLAB toolbox's mdl_puma560.m, except d1 = 0 there). RTB's inertia order is [Ixx Iyy Izz Ixy Iyz Ixz].
_RTB_PUMA = {
    "d": [0.672, 0.0, 0.15005, 0.4318, 0.0, 0.0],
    "a": [0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0],
    "alpha_deg": [90.0, 0.0, -90.0, 90.0, -90.0, 0.0],
    "m": [0.0, 17.4, 4.8, 0.82, 0.34, 0.09],
    "r": [[0, 0, 0], [-0.3638, 0.006, 0.2275], [-0.0203, -0.0141, 0.070], [0, 0.019, 0], [0, 0, 0], [0, 0, 0.032]],
    "I": [[0, 0.35, 0], [0.13, 0.524, 0.539], [0.066, 0.086, 0.0125], [1.8e-3, 1.3e-3, 1.8e-3],
          [0.3e-3, 0.4e-3, 0.3e-3], [0.15e-3, 0.15e-3, 0.04e-3]],
    "Jm": [200e-6, 200e-6, 200e-6, 33e-6, 33e-6, 33e-6],
    "G": [-62.6111, 107.815, -53.7063, 76.0364, 71.923, 76.686],
    "B": [1.48e-3, 0.817e-3, 1.38e-3, 71.2e-6, 82.6e-6, 36.7e-6],
    "Tc": [[0.395, -0.435], [0.126, -0.071], [0.132, -0.105], [11.2e-3, -16.9e-3], [9.26e-3, -14.5e-3],
           [3.96e-3, -10.5e-3]],
    "qlim_deg": [[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]],
}
# The two entries the YAML changes for physical consistency (see its header), as principal moments.
_PUMA_ADJUSTED_INERTIA = {0: [0.175, 0.35, 0.175], 2: [0.0685, 0.0835, 0.015]}


def test_puma560_numbers_are_rtbs_with_documented_conversions():
    robot = jaxarm.load_robot("puma560")
    rtb = {key: np.array(value, dtype=float) for key, value in _RTB_PUMA.items()}
    gear = rtb["G"]
    exact = dict(rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(robot.dh_d, rtb["d"], **exact)
    np.testing.assert_allclose(robot.dh_a, rtb["a"], **exact)
    np.testing.assert_allclose(robot.dh_alpha, np.deg2rad(rtb["alpha_deg"]), **exact)
    np.testing.assert_allclose(robot.dh_theta, np.zeros(6), **exact)
    np.testing.assert_allclose(robot.mass, rtb["m"], **exact)
    np.testing.assert_allclose(robot.com, rtb["r"], **exact)
    np.testing.assert_allclose(robot.armature, rtb["Jm"] * gear**2, **exact)
    np.testing.assert_allclose(robot.viscous, rtb["B"] * gear**2, **exact)
    np.testing.assert_allclose(robot.coulomb, np.abs(gear) * np.abs(rtb["Tc"]).mean(axis=1), **exact)
    np.testing.assert_allclose(robot.q_lower, np.deg2rad(rtb["qlim_deg"][:, 0]), **exact)
    np.testing.assert_allclose(robot.q_upper, np.deg2rad(rtb["qlim_deg"][:, 1]), **exact)
    inertia = np.asarray(robot.inertia)
    for i in range(6):
        moments = _PUMA_ADJUSTED_INERTIA.get(i, rtb["I"][i])
        np.testing.assert_allclose(inertia[i], np.diag(moments), **exact, err_msg=f"link {i + 1}")


def test_puma560_link1_inertia_change_leaves_dynamics_unchanged():
    """RTB's link 1 I = diag(0, 0.35, 0) and ours diag(0.175, 0.35, 0.175) give the same D, C, g, tau."""
    ours = jaxarm.load_robot("puma560")
    inertia = np.asarray(ours.inertia).copy()
    inertia[0] = np.diag([0.0, 0.35, 0.0])
    rtb_model = pinocchio_model(ours.replace(inertia=jnp.asarray(inertia)))
    our_model = pinocchio_model(ours)
    rtb_data, our_data = rtb_model.createData(), our_model.createData()
    q, qd, qdd = _samples(ours, _SAMPLES, seed=7)
    for k in range(_SAMPLES):
        _assert_close(_crba(our_model, our_data, q[k]), _crba(rtb_model, rtb_data, q[k]), f"D sample {k}")
        _assert_close(pin.rnea(our_model, our_data, q[k], qd[k], qdd[k]),
                      pin.rnea(rtb_model, rtb_data, q[k], qd[k], qdd[k]), f"tau sample {k}")


def _spong_stanford_tip(q, d1, d2, d6):
    """Tip position o_6^0 of the Stanford manipulator (Spong, Hutchinson & Vidyasagar 2006, ch. 3,
    Stanford example), shifted up by d1 because our frame 0 is on the floor."""
    c1, s1, c2, s2 = np.cos(q[0]), np.sin(q[0]), np.cos(q[1]), np.sin(q[1])
    d3, c4, s4, c5, s5 = q[2], np.cos(q[3]), np.sin(q[3]), np.cos(q[4]), np.sin(q[4])
    return np.array([
        c1 * s2 * d3 - s1 * d2 + d6 * (c1 * c2 * c4 * s5 + c1 * c5 * s2 - s1 * s4 * s5),
        s1 * s2 * d3 + c1 * d2 + d6 * (c1 * s4 * s5 + c2 * c4 * s1 * s5 + c5 * s1 * s2),
        d1 + c2 * d3 + d6 * (c2 * c5 - c4 * s2 * s5),
    ])


def test_stanford_tip_follows_spong_closed_form():
    robot, _, (q, _, _), out = _case("stanford")
    d1, d2, d6 = float(robot.dh_d[0]), float(robot.dh_d[1]), float(robot.dh_d[5])
    for k in range(_SAMPLES):
        _assert_close(out["frames"][k, -1, :3, 3], _spong_stanford_tip(q[k], d1, d2, d6), f"o_6 sample {k}")
