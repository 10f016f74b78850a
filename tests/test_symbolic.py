"""jaxarm.symbolic (the sympy closed form) against jaxarm's AD path, textbook closed forms and itself.

The two sides are independent: jaxarm.symbolic derives D, C, g with sympy from the robot's
numbers (kinematics, Jacobians, D = sum m Jv^T Jv + Jw^T R I R^T Jw, Christoffel symbols,
g = dV/dq) and calls no jaxarm kinematics or AD code; jaxarm.mass_matrix / coriolis_matrix /
gravity_vector differentiate the Lagrangian with jax. Each model is derived once per module
with every inertial parameter symbolic, then evaluated at random parameters and states.

Tolerance: ``RTOL`` relative to the largest entry of the reference, float64.
"""

from __future__ import annotations

import functools
import subprocess
import sys
import warnings

import jax
import numpy as np
import pytest
import sympy as sp

import jaxarm
from jaxarm import symbolic
from jaxarm.derive import main
from tiers import tiered

RTOL = 1e-10
N_SAMPLES = 20
INERTIAL = ("mass", "com", "inertia", "armature", "gravity", "com_per_q", "inertia_per_q2")


@jax.jit
def ad_tables(robot, q, qd):
    return dict(D=jaxarm.mass_matrix(robot, q), C=jaxarm.coriolis_matrix(robot, q, qd),
                g=jaxarm.gravity_vector(robot, q), c=jaxarm.christoffel_symbols(robot, q))


def assert_close(what, got, want, rtol=RTOL):
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape, f"{what}: shape {got.shape} != {want.shape}"
    scale = max(float(np.max(np.abs(want))), 1e-300)
    err = float(np.max(np.abs(got - want)))
    assert err <= rtol * scale, f"{what}: max error {err:.3g} > {rtol:g} x {scale:.3g}\n{got}\nvs\n{want}"


def quiet_load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # rrpr_seed: singular D, by design
        return jaxarm.load_robot(name)


# Small models given as dicts: a modified-DH arm and a placement (URDF-style) arm, with
# offsets, twists that are not multiples of 90 degrees, tilted axes and a prismatic joint.
MODIFIED = {
    "name": "modified3", "convention": "modified", "gravity": [0.0, 0.0, -9.81],
    "links": [
        {"name": "l1", "joint": "R", "dh": {"a": 0.0, "alpha": 0.0, "d": 0.2, "theta": 10.0},
         "mass": 1.2, "com": [0.05, 0.01, 0.1], "inertia": [0.02, 0.03, 0.025, 0.001, 0.0, 0.002],
         "armature": 0.01},
        {"name": "l2", "joint": "R", "dh": {"a": 0.1, "alpha": -90.0, "d": 0.0, "theta": -30.0},
         "mass": 0.8, "com": [0.2, 0.0, 0.02], "inertia": [0.004, 0.01, 0.01, 0.0, 0.0005, 0.0]},
        {"name": "l3", "joint": "P", "dh": {"a": 0.3, "alpha": 37.0, "d": 0.1, "theta": 0.0},
         "mass": 0.5, "com": [0.0, 0.02, -0.1], "inertia": [0.002, 0.002, 0.0005, 0.0, 0.0, 0.0],
         "limits": [0.0, 0.4]},
    ],
}
PLACEMENT = {
    "name": "placement3", "convention": "placement", "gravity": [0.0, 0.0, -9.81],
    "links": [
        {"name": "l1", "joint": "R", "placement": {"xyz": [0.0, 0.0, 0.3], "rpy": [0, 0, 0], "axis": [0, 0, 1]},
         "mass": 2.0, "com": [0.0, 0.02, 0.1], "inertia": [0.02, 0.02, 0.01, 0.0, 0.0, 0.0]},
        {"name": "l2", "joint": "R", "placement": {"xyz": [0.05, 0.0, 0.1], "rpy": [90, 0, 30], "axis": [0, 1, 1]},
         "mass": 1.0, "com": [0.2, 0.0, 0.0], "inertia": [0.001, 0.01, 0.01, 0.0002, 0.0, 0.0]},
        {"name": "l3", "joint": "P", "placement": {"xyz": [0.3, 0.0, 0.0], "rpy": [0, -45, 0], "axis": [1, 0, 0]},
         "mass": 0.4, "com": [-0.05, 0.0, 0.0], "inertia": [0.0002, 0.002, 0.002, 0.0, 0.0, 0.0],
         "limits": [0.0, 0.2]},
    ],
}
DICTS = {"modified3": MODIFIED, "placement3": PLACEMENT}
MODELS = ("rrpr_seed", "rrpr", "planar2", "modified3", "placement3")
# the seed arm, Spong's planar arm and a placement (URDF-style) model by default; the others -m extended
PARAMS = tiered(MODELS, ("rrpr_seed", "planar2", "placement3"))


@functools.lru_cache(maxsize=None)
def robot_for(name):
    if name in DICTS:
        return jaxarm.robot_from_dict(DICTS[name])
    return quiet_load(name)


@functools.lru_cache(maxsize=None)
def derivation(name, symbolic_params=INERTIAL):
    return symbolic.derive(robot_for(name), symbolic_params, simplify="none")   # same values, no display work


def random_psd(rng, scale):
    a = rng.normal(size=(3, 3))
    return scale * (a @ a.T)


def random_robot(rng, robot):
    """robot with random inertial parameters (telescoping terms where the robot has them)."""
    n = robot.dof
    tele = np.array(robot.telescoping or (False,) * n)[:, None]
    return robot.replace(
        mass=rng.uniform(0.2, 3.0, n), com=rng.normal(0.0, 0.1, (n, 3)),
        inertia=np.stack([random_psd(rng, 0.01) for _ in range(n)]),
        armature=rng.uniform(0.0, 0.05, n), gravity=rng.normal(size=3) * 5.0,
        com_per_q=np.where(tele, rng.normal(0.0, 0.5, (n, 3)), 0.0),
        inertia_per_q2=np.where(tele[:, :, None], np.stack([random_psd(rng, 0.1) for _ in range(n)]), 0.0),
    )


def random_state(rng, robot):
    q = np.array([rng.uniform(-np.pi, np.pi) if t == "R" else rng.uniform(0.05, 1.0)
                  for t in robot.joint_types])
    return q, rng.normal(0.0, 1.5, robot.dof)


@pytest.mark.parametrize("name", PARAMS)
def test_symbolic_equals_ad_at_random_parameters_and_states(name):
    """Every inertial parameter symbolic: D, C, g and c_ijk at 20 random (parameters, q, qd)."""
    robot0 = robot_for(name)
    sym = derivation(name)
    funcs = {k: sym.lambdify(k) for k in ("D", "C", "g", "christoffel")}
    rng = np.random.default_rng(14)
    for sample in range(N_SAMPLES):
        robot = robot0 if sample == 0 else random_robot(rng, robot0)
        p = sym.parameter_values(robot)
        q, qd = random_state(rng, robot)
        ad = ad_tables(robot, q, qd)
        tag = f"{name} sample {sample}, q={q}, qd={qd}"
        assert_close(f"D {tag}", funcs["D"](q, qd, p), ad["D"])
        assert_close(f"C {tag}", funcs["C"](q, qd, p), ad["C"])
        assert_close(f"g {tag}", funcs["g"](q, qd, p), ad["g"])
        assert_close(f"c_ijk {tag}", funcs["christoffel"](q, qd, p), ad["c"])


@pytest.mark.parametrize("name", PARAMS)
def test_numeric_parameters_are_the_robots(name):
    """No symbolic parameter: the robot's own numbers, made exact, give jaxarm's D, C, g."""
    robot = robot_for(name)
    sym = derivation(name, None)
    assert sym.parameter_symbols == ()
    D, C, g = (sym.lambdify(k) for k in ("D", "C", "g"))
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd = random_state(rng, robot)
        ad = ad_tables(robot, q, qd)
        assert_close(f"{name} D at q={q}", D(q, qd), ad["D"])
        assert_close(f"{name} C at q={q}, qd={qd}", C(q, qd), ad["C"])
        assert_close(f"{name} g at q={q}", g(q, qd), ad["g"])


def test_planar2_is_spongs_closed_form_exactly():
    """Spong, Hutchinson & Vidyasagar (2006) eqs. 7.80-7.87 with l = 1, lc = 1/2, m = 1, I = 1/12."""
    sym = derivation("planar2", None)
    q1, q2 = sym.q
    qd1, qd2 = sym.qd
    c1, c2, c12, s2 = sp.cos(q1), sp.cos(q2), sp.cos(q1 + q2), sp.sin(q2)
    h = -s2 / 2                                              # -m2 l1 lc2 sin q2
    D = sp.Matrix([[sp.Rational(5, 3) + c2, sp.Rational(1, 3) + c2 / 2],
                   [sp.Rational(1, 3) + c2 / 2, sp.Rational(1, 3)]])
    C = sp.Matrix([[h * qd2, h * (qd1 + qd2)], [-h * qd1, 0]])
    g0 = sp.Rational(981, 100)
    g = sp.Matrix([g0 * (c1 / 2 + c1 + c12 / 2), g0 * c12 / 2])
    for name, got, want in (("D", sym.D, D), ("C", sym.C, C), ("g", sym.g, g)):
        diff = (got - want).applyfunc(lambda e: sp.simplify(sp.expand_trig(e)))
        assert diff == sp.zeros(*want.shape), f"{name}: {got} != {want}"


def test_exact_numbers():
    """0.0, 1/12, whole degrees become exact; other numbers keep their shortest decimal."""
    assert symbolic._exact_number(sp, 0.0) == 0
    assert symbolic._exact_number(sp, 0.08333333333333333) == sp.Rational(1, 12)
    assert symbolic._exact_number(sp, 0.784029968642) == sp.Rational("0.784029968642")
    assert symbolic._exact_angle(sp, np.deg2rad(90.0)) == sp.pi / 2
    assert sp.cos(symbolic._exact_angle(sp, np.deg2rad(-90.0))) == 0
    assert symbolic._exact_angle(sp, 0.3) == sp.Rational("0.3")
    # float32 values: the shortest decimal that round-trips in float32
    assert symbolic._exact_number(sp, np.float32(0.0042), np.float32) == sp.Rational(21, 5000)
    assert symbolic._exact_angle(sp, np.float32(np.deg2rad(90.0)), np.float32) == sp.pi / 2
    assert symbolic._exact_angle(sp, np.float32(np.deg2rad(89.95)), np.float32) != sp.pi / 2


def test_skew_symmetry_of_D_dot_minus_2C():
    """Spong property 7.5.1, exactly, for the rod-and-wrist arm with every parameter symbolic."""
    sym = derivation("rrpr")
    D, C = sym.D, sym.C
    D_dot = D.applyfunc(lambda e: sum(sp.diff(e, qk) * qdk for qk, qdk in zip(sym.q, sym.qd)))
    N = D_dot - 2 * C
    rng = np.random.default_rng(0)
    f = sp.lambdify([sym.q, sym.qd, list(sym.parameter_symbols)], N + N.T, modules="numpy", cse=True)
    p = sym.parameter_values(random_robot(rng, robot_for("rrpr")))
    q, qd = random_state(rng, robot_for("rrpr"))
    assert np.max(np.abs(f(q, qd, p))) < 1e-12


def test_generated_python_code_runs_and_agrees():
    sym = symbolic.derive(robot_for("rrpr"), ("mass", "inertia"))
    namespace: dict = {}
    exec(compile(sym.code("python"), "<generated>", "exec"), namespace)
    rng = np.random.default_rng(5)
    robot = random_robot(rng, robot_for("rrpr"))
    robot = robot_for("rrpr").replace(mass=robot.mass, inertia=robot.inertia)
    p = sym.parameter_values(robot)
    q, qd = random_state(rng, robot)
    ad = ad_tables(robot, q, qd)
    assert_close("python D", namespace["mass_matrix"](q, p), ad["D"])
    assert_close("python C", namespace["coriolis_matrix"](q, qd, p), ad["C"])
    assert_close("python g", namespace["gravity_vector"](q, p), ad["g"])


def test_generated_c_code_compiles_and_agrees(tmp_path):
    import ctypes
    import shutil

    if shutil.which("cc") is None:
        pytest.skip("no C compiler on PATH")
    sym = derivation("planar2", None)
    src, lib = tmp_path / "planar2.c", tmp_path / "planar2.so"
    src.write_text(sym.code("c"))
    subprocess.run(["cc", "-O1", "-shared", "-fPIC", "-o", str(lib), str(src), "-lm"], check=True)
    so = ctypes.CDLL(str(lib))
    arr = lambda x: (ctypes.c_double * len(x))(*x)
    q, qd = np.array([0.3, -1.1]), np.array([0.7, 0.2])
    D, C, g = arr([0.0] * 4), arr([0.0] * 4), arr([0.0] * 2)
    so.mass_matrix(arr(q), D)
    so.coriolis_matrix(arr(q), arr(qd), C)
    so.gravity_vector(arr(q), g)
    ad = ad_tables(robot_for("planar2"), q, qd)
    assert_close("C code D", np.array(D[:]).reshape(2, 2), ad["D"])
    assert_close("C code C", np.array(C[:]).reshape(2, 2), ad["C"])
    assert_close("C code g", np.array(g[:]), ad["g"])


def test_simplify_levels_change_the_form_not_the_value():
    robot = robot_for("rrpr_seed")
    forms = {lvl: symbolic.derive(robot, ("mass", "inertia"), simplify=lvl) for lvl in symbolic.SIMPLIFY}
    rng = np.random.default_rng(1)
    q, qd = random_state(rng, robot)
    p = forms["none"].parameter_values(robot)
    for which in ("D", "C", "g"):
        ref = forms["none"].lambdify(which)(q, qd, p)
        for lvl in ("light", "full"):
            assert_close(f"{which} {lvl} vs none", forms[lvl].lambdify(which)(q, qd, p), ref, rtol=1e-13)


def test_errors_name_the_problem():
    robot = robot_for("planar2")
    with pytest.raises(ValueError, match="'masses'"):
        symbolic.derive(robot, ("masses",))
    with pytest.raises(ValueError, match="not one string"):
        symbolic.derive(robot, "mass")
    with pytest.raises(ValueError, match="simplify"):
        symbolic.derive(robot, simplify="max")
    q1 = sp.Symbol("q1", real=True)
    with pytest.raises(ValueError, match="revolute angle"):
        symbolic.derive(robot, {"mass": [q1, 1]})
    with pytest.raises(ValueError, match="language"):
        derivation("planar2", None).code("fortran")


def test_missing_sympy_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "sympy", None)     # import sympy now raises ImportError
    with pytest.raises(ImportError, match=r'pip install "jaxarm\[symbolic\]"'):
        symbolic.derive(robot_for("planar2"))


def test_cli_latex_is_the_library_latex(capsys):
    assert main(["planar2", "--latex", "--symbolic", "mass,com"]) == 0
    out = capsys.readouterr().out
    sym = symbolic.derive(robot_for("planar2"), ("mass", "com"))
    assert sym.latex() in out
    assert out.count(r"\begin{bmatrix}") == 3
    assert main(["planar2", "--code", "python", "--no-simplify"]) == 0
    assert "def coriolis_matrix(q, qd):" in capsys.readouterr().out
    assert main(["planar2", "--latex", "--entries"]) == 0
    assert r"d_{12} = d_{21} &= \frac{c_{2}}{2} + \frac{1}{3}" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["planar2", "--latex", "--q", "0", "0"])
    with pytest.raises(SystemExit):
        main(["planar2", "--latex", "--symbolic", "nonsense"])


@pytest.mark.slow
def test_puma560_symbolic_equals_ad():
    """6-DOF, numeric parameters (the docs quote how long the derivation takes)."""
    robot = robot_for("puma560")
    sym = symbolic.derive(robot)
    D, C, g = (sym.lambdify(k) for k in ("D", "C", "g"))
    rng = np.random.default_rng(560)
    for _ in range(5):
        q, qd = random_state(rng, robot)
        ad = ad_tables(robot, q, qd)
        assert_close(f"puma560 D at q={q}", D(q, qd), ad["D"])
        assert_close(f"puma560 C at q={q}", C(q, qd), ad["C"])
        assert_close(f"puma560 g at q={q}", g(q, qd), ad["g"])


def test_importing_the_module_does_not_import_sympy():
    """sympy is imported when a derivation starts, so `import jaxarm.symbolic` costs nothing."""
    code = "import sys, jaxarm.symbolic, jaxarm.derive; print('sympy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
