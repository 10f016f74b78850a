"""``jaxarm-sysid CONFIG [--output DIR] [--no-progress]``: the identification pipeline as a command.

Argument parsing, the one-line error (a ``ConfigError`` or ``LogFormatError``: exit status 2) and
the printed summary of the metrics; the work is ``jaxarm.sysid.pipeline.run`` (the library function,
which other applications call directly).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

from jaxarm.errors import LogFormatError
from jaxarm.sysid import pipeline
from jaxarm.sysid.config import ConfigError

__all__ = ["main", "ConfigError"]

# The metrics printed in full although they are lists or dicts.
_SHOWN_NESTED = ("samples", "fit_convergence", "iv", "cv_pooled_rmse", "cv_reduction_vs_initial", "regularization")


def main(argv=None) -> int:
    """Run ``jaxarm-sysid`` on ``argv`` (default ``sys.argv[1:]``); return the exit status (0, or 2 on an
    invalid config or log, with one line on stderr)."""
    parser = argparse.ArgumentParser(prog="jaxarm-sysid",
                                     description="Generate or load data, identify, and write a run folder.")
    parser.add_argument("config", help="YAML config (see configs/sysid/)")
    parser.add_argument("--output", help="run folder (default: the config's 'output')")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    args = parser.parse_args(argv)
    try:
        metrics = pipeline.run(pipeline.load_config(args.config), Path(args.output) if args.output else None,
                               progress=not args.no_progress)
    except (ConfigError, LogFormatError) as err:
        print(f"jaxarm-sysid: error: {err}", file=sys.stderr)
        return 2
    shown = {k: v for k, v in metrics.items() if not isinstance(v, (list, dict)) or k in _SHOWN_NESTED}
    if "coverage" in metrics:
        shown["coverage"] = {k: v for k, v in metrics["coverage"].items() if k != "mean_z"}
    print(json.dumps(shown, indent=2))
    return 0


def __getattr__(name: str):
    """``run``, ``load_config`` and the stage functions moved to ``jaxarm.sysid.pipeline`` (kept here,
    with a ``DeprecationWarning``, for one release)."""
    if name in ("run", "load_config") or (name.startswith("_") and not name.startswith("__")
                                          and hasattr(pipeline, name)):
        warnings.warn(f"jaxarm.sysid.cli.{name} is deprecated; use jaxarm.sysid.pipeline.{name}",
                      DeprecationWarning, stacklevel=2)
        return getattr(pipeline, name)
    raise AttributeError(f"module 'jaxarm.sysid.cli' has no attribute {name!r}")


if __name__ == "__main__":
    sys.exit(main())
