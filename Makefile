# Two commands on a fresh clone:  `make demo`  and  `make test`.
# Each creates .venv itself: `make test` with every extra (".[dev]"), `make demo` with the training
# extra (".[rl]"). torch is installed first from its CPU build so that stable-baselines3's
# dependency on torch never pulls a multi-GB CUDA build.
# --no-compile: pip does not byte-compile every installed file, one at a time (torch's install 52 s ->
# 15 s); `make test` byte-compiles the venv on both cores instead (below).
# `make check-install`: `pip install .` (the core, no extra) into an empty venv and check it.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
TORCH   ?= torch==2.13.0
BASE    := $(VENV)/.torch
RL      := $(VENV)/.installed-rl
STAMP   := $(VENV)/.installed

.PHONY: demo test test-extended venv check-install clean

$(BASE):
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --no-compile "$(TORCH)"
	touch $(BASE)

# The demo needs only the training extra (`.[rl]`: SB3, torch, gymnasium, tensorboard, plots, GIFs),
# not the test suite's references (Pinocchio, MuJoCo, MJX, SBX, example-robot-data's 414 MB, sympy):
# 2026-12-17, a fresh venv with `.[rl]` took 73 s against ~2 min for `.[dev]`. The full install
# satisfies the demo too, so `make test` then `make demo` installs once.
$(RL): pyproject.toml $(BASE)
	$(BIN)/pip install -q --no-compile -e ".[rl]"
	touch $(RL)

# The test suite starts ~20 Python processes (2 xdist workers, the subprocess tests), and this machine
# sets PYTHONDONTWRITEBYTECODE=1: Python never caches the bytecode it compiles on import, so without a
# compile step every process recompiled jax, torch, ... from source (`import jax` 3.1 s against 1.7 s;
# `make test` in a fresh clone, 2026-12-18: 6 min 27 s without, 5 min 24 s with, user CPU 11:56 -> 9:53).
# So the venv is byte-compiled once, on both cores (~35 s). Its exit status is ignored: a file that does
# not compile (torch ships a Python 3.12-only test helper) would fail at import as it does without it.
$(STAMP): pyproject.toml $(BASE)
	$(BIN)/pip install -q --no-compile -e ".[dev]"
	$(BIN)/python -m compileall -q -j 2 $$($(BIN)/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])") > /dev/null || true
	touch $(STAMP) $(RL)

venv: $(STAMP)

# The main job: SAC+HER on the seed arm (rrpr) with configs/quick.yaml; each run gets its own folder.
demo: $(RL)
	$(BIN)/python -m jaxarm.train configs/quick.yaml run_dir=runs/quick-$(shell date +%Y%m%d-%H%M%S)

# `make test` byte-compiles this checkout's own code too (the editable install imports it from here),
# each run: Python recompiles a file edited since from its timestamp, and unchanged files cost nothing.
test: $(STAMP)
	$(BIN)/python -m compileall -q -j 2 jaxarm envs train deploy tests scripts > /dev/null || true
	$(BIN)/python -m pytest -n 2 --dist loadscope --no-loadscope-reorder -q

# The checks `make test` makes once, repeated on more models, integrators and solvers, and the long
# statistical ones (marker `extended`); CI runs them after `make test`.
test-extended: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist loadscope --no-loadscope-reorder -q -m "extended and not slow"

check-install:
	PY=$(PY) bash scripts/check_fresh_install.sh

clean:
	rm -rf $(VENV) build *.egg-info
