"""``jaxarm-deploy CONFIG [--output DIR] [--train-seed N] [--no-progress]`` and ``jaxarm-deploy --pool RUN_DIR ...``.

Runs the loop (``jaxarm.deploy.run.run_loop``) and prints its ``table.md``, or pools the paired
transfer gaps of finished loops. Also ``python -m jaxarm.deploy``. A config error is one line on
stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml

from jaxarm.errors import ConfigError

from jaxarm.deploy.config import DeployConfigError
from jaxarm.deploy.report import pool_table, pool_transfer_gaps
from jaxarm.deploy.run import run_loop

__all__ = ["main"]

PROG = "jaxarm-deploy"


def _pool(folders, prog: str) -> int:
    files = [Path(d) if Path(d).is_file() else Path(d) / "results.json" for d in folders]
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        print(f"{prog}: error: --pool: no such results file {missing}", file=sys.stderr)
        return 2
    results = [json.loads(f.read_text()) for f in files]
    if not all(all("transfer" in m.get("reach", {}).get("policy", {}) for m in r["models"].values()) for r in results):
        print(f"{prog}: error: --pool: every loop needs a trained policy (reach.train)", file=sys.stderr)
        return 2
    print(pool_table(pool_transfer_gaps(results), folders))
    return 0


def _config(path: str, train_seed: int | None) -> dict:
    path = Path(path)
    if not path.is_file():
        raise DeployConfigError(f"config {str(path)!r} does not exist")
    config = yaml.safe_load(path.read_text()) or {}
    if train_seed is not None:
        train = (config.get("reach") or {}).get("train")
        if not isinstance(train, dict):
            raise DeployConfigError(f"--train-seed={train_seed}: the config has no reach.train section")
        train["overrides"] = list(train.get("overrides") or []) + [f"seed={train_seed}"]
    return config


def main(argv=None, prog: str = PROG) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``); return the exit status (0, or 2 on an
    invalid config or a missing results file)."""
    parser = argparse.ArgumentParser(prog=prog, description="Identify, then deploy: system identification on a "
                                                            "MuJoCo plant, closing the loop to control.")
    parser.add_argument("config", nargs="?", help="YAML config (see configs/deploy/)")
    parser.add_argument("--output", help="run folder (default: the config's 'output')")
    parser.add_argument("--train-seed", type=int, default=None,
                        help="seed of the trained policies (appended to reach.train.overrides as seed=N)")
    parser.add_argument("--pool", nargs="+", metavar="RUN_DIR",
                        help="instead of running: pool the paired transfer gaps of finished loops (run folders "
                             "or their results.json files)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    if args.pool:
        return _pool(args.pool, prog)
    if args.config is None:
        parser.error("a config is required (or --pool RUN_DIR ...)")
    try:
        results = run_loop(_config(args.config, args.train_seed), args.output, progress=not args.no_progress)
    except ConfigError as err:  # DeployConfigError and jaxarm-sysid's ConfigError
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    print((Path(args.output or results["config"]["output"]) / "table.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
