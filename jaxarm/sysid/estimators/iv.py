"""Instrumental variables for the inverse dynamic identification model (IDIM-IV).

Least squares on ``W(q~, qd~, qdd~) theta = tau`` is biased when the regressor is built from
noisy signals (errors in the variables): the encoder noise that survives the derivative filter
is in ``qdd~`` and correlates with the residual, so ``E[W^T r] != 0``. An instrument matrix
``Z`` that is correlated with the noise-free regressor but not with the noise removes the bias:
``theta_IV`` solves ``Z^T (W theta - y) = 0`` (Soderstrom & Stoica 1989, "System
Identification", ch. 8; for robots Janot, Vandanjon & Gautier 2014, "A generic instrumental
variable approach for industrial robot identification", IEEE TCST 22(1)).

IDIM-IV (Janot et al. 2014) builds ``Z`` from the *same* regressor evaluated on the states of a
simulation of the previous estimate in closed loop, with the same reference trajectory and the
same control law as the experiment, and the simulated positions passed through the same
derivative filter. The simulation sees no measurement noise, so ``Z`` is independent of it;
the estimate is iterated (new simulation from the new estimate) until it stops moving, starting
from the least-squares estimate.

Why IV and not total least squares: TLS treats every column of ``[W y]`` as noisy with equal
(or known) variance, while here the regressor's errors are a nonlinear, filtered, time-correlated
function of the encoder noise and enter only some columns (the ``qdd`` ones most); TLS needs
that error covariance to be unbiased, IV does not. IV also keeps the least-squares machinery
(weights, standard errors, base parameters) and its covariance is one formula.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax.numpy as jnp
import numpy as np

from jaxarm.sysid.estimators.ls import LeastSquaresResult, _joint_sigma, _reweighted_fit

__all__ = ["instrumental_variables", "IVFit", "idim_iv", "simulated_instruments", "full_from_base"]


def _iv_solve(W, Z, y):
    """``theta`` with ``Z^T (W theta - y) = 0`` and ``(A^T A)^-1`` in the units of ``theta``.

    With ``Z = Q R`` (thin QR; ``R`` invertible), ``Z^T W theta = Z^T y`` iff ``Q^T W theta =
    Q^T y`` (two-stage least squares: ``W`` projected on the span of ``Z``). Columns of ``W``
    are normalised first (base parameters span kg to kg m^2 and friction).
    """
    norms = np.linalg.norm(W, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    Q, _ = np.linalg.qr(Z)
    A = Q.T @ (W / norms[None, :])
    theta = np.linalg.solve(A, Q.T @ y)
    inv = np.linalg.inv(A.T @ A)
    return theta / norms, inv / (norms[:, None] * norms[None, :])


def instrumental_variables(Wb, y, Zb, dof: int, weighted: bool = False, max_reweightings: int = 20,
                           tol: float = 1e-4) -> LeastSquaresResult:
    """IV estimate of the base parameters with standard errors.

    ``theta = (Z^T W)^-1 Z^T y``; with white residuals ``e = y - W theta`` of std ``sigma``
    independent of ``Z`` its covariance is ``sigma^2 (Z^T W)^-1 Z^T Z (W^T Z)^-1`` (Soderstrom &
    Stoica 1989, eq. 8.23; Janot et al. 2014, eq. 23). Weighted (``weighted=True``): every
    joint's rows of ``W``, ``Z`` and ``y`` are divided by that joint's residual std, re-estimated
    from the IV residuals until it changes by less than ``tol`` (relative), as WLS does.

    Args:
        Wb: (N n, b) base regressor from the measured (filtered) signals; y: (N n,) efforts.
        Zb: (N n, b) instruments: the base regressor on noise-free simulated states.
        dof: joints n (row ``k n + j`` belongs to joint j).

    Returns:
        ``LeastSquaresResult`` (``weighted`` as given), so everything that reads a least-squares
        result (report, coverage) reads this one.
    """
    Wb, y, Zb = (np.asarray(x, dtype=np.float64) for x in (Wb, y, Zb))
    if Zb.shape != Wb.shape:
        raise ValueError(f"instrumental_variables: instruments of shape {Zb.shape}; expected {Wb.shape} (as Wb)")

    def solve(row_weights):
        if row_weights is None:
            return _iv_solve(Wb, Zb, y)
        w = np.asarray(row_weights, np.float64)[:, None]
        return _iv_solve(Wb * w, Zb * w, y * w[:, 0])

    def joint_sigma(theta):
        return np.asarray(_joint_sigma(jnp.asarray(Wb), jnp.asarray(y), jnp.asarray(theta), dof))

    theta, cov, sigma = _reweighted_fit("instrumental_variables", solve, joint_sigma, Wb, y, dof, weighted,
                                       max_reweightings, tol)
    return LeastSquaresResult(theta=theta, std=np.sqrt(np.diagonal(cov)), covariance=cov, joint_sigma=sigma,
                              weighted=weighted)


@dataclasses.dataclass(frozen=True)
class IVFit:
    """Attributes:
        result: the final IV estimate (``LeastSquaresResult``)
        instruments: (N n, b) the instruments it used
        changes: per iteration, the largest change of a base parameter in its standard errors
        converged: the last change was below the tolerance
    """

    result: LeastSquaresResult
    instruments: np.ndarray
    changes: list
    converged: bool

    @property
    def iterations(self) -> int:
        return len(self.changes)


def idim_iv(Wb, y, dof: int, instruments: Callable[[np.ndarray], np.ndarray], start: LeastSquaresResult, *,
            weighted: bool = True, iterations: int = 5, tol: float = 0.01) -> IVFit:
    """IDIM-IV iteration (Janot, Vandanjon & Gautier 2014, sec. III).

    Args:
        Wb: (N n, b) base regressor from the measured signals; y: (N n,) efforts.
        instruments: ``theta_b -> Zb`` (N n, b): the base regressor on the filtered states of the
            closed-loop simulation of the model with base parameters ``theta_b``.
        start: the first estimate (least squares).
        iterations: at most this many simulations; tol: stop when no base parameter moved by
            more than ``tol`` of its standard error.
    """
    estimate, changes, Zb = start, [], None
    for _ in range(iterations):
        Zb = np.asarray(instruments(np.asarray(estimate.theta)))
        new = instrumental_variables(Wb, y, Zb, dof, weighted=weighted)
        changes.append(float(np.max(np.abs(new.theta - estimate.theta) / new.std)))
        estimate = new
        if changes[-1] < tol:
            break
    return IVFit(result=estimate, instruments=Zb, changes=changes, converged=bool(changes and changes[-1] < tol))


def full_from_base(bp, theta_b, reference) -> np.ndarray:
    """(p,) a standard vector with base parameters ``theta_b``: ``reference`` with its independent
    entries replaced (``theta[ind] = theta_b - beta theta_ref[dep]``). Torques, hence the
    simulated motion, depend on the base parameters only, so any such vector serves."""
    theta = np.array(reference, dtype=np.float64)
    theta[bp.independent] = np.asarray(theta_b) - bp.beta @ theta[bp.dependent]
    return theta


def simulated_instruments(template, bp, reference_theta, traj, t, prepare, *, controller=None,
                          positions_only: bool = True, frequency: float = 20.0, damping_ratio: float = 1.0,
                          integrator: str = "rk4", substeps: int = 1, dynamics: str = "reference"):
    """The ``instruments`` callable of ``idim_iv`` for an experiment with a known reference.

    ``theta_b -> Zb``: the model with base parameters ``theta_b`` (``full_from_base`` on
    ``reference_theta``) is simulated in closed loop on the reference ``traj`` at the log's times
    ``t`` under the experiment's control law (``jaxarm.sysid.data.closed_loop_log``: feed-forward
    from ``controller``'s inverse dynamics, inertia-scaled PD); its positions go through
    ``prepare`` (the same derivative filter and decimation as the measurements, a function of a
    ``SysIdData`` with ``q`` and ``tau``) and the base regressor of the result is returned.

    Args:
        template: the robot whose structure and non-inertial constants the model shares.
        controller: the model inside the experiment's controller (default ``template``).
        positions_only: hand ``prepare`` the simulated positions and efforts only (the
            measurements' derivatives come from the filter); False: also the simulated qd, qdd.
        integrator, substeps, dynamics: the simulation (``closed_loop_log``); ``dynamics="fast"``
            simulates each iteration's model faster (docs/sysid.md, "Simulations").
    """
    from jaxarm.sim import _check_dynamics
    from jaxarm.sysid.data import SysIdData, closed_loop_log
    from jaxarm.sysid.parameters import theta_to_robot
    from jaxarm.sysid.regressor import stacked_regressor

    _check_dynamics("simulated_instruments", dynamics, None)
    controller = template if controller is None else controller

    def instruments(theta_b):
        plant = theta_to_robot(template, jnp.asarray(full_from_base(bp, theta_b, reference_theta)))
        log = closed_loop_log(plant, controller, traj, t, frequency=frequency, damping_ratio=damping_ratio,
                              integrator=integrator, substeps=substeps, dynamics=dynamics)
        d = prepare(SysIdData(t=log.t, q=log.q, tau=log.tau) if positions_only else log)
        return np.asarray(bp.base_regressor(np.asarray(stacked_regressor(template, d.q, d.qd, d.qdd))))

    return instruments
