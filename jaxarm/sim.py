"""Stepping one arm: state, acceleration, step, rollouts (the batched simulator is ``jaxarm.simulator``).

All functions are pure and work per arm; batch them with ``jax.vmap`` over states
(``in_axes=(None, 0, 0)``) and, independently, over robots (``in_axes=(0, 0, 0)``).
The physics rules live in ``jaxarm.physics`` (one definition each) and the integrators in
``jaxarm.integrators``; this module composes them.

Physics per step (zero-order hold of ``tau`` over ``dt``, split into ``substeps``):

* **Effort saturation** -- the commanded ``tau`` is clipped to ``+-robot.effort_limit``
  (actuator saturation is part of the model; NaN commands are *not* hidden: they
  make the state non-finite and the arm is flagged).
* **Joint limits** -- a one-sided spring-damper acting only while a joint is past a
  limit, scaled by the joint's effective inertia so that one setting suits every joint:
  ``tau_lim_j = -m_j(q) (w^2 e_j + 2 zeta w de_j)`` with ``m_j = 1 / (D(q)^-1)_jj``, the
  inertia joint j's torque meets while every other joint is free to move, so a joint alone
  in contact oscillates at exactly ``w``. ``e_j`` is the penetration beyond the limit
  (signed into the limit), ``w = limit_frequency`` [rad/s] and ``zeta =
  limit_damping_ratio``. (Scaling by ``D_jj``, which is ``>= m_j``, made the contact up to
  ``sqrt(D_jj (D^-1)_jj)`` times stiffer than ``w``: up to 5.8x on the Panda, whose arm then
  diverged at the default step.) The penetration under a static load ``F`` is
  ``F / (m_j w^2)``. Explicit integrators need ``w h`` small (``h = dt / substeps``):
  semi-implicit Euler is stable on the contact for ``w h < 0.83``, RK4 for ``w h < 2.79``
  (``zeta = 1``); ``step`` and the simulator emit a ``StiffLimitWarning`` on the host when
  the step is beyond that (e.g. ``w = 300`` with Euler at ``h = 5 ms``).
* **Friction** -- viscous plus smoothed Coulomb, ``jaxarm.physics.friction``.
* **Non-finite states** -- if a step produces a non-finite ``q`` or ``qd`` the arm
  keeps its last finite state and ``state.diverged`` becomes (and stays) True, so a
  batch keeps running; nothing is raised inside traced code.

* **Velocity limits** (``velocity_limits``; on by default under ``"implicitfast"`` only) -- a
  one-sided damper beyond ``|qd_j| > robot.velocity_limit_j``, ``-m_j c (qd_j - clip(qd_j, -v_j, v_j))``
  (``jaxarm.physics.velocity_limit_torque``; rate ``c = velocity_limit_rate`` [1/s]). Dissipative.
* **Extra damping** (``damping=``, optional) -- ``-b_j qd_j`` per joint, e.g. a PD's derivative gain.

Integrators: ``"semi_implicit_euler"`` (symplectic Euler: ``qd += dt qdd; q += dt qd``),
``"rk4"`` (classical Runge-Kutta 4 on ``(q, qd)``); Hairer, Lubich & Wanner,
*Geometric Numerical Integration* (2006), ch. I and VI; and ``"implicitfast"``, velocity-implicit in
the velocity-dependent passive forces (``qd' = qd + h (D + h K)^-1 (rhs - bias)`` with ``K`` their
diagonal slope; Coriolis explicit), as MuJoCo's ``implicitfast`` (``jaxarm.integrators``).
"""

from __future__ import annotations

import dataclasses
import functools
import weakref

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl

from jaxarm import _fast, physics
from jaxarm._shapes import check_joint_vectors
from jaxarm.errors import ArgumentError
from jaxarm.dynamics import bias_force, gravity_vector, mass_matrix, require_nonsingular
from jaxarm.integrators import (IMPLICIT_INTEGRATORS, INTEGRATORS, STEPPERS, StiffLimitWarning, check_dt,
                                check_options, integrate, limit_step_amplification, velocity_limits_on,
                                warn_if_limits_unstable, warn_if_velocity_limits_unstable)
from jaxarm.robot import Robot
from jaxarm.structure import RobotStructure

__all__ = ["SimState", "init_state", "acceleration", "step", "rollout", "batched_rollout", "rollout_closed_loop",
           "INTEGRATORS", "StiffLimitWarning", "limit_step_amplification"]

DYNAMICS = ("fast", "reference")
# XLA:CPU compile options the simulator jits itself with (``jaxarm.Simulator`` passes them for you):
# lets LLVM reassociate and contract the large AD-generated fusions so it vectorises them.
# NaN/Inf are still honoured (XLA's honor_nans/honor_infs defaults), so divergence flags work.
FAST_MATH = {"xla_cpu_enable_fast_math": True}
DEFAULT_LIMIT_FREQUENCY = 300.0
DEFAULT_LIMIT_DAMPING_RATIO = 1.0
# Rate c [1/s] of the velocity-limit damper (jaxarm.physics.velocity_limit_torque): the excess over the
# limit decays as e' = -c e (by 1 / (1 + h c) per implicit step: 1/1251 at h = 1.25 ms, close to a clamp);
# against a constant load F a joint settles F / (m_j c) above its limit, i.e. its own acceleration a_j
# divided by c. Light wrists reach a_j ~ 2e5 rad/s^2 (UR5e joint 6: 28 N m on 1.3e-4 kg m^2), hence 1e6
# (docs/simulator.md, "Implicit integrator and velocity limits", measures 1e4, 1e5 and 1e6).
DEFAULT_VELOCITY_LIMIT_RATE = 1e6
# Refinements of the velocity-limit damper's branches within an implicit step: a joint whose solved velocity
# crosses its limit (pushed by the coupling to joints braked on theirs) joins the braked set and the step is
# solved again (an active-set iteration; each costs one more Cholesky factorisation of D + h K).
VELOCITY_LIMIT_REFINEMENTS = 1
_STEPPERS = STEPPERS  # kept for callers of the old name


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
        raise ArgumentError(f"init_state: q has shape {q.shape}; expected (..., {robot.dof}) for robot {robot.name!r}")
    qd = jnp.zeros_like(q) if qd is None else jnp.asarray(qd, dtype=q.dtype)
    if qd.shape != q.shape:
        raise ArgumentError(f"init_state: qd has shape {qd.shape}; expected {q.shape} like q")
    batch = q.shape[:-1]
    return SimState(q=q, qd=qd, t=jnp.full(batch, t, dtype=q.dtype), diverged=jnp.zeros(batch, dtype=bool))


def acceleration(robot: Robot, q: jax.Array, qd: jax.Array, tau: jax.Array, *,
                 limit_frequency: float = DEFAULT_LIMIT_FREQUENCY,
                 limit_damping_ratio: float = DEFAULT_LIMIT_DAMPING_RATIO,
                 dynamics: str = "reference", structure: RobotStructure | None = None) -> jax.Array:
    """(n,) joint accelerations under saturated ``tau``, joint-limit forces and friction.

    Args:
        q, qd: (n,) joint positions / velocities; tau: (n,) commanded effort [N m | N].
        dynamics: ``"reference"`` (default; ``jaxarm.dynamics``: arrays, energy route for C qd,
            ``cho_solve``) or ``"fast"`` (``jaxarm._fast``: per-joint rows, the same energy by
            AD, unrolled Cholesky). Tests tie them together to round-off.
        structure: with ``dynamics="fast"``, a ``RobotStructure`` whose structural constants are
            folded (``jaxarm.structure``); default: nothing folded.
    """
    check_joint_vectors("acceleration", robot, q=q, qd=qd, tau=tau)
    _check_dynamics("acceleration", dynamics, structure)
    require_nonsingular(robot)
    if dynamics == "reference":
        return _reference_acceleration(robot, q, qd, tau, limit_frequency, limit_damping_ratio)
    structure = _structure_for(robot, structure, "acceleration")
    rows = lambda x: tuple(x[j] for j in range(robot.dof))
    return jnp.stack(accel_rows(structure, robot, rows(q), rows(qd), rows(tau), limit_frequency,
                                limit_damping_ratio))


def _check_dynamics(caller, dynamics, structure):
    if dynamics not in DYNAMICS:
        raise ArgumentError(f"{caller}: dynamics={dynamics!r}; expected one of {list(DYNAMICS)}")
    if structure is not None and dynamics != "fast":
        raise ArgumentError(f"{caller}: structure= is used only by dynamics='fast'; got dynamics={dynamics!r}")
    if structure is not None and not isinstance(structure, RobotStructure):
        raise TypeError(f"{caller}: structure={structure!r}; expected a jaxarm.RobotStructure or None")


def _structure_for(robot, structure, caller, robot_axis=None):
    """The structure the fast route folds: ``structure`` if given (checked); else, for a concrete robot
    (called from Python, or closed over by the caller's jit), the robot's own structure -- the one a
    ``jaxarm.Simulator`` built for it folds, so both reach the same program --; for a traced robot
    nothing (``RobotStructure.generic``)."""
    if structure is None:
        if robot_axis is None and not _any_tracer(robot):
            return _own_structure(robot)
        return RobotStructure.generic(robot, robot_axis=robot_axis)
    structure.check(robot, caller, robot_axis=robot_axis)
    return structure


_OWN_STRUCTURES = {}  # id(robot) -> (weak reference to the robot, its RobotStructure): recorded once per robot


def _own_structure(robot):
    cached = _OWN_STRUCTURES.get(id(robot))
    if cached is not None and cached[0]() is robot:
        return cached[1]
    structure = RobotStructure.of(robot)
    try:
        if len(_OWN_STRUCTURES) >= 64:
            _OWN_STRUCTURES.clear()
        _OWN_STRUCTURES[id(robot)] = (weakref.ref(robot), structure)
    except TypeError:  # not weakly referenceable: not cached
        pass
    return structure


def _any_tracer(*trees) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(trees))


def _reference_acceleration(robot, q, qd, tau, limit_frequency, limit_damping_ratio, h=None, damping=None,
                            velocity_limits=False, velocity_limit_rate=None):
    """``D^-1 (rhs - bias)``; with a step ``h`` (the implicit integrators) ``(D + h K)^-1 (rhs - bias)``,
    ``K`` the diagonal velocity slope of the passive forces (``jaxarm.integrators``)."""
    D = mass_matrix(robot, q)
    factor = jsl.cho_factor(D, lower=True)
    # (D^-1)_jj as the squared column norms of L^-1 (one triangular solve), as _fast.inverse_diagonal
    inverse_of_factor = jsl.solve_triangular(factor[0], jnp.eye(robot.dof, dtype=D.dtype), lower=True)
    effective_inertia = 1.0 / jnp.sum(inverse_of_factor**2, axis=0)
    rhs = (physics.saturate(tau, robot.effort_limit)
           + physics.limit_torque(q, qd, robot.q_lower, robot.q_upper, effective_inertia, limit_frequency,
                                  limit_damping_ratio)
           - bias_force(robot, q, qd)
           - physics.friction(qd, robot.viscous, robot.coulomb, robot.coulomb_velocity))
    if damping is not None:
        rhs = rhs - damping * qd
    if h is None:
        if velocity_limits:
            rhs = rhs + physics.velocity_limit_torque(qd, robot.velocity_limit, effective_inertia, velocity_limit_rate)
        return jsl.cho_solve(factor, rhs)
    slope = (physics.friction_slope(qd, robot.viscous, robot.coulomb, robot.coulomb_velocity)
             + physics.limit_damping_slope(q, robot.q_lower, robot.q_upper, effective_inertia, limit_frequency,
                                           limit_damping_ratio))
    if damping is not None:
        slope = slope + damping
    solve = lambda k, f: jsl.cho_solve(jsl.cho_factor(D + jnp.diag(h * jnp.broadcast_to(k, qd.shape)), lower=True), f)
    if velocity_limits:  # on the branches of the velocity predicted without the damper, then refined
        vlim = robot.velocity_limit
        branch = lambda side: (rhs + physics.velocity_limit_branch_torque(qd, vlim, effective_inertia,
                                                                          velocity_limit_rate, side),
                               slope + physics.velocity_limit_slope(side, effective_inertia, velocity_limit_rate))
        side = jax.lax.stop_gradient(physics.velocity_limit_side(qd + h * jsl.cho_solve(factor, rhs), vlim))
        for _ in range(VELOCITY_LIMIT_REFINEMENTS):
            branch_rhs, branch_slope = branch(side)
            trial = solve(branch_slope, branch_rhs)
            side = jax.lax.stop_gradient(jnp.where(side != 0, side, physics.velocity_limit_side(qd + h * trial, vlim)))
        rhs, slope = branch(side)
    return solve(slope, rhs)


# ---- the row form: one arm as n-tuples of 0-d arrays (vmapped, each a (B,) row) ------------------
# Values and derivatives both from the fast row path. The derivative is the implicit-function rule of
# ``D(q) qdd + b(q, qd) = rhs(q, qd, tau, m(q))``:
#     d qdd = D^-1 (d rhs - d tau_id|qdd),   tau_id(q, qd, qdd) = D qdd + b  (``_fast.inverse_dynamics_rows``)
# with D's Cholesky factor reused, ``d tau_id`` one forward pass over the O(n) maximal-coordinates inverse
# dynamics, and the joint-limit contact's effective inertia ``m_j = 1 / (D^-1)_jj`` differentiated as
# ``d m_j = m_j^2 y_j^T dD y_j`` (``y_j = D^-1 e_j``; ``y^T dD y`` the derivative of ``2 T(q, y)``, vmapped
# over the limited joints). No derivative of D's columns, of the Cholesky factor or of the bias: the
# step's JVP (and, transposed, its VJP) costs a small multiple of the step and compiles as one. A
# robot with a telescoping link (no constant metric) is differentiated straight through the rows.
# Entries the structure folds are constants of the program: their derivatives are zero (build the
# Simulator with ``exclude=`` or ``specialise=False`` to differentiate them).
def _accel_rows_value(structure, robot, qs, vs, taus, limit_frequency, limit_damping_ratio, h, damping,
                      velocity_limit_rate, formulation, velocity_limits, with_factor=False):
    model = structure.view(robot)
    D, bias = _fast.dynamics_rows(model, qs, vs, formulation)
    L = _fast.cholesky_factor(D)
    # (D^-1)_jj only for joints that can touch a limit (a folded structure passes +-inf as numbers), or
    # for every joint under the velocity limits (their limits are traced values)
    limited = list(range(model.dof)) if velocity_limits else _limited_joints(model)
    inverse_diagonal = _fast.inverse_diagonal(L, limited)
    inertia = {j: 1.0 / inverse_diagonal[j] for j in limited}
    limits = _velocity_limit_rows(robot) if velocity_limits else None
    rhs = _rhs_rows(model, qs, vs, taus, inertia, limit_frequency, limit_damping_ratio, damping,
                    velocity_limit_rate, limits if h is None else None)
    forces = tuple(r - b for r, b in zip(rhs, bias))
    factor, sides = L, None
    if h is not None:  # the velocity-implicit step: (D + h K) qdd = rhs - bias
        def factor_for(sides_):
            slope = _slope_rows(model, qs, vs, inertia, limit_frequency, limit_damping_ratio, damping,
                                velocity_limit_rate, sides_)
            shifted = tuple(tuple(_add_rows(D[i][j], h * slope[i]) if i == j and not _is_zero(slope[i]) else D[i][j]
                                  for j in range(model.dof)) for i in range(model.dof))
            return _fast.cholesky_factor(shifted)

        def with_branches(sides_):
            return tuple(f + x for f, x in zip(forces, _branch_rows(vs, limits, inertia, velocity_limit_rate, sides_)))

        if limits is not None:  # the damper's branches: at the velocity predicted without it, then refined
            # computed once: without the barrier XLA re-evaluates the kinematics in each solve's fusions
            D, forces, inertia, L = jax.lax.optimization_barrier((D, forces, inertia, L))
            predicted = _fast.cholesky_solve_factored(L, forces)
            sides = tuple(jax.lax.stop_gradient(physics.velocity_limit_side(v + h * a, limit))
                          for v, a, limit in zip(vs, predicted, limits))
            for _ in range(VELOCITY_LIMIT_REFINEMENTS):
                trial = _fast.cholesky_solve_factored(factor_for(sides), with_branches(sides))
                sides = tuple(jax.lax.stop_gradient(jnp.where(side != 0, side,
                                                              physics.velocity_limit_side(v + h * a, limit)))
                              for side, v, a, limit in zip(sides, vs, trial, limits))
            forces = with_branches(sides)
        factor = factor_for(sides)
    qdd = _fast.cholesky_solve_factored(factor, forces)
    return (qdd, L, factor, inertia, sides) if with_factor else qdd


def _branch_rows(vs, limits, inertia, rate, sides):
    """The velocity-limit damper of each joint on the branch ``sides[j]`` (``physics.velocity_limit_branch_torque``)."""
    return tuple(physics.velocity_limit_branch_torque(v, limit, inertia[j], rate, side)
                 for j, (v, limit, side) in enumerate(zip(vs, limits, sides)))


def _is_zero(x) -> bool:
    return isinstance(x, (int, float)) and x == 0


def _add_rows(a, b):
    return b if _is_zero(a) else a + b


def _velocity_limit_rows(robot):
    """``robot.velocity_limit`` as an n-tuple of 0-d arrays (read from the robot: never folded)."""
    return tuple(robot.velocity_limit[j] for j in range(robot.dof))


def _limited_joints(model):
    return [j for j in range(model.dof) if physics.may_touch_limit(model.q_lower[j], model.q_upper[j])]


def _rhs_rows(model, qs, vs, taus, effective_inertia, limit_frequency, limit_damping_ratio, damping=None,
              velocity_limit_rate=None, velocity_limit=None):
    """Saturated effort + joint-limit contact - friction (+ velocity-limit damper - extra damping), per
    joint (``effective_inertia``: joint -> m_j; ``velocity_limit``: n-tuple, or None for no damper)."""
    rhs = []
    for j in range(model.dof):
        q, v = qs[j], vs[j]
        tau = physics.saturate(taus[j], model.effort_limit[j])
        contact = physics.limit_torque(q, v, model.q_lower[j], model.q_upper[j], effective_inertia.get(j),
                                       limit_frequency, limit_damping_ratio)
        friction = physics.friction(v, model.viscous[j], model.coulomb[j], model.coulomb_velocity)
        total = tau + contact - friction
        if velocity_limit is not None:
            total = total + physics.velocity_limit_torque(v, velocity_limit[j], effective_inertia[j],
                                                          velocity_limit_rate)
        if damping is not None:
            total = total - damping[j] * v
        rhs.append(total)
    return rhs


def _slope_rows(model, qs, vs, effective_inertia, limit_frequency, limit_damping_ratio, damping=None,
                velocity_limit_rate=None, sides=None):
    """The diagonal ``K_jj = d(friction + limit damper + velocity-limit damper + damping_j qd_j) / d qd_j``
    per joint (Python 0.0 where nothing depends on the velocity)."""
    slopes = []
    for j in range(model.dof):
        q, v = qs[j], vs[j]
        terms = [physics.friction_slope(v, model.viscous[j], model.coulomb[j], model.coulomb_velocity),
                 physics.limit_damping_slope(q, model.q_lower[j], model.q_upper[j], effective_inertia.get(j),
                                             limit_frequency, limit_damping_ratio)]
        if sides is not None:
            terms.append(physics.velocity_limit_slope(sides[j], effective_inertia[j], velocity_limit_rate))
        if damping is not None:
            terms.append(damping[j])
        total = 0.0
        for term in terms:
            total = _add_rows(total, term) if not _is_zero(term) else total
        slopes.append(total)
    return slopes


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 10, 11))
def _accel_rows(structure, robot, qs, vs, taus, limit_frequency, limit_damping_ratio, h, damping, velocity_limit_rate,
                formulation, velocity_limits):
    return _accel_rows_value(structure, robot, qs, vs, taus, limit_frequency, limit_damping_ratio, h, damping,
                             velocity_limit_rate, formulation, velocity_limits)


@_accel_rows.defjvp
def _accel_rows_jvp(structure, formulation, velocity_limits, primals, tangents):
    # The implicit-function rule of (D + h K) qdd = rhs - b, K = K(q, qd, m(q), damping) diagonal:
    #     d qdd = (D + h K)^-1 (d rhs - d tau_id|qdd - (h dK + dh K) qdd)
    # (h = None, the explicit integrators: K = 0 and the factor is D's).
    robot, qs, vs, taus, w, zeta, h, damping, rate = primals
    d_robot, d_qs, d_vs, d_taus, d_w, d_zeta, d_h, d_damping, d_rate = tangents
    if any(structure.telescoping or ()):
        value = lambda *args: _accel_rows_value(structure, *args, formulation, velocity_limits)
        return jax.jvp(value, primals, tangents)
    qdd, L, factor, inertia, sides = _accel_rows_value(structure, robot, qs, vs, taus, w, zeta, h, damping, rate,
                                                       formulation, velocity_limits, with_factor=True)
    n, dtype = len(qs), qs[0].dtype
    d_inertia = {}
    if inertia:
        limited = sorted(inertia)
        # y_j = D^-1 e_j, one column per limited joint, vmapped: one copy of the kinetic energy in the program
        columns = [_fast.cholesky_solve_factored(L, tuple(jnp.asarray(float(i == j), dtype) for i in range(n)))
                   for j in limited]
        ys = tuple(jnp.stack([jnp.asarray(c[i], dtype) for c in columns]) for i in range(n))
        two_t = lambda r, q, y: 2.0 * _fast.kinetic_energy_rows(structure.view(r), q, y)
        y_dD_y = jax.vmap(lambda y: jax.jvp(lambda r, q: two_t(r, q, y), (robot, qs), (d_robot, d_qs))[1])(ys)
        d_inertia = {j: inertia[j] ** 2 * y_dD_y[i] for i, j in enumerate(limited)}
    # the velocity limits: the plain damper under the explicit integrators, the branch one (sides fixed) here
    plain = (lambda r: _velocity_limit_rows(r)) if velocity_limits and h is None else (lambda r: None)

    def rhs(r, q, v, u, m, w_, z_, c_, k_):
        total = _rhs_rows(structure.view(r), q, v, u, m, w_, z_, c_, k_, plain(r))
        if sides is None:
            return total
        return [a + b for a, b in zip(total, _branch_rows(v, _velocity_limit_rows(r), m, k_, sides))]

    _, d_rhs = jax.jvp(rhs, (robot, qs, vs, taus, inertia, w, zeta, damping, rate),
                       (d_robot, d_qs, d_vs, d_taus, d_inertia, d_w, d_zeta, d_damping, d_rate))
    tau_id = lambda r, q, v: _fast.inverse_dynamics_rows(structure.view(r), q, v, qdd)
    _, d_tau_id = jax.jvp(tau_id, (robot, qs, vs), (d_robot, d_qs, d_vs))
    d_forces = [a - b for a, b in zip(d_rhs, d_tau_id)]
    if h is not None:
        slope = lambda r, q, v, m, w_, z_, c_, k_: [
            jnp.asarray(x, dtype) for x in _slope_rows(structure.view(r), q, v, m, w_, z_, c_, k_, sides)]
        k, d_k = jax.jvp(slope, (robot, qs, vs, inertia, w, zeta, damping, rate),
                         (d_robot, d_qs, d_vs, d_inertia, d_w, d_zeta, d_damping, d_rate))
        d_forces = [f - (h * dk + d_h * kk) * a for f, dk, kk, a in zip(d_forces, d_k, k, qdd)]
    return qdd, _fast.cholesky_solve_factored(factor, tuple(d_forces))


def accel_rows(structure, robot, qs, vs, taus, limit_frequency, limit_damping_ratio, formulation=None, *, h=None,
               damping=None, velocity_limits=False, velocity_limit_rate=None):
    """``acceleration(..., dynamics="fast")`` of one arm on n-tuples of 0-d arrays (``formulation``: one
    of ``jaxarm._fast.FORMULATIONS``, default ``_fast.FORMULATION``; for benchmarks). With a step ``h``
    the velocity-implicit ``(D + h K)^-1 (rhs - bias)`` (``jaxarm.integrators``); ``damping``: n-tuple of
    extra per-joint damping [N m s/rad | N s/m] or None; ``velocity_limits``: add the velocity-limit damper."""
    if velocity_limits and velocity_limit_rate is None:
        velocity_limit_rate = DEFAULT_VELOCITY_LIMIT_RATE
    return _accel_rows(structure, robot, tuple(qs), tuple(vs), tuple(taus), limit_frequency, limit_damping_ratio, h,
                       None if damping is None else tuple(damping), velocity_limit_rate if velocity_limits else None,
                       formulation, bool(velocity_limits))


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def joint_inertia_and_gravity(structure, robot, q):
    """((n,) diag D(q), (n,) g(q)) of one arm by the row path with ``structure`` folded (the PD action
    mode's two terms, from one pass of the kinematics). Derivatives from the row path too, each term
    by an O(n) pass: ``D_jj = 2 T(q, e_j)`` (vmapped over j) and ``g = tau_id(q, 0, 0)``; a telescoping
    link straight through the rows (tested against the reference)."""
    return _fast.joint_inertia_and_gravity(structure.view(robot), q)


@joint_inertia_and_gravity.defjvp
def _joint_inertia_and_gravity_jvp(structure, primals, tangents):
    robot, q = primals
    primal = joint_inertia_and_gravity(structure, robot, q)
    if any(structure.telescoping or ()):
        _, tangent = jax.jvp(lambda r, q_: _fast.joint_inertia_and_gravity(structure.view(r), q_), primals, tangents)
        return primal, tangent
    n = structure.dof
    rows = lambda x: tuple(x[j] for j in range(n))
    eye = jnp.eye(n, dtype=q.dtype)
    diagonal = lambda r, q_: jax.vmap(lambda e: 2.0 * _fast.kinetic_energy_rows(structure.view(r), rows(q_), rows(e)))(eye)
    zeros = tuple(jnp.zeros_like(q[0]) for _ in range(n))
    gravity = lambda r, q_: jnp.stack([jnp.asarray(x, q.dtype) for x in
                                       _fast.inverse_dynamics_rows(structure.view(r), rows(q_), zeros, zeros)])
    _, tangent = jax.jvp(lambda r, q_: (diagonal(r, q_), gravity(r, q_)), primals, tangents)
    return primal, tangent


def step_rows(structure, robot, qs, vs, t, diverged, taus, dt, limit_frequency, limit_damping_ratio, integrator,
              substeps, formulation=None, *, damping=None, velocity_limits=None,
              velocity_limit_rate=DEFAULT_VELOCITY_LIMIT_RATE):
    """``step(..., dynamics="fast")`` of one arm on n-tuples of 0-d arrays: (qs', vs', t', diverged').
    ``damping``: None or an n-tuple of 0-d arrays; ``velocity_limits``: as for ``step``."""
    on = velocity_limits_on(integrator, velocity_limits)
    options = dict(damping=damping, velocity_limits=on, velocity_limit_rate=velocity_limit_rate if on else None)
    accel = lambda q_, v_, h=None: accel_rows(structure, robot, q_, v_, taus, limit_frequency, limit_damping_ratio,
                                              formulation, h=h, **options)
    q_new, v_new = integrate(integrator, accel, tuple(qs), tuple(vs), dt / substeps, substeps)
    (q_new, v_new), diverged = physics.guard_divergence((q_new, v_new), (tuple(qs), tuple(vs)), diverged)
    return q_new, v_new, t + dt, diverged


def step(robot: Robot, state: SimState, tau: jax.Array, dt: float, *,
         integrator: str = "semi_implicit_euler", substeps: int = 1,
         limit_frequency: float = DEFAULT_LIMIT_FREQUENCY,
         limit_damping_ratio: float = DEFAULT_LIMIT_DAMPING_RATIO,
         dynamics: str = "reference", structure: RobotStructure | None = None,
         velocity_limits: bool | None = None, velocity_limit_rate: float = DEFAULT_VELOCITY_LIMIT_RATE,
         damping: jax.Array | None = None) -> SimState:
    """Advance one arm by ``dt`` seconds with ``tau`` held constant.

    Args:
        robot: the model (traced; batch it with vmap for per-arm parameters).
        state: the arm's state.
        tau: (n,) commanded joint efforts [N m | N]; lists and integer arrays are converted to the
            robot's float dtype (as are ``state.q``/``state.qd``), float16 is refused (``ValueError``).
        dt: step length [s]; ``substeps`` integrator steps of ``dt / substeps`` are taken. A concrete dt
            that is not finite and > 0 raises ``ValueError`` naming it; a traced one is not checked.
        integrator: one of ``INTEGRATORS`` (static): ``"semi_implicit_euler"``, ``"rk4"`` or
            ``"implicitfast"`` (velocity-implicit in friction, the limit and velocity-limit dampers and
            ``damping``; Coriolis explicit, as MuJoCo's; ``jaxarm.integrators``).
        substeps: integrator steps per call (static).
        velocity_limits: enforce ``robot.velocity_limit`` with the one-sided damper of
            ``jaxarm.physics.velocity_limit_torque`` (static). ``None`` (default): on under
            ``"implicitfast"``, off under the explicit integrators (whose results stay as they were;
            switched on there, a ``StiffLimitWarning`` says when ``h c`` is beyond their stability).
            Joints with an infinite limit are never braked.
        velocity_limit_rate: the damper's rate ``c`` [1/s] (traced; default ``DEFAULT_VELOCITY_LIMIT_RATE``).
        damping: (n,) extra joint damping ``b_j >= 0`` [N m s/rad | N s/m] or None: the force ``-b_j qd_j``
            is added after the effort saturation (it is not clipped to ``effort_limit``) and, under
            ``"implicitfast"``, integrated implicitly (``b_j`` enters ``K``). For the derivative gain of
            a joint PD: pass ``kd`` here and leave ``-kd qd`` out of ``tau``, and a stiff ``kd`` stays
            stable at any step (traced; explicit under the other integrators).
        dynamics: ``"reference"`` (default) or ``"fast"``; see ``acceleration``.
        structure: with ``dynamics="fast"``, the ``RobotStructure`` to fold (see ``jaxarm.Simulator``,
            which builds one for you); a concrete robot that does not fit it raises
            ``StructureMismatchError``, a traced one is flagged (diverged, NaN state).

    Returns:
        The next state; ``diverged`` is set (and the last finite state kept) if it became non-finite.
        NaN or infinite inputs (state, efforts, parameters, a traced dt) are not raised inside traced
        code: they make the step non-finite, so the arm keeps its last finite state and is flagged
        (sticky), and the rest of a batch runs on.
    """
    check_options("step", integrator, substeps, velocity_limits)
    check_dt("step", dt)
    tau = _float_input("step", "tau", tau, robot)
    if damping is not None:
        damping = _float_input("step", "damping", damping, robot)
        check_joint_vectors("step", robot, damping=damping)
    state = dataclasses.replace(state, q=_float_input("step", "state.q", state.q, robot),
                                qd=_float_input("step", "state.qd", state.qd, robot))
    check_joint_vectors("step", robot, **{"state.q": state.q, "state.qd": state.qd, "tau": tau})
    _check_dynamics("step", dynamics, structure)
    warn_if_limits_unstable("step", robot, integrator, dt, substeps, limit_frequency, limit_damping_ratio)
    warn_if_velocity_limits_unstable("step", robot, integrator, dt, substeps, velocity_limits, velocity_limit_rate)
    if dynamics == "fast":  # the row form; stacked once, at the end
        require_nonsingular(robot)
        checked = _structure_for(robot, structure, "step")
        n = robot.dof
        q, qd, t, diverged = step_rows(checked, robot, tuple(state.q[j] for j in range(n)),
                                       tuple(state.qd[j] for j in range(n)), state.t, state.diverged,
                                       tuple(tau[j] for j in range(n)), dt, limit_frequency,
                                       limit_damping_ratio, integrator, substeps,
                                       damping=None if damping is None else tuple(damping[j] for j in range(n)),
                                       velocity_limits=velocity_limits, velocity_limit_rate=velocity_limit_rate)
        q, qd = jnp.stack(q), jnp.stack(qd)
        if structure is not None:
            q, qd, diverged = flag_mismatch(structure.matches(robot), q, qd, diverged)
        return SimState(q=q, qd=qd, t=t, diverged=diverged)
    on = velocity_limits_on(integrator, velocity_limits)
    accel = lambda q_, qd_, h=None: _reference_acceleration(robot, q_, qd_, tau, limit_frequency, limit_damping_ratio,
                                                            h, damping, on, velocity_limit_rate if on else None)
    require_nonsingular(robot)
    q, qd = integrate(integrator, accel, state.q, state.qd, dt / substeps, substeps)
    (q, qd), diverged = physics.guard_divergence((q, qd), (state.q, state.qd), state.diverged)
    return SimState(q=q, qd=qd, t=state.t + dt, diverged=diverged)


def _float_input(caller, name, x, robot):
    """``x`` as an array of the robot's float dtype where it is a list, a Python number or an integer/bool
    array; a float array is kept as is (float32 and float64 mix as JAX promotes them). Raises
    ``ValueError`` naming ``name`` for float16/bfloat16 (too coarse for the dynamics: its 3 decimal
    digits are lost in one step's ``D^-1``)."""
    dtype = getattr(x, "dtype", None)
    if dtype is not None and jnp.issubdtype(dtype, jnp.floating):
        if jnp.dtype(dtype).itemsize < 4:
            raise ArgumentError(f"{caller}: {name} has dtype {jnp.dtype(dtype).name}; expected float32 or float64")
        return x
    return jnp.asarray(x, dtype=robot.mass.dtype)


def flag_mismatch(ok, q, qd, diverged):
    """Where ``ok`` is False (a traced robot that does not fit the structure): NaN state, diverged."""
    nan = jnp.asarray(jnp.nan, q.dtype)
    return jnp.where(ok, q, nan), jnp.where(ok, qd, nan), diverged | ~ok


def rollout(robot: Robot, state: SimState, taus: jax.Array, dt: float, **step_options):
    """Open-loop rollout with ``lax.scan``.

    Args:
        taus: (T, n) efforts, one row per step.
        **step_options: passed to ``step`` (integrator, substeps, limit settings, dynamics, structure).

    Returns:
        (final_state, trajectory) where ``trajectory`` is a ``SimState`` with a leading
        (T,) axis holding the state *after* each step.
    """
    check_dt("rollout", dt)
    taus = _float_input("rollout", "taus", taus, robot)
    if jnp.ndim(taus) != 2 or jnp.shape(taus)[1] != robot.dof:
        raise ArgumentError(f"rollout: taus has shape {jnp.shape(taus)}; expected (T, {robot.dof}), one row of "
                         f"efforts per step for robot {robot.name!r} (use jax.vmap or batched_rollout for a batch)")

    def body(s, tau):
        s_next = step(robot, s, tau, dt, **step_options)
        return s_next, s_next

    return jax.lax.scan(body, state, taus)


def batched_rollout(robot: Robot, states: SimState, taus: jax.Array, dt: float, *, robot_axis: int | None = None,
                    keep_trajectory: bool = True, integrator: str = "semi_implicit_euler", substeps: int = 1,
                    limit_frequency: float = DEFAULT_LIMIT_FREQUENCY,
                    limit_damping_ratio: float = DEFAULT_LIMIT_DAMPING_RATIO, dynamics: str = "fast",
                    velocity_limits: bool | None = None, velocity_limit_rate: float = DEFAULT_VELOCITY_LIMIT_RATE):
    """A batch of arms stepped open loop: the program of a ``jaxarm.Simulator`` built for the robot.

    Equals ``jax.vmap(rollout, in_axes=(robot_axis, 0, 1))`` and ``Simulator(robot).rollout`` (tested).
    A concrete robot (one parameter set, called from Python or closed over by your jit) runs the
    program of ``jaxarm.Simulator(robot)``: its structure folded (``jaxarm.structure``), the simulator
    kept for the robot object, so a second call compiles nothing. A traced robot (an argument of your
    jit or grad) or per-arm robots (``robot_axis=0``) run the fast row path with every value read at
    call time (``RobotStructure.generic``). The same program
    runs at top level (jitted with the simulator's compiler options) and inside your ``jit``,
    ``grad`` or ``vmap`` (inlined into your program, compiled with your options; see
    ``Simulator.jit``). ``dynamics="reference"`` runs ``vmap(rollout)`` of the reference dynamics.

    Args:
        robot: the model; with ``robot_axis=0`` its array fields carry a leading (B,) axis (one
            parameter set per arm).
        states: ``SimState`` with q, qd (B, n), t and diverged (B,).
        taus: (T, B, n) efforts, one (B, n) slab per step [N m | N].
        dt: step length [s] (traced: changing it does not recompile).
        keep_trajectory: return the (B, T, ...) trajectory; ``False`` returns ``None`` in its place.
        integrator, substeps, limit_frequency, limit_damping_ratio, velocity_limits, velocity_limit_rate: as
            for ``step``.

    Returns:
        (final_states, trajectory) with trajectory q, qd (B, T, n) and t, diverged (B, T), as from
        ``jax.vmap(rollout)``.
    """
    from jaxarm.simulator import Simulator

    check_dt("batched_rollout", dt)
    if dynamics not in DYNAMICS:
        raise ArgumentError(f"batched_rollout: dynamics={dynamics!r}; expected one of {list(DYNAMICS)}")
    warn_if_limits_unstable("batched_rollout", robot, integrator, dt, substeps, limit_frequency,
                            limit_damping_ratio)
    options = dict(integrator=integrator, substeps=substeps, limit_frequency=limit_frequency,
                   limit_damping_ratio=limit_damping_ratio, dynamics=dynamics, velocity_limits=velocity_limits,
                   velocity_limit_rate=velocity_limit_rate)
    if dynamics == "fast" and robot_axis is None and not _any_tracer(robot):
        key = (id(robot), tuple(sorted(options.items())))
        cached = _BATCHED_SIMULATORS.get(key)
        if cached is not None and cached[0]() is robot:
            simulator = cached[1]
        else:
            simulator = Simulator(robot, **options, _caller="batched_rollout")
            try:
                if len(_BATCHED_SIMULATORS) >= 64:
                    _BATCHED_SIMULATORS.clear()
                _BATCHED_SIMULATORS[key] = (weakref.ref(robot), simulator)
            except TypeError:
                pass
    else:
        simulator = Simulator(robot, **options, specialise=False, _caller="batched_rollout", _robot_axis=robot_axis)
    return simulator.rollout(robot, states, taus, dt=dt, robot_axis=robot_axis, keep_trajectory=keep_trajectory,
                             _caller="batched_rollout")


_BATCHED_SIMULATORS = {}  # (id(robot), options) -> (weak reference to the robot, its Simulator)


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
        raise ArgumentError(f"rollout_closed_loop: steps={steps!r}; expected a positive int or None")
    return jax.lax.scan(lambda s, _: body(s, references), state, None, length=steps)
