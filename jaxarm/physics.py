"""The simulator's non-conservative physics, one definition each: effort saturation, joint-limit
contact, joint friction, the velocity-limit damper, their velocity slopes (for the velocity-implicit
integrator) and the divergence flag.

Every function is elementwise: the same call serves an (n,) array of joints (the reference path,
``jaxarm.sim.step``) or one joint's scalar row (the fast row path, ``jaxarm._fast`` and
``jaxarm.simulator``). A parameter may also be a Python number: the fast path's structure
specialisation (``jaxarm.simulator.RobotStructure``) passes structural constants that way
(``0.0`` friction, ``inf`` limits), and these functions then skip the work they would do on it
(no ``tanh`` for zero Coulomb friction, no clip for an infinite effort limit, no contact for a
joint without limits), exactly as ``jaxarm.kinematics``' row products skip structural zeros.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp

__all__ = ["saturate", "may_touch_limit", "limit_torque", "limit_damping_slope", "friction", "friction_slope",
           "velocity_limit_torque", "velocity_limit_side", "velocity_limit_branch_torque", "velocity_limit_slope",
           "all_finite", "guard_divergence"]


def _is_number(x) -> bool:
    return isinstance(x, (int, float))


def _is(x, value) -> bool:
    return _is_number(x) and x == value


def saturate(tau, effort_limit):
    """Commanded effort clipped to ``+-effort_limit`` [N m | N] (actuator saturation).

    NaN commands stay NaN (``clip`` does not hide them), so the arm is flagged as diverged.
    """
    if _is(effort_limit, math.inf):
        return tau
    return jnp.clip(tau, -effort_limit, effort_limit)


def may_touch_limit(q_lower, q_upper) -> bool:
    """False only for a joint whose limits are both the Python numbers -inf / inf (a folded
    structure's joint without limits): ``limit_torque`` is then 0 and needs no inertia."""
    return not (_is(q_lower, -math.inf) and _is(q_upper, math.inf))


def _past_limits(q, q_lower, q_upper):
    """(above, below) bool masks of ``q`` past its limits; a limit that is the Python number +-inf
    (a folded structure's) gives a constant False, no comparison."""
    false = jnp.zeros_like(q, dtype=bool)
    above = false if _is(q_upper, math.inf) else q > q_upper
    below = false if _is(q_lower, -math.inf) else q < q_lower
    return above, below


def limit_torque(q, qd, q_lower, q_upper, effective_inertia, frequency, damping_ratio):
    """One-sided spring-damper acting only while a joint is past a limit [N m | N].

    ``tau_lim = -m_j (w^2 e + 2 zeta w qd)`` where ``e`` is the penetration beyond the limit
    (positive past the upper, negative past the lower limit), ``w = frequency`` [rad/s] and
    ``zeta = damping_ratio``, scaled by the joint's effective inertia ``m_j = 1 / (D^-1)_jj``
    (what joint j's torque meets while the other joints are free), so that a joint alone in
    contact responds as ``e'' = -w^2 e - 2 zeta w e'`` on every arm. Static penetration under a
    load ``F`` is ``F / (m_j w^2)``.

    Args:
        q, qd: joint positions / velocities; (n,) arrays or scalars.
        q_lower, q_upper: limits [rad | m], like ``q`` (may be +-inf).
        effective_inertia: ``1 / (D(q)^-1)_jj``, like ``q`` (unused, may be None, for a joint
            whose limits are both the Python numbers -inf / inf).
    """
    if not may_touch_limit(q_lower, q_upper):
        return 0.0
    above, below = _past_limits(q, q_lower, q_upper)
    past_upper = 0.0 if _is(q_upper, math.inf) else q - q_upper
    past_lower = 0.0 if _is(q_lower, -math.inf) else q - q_lower
    penetration = jnp.where(above, past_upper, jnp.where(below, past_lower, 0.0))
    contact = effective_inertia * (frequency**2 * penetration + 2.0 * damping_ratio * frequency * qd)
    return -jnp.where(above | below, contact, 0.0)


def limit_damping_slope(q, q_lower, q_upper, effective_inertia, frequency, damping_ratio):
    """``-d limit_torque / d qd`` [N m s/rad | N s/m]: ``2 zeta w m_j`` while past a limit, else 0.

    The joint-limit damper's share of the velocity-implicit integrator's diagonal ``K``
    (``jaxarm.integrators``); the spring part ``w^2 e`` stays explicit (it is a force of ``q``).
    Arguments as ``limit_torque``.
    """
    if not may_touch_limit(q_lower, q_upper):
        return 0.0
    above, below = _past_limits(q, q_lower, q_upper)
    return jnp.where(above | below, effective_inertia * (2.0 * damping_ratio * frequency), 0.0)


def velocity_limit_torque(qd, velocity_limit, effective_inertia, rate):
    """One-sided viscous damper beyond the velocity limit [N m | N]: ``-m_j c (qd - clip(qd, -v, v))``.

    Zero while ``|qd| <= v`` (``v = velocity_limit`` [rad/s | m/s], may be inf); beyond it the excess
    ``qd -+ v`` meets a damper of rate ``c = rate`` [1/s] scaled by the joint's effective inertia
    ``m_j = 1 / (D^-1)_jj`` (as the joint-limit contact), so on every joint the excess decays as
    ``e' = -c e`` (under the velocity-implicit step by ``1 / (1 + h c)`` per step, whatever ``h c``).
    Against a constant load ``F`` a joint settles at ``v + F / (m_j c)``. Dissipative: its power
    ``-m_j c (|qd| - v) |qd|`` is never positive, so it only removes energy.
    """
    excess = qd - jnp.clip(qd, -velocity_limit, velocity_limit)
    return -(effective_inertia * rate) * excess


def velocity_limit_side(qd, velocity_limit):
    """+1 where ``qd > v``, -1 where ``qd < -v``, else 0 (float, like ``qd``): which branch of the
    velocity-limit damper acts at ``qd``."""
    one = jnp.ones_like(qd)
    return jnp.where(qd > velocity_limit, one, jnp.where(qd < -velocity_limit, -one, 0.0 * one))


def velocity_limit_branch_torque(qd, velocity_limit, effective_inertia, rate, side):
    """The velocity-limit damper on a given branch ``side`` (``velocity_limit_side``): ``-m_j c (qd -
    side v)`` where ``side != 0``, else 0. Equal to ``velocity_limit_torque`` where ``side`` is the
    branch of ``qd`` itself; continued linearly past the limit otherwise. The velocity-implicit step
    evaluates it on the branch of its predicted velocity (``jaxarm.integrators``), so a joint that
    crosses its limit during a step is braked in that step."""
    active = side != 0
    limit = jnp.where(active, velocity_limit, 0.0)  # no inf * 0 where the branch is off
    return jnp.where(active, -(effective_inertia * rate) * (qd - side * limit), 0.0)


def velocity_limit_slope(side, effective_inertia, rate):
    """``-d velocity_limit_branch_torque / d qd``: ``m_j c`` on an active branch (``side != 0``), else 0."""
    return jnp.where(side != 0, effective_inertia * rate, 0.0)


def friction(qd, viscous, coulomb, coulomb_velocity):
    """Joint friction ``b qd + f_c tanh(qd / v_c)`` [N m | N] (opposes motion when subtracted).

    Viscous ``b`` plus Coulomb ``f_c`` with a smooth sign so gradients exist; ``v_c`` is the
    velocity scale of the sign [rad/s | m/s].
    """
    viscous_term = 0.0 if _is(viscous, 0) else viscous * qd
    if _is(coulomb, 0):
        return viscous_term
    coulomb_term = coulomb * jnp.tanh(qd / coulomb_velocity)
    return coulomb_term if _is(viscous_term, 0) else viscous_term + coulomb_term


def friction_slope(qd, viscous, coulomb, coulomb_velocity):
    """``d friction / d qd = b + (f_c / v_c) (1 - tanh^2(qd / v_c))`` [N m s/rad | N s/m] (>= 0)."""
    viscous_term = 0.0 if _is(viscous, 0) else viscous
    if _is(coulomb, 0):
        return viscous_term
    t = jnp.tanh(qd / coulomb_velocity)
    coulomb_term = coulomb / coulomb_velocity * (1.0 - t * t)
    return coulomb_term if _is(viscous_term, 0) else viscous_term + coulomb_term


def all_finite(*trees) -> jax.Array:
    """() bool: every leaf of ``trees`` is finite (each leaf reduced with ``all``: an (n,) array or
    a scalar row alike)."""
    leaves = jax.tree.leaves(trees)
    return functools.reduce(jnp.logical_and, [jnp.all(jnp.isfinite(x)) for x in leaves])


def guard_divergence(new, old, diverged):
    """Keep ``old`` (the last finite state) where the step produced a non-finite state or the arm
    had already diverged; returns ``(state, diverged')`` with the flag sticky.

    ``new``, ``old``: matching pytrees (arrays or row tuples); ``diverged``: () bool.
    """
    finite = all_finite(new)
    ok = finite & ~diverged
    kept = jax.tree.map(lambda a, b: jnp.where(ok, a, b), new, old)
    return kept, diverged | ~finite
