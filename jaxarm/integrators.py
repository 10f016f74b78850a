"""Integrators of ``qdd = f(q, qd)``: semi-implicit Euler and RK4, one definition each for every layout.

Each stepper is ``stepper(accel, q, qd, h) -> (q', qd')`` and updates leaf-wise (``x + a y`` over
a pytree), so the same code integrates (n,) arrays (the reference path) and tuples of per-joint
rows (the fast row path).

* ``"semi_implicit_euler"`` (symplectic Euler, velocity form: ``qd += h qdd(q, qd); q += h qd``,
  MuJoCo's ``Euler``);
* ``"rk4"`` (classical Runge-Kutta 4 on ``(q, qd)``).

Hairer, Lubich & Wanner, *Geometric Numerical Integration* (2006), ch. I and VI.

Also here: the stability of the joint-limit spring-damper under each integrator
(``limit_step_amplification``) and the host-side ``StiffLimitWarning``.
"""

from __future__ import annotations

import reprlib
import warnings

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["INTEGRATORS", "STEPPERS", "semi_implicit_euler", "rk4", "StiffLimitWarning", "check_dt",
           "limit_step_amplification", "warn_if_limits_unstable"]

INTEGRATORS = ("semi_implicit_euler", "rk4")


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


STEPPERS = {"semi_implicit_euler": semi_implicit_euler, "rk4": rk4}


def integrate(integrator: str, accel, q, qd, h, substeps: int):
    """``substeps`` steps of ``integrator`` with step ``h`` (a ``lax.scan`` when more than one)."""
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
        raise ValueError(f"{caller}: dt={reprlib.repr(dt)}; expected a finite step length > 0 [s]")


def check_options(caller: str, integrator, substeps) -> None:
    """Host-side validation of the static integrator options, naming the caller."""
    if integrator not in STEPPERS:
        raise ValueError(f"{caller}: integrator={integrator!r}; expected one of {list(INTEGRATORS)}")
    if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
        raise ValueError(f"{caller}: substeps={substeps!r}; expected a positive int")


class StiffLimitWarning(UserWarning):
    """The joint-limit spring-damper is unstable under the chosen integrator and step."""


def limit_step_amplification(integrator: str, h: float, limit_frequency: float, limit_damping_ratio: float) -> float:
    """Spectral radius of one integrator step on the limit contact alone, ``e'' = -w^2 e - 2 zeta w e'``.

    Above 1 a joint that touches its limit is pushed out further each step (semi-implicit Euler
    at ``zeta = 1`` needs ``w h < 2 sqrt(2) - 2 = 0.83``; RK4 ``w h < 2.79``). Host-side numpy.
    """
    w, zeta = float(limit_frequency), float(limit_damping_ratio)
    a = np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]])
    if integrator == "semi_implicit_euler":  # v' = v + h a(e, v); e' = e + h v'
        kick = np.eye(2) + h * np.array([[0.0, 0.0], a[1]])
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
            f"(w h below ~0.8 for semi_implicit_euler, ~2.7 for rk4).", StiffLimitWarning, stacklevel=stacklevel)
