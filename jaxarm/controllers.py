"""Model-based joint controllers as pure functions, usable inside ``lax.scan`` rollouts.

Every controller has the signature ``controller(robot, q, qd, reference, params) -> tau``
with ``reference`` a ``Reference`` (desired ``q``, ``qd``, ``qdd``; (n,) each) and
``params`` a ``Gains`` (per-joint ``kp``, ``kd``; (n,) each). Both are pytrees, so a
batch of arms can carry their own references and gains under ``jax.vmap``, and a
closed loop is ``jaxarm.sim.rollout_closed_loop(robot, state, controller, references, params, dt)``.

The model terms come from ``jaxarm.dynamics`` (i.e. from the Lagrangian by AD):

* ``gravity_compensation``: ``tau = g(q)`` (holds any pose of a perfect model at rest);
* ``pd``: ``tau = Kp (q_d - q) + Kd (qd_d - qd)`` plus ``g(q)`` when ``gravity=True``
  (Spong, Hutchinson & Vidyasagar 2006, sec. 8.2-8.4);
* ``computed_torque``: ``tau = D(q) (qdd_d + Kp e + Kd de) + C(q, qd) qd + g(q) + tau_f(qd)``,
  the inverse-dynamics (feedback-linearising) law, which makes every joint's error obey
  ``e'' + Kd e' + Kp e = 0`` for a perfect model (Spong et al. 2006, sec. 8.5; Craig 1986, ch. 10).
  Choose ``kd = 2 sqrt(kp)`` for critical damping.

The simulator clips the result to ``robot.effort_limit``; the controllers do not,
so that saturation is modelled once, in the plant.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jaxarm.dynamics import gravity_vector, inverse_dynamics, mass_matrix
from jaxarm.robot import Robot

__all__ = [
    "Reference", "Gains", "reference_at", "gains", "inertia_scaled_gains",
    "gravity_compensation", "pd", "pd_gravity", "computed_torque", "CONTROLLERS",
]


@dataclasses.dataclass(frozen=True)
class Reference:
    """Desired joint motion at one instant (a pytree; add leading axes for time / batch).

    Attributes:
        q: (n,) desired positions [rad | m]
        qd: (n,) desired velocities [rad/s | m/s]
        qdd: (n,) desired accelerations [rad/s^2 | m/s^2]
    """

    q: jax.Array
    qd: jax.Array
    qdd: jax.Array


@dataclasses.dataclass(frozen=True)
class Gains:
    """Per-joint feedback gains (a pytree).

    Attributes:
        kp: (n,) stiffness; units [N m/rad | N/m] for ``pd``, [1/s^2] for ``computed_torque``
        kd: (n,) damping; units [N m s/rad | N s/m] for ``pd``, [1/s] for ``computed_torque``
    """

    kp: jax.Array
    kd: jax.Array


jax.tree_util.register_dataclass(Reference, data_fields=["q", "qd", "qdd"], meta_fields=[])
jax.tree_util.register_dataclass(Gains, data_fields=["kp", "kd"], meta_fields=[])


def reference_at(q: jax.Array, qd: jax.Array | None = None, qdd: jax.Array | None = None) -> Reference:
    """A ``Reference`` with ``qd``/``qdd`` defaulting to zero (a set-point)."""
    q = jnp.asarray(q)
    zeros = jnp.zeros_like(q)
    return Reference(q=q, qd=zeros if qd is None else jnp.asarray(qd, q.dtype),
                     qdd=zeros if qdd is None else jnp.asarray(qdd, q.dtype))


def gains(robot: Robot, kp, kd=None) -> Gains:
    """Per-joint ``Gains`` from scalars or (n,) arrays; ``kd`` defaults to ``2 sqrt(kp)``.

    The default is critical damping for ``computed_torque`` (unit-inertia error dynamics).
    """
    dtype = robot.mass.dtype
    kp = jnp.broadcast_to(jnp.asarray(kp, dtype), (robot.dof,))
    kd = 2.0 * jnp.sqrt(kp) if kd is None else jnp.broadcast_to(jnp.asarray(kd, dtype), (robot.dof,))
    return Gains(kp=kp, kd=kd)


def inertia_scaled_gains(robot: Robot, q: jax.Array, frequency, damping, *, joint_inertia=None) -> Gains:
    """``Gains`` of a joint PD whose every joint rings at ``frequency`` [rad/s] with damping ratio
    ``damping``: ``kp = diag(D(q)) w^2``, ``kd = diag(D(q)) 2 zeta w`` (each joint's own inertia
    makes one ``w`` suit every joint; the Reach envs' ``pd`` action mode, with ``pd_gravity``).
    ``joint_inertia``: (n,) diag D(q) where the caller already has it (else computed here)."""
    inertia = jnp.diagonal(mass_matrix(robot, q)) if joint_inertia is None else joint_inertia
    return Gains(kp=inertia * frequency**2, kd=inertia * (2.0 * damping * frequency))


def _feedback(q, qd, reference, params):
    return params.kp * (reference.q - q) + params.kd * (reference.qd - qd)


def gravity_compensation(robot: Robot, q: jax.Array, qd: jax.Array, reference=None, params=None) -> jax.Array:
    """(n,) ``tau = g(q)`` [N m | N]; ``reference`` and ``params`` are ignored."""
    del qd, reference, params
    return gravity_vector(robot, q)


def pd(robot: Robot, q: jax.Array, qd: jax.Array, reference: Reference, params: Gains) -> jax.Array:
    """(n,) independent joint PD ``Kp (q_d - q) + Kd (qd_d - qd)`` [N m | N] (no model)."""
    del robot
    return _feedback(q, qd, reference, params)


def pd_gravity(robot: Robot, q: jax.Array, qd: jax.Array, reference: Reference, params: Gains, *,
               gravity=None) -> jax.Array:
    """(n,) joint PD plus gravity compensation, ``Kp e + Kd de + g(q)`` [N m | N].

    With a set-point (``qd_d = 0``) and positive gains it is globally asymptotically
    stable for a perfect gravity model (Takegaki & Arimoto 1981; Spong et al. 2006, sec. 8.4).
    ``gravity``: (n,) g(q) where the caller already has it (else computed here).
    """
    return _feedback(q, qd, reference, params) + (gravity_vector(robot, q) if gravity is None else gravity)


def computed_torque(robot: Robot, q: jax.Array, qd: jax.Array, reference: Reference, params: Gains) -> jax.Array:
    """(n,) computed-torque law ``D (qdd_d + Kp e + Kd de) + C qd + g + tau_f`` [N m | N].

    ``params`` are the gains of the *error* dynamics (units 1/s^2 and 1/s); friction is
    the model's own (viscous + smoothed Coulomb), so a perfect model tracks exactly
    until the effort limit is hit.
    """
    return inverse_dynamics(robot, q, qd, reference.qdd + _feedback(q, qd, reference, params))


CONTROLLERS = {
    "gravity_compensation": gravity_compensation,
    "pd": pd,
    "pd_gravity": pd_gravity,
    "computed_torque": computed_torque,
}
