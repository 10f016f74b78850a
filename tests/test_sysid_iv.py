"""IDIM-IV (instrumental variables) against least squares on errors-in-variables data.

Truth: the bundled rrpr model. Encoder noise goes through the Savitzky-Golay second derivative
into the regressor; least squares is then biased (on ``Ia3``, the prismatic joint's armature,
whose only column is ``qdd3``), IV with instruments from a noise-free closed-loop simulation of
the previous estimate is not. The 200-draw coverage run is ``test_iv_coverage_200_draws``
(slow) and ``jaxarm-sysid configs/sysid/rrpr_iv.yaml``; figures in docs/sysid.md.
"""

import warnings

import numpy as np
import pytest

import jaxarm
from jaxarm.sysid import (
    SysIdData,
    add_measurement_noise,
    base_parameters,
    fit_to_limits,
    generate_data,
    least_squares,
    random_fourier,
    robot_to_theta,
    stacked_regressor,
    with_derivatives,
)
from jaxarm.sysid.estimators import idim_iv, instrumental_variables, simulated_instruments

WINDOW, POLYORDER, DECIMATE = 125, 4, 5   # 0.25 s at 500 Hz (the shipped configs: 251 at 1 kHz), every 5th sample


def _prepare(d):
    f = with_derivatives(SysIdData(t=d.t, q=d.q, tau=d.tau), WINDOW, POLYORDER, filter_torque=False)
    return SysIdData(t=f.t[::DECIMATE], q=f.q[::DECIMATE], tau=f.tau[::DECIMATE], qd=f.qd[::DECIMATE],
                     qdd=f.qdd[::DECIMATE])


def test_iv_with_the_regressor_as_its_own_instrument_is_ols():
    """Z = W: the IV normal equations are the OLS ones, and so is the covariance
    sigma^2 (Z'W)^-1 Z'Z (W'Z)^-1 = sigma^2 (W'W)^-1 (numpy's lstsq and inverse as reference)."""
    rng = np.random.default_rng(0)
    W = rng.standard_normal((300, 5)) * np.array([1.0, 10.0, 0.1, 3.0, 1e-2])
    y = W @ np.arange(1.0, 6.0) + 0.1 * rng.standard_normal(300)
    iv = instrumental_variables(W, y, W, dof=3)
    theta = np.linalg.lstsq(W, y, rcond=None)[0]
    sigma2 = np.sum((y - W @ theta) ** 2) / (300 - 5)
    np.testing.assert_allclose(iv.theta, theta, rtol=1e-10)
    np.testing.assert_allclose(iv.covariance, sigma2 * np.linalg.inv(W.T @ W), rtol=1e-8)


def test_weighted_fits_refuse_zero_reweightings():
    """A weighted fit with no re-weighting would have no weights: refused by name, for WLS and IV."""
    rng = np.random.default_rng(1)
    W, y = rng.standard_normal((30, 2)), rng.standard_normal(30)
    with pytest.raises(ValueError, match=r"least_squares: max_reweightings=0; a weighted fit needs at least 1"):
        least_squares(W, y, 3, weighted=True, max_reweightings=0)
    with pytest.raises(ValueError, match=r"instrumental_variables: max_reweightings=0; a weighted fit needs"):
        instrumental_variables(W, y, W, 3, weighted=True, max_reweightings=0)
    assert least_squares(W, y, 3, max_reweightings=0).theta.shape == (2,)  # unweighted: none needed


@pytest.fixture(scope="module")
def rrpr_eiv():
    """rrpr, 6 s at 500 Hz, 1e-3 rad | m encoder noise (ten times the shipped config's, so that
    the errors-in-variables bias of least squares is tens of standard errors and one draw shows
    it), 1 % torque noise."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = jaxarm.load_robot("rrpr")
    traj = fit_to_limits(robot, random_fourier(robot, 5, 10.0, seed=0), margin=0.1)
    _, clean, _ = generate_data(robot, traj, duration=6.0, rate=500.0, seed=0)
    c = _prepare(clean)
    bp = base_parameters(robot, np.asarray(stacked_regressor(robot, c.q, c.qd, c.qdd)))
    return robot, traj, clean, bp


def test_idim_iv_removes_the_errors_in_variables_bias_of_least_squares(rrpr_eiv):
    robot, traj, clean, bp = rrpr_eiv
    theta = np.asarray(robot_to_theta(robot))
    truth = np.asarray(bp.base(theta))
    ia3 = bp.labels.index("Ia3")
    # The prior model (every parameter +-30 %) fills the directions the base parameters leave
    # free; the instruments depend on the base parameters only.
    prior = theta * (1 + 0.3 * np.random.default_rng(7).uniform(-1, 1, theta.shape))
    instruments = simulated_instruments(robot, bp, prior, traj, clean.t, _prepare)
    noisy, _ = add_measurement_noise(clean, encoder_noise=1e-3, torque_noise=0.01, seed=1000, derivatives="none")
    d = _prepare(noisy)
    Wb = np.asarray(bp.base_regressor(np.asarray(stacked_regressor(robot, d.q, d.qd, d.qdd))))
    y = d.tau.reshape(-1)
    ls = least_squares(Wb, y, robot.dof, weighted=True)
    z_ls = (ls.theta - truth) / ls.std
    assert z_ls[ia3] < -10, z_ls[ia3]          # least squares: the attenuated qdd3 column
    fit = idim_iv(Wb, y, robot.dof, instruments, ls, weighted=True, iterations=3, tol=0.05)
    z_iv = (fit.result.theta - truth) / fit.result.std
    assert abs(z_iv[ia3]) < 3, z_iv[ia3]
    assert np.abs(z_iv).max() < 4, dict(zip(bp.labels, z_iv))
    assert fit.converged and fit.iterations <= 3, fit.changes
    # IV pays for unbiasedness with variance: typically tens of percent, nowhere tenfold.
    ratio = fit.result.std / ls.std
    worst = int(np.argmax(ratio))
    assert np.median(ratio) < 1.5 and ratio[worst] < 10, (bp.labels[worst], float(ratio[worst]), float(np.median(ratio)))


@pytest.mark.slow
def test_iv_coverage_over_400_draws_on_rrpr(tmp_path):
    """configs/sysid/rrpr_iv.yaml (the shipped rrpr data: 1e-4 rad encoder noise, 1 % torque
    noise, SG 251/4, every 10th sample) over 400 fresh noise draws: the errors-in-variables bias
    of WLS on Ia3 (mean z -0.57 over the first 200 of them, docs/sysid.md) is within +-0.1, and
    the standard errors still cover as N(0, 1) does. About 8 CPU-minutes."""
    from pathlib import Path

    import yaml

    from jaxarm.sysid.pipeline import run

    config = yaml.safe_load((Path(__file__).resolve().parents[1] / "configs/sysid/rrpr_iv.yaml").read_text())
    config["free_simulation"] = {"enabled": False}
    metrics = run(config, tmp_path / "run", progress=False)
    cov = metrics["coverage"]
    assert cov["draws"] == 400
    assert abs(cov["mean_z"]["Ia3"]) < 0.1, cov["mean_z"]["Ia3"]
    # Coverage kept: pooled fractions within 1/2/3 SE as N(0, 1) (68.3/95.4/99.73 %), to a few
    # sampling SE of 400 x 29 correlated draws; no parameter's spread of z far from 1.
    assert 0.65 < cov["pooled_within"]["1"] < 0.72 and 0.94 < cov["pooled_within"]["2"] < 0.97
    assert cov["pooled_within"]["3"] > 0.99
    assert 0.8 < cov["z_spread_range"][0] and cov["z_spread_range"][1] < 1.2
    assert max(abs(v) for v in cov["mean_z"].values()) < 0.25
