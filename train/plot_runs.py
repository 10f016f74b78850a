"""Held-out success against training wall time for several runs, on one plot.

``python -m jaxarm.train.plot_runs RUN_DIR[=LABEL] ... --out docs/success_vs_wall_time.png [--title TEXT] [--logx]``

Reads each run folder's ``evaluations.json`` (the held-out evaluations during training, with the
cumulative training wall time) and ``config.yaml``; the label defaults to ``algo, action_mode``.
Also prints one table row per run: best success, its mean distance, env steps and wall time at the
first evaluation at or above 95 %, total env steps and wall time.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from jaxarm.errors import CheckpointError
from jaxarm.model_io import load_yaml

__all__ = ["main", "summarise"]


def summarise(run_dir: Path) -> dict:
    """Best / first-95 % / total figures of one run folder."""
    run_dir = Path(run_dir)
    evals = json.loads((run_dir / "evaluations.json").read_text())
    config = load_yaml((run_dir / "config.yaml").read_text(), str(run_dir / "config.yaml"), CheckpointError)
    progress = json.loads((run_dir / "progress.json").read_text())
    best = max(evals, key=lambda e: (e["success_rate"], -e["distance_mean"]))
    first = next((e for e in evals if e["success_rate"] >= 0.95), None)
    return {"run": str(run_dir), "algo": config["algo"], "action_mode": config["env_kwargs"].get("action_mode", "torque"),
            "seed": config["seed"], "best_success": best["success_rate"], "best_distance_mean": best["distance_mean"],
            "best_timesteps": best["timesteps"], "first_95_timesteps": first and first["timesteps"],
            "first_95_wall_time_s": first and first["wall_time_s"], "total_timesteps": progress["num_timesteps"],
            "total_wall_time_s": progress["wall_time_s"], "evals": evals}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m jaxarm.train.plot_runs", description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="run folders, optionally RUN_DIR=LABEL")
    parser.add_argument("--out", required=True)
    parser.add_argument("--title", default="rrpr, Reach-v0, 200 held-out targets")
    parser.add_argument("--logx", action="store_true", help="log-scale wall-time axis")
    args = parser.parse_args(argv)

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for item in args.runs:
        path, _, label = item.partition("=")
        s = summarise(Path(path))
        label = label or f"{s['algo']}, {s['action_mode']}"
        ax.plot([e["wall_time_s"] for e in s["evals"]], [e["success_rate"] for e in s["evals"]], "o-", ms=3, label=label)
        f95 = (f"{s['first_95_timesteps']} steps / {s['first_95_wall_time_s']:.0f} s"
               if s["first_95_timesteps"] else "not reached")
        print(f"{label:32s} best {s['best_success']:6.1%} ({s['best_distance_mean'] * 100:.1f} cm)  first >=95 %: {f95:24s} "
              f"total {s['total_timesteps']} steps / {s['total_wall_time_s']:.0f} s  seed {s['seed']}")
    ax.axhline(0.95, color="gray", ls=":", lw=1)
    if args.logx:
        ax.set_xscale("log")
    ax.set_xlabel("training wall time [s] (includes compilation and held-out evaluations)")
    ax.set_ylabel("held-out success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(args.title, fontsize=10)
    ax.legend(fontsize=8, loc="lower right")  # the curves rise from the lower left
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"plot: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
