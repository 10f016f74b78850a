"""jaxarm.spatial: rpy, Rodrigues and the parallel-axis rule.

Independent truth: SciPy's ``Rotation`` (rotation vectors, extrinsic xyz Euler angles), the matrix
exponential of the skew matrix (``scipy.linalg.expm``), and inertias summed point by point over
clouds of point masses.
"""

import numpy as np
import pytest

from jaxarm import spatial

Rotation = pytest.importorskip("scipy.spatial.transform").Rotation
expm = pytest.importorskip("scipy.linalg").expm


def test_skew_is_the_cross_product():
    rng = np.random.default_rng(0)
    v, w = rng.normal(size=(2, 3))
    np.testing.assert_allclose(spatial.skew(v) @ w, np.cross(v, w), atol=1e-15)


def test_rodrigues_matches_the_exponential_map_and_scipy():
    rng = np.random.default_rng(1)
    for _ in range(20):
        v = rng.normal(size=3) * rng.uniform(0.0, 3.0)
        angle = np.linalg.norm(v)
        expected = Rotation.from_rotvec(v).as_matrix()
        np.testing.assert_allclose(spatial.rotation_vector_matrix(v), expected, atol=1e-14)
        np.testing.assert_allclose(spatial.axis_angle_matrix(v / angle, angle), expm(spatial.skew(v)), atol=1e-13)
    np.testing.assert_array_equal(spatial.rotation_vector_matrix(np.zeros(3)), np.eye(3))


def test_joint_motion_rotates_or_translates_along_the_axis():
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    h = spatial.joint_motion(axis, 0.7)
    np.testing.assert_allclose(h[:3, :3], Rotation.from_rotvec(0.7 * axis).as_matrix(), atol=1e-15)
    np.testing.assert_array_equal(h[:3, 3], 0.0)
    h = spatial.joint_motion(axis, 0.25, revolute=False)
    np.testing.assert_array_equal(h[:3, :3], np.eye(3))
    np.testing.assert_allclose(h[:3, 3], 0.25 * axis, atol=1e-16)
    np.testing.assert_array_equal(spatial.joint_motion(axis, 0.0), np.eye(4))


def test_rpy_is_scipys_extrinsic_xyz_and_matrix_rpy_inverts_it_at_gimbal_lock():
    rng = np.random.default_rng(2)
    for roll, pitch, yaw in [*rng.uniform(-3.0, 3.0, size=(10, 3)), (0.3, np.pi / 2, -0.2), (0.3, -np.pi / 2, 1.0)]:
        expected = Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix()  # lower case: extrinsic
        rot = spatial.rpy_matrix(roll, pitch, yaw)
        np.testing.assert_allclose(rot, expected, atol=1e-15)
        np.testing.assert_allclose(spatial.rpy_matrix(*spatial.matrix_rpy(rot)), rot, atol=1e-15)


def _cloud_inertia(masses, points):
    """Mass, COM and inertia about the COM of point masses, summed point by point."""
    total = masses.sum()
    com = (masses[:, None] * points).sum(0) / total
    r = points - com
    inertia = sum(m * (np.dot(p, p) * np.eye(3) - np.outer(p, p)) for m, p in zip(masses, r))
    return total, com, inertia


def test_parallel_axis_rule_matches_the_inertia_of_the_joined_point_clouds():
    rng = np.random.default_rng(3)
    m1, p1 = rng.uniform(0.1, 2.0, 7), rng.normal(size=(7, 3))
    m2, p2 = rng.uniform(0.1, 2.0, 5), rng.normal(size=(5, 3)) + [1.0, -2.0, 0.5]
    body1, body2 = _cloud_inertia(m1, p1), _cloud_inertia(m2, p2)
    expected = _cloud_inertia(np.concatenate([m1, m2]), np.concatenate([p1, p2]))
    got = spatial.combine_inertias(*body1, *body2)
    for g, e in zip(got, expected):
        np.testing.assert_allclose(g, e, rtol=1e-13, atol=1e-13)
    rotor = np.diag([0.1, 0.1, 0.2])  # a massless body only adds its inertia
    mass, com, inertia = spatial.combine_inertias(*body1, 0.0, np.zeros(3), rotor)
    assert mass == body1[0]
    np.testing.assert_array_equal(com, body1[1])
    np.testing.assert_allclose(inertia, body1[2] + rotor, atol=1e-15)
