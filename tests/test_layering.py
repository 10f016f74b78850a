"""Layering: a light core, extras that name themselves, lazy env registration, no global config.

Most checks run in a new Python process (``python -c``), where this suite's conftest (float64,
rank promotion) is not loaded and ``sys.modules`` starts empty. The fresh-venv install
(``pip install .`` without any extra) is ``scripts/check_fresh_install.sh``, run by ``.ci/run``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from jaxarm._optional import EXTRAS, install_hint, optional_dependency, require

ROOT = Path(__file__).resolve().parents[1]

# Never imported by `import jaxarm`: every optional dependency of an extra, and the test references.
HEAVY = ("gymnasium", "torch", "stable_baselines3", "matplotlib", "scipy", "optax", "tensorboard",
         "imageio", "tqdm", "rich", "sympy", "yourdfpy", "mujoco", "pinocchio")


def _python(code: str, timeout: float = 240) -> str:
    """Run ``code`` in a new interpreter outside the checkout; return its stdout (fail on error)."""
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT.parent)
    assert proc.returncode == 0, f"exit {proc.returncode}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"
    return proc.stdout


def _pyproject() -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _names(requirements) -> set[str]:
    return {re.split(r"[<>=!~;\[ ]", r, maxsplit=1)[0].lower() for r in requirements}


# --- packaging ---------------------------------------------------------------------------------

def test_core_dependencies_are_jax_numpy_pyyaml():
    assert _names(_pyproject()["project"]["dependencies"]) == {"jax", "numpy", "pyyaml"}


def test_extras_are_the_helpers_extras_and_dev_has_them_all():
    extras = _pyproject()["project"]["optional-dependencies"]
    assert set(extras) - {"dev"} == set(EXTRAS)
    dev = " ".join(extras["dev"])
    selfref = re.search(r"jaxarm\[([a-z,]+)\]", dev)
    assert selfref, f"dev does not include the extras: {extras['dev']}"
    assert set(selfref.group(1).split(",")) == set(EXTRAS)
    assert {"pytest", "pytest-xdist", "pin", "mujoco", "mujoco-mjx", "chex",
            "example-robot-data"} <= _names(extras["dev"])


def test_every_package_folder_is_installed():
    """``pip install .`` ships only the listed packages; an editable install would hide a missing one."""
    listed = set(_pyproject()["tool"]["setuptools"]["packages"])
    mapping = {"jaxarm": "jaxarm", "envs": "jaxarm.envs", "train": "jaxarm.train", "deploy": "jaxarm.deploy"}
    found = set()
    for top, name in mapping.items():
        for init in (ROOT / top).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / top).parts
            found.add(".".join((name, *rel)))
    assert {"jaxarm", "jaxarm.envs", "jaxarm.train", "jaxarm.deploy", "jaxarm.sysid"} <= found
    assert _pyproject()["tool"]["setuptools"]["package-dir"] == {
        "jaxarm.envs": "envs", "jaxarm.train": "train", "jaxarm.deploy": "deploy"}
    assert found <= listed, f"not in [tool.setuptools] packages: {sorted(found - listed)}"


def test_tooling_is_not_in_the_library():
    packages = _pyproject()["tool"]["setuptools"]["packages"]
    assert not any(p.split(".")[0] in ("scripts", "bench") for p in packages), packages
    assert not (ROOT / "jaxarm" / "sysid" / "studies.py").exists()
    assert (ROOT / "scripts" / "sysid_studies.py").exists()


@pytest.mark.extended  # tooling, not library: the scripts' own run (8 s, two subprocesses) in CI's extended tier
def test_scripts_run_from_the_repository_root():
    studies = subprocess.run([sys.executable, "scripts/sysid_studies.py"], capture_output=True, text=True,
                             cwd=ROOT, timeout=120)
    assert studies.returncode == 2 and "sysid_studies.py solvers" in studies.stdout, studies.stderr  # usage
    look = subprocess.run([sys.executable, "scripts/first_look.py"], capture_output=True, text=True,
                          cwd=ROOT, timeout=240)
    assert look.returncode == 0, look.stderr
    assert "D(q) =" in look.stdout and "singular joints (1-based): [4]" in look.stdout, look.stdout


@pytest.mark.extended  # tooling: the single-arm benchmark's own run, tiny (planar2, 50 steps), in CI's extended tier
def test_single_arm_benchmark_runs_and_its_calls_agree(tmp_path):
    env = dict(os.environ, JAX_ENABLE_X64="0")  # the benchmark times float32 and refuses x64
    run = subprocess.run([sys.executable, "bench/single_arm.py", "--models", "planar2", "--steps", "50",
                          "--repeats", "1", "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT,
                         timeout=240, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    import json

    result = json.loads((tmp_path / "results.json").read_text())
    assert [r["call"] for r in result["rows"]] == ["rollout (reference)", "rollout (fast)", "Simulator"]
    assert all(r["steps_per_s"] > 0 and r["mujoco_steps_per_s"] > 0 and not r["diverged"] for r in result["rows"])
    assert result["meta"]["final_q_spread"]["planar2"] < 1e-5  # float32 paths of one model, 50 steps
    assert "| planar2 | rollout (fast) |" in (tmp_path / "table.md").read_text()


@pytest.mark.extended  # tooling: the sysid-simulations benchmark's own run, tiny (planar2, 0.5 s), in CI's extended tier
def test_sysid_simulations_benchmark_runs():
    run = subprocess.run([sys.executable, "bench/sysid_simulations.py", "--models", "planar2", "--duration", "0.5",
                          "--repeats", "1"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    rows = [line.split("|")[1:-1] for line in run.stdout.splitlines() if line.startswith("| ") and " s " not in line]
    rows = [[cell.strip() for cell in row] for row in rows if row and row[1].strip() in ("reference", "fast")]
    assert len(rows) == 6, run.stdout
    assert all(float(row[-1]) < 1e-9 for row in rows), run.stdout  # fast and reference positions agree


# --- the core library does not import the applications ---------------------------------------

APPLICATIONS = ("jaxarm.envs", "jaxarm.train", "jaxarm.deploy")
# The only edges from the core to an application, each for a stated reason:
ALLOWED_UPWARD = {
    # `gymnasium.make("jaxarm/...")` after `import jaxarm`: the lazy registration hook (imports no Gymnasium)
    "jaxarm/__init__.py": {"jaxarm.envs", "jaxarm.envs.register_envs_lazily"},
    # the deprecated alias of jaxarm.deploy, for one release
    "jaxarm/sysid/deploy.py": {"jaxarm.deploy", "jaxarm.deploy.*", "jaxarm.deploy.__all__", "jaxarm.deploy.cli",
                               "jaxarm.deploy.cli.main"},
}


def _imported_names(path: Path) -> list[tuple[int, str]]:
    """(line, dotted name) of every import in ``path``: module level, function-local, relative (resolved),
    ``from X import y`` as ``X.y``, and ``importlib.import_module`` / ``__import__`` of a literal string."""
    import ast

    package = ".".join(("jaxarm", *path.parent.relative_to(ROOT / "jaxarm").parts))
    names = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parent + ([base] if base else []))
            names += [(node.lineno, base)] + [(node.lineno, f"{base}.{alias.name}") for alias in node.names]
        elif isinstance(node, ast.Call):
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if called in ("import_module", "__import__"):
                names += [(node.lineno, a.value) for a in node.args[:1]
                          if isinstance(a, ast.Constant) and isinstance(a.value, str)]
    return names


def test_the_core_library_imports_no_application():
    """No module of jaxarm/ (the core: everything but the mapped jaxarm.envs, jaxarm.train and
    jaxarm.deploy) imports an application, at module level or inside a function (static: parsed)."""
    found = []
    for path in sorted((ROOT / "jaxarm").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        for line, name in _imported_names(path):
            upward = any(name == app or name.startswith(app + ".") for app in APPLICATIONS)
            if upward and name not in ALLOWED_UPWARD.get(rel, ()):
                found.append(f"{rel}:{line} imports {name}")
    assert not found, "the core library imports an application:\n" + "\n".join(found)
    assert len(list((ROOT / "jaxarm").rglob("*.py"))) > 30  # the walk saw the library


def test_the_model_schema_does_not_import_its_adapters():
    """model_io (the YAML schema) is below the URDF adapter, which registers its reader with it:
    no import of jaxarm.urdf, jaxarm.urdf_cli or jaxarm.robot_data in model_io, at any level."""
    names = [name for _, name in _imported_names(ROOT / "jaxarm" / "model_io.py")]
    assert not [n for n in names if n.split(".")[:2] in (["jaxarm", "urdf"], ["jaxarm", "urdf_cli"],
                                                         ["jaxarm", "robot_data"])], names
    assert "jaxarm.model_io.register_file_reader" in [n for _, n in _imported_names(ROOT / "jaxarm" / "urdf.py")]


def test_import_jaxarm_deploy_imports_neither_the_trainers_backends_nor_mujoco():
    """The loop needs torch/SB3 only to train policies (``reach.train``), MuJoCo only to build its plant,
    matplotlib only to plot: importing the package imports none of them."""
    out = _python("""
        import sys, jaxarm.deploy
        print(sorted({"torch", "stable_baselines3", "sbx", "mujoco", "matplotlib", "tensorboard"} & set(sys.modules)))
    """)
    assert out.strip() == "[]", out


def test_the_upward_import_check_can_fail(tmp_path, monkeypatch):
    """The parser above sees function-local, relative and importlib imports (a check that cannot fail is none)."""
    module = ROOT / "jaxarm" / "sysid" / "readers.py"  # a real path, so the package is resolved; text replaced
    source = ("import importlib\n"
              "def f():\n    from jaxarm.train.run import train\n"
              "def g():\n    from ..envs import core\n"
              "def h():\n    return importlib.import_module('jaxarm.deploy.run')\n")
    monkeypatch.setattr(Path, "read_text", lambda self, *a, **k: source if self == module else "")
    names = [name for _, name in _imported_names(module)]
    assert "jaxarm.train.run.train" in names and "jaxarm.envs.core" in names and "jaxarm.deploy.run" in names


# --- the optional-dependency helper ------------------------------------------------------------

def test_missing_package_names_its_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # what an absent package looks like to import
    with pytest.raises(ModuleNotFoundError, match=re.escape('pip install "jaxarm[envs]"')) as info:
        with optional_dependency("envs", "the test"):
            import gymnasium  # noqa: F401
    assert "the test needs 'gymnasium'" in str(info.value) and info.value.name == "gymnasium"
    with pytest.raises(ModuleNotFoundError, match=re.escape('pip install "jaxarm[envs]"')):
        require("envs", "the test", "numpy", "gymnasium")


def test_helper_passes_other_errors_through():
    require("sysid", "the test", "numpy", "yaml")  # installed: nothing raised
    with pytest.raises(ModuleNotFoundError) as info, optional_dependency("envs", "the test"):
        import jaxarm.no_such_module  # noqa: F401  (a missing jaxarm module is a bug, not an extra)
    assert "pip install" not in str(info.value)
    with pytest.raises(ImportError, match="cannot import name") as info, optional_dependency("envs", "the test"):
        from numpy import no_such_name  # noqa: F401
    assert "pip install" not in str(info.value)
    with pytest.raises(ValueError, match=r"extra = 'gym': expected one of \['envs', 'rl', "):
        install_hint("gym")


# --- import jaxarm is light; registration is lazy ----------------------------------------------

def test_import_jaxarm_imports_no_optional_dependency():
    out = _python(f"""
        import sys, jaxarm
        print(sorted(set({HEAVY!r}) & set(sys.modules)))
    """)
    assert out.strip() == "[]", f"import jaxarm imported {out.strip()}"


def test_gymnasium_make_after_import_jaxarm_registers_on_gymnasium_import():
    out = _python("""
        import sys, jaxarm
        assert "gymnasium" not in sys.modules
        import gymnasium
        hooks = [f for f in sys.meta_path if type(f).__module__ == "jaxarm.envs"]
        assert not hooks, hooks                                          # the one-shot hook is gone
        assert "exec_module" not in vars(gymnasium.__spec__.loader)      # gymnasium's loader untouched
        for env_id in ("jaxarm/Reach-v0", "jaxarm/ReachGoal-v0"):
            print(type(gymnasium.make(env_id).unwrapped).__name__)
    """)
    assert out.split() == ["ReachEnv", "ReachGoalEnv"]


def test_gymnasium_imported_first_then_jaxarm():
    out = _python("""
        import gymnasium, jaxarm
        print(type(gymnasium.make("jaxarm/Reach-v0").unwrapped).__name__)
    """)
    assert out.split() == ["ReachEnv"]


def test_gymnasiums_module_form_imports_and_registers():
    out = _python("""
        import sys, gymnasium
        assert "jaxarm/ReachGoal-v0" not in gymnasium.registry and "jaxarm" not in sys.modules
        env = gymnasium.make("jaxarm.envs:jaxarm/ReachGoal-v0")
        print(type(env.unwrapped).__name__, "jaxarm/Reach-v0" in gymnasium.registry)
    """)
    assert out.split() == ["ReachGoalEnv", "True"]


def test_without_the_extras_core_works_and_adapters_say_what_to_install():
    """Gymnasium, SB3 and optax made absent (``sys.modules[name] = None``) in a new process."""
    out = _python("""
        import importlib, sys
        for name in ("gymnasium", "stable_baselines3", "optax"):
            sys.modules[name] = None
        import jax.numpy as jnp, jaxarm
        assert not [f for f in sys.meta_path if type(f).__module__ == "jaxarm.envs"]  # no hook without gymnasium
        print(jaxarm.mass_matrix(jaxarm.load_robot("planar2"), jnp.zeros(2)).shape)

        def message(action):
            try:
                action()
            except ModuleNotFoundError as err:
                return str(err)
            return "no error"

        print(message(jaxarm.envs.register_envs))
        for module in ("jaxarm.envs.reach", "jaxarm.envs.vector", "jaxarm.envs.sb3", "jaxarm.sysid"):
            print(message(lambda: importlib.import_module(module)))
        from jaxarm.train.sb3 import algo_class
        print(message(lambda: algo_class("PPO")))
        import jaxarm.envs.core  # the pure task needs only JAX
    """)
    lines = out.splitlines()
    assert lines[0] == "(2, 2)"
    extras = ["envs", "envs", "envs", "rl", "sysid", "rl"]
    for line, extra in zip(lines[1:], extras, strict=True):
        assert line.endswith(f'Install it with: pip install "jaxarm[{extra}]"'), line


# --- no global configuration side effects ------------------------------------------------------

def test_importing_every_module_leaves_jax_config_unchanged():
    """Import every module of the package in a process without this suite's conftest (no x64)."""
    out = _python("""
        import importlib, json, pkgutil, sys, warnings
        import jax, jax.numpy as jnp, numpy as np

        def snapshot():
            return dict(config={k: repr(v) for k, v in jax.config.values.items()},
                        x64=bool(jax.config.jax_enable_x64), default_dtype=str(jnp.zeros(()).dtype),
                        int_dtype=str(jnp.asarray(1).dtype), default_device=repr(jax.config.jax_default_device),
                        numpy_err=np.geterr(), warning_filters=len(warnings.filters))

        # Third-party packages change warning filters on their own import (gymnasium, torch, tqdm):
        # import them first, so that what changes below is what jaxarm's modules do.
        for dep in ("gymnasium", "gymnasium.vector", "stable_baselines3", "torch", "tqdm.auto", "matplotlib",
                    "optax", "scipy.signal", "scipy.linalg", "imageio.v2", "yaml", "sympy", "yourdfpy",
                    "mujoco", "chex"):
            try:
                importlib.import_module(dep)
            except ImportError:
                pass
        before = snapshot()
        import jaxarm, jaxarm.envs, jaxarm.train, jaxarm.deploy
        names = set()
        for pkg in (jaxarm, jaxarm.envs, jaxarm.train, jaxarm.deploy):
            for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
                if not info.name.endswith("__main__"):  # python -m entry points run on import
                    names.add(info.name)
        for name in sorted(names):
            importlib.import_module(name)
        after = snapshot()
        changed = {k: (before["config"][k], after["config"].get(k)) for k in before["config"]
                   if before["config"][k] != after["config"].get(k)}
        changed.update({k: (before[k], after[k]) for k in before if k != "config" and before[k] != after[k]})
        print(json.dumps(dict(modules=sorted(names), changed=changed)))
    """)
    import json

    result = json.loads(out.splitlines()[-1])
    expected = {"jaxarm.dynamics", "jaxarm.sim", "jaxarm.simulator", "jaxarm.derive", "jaxarm.envs.reach",
                "jaxarm.envs.vector", "jaxarm.envs.sb3", "jaxarm.train.run", "jaxarm.sysid.cli",
                "jaxarm.sysid.pipeline", "jaxarm.sysid.estimators", "jaxarm.deploy.run", "jaxarm.deploy.cli"}
    assert expected <= set(result["modules"]), sorted(expected - set(result["modules"]))
    assert result["changed"] == {}, result["changed"]
