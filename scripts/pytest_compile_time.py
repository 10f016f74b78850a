"""Where the test suite's time goes, by JAX's own timers (a pytest plugin; tooling, not a test).

    PYTHONPATH=scripts .venv/bin/python -m pytest -p pytest_compile_time -n 2 --dist loadscope \\
        --no-loadscope-reorder -q
    python scripts/pytest_compile_time.py        # the summary: totals, then per module

Per test (setup, call and teardown together) it sums the durations JAX reports through
``jax.monitoring`` -- tracing (``/jax/core/compile/jaxpr_trace_duration``), lowering to MLIR
(``jaxpr_to_mlir_module_duration``) and XLA compiling (``backend_compile_duration``) -- beside the
test's wall time, and writes one JSON per xdist worker to ``$JAXARM_COMPILE_TIME_DIR`` (default
``runs/compile_time``). Programs compiled in subprocesses the tests start are not seen.
"""

from __future__ import annotations

import collections
import glob
import json
import os
import pathlib
import time

import pytest

_OUT = pathlib.Path(os.environ.get("JAXARM_COMPILE_TIME_DIR", "runs/compile_time"))
_EVENTS = ("jaxpr_trace_duration", "jaxpr_to_mlir_module_duration", "backend_compile_duration")
_per_test = collections.defaultdict(lambda: collections.defaultdict(float))
_current = {"test": None}


def _listener(event, duration, **_):
    if _current["test"] is not None:
        _per_test[_current["test"]][event.rsplit("/", 1)[-1]] += duration


def pytest_configure(config):
    import jax.monitoring

    jax.monitoring.register_event_duration_secs_listener(_listener)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _current["test"] = item.nodeid
    start = time.perf_counter()
    yield
    _per_test[item.nodeid]["wall"] += time.perf_counter() - start
    _current["test"] = None


def pytest_sessionfinish(session):
    _OUT.mkdir(parents=True, exist_ok=True)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    (_OUT / f"{worker}.json").write_text(json.dumps(_per_test))


def summary(folder: pathlib.Path = _OUT) -> str:
    per_test = {}
    for path in sorted(glob.glob(str(folder / "*.json"))):
        per_test.update(json.loads(pathlib.Path(path).read_text()))
    by_module = collections.defaultdict(collections.Counter)
    for test, times in per_test.items():
        by_module[test.split("::")[0]].update(times)
    total = sum(by_module.values(), collections.Counter())
    lines = [f"{len(per_test)} tests, {total['wall']:.0f} s of test time: tracing {total[_EVENTS[0]]:.0f} s, "
             f"lowering {total[_EVENTS[1]]:.0f} s, XLA compiling {total[_EVENTS[2]]:.0f} s",
             f"{'module':45s} {'wall':>6s} {'trace':>6s} {'lower':>6s} {'compile':>7s}"]
    for module, c in sorted(by_module.items(), key=lambda kv: -kv[1]["wall"]):
        lines.append(f"{module:45s} {c['wall']:6.1f} {c[_EVENTS[0]]:6.1f} {c[_EVENTS[1]]:6.1f} {c[_EVENTS[2]]:7.1f}")
    return "\n".join(lines)


if __name__ == "__main__":
    print(summary())
