"""Timing shared by the benchmark scripts (run as ``python bench/<script>.py``, which puts this folder
on ``sys.path``)."""

from __future__ import annotations

import time

import jax


def best_time(fn, repeats: int) -> float:
    """Best wall time [s] of ``repeats`` calls of ``fn``, each waited for (``jax.block_until_ready``)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return best
