"""Recovery on synthetic data with fixed seeds (truth = the bundled model's parameters)."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm.sysid import (
    SysIdData,
    base_parameters,
    fit_consistent,
    fit_simulation_error,
    fit_to_limits,
    generate_data,
    is_physically_consistent,
    least_squares,
    random_fourier,
    relative_errors,
    robot_to_theta,
    stacked_regressor,
    torque_rmse,
    with_derivatives,
)
from jaxarm.sysid.estimators import _shooting_problem

NOISE_FREE_TOL = 1e-6      # relative, base parameters
Z_MAX = 3.0                # standard errors
WELL_EXCITED_RSE = 0.01    # relative standard error
WELL_EXCITED_TOL = 0.02    # relative error
RMSE_OVER_NOISE = 1.1

WINDOW, DECIMATE = 251, 10  # Savitzky-Golay window at 1 kHz (0.25 s, as the shipped configs), then every 10th sample


def _filtered(data):
    d = with_derivatives(data, WINDOW, 4, filter_torque=False)
    return SysIdData(t=d.t[::DECIMATE], q=d.q[::DECIMATE], tau=d.tau[::DECIMATE],
                     qd=d.qd[::DECIMATE], qdd=d.qdd[::DECIMATE])


def _raw_tau(data):
    half = WINDOW // 2
    return data.tau[half: len(data) - half][::DECIMATE]


def _problem(name, noisy):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = jaxarm.load_robot(name)
    traj = fit_to_limits(robot, random_fourier(robot, 5, 10.0, seed=0), margin=0.1)
    if not noisy:
        train, _, _ = generate_data(robot, traj, duration=10.0, rate=50.0, seed=1)
        return robot, train, None, None
    kw = dict(rate=1000.0, encoder_noise=1e-4, torque_noise=0.01, derivatives="none")
    train, _, noise = generate_data(robot, traj, duration=20.0, seed=1, **kw)
    held, _, _ = generate_data(robot, traj, duration=6.0, start=3.3, seed=2, **kw)
    return robot, train, held, noise


def _identify(robot, train):
    W = np.asarray(stacked_regressor(robot, train.q, train.qd, train.qdd))
    y = train.tau.reshape(-1)
    bp = base_parameters(robot, W)
    return W, y, bp


@pytest.mark.parametrize("name", ["rrpr", pytest.param("puma560", marks=pytest.mark.extended)])
def test_noise_free_recovers_base_parameters(name):
    robot, train, _, _ = _problem(name, noisy=False)
    W, y, bp = _identify(robot, train)
    truth = np.asarray(bp.base(robot_to_theta(robot)))
    for weighted in (False, True):
        ls = least_squares(bp.base_regressor(W), y, robot.dof, weighted=weighted)
        assert relative_errors(ls.theta, truth).max() < NOISE_FREE_TOL


@pytest.fixture(scope="module")
def noisy_rrpr():
    robot, train, held, noise = _problem("rrpr", noisy=True)
    train_f, held_f = _filtered(train), _filtered(held)
    W, y, bp = _identify(robot, train_f)
    return robot, train_f, held_f, _raw_tau(held), noise, W, y, bp


def test_noisy_wls_within_standard_errors(noisy_rrpr):
    robot, train, held, held_tau, noise, W, y, bp = noisy_rrpr
    truth = np.asarray(bp.base(robot_to_theta(robot)))
    ls = least_squares(bp.base_regressor(W), y, robot.dof, weighted=True)
    z = np.abs(ls.theta - truth) / ls.std
    assert z.max() < Z_MAX, dict(zip(bp.labels, z))
    well = ls.std / np.abs(ls.theta) < WELL_EXCITED_RSE
    assert well.sum() >= 5
    assert relative_errors(ls.theta, truth)[well].max() < WELL_EXCITED_TOL
    Wh = np.asarray(stacked_regressor(robot, held.q, held.qd, held.qdd))
    pred = (np.asarray(bp.base_regressor(Wh)) @ ls.theta).reshape(-1, robot.dof)
    assert np.all(torque_rmse(pred, held_tau) / noise < RMSE_OVER_NOISE)


def test_wls_covariance_is_that_of_its_own_weights(noisy_rrpr):
    """The reported covariance is inv(Wb' S^-1 Wb) for the reported per-joint residual std S
    (a single OLS-residual re-weighting over-estimated the quiet joints' std and left the
    covariance of the first weights: on this problem the reported SE were up to 8% too large)."""
    robot, train, held, held_tau, noise, W, y, bp = noisy_rrpr
    Wb = np.asarray(bp.base_regressor(W))
    ls = least_squares(Wb, y, robot.dof, weighted=True)
    samples = Wb.shape[0] // robot.dof
    s = np.tile(1 / ls.joint_sigma**2, samples)
    own = np.linalg.inv(Wb.T @ (Wb * s[:, None]))
    np.testing.assert_allclose(ls.std, np.sqrt(np.diag(own)), rtol=2e-3)


@pytest.mark.extended  # 300 WLS fits (~40 s); test_noisy_wls_within_standard_errors checks one draw by default
def test_wls_standard_errors_are_calibrated(noisy_rrpr):
    """Over 300 torque-noise draws on a fixed regressor, each parameter's error in units of its
    reported SE has unit spread and no offset: the SE mean what they say (the 3-SE criterion of
    the issue is a statement about them)."""
    robot, train, held, held_tau, noise, W, y, bp = noisy_rrpr
    Wb = np.asarray(bp.base_regressor(W))
    truth = np.asarray(bp.base(robot_to_theta(robot)))
    clean = (Wb @ truth).reshape(-1, robot.dof)
    rng = np.random.default_rng(2026)
    draws = 300
    z = np.empty((draws, bp.count))
    for d in range(draws):
        yd = (clean + noise[None, :] * rng.standard_normal(clean.shape)).reshape(-1)
        ls = least_squares(Wb, yd, robot.dof, weighted=True)
        z[d] = (ls.theta - truth) / ls.std
    spread_tol = 4 / np.sqrt(2 * draws)      # 4 sampling SE of a standard deviation
    assert np.all(np.abs(z.std(axis=0) - 1) < spread_tol), dict(zip(bp.labels, z.std(axis=0)))
    assert np.all(np.abs(z.mean(axis=0)) < 4 / np.sqrt(draws)), dict(zip(bp.labels, z.mean(axis=0)))
    assert abs(np.mean(np.abs(z) < 3) - 0.9973) < 0.004


def _loss_lower_bound(W, y, weights, dof):
    """The fit's normalised loss can fall no lower than unconstrained weighted least squares
    (numpy's lstsq, on the same QR-compressed residual the fit minimises)."""
    w = np.tile(weights, W.shape[0] // dof)
    Q, R = np.linalg.qr(W * w[:, None])
    c = Q.T @ (w * y)
    x = np.linalg.lstsq(R, c, rcond=1e-13)[0]
    return np.sum((R @ x - c) ** 2) / np.sum((w * y) ** 2)


# Our LM by default; the whitened L-BFGS and optimistix's LM (the comparison of docs/sysid.md) with -m extended.
@pytest.mark.parametrize("solver", ["lm", pytest.param("lbfgs", marks=pytest.mark.extended),
                                    pytest.param("optimistix_lm", marks=pytest.mark.extended)])
def test_consistent_fit_is_physical_and_as_accurate_as_least_squares(noisy_rrpr, solver):
    if solver == "optimistix_lm":
        pytest.importorskip("optimistix")
    robot, train, held, held_tau, noise, W, y, bp = noisy_rrpr
    theta_true = np.asarray(robot_to_theta(robot))
    truth = np.asarray(bp.base(theta_true))
    ls = least_squares(bp.base_regressor(W), y, robot.dof, weighted=True)
    prior = theta_true * (1 + 0.3 * np.random.default_rng(7).uniform(-1, 1, theta_true.shape))
    fit = fit_consistent(W, y, robot.dof, prior, projection=bp.projection, weights=1 / ls.joint_sigma,
                         steps=300, solver=solver, chi2_tol=1e-3)
    assert is_physically_consistent(fit.theta).all()
    # Ours stops by the chi^2 rule (<= 1e-3 per iteration for 10 iterations), not by running out
    # of iterations, and says when; optimistix's Cauchy rule (parameter and loss changes within
    # 1e-10 relative) is not met in 300 iterations here (docs/sysid.md, solver comparison).
    if solver != "optimistix_lm":
        assert fit.convergence.converged and fit.convergence.iteration < 300, fit.convergence
    # Converged: within 1e-4 of the unconstrained optimum (the constraint is active on link 3 here).
    bound = _loss_lower_bound(W, y, 1 / ls.joint_sigma, robot.dof)
    assert bound <= fit.history[-1] <= (1 + 1e-4) * bound, (fit.history[-1], bound)
    base = np.asarray(bp.base(fit.theta))
    z = np.abs(base - truth) / ls.std
    assert z.max() < Z_MAX
    well = ls.std / np.abs(ls.theta) < WELL_EXCITED_RSE
    assert relative_errors(base, truth)[well].max() < WELL_EXCITED_TOL
    # "At least the accuracy of plain least squares", judged on held-out torque prediction.
    Wh = np.asarray(stacked_regressor(robot, held.q, held.qd, held.qdd))
    pred = (Wh @ fit.theta).reshape(-1, robot.dof)
    pred_ls = (np.asarray(bp.base_regressor(Wh)) @ ls.theta).reshape(-1, robot.dof)
    rmse, rmse_ls = torque_rmse(pred, held_tau), torque_rmse(pred_ls, held_tau)
    assert np.all(rmse / noise < RMSE_OVER_NOISE)
    assert np.all(rmse <= 1.01 * rmse_ls), (rmse, rmse_ls)
    # ... and on the base parameters, in standard-error units as a whole.
    assert np.linalg.norm(z) <= 1.01 * np.linalg.norm(np.abs(ls.theta - truth) / ls.std)


def test_simulation_error_fit_recovers_mass_and_friction():
    """planar2 with friction; the initial model has m2 +30%, viscous -30%, Coulomb +30%;
    only noisy positions (1e-3 rad) and the applied efforts are logged."""
    true = jaxarm.load_robot("planar2")
    true = true.replace(viscous=jnp.array([0.5, 0.3]), coulomb=jnp.array([0.3, 0.2]))
    traj = fit_to_limits(true, random_fourier(true, 3, 4.0, seed=1), margin=0.3)
    kw = dict(integrator="semi_implicit_euler", substeps=1)
    data, _, _ = generate_data(true, traj, duration=3.0, rate=100.0, encoder_noise=1e-3, method="simulate",
                               derivatives="none", seed=0, **kw)
    smooth = with_derivatives(data, 21, 3, filter_torque=False, trim=False)
    init = true.replace(mass=true.mass.at[1].multiply(1.3), viscous=true.viscous * 0.7, coulomb=true.coulomb * 1.3)
    free = [("mass", 1), ("viscous", 0), ("viscous", 1), ("coulomb", 0), ("coulomb", 1)]
    # At 100 Hz the default joint-limit spring-damper is unstable under semi-implicit Euler, and the
    # simulator says so; the excitation uses at most 70 % of each joint's range (fit_to_limits, margin=0.3).
    with pytest.warns(jaxarm.StiffLimitWarning, match="semi_implicit_euler with step dt/substeps=0.01 s"):
        fit = fit_simulation_error(init, data.t, data.q, data.tau, free, window=25, steps=40, position_noise=1e-3,
                                   qd_init=smooth.qd, **kw)
    np.testing.assert_allclose(float(fit.robot.mass[1]), 1.0, rtol=0.02)
    np.testing.assert_allclose(np.asarray(fit.robot.viscous), [0.5, 0.3], rtol=0.1)
    np.testing.assert_allclose(np.asarray(fit.robot.coulomb), [0.3, 0.2], rtol=0.1)
    assert fit.history[-1] < 1e-3 * fit.history[0]


def test_shooting_jacobian_matches_jacfwd():
    """The window-by-window Jacobian of the multiple-shooting residuals equals jax.jacfwd of the
    whole residual vector (at a point away from the start, with continuity terms)."""
    true = jaxarm.load_robot("planar2").replace(viscous=jnp.array([0.5, 0.3]), coulomb=jnp.array([0.3, 0.2]))
    t = 0.01 * np.arange(50)  # any log will do: the check is on derivatives, not on the fit
    q = np.stack([np.sin(2 * t), 0.5 * np.cos(3 * t)], axis=1)
    tau = np.stack([2 * np.cos(t), np.sin(4 * t)], axis=1)
    residuals, jacobian, x0 = _shooting_problem(
        true, t, q, tau, [("mass", 1), ("coulomb", 0)], window=12, position_noise=1e-3,
        continuity_weight=2.0, qd_init=None, velocity_unit=0.01, integrator="semi_implicit_euler", substeps=1)
    x = x0 + 0.1 * jnp.sin(jnp.arange(x0.shape[0], dtype=x0.dtype))
    with pytest.warns(jaxarm.StiffLimitWarning):  # 100 Hz Euler steps, as in the test above
        expected = np.asarray(jax.jit(jax.jacfwd(residuals))(x))
        computed = np.asarray(jax.jit(jacobian)(x))
    np.testing.assert_allclose(computed, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


@pytest.mark.slow
def test_simulation_error_fit_on_rrpr():
    """configs/sysid/rrpr_simerr.yaml's problem: rod mass +30%, all viscous -30%, all Coulomb
    +30%; positions with 1e-3 rad | m noise at 100 Hz, 3 s (about 1 min on 2 cores)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        true = jaxarm.load_robot("rrpr")
    traj = fit_to_limits(true, random_fourier(true, 3, 4.0, seed=0), margin=0.3)
    kw = dict(integrator="rk4", substeps=2)
    data, _, _ = generate_data(true, traj, duration=3.0, rate=100.0, encoder_noise=1e-3, method="simulate",
                               derivatives="none", seed=0, **kw)
    smooth = with_derivatives(data, 21, 3, filter_torque=False, trim=False)
    free = [("mass", 2)] + [("viscous", j) for j in range(4)] + [("coulomb", j) for j in range(4)]
    init = true.replace(mass=true.mass.at[2].multiply(1.3), viscous=true.viscous * 0.7, coulomb=true.coulomb * 1.3)
    fit = fit_simulation_error(init, data.t, data.q, data.tau, free, window=25, steps=40, position_noise=1e-3,
                               qd_init=smooth.qd, **kw)
    np.testing.assert_allclose(float(fit.robot.mass[2]), float(true.mass[2]), rtol=0.01)
    np.testing.assert_allclose(np.asarray(fit.robot.viscous), np.asarray(true.viscous), rtol=0.1)
    np.testing.assert_allclose(np.asarray(fit.robot.coulomb), np.asarray(true.coulomb), rtol=0.1)
