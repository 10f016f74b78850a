"""What a loop's results say: the paired transfer gap, its pooling over loops, the table and the figure.

``transfer_gap`` pairs one policy's held-out episodes in jaxarm and on the plant; ``pool_transfer_gaps``
pools it over loops (e.g. one per training seed). ``table`` and ``plot`` write ``table.md`` and
``deploy.png`` of a run folder from its ``results.json`` dict.
"""

from __future__ import annotations

import numpy as np

__all__ = ["transfer_gap", "pool_transfer_gaps", "pool_table", "table", "plot"]


def _standard_error(values: np.ndarray) -> float:
    """Standard error of the mean of ``values`` (sample std, ddof=1); NaN below two values."""
    return float(values.std(ddof=1) / np.sqrt(values.size)) if values.size > 1 else float("nan")


def transfer_gap(sim_distances, plant_distances, threshold: float) -> dict:
    """What moving one policy from jaxarm (its training model) to the plant costs, target by target.

    ``sim_distances`` and ``plant_distances``: final tip distances [m] of the same held-out episodes
    (``heldout_episodes``: the targets, q0 and qd0 of jaxarm-train's evaluation), in jaxarm and on the
    plant; ``None`` or non-finite on the plant = diverged (a failure). Paired, so each policy's own
    imprecision -- the same in both -- cancels, and what is left is the model's (and the engines')
    difference. Returns the paired change in success (plant - jaxarm) with its standard error, the
    targets lost and gained, and the median and mean paired change in distance [m] over the targets
    finite in both.
    """
    n = min(len(sim_distances), len(plant_distances))
    to_array = lambda xs: np.array([np.inf if x is None else float(x) for x in xs[:n]])
    sim_d, plant_d = to_array(sim_distances), to_array(plant_distances)
    sim_ok, plant_ok = sim_d < threshold, plant_d < threshold
    change = plant_ok.astype(float) - sim_ok.astype(float)
    finite = np.isfinite(sim_d) & np.isfinite(plant_d)
    delta = plant_d[finite] - sim_d[finite]
    return {"n_targets": int(n), "success_change": float(change.mean()),
            "success_change_se": _standard_error(change),
            "lost": int(np.sum(sim_ok & ~plant_ok)), "gained": int(np.sum(~sim_ok & plant_ok)),
            "distance_change_median_m": float(np.median(delta)) if delta.size else float("nan"),
            "distance_change_mean_m": float(np.mean(delta)) if delta.size else float("nan"),
            "distance_change_mean_se_m": _standard_error(delta)}


def pool_transfer_gaps(results: list[dict]) -> dict:
    """The paired transfer gaps of several loops (e.g. one per training seed), per model.

    ``results``: ``results.json`` dicts of loops with a trained policy. For each model (nominal,
    identified, true): every loop's success change [points] and mean distance change [m], and
    their mean over the loops with the standard error of that mean (spread between loops: each
    seed's policy is one draw of what training gives).
    """
    pooled = {}
    tight = all("transfer_tight" in m["reach"]["policy"] for r in results for m in r["models"].values())
    for name in results[0]["models"]:
        policies = [r["models"][name]["reach"]["policy"] for r in results]
        entry = {}
        keys = [("success_change", "transfer", "success_change"), ("distance_change_mean_m", "transfer",
                                                                   "distance_change_mean_m")]
        if tight:  # newer loops also carry the change in success within reach.tight_threshold
            keys.append(("success_change_tight", "transfer_tight", "success_change"))
        for label, section, key in keys:
            values = np.array([p[section][key] for p in policies], dtype=float)
            entry[label] = {"per_loop": values.tolist(), "mean": float(values.mean()),
                            "se_between_loops": _standard_error(values)}
        pooled[name] = entry
    return pooled


def pool_table(pooled: dict, folders) -> str:
    """Markdown table of ``pool_transfer_gaps(...)`` over the loops in ``folders`` (named in its title)."""
    tight = all("success_change_tight" in e for e in pooled.values())
    head = ["model the policy was trained on", "success change per loop [points]", "mean (SE)"]
    head += ["success change within the tight threshold per loop [points]", "mean (SE)"] if tight else []
    head += ["mean distance change per loop [mm]", "mean (SE)"]
    lines = [f"Paired transfer gap (jaxarm -> plant) over {len(folders)} loops: {', '.join(map(str, folders))}", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    cells = lambda e, scale: [" / ".join(f"{scale * v:+.1f}" for v in e["per_loop"]),
                              f"{scale * e['mean']:+.1f} ({scale * e['se_between_loops']:.1f})"]
    for name, e in pooled.items():
        row = [name, *cells(e["success_change"], 100)]
        row += cells(e["success_change_tight"], 100) if tight else []
        row += cells(e["distance_change_mean_m"], 1e3)
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def _fmt_joint(values, digits=3):
    return ", ".join(f"{v:.{digits}g}" for v in values)


def table(results) -> str:
    """``table.md`` of a loop from its results dict: one row per model (tracking, torque prediction, base
    parameters, each reach controller), the protocol in notes below, and the trained policies' paired
    transfer gaps when there are any."""
    rows = results["models"]
    names = list(rows)
    reach_cols = list(next(iter(rows.values())).get("reach", {}))
    label = {"osc": "reach, operational space", "ct_ik": "reach, computed torque to IK", "policy": "reach, trained policy"}
    head = ["model used by the controller", "tracking: tip RMSE [mm]", "tracking: joint RMSE [rad | m]",
            "held-out torque RMSE [N m | N]", "base parameters: median / max rel. err"]
    tight = float(results["config"]["reach"]["tight_threshold"])
    for c in reach_cols:
        first = rows[names[0]]["reach"][c]
        head.append(f"{label[c]}: success within {100 * first['threshold']:g} cm / {100 * tight:g} cm, median distance")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in names:
        r = rows[name]
        pe = results["base_parameter_error"][name]
        cells = [name, f"{1e3 * r['tracking']['tip_rmse_m']:.3g}", _fmt_joint(r["tracking"]["joint_rmse"]),
                 _fmt_joint(r["heldout_torque_rmse"]), f"{pe['median']:.2%} / {pe['max']:.0%}"]
        for c in reach_cols:
            e = r["reach"][c]
            d = np.array([np.inf if x is None else x for x in e["distances"]])
            cells.append(f"{e['success_rate']:.1%} / {np.mean(d < tight):.1%}, {100 * e['distance_median']:.2g} cm"
                         + (f", {e['diverged']} diverged" if e["diverged"] else ""))
        lines.append("| " + " | ".join(cells) + " |")
    cfg = results["config"]
    p = results["plant"]
    tr, e = cfg["tracking"], cfg["excitation"]
    notes = [
        "", f"Plant: MuJoCo ({p['integrator']}, {p['timestep'] * 1e3:g} ms) running the MJCF of `{cfg['robot']}` "
        f"perturbed by up to {cfg['plant']['perturbation']:.0%} (masses, COMs, inertias; armature and friction "
        f"{cfg['plant']['friction_perturbation']:.0%}; seed {p['seed']}).",
        f"Identification: {e['duration']:g} s excitation log at {1 / p['timestep']:g} Hz on the plant, tracked by "
        f"computed torque from the nominal model (encoder noise {e['encoder_noise']:g}, torque noise "
        f"{e['torque_noise']:.0%} of RMS); jaxarm-sysid ({cfg['sysid'].get('estimator', 'wls')} + consistent fit), "
        f"held-out log {e['heldout_duration']:g} s.",
        f"Tracking: computed torque at {1 / p['timestep']:g} Hz, error dynamics {tr['frequency']:g} rad/s, "
        f"held-out {tr['duration']:g} s Fourier trajectory (seed {cfg['seed'] + 1}).",
    ]
    if reach_cols:
        rc = cfg["reach"]
        notes.append(f"Reach: {rc['n_targets']} held-out targets of jaxarm-train's evaluation, episodes run on the "
                     f"plant; baselines in {rc['env_kwargs']}" + ("; trained policy: " + ", ".join(
                         f"{n}: {rows[n]['reach']['policy']['algo']} {rows[n]['reach']['policy']['timesteps']} steps, "
                         f"{rows[n]['reach']['policy']['success_in_jaxarm']:.1%} in jaxarm"
                         for n in names) if "policy" in reach_cols else "") + ".")
    transfer = [(n, rows[n]["reach"]["policy"].get("transfer")) for n in names if "policy" in rows[n].get("reach", {})]
    if transfer and all(t for _, t in transfer):
        first = rows[transfer[0][0]]["reach"]["policy"]
        thresholds = f"{100 * first['threshold']:g} cm" + (f" / {100 * tight:g} cm" if "transfer_tight" in first else "")
        notes += ["", "Trained policy, paired on the same held-out episodes, jaxarm (its training model) -> plant:", "",
                  f"| model the policy was trained on | success change within {thresholds} (SE) | targets lost / "
                  "gained | distance change: median, mean (SE) [mm] |", "|---|---|---|---|"]
        change = lambda g: f"{100 * g['success_change']:+.1f} ({100 * g['success_change_se']:.1f})"
        lost = lambda g: f"{g['lost']} / {g['gained']}"
        for n, t in transfer:
            t_tight = rows[n]["reach"]["policy"].get("transfer_tight")
            notes.append(f"| {n} | {change(t)}" + (f" / {change(t_tight)}" if t_tight else "") + " points | "
                         f"{lost(t)}" + (f" ({100 * first['threshold']:g} cm), {lost(t_tight)} ({100 * tight:g} cm)"
                                         if t_tight else "") + " | "
                         f"{1e3 * t['distance_change_median_m']:+.2f}, "
                         f"{1e3 * t['distance_change_mean_m']:+.2f} ({1e3 * t['distance_change_mean_se_m']:.2f}) |")
        notes.append("")
    notes.append(f"Total wall time {results['times_s']['total_s']:.0f} s ({results['date']}).")
    return "\n".join(lines + notes) + "\n"


def plot(path, runs, rows, cfg):
    """``deploy.png`` at ``path``: each model's tracking tip error over time (``runs``: name ->
    ``TrackingResult``) and, per reach controller, the distribution of final distances (``rows``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"nominal": "tab:red", "identified": "tab:blue", "true": "tab:green"}
    reach = [c for c in next(iter(rows.values())).get("reach", {})]
    fig, axes = plt.subplots(1, 1 + len(reach), figsize=(5.5 * (1 + len(reach)), 4.0), squeeze=False)
    ax = axes[0, 0]
    for name, res in runs.items():
        ax.semilogy(res.t, np.maximum(res.tip_error, 1e-7) * 1e3, color=colours.get(name), lw=0.8,
                    label=f"{name} ({res.tip_rmse * 1e3:.3g} mm RMS)")
    ax.set(xlabel="t [s]", ylabel="tip error [mm]", title="computed-torque tracking on the MuJoCo plant")
    ax.legend(fontsize=8)
    for k, c in enumerate(reach):
        ax = axes[0, k + 1]
        for name, row in rows.items():
            d = np.sort([np.inf if x is None else x for x in row["reach"][c]["distances"]]) * 100
            ax.plot(d, np.arange(1, d.size + 1) / d.size, color=colours.get(name),
                    label=f"{name} ({row['reach'][c]['success_rate']:.1%})")
        ax.axvline(100 * float(next(iter(rows.values()))["reach"][c]["threshold"]), color="k", ls=":", lw=0.8)
        ax.axvline(100 * float(cfg["reach"]["tight_threshold"]), color="k", ls="--", lw=0.6)
        ax.set_xscale("log")
        ax.set(xlabel="final tip distance [cm]", ylabel="fraction of targets", title=f"reach ({c}) on the plant")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
