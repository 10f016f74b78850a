"""Batched, differentiable simulation of a DH arm: state, integrators, joint limits, rollouts.

All functions are pure and work per arm; batch them with ``jax.vmap`` over states
(``in_axes=(None, 0, 0)``) and, independently, over robots (``in_axes=(0, 0, 0)``).

Physics per step (zero-order hold of ``tau`` over ``dt``, split into ``substeps``):

* **Effort saturation** -- the commanded ``tau`` is clipped to ``+-robot.effort_limit``
  (actuator saturation is part of the model; NaN commands are *not* hidden: they
  make the state non-finite and the arm is flagged).
* **Joint limits** -- a one-sided spring-damper acting only while a joint is past a
  limit, scaled by the joint's own inertia so that one setting suits every joint:
  ``tau_lim_j = -D_jj(q) (w^2 e_j + 2 zeta w de_j)``, where ``e_j`` is the
  penetration beyond the limit (signed into the limit), ``w = limit_frequency``
  [rad/s] and ``zeta = limit_damping_ratio``. The penetration under a static load
  ``F`` is ``F / (D_jj w^2)`` (0.2 mm for the ``rrpr`` rod under gravity at the
  default ``w = 300``). Explicit integrators need ``w h`` small (``h = dt / substeps``):
  semi-implicit Euler is stable on the contact for ``w h < 0.83``, RK4 for ``w h < 2.79``
  (``zeta = 1``); ``step`` and ``batched_rollout`` emit a ``StiffLimitWarning`` on the host when
  the step is beyond that (e.g. ``w = 300`` with Euler at ``h = 5 ms``).
* **Friction** -- viscous plus smoothed Coulomb, from ``jaxarm.friction_torque``.
* **Non-finite states** -- if a step produces a non-finite ``q`` or ``qd`` the arm
  keeps its last finite state and ``state.diverged`` becomes (and stays) True, so a
  batch keeps running; nothing is raised inside traced code.

Integrators: ``"semi_implicit_euler"`` (symplectic Euler: ``qd += dt qdd; q += dt qd``)
and ``"rk4"`` (classical Runge-Kutta 4 on ``(q, qd)``); Hairer, Lubich & Wanner,
*Geometric Numerical Integration* (2006), ch. I and VI.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

from jaxarm import _fast
from jaxarm.dynamics import bias_force, friction_torque, mass_matrix, require_nonsingular
from jaxarm.robot import Robot

__all__ = ["SimState", "init_state", "acceleration", "step", "rollout", "batched_rollout", "rollout_closed_loop",
           "INTEGRATORS", "StiffLimitWarning", "limit_step_amplification"]

INTEGRATORS = ("semi_implicit_euler", "rk4")
DYNAMICS = ("fast", "reference")
# XLA:CPU compile options for jitting a simulation (``jax.jit(fn, compiler_options=FAST_MATH)``):
# lets LLVM reassociate and contract the large AD-generated fusions so it vectorises them.
# NaN/Inf are still honoured (XLA's honor_nans/honor_infs defaults), so divergence flags work.
FAST_MATH = {"xla_cpu_enable_fast_math": True}
DEFAULT_LIMIT_FREQUENCY = 300.0
DEFAULT_LIMIT_DAMPING_RATIO = 1.0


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


def _warn_if_limits_unstable(caller, robot, integrator, dt, substeps, limit_frequency, limit_damping_ratio):
    try:
        h = float(dt) / substeps
        w, zeta = float(limit_frequency), float(limit_damping_ratio)
        limited = bool(np.any(np.isfinite(np.asarray(robot.q_lower))) or np.any(np.isfinite(np.asarray(robot.q_upper))))
    except (TypeError, jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return  # traced step, settings or limits: nothing to check on the host
    if not limited:
        return
    rho = limit_step_amplification(integrator, h, w, zeta)
    if rho > 1.0:
        warnings.warn(
            f"{caller}: the joint-limit spring-damper (limit_frequency={w}, limit_damping_ratio={zeta}) is unstable "
            f"under {integrator} with step dt/substeps={h:g} s (amplification {rho:.2f} per step > 1): a joint "
            f"that reaches its limit will be thrown out. Use more substeps, a smaller dt or a lower limit_frequency "
            f"(w h below ~0.8 for semi_implicit_euler, ~2.7 for rk4).", StiffLimitWarning, stacklevel=3)


@dataclasses.dataclass(frozen=True)
class SimState:
    """Per-arm simulation state (a pytree; add a leading axis for a batch).

    Attributes:
        q: (n,) joint positions [rad | m]
        qd: (n,) joint velocities [rad/s | m/s]
        t: () time [s]
        diverged: () bool, True once a step produced a non-finite state
    """

    q: jax.Array
    qd: jax.Array
    t: jax.Array
    diverged: jax.Array


jax.tree_util.register_dataclass(SimState, data_fields=["q", "qd", "t", "diverged"], meta_fields=[])


def init_state(robot: Robot, q: jax.Array, qd: jax.Array | None = None, t: float = 0.0) -> SimState:
    """A state at ``q`` (and ``qd``, default zero) at time ``t``."""
    q = jnp.asarray(q, dtype=robot.mass.dtype)
    if q.shape[-1:] != (robot.dof,):
        raise ValueError(f"init_state: q has shape {q.shape}; expected (..., {robot.dof}) for robot {robot.name!r}")
    qd = jnp.zeros_like(q) if qd is None else jnp.asarray(qd, dtype=q.dtype)
    if qd.shape != q.shape:
        raise ValueError(f"init_state: qd has shape {qd.shape}; expected {q.shape} like q")
    batch = q.shape[:-1]
    return SimState(q=q, qd=qd, t=jnp.full(batch, t, dtype=q.dtype), diverged=jnp.zeros(batch, dtype=bool))


def _limit_torque(robot, q, qd, inertia_diag, limit_frequency, limit_damping_ratio):
    below = q < robot.q_lower
    above = q > robot.q_upper
    # Penetration measured into the limit: positive past upper, negative past lower.
    penetration = jnp.where(above, q - robot.q_upper, jnp.where(below, q - robot.q_lower, 0.0))
    active = below | above
    spring = limit_frequency**2 * penetration
    damper = 2.0 * limit_damping_ratio * limit_frequency * qd
    return -jnp.where(active, inertia_diag * (spring + damper), 0.0)


def acceleration(robot: Robot, q: jax.Array, qd: jax.Array, tau: jax.Array, *,
                 limit_frequency: float = DEFAULT_LIMIT_FREQUENCY,
                 limit_damping_ratio: float = DEFAULT_LIMIT_DAMPING_RATIO,
                 dynamics: str = "reference") -> jax.Array:
    """(n,) joint accelerations under saturated ``tau``, joint-limit forces and friction.

    Args:
        q, qd: (n,) joint positions / velocities; tau: (n,) commanded effort [N m | N].
        dynamics: ``"reference"`` (default; ``jaxarm.dynamics``: arrays, energy route for C qd,
            ``cho_solve``) or ``"fast"`` (``jaxarm._fast``: scalar layout, energy route, unrolled
            Cholesky). Both are the same Lagrangian by AD; tests tie them together to round-off.
            ``"fast"`` pays off only when the caller jits with ``compiler_options=FAST_MATH``
            (without it XLA:CPU does not vectorise it and it is ~2x slower than ``"reference"``),
            so it is opt-in.
    """
    if dynamics not in DYNAMICS:
        raise ValueError(f"acceleration: dynamics={dynamics!r}; expected one of {list(DYNAMICS)}")
    require_nonsingular(robot)
    if dynamics == "reference":
        return _reference_acceleration(robot, q, qd, tau, limit_frequency, limit_damping_ratio)
    return _fast_acceleration(robot, q, qd, tau, limit_frequency, limit_damping_ratio)


def _reference_acceleration(robot, q, qd, tau, limit_frequency, limit_damping_ratio):
    D = mass_matrix(robot, q)
    tau = jnp.clip(tau, -robot.effort_limit, robot.effort_limit)
    tau = tau + _limit_torque(robot, q, qd, jnp.diagonal(D), limit_frequency, limit_damping_ratio)
    rhs = tau - bias_force(robot, q, qd) - friction_torque(robot, qd)
    return jsl.cho_solve(jsl.cho_factor(D, lower=True), rhs)


def _fast_acceleration(robot, q, qd, tau, limit_frequency, limit_damping_ratio):
    """(n,) ``acceleration(..., dynamics="fast")``: the row form of ``_fast_accel_rows``, stacked."""
    rows = lambda x: tuple(x[j] for j in range(robot.dof))
    return jnp.stack(_fast_accel_rows(robot, rows(q), rows(qd), rows(tau), limit_frequency, limit_damping_ratio))


# The steppers take arrays (reference path) or tuples of per-joint rows (fast path, see
# _fast_step_rows) alike: every update is a leaf-wise ``x + a * y``.
def _add_scaled(x, a, y):
    return jax.tree.map(lambda xi, yi: xi + a * yi, x, y)


def _semi_implicit_euler(accel, q, qd, h):
    qd_next = _add_scaled(qd, h, accel(q, qd))
    return _add_scaled(q, h, qd_next), qd_next


_RK4_NODES = (0.0, 0.5, 0.5, 1.0)
_RK4_WEIGHTS = (1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0)


def _rk4(accel, q, qd, h):
    """Classical RK4; the four stages run in a ``lax.scan`` so ``accel`` is compiled once
    (unrolled, the four copies of the AD-generated dynamics quadrupled compile time; on the fast
    path at batch 4096, 2026-12-13: compile 15 s -> 7 s, float32 4.0 -> 2.8 M steps/s, float64
    unchanged -- the issue's compile budget of 10 s decides)."""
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


_STEPPERS = {"semi_implicit_euler": _semi_implicit_euler, "rk4": _rk4}


def step(robot: Robot, state: SimState, tau: jax.Array, dt: float, *,
         integrator: str = "semi_implicit_euler", substeps: int = 1,
         limit_frequency: float = DEFAULT_LIMIT_FREQUENCY,
         limit_damping_ratio: float = DEFAULT_LIMIT_DAMPING_RATIO,
         dynamics: str = "reference") -> SimState:
    """Advance one arm by ``dt`` seconds with ``tau`` held constant.

    Args:
        robot: the model (traced; batch it with vmap for per-arm parameters).
        state: the arm's state.
        tau: (n,) commanded joint efforts [N m | N].
        dt: step length [s]; ``substeps`` integrator steps of ``dt / substeps`` are taken.
        integrator: one of ``INTEGRATORS`` (static).
        substeps: integrator steps per call (static).
        dynamics: ``"reference"`` (default) or ``"fast"``; see ``acceleration``.

    Returns:
        The next state; ``diverged`` is set (and the last finite state kept) if it became non-finite.
    """
    if integrator not in _STEPPERS:
        raise ValueError(f"step: integrator={integrator!r}; expected one of {list(INTEGRATORS)}")
    if not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"step: substeps={substeps!r}; expected a positive int")
    _warn_if_limits_unstable("step", robot, integrator, dt, substeps, limit_frequency, limit_damping_ratio)
    if dynamics not in DYNAMICS:
        raise ValueError(f"step: dynamics={dynamics!r}; expected one of {list(DYNAMICS)}")
    if dynamics == "fast":  # the row form (see _fast_step_rows); stacked once, at the end
        require_nonsingular(robot)
        n = robot.dof
        q, qd, t, diverged = _fast_step_rows(robot, tuple(state.q[j] for j in range(n)),
                                             tuple(state.qd[j] for j in range(n)), state.t, state.diverged,
                                             tuple(tau[j] for j in range(n)), dt, limit_frequency,
                                             limit_damping_ratio, integrator, substeps)
        return SimState(q=jnp.stack(q), qd=jnp.stack(qd), t=t, diverged=diverged)
    stepper = _STEPPERS[integrator]
    accel = lambda q_, qd_: acceleration(robot, q_, qd_, tau, limit_frequency=limit_frequency,
                                         limit_damping_ratio=limit_damping_ratio, dynamics=dynamics)
    h = dt / substeps

    def substep(carry, _):
        return stepper(accel, *carry, h), None

    if substeps == 1:  # no loop: lets XLA fuse across steps of an outer scan
        q, qd = stepper(accel, state.q, state.qd, h)
    else:
        (q, qd), _ = jax.lax.scan(substep, (state.q, state.qd), None, length=substeps)
    finite = jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(qd))
    ok = finite & ~state.diverged
    return SimState(
        q=jnp.where(ok, q, state.q),
        qd=jnp.where(ok, qd, state.qd),
        t=state.t + dt,
        diverged=state.diverged | ~finite,
    )


def rollout(robot: Robot, state: SimState, taus: jax.Array, dt: float, **step_options):
    """Open-loop rollout with ``lax.scan``.

    Args:
        taus: (T, n) efforts, one row per step.
        **step_options: passed to ``step`` (integrator, substeps, limit settings).

    Returns:
        (final_state, trajectory) where ``trajectory`` is a ``SimState`` with a leading
        (T,) axis holding the state *after* each step.
    """
    def body(s, tau):
        s_next = step(robot, s, tau, dt, **step_options)
        return s_next, s_next

    return jax.lax.scan(body, state, taus)


def batched_rollout(robot: Robot, states: SimState, taus: jax.Array, dt: float, *, robot_axis: int | None = None,
                    keep_trajectory: bool = True, integrator: str = "semi_implicit_euler", substeps: int = 1,
                    limit_frequency: float = DEFAULT_LIMIT_FREQUENCY,
                    limit_damping_ratio: float = DEFAULT_LIMIT_DAMPING_RATIO, dynamics: str | None = None):
    """The batched simulator: a batch of arms stepped open loop, jitted with ``FAST_MATH``.

    Equals ``jax.vmap(rollout, in_axes=(robot_axis, 0, 1))`` (tested), but it is the default
    *fast* path: ``dynamics="fast"`` (the scalar-layout equations of ``jaxarm._fast``, same
    Lagrangian by AD) compiled with ``compiler_options=FAST_MATH``, and inside the scan the state
    is held batch-last, one (B,) array per joint, so that every operation is a unit-stride
    elementwise op over the batch that LLVM vectorises (batch-first makes each a stride-n gather). Inputs and outputs keep the batch-first layout;
    the transposes happen once per call, not per step. Gradients (``jax.grad`` through it) come
    from the reference dynamics (``_fast_accel_rows``' custom JVP).

    Called on concrete arrays it runs under its own ``jax.jit(..., compiler_options=FAST_MATH)``.
    Called inside a transformation (your ``jax.jit``, ``jax.grad``, ``vmap``) JAX does not let a
    nested jit carry compiler options, and without fast math XLA:CPU neither vectorises nor quickly
    compiles the fast path (measured: > 5 min compile, ~30x slower); so there the default falls back
    to ``dynamics="reference"`` (same results to round-off, tested). To get the fast path under your
    own jit, pass ``dynamics="fast"`` and jit with ``compiler_options=jaxarm.FAST_MATH``.

    Args:
        robot: the model; with ``robot_axis=0`` its array fields carry a leading (B,) axis (one
            parameter set per arm).
        states: ``SimState`` with q, qd (B, n), t and diverged (B,).
        taus: (T, B, n) efforts, one (B, n) slab per step [N m | N].
        dt: step length [s] (traced: changing it does not recompile).
        keep_trajectory: return the (B, T, ...) trajectory; ``False`` returns ``None`` in its place
            (saves memory when only the final state matters).
        integrator, substeps, limit_frequency, limit_damping_ratio: as for ``step``.
        dynamics: ``"fast"``, ``"reference"`` or ``None`` (default): ``"fast"`` on concrete inputs,
            ``"reference"`` inside a transformation (see above).

    Returns:
        (final_states, trajectory) with trajectory q, qd (B, T, n) and t, diverged (B, T), as from
        ``jax.vmap(rollout)``.
    """
    if states.q.ndim != 2 or states.q.shape[1] != robot.dof:
        raise ValueError(f"batched_rollout: states.q has shape {states.q.shape}; expected (B, {robot.dof})")
    batch = states.q.shape[0]
    if taus.ndim != 3 or taus.shape[1:] != (batch, robot.dof):
        raise ValueError(f"batched_rollout: taus has shape {taus.shape}; expected (T, {batch}, {robot.dof})")
    if integrator not in _STEPPERS:
        raise ValueError(f"batched_rollout: integrator={integrator!r}; expected one of {list(INTEGRATORS)}")
    if dynamics is not None and dynamics not in DYNAMICS:
        raise ValueError(f"batched_rollout: dynamics={dynamics!r}; expected one of {list(DYNAMICS)} or None")
    if not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"batched_rollout: substeps={substeps!r}; expected a positive int")
    _warn_if_limits_unstable("batched_rollout", robot, integrator, dt, substeps, limit_frequency, limit_damping_ratio)
    traced = any(isinstance(leaf, jax.core.Tracer)
                 for leaf in jax.tree.leaves((robot, states, taus, dt, limit_frequency, limit_damping_ratio)))
    if dynamics is None:
        dynamics = "reference" if traced else "fast"
    run = _batched_rollout if traced else _batched_rollout_fast_math
    return run(robot, states, taus, dt, limit_frequency, limit_damping_ratio, robot_axis=robot_axis,
                            keep_trajectory=keep_trajectory, integrator=integrator, substeps=substeps,
                            dynamics=dynamics)


# ---- the fast batched path: every joint's row is its own (B,) array -------------------------------
# Stacking the n per-joint results of the scalar dynamics into one (n, B) array makes XLA fuse the
# whole step into the concatenate, and XLA:CPU's loop emitter then re-evaluates the shared kinematics
# and Lagrangian terms once per output row (measured on puma560: one 7 100-op fusion, 750 us per
# arm-step, 10x slower than the reference path). Carrying tuples of rows through the scan leaves
# nothing to concatenate inside the loop.

# Values from the fast scalar path; derivatives (forward and, by transposition, reverse) from the
# reference path. Both are the same function, so the derivative is exact; but reverse-mode AD
# *through* the scalar path yields programs that XLA:CPU needs minutes to compile (measured:
# > 4 min for a 200-step rollout gradient on rrpr, vs ~10 s for the reference path).
@jax.custom_jvp
def _fast_accel_rows(robot, qs, vs, taus, limit_frequency, limit_damping_ratio):
    """``acceleration(..., dynamics="fast")`` of one arm on n-tuples of 0-d arrays."""
    n = robot.dof
    D, bias = _fast._euler_lagrange_scalars(robot, qs, vs)
    rhs = []
    for j in range(n):
        q, v = qs[j], vs[j]
        tau = jnp.clip(taus[j], -robot.effort_limit[j], robot.effort_limit[j])
        above, below = q > robot.q_upper[j], q < robot.q_lower[j]
        penetration = jnp.where(above, q - robot.q_upper[j], jnp.where(below, q - robot.q_lower[j], 0.0))
        contact = D[j][j] * (limit_frequency**2 * penetration + 2.0 * limit_damping_ratio * limit_frequency * v)
        friction = robot.viscous[j] * v + robot.coulomb[j] * jnp.tanh(v / robot.coulomb_velocity)
        rhs.append(tau - jnp.where(above | below, contact, 0.0) - bias[j] - friction)
    return _fast.cholesky_solve(D, tuple(rhs))


@_fast_accel_rows.defjvp
def _fast_accel_rows_jvp(primals, tangents):
    robot, qs, vs, taus, w, zeta = primals
    stacked = lambda r, q, v, u, w_, z_: _reference_acceleration(r, jnp.stack(q), jnp.stack(v), jnp.stack(u), w_, z_)
    _, tangent = jax.jvp(stacked, primals, tangents)
    return _fast_accel_rows(*primals), tuple(tangent[j] for j in range(robot.dof))


def _fast_step_rows(robot, qs, vs, t, diverged, taus, dt, limit_frequency, limit_damping_ratio, integrator, substeps):
    """``step(..., dynamics="fast")`` of one arm on n-tuples of 0-d arrays."""
    accel = lambda q_, v_: _fast_accel_rows(robot, q_, v_, taus, limit_frequency, limit_damping_ratio)
    h = dt / substeps

    one = lambda q, v: _STEPPERS[integrator](accel, q, v, h)

    if substeps == 1:
        q_new, v_new = one(qs, vs)
    else:
        (q_new, v_new), _ = jax.lax.scan(lambda c, _: (one(*c), None), (qs, vs), None, length=substeps)
    finite = functools.reduce(jnp.logical_and, [jnp.isfinite(x) for x in q_new + v_new])
    ok = finite & ~diverged
    keep = lambda new, old: tuple(jnp.where(ok, a, b) for a, b in zip(new, old))
    return keep(q_new, qs), keep(v_new, vs), t + dt, diverged | ~finite


def _fast_batched_rollout(robot, states, taus, dt, limit_frequency, limit_damping_ratio, *, robot_axis,
                          keep_trajectory, integrator, substeps):
    n = robot.dof
    step_all = jax.vmap(
        lambda r, q, v, t, d, u: _fast_step_rows(r, q, v, t, d, u, dt, limit_frequency, limit_damping_ratio,
                                                 integrator, substeps),
        in_axes=(robot_axis, 0, 0, 0, 0, 0))

    def body(carry, tau_rows):
        carry = step_all(robot, *carry[:4], tau_rows)
        return carry, (carry if keep_trajectory else None)

    rows = lambda x: tuple(x[..., j] for j in range(n))
    carry = (rows(states.q), rows(states.qd), states.t, states.diverged)
    (q, v, t, diverged), trajectory = jax.lax.scan(body, carry, rows(taus))
    final = SimState(q=jnp.stack(q, axis=-1), qd=jnp.stack(v, axis=-1), t=t, diverged=diverged)
    if keep_trajectory:
        q_rows, v_rows, ts, flags = trajectory  # (T, B) each
        trajectory = SimState(q=jnp.swapaxes(jnp.stack(q_rows, axis=-1), 0, 1),
                              qd=jnp.swapaxes(jnp.stack(v_rows, axis=-1), 0, 1), t=ts.T, diverged=flags.T)
    return final, trajectory


def _batched_rollout(robot, states, taus, dt, limit_frequency, limit_damping_ratio, *, robot_axis, keep_trajectory,
                     integrator, substeps, dynamics):
    if dynamics == "fast":
        require_nonsingular(robot)
        return _fast_batched_rollout(robot, states, taus, dt, limit_frequency, limit_damping_ratio,
                                     robot_axis=robot_axis, keep_trajectory=keep_trajectory, integrator=integrator,
                                     substeps=substeps)
    batch_last = SimState(q=1, qd=1, t=0, diverged=0)
    options = dict(integrator=integrator, substeps=substeps, limit_frequency=limit_frequency,
                   limit_damping_ratio=limit_damping_ratio, dynamics=dynamics)
    step_all = jax.vmap(lambda r, s, u: step(r, s, u, dt, **options),
                        in_axes=(robot_axis, batch_last, 1), out_axes=batch_last)

    def body(s, tau):
        s_next = step_all(robot, s, tau)
        return s_next, (s_next if keep_trajectory else None)

    inner = dataclasses.replace(states, q=states.q.T, qd=states.qd.T)
    final, trajectory = jax.lax.scan(body, inner, jnp.swapaxes(taus, 1, 2))
    final = dataclasses.replace(final, q=final.q.T, qd=final.qd.T)
    if keep_trajectory:
        trajectory = SimState(q=jnp.transpose(trajectory.q, (2, 0, 1)), qd=jnp.transpose(trajectory.qd, (2, 0, 1)),
                              t=trajectory.t.T, diverged=trajectory.diverged.T)
    return final, trajectory


_batched_rollout_fast_math = jax.jit(
    _batched_rollout, static_argnames=("robot_axis", "keep_trajectory", "integrator", "substeps", "dynamics"),
    compiler_options=FAST_MATH)


def rollout_closed_loop(robot: Robot, state: SimState, controller, references, params, dt: float, *,
                        steps: int | None = None, **step_options):
    """Closed-loop rollout: ``tau_k = controller(robot, q_k, qd_k, reference_k, params)`` held over step k.

    Args:
        robot: the model simulated (the plant). The controller receives the same robot;
            to study model error, close over another model inside ``controller``.
        state: initial state.
        controller: ``fn(robot, q, qd, reference, params) -> (n,) tau`` (see ``jaxarm.controllers``).
        references: a pytree (e.g. ``jaxarm.controllers.Reference``) with a leading (T,) axis,
            one per step; or, when ``steps`` is given, a single reference held for every step.
        params: controller parameters (e.g. ``Gains``), constant over the rollout.
        dt: step length [s].
        steps: number of steps for a constant reference (static); ``None`` to scan ``references``.
        **step_options: passed to ``step`` (integrator, substeps, limit settings).

    Returns:
        (final_state, (trajectory, taus)): ``trajectory`` as in ``rollout`` and ``taus`` (T, n)
        the commanded (unsaturated) efforts.
    """
    def body(s, reference):
        tau = controller(robot, s.q, s.qd, reference, params)
        s_next = step(robot, s, tau, dt, **step_options)
        return s_next, (s_next, tau)

    if steps is None:
        return jax.lax.scan(body, state, references)
    if not isinstance(steps, int) or steps < 1:
        raise ValueError(f"rollout_closed_loop: steps={steps!r}; expected a positive int or None")
    return jax.lax.scan(lambda s, _: body(s, references), state, None, length=steps)
