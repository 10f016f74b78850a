"""The jaxarm-sysid config: unknown keys at every level, keys that would do nothing, the model
keys of synthetic data and of logs, one-line errors with a non-zero exit. No identification runs
here (validation happens before any work), so these are fast."""

import pytest
import yaml

from jaxarm.sysid.cli import main
from jaxarm.sysid.config import ConfigError, validate

SYNTHETIC = {"robot": "planar2", "data": {"duration": 1.0, "rate": 40.0}}


@pytest.mark.parametrize("config, message", [
    ({**SYNTHETIC, "estimater": "wls"}, r"^unknown key\(s\) \['estimater'\]; valid: \[.*'estimator'"),
    ({**SYNTHETIC, "fit": {"step": 5}}, r"^fit: unknown key\(s\) \['step'\]; valid: \[.*'steps'"),
    ({**SYNTHETIC, "data": {"duration": 1.0, "derivatives": "none", "filter": {"decimat": 10}}},
     r"^data.filter: unknown key\(s\) \['decimat'\]; valid: \['decimate', 'filter_torque', 'polyorder', 'window'\]"),
    ({**SYNTHETIC, "excitation": {"harmonic": 3}}, r"^excitation: unknown key\(s\) \['harmonic'\]"),
    ({**SYNTHETIC, "heldout": {"length": 3}}, r"^heldout: unknown key\(s\) \['length'\]"),
    ({**SYNTHETIC, "prior": {"perturb": 0.1}}, r"^prior: unknown key\(s\) \['perturb'\]"),
    ({**SYNTHETIC, "free_simulation": {"horizn": 5}}, r"^free_simulation: unknown key\(s\) \['horizn'\]"),
    ({**SYNTHETIC, "coverage": {"draw": 5}}, r"^coverage: unknown key\(s\) \['draw'\]"),
    ({**SYNTHETIC, "estimator": "iv", "iv": {"iteration": 2}}, r"^iv: unknown key\(s\) \['iteration'\]"),
])
def test_unknown_keys_are_rejected_at_every_level(config, message):
    with pytest.raises(ConfigError, match=message):
        validate(config)


@pytest.mark.parametrize("config, message", [
    ({**SYNTHETIC, "fit": {"steps": "many"}}, r"fit.steps='many'; expected an integer"),
    ({**SYNTHETIC, "data": {"rate": True}}, r"data.rate=True; expected a number"),
    ({**SYNTHETIC, "estimator": "tls"}, r"estimator='tls'; expected one of \['ols', 'wls', 'iv', 'simulation_error'\]"),
    ({**SYNTHETIC, "fit": {"solver": "newton"}}, r"fit.solver='newton'; expected one of \['lm', 'lbfgs', 'optimistix_lm'\]"),
    ({**SYNTHETIC, "fit": {"free": [["mass", 1]]}}, r"fit.free: for estimator 'simulation_error'"),
    ({**SYNTHETIC, "iv": {"iterations": 2}}, r"iv: settings of estimator 'iv'"),
    ({**SYNTHETIC, "data": {"derivatives": "exact", "filter": {"window": 21}}},
     r"data.filter.window: data.derivatives is 'exact'.*only data.filter.decimate applies"),
    ({"initial_model": "planar2", "data": {"path": "log.csv", "rate": 100.0}},
     r"data.rate: for synthetic data only"),
    ({"initial_model": "planar2", "data": {"path": "log.csv"}, "estimator": "iv"}, r"estimator='iv' simulates"),
    ({**SYNTHETIC, "data": {"derivatives": "none", "filter": {"window": 30}}}, r"window=30: expected an odd number"),
    ({**SYNTHETIC, "data": {"dynamics": "rows"}}, r"data.dynamics='rows'; expected one of \['fast', 'reference'\]"),
])
def test_values_and_combinations_that_would_do_nothing_are_rejected(config, message):
    with pytest.raises(ConfigError, match=message):
        validate(config)


def test_model_keys_of_logs_and_synthetic_data():
    notes = []
    # With a log, 'robot' is the starting model: the old key still works, with a note.
    cfg = validate({"robot": "planar2", "data": {"path": "log.csv"}}, warn=notes.append)
    assert cfg["initial_model"] == "planar2" and cfg["robot"] is None
    assert len(notes) == 1 and "call the key 'initial_model'" in notes[0]
    # ... whose default prior is the model itself (no random copy); synthetic data keep +-30 %.
    assert cfg["prior"]["perturbation"] == 0.0
    assert validate(SYNTHETIC)["prior"]["perturbation"] == 0.3
    cfg = validate({"initial_model": "planar2", "data": {"path": "log.csv"}}, warn=notes.append)
    assert len(notes) == 1 and cfg["initial_model"] == "planar2"
    with pytest.raises(ConfigError, match="give 'initial_model' .* and not 'robot' as well"):
        validate({"robot": "planar2", "initial_model": "planar2", "data": {"path": "log.csv"}})
    with pytest.raises(ConfigError, match="initial_model is the starting model of a log"):
        validate({**SYNTHETIC, "initial_model": "planar2"})
    with pytest.raises(ConfigError, match="with a log .*give 'initial_model'"):
        validate({"data": {"path": "log.csv"}})


def test_config_errors_are_one_line_with_exit_status_2(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({**SYNTHETIC, "fit": {"step": 5}, "output": str(tmp_path / "run")}))
    assert main([str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jaxarm-sysid: error: fit: unknown key(s) ['step']") and "\n" not in err
    assert "Traceback" not in err and not (tmp_path / "run").exists()
    assert main([str(tmp_path / "missing.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_train_env_kwarg_errors_are_one_line_with_exit_status_2(tmp_path, capsys):
    """Issue 13's error item covers jaxarm-train too: an env kwarg the env rejects
    (``action_mode: pdd``) is a one-line message with exit status 2, before a run folder exists.
    (Here because that item was done with jaxarm-sysid's; it belongs with the train tests.)"""
    pytest.importorskip("gymnasium")
    from jaxarm.train.cli import main as train_main

    for kwargs, message in (({"robot": "rrpr", "action_mode": "pdd"}, "env_kwargs: action_mode='pdd'; expected one of"),
                            ({"robot": "rrpr", "action_mod": "pd"}, "unknown keyword argument(s) ['action_mod']")):
        path = tmp_path / "bad.yaml"
        path.write_text(yaml.safe_dump({"env_id": "jaxarm/Reach-v0", "env_kwargs": kwargs, "algo": "PPO",
                                        "run_dir": str(tmp_path / "run")}))
        assert train_main([str(path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("jaxarm-train: error: ") and message in err and err.count("\n") == 1, err
        assert not (tmp_path / "run").exists()
