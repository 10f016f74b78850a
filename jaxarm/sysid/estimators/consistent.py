"""Physically consistent least squares over log-Cholesky variables.

Minimises the (weighted) torque residual over a parameterisation that can only produce physical
bodies: per link the log-Cholesky factor of the 4x4 pseudo-inertia (Rucker & Wensing 2022,
"Smooth parameterization of rigid-body inertia", IEEE RA-L 7(2)) ``J = U U^T``, ``U = e^alpha
[[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]]`` -- positive mass
``e^{2 alpha}``, positive-definite ``J`` hence inertia about the COM positive definite with the
triangle inequality -- and per joint ``softplus`` of free variables for armature, viscous and
Coulomb friction. Torque is linear in the standard vector, so the stacked regressor is formed
once and every optimiser step costs a matrix-vector product. Directions the data cannot see are
held by a weak quadratic pull toward a prior model (``prior_weight``); they are reported as
non-identifiable, not claimed. Solvers: ``jaxarm.sysid.estimators.solvers``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.inertia_order import REGRESSOR_INERTIA_ORDER, inertia_matrix_from6
from jaxarm.sysid.estimators import solvers
from jaxarm.sysid.estimators.solvers import Convergence
from jaxarm.sysid.parameters import pseudo_inertia_to_link_parameters

__all__ = ["ConsistentFit", "fit_consistent", "log_cholesky_to_theta", "theta_to_log_cholesky",
           "log_cholesky_to_link", "link_to_log_cholesky", "unconstrained_start", "SOLVERS"]


SOLVERS = ("lm", "lbfgs", "optimistix_lm")


def _flip(m):
    return m[::-1, ::-1]


def log_cholesky_to_link(phi: jax.Array) -> jax.Array:
    """(10,) standard link parameters from the 10 log-Cholesky variables
    ``[alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3]`` (Rucker & Wensing 2022, eq. 12)."""
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = (phi[k] for k in range(10))
    zero, one = jnp.zeros_like(alpha), jnp.ones_like(alpha)
    U = jnp.exp(alpha) * jnp.stack([
        jnp.stack([jnp.exp(d1), s12, s13, t1]),
        jnp.stack([zero, jnp.exp(d2), s23, t2]),
        jnp.stack([zero, zero, jnp.exp(d3), t3]),
        jnp.stack([zero, zero, zero, one]),
    ])
    return pseudo_inertia_to_link_parameters(U @ U.T)


def link_to_log_cholesky(link10: np.ndarray, floor: float = 1e-9) -> np.ndarray:
    """Inverse of ``log_cholesky_to_link``; a non-PD pseudo-inertia is first lifted to
    eigenvalues >= ``floor`` times its largest (so any model can seed the fit)."""
    J = _pseudo_np(link10)
    eig, vec = np.linalg.eigh(J)
    eig = np.maximum(eig, floor * max(float(eig.max()), 1e-12))
    J = (vec * eig[None, :]) @ vec.T
    L = np.linalg.cholesky(_flip(J))
    U = _flip(L)  # upper triangular with U U^T = J
    scale = U[3, 3]
    V = U / scale
    return np.array([np.log(scale), np.log(V[0, 0]), np.log(V[1, 1]), np.log(V[2, 2]),
                     V[0, 1], V[1, 2], V[0, 2], V[0, 3], V[1, 3], V[2, 3]])


def _pseudo_np(link10):
    link10 = np.asarray(link10, dtype=np.float64)
    m, h = link10[0], link10[1:4]
    inertia = inertia_matrix_from6(link10[4:10], REGRESSOR_INERTIA_ORDER)
    sigma = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    J = np.zeros((4, 4))
    J[:3, :3], J[:3, 3], J[3, :3], J[3, 3] = sigma, h, h, m
    return J


def _softplus_inverse(x):
    x = np.maximum(np.asarray(x, dtype=np.float64), 1e-9)
    return x + np.log(-np.expm1(-x))


def log_cholesky_to_theta(phi: jax.Array, dof: int) -> jax.Array:
    """(13 n,) standard vector from the (13 n,) consistent variables (10 per link, then raw joint terms)."""
    links = jax.vmap(log_cholesky_to_link)(phi[: 10 * dof].reshape(dof, 10)).reshape(-1)
    return jnp.concatenate([links, jax.nn.softplus(phi[10 * dof:])])


def theta_to_log_cholesky(theta, dof: int) -> np.ndarray:
    """Inverse of ``log_cholesky_to_theta`` (non-physical links are lifted, see ``link_to_log_cholesky``)."""
    theta = np.asarray(theta, dtype=np.float64)
    links = [link_to_log_cholesky(theta[10 * i: 10 * i + 10]) for i in range(dof)]
    return np.concatenate(links + [_softplus_inverse(theta[10 * dof:])])


@dataclasses.dataclass(frozen=True)
class ConsistentFit:
    """Attributes:
        theta: (13 n,) physically consistent estimate of the standard vector
        phi: (13 n,) its log-Cholesky / softplus variables
        history: loss at the start and after every iteration (squared residual normalised by
            the weighted squared torque, plus the prior pull)
        convergence: how the solver stopped (``solvers.Convergence``)
    """

    theta: np.ndarray
    phi: np.ndarray
    history: list
    convergence: Convergence | None = None


def fit_consistent(W, y, dof: int, prior_theta, *, projection=None, weights=None, init_theta=None,
                   prior_weight: float = 1e-8, steps: int = 200, tol: float = 1e-14,
                   solver: str = "lm", refresh: int = 20, chi2_tol: float | None = None,
                   progress: bool = False) -> ConsistentFit:
    """Physically consistent least squares over log-Cholesky variables.

    The weighted residual is compressed once by a QR decomposition, ``w W = Q R``, so that
    ``|w (W theta - y)|^2 = |R theta - Q^T w y|^2 + const``; each step then costs O(p^2).

    Args:
        W: (N n, 13 n) full stacked regressor; y: (N n,) measured efforts.
        prior_theta: (13 n,) prior model; sets the scale of each parameter and holds the
            directions the data cannot see.
        projection: (b, 13 n) base-parameter map ``K`` (``BaseParameters.projection``). When
            given, the prior pulls only on the directions ``K`` cannot see (its null space, in
            parameters scaled by the prior's magnitudes), so it does not bias an identifiable
            combination unless the consistency constraint is active (then the two trade off at
            ``prior_weight``); without it the pull acts on every parameter.
        weights: (n,) per-joint row weights (e.g. 1 / noise std); default ones.
        init_theta: starting point; default: the unconstrained least-squares solution (base
            parameters from the data, the rest from the prior; ``unconstrained_start``) lifted
            into the consistent set by ``theta_to_log_cholesky``. Measured on rrpr it cuts the
            iterations to a given loss by 10-30x against starting at the prior (docs/sysid.md).
        prior_weight: weight of the mean squared scaled pull relative to the weighted squared
            residual normalised by the weighted squared torque.
        steps: maximum iterations; stops when the loss has not fallen by more than ``tol``
            (relative) for ``solvers.PATIENCE`` iterations in a row.
        solver: ``"lm"`` -- Levenberg-Marquardt (More 1978) on the compressed residual with the
            Jacobian from ``jax.jacfwd`` (default); ``"lbfgs"`` -- ``optax.lbfgs`` with its zoom
            line search, on the same loss in whitened variables (``solvers.whitened_lbfgs``: the
            Gauss-Newton matrix at the current point, recomputed every ``refresh`` iterations,
            maps the variables so that the loss is nearly isotropic). docs/sysid.md compares them.
            ``"optimistix_lm"`` -- ``optimistix.LevenbergMarquardt`` (optional dependency; its
            own Cauchy stopping rule, no per-iteration history).
        refresh: L-BFGS iterations between recomputations of the whitening (``"lbfgs"`` only).
        chi2_tol: also count an iteration as stalled when it lowers the weighted residual sum of
            squares ``|w (W theta - y)|^2`` by at most this much. With ``w`` = 1 / noise std
            (WLS weights) that sum is chi^2; ``jaxarm-sysid`` uses 1e-4, with which the shipped
            PUMA fit stops within 0.01 of the chi^2 of 1000 iterations (1e-3 stopped it 1.1 above:
            docs/sysid.md), where the relative ``tol`` alone never fires (the fit creeps along the
            consistency boundary). None: off. ``lm`` and ``lbfgs`` only.
    """
    if solver not in SOLVERS:
        raise ValueError(f"fit_consistent: solver={solver!r}; expected one of {list(SOLVERS)}")
    W, y = jnp.asarray(W), jnp.asarray(y)
    rows, p = W.shape
    weights = jnp.ones((dof,), dtype=W.dtype) if weights is None else jnp.asarray(weights, dtype=W.dtype)
    w = jnp.tile(weights, rows // dof)
    Q, R = jnp.linalg.qr(W * w[:, None])
    c = Q.T @ (w * y)
    data_scale = jnp.sqrt(jnp.sum((w * y) ** 2)) + 1e-300
    prior = jnp.asarray(prior_theta, dtype=W.dtype)
    scale = jnp.maximum(jnp.abs(prior), 1e-2 * jnp.max(jnp.abs(prior)))
    if projection is None:
        null = jnp.eye(p, dtype=W.dtype)
    else:
        K = np.asarray(projection, dtype=np.float64) * np.asarray(scale)[None, :]
        _, sv, vt = np.linalg.svd(K)
        rank = int(np.sum(sv > 1e-10 * sv[0]))
        null = jnp.asarray(vt[rank:], dtype=W.dtype)  # rows span the unseen directions
    pull_scale = jnp.sqrt(prior_weight / p)

    def residuals(phi):
        theta = log_cholesky_to_theta(phi, dof)
        return jnp.concatenate([(R @ theta - c) / data_scale, pull_scale * (null @ ((theta - prior) / scale))])

    if init_theta is None:
        init_theta = unconstrained_start(np.asarray(R), np.asarray(c), projection, np.asarray(prior), np.asarray(scale))
    phi = jnp.asarray(theta_to_log_cholesky(init_theta, dof), dtype=W.dtype)
    atol = 0.0 if chi2_tol is None else float(chi2_tol) / float(data_scale) ** 2
    text = None if chi2_tol is None else f"chi^2 decrease <= {chi2_tol:g}"
    if solver == "lm":
        phi, history, conv = solvers.levenberg_marquardt(residuals, phi, steps, tol, "consistent fit (LM)", progress,
                                                         atol=atol, atol_text=text)
    elif solver == "lbfgs":
        phi, history, conv = solvers.whitened_lbfgs(residuals, phi, steps, tol, refresh, "consistent fit (L-BFGS)",
                                                    progress, atol=atol, atol_text=text)
    else:
        phi, history, conv = solvers.optimistix_lm(residuals, phi, steps)
    return ConsistentFit(theta=np.asarray(log_cholesky_to_theta(phi, dof)), phi=np.asarray(phi), history=history,
                         convergence=conv)


def unconstrained_start(R, c, projection, prior, scale):
    """(p,) minimiser of ``|R theta - c|`` that equals the prior off the identifiable subspace.

    ``R theta`` depends on ``theta`` only through the base parameters ``K theta``, so in the
    scaled variables ``u = theta / scale`` the data fix ``K' u`` (``K' = K diag(scale)``) and the
    rest is the prior's: ``u = K'^+ v + (1 - K'^+ K') u_prior`` with ``v`` from a full-rank least
    squares problem (columns normalised). Without a projection, ``K = 1``.
    """
    K = np.eye(R.shape[1]) if projection is None else np.asarray(projection, dtype=np.float64)
    Ks_pinv = np.linalg.pinv(K * scale[None, :])
    A = (R * scale[None, :]) @ Ks_pinv
    norms = np.linalg.norm(A, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    v = np.linalg.lstsq(A / norms[None, :], c, rcond=None)[0] / norms
    u_prior = prior / scale
    u = Ks_pinv @ v + u_prior - Ks_pinv @ (K * scale[None, :]) @ u_prior
    return u * scale
