"""Regressor: linear in the parameters (Y @ theta == inverse dynamics), equal to Pinocchio's
computeJointTorqueRegressor up to the frame/ordering map, and the base-parameter counts."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest

import jaxarm
from jaxarm.sysid import (
    base_parameters,
    inertial_indices,
    is_physically_consistent,
    log_cholesky_to_theta,
    random_samples,
    robot_to_theta,
    stacked_regressor,
    theta_to_log_cholesky,
    theta_to_robot,
)
from pin_reference import pinocchio_model

TOL = 1e-10  # relative, float64


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return jaxarm.load_robot(name)


@pytest.fixture(scope="module")
def regressors():
    """Stacked regressors at 24 random samples per model, computed once per module."""
    out = {}
    for name in ("planar2", "rrpr", "rrpr_seed", "puma560"):
        robot = _load(name)
        samples = random_samples(robot, 24, seed=3)
        out[name] = (robot, samples, np.asarray(stacked_regressor(robot, *samples)))
    return out


# Jitted: op-by-op dispatch of the nested-AD inverse dynamics took 6-17 s per robot.
_batched_inverse_dynamics = jax.jit(jax.vmap(jaxarm.inverse_dynamics, in_axes=(None, 0, 0, 0)))


def _torques(robot, samples):
    qs, qds, qdds = (jnp.asarray(x) for x in samples)
    return np.asarray(_batched_inverse_dynamics(robot, qs, qds, qdds)).reshape(-1)


@pytest.mark.parametrize("name", ["planar2", "rrpr", pytest.param("rrpr_seed", marks=pytest.mark.extended), "puma560"])
def test_regressor_times_parameters_is_inverse_dynamics(regressors, name):
    robot, samples, W = regressors[name]
    tau = _torques(robot, samples)
    np.testing.assert_allclose(W @ np.asarray(robot_to_theta(robot)), tau, rtol=0, atol=TOL * np.abs(tau).max(),
                               err_msg=f"{name}: Y theta != inverse_dynamics")


@pytest.mark.parametrize("name", ["planar2", "rrpr_seed", pytest.param("puma560", marks=pytest.mark.extended)])
def test_regressor_equals_forward_mode_jacobian(regressors, name):
    """The regressor is built in reverse mode; jax.jacfwd of the inverse dynamics in the
    parameters gives the same matrix."""
    from jaxarm.sysid.parameters import reference_theta

    robot, samples, W = regressors[name]
    q, qd, qdd = (jnp.asarray(x[:4]) for x in samples)

    def forward_mode(q_, qd_, qdd_):
        torque = lambda theta: jaxarm.inverse_dynamics(theta_to_robot(robot, theta), q_, qd_, qdd_)
        return jax.jacfwd(torque)(reference_theta(robot))

    Y = np.asarray(jax.jit(jax.vmap(forward_mode))(q, qd, qdd)).reshape(-1, W.shape[1])
    np.testing.assert_allclose(W[: Y.shape[0]], Y, rtol=0, atol=TOL * np.abs(Y).max())


@pytest.mark.parametrize("name", ["rrpr", "rrpr_seed", "puma560"])
def test_same_regressor_serves_other_parameters(regressors, name):
    """Linearity: one Y predicts the torques of a robot with different (consistent) parameters."""
    robot, samples, W = regressors[name]
    rng = np.random.default_rng(0)
    theta = np.asarray(robot_to_theta(robot))
    other = theta * (1.0 + 0.3 * rng.uniform(-1, 1, theta.shape))
    other[: 10 * robot.dof: 10] = np.maximum(other[: 10 * robot.dof: 10], 0.1)  # positive masses
    other_robot = theta_to_robot(robot, jnp.asarray(other))
    tau = _torques(other_robot, samples)
    np.testing.assert_allclose(W @ other, tau, rtol=0, atol=TOL * np.abs(tau).max())


def test_parameter_vector_round_trip():
    robot = _load("puma560")
    theta = robot_to_theta(robot)
    back = theta_to_robot(robot, theta)
    for field in ("mass", "com", "inertia", "armature", "viscous", "coulomb"):
        np.testing.assert_allclose(np.asarray(getattr(back, field)), np.asarray(getattr(robot, field)),
                                   atol=1e-12, err_msg=field)


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _frame_map(placement: pin.SE3) -> np.ndarray:
    """(10, 10) map of standard parameters from DH frame i to the Pinocchio joint frame, which
    sees frame i at ``placement`` (rotation R, origin p): ``h' = R h + m p`` and
    ``I'_O = R I_O R^T + S(p)^T S(R h) + S(R h)^T S(p) + m S(p)^T S(p)`` (parallel axis)."""
    R, p = placement.rotation, placement.translation
    T = np.zeros((10, 10))
    for k in range(10):
        e = np.zeros(10)
        e[k] = 1.0
        m, h = e[0], e[1:4]
        xx, xy, yy, xz, yz, zz = e[4:10]
        I = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        h2 = R @ h + m * p
        I2 = R @ I @ R.T + _skew(p).T @ _skew(R @ h) + _skew(R @ h).T @ _skew(p) + m * _skew(p).T @ _skew(p)
        T[:, k] = [m, *h2, I2[0, 0], I2[0, 1], I2[1, 1], I2[0, 2], I2[1, 2], I2[2, 2]]
    return T


@pytest.mark.parametrize("name", ["rrpr", "puma560"])
def test_regressor_matches_pinocchio(regressors, name):
    robot, (qs, qds, qdds), W = regressors[name]
    model = pinocchio_model(robot)
    data = model.createData()
    n = robot.dof
    maps = [_frame_map(model.frames[model.getFrameId(f"frame{i + 1}")].placement) for i in range(n)]
    T = np.zeros((10 * n, 10 * n))
    for i, block in enumerate(maps):
        T[10 * i: 10 * i + 10, 10 * i: 10 * i + 10] = block
    # The map itself against Pinocchio's own spatial algebra on the true parameters.
    theta = np.asarray(robot_to_theta(robot))
    pin_params = np.concatenate([model.inertias[i + 1].toDynamicParameters() for i in range(n)])
    np.testing.assert_allclose(T @ theta[: 10 * n], pin_params, atol=1e-12)
    for k in range(qs.shape[0]):
        Y_pin = pin.computeJointTorqueRegressor(model, data, qs[k], qds[k], qdds[k])
        Y_ours = W[k * n: (k + 1) * n, : 10 * n]
        scale = max(np.abs(Y_pin).max(), 1.0)
        np.testing.assert_allclose(Y_ours, Y_pin @ T, rtol=0, atol=TOL * scale,
                                   err_msg=f"{name}: sample {k}")


def test_planar_two_link_has_six_base_inertial_parameters(regressors):
    """Planar 2R with gravity in the plane: ZZ1R, MX1R, MY1R, ZZ2R, MX2, MY2 (Khalil & Dombre 2002,
    Modeling, Identification and Control of Robots, ch. 12; Gautier & Khalil 1990)."""
    robot, _, W = regressors["planar2"]
    bp = base_parameters(robot, W, columns=inertial_indices(robot))
    assert bp.count == 6, bp.labels
    # With armature and friction: Ia1 merges into ZZ1R, Ia2 stays alone, 4 friction terms.
    assert base_parameters(robot, W).count == 11


def test_puma560_has_36_base_inertial_parameters(regressors):
    """36 base inertial parameters: 7 per link after grouping m_j, MZ_j, YY_j, less 6 for link 1
    whose vertical axis leaves only ZZ1R (Gautier & Khalil 1990 grouping rules; Khalil & Dombre
    2002, ch. 12). Cross-checked by the rank of Pinocchio's regressor."""
    robot, (qs, qds, qdds), W = regressors["puma560"]
    bp = base_parameters(robot, W, columns=inertial_indices(robot))
    assert bp.count == 36, bp.labels
    model = pinocchio_model(robot)
    data = model.createData()
    Wp = np.vstack([pin.computeJointTorqueRegressor(model, data, qs[k], qds[k], qdds[k]) for k in range(len(qs))])
    norms = np.linalg.norm(Wp, axis=0)
    Wp = Wp[:, norms > 1e-12 * norms.max()]  # drop parameters that never act (link 1's mass, ...)
    sv = np.linalg.svd(Wp / np.linalg.norm(Wp, axis=0)[None, :], compute_uv=False)
    assert int(np.sum(sv > 1e-9 * sv[0])) == 36


@pytest.mark.parametrize("name", ["rrpr", "puma560"])
def test_base_parameters_reproduce_torques(regressors, name):
    robot, samples, W = regressors[name]
    bp = base_parameters(robot, W)
    theta = np.asarray(robot_to_theta(robot))
    tau = W @ theta
    np.testing.assert_allclose(np.asarray(bp.base_regressor(W)) @ np.asarray(bp.base(theta)), tau,
                               atol=TOL * np.abs(tau).max())
    assert len(bp.labels) == bp.count and all(isinstance(l, str) for l in bp.labels)


def test_log_cholesky_gives_physical_bodies():
    rng = np.random.default_rng(5)
    for _ in range(20):
        phi = rng.normal(size=13 * 3)
        theta = np.asarray(log_cholesky_to_theta(jnp.asarray(phi), 3))
        assert is_physically_consistent(theta).all()
        for i in range(3):
            m, h = theta[10 * i], theta[10 * i + 1: 10 * i + 4]
            xx, xy, yy, xz, yz, zz = theta[10 * i + 4: 10 * i + 10]
            c = h / m
            I_c = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]) - m * _skew(c).T @ _skew(c)
            eig = np.sort(np.linalg.eigvalsh(I_c))
            assert m > 0 and eig[0] > 0 and eig[0] + eig[1] >= eig[2] * (1 - 1e-9)
        assert np.all(theta[30:] > 0)
        back = theta_to_log_cholesky(theta, 3)
        np.testing.assert_allclose(back, phi, atol=1e-8)
