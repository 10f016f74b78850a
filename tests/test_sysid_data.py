"""Logs: CSV/NPZ round trip, bad files rejected with the documented errors, Savitzky-Golay
derivatives against closed forms, excitation inside the limits, stable simulated tracking."""

import re
import warnings

import numpy as np
import pytest

import jaxarm
from jaxarm.sysid import (
    LogFormatError,
    SysIdData,
    estimate_derivatives,
    evaluate,
    fit_to_limits,
    generate_data,
    load_log,
    position_range,
    random_fourier,
    save_log,
)


def _log(n=2, count=50, with_rates=True):
    t = 0.01 * np.arange(count)
    q = np.stack([np.sin(t * (j + 1)) for j in range(n)], axis=1)
    tau = np.cos(q)
    if with_rates:
        return SysIdData(t=t, q=q, tau=tau, qd=np.gradient(q, t, axis=0), qdd=np.zeros_like(q))
    return SysIdData(t=t, q=q, tau=tau)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
@pytest.mark.parametrize("with_rates", [True, False])
def test_log_round_trip(tmp_path, suffix, with_rates):
    data = _log(with_rates=with_rates)
    path = save_log(tmp_path / f"log{suffix}", data)
    back = load_log(path, dof=2)
    for field in ("t", "q", "tau", "qd", "qdd"):
        a, b = getattr(data, field), getattr(back, field)
        assert (a is None) == (b is None), field
        if a is not None:
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-15, err_msg=field)


def _write_csv(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(str(x) for x in r) for r in rows) + "\n")
    return path


def test_missing_column(tmp_path):
    path = _write_csv(tmp_path / "a.csv", ["t", "q1", "q2", "tau1"], [[0, 0, 0, 0], [1, 0, 0, 0]])
    with pytest.raises(LogFormatError, match=r"tau\d|joint column is missing|mismatched joint counts"):
        load_log(path)
    path = _write_csv(tmp_path / "b.csv", ["time", "q1", "tau1"], [[0, 0, 0], [1, 0, 0]])
    with pytest.raises(LogFormatError, match="no 't' column"):
        load_log(path)
    path = _write_csv(tmp_path / "c.csv", ["t", "q1", "q3", "tau1", "tau2"], [[0, 0, 0, 0, 0], [1, 0, 0, 0, 0]])
    with pytest.raises(LogFormatError, match="joint column is missing"):
        load_log(path)
    np.savez(tmp_path / "d.npz", t=np.arange(3.0), q=np.zeros((3, 2)))
    with pytest.raises(LogFormatError, match=r"missing array\(s\) \['tau'\]"):
        load_log(tmp_path / "d.npz")


def test_non_monotonic_time(tmp_path):
    path = _write_csv(tmp_path / "a.csv", ["t", "q1", "tau1"], [[0, 0, 0], [0.2, 0, 0], [0.1, 0, 0]])
    with pytest.raises(LogFormatError, match=r"strictly increase; t\[2\] = 0.1 follows t\[1\] = 0.2"):
        load_log(path)


def test_nan_values(tmp_path):
    path = _write_csv(tmp_path / "a.csv", ["t", "q1", "tau1"], [[0, 0, 0], [1, "nan", 0], [2, 0, 0]])
    with pytest.raises(LogFormatError, match=r"q holds 1 non-finite value.*row 1, joint 1"):
        load_log(path)
    path = _write_csv(tmp_path / "b.csv", ["t", "q1", "tau1"], [[0, 0, 0], [1, 0, ""], [2, 0, 0]])
    with pytest.raises(LogFormatError, match="tau holds 1 non-finite"):
        load_log(path)


def test_mismatched_lengths(tmp_path):
    np.savez(tmp_path / "a.npz", t=np.arange(4.0), q=np.zeros((4, 2)), tau=np.zeros((3, 2)))
    with pytest.raises(LogFormatError, match="mismatched lengths"):
        load_log(tmp_path / "a.npz")
    (tmp_path / "b.csv").write_text("t,q1,tau1\n0,0,0\n1,0\n")
    with pytest.raises(LogFormatError, match="line 3 has 2 fields"):
        load_log(tmp_path / "b.csv")


def test_wrong_joint_count_and_partial_rates(tmp_path):
    path = save_log(tmp_path / "a.npz", _log(n=3))
    with pytest.raises(LogFormatError, match="the log has 3 joints.*the robot has 4"):
        load_log(path, dof=4)
    # qd without qdd is what most arms log (the Panda's): read, qdd is left to the filter; qdd without qd is not.
    np.savez(tmp_path / "b.npz", t=np.arange(3.0), q=np.zeros((3, 1)), qd=np.ones((3, 1)), tau=np.zeros((3, 1)))
    back = load_log(tmp_path / "b.npz")
    assert back.qdd is None and np.all(back.qd == 1.0)
    np.savez(tmp_path / "b2.npz", t=np.arange(3.0), q=np.zeros((3, 1)), qdd=np.zeros((3, 1)), tau=np.zeros((3, 1)))
    with pytest.raises(LogFormatError, match="has qdd but not qd"):
        load_log(tmp_path / "b2.npz")
    (tmp_path / "c.txt").write_text("t,q1,tau1\n")
    with pytest.raises(LogFormatError, match="unknown log format"):
        load_log(tmp_path / "c.txt")


def test_savitzky_golay_derivatives_match_closed_form():
    """q = sin(w t): qd = w cos, qdd = -w^2 sin; interior error small, noise reduced."""
    dt, w = 1e-3, 2.0 * np.pi * 0.5
    t = dt * np.arange(4000)
    q = np.stack([np.sin(w * t), 0.3 * np.cos(2 * w * t)], axis=1)
    qd_true = np.stack([w * np.cos(w * t), -0.6 * w * np.sin(2 * w * t)], axis=1)
    qdd_true = np.stack([-w**2 * np.sin(w * t), -1.2 * w**2 * np.cos(2 * w * t)], axis=1)
    rng = np.random.default_rng(0)
    _, qd, qdd = estimate_derivatives(t, q + 1e-4 * rng.standard_normal(q.shape), window=401, polyorder=4)
    inner = slice(200, -200)
    assert np.sqrt(np.mean((qd - qd_true)[inner] ** 2)) < 2e-3 * w
    assert np.sqrt(np.mean((qdd - qdd_true)[inner] ** 2)) < 1e-2 * w**2
    with pytest.raises(ValueError, match="strictly increase"):
        estimate_derivatives(np.r_[t[:-1], t[-2]], q, window=401)


@pytest.mark.parametrize("name", ["planar2"])
def test_excitation_respects_limits(name):
    robot = jaxarm.load_robot(name)
    traj = fit_to_limits(robot, random_fourier(robot, 5, 10.0, seed=2), margin=0.1)
    q, qd, _ = (np.asarray(x) for x in evaluate(traj, np.linspace(0, 10.0, 2001)))
    lower, upper = position_range(robot)
    assert np.all(q >= lower[None, :]) and np.all(q <= upper[None, :])
    vlim = np.asarray(robot.velocity_limit)
    assert np.all(np.abs(qd) <= 0.9 * vlim[None, :] + 1e-9)
    # Periodic with exact derivatives: finite differences of q agree with qd.
    np.testing.assert_allclose(np.gradient(q, 10.0 / 2000, axis=0)[5:-5], qd[5:-5], atol=1e-3 * np.abs(qd).max())


def test_simulated_tracking_is_stable_on_the_light_wrist():
    """generate_data(method="simulate") scales its PD gains with each joint's inertia, so rrpr
    (wrist D44 ~ 2e-3 kg m^2 next to a 1 kg rod) tracks the reference; the old fixed gains
    kp = 400, kd = 40 put the wrist's damping pole at kd / D44 ~ 2e4 1/s and the RK4 log is garbage."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = jaxarm.load_robot("rrpr")
    traj = fit_to_limits(robot, random_fourier(robot, 3, 4.0, seed=0), margin=0.3)
    kw = dict(duration=1.0, rate=100.0, method="simulate", integrator="rk4", substeps=2)
    _, clean, _ = generate_data(robot, traj, **kw)
    q_des = np.asarray(evaluate(traj, clean.t)[0])
    swing = np.ptp(q_des, axis=0)
    assert np.all(np.isfinite(clean.q))
    assert np.all(np.max(np.abs(clean.q - q_des), axis=0) < 0.01 * swing)
    _, fixed, _ = generate_data(robot, traj, kp=400.0, kd=40.0, **kw)
    assert not np.max(np.abs(fixed.q - q_des)[:, 3]) < 0.01 * swing[3]


SIM_FAST_TOL = 1e-9  # float64: the row path against the reference, 200 Euler steps of a closed loop [rad | m]


@pytest.mark.extended  # compiles the row path of every simulation; the default suite checks the names
def test_sysid_simulations_on_the_fast_path_equal_the_reference():
    """``dynamics="fast"`` in generate_data(method="simulate"), closed_loop_log (IDIM-IV's
    instruments) and free_simulation: the same logs as the reference dynamics, to round-off. planar2:
    the plumbing is under test here; test_fast_paths ties the row path to the reference on every model."""
    from unittest import mock

    from jaxarm import sim
    from jaxarm.sysid import closed_loop_log
    from jaxarm.sysid.estimators import free_simulation

    robot = jaxarm.load_robot("planar2")
    traj = fit_to_limits(robot, random_fourier(robot, 3, 4.0, seed=0), margin=0.3)
    kw = dict(duration=1.0, rate=200.0, method="simulate", integrator="semi_implicit_euler", substeps=1)
    traced = []  # which dynamics code each call traced: equal logs alone would not show that "fast" ran

    def recording(name, function):
        def wrapped(*args, **kwargs):
            traced.append(name)
            return function(*args, **kwargs)
        return wrapped

    def run(call, dynamics):
        traced.clear()
        with mock.patch.object(sim, "accel_rows", recording("fast", sim.accel_rows)), \
                mock.patch.object(sim, "_reference_acceleration", recording("reference", sim._reference_acceleration)):
            out = call(dynamics)
        assert traced and set(traced) == {dynamics}, (dynamics, traced)
        return out

    logs = {d: run(lambda d: generate_data(robot, traj, dynamics=d, **kw)[1], d) for d in ("reference", "fast")}
    for field in ("q", "qd", "qdd", "tau"):
        scale = max(1.0, float(np.max(np.abs(getattr(logs["reference"], field)))))
        np.testing.assert_allclose(getattr(logs["fast"], field), getattr(logs["reference"], field), rtol=0,
                                   atol=SIM_FAST_TOL * scale, err_msg=field)
    heavier = robot.replace(mass=robot.mass * 1.2)
    loops = {d: run(lambda d: closed_loop_log(heavier, robot, traj, logs["reference"].t,
                                              integrator="semi_implicit_euler", dynamics=d), d)
             for d in ("reference", "fast")}
    np.testing.assert_allclose(loops["fast"].q, loops["reference"].q, rtol=0, atol=SIM_FAST_TOL)
    assert np.max(np.abs(loops["fast"].q - logs["reference"].q)) > 1e-6  # the heavier plant is what ran
    d = logs["reference"]
    free = {dyn: run(lambda dyn: free_simulation(robot, d.t, d.q, d.qd, d.tau, horizon=20, dynamics=dyn), dyn)
            for dyn in ("reference", "fast")}
    np.testing.assert_allclose(free["fast"], free["reference"], rtol=0, atol=SIM_FAST_TOL)


def test_sysid_simulations_refuse_an_unknown_dynamics_by_name():
    from jaxarm.sysid import closed_loop_log
    from jaxarm.sysid.estimators import fit_simulation_error, free_simulation, simulated_instruments

    robot = jaxarm.load_robot("planar2")
    traj = random_fourier(robot, 2, 2.0, seed=0)
    t, q = np.linspace(0.0, 1.0, 11), np.zeros((11, 2))
    expected = r"dynamics='rows'; expected one of \['fast', 'reference'\]"
    with pytest.raises(ValueError, match="generate_data: " + expected):
        generate_data(robot, traj, duration=1.0, rate=10.0, method="simulate", dynamics="rows")
    with pytest.raises(ValueError, match="closed_loop_log: " + expected):
        closed_loop_log(robot, robot, traj, t, dynamics="rows")
    with pytest.raises(ValueError, match="free_simulation: " + expected):
        free_simulation(robot, t, q, q, q, horizon=5, dynamics="rows")
    with pytest.raises(ValueError, match="fit_simulation_error: " + expected):
        fit_simulation_error(robot, t, q, q, [("mass", 0)], dynamics="rows")
    with pytest.raises(ValueError, match="simulated_instruments: " + expected):
        simulated_instruments(robot, None, None, traj, t, lambda d: d, dynamics="rows")


def test_unevenly_spaced_time_is_read_and_named_in_plain_numbers(tmp_path):
    """Real arms log with jitter: a log with a dropped or jittered sample loads (the filters work on
    the true time axis, docs/sysid-logs.md), and ``uneven_steps`` names the first irregular step
    without numpy reprs (``np.float64(...)``) for the code that needs one fixed step."""
    from jaxarm.sysid.data import uneven_steps

    t = 0.01 * np.arange(8)
    t[5:] += 0.005  # one step of 15 ms among 10 ms steps
    rows = [[x, 0.0, 0.0] for x in t]
    path = _write_csv(tmp_path / "a.csv", ["t", "q1", "tau1"], rows)
    np.testing.assert_array_equal(load_log(path).t, t)
    message = uneven_steps(t)
    assert re.search(r"not uniformly spaced: steps range from 0.01 to 0.015 s .*"
                     r"first at row 4: t\[5\] - t\[4\] = 0.055 - 0.04 = 0.015 s", message), message
    assert "np." not in message and "float64" not in message
    # Printing round-off (CSV with 17 significant digits) is not unevenness.
    back = load_log(save_log(tmp_path / "b.csv", _log(count=200)), dof=2)
    assert back.t.shape == (200,) and uneven_steps(back.t) is None
