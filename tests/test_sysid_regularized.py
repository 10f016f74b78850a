"""The consistent fit regularised toward a prior (log-det divergence, Lee, Wensing & Park 2020) and
the time-block cross-validation of its weight, on synthetic truth.

Weak excitation: rrpr follows one low-amplitude harmonic, so plain WLS of the base parameters
fits the training log but is wrong in the directions that log barely sees; the regularised fit,
its weight chosen by cross-validation, must predict a *different, richer* trajectory better.
The prior is the truth perturbed (masses, COMs, inertias), the held-out torques noise-free.
"""

import dataclasses
import warnings

import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm.sysid import (
    base_parameters,
    fit_to_limits,
    generate_data,
    is_physically_consistent,
    least_squares,
    random_fourier,
    robot_to_theta,
    stacked_regressor,
)
from jaxarm.sysid.estimators.consistent import (
    _log_cholesky_log_det,
    fit_consistent_regularized,
    log_cholesky_to_link,
    log_det_divergence,
)
from jaxarm.sysid.estimators.crossval import contiguous_blocks, cross_validate
from jaxarm.sysid.parameters import pseudo_inertia

GRID = [1e-6, 1e-4, 1e-3, 1e-2, 1e-1]
FOLDS = 3
# The regularised fit must cut WLS's held-out RMSE (root of the summed MSE) at least tenfold; measured
# about 500-fold (docs/sysid-real-joints.md), so the bound holds with a wide margin.
HELD_OUT_GAIN = 10.0


def _robot():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return jaxarm.load_robot("rrpr")


def test_log_det_divergence_matches_its_definition():
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 4))
    J, J0 = A @ A.T + 0.1 * np.eye(4), B @ B.T + 0.1 * np.eye(4)
    M = np.linalg.solve(J0, J)
    expected = -np.log(np.linalg.det(M)) + np.trace(M) - 4.0
    assert float(log_det_divergence(jnp.asarray(J), jnp.asarray(J0))) == pytest.approx(expected, rel=1e-12)
    assert float(log_det_divergence(jnp.asarray(J0), jnp.asarray(J0))) == pytest.approx(0.0, abs=1e-12)
    assert expected > 0
    # The closed-form log det the fit uses, against numpy's on the pseudo-inertia of the same link.
    phi = jnp.asarray(rng.normal(size=10) * 0.3)
    sign, logdet = np.linalg.slogdet(np.asarray(pseudo_inertia(log_cholesky_to_link(phi))))
    assert sign > 0 and float(_log_cholesky_log_det(phi)) == pytest.approx(logdet, rel=1e-12)


def _perturbed(robot, seed=0):
    """The truth with each link's mass and inertia scaled by up to 1 +- 10 %, its COM moved by up to 7 mm."""
    rng = np.random.default_rng(seed)
    n = robot.dof
    mass = np.asarray(robot.mass) * (1 + 0.1 * rng.uniform(-1, 1, n))
    com = np.asarray(robot.com) + 0.1 / 15 * rng.uniform(-1, 1, (n, 3))
    inertia = np.asarray(robot.inertia) * (1 + 0.1 * rng.uniform(-1, 1, n))[:, None, None]
    return robot.replace(mass=jnp.asarray(mass), com=jnp.asarray(com), inertia=jnp.asarray(inertia))


def _rows(robot, traj, duration, rate, noise, seed):
    data, clean, _ = generate_data(robot, traj, duration=duration, rate=rate, torque_noise=noise, seed=seed)
    W = np.asarray(stacked_regressor(robot, data.q, data.qd, data.qdd))
    return W, data.tau.reshape(-1), data.qd, clean.tau.reshape(-1)


@pytest.fixture(scope="module")
def case():
    truth = _robot()
    rich = fit_to_limits(truth, random_fourier(truth, 5, 10.0, seed=7), margin=0.1)
    weak = fit_to_limits(truth, random_fourier(truth, 1, 10.0, seed=3), margin=0.1)
    weak = dataclasses.replace(weak, a=0.1 * weak.a, b=0.1 * weak.b)  # low amplitude
    train = _rows(truth, weak, 10.0, 10.0, 0.2, 1)  # 100 samples, torque noise 20 % of each joint's RMS
    held = _rows(truth, rich, 10.0, 30.0, 0.0, 2)
    prior = np.asarray(robot_to_theta(_perturbed(truth)))
    return truth, train, held, prior


def _rmse(pred, y, dof):
    return np.sqrt(np.mean((pred - y).reshape(-1, dof) ** 2, axis=0))


def _wls_and_prior_rmse(truth, W, y, W_h, y_h, prior):
    n = truth.dof
    bp = base_parameters(truth)
    wls = least_squares(bp.base_regressor(W), y, n, weighted=True)
    return _rmse(np.asarray(bp.base_regressor(W_h) @ wls.theta), y_h, n), _rmse(W_h @ prior, y_h, n)


# WLS's covariance on this log is so ill-conditioned that some variances come out negative (ls.py warns).
@pytest.mark.extended
@pytest.mark.filterwarnings("ignore:invalid value encountered in sqrt")
def test_regularised_fit_beats_wls_on_a_richer_trajectory(case):
    """One fit at a mid-grid weight (the cross-validated choice is the extended test below)."""
    truth, (W, y, qd, _), (W_h, _, qd_h, y_h), prior = case
    n = truth.dof
    fit = fit_consistent_regularized(W, y, qd, n, prior, regularization=1e-2)
    assert fit.convergence.converged, fit.convergence.sentence()
    assert is_physically_consistent(fit.theta, n).all()
    rmse_wls, _ = _wls_and_prior_rmse(truth, W, y, W_h, y_h, prior)
    rmse_reg = _rmse(fit.predict(W_h, qd_h), y_h, n)
    assert np.sum(rmse_reg**2) * HELD_OUT_GAIN**2 < np.sum(rmse_wls**2), (rmse_reg, rmse_wls)


@pytest.mark.extended
@pytest.mark.filterwarnings("ignore:invalid value encountered in sqrt")
def test_cross_validated_regularised_fit_beats_wls_on_a_richer_trajectory(case):
    truth, (W, y, qd, _), (W_h, _, qd_h, y_h), prior = case
    n = truth.dof
    cv = cross_validate(contiguous_blocks(W, y, qd, n, FOLDS), n, prior, GRID)
    assert cv.mse.shape == (len(GRID), FOLDS, n) and cv.converged.all()
    assert cv.chosen > GRID[0], cv.mean
    fit = cv.fit
    assert fit.regularization == cv.chosen
    assert fit.convergence.converged, fit.convergence.sentence()
    assert is_physically_consistent(fit.theta, n).all()
    rmse_wls, rmse_prior = _wls_and_prior_rmse(truth, W, y, W_h, y_h, prior)
    rmse_reg = _rmse(fit.predict(W_h, qd_h), y_h, n)
    print("held-out RMSE: WLS", rmse_wls, "regularised", rmse_reg, "prior", rmse_prior, "chosen", cv.chosen)
    assert np.sum(rmse_reg**2) * HELD_OUT_GAIN**2 < np.sum(rmse_wls**2)


@pytest.mark.extended
def test_cross_validation_picks_the_smallest_weight_on_rich_noise_free_data(case):
    truth, _, _, prior = case
    n = truth.dof
    rich = fit_to_limits(truth, random_fourier(truth, 5, 10.0, seed=0), margin=0.1)
    W, y, qd, _ = _rows(truth, rich, 10.0, 30.0, 0.0, 1)
    cv = cross_validate(contiguous_blocks(W, y, qd, n, FOLDS), n, prior, GRID, refit=False)
    assert cv.chosen == GRID[0], cv.mean


@pytest.mark.extended
def test_one_standard_error_rule_is_at_least_as_regularised(case):
    truth, (W, y, qd, _), _, prior = case
    n = truth.dof
    blocks = contiguous_blocks(W, y, qd, n, FOLDS)
    cv = cross_validate(blocks, n, prior, GRID[1:4], rule="1se", refit=False)
    best = int(np.argmin(cv.mean))
    assert cv.chosen_index >= best and cv.mean[cv.chosen_index] <= cv.mean[best] + cv.se[best]


def test_cross_validation_errors_name_the_argument():
    n, samples = 2, 30
    rng = np.random.default_rng(0)
    W, y, qd = rng.normal(size=(samples * n, 13 * n)), rng.normal(size=samples * n), rng.normal(size=(samples, n))
    prior = np.ones(13 * n)
    blocks = contiguous_blocks(W, y, qd, n, FOLDS)
    assert [b[2].shape[0] for b in blocks] == [10, 10, 10]
    np.testing.assert_array_equal(np.concatenate([b[0] for b in blocks]), W)
    with pytest.raises(ValueError, match="rule='mean'"):
        cross_validate(blocks, n, prior, GRID, rule="mean")
    with pytest.raises(ValueError, match="folds=1"):
        cross_validate(blocks, n, prior, GRID, folds=1)
    with pytest.raises(ValueError, match="grid="):
        cross_validate(blocks, n, prior, [-1.0])
    with pytest.raises(ValueError, match="count=1"):
        contiguous_blocks(W, y, qd, n, 1)
