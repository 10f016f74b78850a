"""Every fast path equals the reference (array/Christoffel) dynamics of ``jaxarm.dynamics``.

``jaxarm._fast`` re-derives D, C qd and g by AD in a row layout; here it is checked against
``mass_matrix``, ``coriolis_matrix @ qd`` (Christoffel symbols) and ``gravity_vector`` of the
reference module (and the PD action mode's diag D and g, ``joint_inertia_and_gravity``) on every bundled model (telescoping rrpr_seed included), for each bias
formulation, with nothing folded and with the robot's structure folded; and the fast step with
a folded structure against ``dynamics="reference"``, with and without XLA fast math.
"""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import _fast, dynamics, sim
from jaxarm.structure import RobotStructure
from tiers import tiered

FAST_TOL = 1e-10  # float64, absolute, on D [kg m^2], C qd, g [N m]
# The 6-DOF models take ~1 min each to compile both paths on 2 cores: opt-in (-m slow). rrpr_seed
# (rrpr with the seed's link-3 inertia axis) and planar2 (2R; rrpr has R and P joints and a
# telescoping link) with -m extended.
MODELS = tiered(("rrpr", "rrpr_seed", "planar2", "puma560", "stanford"), ("rrpr",), rest=pytest.mark.slow,
                marks={"rrpr_seed": pytest.mark.extended, "planar2": pytest.mark.extended})


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return jaxarm.load_robot(name)


@pytest.mark.parametrize("folded", [True, pytest.param(False, marks=pytest.mark.slow)])
@pytest.mark.parametrize("name", MODELS)
def test_fast_terms_equal_christoffel_reference(name, folded):
    """D, g and C qd + g of the row path -- each formulation; with the robot's structure folded
    (``RobotStructure.of``), and (slow) with nothing folded plus C qd alone -- equal the
    Christoffel-symbol reference (C qd + g and g together pin C qd)."""
    robot = _load(name)
    q = jnp.asarray(jaxarm.sample_configurations(robot, 3, seed=5))
    qd = jnp.asarray(np.random.default_rng(5).normal(size=q.shape))
    structure = RobotStructure.of(robot)
    ref = jax.jit(jax.vmap(lambda q_, v_: (dynamics.mass_matrix(robot, q_),
                                           dynamics.coriolis_matrix(robot, q_, v_) @ v_,
                                           dynamics.gravity_vector(robot, q_))))
    D_ref, cqd_ref, g_ref = ref(q, qd)

    def terms(r, q_, v_):
        rows = lambda x: tuple(x[j] for j in range(r.dof))
        m = structure.view(r) if folded else r
        out = [_fast.mass_matrix(m, q_), _fast.gravity_vector(m, q_), *_fast.joint_inertia_and_gravity(m, q_)]
        for formulation in _fast.FORMULATIONS:
            out.append(jnp.stack(_fast.dynamics_rows(m, rows(q_), rows(v_), formulation)[1]))
        if not folded:
            out.append(_fast.coriolis_force(m, q_, v_))
        return out

    D, g, diagonal, g_pd, *rest = jax.jit(jax.vmap(terms, in_axes=(None, 0, 0)))(robot, q, qd)
    label = f"{name} ({'structure folded' if folded else 'nothing folded'})"
    np.testing.assert_allclose(D, D_ref, rtol=0, atol=FAST_TOL, err_msg=f"{label}: D")
    np.testing.assert_allclose(g, g_ref, rtol=0, atol=FAST_TOL, err_msg=f"{label}: g")
    np.testing.assert_allclose(diagonal, np.diagonal(D_ref, axis1=1, axis2=2), rtol=0, atol=FAST_TOL,
                               err_msg=f"{label}: joint_inertia_and_gravity's diag D")
    np.testing.assert_allclose(g_pd, g_ref, rtol=0, atol=FAST_TOL, err_msg=f"{label}: joint_inertia_and_gravity's g")
    for formulation, bias in zip(_fast.FORMULATIONS, rest):
        np.testing.assert_allclose(bias, cqd_ref + g_ref, rtol=0, atol=FAST_TOL,
                                   err_msg=f"{label}, {formulation}: C qd + g")
    if not folded:
        np.testing.assert_allclose(rest[-1], cqd_ref, rtol=0, atol=FAST_TOL, err_msg=f"{label}: C qd")


@pytest.mark.parametrize("dtype, rel", [(jnp.float64, 4e-16), (jnp.float32, 2e-7)])
def test_polynomial_sincos_matches_libm(dtype, rel):
    """The vectorisable sincos equals numpy's sin/cos (float64 libm) to round-off of x itself,
    across quadrant boundaries and many turns; its derivative is (cos, -sin)."""
    x = np.concatenate([np.linspace(-60.0, 60.0, 100_001), np.pi / 4 * np.arange(-40, 41)])
    x = np.asarray(jnp.asarray(x, dtype)).astype(np.float64)  # the values the function sees
    s, c = jax.jit(_fast._sincos)(jnp.asarray(x, dtype))
    tolerance = rel * (1.0 + np.abs(x))
    assert np.all(np.abs(np.asarray(s, np.float64) - np.sin(x)) <= tolerance)
    assert np.all(np.abs(np.asarray(c, np.float64) - np.cos(x)) <= tolerance)
    _, (ds, dc) = jax.jvp(_fast._sincos, (jnp.asarray(0.7, dtype),), (jnp.asarray(2.0, dtype),))
    np.testing.assert_allclose([ds, dc], [2 * np.cos(0.7), -2 * np.sin(0.7)], rtol=10 * rel)


def test_unrolled_cholesky_solves():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, 5))
    spd = a @ a.T + 5 * np.eye(5)
    rhs = rng.normal(size=5)
    x = _fast.cholesky_solve(tuple(tuple(jnp.asarray(v) for v in row) for row in spd), tuple(jnp.asarray(rhs)))
    np.testing.assert_allclose(np.array(x), np.linalg.solve(spd, rhs), rtol=1e-12)


@pytest.mark.parametrize("integrator, fast_math", [
    ("semi_implicit_euler", False), ("rk4", True),
    pytest.param("semi_implicit_euler", True, marks=pytest.mark.slow),
    pytest.param("rk4", False, marks=pytest.mark.slow)])
def test_fast_step_equals_reference_step(integrator, fast_math):
    """step(dynamics="fast", structure=...) vs dynamics="reference": a batch hitting limits,
    saturating, with one NaN arm (the generic, nothing-folded row path: tests/test_sim.py)."""
    robot = _load("rrpr")
    q = jnp.asarray(jaxarm.sample_configurations(robot, 4, seed=6)).at[0, 2].set(0.66)  # past the stroke
    qd = jnp.asarray(np.random.default_rng(6).normal(size=q.shape))
    taus = jnp.asarray(100 * np.random.default_rng(7).normal(size=(20, 4, 4))).at[3, 1, 0].set(jnp.nan)
    options = sim.FAST_MATH if fast_math else None

    structure = RobotStructure.of(robot)

    def run(kind):
        folded = dict(structure=structure) if kind == "fast" else {}
        fn = jax.vmap(lambda s, u: sim.rollout(robot, s, u, 1e-3, integrator=integrator, dynamics=kind,
                                               **folded)[0], in_axes=(0, 1))
        return jax.jit(fn, compiler_options=options)(sim.init_state(robot, q, qd), taus)

    fast, ref = run("fast"), run("reference")
    np.testing.assert_array_equal(fast.diverged, [False, True, False, False])
    np.testing.assert_array_equal(ref.diverged, fast.diverged)
    np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.qd, ref.qd, rtol=0, atol=1e-8)


def test_unknown_dynamics_named():
    robot = _load("rrpr")
    with pytest.raises(ValueError, match="dynamics='christoffel'"):
        sim.acceleration(robot, jnp.zeros(4), jnp.zeros(4), jnp.zeros(4), dynamics="christoffel")
