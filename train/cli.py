"""Command lines: ``jaxarm-train CONFIG [key=value ...] [--resume]`` and ``jaxarm-eval RUN_DIR``.

``python -m jaxarm.train`` is ``jaxarm-train``. A mistaken input (a config, an override, a damaged
or conflicting run folder) prints one line ``jaxarm-train: error: ...`` and exits 2; any other
failure prints one line and exits 1. ``--debug`` shows the traceback instead.

``seeds=N`` trains N seeds of the jitted backends in one program (train/seeds.py). One command per
process trains over several processes and hosts: with ``JAX_COORDINATOR_ADDRESS``,
``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID`` set, or with ``--distributed`` on a cluster JAX
recognises (SLURM, Open MPI, ...), ``jax.distributed.initialize`` runs first (train/distributed.py,
docs/scaling.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

__all__ = ["main", "eval_main"]

_RUN_FOLDERS_ARE_CODE = (
    "Security: a run folder of the SB3/SBX backends (PPO, SAC, TD3, sbx.*) is code. Its .zip models and "
    "replay_buffer.pkl hold pickled Python objects, and loading them (--resume, jaxarm-eval) runs whatever "
    "they contain: load only run folders you made or trust. The jitted backends' .npz files (jax.PPO, "
    "jax.APG) are read without pickle. See docs/errors.md."
)


def _fail(prog: str, err: BaseException, debug: bool, code: int) -> int:
    if debug:
        raise err
    message = " ".join(str(err).split()) or type(err).__name__
    if len(message) > 2000:
        message = message[:2000] + " ..."
    if code != 2:
        message = f"{type(err).__name__}: {message} (run with --debug for the traceback)"
    print(f"{prog}: error: {message}", file=sys.stderr)
    return code


def _input_errors():
    from jaxarm.errors import JaxarmError
    from jaxarm.train.run import RunExistsError

    # ModuleNotFoundError: optional_dependency's message names the extra to install.
    return (JaxarmError, RunExistsError, FileNotFoundError, ModuleNotFoundError)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="jaxarm-train", epilog=_RUN_FOLDERS_ARE_CODE,
        description="Train an agent on a jaxarm env from a YAML config (algo: PPO | SAC | TD3 (SB3), "
                    "sbx.SAC | sbx.TQC | sbx.CrossQ | sbx.PPO, jax.PPO, jax.APG).")
    parser.add_argument("config", help="YAML config (e.g. configs/quick.yaml)")
    parser.add_argument("overrides", nargs="*", help="key=value overrides (dotted keys), e.g. total_timesteps=2e5")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in the config's run_dir from its checkpoint; the config must "
                             "match the saved one except for a larger total_timesteps, progress_bar, "
                             "gif_episodes and torch_threads (runs the checkpoint's pickled code: see below)")
    parser.add_argument("--distributed", action="store_true",
                        help="one process of a multi-process run: jax.distributed.initialize() with JAX's cluster "
                             "auto-detection (SLURM, Open MPI, ...); implied by JAX_COORDINATOR_ADDRESS, "
                             "JAX_NUM_PROCESSES, JAX_PROCESS_ID (docs/scaling.md)")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    args = parser.parse_args(argv)

    from jaxarm.train.config import load_config
    from jaxarm.train.distributed import initialize
    from jaxarm.train.run import train

    try:
        initialize(force=args.distributed)  # before anything starts JAX's backend
        config = load_config(args.config, args.overrides)
        train(config, resume=args.resume)
    except _input_errors() as err:
        return _fail("jaxarm-train", err, args.debug, 2)
    except Exception as err:  # noqa: BLE001 (one line, not a traceback; --debug shows it)
        return _fail("jaxarm-train", err, args.debug, 1)
    return 0


def eval_main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="jaxarm-eval", epilog=_RUN_FOLDERS_ARE_CODE,
                                     description="Re-evaluate a run's saved model on the held-out targets and render it.")
    parser.add_argument("run_dir", help="a run folder written by jaxarm-train (its models are loaded: see below)")
    parser.add_argument("--model", default=None, help="model file inside RUN_DIR (default best_model.zip or best_model.npz)")
    parser.add_argument("--gif-episodes", type=int, default=2, help="episodes in policy.gif (0: no GIF)")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    args = parser.parse_args(argv)

    from jaxarm.errors import CheckpointError
    from jaxarm.model_io import load_yaml
    from jaxarm.train.run import model_file, plot_learning_curve, write_eval, write_gif

    run_dir = Path(args.run_dir)
    if not (run_dir / "config.yaml").is_file():
        print(f"jaxarm-eval: error: {run_dir} has no config.yaml (not a run folder)", file=sys.stderr)
        return 2
    try:
        config = load_yaml((run_dir / "config.yaml").read_text(), str(run_dir / "config.yaml"), CheckpointError)
        if not isinstance(config, dict):
            raise CheckpointError(f"{run_dir / 'config.yaml'}: expected the run's config (a mapping)")
        from jaxarm.train.config import validate, with_defaults

        config = validate(with_defaults(config))
        args.model = args.model or model_file(config, "best_model")
        if not (run_dir / args.model).is_file():
            print(f"jaxarm-eval: error: {run_dir} has no {args.model}", file=sys.stderr)
            return 2
        res = write_eval(run_dir, config, args.model)
        plot_learning_curve(run_dir)
        if args.gif_episodes:
            write_gif(run_dir, config, episodes=args.gif_episodes, model_name=args.model)
    except _input_errors() as err:
        return _fail("jaxarm-eval", err, args.debug, 2)
    except Exception as err:  # noqa: BLE001
        return _fail("jaxarm-eval", err, args.debug, 1)
    print(json.dumps({k: v for k, v in res.items() if k != "distances"}, indent=1))
    print(f"eval: {run_dir / 'eval.json'}\nlearning curve: {run_dir / 'learning_curve.png'}")
    return 0
