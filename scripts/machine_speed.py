"""How fast this machine compiles right now: the number to read a test-suite time against (tooling).

    .venv/bin/python scripts/machine_speed.py

Most of the default suite's time is XLA compiling (docs/testing.md), and on the 2-core CI machine
that speed drifts by up to 2x between hours (other tenants). This script compiles the same three
programs the suite is made of -- a reverse-mode gradient through a 50-step reference rollout (rrpr),
the Panda's batched forward dynamics, and a Simulator rollout -- under the suite's XLA flags
(``jaxarm._xla.TEST_SUITE_FLAGS``, as ``tests/conftest.py`` sets them) and prints the seconds XLA took, the
best of three rounds. ``.ci/run`` prints it before and after ``make test``; docs/testing.md pairs
suite times with it.
"""

from __future__ import annotations

import importlib.util
import os
import time
from pathlib import Path

# jaxarm/_xla.py loaded on its own, as tests/conftest.py does: the package would import jax, and the
# flags must be in the environment before jax starts its backend.
_spec = importlib.util.spec_from_file_location("_jaxarm_xla", Path(__file__).resolve().parents[1] / "jaxarm" / "_xla.py")
_xla = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_xla)
os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_xla.TEST_SUITE_FLAGS}".strip()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxarm  # noqa: E402
from jaxarm import sim  # noqa: E402


def _programs():
    jax.config.update("jax_enable_x64", True)  # the suite's dtype; a script, not the library
    rrpr = jaxarm.load_robot("rrpr").without_limits()
    panda = jaxarm.load_robot("panda")
    q0 = jnp.array([0.2, 0.6, 0.45, 0.1])

    def loss(mass):
        final, _ = sim.rollout(rrpr.replace(mass=mass), sim.init_state(rrpr, q0, q0), jnp.zeros((50, 4)), 2e-3)
        return jnp.sum(final.q ** 2)

    simulator = jaxarm.Simulator(rrpr, dt=1e-3)
    batch = jnp.zeros((8, 7))
    return [
        (jax.jit(jax.grad(loss)), (rrpr.mass,)),
        (jax.jit(jax.vmap(jaxarm.forward_dynamics, in_axes=(None, 0, 0, 0))), (panda, batch, batch, batch)),
        (jax.jit(lambda s, u: simulator.rollout(rrpr, s, u)), (sim.init_state(rrpr, jnp.zeros((4, 4))),
                                                               jnp.zeros((20, 4, 4)))),
    ]


def main() -> None:
    programs = _programs()
    rounds = []
    for _ in range(3):
        jax.clear_caches()  # JAX caches compiled programs by their lowered text: each round compiles anew
        lowered = [function.lower(*args) for function, args in programs]
        started = time.perf_counter()
        for program in lowered:
            program.compile()
        rounds.append(time.perf_counter() - started)
    print(f"machine speed (scripts/machine_speed.py): XLA compiled the three reference programs in "
          f"{min(rounds):.2f} s (best of {len(rounds)} rounds: {', '.join(f'{r:.2f}' for r in rounds)})")


if __name__ == "__main__":
    main()
