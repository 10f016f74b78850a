"""XLA:CPU compiler options for programs that run once or rarely (private).

``ONE_OFF``: compile for compile speed, not run speed -- LLVM -O0 without its expensive passes
and the classic (non-fusion) emitters. The numbers are the same (no fast-math); a program
compiles 2-3x faster and runs slower, which pays where it runs once: the load-time singular-D
check and a trainer's init (docs/envs.md). Not the held-out evaluation: it runs every
``eval_freq`` steps and ran 8x slower so compiled (146 against 18 ms), more than it saved.
``tests/conftest.py`` sets the same flags process-wide for the test suite.
"""

ONE_OFF = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True,
           "xla_cpu_use_fusion_emitters": False}
