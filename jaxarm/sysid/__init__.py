"""System identification of DH arms: regressor, base parameters, excitation, logs, estimators.

Data flow: excitation trajectory -> data (synthetic, or logs read by ``readers.read_log``: CSV, NPZ,
text, ROS 2 bag / MCAP) -> regressor (+ ``joint_models``) -> base parameters -> least squares / IV /
consistent fit (regularised, cross-validated for real logs: ``log_identification``) /
simulation-error fit -> report.
See ``docs/sysid.md``; the pipeline from a config to a run folder is ``jaxarm.sysid.pipeline.run``, the
``jaxarm-sysid`` command ``jaxarm.sysid.cli``.
Needs the ``sysid`` extra (``pip install "jaxarm[sysid]"``), checked here once.
"""

from jaxarm._optional import require

require("sysid", "jaxarm.sysid", "scipy", "optax", "matplotlib", "tqdm")

from jaxarm.sysid.parameters import (
    JOINT_PARAMETER_NAMES,
    LINK_PARAMETER_NAMES,
    inertial_indices,
    is_physically_consistent,
    link_parameters,
    parameter_count,
    parameter_names,
    pseudo_inertia,
    pseudo_inertia_to_link_parameters,
    reference_theta,
    robot_to_theta,
    theta_to_robot,
)
from jaxarm.sysid.regressor import (
    BaseParameters,
    base_parameters,
    random_samples,
    regressor,
    stacked_regressor,
)
from jaxarm.sysid.excitation import (
    FourierTrajectory,
    evaluate,
    fit_to_limits,
    limit_ratios,
    optimize_excitation,
    position_range,
    random_fourier,
)
from jaxarm.sysid.data import (
    DERIVATIVES_FROM,
    RESAMPLE_METHODS,
    STEP_RTOL,
    add_measurement_noise,
    closed_loop_log,
    LogFormatError,
    SysIdData,
    estimate_derivatives,
    generate_data,
    load_log,
    local_polynomial,
    prepare_logs,
    resample,
    save_log,
    split_at_gaps,
    split_blocks,
    time_slice,
    tracking_gains,
    uneven_steps,
    with_derivatives,
)
from jaxarm.sysid.readers import read_log, read_logs
from jaxarm.sysid.estimators import (
    ConsistentFit,
    Convergence,
    IVFit,
    LeastSquaresResult,
    SimulationErrorFit,
    fit_consistent,
    fit_simulation_error,
    free_simulation,
    idim_iv,
    instrumental_variables,
    least_squares,
    log_cholesky_to_theta,
    theta_to_log_cholesky,
)
from jaxarm.sysid.estimators import (
    CrossValidation,
    RegularizedFit,
    contiguous_blocks,
    cross_validate,
    fit_consistent_regularized,
)
from jaxarm.sysid import joint_models
from jaxarm.sysid.joint_models import JointModel
from jaxarm.sysid.report import relative_errors, torque_rmse
from jaxarm.sysid.coverage import CoverageResult, standard_error_coverage

__all__ = [
    "LINK_PARAMETER_NAMES", "JOINT_PARAMETER_NAMES", "parameter_count", "parameter_names",
    "inertial_indices", "link_parameters", "robot_to_theta", "theta_to_robot", "reference_theta",
    "pseudo_inertia", "pseudo_inertia_to_link_parameters", "is_physically_consistent",
    "regressor", "stacked_regressor", "random_samples", "BaseParameters", "base_parameters",
    "FourierTrajectory", "evaluate", "random_fourier", "position_range", "limit_ratios",
    "fit_to_limits", "optimize_excitation",
    "SysIdData", "LogFormatError", "generate_data", "add_measurement_noise", "tracking_gains", "load_log", "save_log",
    "estimate_derivatives", "with_derivatives", "read_log", "read_logs", "local_polynomial", "prepare_logs",
    "resample", "split_blocks", "split_at_gaps", "time_slice", "uneven_steps", "STEP_RTOL", "RESAMPLE_METHODS",
    "DERIVATIVES_FROM",
    "LeastSquaresResult", "least_squares", "instrumental_variables", "IVFit", "idim_iv", "closed_loop_log",
    "Convergence", "ConsistentFit", "fit_consistent",
    "log_cholesky_to_theta", "theta_to_log_cholesky", "SimulationErrorFit",
    "fit_simulation_error", "free_simulation", "relative_errors", "torque_rmse",
    "CoverageResult", "standard_error_coverage",
    "joint_models", "JointModel", "RegularizedFit", "fit_consistent_regularized", "CrossValidation", "cross_validate",
    "contiguous_blocks",
]
