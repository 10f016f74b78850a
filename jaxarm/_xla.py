"""XLA:CPU compiler options for programs that run once or rarely (private).

``ONE_OFF``: compile for compile speed, not run speed -- LLVM -O0 without its expensive passes
and the classic (non-fusion) emitters. The numbers are the same (no fast-math); a program
compiles 2-3x faster and runs slower, which pays where it runs once: the load-time singular-D
check and a trainer's init (docs/envs.md). Not the held-out evaluation: it runs every
``eval_freq`` steps and ran 8x slower so compiled (146 against 18 ms), more than it saved.

``TEST_SUITE_FLAGS``: the same options plus single-threaded Eigen, as an ``XLA_FLAGS`` string, which
``tests/conftest.py`` sets process-wide for the test suite and ``scripts/machine_speed.py`` for its
reference programs. Both load this file on its own (``importlib``, by path): importing the package
imports jax, and ``XLA_FLAGS`` must be set before jax starts its backend. So this file imports nothing.
"""

ONE_OFF = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True,
           "xla_cpu_use_fusion_emitters": False}

TEST_SUITE_FLAGS = " ".join(f"--{name}={str(value).lower()}" for name, value in
                            {**ONE_OFF, "xla_cpu_multi_thread_eigen": False}.items())
