"""Limits on work in ``jaxarm-sysid``: the run's peak memory is estimated and a run above the limit
is refused up front with the estimate; a log without a held-out log builds its regressor once; the
consistent fit gets a compressed problem with the same objective. (Timings and measured memory are
in docs/errors.md, not tested.)"""

import importlib

import numpy as np
import pytest
import yaml

import jaxarm
from jaxarm.sysid import config as sc
from jaxarm.sysid.cli import main
from jaxarm.sysid.config import ConfigError, check_regressor_memory, run_memory_estimate
from jaxarm.sysid.pipeline import _compressed

sr = importlib.import_module("jaxarm.sysid.regressor")  # the package's ``regressor`` is the function


def _csv(path, samples=400, seed=0):
    """A planar2 CSV log with q, qd, qdd from sinusoids and the inverse dynamics' efforts + noise."""
    import jax

    robot = jaxarm.load_robot("planar2")
    t = np.arange(samples) * 0.005
    w = np.array([[1.1, 2.3], [0.7, 1.9]])
    q = np.stack([0.5 * np.sin(w[j, 0] * t) + 0.3 * np.sin(w[j, 1] * t + j) for j in range(2)], axis=1)
    qd = np.stack([0.5 * w[j, 0] * np.cos(w[j, 0] * t) + 0.3 * w[j, 1] * np.cos(w[j, 1] * t + j)
                   for j in range(2)], axis=1)
    qdd = np.stack([-0.5 * w[j, 0] ** 2 * np.sin(w[j, 0] * t) - 0.3 * w[j, 1] ** 2 * np.sin(w[j, 1] * t + j)
                    for j in range(2)], axis=1)
    tau = np.asarray(jax.vmap(jaxarm.inverse_dynamics, in_axes=(None, 0, 0, 0))(robot, q, qd, qdd))
    tau = tau + 0.01 * np.random.default_rng(seed).standard_normal(tau.shape)
    header = "t,q1,q2,qd1,qd2,qdd1,qdd2,tau1,tau2"
    np.savetxt(path, np.column_stack([t, q, qd, qdd, tau]), delimiter=",", header=header, comments="")
    return path


def _config(tmp_path, **data):
    config = {"initial_model": "planar2", "output": str(tmp_path / "run"), "estimator": "wls",
              "data": {"path": str(_csv(tmp_path / "log.csv")), **data}, "fit": {"steps": 5},
              "free_simulation": {"enabled": False}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(config))
    return tmp_path / "c.yaml"


def test_a_run_above_the_limit_is_refused_with_its_estimated_peak_and_the_fix():
    samples, dof = 10_000, 4
    size = samples * dof * 13 * dof * 8                       # float64 (N n, 13 n) regressor
    peak = run_memory_estimate(samples, dof)
    assert peak > size                                        # the run holds more than the regressor
    assert check_regressor_memory("log", samples, dof, limit=peak) == size      # at the limit: accepted
    with pytest.raises(ConfigError) as err:
        check_regressor_memory("training log", samples, dof, limit=peak - 1)
    text = str(err.value)
    assert text.startswith("training log: 10000 samples")
    assert f"{size / 2**30:.1f} GiB regressor" in text and f"estimated {peak / 2**30:.1f} GiB peak memory" in text
    assert "data.filter.decimate" in text and "REGRESSOR_BYTES_LIMIT" in text
    # a separate held-out log's regressor counts too
    assert run_memory_estimate(samples, dof, extra_samples=samples) == peak + size
    with pytest.raises(ConfigError, match=r"10000 \(\+ 5 held-out\) samples"):
        check_regressor_memory("logs", samples, dof, limit=peak, extra_samples=5)


def test_the_cli_refuses_before_building_anything(tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(sr, "stacked_regressor", lambda *a, **k: calls.append(1))
    monkeypatch.setattr(sc, "REGRESSOR_BYTES_LIMIT", 2**20)   # 1 MiB: below any run's estimate
    assert main([str(_config(tmp_path)), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "estimated" in err and "GiB peak memory" in err and "data.filter.decimate" in err, err
    assert "Traceback" not in err and calls == []


@pytest.mark.parametrize("heldout", [False, True])
def test_without_a_heldout_log_the_training_regressor_is_built_once(tmp_path, monkeypatch, heldout):
    calls = []
    build = sr.stacked_regressor

    def counting(robot, qs, *args, **kwargs):
        calls.append(len(qs))
        return build(robot, qs, *args, **kwargs)

    monkeypatch.setattr(sr, "stacked_regressor", counting)
    extra = {"heldout_path": str(_csv(tmp_path / "held.csv", samples=300, seed=1))} if heldout else {}
    assert main([str(_config(tmp_path, **extra)), "--no-progress"]) == 0
    assert calls == ([400, 300] if heldout else [400])


def test_the_compressed_problem_has_the_same_weighted_objective():
    rng = np.random.default_rng(3)
    dof, samples, p = 3, 1000, 7
    W = rng.standard_normal((samples * dof, p)) * np.array([1e-3, 1, 10, 1, 1, 100, 1])
    y = rng.standard_normal(samples * dof)
    weights = np.array([0.5, 2.0, 10.0])
    Wc, yc = _compressed(W, y, dof, weights, rows=256)       # several chunks, not a multiple of dof
    assert Wc.shape[0] % dof == 0 and Wc.shape[0] <= p + 1 + dof
    w = np.tile(weights, samples)
    for theta in rng.standard_normal((3, p)):
        direct = np.sum((w * (W @ theta - y)) ** 2)
        assert np.isclose(np.sum((Wc @ theta - yc) ** 2), direct, rtol=1e-10)
    assert np.isclose(np.linalg.norm(yc), np.linalg.norm(w * y), rtol=1e-12)
    # the minimiser is the weighted least-squares solution
    direct = np.linalg.lstsq(W * w[:, None], y * w, rcond=None)[0]
    np.testing.assert_allclose(np.linalg.lstsq(Wc, yc, rcond=None)[0], direct, rtol=1e-8)
