"""Run inside a fresh venv holding only ``pip install .`` (scripts/check_fresh_install.sh).

Checks that the core works without any extra and that each adapter names the extra it needs.
Prints one line per check and a closing ``fresh-install: N passed, M failed``; exits 1 on a failure.
"""

from __future__ import annotations

import importlib
import importlib.util
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

CHECKS = []


def check(fn):
    CHECKS.append(fn)
    return fn


@check
def no_extra_is_installed():
    present = [m for m in ("gymnasium", "torch", "stable_baselines3", "matplotlib", "optax", "tensorboard",
                           "imageio", "sympy", "yourdfpy", "mujoco", "pinocchio", "pytest")
               if importlib.util.find_spec(m) is not None]
    assert not present, f"not a clean venv: {present} installed"


@check
def import_jaxarm_imports_nothing_heavy():
    # A new process: jax's own CPU LAPACK calls import scipy (a jax dependency) once computing.
    code = ("import sys, jaxarm; print(sorted({'gymnasium', 'torch', 'stable_baselines3', 'matplotlib', "
            "'optax', 'scipy', 'tensorboard', 'imageio', 'sympy', 'yourdfpy'} & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out


@check
def jaxarm_is_the_installed_package():
    import jaxarm

    assert "site-packages" in Path(jaxarm.__file__).parts, jaxarm.__file__


@check
def every_source_module_is_installed():
    """Each .py of jaxarm/, envs/, train/ in the source (argv[1]) is in the installed package."""
    import jaxarm

    if len(sys.argv) < 2:
        raise AssertionError("usage: check_fresh_install.py SOURCE_TREE")
    src, installed = Path(sys.argv[1]), Path(jaxarm.__file__).parent
    expected = {Path(*p.relative_to(src / "jaxarm").parts) for p in (src / "jaxarm").rglob("*.py")}
    for top in ("envs", "train", "deploy"):
        expected |= {Path(top, *p.relative_to(src / top).parts) for p in (src / top).rglob("*.py")}
    expected |= {Path("models", p.name) for p in (src / "jaxarm" / "models").glob("*.yaml")}
    present = {p.relative_to(installed) for p in installed.rglob("*") if p.suffix in (".py", ".yaml")}
    missing = sorted(str(p) for p in expected - present)
    assert not missing, f"not installed by pip install .: {missing}"


@check
def mass_matrix_works():
    import jax.numpy as jnp
    import numpy as np

    import jaxarm

    robot = jaxarm.load_robot("rrpr")
    D = np.asarray(jaxarm.mass_matrix(robot, jnp.array([0.1, 0.2, 0.4, 0.3])))
    assert D.shape == (4, 4), D.shape
    assert np.allclose(D, D.T) and np.all(np.linalg.eigvalsh(D) > 0), D
    qdd = jaxarm.forward_dynamics(robot, jnp.zeros(4), jnp.zeros(4), jnp.zeros(4))
    assert np.all(np.isfinite(np.asarray(qdd)))


@check
def every_bundled_model_loads():
    import warnings

    import jaxarm

    names = jaxarm.list_robots()  # the package data (jaxarm/models/*.yaml) was installed
    assert {"rrpr", "rrpr_seed", "planar2", "puma560", "stanford"} <= set(names), names
    for name in names:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # rrpr_seed's singular-D warning
            jaxarm.load_robot(name)
    assert jaxarm.to_mjcf(jaxarm.load_robot("rrpr")).lstrip().startswith("<mujoco")  # no mujoco needed


def _raises_hint(action, extra):
    hint = f'pip install "jaxarm[{extra}]"'
    try:
        action()
    except ImportError as err:
        assert hint in str(err), f"message {str(err)!r} lacks {hint!r}"
        return
    raise AssertionError(f"no ImportError (expected one naming {hint!r})")


@check
def adapters_name_their_extra():
    import jaxarm.envs

    _raises_hint(jaxarm.envs.register_envs, "envs")
    for module, extra in [("jaxarm.envs.reach", "envs"), ("jaxarm.envs.vector", "envs"),
                          ("jaxarm.envs.sb3", "rl"), ("jaxarm.sysid", "sysid")]:
        _raises_hint(lambda: importlib.import_module(module), extra)
    from jaxarm.train.sb3 import algo_class

    _raises_hint(lambda: algo_class("PPO"), "rl")
    from jaxarm.symbolic import require_sympy

    _raises_hint(require_sympy, "symbolic")
    # jaxarm.urdf imports its parser lazily, once the file is found (a missing file is a RobotSpecError).
    urdf = Path(tempfile.mkdtemp()) / "arm.urdf"
    urdf.write_text('<robot name="arm"><link name="base"/></robot>')
    _raises_hint(lambda: __import__("jaxarm").load_robot(urdf), "urdf")


def main() -> int:
    failed = 0
    for fn in CHECKS:
        try:
            fn()
            print(f"ok      {fn.__name__}")
        except Exception:
            failed += 1
            print(f"FAILED  {fn.__name__}\n{traceback.format_exc()}")
    print(f"fresh-install: {len(CHECKS) - failed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
