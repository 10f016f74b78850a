"""The jaxarm-sysid command on tiny configs: run folder contents, the identified YAML round trip,
sample counts, convergence report, logs with qd/qdd (decimation, the initial model as prior),
one-line errors."""

import json
import re
import warnings

import jax
import numpy as np
import pytest
import yaml

import jaxarm
from jaxarm.sysid import fit_to_limits, generate_data, load_log, random_fourier, robot_to_theta, save_log
from jaxarm.sysid.cli import main


def _samples_in_report(report):
    """(logged, used) pairs of the report's sample line, training log first."""
    return [tuple(map(int, m)) for m in re.findall(r"(\d+) samples logged, (\d+) used", report)]


def _tiny_planar2(output):
    """planar2, exact derivatives, OLS: the smallest complete run."""
    return {
        "robot": "planar2", "seed": 0, "output": str(output),
        "excitation": {"harmonics": 3, "period": 5.0},
        "data": {"duration": 5.0, "rate": 40.0, "derivatives": "exact"},
        "heldout": {"duration": 2.0, "start": 1.1},
        "estimator": "ols", "fit": {"steps": 100},
        "free_simulation": {"enabled": False},
    }


def test_cli_writes_run_folder_and_loadable_model(tmp_path):
    config = _tiny_planar2(tmp_path / "run")
    path = tmp_path / "planar2.yaml"
    path.write_text(yaml.safe_dump(config))
    assert main([str(path), "--no-progress"]) == 0
    run = tmp_path / "run"
    for name in ("model.yaml", "report.md", "metrics.json", "convergence.png", "torque_prediction.png"):
        assert (run / name).is_file(), name
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["base_count"] == 11 and metrics["consistent"]
    assert metrics["max_rel_err_ls"] < 1e-6
    identified = jaxarm.load_robot(run / "model.yaml")
    # The YAML holds exactly the identified parameter vector.
    np.testing.assert_allclose(np.asarray(robot_to_theta(identified)), metrics["identified_theta"],
                               rtol=1e-12, atol=1e-15)
    report = (run / "report.md").read_text()
    assert "Non-identifiable on their own" in report and "| base parameter |" in report
    # Exact derivatives, no decimation: every logged sample is fitted, and both files say so.
    samples = metrics["samples"]
    assert samples["train_logged"] == samples["train_fitted"] == 200 and samples["heldout_compared"] == 80
    assert _samples_in_report(report) == [(200, 200), (80, 80)]
    # The fit says whether, on which rule and when it stopped. Noise-free planar2 has massless
    # directions on the boundary of the consistent set, which the log-Cholesky variables only
    # approach: the loss still falls ~0.5 % per iteration at 100, and the run says so.
    conv = metrics["fit_convergence"]
    assert conv == {"converged": False, "criterion": "max_steps", "iteration": 100, "iterations": 100,
                    "max_steps": 100}
    assert metrics["fit_iterations"] == 100
    assert "Consistent fit (lm): did not converge: stopped after the 100 allowed iterations (max_steps)." in report
    truth = jaxarm.load_robot("planar2")
    np.testing.assert_allclose(np.asarray(identified.dh_a), np.asarray(truth.dh_a))
    assert identified.dof == truth.dof and identified.joint_types == truth.joint_types


def test_sysid_run_computes_in_float64_and_restores_x64(tmp_path):
    """``jaxarm.sysid.pipeline.run`` called with x64 off (as from a float32 session) on the tiny config
    above: exact-data OLS recovers the parameters to float64 accuracy, and x64 is still off after.
    (Next to the test above, whose compiled float64 programs it reuses: the same config.)"""
    from jaxarm.sysid.pipeline import run

    with jax.enable_x64(False):
        metrics = run(_tiny_planar2(tmp_path / "run"), progress=False)
        assert not jax.config.jax_enable_x64
    assert metrics["max_rel_err_ls"] < 1e-6  # float32 least squares would not get there


def test_cli_coverage_and_filter_bias(tmp_path):
    """``coverage: {draws}`` repeats the fit over fresh noise draws; with derivatives estimated by
    the filter the report carries the filter bias. On this small problem the filter bias is
    tiny and the standard errors cover the truth as N(0, 1) would (3 SE: 99.73 %)."""
    config = {
        "robot": "planar2", "seed": 0, "output": str(tmp_path / "run"),
        "excitation": {"harmonics": 3, "period": 5.0},
        "data": {"duration": 10.0, "rate": 200.0, "encoder_noise": 1e-5, "torque_noise": 0.01,
                 "derivatives": "none", "filter": {"window": 31, "polyorder": 4, "decimate": 2}},
        "heldout": {"duration": 2.0, "start": 1.1},
        "estimator": "wls", "fit": {"steps": 50},
        "free_simulation": {"enabled": False},
        "coverage": {"draws": 30},
    }
    path = tmp_path / "planar2.yaml"
    path.write_text(yaml.safe_dump(config))
    assert main([str(path), "--no-progress"]) == 0
    run = tmp_path / "run"
    for name in ("coverage.png", "coverage.npz"):
        assert (run / name).is_file(), name
    metrics = json.loads((run / "metrics.json").read_text())
    cov = metrics["coverage"]
    assert cov["draws"] == 30
    z = np.load(run / "coverage.npz")["z"]
    assert z.shape == (30, metrics["base_count"])
    assert cov["pooled_within"]["3"] == np.mean(np.abs(z) < 3)
    assert cov["pooled_within"]["3"] > 0.97 and 0.6 < cov["pooled_within"]["1"] < 0.78
    assert metrics["filter_bias_max_z"] < 0.3
    report = (run / "report.md").read_text()
    assert "Standard errors over 30 fresh noise draws" in report
    # 2000 logged; the 31-sample filter trims 15 at each end (1970), every 2nd kept: 985, and
    # report.md and metrics.json give the same counts under the same names.
    samples = metrics["samples"]
    assert (samples["train_logged"], samples["train_fitted"]) == (2000, 985)
    assert samples["regressor_rows"] == 985 * 2
    assert _samples_in_report(report) == [(2000, 985), (400, 185)]
    assert "the 31-sample derivative filter trims 15 at each end; 1 in 2 kept" in report


@pytest.mark.parametrize("coverage, message", [
    ({"draws": -1}, "coverage.draws=-1; expected a non-negative integer"),
    ({"draws": "many"}, "coverage.draws='many'; expected an integer"),
    ([200], "coverage=\\[200\\]; expected a mapping"),
    ({"draws": 5}, "needs synthetic data .* data.torque_noise > 0 \\(got 0.0\\)"),
])
def test_cli_rejects_bad_coverage_before_any_work(tmp_path, capsys, coverage, message):
    config = {"robot": "planar2", "data": {"duration": 1.0, "rate": 40.0}, "coverage": coverage,
              "output": str(tmp_path / "run")}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config))
    assert main([str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and err.count("\n") == 1, err
    assert not (tmp_path / "run").exists()


def _planar2_log(tmp_path, name="log.csv", count_s=5.0, rate=40.0):
    """A planar2 log with exact qd, qdd (5 s at 40 Hz: 200 samples) and a starting model whose
    masses and friction are off, as a YAML file."""
    true = jaxarm.load_robot("planar2")
    traj = fit_to_limits(true, random_fourier(true, 3, 5.0, seed=0), margin=0.1)
    log, _, _ = generate_data(true, traj, duration=count_s, rate=rate, seed=0)
    initial = true.replace(mass=true.mass * 1.2, viscous=true.viscous + 0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (tmp_path / "initial.yaml").write_text(yaml.safe_dump(jaxarm.robot_to_dict(initial, source="test")))
    return save_log(tmp_path / name, log), initial


def test_cli_log_with_rates_is_decimated_and_keeps_the_initial_model_as_prior(tmp_path):
    """A log that carries qd/qdd: ``filter.decimate`` keeps every 3rd sample (no filter runs);
    the prior is the initial model itself, so every parameter the data cannot see keeps the
    initial model's value (not a random +-30 % copy); a 2-step budget is reported as not converged."""
    path, initial = _planar2_log(tmp_path)
    log = load_log(path)
    config = {"initial_model": str(tmp_path / "initial.yaml"), "output": str(tmp_path / "run"),
              "data": {"path": str(path), "filter": {"decimate": 3}}, "estimator": "ols",
              "fit": {"steps": 2}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    assert main([str(tmp_path / "c.yaml"), "--no-progress"]) == 0
    run = tmp_path / "run"
    metrics = json.loads((run / "metrics.json").read_text())
    report = (run / "report.md").read_text()
    assert metrics["samples"]["train_logged"] == 200 and metrics["samples"]["train_fitted"] == 67
    assert _samples_in_report(report)[0] == (200, 67) and "1 in 3 kept" in report
    assert metrics["prior"] == "the initial model itself"
    conv = metrics["fit_convergence"]
    assert not conv["converged"] and conv["criterion"] == "max_steps" and conv["iterations"] == 2
    assert "did not converge: stopped after the 2 allowed iterations" in report
    # The prior is the initial model exactly (the old default was a +-30 % random copy of it).
    np.testing.assert_array_equal(metrics["prior_theta"], np.asarray(robot_to_theta(initial)))
    np.testing.assert_allclose(metrics["heldout_torque_rmse"]["prior"],
                               np.sqrt(np.mean((np.asarray(jax.vmap(jaxarm.inverse_dynamics, in_axes=(None, 0, 0, 0))(
                                   initial, log.q[::3], log.qd[::3], log.qdd[::3])) - log.tau[::3]) ** 2, axis=0)),
                               rtol=1e-9)


def test_cli_log_errors_are_one_line_with_exit_status_2(tmp_path, capsys):
    path, _ = _planar2_log(tmp_path)
    text = path.read_text().splitlines()
    (tmp_path / "repeated.csv").write_text("\n".join(text[:10] + [text[9]] + text[10:]) + "\n")  # a row twice
    (tmp_path / "uneven.csv").write_text("\n".join(text[:10] + text[11:]) + "\n")  # one sample dropped
    base = {"initial_model": "planar2", "output": str(tmp_path / "run")}
    cases = [
        ({"data": {"path": str(tmp_path / "repeated.csv")}}, "time must strictly increase"),
        ({"data": {"path": str(tmp_path / "uneven.csv")}, "estimator": "simulation_error",
          "fit": {"free": [["mass", 0]]}}, "steps the simulator at one fixed dt, but time is not uniformly spaced"),
        ({"data": {"path": str(tmp_path / "none.csv")}}, "no such log file"),
        ({"data": {"path": str(path), "filter": {"window": 21}}},
         "data.filter: ['window'] set, but the log carries qd and qdd"),
    ]
    for extra, message in cases:
        (tmp_path / "c.yaml").write_text(yaml.safe_dump({**base, **extra}))
        assert main([str(tmp_path / "c.yaml"), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert err.startswith("jaxarm-sysid: error: ") and message in err and err.count("\n") == 1, err
        assert "Traceback" not in err and "np.float64" not in err


def test_the_pipelines_former_cli_names_warn_and_still_work():
    """``jaxarm.sysid.cli.run`` / ``.load_config`` (and the stage functions) moved to
    ``jaxarm.sysid.pipeline``: deprecated aliases for one release."""
    from jaxarm.sysid import cli, pipeline

    for name in ("run", "load_config", "_models"):
        with pytest.warns(DeprecationWarning, match=rf"jaxarm\.sysid\.cli\.{name} is deprecated; use "
                                                     rf"jaxarm\.sysid\.pipeline\.{name}"):
            assert getattr(cli, name) is getattr(pipeline, name)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        cli.nothing  # noqa: B018

