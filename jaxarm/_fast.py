"""Fast equations of motion: the same Lagrangian, written as tuples of scalars (rows) for XLA:CPU.

``jaxarm.dynamics`` is the reference: arrays, ``jacfwd`` tensors, Christoffel symbols.
Under ``vmap`` its 3x3/4x4 products become many tiny batched dots and transposes, which
XLA:CPU runs at ~1 % of peak (issue 3). Here every quantity of one arm is a Python tuple
of 0-d arrays, so a vmapped batch turns every operation into one elementwise op over the
batch, which XLA fuses and LLVM vectorises. Nothing is typed in by hand; the terms come
from automatic differentiation of the kinematics and the kinetic energy:

* forward kinematics from ``jaxarm.kinematics.joint_transform_rows`` (the one joint model) with
  the polynomial ``_sincos`` (whose derivative reuses the primal values instead of calling
  cos/sin again);
* COM and rotation Jacobian columns ``dp_ck/dq_j``, ``dR_k/dq_j`` by ``jax.jvp`` of the
  kinematics in ``q_j`` alone (other joints closed over, so JAX's symbolic zeros skip
  the links before j);
* ``D = d^2 T / d qd^2 = sum_k m_k Jv_k^T Jv_k + Jw_k^T I_k Jw_k + diag(armature)``, the
  Hessian of the kinetic energy of the reference module written out for T quadratic in qd;
* ``C(q, qd) qd + g(q)`` in one of three formulations (``FORMULATIONS``; docs/simulator.md measures
  each): ``"maximal"`` (default) -- the Euler-Lagrange equations in the links' maximal coordinates
  ``x = (c_k, R_k)``, where the kinetic energy has a constant metric, so that
  ``tau_j = sum_k m_k <dc_k/dq_j, c_k'' - g> + <dR_k/dq_j, R_k'' Sigma_k>`` with ``x''`` from one
  forward-over-forward ``jax.jvp`` of the kinematics along ``qd`` (forward mode only; a robot with a
  telescoping link uses ``"linearize"``); ``"linearize"`` -- ``D_dot qd - dL/dq`` from one
  ``jax.linearize`` of ``q -> (D(q), V(q))`` (``D_dot = dD[qd]``) and its ``jax.linear_transpose`` with
  cotangent ``(1/2 qd qd^T, -1)``; ``"lagrangian"`` -- forward-over-reverse AD of the row Lagrangian
  with velocity-propagated kinematics;
* an unrolled Cholesky factorisation and two triangular solves.

The robot's entries are read through a ``jaxarm.structure.RobotRows`` view: entries a
``RobotStructure`` folds are Python numbers, which the row products (``kinematics._mul``/``_add``)
skip, and which ``_Split`` keeps out of ``jax.jvp``/``jax.linearize`` so they stay Python numbers
(XLA does not fold ``0 * x`` in floating point). A plain ``Robot`` is read with nothing folded.

``tests/test_fast_paths.py`` ties every function here to ``jaxarm.dynamics``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxarm.kinematics import IDENTITY_ROWS, _add, _mul, compose_rows, joint_transform_rows, rotate_rows
from jaxarm.robot import Robot
from jaxarm.structure import RobotRows, RobotStructure

__all__ = ["mass_matrix", "gravity_vector", "coriolis_force", "bias_force", "dynamics_rows", "cholesky_solve"]


_HALF_PI = 1.5707963267948966
# Taylor coefficients of sin and cos on [-pi/4, pi/4]: the truncation error of the float64
# series (to r^15 / r^16) is below (pi/4)^17 / 17! = 4.7e-17; float32 keeps the first four terms
# (error (pi/4)^9 / 9! = 3.1e-7, about 2.6 float32 ulps at 1).
_SIN_TAYLOR = tuple((-1) ** k / float(math.factorial(2 * k + 1)) for k in range(8))
_COS_TAYLOR = tuple((-1) ** k / float(math.factorial(2 * k)) for k in range(9))


def _horner(coefficients, r2):
    total = coefficients[-1]
    for c in reversed(coefficients[:-1]):
        total = total * r2 + c
    return total


@jax.custom_jvp
def _sincos(x):
    """(sin x, cos x) from one range reduction and two polynomials.

    XLA:CPU lowers ``jnp.sin``/``jnp.cos`` to scalar library calls that LLVM cannot vectorise
    and that XLA recomputes in every fusion consuming them; this is plain arithmetic, so it
    vectorises. Reduction ``x = k pi/2 + r`` with ``|r| <= pi/4`` and the quadrant from ``k mod 4``
    (Cody & Waite 1980, ch. 8). The absolute error of ``r`` grows as ``|k|`` times the rounding of
    pi/2 (6e-17 in float64, 4e-8 in float32), i.e. it stays at round-off for joint angles.
    """
    k = jnp.round(x * (1.0 / _HALF_PI))
    r = x - k * _HALF_PI
    r2 = r * r
    terms = 8 if jnp.finfo(x.dtype).bits > 32 else 4
    s = r * _horner(_SIN_TAYLOR[:terms], r2)
    c = _horner(_COS_TAYLOR[:terms + 1], r2)
    quadrant = k - 4.0 * jnp.floor(k * 0.25)  # 0, 1, 2, 3
    odd = (quadrant == 1.0) | (quadrant == 3.0)
    sin_x = jnp.where(odd, c, s)
    cos_x = jnp.where(odd, s, c)
    sin_x = jnp.where(quadrant >= 2.0, -sin_x, sin_x)
    cos_x = jnp.where((quadrant == 1.0) | (quadrant == 2.0), -cos_x, cos_x)
    return sin_x, cos_x


@_sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = _sincos(x)
    return (s, c), (c * dx, -s * dx)


def _exact_sincos(x):
    """(sin x, cos x) of a Python number: exact 0/+-1 at multiples of pi/2 (the structural DH
    angles of ``jaxarm.structure``), ``math.sin``/``math.cos`` otherwise."""
    k = round(x / _HALF_PI)
    if abs(x - k * _HALF_PI) <= 1e-12 * max(1.0, abs(x)):
        return ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))[k % 4]
    return math.sin(x), math.cos(x)


def _sincos_rows(x):
    """The row path's sincos: Python constants stay constants, traced values use ``_sincos``."""
    if _is_number(x):
        return _exact_sincos(float(x))
    return _sincos(x)


def _is_number(x):
    return isinstance(x, (int, float))


def _neg(x):
    return -x  # a Python 0.0 stays a Python number


def _sum(terms):
    return _add(*terms)


def _dot(a, b):
    return _sum([_mul(x, y) for x, y in zip(a, b)])


class _Split:
    """Wrap ``f`` so that only its traced output leaves go through ``jax.jvp``/``linearize``.

    Output leaves that are Python numbers are structural constants (zero tangent); keeping them out
    of the AD keeps them Python numbers, so the products downstream still skip them.
    """

    def __init__(self, f):
        self.f, self.tree, self.constants = f, None, None

    def __call__(self, *args):
        leaves, self.tree = jax.tree.flatten(self.f(*args))
        self.constants = [leaf if _is_number(leaf) else None for leaf in leaves]
        return [leaf for leaf in leaves if not _is_number(leaf)]

    def rebuild(self, traced, constant_value=None):
        traced = iter(traced)
        leaves = [next(traced) if c is None else (c if constant_value is None else constant_value)
                  for c in self.constants]
        return jax.tree.unflatten(self.tree, leaves)

    def traced_only(self, tree):
        leaves = jax.tree.leaves(tree)
        return [leaf for leaf, c in zip(leaves, self.constants) if c is None]


def _model(robot):
    """The entries the row path reads: a ``RobotRows`` view as is; a ``Robot`` with nothing folded."""
    if isinstance(robot, RobotRows):
        return robot
    return RobotStructure.generic(robot).view(robot)


def _chain(model, qs, start: int, rot, pos):
    """From frame ``start`` (base-frame R, p): rotations and COMs of links ``start..n-1``, and
    the frame each of those links' joints moves relative to."""
    rotations, coms, frames = [], [], []
    for i in range(start, model.dof):
        frames.append((rot, pos))
        rot, pos = compose_rows((rot, pos), joint_transform_rows(model, i, qs[i], _sincos_rows))
        com_local = tuple(model.com[i, k] for k in range(3))
        if model.telescoping and model.telescoping[i]:
            com_local = tuple(_add(c, _mul(qs[i], model.com_per_q[i, k])) for k, c in enumerate(com_local))
        coms.append(tuple(_add(p, o) for p, o in zip(rotate_rows(rot, com_local), pos)))
        rotations.append(rot)
    return rotations, coms, frames


def _kinematics_and_jacobians(model, qs):
    """Link rotations, COMs and, per joint j, the tangents (dR_k/dq_j, dp_ck/dq_j) for k >= j."""
    rotations, coms, frames = _chain(model, qs, 0, *IDENTITY_ROWS)
    columns = []
    for j in range(model.dof):
        tail = _Split(lambda qj, j=j: _chain(model, qs[:j] + (qj,) + qs[j + 1:], j, *frames[j])[:2])
        _, tangent = jax.jvp(tail, (qs[j],), (jnp.ones_like(qs[j]),))
        columns.append(tail.rebuild(tangent, constant_value=0.0))  # (dR list, dp list) for links j..n-1
    return rotations, coms, columns


def _inertia(model, k: int, qs):
    inertia = tuple(model.inertia[k, r, c] for r in range(3) for c in range(3))
    if model.telescoping and model.telescoping[k]:
        q2 = qs[k] ** 2
        inertia = tuple(_add(x, _mul(q2, model.inertia_per_q2[k, r, c]))
                        for x, (r, c) in zip(inertia, [(r, c) for r in range(3) for c in range(3)]))
    return inertia


def _mass_matrix_scalars(model, qs, with_columns=False):
    """D(q) as an n x n nested tuple, the COM Jacobian columns reused by g, and V(q) (and, with
    ``with_columns``, the Jacobian columns ``(dR_k/dq_j, dc_k/dq_j)``)."""
    n = model.dof
    rotations, coms, columns = _kinematics_and_jacobians(model, qs)
    # Jv[k][j] (3-tuple) and body-frame Jw[k][j] = vee(R_k^T dR_k/dq_j), for k >= j.
    jv = [[None] * n for _ in range(n)]
    jw = [[None] * n for _ in range(n)]
    for j in range(n):
        d_rot, d_com = columns[j]
        for k in range(j, n):
            R, dR = rotations[k], d_rot[k - j]
            jv[k][j] = d_com[k - j]
            jw[k][j] = (_sum([_mul(R[3 * m + 2], dR[3 * m + 1]) for m in range(3)]),
                        _sum([_mul(R[3 * m], dR[3 * m + 2]) for m in range(3)]),
                        _sum([_mul(R[3 * m + 1], dR[3 * m]) for m in range(3)]))
    inertias = [_inertia(model, k, qs) for k in range(n)]
    inertia_jw = [[_matvec(inertias[k], jw[k][b]) if k >= b else None for b in range(n)] for k in range(n)]
    D = [[None] * n for _ in range(n)]
    for a in range(n):
        for b in range(a, n):
            terms = [model.armature[a]] if a == b else []
            for k in range(b, n):  # link k moves with joints a and b only if k >= max(a, b)
                terms.append(_mul(model.mass[k], _dot(jv[k][a], jv[k][b])))
                terms.append(_dot(jw[k][a], inertia_jw[k][b]))
            D[a][b] = D[b][a] = _sum(terms)
    g = tuple(model.gravity[i] for i in range(3))
    V = _neg(_sum([_mul(model.mass[k], _dot(g, coms[k])) for k in range(n)]))
    if with_columns:
        return tuple(tuple(row) for row in D), jv, V, columns
    return tuple(tuple(row) for row in D), jv, V


def _matvec(a, v):
    return tuple(_sum([_mul(a[3 * r + c], v[c]) for c in range(3)]) for r in range(3))


def _gravity_scalars(model, jv):
    n = model.dof
    g = tuple(model.gravity[i] for i in range(3))
    return tuple(_neg(_sum([_mul(model.mass[k], _dot(g, jv[k][j])) for k in range(j, n)])) for j in range(n))


def _euler_lagrange_scalars(robot, qs, vs, gravity: bool = True):
    """D(q) and the bias ``C(q, qd) qd + g(q) = D_dot qd - dL/dq`` (Euler-Lagrange with qdd = 0).

    One ``jax.linearize`` of ``q -> (D(q), V(q))`` gives ``D_dot = dD[qd]``; the transpose of the
    same linear map with cotangent ``(1/2 qd qd^T, -1)`` gives ``d(T - V)/dq`` in one reverse pass.
    ``robot`` is a ``Robot`` (nothing folded) or a ``RobotRows`` view of a ``RobotStructure``.
    """
    model = _model(robot)
    n = model.dof
    energy = _Split(lambda qs_: _mass_matrix_scalars(model, qs_)[::2])
    outputs, lin = jax.linearize(energy, qs)
    D, V = energy.rebuild(outputs)
    d_dot, _ = energy.rebuild(lin(vs), constant_value=0.0)
    d_dot_qd = [_sum([_mul(d_dot[a][b], vs[b]) for b in range(n)]) for a in range(n)]
    half = tuple(tuple(0.5 * vs[a] * vs[b] for b in range(n)) for a in range(n))
    potential_ct = -jnp.ones_like(qs[0]) if gravity else jnp.zeros_like(qs[0])
    cotangent = energy.traced_only((half, potential_ct))
    (dL_dq,) = jax.linear_transpose(lin, qs)(cotangent)
    return D, tuple(_add(d_dot_qd[k], _neg(dL_dq[k])) for k in range(n))


def _kinetic_terms(model, qs, vs):
    """The terms of T (list) and the link COMs of one arm in rows: link velocities from ``jax.jvp``
    of the kinematics along ``qd`` (velocity propagation, O(n)), ``T = sum_k 1/2 m_k |c_k'|^2 +
    1/2 w_k^T I_k w_k + 1/2 sum_j armature_j qd_j^2`` with ``w_k = vee(R_k^T R_k')`` in link frame k
    (the energy of ``jaxarm.dynamics.kinetic_energy``, written for rows)."""
    n = model.dof
    chain = _Split(lambda qs_: _chain(model, qs_, 0, *IDENTITY_ROWS)[:2])
    primal, tangent = jax.jvp(chain, (qs,), (vs,))
    (rotations, coms), (rotations_dot, coms_dot) = chain.rebuild(primal), chain.rebuild(tangent, 0.0)
    terms = []
    for k in range(n):
        R, dR = rotations[k], rotations_dot[k]
        w = (_sum([_mul(R[3 * m + 2], dR[3 * m + 1]) for m in range(3)]),
             _sum([_mul(R[3 * m], dR[3 * m + 2]) for m in range(3)]),
             _sum([_mul(R[3 * m + 1], dR[3 * m]) for m in range(3)]))
        terms.append(_mul(0.5, _mul(model.mass[k], _dot(coms_dot[k], coms_dot[k]))))
        terms.append(_mul(0.5, _dot(w, _matvec(_inertia(model, k, qs), w))))
        terms.append(_mul(0.5, _mul(model.armature[k], _mul(vs[k], vs[k]))))
    return terms, coms


def kinetic_energy_rows(model, qs, vs):
    """T(q, qd) of one arm in rows (``_kinetic_terms``); ``2 T(q, y) = y^T D(q) y``."""
    total = _sum(_kinetic_terms(model, qs, vs)[0])
    return total if not _is_number(total) else jnp.asarray(total, qs[0].dtype)


def _lagrangian_rows(model, qs, vs):
    """L = T - V of one arm in rows (``_kinetic_terms``)."""
    n = model.dof
    terms, coms = _kinetic_terms(model, qs, vs)
    g = tuple(model.gravity[i] for i in range(3))
    terms += [_mul(model.mass[k], _dot(g, coms[k])) for k in range(n)]  # -V
    total = _sum(terms)
    return total if not _is_number(total) else jnp.asarray(total, qs[0].dtype)


def _bias_by_lagrangian_ad(model, qs, vs):
    """``C(q, qd) qd + g(q) = d/dt (dL/dqd) - dL/dq`` at ``qdd = 0``: one reverse pass of the row
    Lagrangian gives ``(dL/dq, dL/dqd)``, one forward pass of that along ``q' = qd`` gives
    ``d/dt dL/dqd = (d^2 L / dqd dq) qd`` (forward over reverse; no D(q) derivative, no Christoffel
    tensor: O(n) passes over the O(n) kinematics)."""
    n = model.dof
    gradient = lambda qs_: jax.grad(lambda q_, v_: _lagrangian_rows(model, q_, v_), argnums=(0, 1))(qs_, vs)
    (dl_dq, _), (_, dp_dt) = jax.jvp(gradient, (qs,), (vs,))
    return tuple(dp_dt[k] - dl_dq[k] for k in range(n))


def _second_moment(model, k: int, qs):
    """``Sigma_k = int r r^T dm = 1/2 tr(I_k) 1 - I_k`` (link frame k, about the COM) as a 9-tuple, so
    that the link's rotational kinetic energy is ``1/2 <R_k' Sigma_k, R_k'>_F``."""
    inertia = _inertia(model, k, qs)
    # the symmetric part (I is symmetric; so its derivative, as the energy's, is symmetric too)
    inertia = tuple(inertia[i] if i in (0, 4, 8) else _mul(0.5, _add(inertia[i], inertia[3 * (i % 3) + i // 3]))
                    for i in range(9))
    half_trace = _mul(0.5, _sum([inertia[0], inertia[4], inertia[8]]))
    return tuple(_add(half_trace, _neg(inertia[i])) if i in (0, 4, 8) else _neg(inertia[i]) for i in range(9))


def _bias_in_maximal_coordinates(model, qs, vs, columns):
    """``C(q, qd) qd + g(q)`` from the Euler-Lagrange equations in maximal coordinates.

    In the coordinates ``x = (c_k, R_k)`` of every link (COM and rotation, functions of q) the
    Lagrangian has a constant metric: ``T = sum_k 1/2 m_k |c_k'|^2 + 1/2 <R_k' Sigma_k, R_k'>_F
    (+ 1/2 armature qd^2)``, ``V = -sum_k m_k g . c_k``. With ``x' = J qd`` and ``dx'/dq_j = d/dt dx/dq_j``
    (symmetry of second derivatives) the two ``J'``-terms of ``d/dt dT/dqd - dT/dq`` cancel, leaving

        ``tau_j = sum_k m_k <dc_k/dq_j, c_k'' - g> + <dR_k/dq_j, R_k'' Sigma_k>_F``,

    with ``x''`` the second time derivative of the kinematics along ``qd`` at ``qdd = 0`` (one
    forward-over-forward pass, O(n)) and ``dx/dq_j`` the Jacobian columns D is built from. Only forward
    mode: no derivative of D, no reverse pass, no Christoffel tensor. Needs the link's mass
    distribution fixed in its frame (not a ``telescoping`` link).
    """
    n = model.dof
    chain = _Split(lambda qs_: _chain(model, qs_, 0, *IDENTITY_ROWS)[:2])
    along_qd = lambda qs_: jax.jvp(chain, (qs_,), (vs,))[1]
    _, second = jax.jvp(along_qd, (qs,), (vs,))
    rotations_dd, coms_dd = chain.rebuild(second, constant_value=0.0)
    g = tuple(model.gravity[i] for i in range(3))
    weighted = []  # per link: (m_k (c_k'' - g), R_k'' Sigma_k)
    for k in range(n):
        sigma, rdd = _second_moment(model, k, qs), rotations_dd[k]
        rdd_sigma = tuple(_sum([_mul(rdd[3 * r + m], sigma[3 * m + c]) for m in range(3)])
                          for r in range(3) for c in range(3))
        accel = tuple(_mul(model.mass[k], _add(coms_dd[k][i], _neg(g[i]))) for i in range(3))
        weighted.append((accel, rdd_sigma))
    bias = []
    for j in range(n):
        d_rot, d_com = columns[j]
        terms = []
        for k in range(j, n):
            accel, rdd_sigma = weighted[k]
            terms.append(_dot(d_com[k - j], accel))
            terms.append(_dot(d_rot[k - j], rdd_sigma))
        bias.append(_sum(terms))
    return tuple(bias)


def inverse_dynamics_rows(model, qs, vs, accs):
    """``D(q) qdd + C(q, qd) qd + g(q)`` of one arm in rows, in the links' maximal coordinates.

    The Euler-Lagrange equations of ``_bias_in_maximal_coordinates`` with ``qdd`` kept:
    ``tau = J^T f + armature * qdd`` with ``f_k = (m_k (c_k'' - g), R_k'' Sigma_k)`` and ``x'' = J qdd +
    (dJ qd) qd`` (one forward-over-forward pass along ``qd``, one forward pass along ``qdd``), and
    ``J^T f`` one reverse pass of the kinematics (the principle of virtual work): O(n), no Jacobian
    columns, no D. It is the cheap half of the derivative of the forward dynamics
    (``jaxarm.sim``'s JVP rule: ``d qdd = D^-1 (d rhs - d tau|qdd)``). Not for a telescoping link.
    """
    n = model.dof
    chain = _Split(lambda qs_: _chain(model, qs_, 0, *IDENTITY_ROWS)[:2])
    along_qd = lambda qs_: jax.jvp(chain, (qs_,), (vs,))[1]
    _, second = jax.jvp(along_qd, (qs,), (vs,))
    primal, pullback = jax.vjp(chain, qs)
    _, along_qdd = jax.jvp(chain, (qs,), (tuple(accs),))
    rotations_dd, coms_dd = chain.rebuild([a + b for a, b in zip(second, along_qdd)], constant_value=0.0)
    g = tuple(model.gravity[i] for i in range(3))
    forces, moments = [], []
    for k in range(n):
        sigma, rdd = _second_moment(model, k, qs), rotations_dd[k]
        moments.append(tuple(_sum([_mul(rdd[3 * r + m], sigma[3 * m + c]) for m in range(3)])
                             for r in range(3) for c in range(3)))
        forces.append(tuple(_mul(model.mass[k], _add(coms_dd[k][i], _neg(g[i]))) for i in range(3)))
    cotangent = [jnp.zeros_like(p) if _is_number(c) else c
                 for c, p in zip(chain.traced_only((moments, forces)), primal)]
    (virtual_work,) = pullback(cotangent)
    return tuple(_add(virtual_work[j], _mul(model.armature[j], accs[j])) for j in range(n))


def _dynamics_maximal(model, qs, vs):
    D, _, _, columns = _mass_matrix_scalars(model, qs, with_columns=True)
    return D, _bias_in_maximal_coordinates(model, qs, vs, columns)


# Formulations of (D, C qd + g) tried for the fast path (docs/simulator.md measures each):
#   "maximal" (default): D from the Jacobian columns, the bias from the Euler-Lagrange equations in the
#              links' maximal coordinates (_bias_in_maximal_coordinates: forward mode only, O(n^2));
#              a robot with a telescoping link uses "linearize";
#   "linearize": D and V from the Jacobian columns, the bias from one linearize of q -> (D, V) and its
#                transpose (the Euler-Lagrange equations through D's derivative; O(n^3) D terms);
#   "lagrangian": D from the Jacobian columns (primal only), the bias by forward-over-reverse AD of
#                 the row Lagrangian with velocity-propagated kinematics (_bias_by_lagrangian_ad).
FORMULATIONS = ("lagrangian", "linearize", "maximal")
FORMULATION = "maximal"


def dynamics_rows(robot, qs, vs, formulation=None):
    """(D as an n x n nested tuple, C qd + g as an n-tuple) of one arm in rows."""
    formulation = FORMULATION if formulation is None else formulation
    model = _model(robot)
    if formulation == "maximal" and any(model.telescoping or ()):
        formulation = "linearize"  # a telescoping link's inertia varies in its own frame: no constant metric
    if formulation == "linearize":
        return _euler_lagrange_scalars(model, qs, vs)
    if formulation == "maximal":
        return _dynamics_maximal(model, qs, vs)
    if formulation != "lagrangian":
        raise ValueError(f"formulation={formulation!r}; expected one of {list(FORMULATIONS)}")
    D = _mass_matrix_scalars(model, qs)[0]
    return D, _bias_by_lagrangian_ad(model, qs, vs)


def cholesky_factor(D):
    """The lower factor ``L`` (``D = L L^T``) of an n x n nested tuple D (SPD) by an unrolled
    Cholesky, as a nested list (entries that are Python zeros are skipped)."""
    n = len(D)
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        diag = _add(D[j][j], *[_neg(_mul(L[j][k], L[j][k])) for k in range(j)])
        L[j][j] = jnp.sqrt(diag)
        inv = 1.0 / L[j][j]
        for i in range(j + 1, n):
            L[i][j] = _mul(_add(D[i][j], *[_neg(_mul(L[i][k], L[j][k])) for k in range(j)]), inv)
    return L


def cholesky_solve_factored(L, rhs):
    """Solve ``L L^T x = rhs`` by forward and back substitution (``L`` from ``cholesky_factor``)."""
    n = len(rhs)
    y = [None] * n
    for i in range(n):
        y[i] = _add(rhs[i], *[_neg(_mul(L[i][k], y[k])) for k in range(i)]) / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = _add(y[i], *[_neg(_mul(L[k][i], x[k])) for k in range(i + 1, n)]) / L[i][i]
    return tuple(x)


def cholesky_solve(D, rhs):
    """Solve ``D x = rhs`` for an n x n nested tuple D (SPD) by an unrolled Cholesky ``L L^T``."""
    return cholesky_solve_factored(cholesky_factor(D), rhs)


def inverse_diagonal(L, joints):
    """``(D^-1)_jj`` for each ``j`` in ``joints`` from the Cholesky factor of D: the squared norm of
    column ``j`` of ``L^-1`` (lower triangular, built by forward substitution from row ``j`` down)."""
    n = len(L)
    out = {}
    for j in joints:
        column = {j: 1.0 / L[j][j]}
        for i in range(j + 1, n):
            column[i] = _neg(_sum([_mul(L[i][k], column[k]) for k in range(j, i)])) / L[i][i]
        out[j] = _sum([_mul(c, c) for c in column.values()])
    return out


def _scalars(x):
    return tuple(x[i] for i in range(x.shape[0]))


def _stack(scalars, like):
    return jnp.stack([jnp.asarray(x, like.dtype) * jnp.ones_like(like) if _is_number(x) else x for x in scalars])


# ---- array-in, array-out forms (tests tie each to jaxarm.dynamics) ---------------------------------
# ``robot``: a Robot (nothing folded) or a ``RobotStructure.view(robot)``.

def mass_matrix(robot, q: jax.Array) -> jax.Array:
    """(n, n) D(q); equals ``jaxarm.dynamics.mass_matrix``."""
    D = _mass_matrix_scalars(_model(robot), _scalars(q))[0]
    return jnp.stack([_stack(row, q[0]) for row in D])


def gravity_vector(robot, q: jax.Array) -> jax.Array:
    """(n,) g(q) = dV/dq from the COM Jacobian columns; equals ``jaxarm.dynamics.gravity_vector``."""
    model = _model(robot)
    _, jv, _ = _mass_matrix_scalars(model, _scalars(q))
    return _stack(_gravity_scalars(model, jv), q[0])


def joint_inertia_and_gravity(robot, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """((n,) diag D(q), (n,) g(q)) from one pass of the kinematics (the PD action mode's two terms);
    equal to ``mass_matrix``'s diagonal and ``gravity_vector``."""
    model = _model(robot)
    D, jv, _ = _mass_matrix_scalars(model, _scalars(q))
    return _stack([D[j][j] for j in range(model.dof)], q[0]), _stack(_gravity_scalars(model, jv), q[0])


def coriolis_force(robot, q: jax.Array, qd: jax.Array) -> jax.Array:
    """(n,) C(q, qd) qd; equals ``jaxarm.dynamics.coriolis_matrix(...) @ qd``."""
    return _stack(_euler_lagrange_scalars(robot, _scalars(q), _scalars(qd), gravity=False)[1], q[0])


def bias_force(robot, q: jax.Array, qd: jax.Array) -> jax.Array:
    """(n,) C qd + g; equals ``jaxarm.dynamics.bias_force``."""
    return _stack(_euler_lagrange_scalars(robot, _scalars(q), _scalars(qd))[1], q[0])
