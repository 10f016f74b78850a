"""Equations of motion ``D(q) qdd + C(q, qd) qd + g(q) + tau_f(qd) = tau``, derived by AD.

The Lagrangian ``L = T - V`` is the single source (Spong, Hutchinson &
Vidyasagar, *Robot Modeling and Control*, 2006, sec. 7.1-7.3):

* ``T(q, qd) = sum_i 1/2 m_i |v_ci|^2 + 1/2 w_i^T I_i(q) w_i + 1/2 sum_j armature_j qd_j^2``
  with the link velocities obtained by ``jax.jvp`` of the kinematics
  (``w_i = vee(R_i^T dR_i/dt)`` in link frame ``i``);
* ``V(q) = -sum_i m_i g . p_ci(q)``;
* ``D = d^2 T / d qd^2`` (``jax.jacfwd`` of ``jax.grad``);
* Christoffel symbols of the first kind from ``jax.jacfwd(D)``:
  ``c_ijk = 1/2 (d d_kj/d q_i + d d_ki/d q_j - d d_ij/d q_k)``, ``C[k, j] = sum_i c_ijk qd_i``;
* ``g = jax.grad(V)``.

``coriolis_force`` is a faster route to ``C(q, qd) qd`` (two Jacobian-vector
products of ``T``); tests tie it to the Christoffel form.

Armature (reflected rotor inertia) is part of ``T`` and so of ``D``, as in
Pinocchio's ``crba`` and MuJoCo's ``mj_fullM``. Friction is not conservative and
enters only ``inverse_dynamics``/``forward_dynamics``: viscous ``b qd`` plus
Coulomb ``f_c tanh(qd / v_c)`` -- a smooth sign so gradients exist; ``v_c`` is
``robot.coulomb_velocity``.

The public functions are jitted (as jaxsim's API functions are): called from Python outside any jit
each is one compiled program, reused for new parameter values and states (op by op, an eager
``mass_matrix`` took ~170 ms a call; ``bench/eager_calls.py``); inside a caller's jit they inline.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl

from jaxarm.kinematics import _vee, link_inertias, link_rotations_and_coms
from jaxarm._shapes import check_joint_vectors
from jaxarm.robot import Robot, SingularMassMatrixError

__all__ = [
    "kinetic_energy",
    "potential_energy",
    "lagrangian",
    "mass_matrix",
    "christoffel_symbols",
    "coriolis_matrix",
    "coriolis_force",
    "gravity_vector",
    "friction_torque",
    "bias_force",
    "inverse_dynamics",
    "forward_dynamics",
]


@jax.jit
def kinetic_energy(robot: Robot, q: jax.Array, qd: jax.Array) -> jax.Array:
    """Kinetic energy T [J].

    Args:
        q: (n,) joint positions [rad | m]; qd: (n,) joint velocities [rad/s | m/s].
    """
    check_joint_vectors("kinetic_energy", robot, q=q, qd=qd)
    (rotations, coms), (rotations_dot, coms_dot) = jax.jvp(
        lambda q_: link_rotations_and_coms(robot, q_), (q,), (qd,)
    )
    omega_body = _vee(jnp.einsum("nji,njk->nik", rotations, rotations_dot))
    inertias = link_inertias(robot, q)
    translational = 0.5 * jnp.sum(robot.mass * jnp.sum(coms_dot**2, axis=-1))
    rotational = 0.5 * jnp.einsum("ni,nij,nj->", omega_body, inertias, omega_body)
    rotor = 0.5 * jnp.sum(robot.armature * qd**2)
    return translational + rotational + rotor


@jax.jit
def potential_energy(robot: Robot, q: jax.Array) -> jax.Array:
    """Gravitational potential energy V = -sum_i m_i g . p_ci [J] (zero at the base origin)."""
    check_joint_vectors("potential_energy", robot, q=q)
    _, coms = link_rotations_and_coms(robot, q)
    return -jnp.sum(robot.mass * (coms @ robot.gravity))


@jax.jit
def lagrangian(robot: Robot, q: jax.Array, qd: jax.Array) -> jax.Array:
    """L = T - V [J]."""
    check_joint_vectors("lagrangian", robot, q=q, qd=qd)
    return kinetic_energy(robot, q, qd) - potential_energy(robot, q)


@jax.jit
def mass_matrix(robot: Robot, q: jax.Array) -> jax.Array:
    """(n, n) joint-space inertia matrix D(q) = d^2 T / d qd^2 (armature included)."""
    check_joint_vectors("mass_matrix", robot, q=q)
    zero_velocity = jnp.zeros_like(q)
    momentum = jax.grad(kinetic_energy, argnums=2)
    return jax.jacfwd(momentum, argnums=2)(robot, q, zero_velocity)


@jax.jit
def christoffel_symbols(robot: Robot, q: jax.Array) -> jax.Array:
    """(n, n, n) Christoffel symbols of the first kind, indexed ``[i, j, k]`` = c_ijk.

    ``c_ijk = 1/2 (d d_kj / d q_i + d d_ki / d q_j - d d_ij / d q_k)`` (Spong eq. 7.54).
    """
    check_joint_vectors("christoffel_symbols", robot, q=q)
    dD = jax.jacfwd(mass_matrix, argnums=1)(robot, q)  # dD[a, b, c] = d d_ab / d q_c
    term_i = jnp.einsum("kji->ijk", dD)  # d d_kj / d q_i
    term_j = jnp.einsum("kij->ijk", dD)  # d d_ki / d q_j
    term_k = dD  # d d_ij / d q_k
    return 0.5 * (term_i + term_j - term_k)


@jax.jit
def coriolis_matrix(robot: Robot, q: jax.Array, qd: jax.Array) -> jax.Array:
    """(n, n) Coriolis/centrifugal matrix, ``C[k, j] = sum_i c_ijk(q) qd_i``.

    With this choice ``D_dot - 2 C`` is skew-symmetric (Spong, property 7.5.1).
    """
    check_joint_vectors("coriolis_matrix", robot, q=q, qd=qd)
    return jnp.einsum("ijk,i->kj", christoffel_symbols(robot, q), qd)


@jax.jit
def coriolis_force(robot: Robot, q: jax.Array, qd: jax.Array) -> jax.Array:
    """(n,) ``C(q, qd) qd`` without forming C: ``D_dot qd - dT/dq``.

    ``D_dot qd`` is the Jacobian-vector product of the momentum ``dT/dqd`` along ``qd``
    (Euler-Lagrange with ``qdd = 0``). Equal to ``coriolis_matrix(...) @ qd``.
    """
    check_joint_vectors("coriolis_force", robot, q=q, qd=qd)
    momentum = lambda q_: jax.grad(kinetic_energy, argnums=2)(robot, q_, qd)
    _, d_dot_qd = jax.jvp(momentum, (q,), (qd,))
    return d_dot_qd - jax.grad(kinetic_energy, argnums=1)(robot, q, qd)


@jax.jit
def gravity_vector(robot: Robot, q: jax.Array) -> jax.Array:
    """(n,) generalized gravity g(q) = dV/dq [N m | N]."""
    check_joint_vectors("gravity_vector", robot, q=q)
    return jax.grad(potential_energy, argnums=1)(robot, q)


@jax.jit
def friction_torque(robot: Robot, qd: jax.Array) -> jax.Array:
    """(n,) joint friction ``b qd + f_c tanh(qd / v_c)`` [N m | N] (opposes motion when subtracted);
    the one definition is ``jaxarm.physics.friction``."""
    check_joint_vectors("friction_torque", robot, qd=qd)
    from jaxarm.physics import friction

    return friction(qd, robot.viscous, robot.coulomb, robot.coulomb_velocity)


@jax.jit
def bias_force(robot: Robot, q: jax.Array, qd: jax.Array) -> jax.Array:
    """(n,) ``C(q, qd) qd + g(q)`` (what MuJoCo calls ``qfrc_bias``)."""
    check_joint_vectors("bias_force", robot, q=q, qd=qd)
    return coriolis_force(robot, q, qd) + gravity_vector(robot, q)


@jax.jit
def inverse_dynamics(robot: Robot, q: jax.Array, qd: jax.Array, qdd: jax.Array) -> jax.Array:
    """(n,) joint torques/forces ``tau = D qdd + C qd + g + tau_friction`` [N m | N].

    Args:
        q, qd, qdd: (n,) joint positions, velocities, accelerations.
    """
    check_joint_vectors("inverse_dynamics", robot, q=q, qd=qd, qdd=qdd)
    return _mass_matrix_times(robot, q, qdd) + bias_force(robot, q, qd) + friction_torque(robot, qd)


def _mass_matrix_times(robot: Robot, q: jax.Array, v: jax.Array) -> jax.Array:
    """(n,) ``D(q) v`` as one Jacobian-vector product of the momentum ``dT/dqd`` along ``v``
    (T is quadratic in qd), instead of the n products that form D: the inverse-dynamics
    regressor differentiates this once more, per parameter."""
    momentum = lambda qd_: jax.grad(kinetic_energy, argnums=2)(robot, q, qd_)
    return jax.jvp(momentum, (jnp.zeros_like(q),), (v,))[1]


def require_nonsingular(robot: Robot) -> None:
    """Raise ``SingularMassMatrixError`` (at trace time) if the robot was built with a singular D."""
    if robot.singular_joints:
        names = ", ".join(f"joint {j + 1} (q{j + 1})" for j in robot.singular_joints)
        raise SingularMassMatrixError(
            f"robot {robot.name!r}: the mass matrix D(q) is singular ({names} moves no "
            "inertia), so forward dynamics and simulation are undefined. D, C, g can still "
            "be evaluated; give that joint's link an inertia about the joint axis or an "
            "armature to simulate it."
        )


@jax.jit
def forward_dynamics(robot: Robot, q: jax.Array, qd: jax.Array, tau: jax.Array) -> jax.Array:
    """(n,) joint accelerations ``qdd = D^{-1} (tau - C qd - g - tau_friction)`` by Cholesky.

    Raises:
        SingularMassMatrixError: (at trace time) if the robot's mass matrix was found
            singular when it was built -- a joint that moves no inertia has no
            defined acceleration.
    """
    check_joint_vectors("forward_dynamics", robot, q=q, qd=qd, tau=tau)
    require_nonsingular(robot)
    rhs = tau - bias_force(robot, q, qd) - friction_torque(robot, qd)
    factor = jsl.cho_factor(mass_matrix(robot, q), lower=True)
    return jsl.cho_solve(factor, rhs)
