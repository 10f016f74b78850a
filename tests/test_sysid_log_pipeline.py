"""``jaxarm-sysid`` on real-log configs (``data.logs``), with a synthetic truth the logs cannot show
directly: several logs with uneven time, torque-sensor offsets and a sharp Coulomb friction that the
initial model lacks; contiguous time-block cross-validation; a held-out log; comparison models;
the run folder; one-line errors."""

import json
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml

import jaxarm
from jaxarm.sysid import evaluate, fit_to_limits, random_fourier, save_log
from jaxarm.sysid.cli import main
from jaxarm.sysid.data import SysIdData
from jaxarm.sysid.joint_models import JointModel, from_dict, joint_torque

# The truth: planar2 with these joint terms on top of its rigid body (its own friction zeroed).
TRUE_OFFSET = np.array([0.30, -0.15])          # N m, torque-sensor offsets
TRUE_FC = np.array([0.8, 0.4])                 # N m, Coulomb level
TRUE_VC = np.array([0.02, 0.03])               # rad/s, smoothing velocity: much sharper than planar2's own
TRUE_FV = np.array([0.25, 0.1])                # N m s/rad
SPEC = JointModel(offset=True, viscous=True, coulomb="identified_smoothing", coulomb_velocity=0.05)
NOISE = 0.01                                   # N m torque noise std


def _truth():
    """planar2 with thick links (its bundled rods are thin: on the boundary of the physical set) and no friction."""
    robot = jaxarm.load_robot("planar2")
    inertia = jnp.asarray([[0.01, 0.0, 0.0], [0.0, 0.0933, 0.0], [0.0, 0.0, 0.0933]])
    return robot.replace(viscous=jnp.zeros(2), coulomb=jnp.zeros(2), inertia=jnp.stack([inertia, inertia]))


def _log(robot, seed, duration, rng):
    """A log at uneven times (steps 2-8 ms), exact q, qd from the trajectory, torque with the joint terms + noise."""
    traj = fit_to_limits(robot, random_fourier(robot, 4, 4.0, seed=seed), margin=0.1)
    steps = rng.uniform(0.002, 0.008, int(duration / 0.004) + 50)
    t = np.cumsum(steps)
    t = t[t < duration]
    q, qd, qdd = (np.asarray(x) for x in evaluate(traj, jnp.asarray(t)))
    tau = np.asarray(jax.vmap(jaxarm.inverse_dynamics, in_axes=(None, 0, 0, 0))(robot, q, qd, qdd))
    params = {"offset": jnp.asarray(TRUE_OFFSET), "fv": jnp.asarray(TRUE_FV), "fc": jnp.asarray(TRUE_FC),
              "vc": jnp.asarray(TRUE_VC)}
    tau = tau + np.asarray(joint_torque(SPEC, params, jnp.asarray(qd))) + NOISE * rng.standard_normal(tau.shape)
    return SysIdData(t=t, q=q, tau=tau, qd=qd)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("logs")
    rng = np.random.default_rng(0)
    truth = _truth()
    paths = [save_log(folder / f"run{k}.npz", _log(truth, seed, 8.0, rng)) for k, seed in enumerate((1, 2))]
    heldout = save_log(folder / "heldout.npz", _log(truth, 7, 4.0, rng))
    # The initial model: masses +25 %, the bundled friction (smooth, no offset).
    initial = jaxarm.load_robot("planar2")
    initial = initial.replace(mass=initial.mass * 1.25)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (folder / "initial.yaml").write_text(yaml.safe_dump(jaxarm.robot_to_dict(initial, source="test")))
    return folder, paths, heldout


def _config(folder, paths, heldout, **extra):
    config = {
        "initial_model": str(folder / "initial.yaml"), "output": str(folder / "run"), "estimator": "wls",
        "data": {"logs": [str(p) for p in paths], "heldout_logs": [str(heldout)],
                 "filter": {"decimate": 4}},
        "joint_model": {"offset": True, "viscous": True, "coulomb": "identified_smoothing",
                        "coulomb_velocity": 0.05},
        "regularization": {"folds": 3, "grid": [1e-6, 1e-4]},
        "fit": {"steps": 100},
        "compare": ["planar2"],
    }
    config.update(extra)
    return config


@pytest.mark.parametrize("nested", [False, pytest.param(True, marks=pytest.mark.extended)])
def test_real_log_pipeline_identifies_offsets_and_friction_the_initial_model_lacks(logs, nested):
    folder, paths, heldout = logs
    path = folder / "config.yaml"
    config = _config(folder, paths, heldout, output=str(folder / f"run-{nested}"))
    config["regularization"]["nested"] = nested
    path.write_text(yaml.safe_dump(config))
    assert main([str(path), "--no-progress"]) == 0
    run = folder / f"run-{nested}"
    for name in ("model.yaml", "joint_model.yaml", "report.md", "metrics.json", "convergence.png",
                 "torque_prediction.png", "residuals.png", "residual_spectrum.png"):
        assert (run / name).is_file(), name
    m = json.loads((run / "metrics.json").read_text())
    assert m["cv_folds"] == 3 and len(m["samples"]["fold_samples"]) == 3
    assert m["regularization"]["nested"] == nested and len(m["regularization"]["nested_weights"]) == 3
    assert m["consistent"] and m["fit_convergence"]["converged"], m["fit_convergence"]
    # Cross-validated (nested) and held-out torque errors at the noise floor, far below the initial model's.
    assert max(m["cv_pooled_rmse"]["identified"]) < 3 * NOISE, m["cv_pooled_rmse"]
    assert m["cv_reduction_vs_initial"]["identified"] > 0.9
    held = m["heldout_torque_rmse"]
    assert max(held["identified"]) < 3 * NOISE and min(held["initial"]) > 10 * NOISE, held
    # The joint terms of the truth, recovered (independent truth: the constants above).
    spec, params = from_dict(yaml.safe_load((run / "joint_model.yaml").read_text()))
    assert spec == SPEC
    np.testing.assert_allclose(np.asarray(params["offset"]), TRUE_OFFSET, atol=0.02)
    np.testing.assert_allclose(np.asarray(params["fc"]), TRUE_FC, rtol=0.1)
    np.testing.assert_allclose(np.asarray(params["fv"]), TRUE_FV, atol=0.05)
    # model.yaml loads as a robot; its masses moved back toward the truth's.
    identified = jaxarm.load_robot(run / "model.yaml")
    truth = _truth()
    assert np.all(np.abs(np.asarray(identified.mass) / np.asarray(truth.mass) - 1) < 0.05)
    report = (run / "report.md").read_text()
    assert "Cross-validated held-out torque RMSE" in report and "| planar2 |" in report


@pytest.mark.parametrize("change, message", [
    ({"joint_model": {"coulom": "tanh"}}, r"joint_model: .*coulom"),
    ({"joint_model": {"coulomb": "lugre"}}, r"joint_model: .*coulomb='lugre'"),
    ({"regularization": {"weight": "auto"}}, r"regularization.weight='auto'; expected a number >= 0 or 'cv'"),
    ({"regularization": {"folds": 1}}, r"regularization.folds=1; expected at least 2"),
    ({"compare": [{"robot": "planar2", "colour": "red"}]}, r"compare\[0\]=.*expected a model name/path"),
    ({"estimator": "iv"}, r"estimator='iv' simulates the experiment.*with a log \(data.path, data.logs\) use 'wls'"),
    ({"estimator": "simulation_error", "fit": {"free": [["mass", 0]]}},
     r"estimator='simulation_error': with data.logs use 'wls' or 'ols'"),
])
def test_real_log_config_errors_are_one_line_with_exit_status_2(logs, capsys, change, message):
    import re

    folder, paths, heldout = logs
    config = _config(folder, paths, heldout, output=str(folder / "bad-run"))
    config.update(change)
    path = folder / "bad.yaml"
    path.write_text(yaml.safe_dump(config))
    assert main([str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(message, err), err
    assert not (folder / "bad-run").exists()


def test_real_log_keys_need_data_logs():
    from jaxarm.sysid.config import ConfigError, validate

    with pytest.raises(ConfigError, match=r"joint_model: goes with data.logs"):
        validate({"initial_model": "planar2", "data": {"path": "x.csv"}, "joint_model": {"offset": True}})
    with pytest.raises(ConfigError, match=r"give data.logs .* or data.path .*, not both"):
        validate({"initial_model": "planar2", "data": {"path": "x.csv", "logs": ["y.csv"]}})
    with pytest.raises(ConfigError, match=r"data.heldout_block.log=3; expected an index 0..0"):
        validate({"initial_model": "planar2", "data": {"logs": ["y.csv"], "heldout_block":
                                                        {"log": 3, "start": 0.0, "stop": 1.0}}})


def test_drop_repeated_states_drops_stale_rereads_and_counts_them():
    from jaxarm.sysid.data import drop_repeated_states

    t = np.arange(6) * 1e-3
    q = np.array([[0.0], [0.1], [0.1], [0.2], [0.2], [0.3]])
    qd = np.array([[1.0], [1.0], [1.0], [1.0], [0.9], [1.0]])   # row 4 repeats q but not qd: motion, kept
    log = SysIdData(t=t, q=q, tau=np.zeros_like(q), qd=qd)
    kept, dropped = drop_repeated_states(log)
    assert dropped == 1 and kept.t.tolist() == [0.0, 1e-3, 3e-3, 4e-3, 5e-3]
    kept, dropped = drop_repeated_states(SysIdData(t=t, q=q, tau=np.zeros_like(q)))  # no qd: positions decide
    assert dropped == 2 and len(kept) == 4


@pytest.mark.extended
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_real_log_pipeline_runs_from_a_config_on_another_arm_rate_and_supplied_derivatives(tmp_path):
    """rrpr (4 joints, one prismatic) logged at 100 Hz with its own qd and qdd (derivatives supplied, so no
    filter runs), one log cut into a training part and a held-out time block: the same pipeline, config only."""
    robot = jaxarm.load_robot("rrpr")
    truth = robot.replace(viscous=jnp.zeros(4), coulomb=jnp.zeros(4))
    traj = fit_to_limits(truth, random_fourier(truth, 4, 6.0, seed=3), margin=0.1)
    t = np.arange(0.0, 18.0, 0.01)
    q, qd, qdd = (np.asarray(x) for x in evaluate(traj, jnp.asarray(t)))
    tau = np.asarray(jax.vmap(jaxarm.inverse_dynamics, in_axes=(None, 0, 0, 0))(truth, q, qd, qdd))
    spec = JointModel(offset=True, viscous=True, coulomb="tanh", coulomb_velocity=0.05)
    offset = np.array([0.2, -0.3, 0.5, 0.01])
    params = {"offset": jnp.asarray(offset), "fv": jnp.asarray([0.3, 0.2, 2.0, 0.01]),
              "fc": jnp.asarray([0.5, 0.4, 3.0, 0.02])}
    tau = tau + np.asarray(joint_torque(spec, params, jnp.asarray(qd)))
    noise = 0.005 * np.sqrt(np.mean(tau**2, axis=0))
    tau = tau + noise * np.random.default_rng(0).standard_normal(tau.shape)
    path = save_log(tmp_path / "rrpr.csv", SysIdData(t=t, q=q, tau=tau, qd=qd, qdd=qdd))
    config = {"initial_model": "rrpr", "output": str(tmp_path / "run"), "estimator": "wls",
              "data": {"logs": [str(path)], "heldout_block": {"start": 12.0, "stop": 18.0}},
              "joint_model": {"offset": True, "viscous": True, "coulomb": "tanh", "coulomb_velocity": 0.05},
              "regularization": {"folds": 3, "grid": [1e-6, 1e-4]}, "fit": {"steps": 200}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    assert main([str(tmp_path / "c.yaml"), "--no-progress"]) == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["samples"]["train_logged"] == 1200 and m["samples"]["heldout_logged"] == 600
    held = m["heldout_torque_rmse"]
    assert np.all(np.asarray(held["identified"]) < 2.0 * noise), (held, noise)
    _, fitted = from_dict(yaml.safe_load((tmp_path / "run" / "joint_model.yaml").read_text()))
    np.testing.assert_allclose(np.asarray(fitted["offset"]), offset, atol=0.05)


def test_a_log_with_fewer_rows_than_parameters_is_refused_by_name(tmp_path, capsys):
    """A log too short to determine the parameters gets an error naming the counts, not estimates of any size."""
    truth = _truth()
    log = _log(truth, 1, 8.0, np.random.default_rng(1))
    short = SysIdData(t=log.t[:5], q=log.q[:5], tau=log.tau[:5], qd=log.qd[:5], qdd=np.zeros_like(log.q[:5]))
    path = save_log(tmp_path / "short.csv", short)
    config = {"initial_model": "planar2", "output": str(tmp_path / "run"), "estimator": "ols",
              "data": {"path": str(path)}, "fit": {"steps": 5}, "free_simulation": {"enabled": False}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    assert main([str(tmp_path / "c.yaml"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "5 sample(s) (x 2 joint(s) = 10 regressor rows) for" in err and "identifiable parameters" in err, err


def test_a_regressor_too_large_for_memory_is_refused_up_front_with_its_size():
    from jaxarm.sysid.config import ConfigError, check_regressor_memory

    assert check_regressor_memory("log", 1000, 4) == 1000 * 4 * 52 * 8
    with pytest.raises(ConfigError, match=r"log: 10000000 samples .* need a 15.5 GiB regressor .*raise data.filter.decimate"):
        check_regressor_memory("log", 10_000_000, 4)
