"""Rigid-body geometry on NumPy float64: roll-pitch-yaw, Rodrigues' formula and the parallel-axis rule.

The model readers and writers (``model_io``, ``urdf``, ``mjcf``) and the deploy plant build frames and
merge bodies with these, so each formula has one definition. They run once per model on concrete
numbers, not in a traced step (the dynamics build their own in JAX), hence NumPy and float64.

Conventions: rotations are (3, 3) matrices acting on column vectors; homogeneous transforms are (4, 4);
angles in radians, lengths in metres, masses in kilograms, inertias in kg m^2 about the stated point in
the stated frame.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["skew", "rpy_matrix", "matrix_rpy", "axis_angle_matrix", "rotation_vector_matrix", "joint_motion",
           "combine_inertias"]


def skew(v) -> np.ndarray:
    """(3, 3) ``[v]x`` with ``[v]x w = v x w`` for a 3-vector ``v``."""
    x, y, z = (float(c) for c in np.asarray(v, dtype=np.float64).reshape(3))
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) ``Rz(yaw) Ry(pitch) Rx(roll)`` (fixed-axis X-Y-Z, URDF's ``rpy``), angles in radians."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def matrix_rpy(rot) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] with ``rpy_matrix(roll, pitch, yaw) == rot`` (the inverse of ``rpy_matrix``).

    Accurate to round-off at and near gimbal lock (pitch = +-90 deg): pitch is
    ``atan2(-r20, hypot(r00, r10))`` (``asin(-r20)`` loses ~1e-16 / cos(pitch), 1e-11 for the
    SO-101's rpy 1.5708), and roll is read from ``(Rz(yaw) Ry(pitch))^T rot``, which absorbs an
    ill-defined yaw. Checked against trimesh's ``euler_matrix`` in tests/test_urdf.py.
    """
    rot = np.asarray(rot, dtype=float)
    cos_pitch = math.hypot(rot[0, 0], rot[1, 0])
    pitch = math.atan2(-rot[2, 0], cos_pitch)
    yaw = math.atan2(rot[1, 0], rot[0, 0]) if cos_pitch > 1e-300 else 0.0
    rest = rpy_matrix(0.0, pitch, yaw).T @ rot  # = Rx(roll)
    return math.atan2(rest[2, 1], rest[1, 1]), pitch, yaw


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` [rad] about the unit 3-vector ``axis``.

    Rodrigues' formula ``R = 1 + sin(angle) K + (1 - cos(angle)) K^2`` with ``K = [axis]x``
    (Murray, Li and Sastry, *A Mathematical Introduction to Robotic Manipulation*, 1994, eq. 2.14).
    ``axis`` is not normalised here: a non-unit axis gives a matrix that is not a rotation.
    """
    k = skew(axis)
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def rotation_vector_matrix(rotation_vector) -> np.ndarray:
    """(3, 3) rotation of the rotation vector ``v`` (axis ``v / |v|``, angle ``|v|`` [rad]); the identity at 0."""
    v = np.asarray(rotation_vector, dtype=np.float64).reshape(3)
    angle = float(np.linalg.norm(v))
    if angle == 0.0:
        return np.eye(3)
    return axis_angle_matrix(v / angle, angle)


def joint_motion(axis, x: float, *, revolute: bool = True) -> np.ndarray:
    """(4, 4) motion of a one-degree-of-freedom joint along the unit 3-vector ``axis``.

    Revolute: the rotation by ``x`` [rad] about ``axis`` (``axis_angle_matrix``). Prismatic: the
    translation ``x axis`` [m]. The identity at ``x = 0`` exactly.
    """
    h = np.eye(4)
    if x == 0.0:
        return h
    axis = np.asarray(axis, dtype=np.float64).reshape(3)
    if revolute:
        h[:3, :3] = axis_angle_matrix(axis, x)
    else:
        h[:3, 3] = x * axis
    return h


def combine_inertias(mass1: float, com1, inertia1, mass2: float, com2, inertia2):
    """One body from two rigidly joined bodies: ``(mass, com, inertia about the combined COM)``.

    Each body is given by its mass, its COM (3,) and its (3, 3) inertia about that COM, all in one
    frame. The parallel-axis rule in the form
    ``I = I1 + I2 + m1 m2 / (m1 + m2) ([d]x^T [d]x)`` with ``d = c2 - c1`` (Pinocchio's
    ``Inertia::operator+``), which never subtracts two large numbers. A massless body adds its
    inertia (a pure rotor) and leaves mass and COM unchanged.
    """
    com1, com2 = np.asarray(com1, dtype=np.float64), np.asarray(com2, dtype=np.float64)
    inertia = np.asarray(inertia1, dtype=np.float64) + np.asarray(inertia2, dtype=np.float64)
    if mass2 == 0.0:
        return mass1, com1.copy(), inertia
    if mass1 == 0.0:
        return mass2, com2.copy(), inertia
    total = mass1 + mass2
    d = com2 - com1
    inertia = inertia + (mass1 * mass2 / total) * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
    return total, com1 + (mass2 / total) * d, inertia
