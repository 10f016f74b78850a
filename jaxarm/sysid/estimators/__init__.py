"""Estimators, one module per idea (data flow: least squares -> IV -> consistent fit; shooting apart).

* ``ls`` -- ordinary (OLS) or weighted (WLS) least squares on the base regressor ``W_b theta_b = y``
  with standard errors (Gautier & Poignet 2001).
* ``iv`` -- instrumental variables (IDIM-IV, Janot, Vandanjon & Gautier 2014): the same, with
  instruments from noise-free simulated states, which removes the errors-in-variables bias of
  least squares on filtered noisy positions.
* ``consistent`` -- the physically consistent fit over log-Cholesky variables (Rucker & Wensing
  2022), with a weak prior on the directions the data cannot see; and its regularised form
  with a joint model (``fit_consistent_regularized``: offsets, nonlinear friction, the log-det
  divergence to the prior of Lee, Wensing & Park 2020, damped Newton).
* ``crossval`` -- the weight of that regulariser chosen by cross-validation on time blocks.
* ``shooting`` -- the simulation-error fit through ``jaxarm.sim`` (multiple shooting) for
  position-only logs, and the open-loop free simulation used in reports.
* ``solvers`` -- the nonlinear least-squares loops (Levenberg-Marquardt, whitened L-BFGS,
  optimistix's Levenberg-Marquardt) and their ``Convergence`` report.
"""

from jaxarm.sysid.estimators.ls import LeastSquaresResult, least_squares
from jaxarm.sysid.estimators.iv import IVFit, idim_iv, instrumental_variables, simulated_instruments
from jaxarm.sysid.estimators.solvers import Convergence
from jaxarm.sysid.estimators.consistent import (
    ConsistentFit,
    RegularizedFit,
    fit_consistent,
    fit_consistent_regularized,
    log_det_divergence,
    link_to_log_cholesky,
    log_cholesky_to_link,
    log_cholesky_to_theta,
    theta_to_log_cholesky,
    unconstrained_start,
)
from jaxarm.sysid.estimators.crossval import CrossValidation, contiguous_blocks, cross_validate
from jaxarm.sysid.estimators.shooting import (
    SimulationErrorFit,
    _shooting_problem,
    fit_simulation_error,
    free_simulation,
)

__all__ = [
    "LeastSquaresResult",
    "least_squares",
    "instrumental_variables",
    "IVFit",
    "idim_iv",
    "simulated_instruments",
    "Convergence",
    "ConsistentFit",
    "log_cholesky_to_theta",
    "theta_to_log_cholesky",
    "fit_consistent",
    "RegularizedFit",
    "fit_consistent_regularized",
    "log_det_divergence",
    "CrossValidation",
    "cross_validate",
    "contiguous_blocks",
    "SimulationErrorFit",
    "fit_simulation_error",
    "free_simulation",
]
