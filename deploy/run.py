"""The loop itself (``run_loop``): plant, excitation run, identification, deployment, run folder.

1. **Plant.** MuJoCo (``MujocoPlant``) running a perturbed copy of the nominal model
   (``perturbed_robot``).
2. **Excitation run on the plant.** The sysid excitation (``random_fourier`` + ``fit_to_limits`` on
   the nominal model) tracked by computed torque from the *nominal* model (what an engineer has
   before identification). Logged: ``t``, ``q`` with encoder noise, the applied (clipped) ``tau`` with
   torque-sensor noise, as the CSV ``jaxarm-sysid`` reads.
3. **Identification** by ``jaxarm.sysid.pipeline.run`` from that log, the nominal model as the
   starting model and prior.
4. **Deployment** of three models -- nominal (wrong), identified, true -- on the plant: tracking of a
   held-out trajectory and the reach controllers or trained policies on the held-out targets
   (``jaxarm.deploy.evaluation``).
5. The run folder: ``table.md``, ``results.json``, ``deploy.png`` (``jaxarm.deploy.report``).
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import jax
import numpy as np
import yaml

import jaxarm
from jaxarm.sysid.data import SysIdData, save_log
from jaxarm.sysid.excitation import fit_to_limits, random_fourier
from jaxarm.sysid.pipeline import run as identify

from jaxarm.deploy import report
from jaxarm.deploy.config import DeployConfigError, sysid_config, validate_config
from jaxarm.deploy.evaluation import (baseline_policy, evaluate_reach, parameter_errors, reach_params,
                                      torque_prediction_rmse, track)
from jaxarm.deploy.mujoco_plant import MujocoPlant
from jaxarm.deploy.plant import perturbed_robot

__all__ = ["run_loop"]


def _excitation_logs(cfg, nominal, plant, out):
    """Run the excitation on the plant; write and return the training and held-out logs."""
    e, seed = cfg["excitation"], int(cfg["seed"])
    traj = fit_to_limits(nominal, random_fourier(nominal, int(e["harmonics"]), float(e["period"]), seed),
                         margin=float(e["margin"]))
    total = float(e["duration"]) + float(e["heldout_duration"])
    run = track(plant, nominal, traj, duration=total, frequency=float(e["frequency"]),
                encoder_noise=float(e["encoder_noise"]), seed=seed + 11)
    rng = np.random.default_rng(seed + 13)
    tau_rms = np.sqrt(np.mean(run.tau ** 2, axis=0))
    tau_noise = float(e["torque_noise"]) * tau_rms
    tau_meas = run.tau + tau_noise * rng.standard_normal(run.tau.shape)
    split = int(round(float(e["duration"]) / plant.timestep))
    logs = {}
    for name, sl in (("train", slice(0, split)), ("heldout", slice(split, None))):
        log = SysIdData(t=run.t[sl], q=run.q_meas[sl], tau=tau_meas[sl])
        logs[name] = (save_log(out / f"excitation_{name}.csv", log), log)
    return logs, run, tau_noise


def _load(ref):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return jaxarm.load_robot(ref)


def _trained_policies(cfg, refs, out):
    """Train one policy per model with jaxarm-train (outside float64); its loader and env settings per model."""
    from jaxarm.train.config import load_config  # the rl extra: only when reach.train is set
    from jaxarm.train.run import load_policy, train

    tcfg = cfg["reach"]["train"]
    policies = {}
    for name, ref in refs.items():
        config = load_config(tcfg["config"], list(tcfg["overrides"]) + [
            f"env_kwargs.robot={ref}", f"run_dir={out / ('train_' + name)}", "gif_episodes=0", "progress_bar=false"])
        if config["env_id"] not in ("jaxarm/Reach-v0", "jaxarm/ReachGoal-v0"):
            raise DeployConfigError(f"reach.train.config: env_id {config['env_id']!r} is not a reach task")
        started = time.perf_counter()
        run_dir = out / ("train_" + name)
        if not (run_dir / "eval.json").is_file():
            run_dir = train(config, verbose=False)
        sim_eval = json.loads((run_dir / "eval.json").read_text())
        policies[name] = dict(policy=load_policy(run_dir, config), env_id=config["env_id"],
                              env_kwargs={k: v for k, v in config["env_kwargs"].items() if k != "robot"},
                              algo=config["algo"], timesteps=int(config["total_timesteps"]),
                              train_wall_s=time.perf_counter() - started, sim_eval=sim_eval)
    return policies


def _reach_rows(cfg, plant, model, trained, times, say, name):
    """The reach section of one model's row: each baseline controller, then its trained policy if any."""
    rc = cfg["reach"]
    reach = {}
    for ctrl in rc["controllers"]:
        say(f"{name}: {ctrl} on {rc['n_targets']} held-out targets")
        t0 = time.perf_counter()
        params = reach_params(model, rc["env_id"], rc["env_kwargs"])
        reach[ctrl] = evaluate_reach(plant, params, baseline_policy(model, ctrl), n_targets=rc["n_targets"])
        times[f"reach_{ctrl}_{name}_s"] = time.perf_counter() - t0
    if trained is not None:
        tp = trained[name]
        say(f"{name}: trained {tp['algo']} policy on {rc['n_targets']} held-out targets")
        params = reach_params(model, tp["env_id"], tp["env_kwargs"])
        pol = tp["policy"]
        r = evaluate_reach(plant, params, lambda obs, q, qd, x: pol(obs), n_targets=rc["n_targets"],
                           goal_obs=tp["env_id"] == "jaxarm/ReachGoal-v0")
        sim_distances = tp["sim_eval"]["distances"]
        r.update(algo=tp["algo"], timesteps=tp["timesteps"], success_in_jaxarm=tp["sim_eval"]["success_rate"],
                 env_kwargs=tp["env_kwargs"], distances_in_jaxarm=sim_distances,
                 transfer=report.transfer_gap(sim_distances, r["distances"], r["threshold"]),
                 transfer_tight=report.transfer_gap(sim_distances, r["distances"], rc["tight_threshold"]))
        reach["policy"] = r
    return reach


def run_loop(config: dict, output: str | Path | None = None, progress: bool = True) -> dict:
    """Run the whole loop (module docstring) and write the run folder; returns the results dict.

    Writes ``true_model.yaml`` and ``plant.xml`` (the plant), ``excitation_{train,heldout}.csv``
    (the logs), ``sysid_config.yaml`` and ``sysid/`` (the identification's run folder,
    ``sysid/model.yaml`` the identified model), ``table.md``, ``results.json`` and ``deploy.png``.
    Computes in float64 inside scoped ``jax.enable_x64(True)`` blocks; the caller's JAX configuration
    is unchanged afterwards.

    Raises:
        DeployConfigError: an invalid config (``validate_config``).
        jaxarm.sysid.config.ConfigError: an invalid ``sysid`` section.
    """
    cfg = validate_config(config)
    out = Path(output or cfg["output"])
    out.mkdir(parents=True, exist_ok=True)
    say = (lambda text: print(f"[deploy {time.strftime('%H:%M:%S')}] {text}", flush=True)) if progress else \
        (lambda text: None)
    started = time.perf_counter()
    times = {}
    p = cfg["plant"]
    seed = int(cfg["seed"])
    plant_seed = seed + 101 if p["seed"] is None else int(p["seed"])

    with jax.enable_x64(True):
        nominal = _load(cfg["robot"])
        true = perturbed_robot(nominal, float(p["perturbation"]), plant_seed,
                               friction_fraction=float(p["friction_perturbation"]), rotation=float(p["rotation"]))
        true_path = out / "true_model.yaml"
        spec = jaxarm.robot_to_dict(true, source=f"jaxarm.deploy.perturbed_robot({nominal.name!r}, "
                                    f"{p['perturbation']}, seed={plant_seed}): the plant's model")
        true_path.write_text(yaml.safe_dump(spec, sort_keys=False))
        plant = MujocoPlant(true, timestep=float(p["timestep"]), integrator=p["integrator"])
        (out / "plant.xml").write_text(plant.xml)

        say(f"excitation run on the MuJoCo plant ({p['integrator']}, {plant.timestep * 1e3:g} ms)")
        t0 = time.perf_counter()
        logs, exc_run, tau_noise = _excitation_logs(cfg, nominal, plant, out)
        times["excitation_run_s"] = time.perf_counter() - t0

    say("identification with jaxarm-sysid")
    t0 = time.perf_counter()
    sysid_cfg = sysid_config(cfg, cfg["robot"], logs["train"][0], logs["heldout"][0])
    (out / "sysid_config.yaml").write_text(yaml.safe_dump(sysid_cfg, sort_keys=False))
    sysid_metrics = identify(sysid_cfg, out / "sysid", progress=progress)
    times["sysid_s"] = time.perf_counter() - t0
    refs = {"nominal": str(cfg["robot"]), "identified": str(out / "sysid" / "model.yaml"), "true": str(true_path)}

    trained = None
    if cfg["reach"]["enabled"] and cfg["reach"]["train"] is not None:
        say("training one reach policy per model with jaxarm-train")
        t0 = time.perf_counter()
        trained = _trained_policies(cfg, refs, out)
        times["training_s"] = time.perf_counter() - t0

    rows = {}
    with jax.enable_x64(True):
        models = {name: _load(ref) for name, ref in refs.items()}
        f = cfg["sysid"].get("filter") or (cfg["sysid"].get("data") or {}).get("filter") or {}
        filt = dict(window=int(f.get("window", 251)), polyorder=int(f.get("polyorder", 4)),
                    decimate=int(f.get("decimate", 10)))
        tr = cfg["tracking"]
        traj = fit_to_limits(nominal, random_fourier(nominal, int(tr["harmonics"]), float(tr["period"]), seed + 1),
                             margin=float(tr["margin"]))
        runs = {}
        for name, model in models.items():
            say(f"{name}: computed-torque tracking of the held-out trajectory")
            t0 = time.perf_counter()
            res = track(plant, model, traj, duration=float(tr["duration"]), frequency=float(tr["frequency"]),
                        damping=float(tr["damping"]), encoder_noise=float(tr["encoder_noise"]), seed=seed + 17)
            times[f"tracking_{name}_s"] = time.perf_counter() - t0
            runs[name] = res
            row = {"tracking": {"tip_rmse_m": res.tip_rmse, "joint_rmse": res.joint_rmse.tolist(),
                                "tip_max_m": float(res.tip_error.max())},
                   "heldout_torque_rmse": torque_prediction_rmse(model, logs["heldout"][1], **filt).tolist()}
            if cfg["reach"]["enabled"]:
                row["reach"] = _reach_rows(cfg, plant, model, trained, times, say, name)
            rows[name] = row
        param_err = parameter_errors(models)

    results = {
        "robot": str(cfg["robot"]), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "config": cfg, "plant": {"integrator": p["integrator"], "timestep": plant.timestep, "seed": plant_seed,
                                 "true_model": str(true_path)},
        "excitation": {"tracking_tip_rmse_m": exc_run.tip_rmse, "torque_noise_std": tau_noise.tolist()},
        "sysid": {k: sysid_metrics.get(k) for k in ("samples", "base_count", "heldout_torque_rmse", "consistent",
                                                    "fit_iterations", "fit_convergence", "wall_time_s")},
        "base_parameter_error": param_err,
        "models": rows, "times_s": times,
    }
    results["times_s"]["total_s"] = time.perf_counter() - started
    (out / "results.json").write_text(json.dumps(results, indent=1))
    (out / "table.md").write_text(report.table(results))
    report.plot(out / "deploy.png", runs, rows, cfg)
    say(f"wrote {out / 'table.md'}, {out / 'results.json'}, {out / 'deploy.png'}")
    return results
