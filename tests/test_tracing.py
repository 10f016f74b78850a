"""Compilation and precision: parameter changes never retrace; float32 agrees with float64.

The Robot's array fields are traced leaves and its structure (joint types, DOF,
convention, name, telescoping, singular joints) is static (``jaxarm/robot.py``), so a
jitted function of a robot compiles once per structure, whatever the masses (the
test jaxsim keeps in ``tests/test_pytree.py``, with ``chex.assert_max_traces``).
"""

import inspect
import logging

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm


def _dynamics(robot, q, qd, tau):
    return jaxarm.mass_matrix(robot, q), jaxarm.bias_force(robot, q, qd), jaxarm.forward_dynamics(robot, q, qd, tau)


def _variants(robot):
    """The same structure with other parameter values, built the ways users build them."""
    rng = np.random.default_rng(0)
    n = robot.dof
    return [
        robot.replace(mass=robot.mass * 1.7),
        robot.replace(inertia=robot.inertia * 0.5, com=robot.com + 0.01),
        robot.replace(mass=np.asarray(robot.mass) * 0.9),  # a numpy array is as good as a jax one
        robot.replace(armature=robot.armature + 0.05, viscous=robot.viscous * 3,
                      coulomb=robot.coulomb * 0, gravity=jnp.asarray([0.0, -9.81, 0.0])),
        robot.replace(dh_a=robot.dh_a + jnp.asarray(rng.uniform(0, 0.05, n))),
        jaxarm.load_robot(robot.name),  # a fresh load: equal static fields, new arrays
    ]


def test_new_parameter_values_do_not_retrace(caplog):
    robot = jaxarm.load_robot("rrpr")
    chex.clear_trace_counter()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def step(robot, q, qd, tau):
        return jaxarm.forward_dynamics(robot, q, qd, tau)

    q = jnp.asarray(jaxarm.sample_configurations(robot, 1)[0])
    qd, tau = jnp.full(robot.dof, 0.3), jnp.full(robot.dof, 0.2)
    with jax.log_compiles(True), caplog.at_level(logging.DEBUG, logger="jax"):
        results = [np.asarray(step(robot, q, qd, tau))]
        for variant in _variants(robot):
            results.append(np.asarray(step(variant, q, qd, tau)))  # AssertionError on a second trace
    # Nor is the traced program compiled again by XLA. (``step._cache_size()`` may still grow:
    # the C++ dispatch cache keys a numpy leaf apart from a jax.Array, then reuses the executable.)
    compiles = [r for r in caplog.records if "XLA compilation of jit(step)" in r.getMessage()]
    assert len(compiles) == 1, [r.getMessage() for r in compiles]
    # The new values really reached the computation.
    for k, r in enumerate(results[1:-1], start=1):
        assert not np.allclose(r, results[0]), f"variant {k} gave the base robot's accelerations"
    np.testing.assert_allclose(results[-1], results[0], rtol=1e-14)


def test_only_a_change_of_structure_retraces():
    rrpr, planar2 = jaxarm.load_robot("rrpr"), jaxarm.load_robot("planar2")
    chex.clear_trace_counter()

    @jax.jit
    @chex.assert_max_traces(n=2)
    def mass(robot, q):
        return jaxarm.mass_matrix(robot, q)

    mass(rrpr, jnp.zeros(4))
    mass(planar2, jnp.zeros(2))  # another DOF count: a second trace, allowed
    mass(rrpr.replace(mass=rrpr.mass * 2), jnp.ones(4))  # back to the first structure: cached
    mass(planar2.replace(inertia=planar2.inertia * 3), jnp.ones(2))
    assert mass._cache_size() == 2


# every public function of jaxarm.dynamics, and the kinematics of a robot and q
PUBLIC_JITTED = (*jaxarm.dynamics.__all__, "forward_kinematics", "end_effector_pose", "end_effector_position",
                 "com_positions", "geometric_jacobian")


def _call(name, robot, q):
    """``jaxarm.<name>(robot, ...)`` with its joint-vector arguments, each read off its signature."""
    function = getattr(jaxarm, name)
    values = {"q": q, "qd": 0.3 * jnp.ones_like(q), "qdd": 0.3 * jnp.ones_like(q), "tau": 0.3 * jnp.ones_like(q)}
    arguments = list(inspect.signature(function).parameters)[1:]
    return np.asarray(function(robot, *(values[a] for a in arguments)))


@pytest.mark.parametrize("name", PUBLIC_JITTED)
def test_public_functions_called_eagerly_compile_once_per_structure(name, caplog):
    """Called outside any jit (a notebook, a controls course), each public physics function runs as
    one compiled program, as jaxsim's API functions do, not op by op (an eager panda mass_matrix took
    167 ms a call op by op, 0.20 ms compiled: python bench/eager_calls.py): new parameter values and new
    states reuse it."""
    robot = jaxarm.load_robot("planar2")  # the smallest programs: the property, not the arm, is under test
    q = jnp.asarray(jaxarm.sample_configurations(robot, 2, seed=1))
    getattr(jaxarm, name).clear_cache()  # an AttributeError if the function is not jitted
    with jax.log_compiles(True), caplog.at_level(logging.DEBUG, logger="jax"):
        first = _call(name, robot, q[0])
        others = [_call(name, variant, q[1]) for variant in _variants(robot)[:2]]
    compiles = [r.getMessage() for r in caplog.records if f"XLA compilation of jit({name})" in r.getMessage()]
    assert len(compiles) == 1, compiles
    if name != "friction_torque":  # friction reads qd and the friction fields only (unchanged here)
        assert not np.allclose(others[0], first), "the new values did not reach the computation"


# --- float32 vs float64 ---------------------------------------------------------------

F32_EPS = float(np.finfo(np.float32).eps)  # 1.19e-7


# -m extended: test_float32 runs every bundled model in float32 by default (D against MuJoCo to 1e-4)
@pytest.mark.parametrize("name", [pytest.param("rrpr", marks=pytest.mark.extended),
                                  pytest.param("puma560", marks=pytest.mark.slow)])
def test_float32_agrees_with_float64(name):
    rng = np.random.default_rng(4)
    robot64 = jaxarm.load_robot(name)
    q = jaxarm.sample_configurations(robot64, 4, seed=4)
    qd = rng.uniform(-1.0, 1.0, q.shape)
    tau = rng.uniform(-1.0, 1.0, q.shape) * np.minimum(np.asarray(robot64.effort_limit), 10.0)
    batched = jax.jit(jax.vmap(_dynamics, in_axes=(None, 0, 0, 0)))

    D64, b64, a64 = (np.asarray(x) for x in batched(robot64, jnp.asarray(q), jnp.asarray(qd), jnp.asarray(tau)))
    assert D64.dtype == np.float64

    with jax.enable_x64(False):
        robot32 = jaxarm.load_robot(name)  # built under the float32 default
        leaves = jax.tree_util.tree_leaves(robot32)
        assert {leaf.dtype for leaf in leaves} == {jnp.dtype("float32")}, {leaf.dtype for leaf in leaves}
        args32 = [jnp.asarray(x.astype(np.float32)) for x in (q, qd, tau)]
        out32 = batched(robot32, *args32)
        assert all(x.dtype == jnp.float32 for x in out32), [x.dtype for x in out32]
        D32, b32, a32 = (np.asarray(x, dtype=np.float64) for x in out32)

    # Stated tolerances (observed errors are ~1e-7, printed below): D and the bias force are sums
    # of products of well-scaled terms, so within 1e-5 of their largest entry (~100 ulps). The
    # accelerations solve D qdd = rhs, so their error may grow with the condition number of D
    # (Higham, Accuracy and Stability of Numerical Algorithms, 2002, thm 7.2): 10 eps32 cond(D).
    def rel(actual, expected):
        return np.abs(actual - expected).max(axis=tuple(range(1, actual.ndim))) / np.abs(expected).max(
            axis=tuple(range(1, actual.ndim)))

    cond = np.linalg.cond(D64)
    assert np.all(rel(D32, D64) < 1e-5), rel(D32, D64)
    assert np.all(rel(b32, b64) < 1e-5), rel(b32, b64)
    assert np.all(rel(a32, a64) < 10 * F32_EPS * cond), (rel(a32, a64), cond)
    print(f"{name}: float32 rel. errors D {rel(D32, D64).max():.2g}, bias {rel(b32, b64).max():.2g}, "
          f"qdd {rel(a32, a64).max():.2g} (cond(D) up to {cond.max():.3g})")
