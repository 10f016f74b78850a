"""The issue's bar on a real robot's log (opt-in, ``-m slow``: minutes): ``jaxarm-sysid
configs/sysid/panda_real_log.yaml`` on Gaz et al.'s Panda log, cross-validated over 3 contiguous
time blocks, must bring the summed held-out torque MSE at least 30 % below the bundled ``panda``
with no joint worse, with a physically consistent model whose fit converged by its own rule.
Skipped where the log is absent (it is read from ``../shared/data``, never copied here)."""

import json
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "panda-gaz2019"

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not (DATA / "exciting_traj_time.txt").is_file(), reason="no Panda log in ../shared/data")]


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_panda_real_log_beats_the_bundled_model_by_30_percent_on_every_joint(tmp_path, monkeypatch):
    from jaxarm.sysid.cli import main

    config = yaml.safe_load((ROOT / "configs" / "sysid" / "panda_real_log.yaml").read_text())
    config["output"] = str(tmp_path / "run")
    path = tmp_path / "panda.yaml"
    path.write_text(yaml.safe_dump(config))
    monkeypatch.chdir(ROOT)  # the config's paths are relative to the repository root
    assert main([str(path), "--no-progress"]) == 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["samples"]["repeated_rows_dropped"] == [1238]
    assert m["consistent"] and m["fit_convergence"]["converged"], m["fit_convergence"]
    identified, bundled = m["cv_pooled_mse"]["identified"], m["cv_pooled_mse"]["initial"]
    assert m["cv_reduction_vs_initial"]["identified"] >= 0.30, m["cv_summed_mse"]
    assert all(a < b for a, b in zip(identified, bundled)), (identified, bundled)
