"""Ordinary and weighted least squares on the base regressor, with standard errors.

WLS follows Gautier & Poignet (2001, "Extended Kalman filtering and weighted least squares
dynamic identification of robot", Control Engineering Practice 9): each joint's rows are divided
by that joint's residual std. Standard errors are the square roots of the diagonal of
``sigma^2 (W^T W)^-1`` (OLS) or ``(W^T Sigma^-1 W)^-1`` (WLS).
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["LeastSquaresResult", "least_squares"]


@dataclasses.dataclass(frozen=True)
class LeastSquaresResult:
    """Attributes:
        theta: (b,) estimate; std: (b,) standard errors; covariance: (b, b)
        joint_sigma: (n,) residual std per joint [N m | N]
        weighted: True for WLS
    """

    theta: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    joint_sigma: np.ndarray
    weighted: bool


@jax.jit
def _solve(W, y):
    # Normalise columns: base parameters span kg to kg m^2 and friction, so W is badly scaled.
    norms = jnp.linalg.norm(W, axis=0)
    norms = jnp.where(norms > 0, norms, 1.0)
    Ws = W / norms[None, :]
    x, *_ = jnp.linalg.lstsq(Ws, y)
    gram_inv = jnp.linalg.inv(Ws.T @ Ws)
    return x / norms, gram_inv / (norms[:, None] * norms[None, :])


@partial(jax.jit, static_argnums=3)
def _joint_sigma(Wb, y, theta, dof):
    residual = (y - Wb @ theta).reshape(-1, dof)
    b = Wb.shape[1]
    return jnp.sqrt(jnp.sum(residual**2, axis=0) / (residual.shape[0] - b / dof))


def _reweighted_fit(caller: str, solve: Callable, joint_sigma: Callable, Wb, y, dof: int, weighted: bool,
                    max_reweightings: int, tol: float):
    """(theta, covariance, joint_sigma) of an unweighted or per-joint-weighted linear estimator: the one
    re-weighting rule of WLS (``least_squares``) and weighted IV (``instrumental_variables``).

    Args:
        solve: ``row_weights -> (theta, (A^T A)^-1)`` of the estimator on rows scaled by
            ``row_weights`` ((N n,), or ``None`` for none).
        joint_sigma: ``theta -> (n,)`` residual std per joint of the unweighted rows.
        Wb, y: (N n, b) regressor, (N n,) efforts, for the unweighted residual.

    Unweighted: covariance ``s^2 (A^T A)^-1`` with ``s^2`` the residual variance. Weighted: every
    joint's rows are divided by its residual std, re-estimated from the new fit until it changes by
    less than ``tol`` (relative) or ``max_reweightings`` fits; the covariance is ``(A^T A)^-1`` of the
    weights the estimate used (the final std is within ``tol`` of them).
    """
    if weighted and not max_reweightings >= 1:
        raise ValueError(f"{caller}: max_reweightings={max_reweightings!r}; a weighted fit needs at least 1")
    rows, b = Wb.shape
    theta, inverse = solve(None)
    sigma = joint_sigma(theta)
    if not weighted:
        residual = y - Wb @ theta
        return theta, (residual**2).sum() / (rows - b) * inverse, sigma
    for _ in range(max_reweightings):
        theta, cov = solve(np.tile(1.0 / np.asarray(sigma), rows // dof))
        previous, sigma = sigma, joint_sigma(theta)
        if float(np.max(np.abs(np.asarray(sigma) / np.asarray(previous) - 1.0))) < tol:
            break
    return theta, cov, sigma


def least_squares(Wb, y, dof: int, weighted: bool = False, max_reweightings: int = 20,
                  tol: float = 1e-4) -> LeastSquaresResult:
    """OLS or WLS estimate of the base parameters with standard errors.

    WLS is feasible generalised least squares with one noise std per joint (Gautier & Poignet
    2001, "Extended Kalman filtering and weighted least squares dynamic identification of robot",
    Control Eng. Practice 9): start from OLS residuals, then re-weight with the residual std of
    the last WLS fit until it changes by less than ``tol`` (relative). One re-weighting is not
    enough when the joints' noise levels differ by orders of magnitude (PUMA 560: shoulder vs
    wrist): the OLS error of the parameters the noisy joints share with the quiet ones leaks into
    the quiet joints' residuals, so their std is overestimated, they are under-weighted and the
    reported standard errors of wrist parameters came out 10-25% too large. The covariance is the
    one of the final weights.

    Args:
        Wb: (N n, b) base regressor (sample-major rows); y: (N n,) measured efforts.
        dof: joints n (row ``k n + j`` belongs to joint j).
        weighted: WLS with per-joint noise std estimated from the residuals.
        max_reweightings: cap on the WLS re-weightings; tol: their stopping rule.
    """
    Wb, y = jnp.asarray(Wb), jnp.asarray(y)

    def solve(row_weights):
        if row_weights is None:
            return _solve(Wb, y)
        w = jnp.asarray(row_weights, Wb.dtype)
        return _solve(Wb * w[:, None], y * w)

    theta, cov, sigma_joint = _reweighted_fit("least_squares", solve, lambda theta: _joint_sigma(Wb, y, theta, dof),
                                              Wb, y, dof, weighted, max_reweightings, tol)
    return LeastSquaresResult(theta=np.asarray(theta), std=np.sqrt(np.asarray(jnp.diagonal(cov))),
                              covariance=np.asarray(cov), joint_sigma=np.asarray(sigma_joint),
                              weighted=weighted)
