"""Tests run in float64 with rank promotion raising (Diffrax's conftest); the library never sets these.

Dtype promotion stays JAX's "standard": strict promotion is *not* set here, because optax (a
third-party dependency) does not run under it: Adam's bias correction (``decay ** count``, float
** int32) and L-BFGS's preconditioner (int32 with int64) raise ``TypePromotionError``, so
``jaxarm.sysid.optimize_excitation`` and the L-BFGS consistent fit (``solver="lbfgs"``) fail, and
so would every test that reaches them (test_sysid_excitation, the lbfgs case of
test_sysid_recovery, and probably the sysid CLI/config and optax-based training tests, which were
not run strict). Checked on 2026-12-16 with ``JAX_NUMPY_DTYPE_PROMOTION=strict`` (JAX reads the
option from the environment; it checks a file without editing this one), one file at a time: all
pass in test_sim (after its ``jnp.arange(steps) * dt`` int-times-float test code was made float),
test_properties, test_validation, test_shapes, test_float32, test_envs, test_sysid_data,
test_sysid_regressor, test_sysid_solvers, test_joint_ranges and test_inertia_order; no library
code failed there. (2026-12-15, same way: test_vector_envs and test_fast_paths pass, and the
envs' packed step, which stacked bool and float outputs, was fixed.) The rest of the suite has
not been run strict.
"""

import importlib.util
import os
import pathlib

import pytest

# The suite checks results, not speed, and most of its time is XLA compiling the many small programs
# it builds once each. These flags change how fast XLA:CPU compiles, not what it computes:
# LLVM -O0 without its expensive passes, and the classic elemental emitters instead of the newer
# fusion emitters, which compile the row path's wide fusions slowly. Measured 2026-12-17 on the
# batched-rollout, Pinocchio CRBA and check_grads tests: 188 s -> 140 s (LLVM flags) -> 93 s (both);
# the panda row-path-vs-Pinocchio test 41 s -> 24 s from the emitters alone. Single-threaded Eigen
# runs the tiny batched dots of the vmapped reference dynamics without a thread-pool hand-off per
# dot (20 chained batch-128 4x4 products: 2.4 ms -> 0.07 ms; a reference rollout 253 -> 134 ms;
# with 2 xdist workers on 2 cores there is no idle core to hand off to anyway). The benchmarks, which
# time speed, never run under these flags. Set before jax starts its backend (on first use);
# subprocesses started by the tests inherit them. Flags the user set come first.
# The flags are jaxarm._xla.TEST_SUITE_FLAGS (one definition, also used by scripts/machine_speed.py). The
# file is loaded on its own: importing the jaxarm package could start jax's backend before XLA_FLAGS.
_spec = importlib.util.spec_from_file_location("_jaxarm_xla", pathlib.Path(__file__).parents[1] / "jaxarm" / "_xla.py")
_xla = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_xla)
os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_xla.TEST_SUITE_FLAGS}".strip()

# `make test` hands whole modules to the two xdist workers (--dist loadscope: a module's cached
# fixtures and compiled programs are built once, not once per worker) in collection order
# (--no-loadscope-reorder). The longest modules go first, so that neither worker is left running
# one of them alone at the end (2026-12-17: test_float32's one subprocess took 2.3 min in the suite,
# before it was cut to one program per model).
_LONGEST_FIRST = ("test_float32.py", "test_sim.py", "test_layering.py", "test_sysid_recovery.py", "test_envs.py",
                  "test_simulator.py", "test_deploy.py", "test_train_jax.py", "test_gradients.py",
                  "test_training.py", "test_sharding.py", "test_sysid_cli.py")  # by module, 2026-12-18


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order


# No compilation cache by default. A per-run cache (empty at the start of each run, shared by the
# xdist workers) was tried on 2026-12-16 and removed: it saved repeats on the env tests (174 s ->
# 98-132 s) but writing every executable cost more elsewhere (test_float32 171 s -> 245 s; the
# whole suite from a fresh clone 27 min). For local runs, set JAX_COMPILATION_CACHE_DIR yourself
# to keep a cache across runs; it is then passed to jax below (and inherited by subprocesses).
# The C backend (Simulator.stepper(backend="c")) caches the libraries it builds under ~/.cache/jaxarm;
# the suite builds its own, in a directory of this run (each xdist worker its own), so that every run
# pays and checks the build.
if "JAXARM_CACHE_DIR" not in os.environ:
    import atexit
    import shutil
    import tempfile

    os.environ["JAXARM_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxarm-test-cache-")
    atexit.register(shutil.rmtree, os.environ["JAXARM_CACHE_DIR"], ignore_errors=True)

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
if "JAX_COMPILATION_CACHE_DIR" in os.environ:  # also where a pytest plugin imported jax first
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs",
                      float(os.environ.get("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")))


@pytest.fixture(scope="session")
def rrpr():
    """The bundled rrpr model (float64 here), shared by the modules that test on it."""
    import jaxarm

    return jaxarm.load_robot("rrpr")
