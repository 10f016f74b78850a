"""The dynamic-parameter vector of a DH arm and its maps to and from a ``Robot``.

Layout (``p = 13 n`` entries for ``n`` joints), in this order:

* per link ``i`` (1-based names), the *standard* 10 inertial parameters of Atkeson, An &
  Hollerbach (1986) / Khalil & Dombre (2002, sec. 9.3), about the **origin of DH frame i**, on
  frame-i axes, in Pinocchio's order (``pinocchio::Inertia::toDynamicParameters``)::

      [m_i, mx_i, my_i, mz_i, XX_i, XY_i, YY_i, XZ_i, YZ_i, ZZ_i]

  where ``(mx, my, mz) = m c`` (first moment, ``c`` the COM in frame i) and the inertia about
  the frame origin follows from the robot's inertia about the COM by the parallel-axis theorem
  ``I_O = I_C + m S(c)^T S(c)`` (``S`` the skew matrix), its six entries in
  ``REGRESSOR_INERTIA_ORDER`` (the upper triangle column by column; robot YAML files write
  ``[ixx, iyy, izz, ixy, ixz, iyz]``, ``YAML_INERTIA_ORDER``; ``jaxarm.inertia_order`` converts);
* then per joint the armature ``Ia_j`` [kg m^2 | kg], then viscous ``fv_j`` [N m s/rad | N s/m],
  then Coulomb ``fc_j`` [N m | N] (the smooth sign ``tanh(qd / v_c)`` uses the robot's fixed
  ``coulomb_velocity``, so torque stays linear in ``fc_j``).

Torque is linear in this vector for rigid links (Atkeson et al. 1986). A *telescoping* link
(``Robot.telescoping``) is mapped with its shape held fixed: ``com_per_q`` [m/m] and the
mass-normalised ``inertia_per_q2 / m`` are constants of the template robot, so its COM is
``(h + q m com_per_q) / m`` and its q^2 inertia ``m * shape``; with that choice torque is linear
in ``(m, m c(0), I_O(0))`` as well (``docs/sysid.md`` derives it and says what is not linear).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.inertia_order import (
    REGRESSOR_INERTIA_ORDER,
    YAML_INERTIA_ORDER,
    inertia6_from_matrix,
    inertia_matrix_from6,
)
from jaxarm.robot import Robot

__all__ = [
    "LINK_PARAMETER_NAMES",
    "REGRESSOR_INERTIA_ORDER",
    "YAML_INERTIA_ORDER",
    "inertia6_from_matrix",
    "inertia_matrix_from6",
    "JOINT_PARAMETER_NAMES",
    "parameter_count",
    "parameter_names",
    "inertial_indices",
    "robot_to_theta",
    "theta_to_robot",
    "link_parameters",
    "pseudo_inertia",
    "pseudo_inertia_to_link_parameters",
    "is_physically_consistent",
    "reference_theta",
]

# Entries 5..10: the inertia about the frame origin, REGRESSOR_INERTIA_ORDER upper-cased (a test checks it).
LINK_PARAMETER_NAMES = ("m", "mx", "my", "mz", "XX", "XY", "YY", "XZ", "YZ", "ZZ")
JOINT_PARAMETER_NAMES = ("Ia", "fv", "fc")


def parameter_count(robot: Robot) -> int:
    """``13 n``: 10 inertial per link plus armature, viscous, Coulomb per joint."""
    return 13 * robot.dof


def parameter_names(robot: Robot) -> list[str]:
    """Names in vector order, e.g. ``["m1", "mx1", ..., "ZZ4", "Ia1", ..., "fc4"]``."""
    n = robot.dof
    names = [f"{p}{i + 1}" for i in range(n) for p in LINK_PARAMETER_NAMES]
    names += [f"{p}{j + 1}" for p in JOINT_PARAMETER_NAMES for j in range(n)]
    return names


def inertial_indices(robot: Robot) -> np.ndarray:
    """Indices of the ``10 n`` rigid-body entries (no armature/friction)."""
    return np.arange(10 * robot.dof)


def _skew(v):
    zero = jnp.zeros_like(v[..., 0])
    return jnp.stack([
        jnp.stack([zero, -v[..., 2], v[..., 1]], axis=-1),
        jnp.stack([v[..., 2], zero, -v[..., 0]], axis=-1),
        jnp.stack([-v[..., 1], v[..., 0], zero], axis=-1),
    ], axis=-2)


def _inertia6(matrix):
    """(..., 3, 3) -> (..., 6) jax array in ``REGRESSOR_INERTIA_ORDER`` (XX, XY, YY, XZ, YZ, ZZ)."""
    return inertia6_from_matrix(jnp.asarray(matrix), REGRESSOR_INERTIA_ORDER)


def _inertia33(six):
    """(..., 6) in ``REGRESSOR_INERTIA_ORDER`` -> (..., 3, 3) jax array."""
    return inertia_matrix_from6(jnp.asarray(six), REGRESSOR_INERTIA_ORDER)


def link_parameters(mass, com, inertia_com):
    """Standard 10-vectors from mass, COM and inertia about the COM.

    Args:
        mass: (n,) [kg]; com: (n, 3) [m] in frame i; inertia_com: (n, 3, 3) [kg m^2] about the COM.

    Returns:
        (n, 10) ``[m, m c, I_O (XX, XY, YY, XZ, YZ, ZZ)]`` with ``I_O = I_C + m S(c)^T S(c)``.
    """
    s = _skew(com)
    inertia_origin = inertia_com + mass[:, None, None] * jnp.einsum("nji,njk->nik", s, s)
    return jnp.concatenate([mass[:, None], mass[:, None] * com, _inertia6(inertia_origin)], axis=-1)


def robot_to_theta(robot: Robot) -> jax.Array:
    """(13 n,) parameter vector of a robot (telescoping links: the values at ``q_i = 0``)."""
    links = link_parameters(robot.mass, robot.com, robot.inertia)
    return jnp.concatenate([links.reshape(-1), robot.armature, robot.viscous, robot.coulomb])


def theta_to_robot(template: Robot, theta: jax.Array) -> Robot:
    """The robot with ``template``'s geometry, limits and gravity and the parameters ``theta``.

    COM = first moment / mass; a zero-mass link gets its COM at the origin (its first moment
    must then be zero too). ``reference_theta`` gives a point with positive masses where the
    regressor can be differentiated without that special case.

    Args:
        template: supplies everything that is not a dynamic parameter.
        theta: (13 n,) parameter vector (see the module docstring).
    """
    n = template.dof
    links = theta[: 10 * n].reshape(n, 10)
    mass, first_moment = links[:, 0], links[:, 1:4]
    inertia_origin = _inertia33(links[:, 4:10])
    # A massless link (e.g. PUMA 560 link 1) has no COM; put it at the origin.
    positive = mass > 0
    com = jnp.where(positive[:, None], first_moment / jnp.where(positive, mass, 1.0)[:, None], 0.0)
    s = _skew(com)
    inertia_com = inertia_origin - mass[:, None, None] * jnp.einsum("nji,njk->nik", s, s)
    changes = dict(mass=mass, com=com, inertia=inertia_com,
                   armature=theta[10 * n: 11 * n], viscous=theta[11 * n: 12 * n],
                   coulomb=theta[12 * n: 13 * n])
    if not template.is_rigid:
        # Shape held fixed: q^2 inertia proportional to the link mass (module docstring).
        tele = jnp.asarray(np.array(template.telescoping))
        safe_mass = jnp.where(tele, template.mass, 1.0)
        shape = template.inertia_per_q2 / safe_mass[:, None, None]
        changes["inertia_per_q2"] = jnp.where(tele[:, None, None], mass[:, None, None] * shape,
                                              template.inertia_per_q2)
    # Unchecked: least-squares estimates may be unphysical (``is_physically_consistent`` says which).
    return template.replace_unchecked(**changes)


def reference_theta(robot: Robot) -> jax.Array:
    """A parameter vector with unit masses, COMs at the origin and unit-ish inertias.

    Torque is linear in ``theta``, so the regressor (its Jacobian) is the same everywhere; this
    point merely avoids dividing by a zero mass in ``theta_to_robot``.
    """
    n = robot.dof
    link = jnp.asarray([1.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.1, 0.0, 0.0, 0.1], dtype=robot.mass.dtype)
    return jnp.concatenate([jnp.tile(link, n), jnp.full((3 * n,), 0.1, dtype=robot.mass.dtype)])


def pseudo_inertia(link10: jax.Array) -> jax.Array:
    """(4, 4) pseudo-inertia ``J = [[Sigma, h], [h^T, m]]`` of a standard 10-vector.

    ``Sigma = 1/2 tr(I_O) 1 - I_O`` is the second moment of the mass distribution; the body is
    physically realisable iff ``J`` is positive semi-definite (Wensing, Kim & Slotine 2017),
    which implies ``m >= 0``, ``I_C`` PSD and the triangle inequality on its principal moments.
    """
    m, h, inertia = link10[0], link10[1:4], _inertia33(link10[4:10])
    sigma = 0.5 * jnp.trace(inertia) * jnp.eye(3, dtype=link10.dtype) - inertia
    top = jnp.concatenate([sigma, h[:, None]], axis=1)
    bottom = jnp.concatenate([h, m[None]])[None, :]
    return jnp.concatenate([top, bottom], axis=0)


def pseudo_inertia_to_link_parameters(J: jax.Array) -> jax.Array:
    """Inverse of ``pseudo_inertia``: ``I_O = tr(Sigma) 1 - Sigma``."""
    sigma, h, m = J[:3, :3], J[:3, 3], J[3, 3]
    inertia = jnp.trace(sigma) * jnp.eye(3, dtype=J.dtype) - sigma
    return jnp.concatenate([m[None], h, _inertia6(inertia)])


def is_physically_consistent(robot_or_theta, dof: int | None = None, tol: float = 1e-12) -> np.ndarray:
    """(n,) bool per link: pseudo-inertia PSD (and mass > 0), friction and armature >= 0.

    Args:
        robot_or_theta: a ``Robot`` or a (13 n,) vector (then ``dof`` is ``len // 13``).
        tol: relative eigenvalue tolerance.
    """
    theta = robot_to_theta(robot_or_theta) if isinstance(robot_or_theta, Robot) else jnp.asarray(robot_or_theta)
    n = dof or theta.shape[0] // 13
    ok = []
    for i in range(n):
        link = theta[10 * i: 10 * i + 10]
        eig = np.linalg.eigvalsh(np.asarray(pseudo_inertia(link), dtype=np.float64))
        scale = max(float(np.abs(eig).max()), 1e-300)
        joint = np.asarray(theta[10 * n + i:: n][:3], dtype=np.float64)
        ok.append(bool(eig.min() >= -tol * scale and float(link[0]) > 0 and np.all(joint >= -tol)))
    return np.array(ok)
