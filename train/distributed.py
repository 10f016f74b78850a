"""Start-up of a training run spread over processes (hosts) with ``jax.distributed``.

JAX's multi-controller runtime (the one MaxText, Brax and Playground use): every process runs the
same program on the same config; ``jax.distributed.initialize`` connects them to one coordinator,
after which ``jax.devices()`` lists the devices of every process and a ``jax.sharding.Mesh`` over
them spans all hosts. Arrays laid out on that mesh are split between the processes, and the
collectives ``jit`` inserts (all-reduce of the gradients, gathers of the shuffled batch) travel
between them (on CPU over gloo, JAX's default CPU collectives).

``initialize`` reads the usual environment::

    JAX_COORDINATOR_ADDRESS   host:port of process 0 (read by JAX itself)
    JAX_NUM_PROCESSES         number of processes
    JAX_PROCESS_ID            this process's rank, 0 ... JAX_NUM_PROCESSES - 1

Where these are unset and ``force`` is true (``jaxarm-train --distributed``), JAX detects them from
the cluster (SLURM, Open MPI, Kubernetes job sets, Cloud TPU; ``jax._src.clusters``). With neither,
the run is one process, as before. What is split and what is replicated: train/seeds.py and
docs/scaling.md.
"""

from __future__ import annotations

import os

__all__ = ["ENV_VARS", "initialize", "is_writer", "process_count"]

ENV_VARS = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")


def _env_int(name: str):
    from jaxarm.errors import ConfigError

    text = os.environ.get(name)
    if text is None or text == "":
        return None
    try:
        value = int(text)
    except ValueError:
        raise ConfigError(f"environment variable {name}={text[:40]!r}; expected an integer") from None
    if value < 0:
        raise ConfigError(f"environment variable {name}={value}; expected an integer >= 0")
    return value


def initialize(force: bool = False) -> bool:
    """Connect this process to the others of the run, once, before JAX starts its backend.

    Args:
        force: initialise even when none of ``ENV_VARS`` is set (cluster auto-detection).

    Returns:
        True when the run is multi-process after the call (``jax.distributed`` initialised, now or
        earlier), False for a one-process run (nothing set, nothing done).

    Raises:
        ConfigError: ``JAX_NUM_PROCESSES`` / ``JAX_PROCESS_ID`` are not integers, or the rank is
            not below the count.
    """
    import jax

    from jaxarm.errors import ConfigError

    if jax.distributed.is_initialized():
        return True
    if not force and not any(os.environ.get(name) for name in ENV_VARS):
        return False
    count, rank = _env_int("JAX_NUM_PROCESSES"), _env_int("JAX_PROCESS_ID")
    if count is not None and rank is not None and rank >= count:
        raise ConfigError(f"JAX_PROCESS_ID={rank} with JAX_NUM_PROCESSES={count}; expected a rank below the count")
    jax.distributed.initialize(os.environ.get("JAX_COORDINATOR_ADDRESS") or None, count, rank)
    return True


def is_writer() -> bool:
    """True on the process that writes the run folder: process 0, or the only process.

    Does not start JAX's backend when ``jax.distributed`` was never initialised.
    """
    import jax

    return not jax.distributed.is_initialized() or jax.process_index() == 0


def process_count() -> int:
    """How many processes run this program (1 without ``jax.distributed``)."""
    import jax

    return jax.process_count() if jax.distributed.is_initialized() else 1
