"""The batched simulator built for a robot structure (``jaxarm.Simulator``).

Independent truths: the reference dynamics of ``jaxarm.dynamics`` (arrays, ``cho_solve``; its
bias is tied to the Christoffel form in tests/test_fast_paths.py) stepped by ``vmap(rollout)``,
central finite differences for gradients, and JAX's own trace counter for recompiles.
"""

import functools
import warnings

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import sim, simulator as simulator_module
from jaxarm.structure import RobotStructure

STATE_TOL = 1e-10  # float64, absolute, on q [rad | m] and qd [rad/s | m/s] after 12 steps
FLOAT32_TOL = 2e-4  # float32 run vs the float64 reference, absolute, same 12 steps
GRAD_RTOL = 1e-6  # AD vs central differences (eps 1e-6) in float64
DT = 2e-3


@pytest.fixture(scope="module")
def case(rrpr):
    batch, steps = 4, 12
    q0 = jnp.asarray(jaxarm.sample_configurations(rrpr, batch, seed=8)).at[0, 2].set(0.66)  # past the stroke
    qd0 = jnp.asarray(np.random.default_rng(8).normal(size=(batch, 4)))
    taus = jnp.asarray(50 * np.random.default_rng(9).normal(size=(steps, batch, 4))).at[3, 1, 0].set(jnp.nan)
    return sim.init_state(rrpr, q0, qd0), taus


@functools.lru_cache(maxsize=None)
def _reference_program(robot_axis, options):
    """One compiled reference rollout per (robot_axis, options), shared by the tests that compare with it."""
    return jax.jit(jax.vmap(lambda r, s, u: sim.rollout(r, s, u, DT, dynamics="reference", **dict(options)),
                            in_axes=(robot_axis, 0, 1)))


def _reference(robot, states, taus, robot_axis=None, **options):
    return _reference_program(robot_axis, tuple(sorted(options.items())))(robot, states, taus)


def test_structure_records_the_folded_entries(rrpr):
    structure = RobotStructure.of(rrpr)
    counts = structure.count()
    # rrpr.yaml: alpha = 90, -90, 90, -90 deg and theta = 0 are all multiples of pi/2; gravity (0, 0, -9.81)
    assert counts["dh_alpha"] == 4 and counts["dh_theta"] == 4 and counts["gravity"] == 2
    half_pi = np.pi / 2
    assert dict(structure.constants)["dh_alpha"] == ((0, half_pi), (1, -half_pi), (2, half_pi), (3, -half_pi))
    assert "mass" not in counts  # no zero mass: every mass stays traced
    assert not RobotStructure.generic(rrpr).is_specialised
    assert RobotStructure.of(rrpr.replace(mass=rrpr.mass * 2.0)) == structure  # values are not structure
    assert hash(RobotStructure.of(rrpr)) == hash(structure)
    excluded = RobotStructure.of(rrpr, exclude=("gravity",))
    assert "gravity" not in excluded.count() and excluded != structure
    with pytest.raises(ValueError, match=r"exclude=\('masses',\) names unknown fields \['masses'\]"):
        RobotStructure.of(rrpr, exclude=("masses",))


def test_simulator_equals_reference_rollout(rrpr, case):
    """Folded structure, traced values: the same trajectories as vmap(rollout) of the reference
    dynamics, with a joint past its limit, saturating torques and a NaN arm; per-arm robots too."""
    states, taus = case
    simulator = jaxarm.Simulator(rrpr, dt=DT)
    expected_final, expected = _reference(rrpr, states, taus)
    final, trajectory = simulator.rollout(rrpr, states, taus)
    np.testing.assert_array_equal(final.diverged, [False, True, False, False])
    chex.assert_trees_all_close(final, expected_final, rtol=0, atol=STATE_TOL)
    chex.assert_trees_all_close(trajectory, expected, rtol=0, atol=STATE_TOL)
    # per-arm parameters (robot_axis=0) through the same structure
    robots = jax.vmap(lambda s: rrpr.replace(mass=rrpr.mass * s, viscous=rrpr.viscous * s))(jnp.linspace(0.5, 2, 4))
    final_r, _ = simulator.rollout(robots, states, taus, robot_axis=0, keep_trajectory=False)
    expected_r, _ = _reference(robots, states, taus, robot_axis=0)
    chex.assert_trees_all_close(final_r, expected_r, rtol=0, atol=STATE_TOL)
    assert not np.allclose(final_r.qd[2], final.qd[2])


def test_simulator_float32(rrpr, case):
    states, taus = case
    with jax.enable_x64(False):
        robot32 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32) if jnp.issubdtype(x.dtype, jnp.floating) else x,
                               rrpr)
        states32 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32) if x.dtype == jnp.float64 else x, states)
        final32, _ = jaxarm.Simulator(robot32, dt=DT).rollout(robot32, states32, jnp.asarray(taus, jnp.float32),
                                                               keep_trajectory=False)
        assert final32.q.dtype == jnp.float32
    expected, _ = _reference(rrpr, states, taus)
    np.testing.assert_array_equal(final32.diverged, expected.diverged)
    np.testing.assert_allclose(np.asarray(final32.q, np.float64), expected.q, rtol=0, atol=FLOAT32_TOL)


@pytest.mark.slow
def test_rk4_with_substeps_equals_reference(rrpr, case):
    states, taus = case
    final, _ = jaxarm.Simulator(rrpr, dt=DT, integrator="rk4", substeps=2).rollout(rrpr, states, taus,
                                                                                  keep_trajectory=False)
    expected, _ = _reference(rrpr, states, taus, integrator="rk4", substeps=2)
    chex.assert_trees_all_close(final, expected, rtol=0, atol=STATE_TOL)


def test_structure_mismatch_is_refused_or_flagged(rrpr, case):
    """A robot whose structural entries differ: refused by name when concrete, NaN + diverged when traced."""
    states, taus = case
    simulator = jaxarm.Simulator(rrpr, dt=DT)
    tilted = rrpr.replace(dh_alpha=rrpr.dh_alpha.at[1].set(0.3))
    with pytest.raises(jaxarm.StructureMismatchError, match=r"dh_alpha\[1\]: .*fixed at -1\*pi/2 .*got 0\.3"):
        simulator.rollout(tilted, states, taus)
    offset = rrpr.replace(com=rrpr.com.at[0, 1].set(0.01))
    with pytest.raises(jaxarm.StructureMismatchError, match=r"com\[0, 1\]"):
        simulator.rollout(offset, states, taus)
    with pytest.raises(jaxarm.StructureMismatchError, match="joint_types"):
        simulator.rollout(jaxarm.load_robot("planar2"), states, taus)
    # traced: the program cannot raise; the arms are flagged instead of silently wrong
    run = jax.jit(lambda r, s, u: simulator.rollout(r, s, u, keep_trajectory=False)[0])
    good, bad = run(rrpr, states, taus), run(tilted, states, taus)
    assert not bool(good.diverged[0]) and bool(jnp.all(bad.diverged))
    assert bool(jnp.all(jnp.isnan(bad.q)))
    # the same robot change is fine for a simulator that never folds dh_alpha
    free = jaxarm.Simulator(rrpr, dt=DT, exclude=("dh_alpha",))
    final, _ = free.rollout(tilted, states, taus, keep_trajectory=False)
    expected, _ = _reference(tilted, states, taus)
    chex.assert_trees_all_close(final, expected, rtol=0, atol=STATE_TOL)


def test_no_recompile_when_values_change(rrpr, case):
    """New masses, inertias, friction, gravity, dt: one compiled program, at top level and under the
    caller's jit."""
    states, taus = case
    simulator = jaxarm.Simulator(rrpr, dt=DT)

    @jax.jit
    @chex.assert_max_traces(n=1)
    def user_step(robot, s, u):
        return simulator.rollout(robot, s, u, keep_trajectory=False)[0].qd

    top_level = simulator_module._rollout_fast_math
    results = []
    for scale in (1.0, 1.3, 0.7):
        robot = rrpr.replace(mass=rrpr.mass * scale, inertia=rrpr.inertia * scale, viscous=rrpr.viscous * scale,
                             coulomb=rrpr.coulomb * scale, gravity=rrpr.gravity * scale)
        results.append(user_step(robot, states, taus))
        simulator.rollout(robot, states, taus, DT * scale, keep_trajectory=False)
        if scale == 1.0:
            compiled = top_level._cache_size()
    assert top_level._cache_size() == compiled, "a new parameter value recompiled the simulator"
    assert not np.allclose(results[0], results[1])
    chex.clear_trace_counter()


def test_under_user_jit_equals_top_level(rrpr, case):
    states, taus = case
    simulator = jaxarm.Simulator(rrpr, dt=DT)
    top, _ = simulator.rollout(rrpr, states, taus, keep_trajectory=False)
    inside = simulator.jit(lambda r, s, u: simulator.rollout(r, s, u, keep_trajectory=False)[0])(rrpr, states, taus)
    chex.assert_trees_all_close(inside, top, rtol=0, atol=STATE_TOL)
    assert simulator.compiler_options == sim.FAST_MATH
    one = simulator.step(rrpr, states, taus[0])
    first, _ = simulator.rollout(rrpr, states, taus[:1], keep_trajectory=False)
    chex.assert_trees_all_close(one, first, rtol=0, atol=0)


def test_step_from_python_reads_the_robot_it_is_given(rrpr, case):
    """``Simulator.step`` of a concrete robot runs the packed one-step program (robot and settings in
    one buffer, cached per robot object and dt): it equals one step of ``rollout``; a new robot
    object, a new dt, a traced robot and a traced state each give their own (never a cached) answer."""
    states, taus = case
    simulator = jaxarm.Simulator(rrpr, dt=DT)

    def one_step(robot, dt=DT):
        return simulator.rollout(robot, states, taus[:1], dt, keep_trajectory=False)[0]

    chex.assert_trees_all_close(simulator.step(rrpr, states, taus[0]), one_step(rrpr), rtol=0, atol=STATE_TOL)
    assert simulator._packed is not None and simulator._packed[0]() is rrpr  # the packed path ran
    heavier = rrpr.replace(mass=rrpr.mass * 1.5, gravity=rrpr.gravity * 0.5)
    moved = simulator.step(heavier, states, taus[0])
    chex.assert_trees_all_close(moved, one_step(heavier), rtol=0, atol=STATE_TOL)
    assert not np.allclose(moved.qd[0], one_step(rrpr).qd[0])
    chex.assert_trees_all_close(simulator.step(heavier, states, taus[0], 2 * DT), one_step(heavier, 2 * DT),
                                rtol=0, atol=STATE_TOL)
    traced_robot = jax.jit(lambda r: simulator.step(r, states, taus[0]))(heavier)
    chex.assert_trees_all_close(traced_robot, one_step(heavier), rtol=0, atol=STATE_TOL)
    traced_state = jax.jit(lambda s: simulator.step(heavier, s, taus[0]))(states)
    chex.assert_trees_all_close(traced_state, one_step(heavier), rtol=0, atol=STATE_TOL)
    with pytest.raises(ValueError, match=r"tau has shape \(4, 3\); expected \(4, 4\)"):
        simulator.step(heavier, states, taus[0, :, :3])


def test_a_new_simulator_of_the_same_arm_reuses_the_compiled_step(rrpr, case, caplog):
    """A simulator built again (one per episode, the same arm loaded twice) steps from Python without
    compiling its one-step programs again; other options (an integrator) get their own."""
    import logging

    states, taus = case
    first = jaxarm.Simulator(rrpr, dt=DT)
    expected = first.step(rrpr, states, taus[0])
    first.stepper(rrpr, states).step(taus[0])
    again = jaxarm.Simulator(jaxarm.load_robot("rrpr"), dt=DT)
    with jax.log_compiles(True), caplog.at_level(logging.DEBUG, logger="jax"):
        chex.assert_trees_all_close(again.step(rrpr, states, taus[0]), expected, rtol=0, atol=0)
        stepper = again.stepper(rrpr, states)
        stepper.step(taus[0])
    compiles = [r.getMessage() for r in caplog.records if "XLA compilation of jit(" in r.getMessage()]
    assert not [m for m in compiles if "_step_unpacking" in m or "_step_state_buffer" in m], compiles
    np.testing.assert_allclose(stepper.q, expected.q, rtol=0, atol=STATE_TOL)
    other = jaxarm.Simulator(rrpr, dt=DT, integrator="rk4")
    assert other._stepper_program(*stepper._layout) is not again._stepper_program(*stepper._layout)


def _grad_case(rrpr):
    n = rrpr.dof  # smooth dynamics: viscous friction only, no limits (docs/simulator.md)
    robot = rrpr.replace(coulomb=jnp.zeros(n)).without_limits()
    states = sim.init_state(robot, jnp.array([[0.2, 0.6, 0.45, 0.1], [-0.3, 0.9, 0.4, 0.7]]),
                            jnp.array([[0.3, -0.2, 0.05, 0.5], [0.1, 0.4, -0.1, -0.3]]))
    taus = jnp.broadcast_to(jaxarm.gravity_vector(robot, states.q[0]), (40, 2, n)) * 1.05
    return robot, states, taus


def test_gradient_through_simulator_matches_finite_differences(rrpr):
    """d(end state)/d(masses) of a 40-step rollout, reverse mode through the fast path (the
    transpose of its custom JVP), against central differences."""
    robot, states, taus = _grad_case(rrpr)
    simulator = jaxarm.Simulator(robot, dt=DT)

    def end_state(mass):
        final, _ = simulator.rollout(robot.replace(mass=mass), states, taus, keep_trajectory=False)
        return jnp.sum(final.q[:, 2] ** 2) + jnp.sum(jnp.sin(final.q)) + 0.1 * jnp.sum(final.qd)

    grad = jax.jit(jax.grad(end_state))(robot.mass)
    value = jax.jit(end_state)
    eps = 1e-6
    for k in range(robot.dof):
        e = jnp.zeros(robot.dof).at[k].set(eps)
        fd = (float(value(robot.mass + e)) - float(value(robot.mass - e))) / (2 * eps)
        assert abs(float(grad[k]) - fd) <= GRAD_RTOL * max(1.0, abs(fd)), f"mass {k}: AD {grad[k]} vs FD {fd}"
    assert float(jnp.abs(grad[2])) > 1e-3  # the rod's mass matters


@pytest.mark.slow
def test_forward_mode_through_simulator_matches_finite_differences(rrpr):
    """The custom JVP itself (forward mode), along a random direction in the masses."""
    robot, states, taus = _grad_case(rrpr)
    simulator = jaxarm.Simulator(robot, dt=DT)

    def end_state(mass):
        final, _ = simulator.rollout(robot.replace(mass=mass), states, taus, keep_trajectory=False)
        return jnp.sum(final.q[:, 2] ** 2) + jnp.sum(jnp.sin(final.q)) + 0.1 * jnp.sum(final.qd)

    value = jax.jit(end_state)
    eps = 1e-6
    direction = jnp.asarray(np.random.default_rng(3).normal(size=robot.dof))
    _, tangent = jax.jit(lambda m, d: jax.jvp(end_state, (m,), (d,)))(robot.mass, direction)
    fd = (float(value(robot.mass + eps * direction)) - float(value(robot.mass - eps * direction))) / (2 * eps)
    assert abs(float(tangent) - fd) <= GRAD_RTOL * max(1.0, abs(fd))


def test_invalid_arguments_are_named(rrpr, case):
    states, taus = case
    with pytest.raises(ValueError, match="integrator='euler'"):
        jaxarm.Simulator(rrpr, integrator="euler")
    with pytest.raises(ValueError, match="substeps=0"):
        jaxarm.Simulator(rrpr, substeps=0)
    simulator = jaxarm.Simulator(rrpr)
    with pytest.raises(ValueError, match="dt is None"):
        simulator.rollout(rrpr, states, taus)
    with pytest.raises(ValueError, match=r"taus has shape \(12, 3, 4\); expected \(T, 4, 4\)"):
        simulator.rollout(rrpr, states, taus[:, :3], DT)
    with pytest.raises(TypeError, match="traced"):
        jax.jit(lambda r: jaxarm.Simulator(r).dt)(rrpr)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jaxarm.Simulator(rrpr, dt=1e-3)
    with pytest.warns(jaxarm.StiffLimitWarning):
        jaxarm.Simulator(rrpr, dt=5e-3)
