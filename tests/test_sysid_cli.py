"""The jaxarm-sysid command on a tiny config: run folder contents and the identified YAML round trip."""

import json

import numpy as np
import pytest
import yaml

import jaxarm
from jaxarm.sysid import robot_to_theta
from jaxarm.sysid.cli import main


def test_cli_writes_run_folder_and_loadable_model(tmp_path):
    config = {
        "robot": "planar2", "seed": 0, "output": str(tmp_path / "run"),
        "excitation": {"harmonics": 3, "period": 5.0},
        "data": {"duration": 5.0, "rate": 40.0, "derivatives": "exact"},
        "heldout": {"duration": 2.0, "start": 1.1},
        "estimator": "ols", "fit": {"steps": 100},
        "free_simulation": {"enabled": False},
    }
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
    truth = jaxarm.load_robot("planar2")
    np.testing.assert_allclose(np.asarray(identified.dh_a), np.asarray(truth.dh_a))
    assert identified.dof == truth.dof and identified.joint_types == truth.joint_types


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
    assert "Standard errors over 30 fresh noise draws" in (run / "report.md").read_text()


@pytest.mark.parametrize("coverage, message", [
    ({"draws": -1}, "coverage.draws=-1; expected a non-negative integer"),
    ({"draws": "many"}, "coverage.draws='many'; expected a non-negative integer"),
    ([200], "coverage=\\[200\\]; expected a mapping"),
    ({"draws": 5}, "needs synthetic data .* data.torque_noise > 0 \\(got 0.0\\)"),
])
def test_cli_rejects_bad_coverage_before_any_work(tmp_path, coverage, message):
    config = {"robot": "planar2", "data": {"duration": 1.0, "rate": 40.0}, "coverage": coverage,
              "output": str(tmp_path / "run")}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config))
    with pytest.raises(SystemExit, match=message):
        main([str(path), "--no-progress"])
    assert not (tmp_path / "run").exists()
