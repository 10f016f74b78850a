"""Identify the Franka Emika Panda from its real torque log and write docs/sysid-panda-log.md.

    python scripts/panda_real_log.py [--data ../shared/data/panda-gaz2019] [--config configs/sysid/panda_real_log.yaml]

Runs ``jaxarm-sysid`` on the shipped config (the log of Gaz et al. 2019, read from where it lies:
it is GPL-3.0 and is not copied into this repository), then writes the docs page from the run's
``metrics.json``: the cross-validated per-joint torque RMSE of the identified model beside the
bundled ``panda`` and Gaz et al.'s published model, whether the issue's bar is met (summed MSE at
least 30 % below the bundled model, no joint worse), the wall time and the machine's load, and where
the run's plots are (not copied here: they draw the GPL-3.0 log).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def _with_data_folder(config: dict, folder: Path) -> dict:
    """The config with every log file of ``data.logs`` moved into ``folder`` (same file names)."""
    logs = []
    for entry in config["data"]["logs"]:
        entry = dict(entry)
        for key in ("time", "q", "qd", "qdd", "tau", "path"):
            if key in entry:
                entry[key] = str(folder / Path(entry[key]).name)
        logs.append(entry)
    config["data"]["logs"] = logs
    return config


def _table(metrics, names):
    dof = len(next(iter(metrics["cv_pooled_rmse"].values())))
    lines = ["| model | " + " | ".join(f"j{j + 1}" for j in range(dof)) + " | summed MSE [N² m²] | vs bundled |",
             "|---" * (dof + 3) + "|"]
    bundled = metrics["cv_summed_mse"]["initial"]
    for name in names:
        rmse = metrics["cv_pooled_rmse"][name]
        summed = metrics["cv_summed_mse"][name]
        label = "bundled `panda` (initial model)" if name == "initial" else name
        lines.append(f"| {label} | " + " | ".join(f"{x:.3f}" for x in rmse) + f" | {summed:.3f} | "
                     f"{100 * (summed / bundled - 1):+.1f} % |")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "panda-gaz2019"),
                        help="folder of the Panda log (default: ../shared/data/panda-gaz2019)")
    parser.add_argument("--config", default=str(ROOT / "configs" / "sysid" / "panda_real_log.yaml"))
    parser.add_argument("--output", default=str(ROOT / "runs" / "sysid" / "panda_real_log"))
    parser.add_argument("--docs", default=str(ROOT / "docs" / "sysid-panda-log.md"))
    args = parser.parse_args(argv)

    from jaxarm.sysid.pipeline import load_config, run

    data = Path(args.data)
    if not (data / "exciting_traj_time.txt").is_file():
        print(f"panda_real_log: no Panda log in {data} (exciting_traj_time.txt missing)", file=sys.stderr)
        return 2
    config = _with_data_folder(yaml.safe_load(Path(args.config).read_text()), data.resolve())
    # The page's figures are nested: no held-out block takes part in choosing its own weight.
    config.setdefault("regularization", {})["nested"] = True
    tmp = Path(args.output) / "config.yaml"
    tmp.parent.mkdir(parents=True, exist_ok=True)
    tmp.write_text(yaml.safe_dump(config, sort_keys=False))
    load_before = os.getloadavg()
    started = time.perf_counter()
    metrics = run(load_config(tmp), Path(args.output), progress=True)
    wall = time.perf_counter() - started
    load_after = os.getloadavg()

    names = list(metrics["cv_pooled_rmse"])
    identified = metrics["cv_pooled_mse"]["identified"]
    bundled = metrics["cv_pooled_mse"]["initial"]
    reduction = 1.0 - metrics["cv_summed_mse"]["identified"] / metrics["cv_summed_mse"]["initial"]
    worse = [f"j{j + 1}" for j, (a, b) in enumerate(zip(identified, bundled)) if a > b]
    reg = metrics["regularization"]
    rel = os.path.relpath(Path(args.config).resolve(), ROOT)
    lines = [
        "# The Panda from its real torque log",
        "",
        "Written by `python scripts/panda_real_log.py` "
        f"({datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC), which runs "
        f"`jaxarm-sysid {rel}` on the excitation log of Gaz et al. (IEEE RA-L 2019; `../shared/data/panda-gaz2019`, "
        "GPL-3.0, read from there, not copied here).",
        "",
        f"Setup: {metrics['samples']['train_logged']} logged samples (uneven steps, filtered on their own time axis), "
        f"{metrics['samples']['train_fitted']} fitted, in {metrics['cv_folds']} contiguous time blocks "
        f"({', '.join(str(c) for c in metrics['samples']['fold_samples'])} samples). Joint model "
        f"`{metrics['joint_model']}`; regularisation weight chosen by cross-validation from {reg['grid']} "
        f"(chosen {reg['chosen']:g}; per outer fold {reg['nested_weights']}).",
        "",
        "## Cross-validated held-out torque RMSE per joint [N m]",
        "",
        "Each time block held out in turn. The identified model is fitted on the other blocks, with its weight "
        "chosen on those blocks only (nested cross-validation); the linear estimate is fitted on the other blocks "
        "too; the bundled `panda` and Gaz et al.'s published model (their rigid body and sigmoid friction, "
        "`configs/sysid/models/`) are used as they are.",
        "",
        *_table(metrics, names),
        "",
        f"**Identified vs bundled `panda`: summed MSE {100 * reduction:.1f} % lower** (the issue asks >= 30 %); "
        f"joints worse than the bundled model: {', '.join(worse) or 'none'}.",
        "",
        f"Final fit: {'converged' if metrics['fit_convergence']['converged'] else 'NOT converged'} "
        f"({metrics['fit_convergence']['criterion']}, {metrics['fit_convergence']['iterations']} iterations); "
        f"physically consistent: {metrics['consistent']}. The linear (WLS) estimate has negative "
        f"armature/friction entries: {', '.join(metrics['linear_estimate']['negative']) or 'none'}.",
        "",
        f"**Identification: {metrics['identification_time_s']:.0f} s** (reading, filtering, regressor, linear "
        f"estimate, cross-validation over the grid and the final fit; what `jaxarm-sysid` needs without "
        f"`nested`); {wall:.0f} s in all with the nested cross-validation and the comparisons, on this machine "
        f"({os.cpu_count()} cores; load average {load_before[0]:.1f} before, {load_after[0]:.1f} after). Stages: "
        + ", ".join(f"{k} {v:.1f} s" for k, v in metrics["timings_s"].items()) + ".",
        "",
        f"The run's plots (held-out torques, residuals over time, residual spectra) are in `{os.path.relpath(args.output, ROOT)}/`;"
        " they draw the logged torques, which are GPL-3.0 data, so they are not copied into this repository.",
        "",
    ]
    Path(args.docs).write_text("\n".join(lines))
    print("\n".join(lines[8:8 + len(names) + 4]))
    print(json.dumps({"reduction": reduction, "worse": worse, "wall_s": wall}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
