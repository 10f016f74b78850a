"""Integrators of ``qdd = f(q, qd)``: semi-implicit Euler, RK4 and the velocity-implicit
``implicitfast``, one definition each for every layout.

Each stepper is ``stepper(accel, q, qd, h) -> (q', qd')`` and updates leaf-wise (``x + a y`` over
a pytree), so the same code integrates (n,) arrays (the reference path) and tuples of per-joint
rows (the fast row path).

* ``"semi_implicit_euler"`` (symplectic Euler, velocity form: ``qd += h qdd(q, qd); q += h qd``,
  MuJoCo's ``Euler``);
* ``"rk4"`` (classical Runge-Kutta 4 on ``(q, qd)``);
* ``"implicitfast"`` (velocity-implicit Euler in the velocity-dependent passive forces, MuJoCo's
  ``implicitfast``): ``qd' = qd + h (D + h K)^-1 (tau + tau_lim - f(qd) - tau_v - b qd - c(q, qd))``,
  ``q' = q + h qd'``, with ``K`` the diagonal of ``d(friction + limit damper + velocity-limit damper +
  extra damping) / d qd`` at the current state (``jaxarm.physics``' ``*_slope`` functions). It is one
  Newton step of backward Euler in those forces (exact for the linear ones: viscous friction, the
  dampers), so a damper of any stiffness decays instead of blowing up. The Coriolis/centrifugal
  force ``c(q, qd) = C(q, qd) qd`` stays explicit, as in MuJoCo's ``implicitfast``: its velocity
  derivative ``d c / d qd = C + (dC/dqd) qd`` is a full, non-symmetric n x n matrix, which would cost
  a derivative of the bias and an LU factorisation instead of a Cholesky of a symmetric ``D + h K``
  (MuJoCo's ``implicit`` integrator keeps it; MuJoCo documentation, "Computation > Numerical
  integration", https://mujoco.readthedocs.io/en/stable/computation/index.html#numerical-integration).
  Its ``accel`` takes the step: ``accel(q, qd, h) = (D + h K)^-1 (...)``. The one-sided velocity-limit
  damper is piecewise linear: it is taken on the branch of the velocity predicted without it, then refined
  once over the joints whose solved velocity crosses their limit (``jaxarm.sim``).

Hairer, Lubich & Wanner, *Geometric Numerical Integration* (2006), ch. I and VI; Hairer & Wanner,
*Solving Ordinary Differential Equations II* (1996), ch. IV (linearly implicit Euler).

Also here: the stability of the joint-limit spring-damper under each integrator
(``limit_step_amplification``) and the host-side ``StiffLimitWarning``.
"""

from __future__ import annotations

import reprlib
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.errors import ArgumentError

__all__ = ["INTEGRATORS", "IMPLICIT_INTEGRATORS", "STEPPERS", "semi_implicit_euler", "rk4", "implicitfast",
           "StiffLimitWarning", "check_dt",
           "limit_step_amplification", "warn_if_limits_unstable"]

INTEGRATORS = ("semi_implicit_euler", "rk4", "implicitfast")
# Integrators whose accel takes the step (``accel(q, qd, h)``) and solves with ``D + h K``.
IMPLICIT_INTEGRATORS = ("implicitfast",)


def _add_scaled(x, a, y):
    return jax.tree.map(lambda xi, yi: xi + a * yi, x, y)


def semi_implicit_euler(accel, q, qd, h):
    """One semi-implicit (symplectic) Euler step: ``qd' = qd + h accel(q, qd)``, ``q' = q + h qd'``."""
    qd_next = _add_scaled(qd, h, accel(q, qd))
    return _add_scaled(q, h, qd_next), qd_next


_RK4_NODES = (0.0, 0.5, 0.5, 1.0)
_RK4_WEIGHTS = (1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0)


def rk4(accel, q, qd, h):
    """Classical RK4; the four stages run in a ``lax.scan`` so ``accel`` is compiled once
    (unrolled, the four copies of the AD-generated dynamics multiply compile time; the trade-off is
    measured in docs/simulator.md)."""
    dtype = jax.tree.leaves(q)[0].dtype
    coefficients = jnp.asarray([_RK4_NODES, _RK4_WEIGHTS], dtype=dtype).T

    def stage(carry, c):
        kq, kv, sum_q, sum_v = carry
        q_s, qd_s = _add_scaled(q, c[0] * h, kq), _add_scaled(qd, c[0] * h, kv)
        kq, kv = qd_s, accel(q_s, qd_s)
        return (kq, kv, _add_scaled(sum_q, c[1], kq), _add_scaled(sum_v, c[1], kv)), None

    zeros = jax.tree.map(jnp.zeros_like, q)
    (_, _, sum_q, sum_v), _ = jax.lax.scan(stage, (zeros, zeros, zeros, zeros), coefficients)
    return _add_scaled(q, h, sum_q), _add_scaled(qd, h, sum_v)


def implicitfast(accel, q, qd, h):
    """One velocity-implicit step: ``qd' = qd + h accel(q, qd, h)``, ``q' = q + h qd'``, where
    ``accel(q, qd, h) = (D + h K)^-1 (rhs - bias)`` (module docstring)."""
    qd_next = _add_scaled(qd, h, accel(q, qd, h))
    return _add_scaled(q, h, qd_next), qd_next


STEPPERS = {"semi_implicit_euler": semi_implicit_euler, "rk4": rk4, "implicitfast": implicitfast}


def integrate(integrator: str, accel, q, qd, h, substeps: int):
    """``substeps`` steps of ``integrator`` with step ``h`` (a ``lax.scan`` when more than one); under an
    implicit integrator ``accel`` is called as ``accel(q, qd, h)``."""
    stepper = STEPPERS[integrator]
    if substeps == 1:  # no loop: lets XLA fuse across steps of an outer scan
        return stepper(accel, q, qd, h)
    (q, qd), _ = jax.lax.scan(lambda c, _: (stepper(accel, *c, h), None), (q, qd), None, length=substeps)
    return q, qd


def check_dt(caller: str, dt) -> None:
    """Raise ``ValueError`` naming ``dt`` unless a concrete ``dt`` is a finite step length > 0 [s].

    A traced ``dt`` (inside the caller's jit) is not checked: a bad one gives non-finite states, which
    the divergence flag marks. Checked on the host because a zero, negative or NaN step runs without
    error and silently integrates nothing, backwards, or NaN.
    """
    if isinstance(dt, jax.core.Tracer):
        return
    try:
        value = np.asarray(dt)
    except (TypeError, ValueError):
        value = np.asarray(None)
    if (not (np.issubdtype(value.dtype, np.integer) or np.issubdtype(value.dtype, np.floating))
            or value.size == 0 or not (np.all(np.isfinite(value)) and np.all(value > 0))):
        raise ArgumentError(f"{caller}: dt={reprlib.repr(dt)}; expected a finite step length > 0 [s]")


def check_options(caller: str, integrator, substeps, velocity_limits=None) -> None:
    """Host-side validation of the static integrator options, naming the caller."""
    if integrator not in STEPPERS:
        raise ArgumentError(f"{caller}: integrator={integrator!r}; expected one of {list(INTEGRATORS)}")
    if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
        raise ArgumentError(f"{caller}: substeps={substeps!r}; expected a positive int")
    if velocity_limits not in (None, True, False):
        raise ArgumentError(f"{caller}: velocity_limits={velocity_limits!r}; expected None (on under an implicit "
                         "integrator, off otherwise), True or False")


def velocity_limits_on(integrator: str, velocity_limits) -> bool:
    """Whether the velocity-limit damper acts: ``velocity_limits`` if given, else on exactly under an
    implicit integrator (the explicit ones keep their results unchanged by default)."""
    if velocity_limits is None:
        return integrator in IMPLICIT_INTEGRATORS
    return bool(velocity_limits)


class StiffLimitWarning(UserWarning):
    """The joint-limit spring-damper is unstable under the chosen integrator and step."""


def limit_step_amplification(integrator: str, h: float, limit_frequency: float, limit_damping_ratio: float) -> float:
    """Spectral radius of one integrator step on the limit contact alone, ``e'' = -w^2 e - 2 zeta w e'``.

    Above 1 a joint that touches its limit is pushed out further each step (semi-implicit Euler
    at ``zeta = 1`` needs ``w h < 2 sqrt(2) - 2 = 0.83``; RK4 ``w h < 2.79``; ``implicitfast``, whose
    damper is implicit and spring explicit, ``w h < 2 zeta + 2 sqrt(zeta^2 + 1) = 4.83``). Host-side numpy.
    """
    w, zeta = float(limit_frequency), float(limit_damping_ratio)
    a = np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]])
    if integrator == "semi_implicit_euler":  # v' = v + h a(e, v); e' = e + h v'
        kick = np.eye(2) + h * np.array([[0.0, 0.0], a[1]])
        drift = np.array([[1.0, h], [0.0, 1.0]])
        step_matrix = drift @ kick
    elif integrator == "implicitfast":  # v' = (v - h w^2 e) / (1 + 2 zeta w h); e' = e + h v'
        kick = np.array([[1.0, 0.0], [-h * w * w, 1.0]]) / np.array([[1.0], [1.0 + 2.0 * zeta * w * h]])
        drift = np.array([[1.0, h], [0.0, 1.0]])
        step_matrix = drift @ kick
    else:  # RK4's stability polynomial of h A
        z = h * a
        step_matrix = np.eye(2) + z + z @ z / 2 + z @ z @ z / 6 + z @ z @ z @ z / 24
    return float(np.max(np.abs(np.linalg.eigvals(step_matrix))))


def warn_if_limits_unstable(caller, robot, integrator, dt, substeps, limit_frequency, limit_damping_ratio,
                            stacklevel=3):
    """Emit a ``StiffLimitWarning`` on the host if the limit contact is unstable at ``dt / substeps``
    (nothing to check when the step, the settings or the limits are traced)."""
    try:
        h = float(dt) / substeps
        w, zeta = float(limit_frequency), float(limit_damping_ratio)
        limited = bool(np.any(np.isfinite(np.asarray(robot.q_lower))) or np.any(np.isfinite(np.asarray(robot.q_upper))))
    except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return
    if not limited:
        return
    rho = limit_step_amplification(integrator, h, w, zeta)
    if rho > 1.0:
        warnings.warn(
            f"{caller}: the joint-limit spring-damper (limit_frequency={w}, limit_damping_ratio={zeta}) is unstable "
            f"under {integrator} with step dt/substeps={h:g} s (amplification {rho:.2f} per step > 1): a joint "
            f"that reaches its limit will be thrown out. Use more substeps, a smaller dt or a lower limit_frequency "
            f"(w h below ~0.8 for semi_implicit_euler, ~2.7 for rk4, ~4.8 for implicitfast).", StiffLimitWarning,
            stacklevel=stacklevel)


def warn_if_velocity_limits_unstable(caller, robot, integrator, dt, substeps, velocity_limits, rate, stacklevel=3):
    """Emit a ``StiffLimitWarning`` on the host when the velocity-limit damper is switched on under an
    explicit integrator whose step cannot hold it: semi-implicit Euler multiplies the excess over the
    limit by ``1 - h c`` per step (unstable for ``h c > 2``), RK4 by its stability polynomial of ``-h c``
    (``h c > 2.79``). Under ``implicitfast`` the factor is ``1 / (1 + h c)``: always stable."""
    if integrator in IMPLICIT_INTEGRATORS or not velocity_limits_on(integrator, velocity_limits):
        return
    try:
        hc = float(dt) / substeps * float(rate)
        limited = bool(np.any(np.isfinite(np.asarray(robot.velocity_limit))))
    except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return
    bound = 2.0 if integrator == "semi_implicit_euler" else 2.785
    if limited and hc > bound:
        warnings.warn(
            f"{caller}: the velocity-limit damper (velocity_limit_rate={float(rate)} 1/s) is unstable under "
            f"{integrator} with step dt/substeps={float(dt) / substeps:g} s (h c = {hc:.2f} > {bound}): use "
            f"integrator='implicitfast', more substeps or a lower velocity_limit_rate.", StiffLimitWarning,
            stacklevel=stacklevel)
