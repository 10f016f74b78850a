"""The identify -> deploy loop (jaxarm.deploy) on a MuJoCo plant.

References are MuJoCo's own compiled model (masses, mass matrix) and the plant's behaviour; the
loop test checks the claim the loop exists for: the identified model tracks clearly better on
the plant than the nominal one, and close to the true one.
"""

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("scipy")

import jax  # noqa: E402
import mujoco  # noqa: E402

import jaxarm  # noqa: E402
import jaxarm.deploy as deploy  # noqa: E402
from jaxarm.sysid.parameters import is_physically_consistent, robot_to_theta  # noqa: E402

FRACTION = 0.3


@pytest.fixture(scope="module")
def nominal():
    return jaxarm.load_robot("rrpr")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_perturbed_robot_is_a_rigid_body_within_the_bounds(nominal, seed):
    true = deploy.perturbed_robot(nominal, FRACTION, seed)
    m0, m1 = np.asarray(nominal.mass), np.asarray(true.mass)
    assert np.all(np.abs(m1 / m0 - 1) <= FRACTION + 1e-12)
    assert np.abs(m1 / m0 - 1).max() > 0.02           # it did change something
    for field in ("armature", "viscous", "coulomb"):
        ratio = np.asarray(getattr(true, field)) / np.asarray(getattr(nominal, field))
        assert np.all(np.abs(ratio - 1) <= FRACTION + 1e-12), field
    assert np.all(np.asarray(is_physically_consistent(np.asarray(robot_to_theta(true)))))
    for I in np.asarray(true.inertia):
        lam = np.linalg.eigvalsh(I)
        assert lam.min() > 0 and lam[2] <= lam[0] + lam[1]
    np.testing.assert_array_equal(np.asarray(true.q_lower), np.asarray(nominal.q_lower))
    again = deploy.perturbed_robot(nominal, FRACTION, seed)
    np.testing.assert_array_equal(np.asarray(again.inertia), np.asarray(true.inertia))


def test_plant_is_mujoco_running_the_perturbed_model(nominal):
    true = deploy.perturbed_robot(nominal, FRACTION, 0)
    plant = deploy.MujocoPlant(true)
    np.testing.assert_allclose(plant.model.body_mass[2:], np.asarray(true.mass), rtol=1e-12)
    np.testing.assert_allclose(plant.model.dof_frictionloss, np.asarray(true.coulomb), rtol=1e-12)
    q = np.array([0.3, -0.4, 0.4, 0.7])
    d = plant.data(q)
    M = np.zeros((4, 4))
    mujoco.mj_fullM(plant.model, d, M)
    mass_matrix = jax.jit(jaxarm.mass_matrix)
    np.testing.assert_allclose(M, np.asarray(mass_matrix(true, q)), rtol=1e-9, atol=1e-12)
    assert not np.allclose(M, np.asarray(mass_matrix(nominal, q)), rtol=1e-2)


def test_config_rejects_unknown_keys():
    with pytest.raises(deploy.DeployConfigError, match=r"plant: unknown key\(s\) \['timstep'\]"):
        deploy.validate_config({"robot": "rrpr", "plant": {"timstep": 1e-3}})
    with pytest.raises(deploy.DeployConfigError, match="initial_model"):
        deploy.validate_config({"robot": "rrpr", "sysid": {"initial_model": "rrpr"}})
    with pytest.raises(deploy.DeployConfigError, match="robot"):
        deploy.validate_config({})


def test_every_deploy_config_validates():
    """configs/deploy/*.yaml pass the schema (their sysid sections are validated when a loop runs)."""
    import pathlib

    import yaml

    paths = sorted(pathlib.Path(__file__).resolve().parents[1].glob("configs/deploy/*.yaml"))
    assert len(paths) >= 7
    for path in paths:
        cfg = deploy.validate_config(yaml.safe_load(path.read_text()))
        assert cfg["robot"] and cfg["output"].startswith("runs/deploy/"), path


SMALL = {
    "robot": "rrpr",
    "seed": 0,
    "excitation": {"duration": 6.0, "heldout_duration": 2.0},
    "sysid": {"estimator": "wls", "filter": {"window": 251, "polyorder": 4, "decimate": 10}, "fit": {"steps": 30}},
    "tracking": {"duration": 2.0},
    "reach": {"enabled": False},
}


def test_identified_model_tracks_the_plant_better_than_the_nominal(tmp_path):
    """The whole loop on a small budget: excitation on the plant, jaxarm-sysid, tracking with each model."""
    results = deploy.run_loop(SMALL, tmp_path, progress=False)
    rmse = {name: row["tracking"]["tip_rmse_m"] for name, row in results["models"].items()}
    assert rmse["identified"] < 0.2 * rmse["nominal"], rmse
    assert rmse["identified"] < 3.0 * rmse["true"], rmse
    assert (tmp_path / "table.md").is_file() and (tmp_path / "deploy.png").is_file()
    assert jaxarm.load_robot(str(tmp_path / "sysid" / "model.yaml")).dof == 4


@pytest.mark.slow
def test_full_loop_on_rrpr(tmp_path):
    """configs/deploy/rrpr.yaml end to end (several minutes on 2 cores): tracking and reach."""
    import yaml

    config = yaml.safe_load(open("configs/deploy/rrpr.yaml"))
    results = deploy.run_loop(config, tmp_path, progress=False)
    rows = results["models"]
    tip = {name: row["tracking"]["tip_rmse_m"] for name, row in rows.items()}
    assert tip["identified"] < 0.2 * tip["nominal"] and tip["identified"] < 3.0 * tip["true"], tip
    osc = {name: row["reach"]["osc"]["distance_mean"] for name, row in rows.items()}
    assert osc["identified"] < osc["nominal"], osc


@pytest.mark.slow
def test_low_rate_policies_separate_the_models_within_1_cm(tmp_path):
    """configs/deploy/rrpr_jax_ppo_10hz.yaml, training seed 0 (~8 min on 2 cores): moved from its model to
    the plant, the nominal model's 10 Hz policy loses far more targets within 1 cm than the identified
    model's (measured with seeds 0 / 1 / 2: -20.5 / -27.5 / -43.0 points against -1.0 / -4.5 / -6.0)."""
    import yaml

    config = yaml.safe_load(open("configs/deploy/rrpr_jax_ppo_10hz.yaml"))
    config["reach"]["train"]["overrides"] = [*config["reach"]["train"]["overrides"], "seed=0"]
    results = deploy.run_loop(config, tmp_path, progress=False)
    tight = {name: row["reach"]["policy"]["transfer_tight"]["success_change"] for name, row in results["models"].items()}
    assert tight["nominal"] < tight["identified"] - 0.10, tight
    assert abs(tight["identified"] - tight["true"]) < 0.10, tight


def test_reach_episodes_are_those_of_the_training_evaluation(nominal):
    """evaluate_reach starts from jaxarm-train's held-out episodes: the SB3 VecEnv's reset with the same seeds."""
    from jaxarm.envs.sb3 import JaxVecEnv
    from jaxarm.train.evaluate import HELD_OUT_SEED

    kwargs = {"action_mode": "torque", "horizon": 100}
    n = 8
    env = JaxVecEnv(n, "jaxarm/Reach-v0", robot=nominal, **kwargs)
    env.seed(HELD_OUT_SEED)
    env.reset()
    q0, qd0, target = deploy.heldout_episodes(deploy.reach_params(nominal, "jaxarm/Reach-v0", kwargs), n)
    s = env.batch.states
    np.testing.assert_allclose(target, np.asarray(s.target), rtol=0, atol=1e-12)
    np.testing.assert_allclose(q0, np.asarray(s.sim.q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd0, np.asarray(s.sim.qd), rtol=0, atol=1e-12)
    env.close()


def test_transfer_gap_is_paired_target_by_target():
    """Hand-counted: 5 episodes, threshold 5 cm; jaxarm succeeds on 1, 2, 4, the plant on 1, 3, 4 and
    diverges on 5. Paired success change (1 - 1, 0 - 1, 1 - 0, 1 - 1, 0 - 0) = (0, -1, +1, 0, 0)."""
    sim = [0.01, 0.02, 0.06, 0.04, 0.30]
    plant = [0.02, 0.07, 0.03, 0.01, None]
    t = deploy.transfer_gap(sim, plant, 0.05)
    assert t["n_targets"] == 5 and t["lost"] == 1 and t["gained"] == 1
    assert t["success_change"] == 0.0
    np.testing.assert_allclose(t["success_change_se"], np.sqrt(2 / 4) / np.sqrt(5), rtol=1e-12)  # std(ddof=1) of (0,-1,1,0,0)
    # distance changes over the 4 targets finite in both: +0.01, +0.05, -0.03, -0.03
    np.testing.assert_allclose(t["distance_change_mean_m"], 0.0, atol=1e-15)
    np.testing.assert_allclose(t["distance_change_median_m"], -0.01, rtol=1e-12)


def test_pool_transfer_gaps_over_loops(tmp_path, capsys):
    """Hand-computed: three loops' nominal success changes -0.04, -0.01, -0.07 -> mean -0.04,
    SE = std(ddof=1) / sqrt(3) = 0.03 / sqrt(3); the CLI's --pool prints the same numbers."""
    def loop(nominal, true):
        return {"models": {name: {"reach": {"policy": {"transfer": {"success_change": sc, "distance_change_mean_m": dc}}}}
                           for name, (sc, dc) in (("nominal", nominal), ("true", true))}}
    results = [loop((-0.04, 0.006), (0.01, 0.0)), loop((-0.01, 0.002), (0.0, 0.001)), loop((-0.07, 0.010), (-0.01, -0.001))]
    pooled = deploy.pool_transfer_gaps(results)
    sc = pooled["nominal"]["success_change"]
    assert sc["per_loop"] == [-0.04, -0.01, -0.07]
    np.testing.assert_allclose(sc["mean"], -0.04, rtol=1e-12)
    np.testing.assert_allclose(sc["se_between_loops"], 0.03 / np.sqrt(3), rtol=1e-12)
    np.testing.assert_allclose(pooled["true"]["distance_change_mean_m"]["mean"], 0.0, atol=1e-15)
    folders = []
    for i, r in enumerate(results):
        folders.append(tmp_path / f"loop{i}")
        folders[-1].mkdir()
        (folders[-1] / "results.json").write_text(json.dumps(r))
    assert deploy.main(["--pool", *map(str, folders)]) == 0
    out = capsys.readouterr().out
    assert "| nominal | -4.0 / -1.0 / -7.0 | -4.0 (1.7) |" in out
    assert deploy.main(["--pool", str(tmp_path / "missing")]) == 2
    assert "tight" not in out  # loops without the tight threshold's change: the table leaves it out

    # Loops that also carry the paired change within the tight threshold get its column.
    for r, tight in zip(results, (-0.20, -0.10, -0.30)):
        for name, model in r["models"].items():
            model["reach"]["policy"]["transfer_tight"] = {"success_change": tight if name == "nominal" else 0.0}
    pooled = deploy.pool_transfer_gaps(results)
    np.testing.assert_allclose(pooled["nominal"]["success_change_tight"]["mean"], -0.20, rtol=1e-12)
    np.testing.assert_allclose(pooled["nominal"]["success_change_tight"]["se_between_loops"], 0.1 / np.sqrt(3), rtol=1e-12)
    table = deploy.report.pool_table(pooled, folders)
    assert "| nominal | -4.0 / -1.0 / -7.0 | -4.0 (1.7) | -20.0 / -10.0 / -30.0 | -20.0 (5.8) | +6.0 / +2.0 / +10.0 | +6.0 (2.3) |" in table


def test_the_former_module_jaxarm_sysid_deploy_warns_and_still_works(tmp_path, capsys):
    """``jaxarm.sysid.deploy`` (and ``python -m jaxarm.sysid.deploy``) is a deprecated alias of
    ``jaxarm.deploy`` for one release."""
    import importlib
    import sys

    sys.modules.pop("jaxarm.sysid.deploy", None)
    with pytest.warns(DeprecationWarning, match=r"jaxarm\.sysid\.deploy is deprecated; use jaxarm\.deploy"):
        old = importlib.import_module("jaxarm.sysid.deploy")
    for name in deploy.__all__:
        assert getattr(old, name) is getattr(deploy, name), name
    assert old.main(["--pool", str(tmp_path / "missing")]) == 2
    assert "jaxarm-deploy: error: --pool: no such results file" in capsys.readouterr().err
    assert old.main(["--pool", str(tmp_path / "missing")], prog="python -m jaxarm.sysid.deploy") == 2
    assert "python -m jaxarm.sysid.deploy: error: --pool" in capsys.readouterr().err


def test_cli_config_errors_are_one_line_and_exit_2(tmp_path, capsys):
    assert deploy.main([str(tmp_path / "none.yaml")]) == 2
    assert capsys.readouterr().err.startswith("jaxarm-deploy: error: config ")
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: rrpr\nplant: {timstep: 0.001}\n")
    assert deploy.main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "plant: unknown key(s) ['timstep']" in err, err

