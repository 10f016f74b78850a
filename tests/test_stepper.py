"""``Simulator.stepper``: arms stepped in place from Python (``jaxarm.stepper.Stepper``), on both
backends (``"xla"``, and ``"c"``: the same traced step translated to C).

Independent truth: the reference dynamics (arrays, ``cho_solve``) stepped by ``vmap(rollout)``, as in
tests/test_simulator.py, and JAX's own compile-cache counter for recompiles.
"""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import sim
from jaxarm.structure import StructureMismatchError

STATE_TOL = 1e-10  # float64, absolute, on q [rad | m], qd [rad/s | m/s] and t [s] after 6 steps
FLOAT32_TOL = 2e-4  # float32 stepper vs the float64 reference, absolute, same 6 steps
DT = 2e-3


@pytest.fixture(scope="module")
def case(rrpr):
    batch, steps = 3, 6
    q0 = jnp.asarray(jaxarm.sample_configurations(rrpr, batch, seed=4))
    qd0 = jnp.asarray(np.random.default_rng(4).normal(size=(batch, 4)))
    taus = np.asarray(40 * np.random.default_rng(5).normal(size=(steps, batch, 4)))
    taus[2, 1, 0] = np.nan  # arm 1 diverges at step 3 and keeps its last finite state
    return sim.init_state(rrpr, q0, qd0), taus


@jax.jit  # one program for every call of the same shapes: new values (the heavier arm, dt) reuse it
def _reference_program(robot, states, taus, dt):
    return jax.vmap(lambda s, u: sim.rollout(robot, s, u, dt, dynamics="reference"), in_axes=(0, 1))(states, taus)


def _reference(robot, states, taus, dt=DT):
    return _reference_program(robot, states, jnp.asarray(taus), dt)


def _assert_state(stepper, expected, atol):
    np.testing.assert_allclose(stepper.q, expected.q, rtol=0, atol=atol)
    np.testing.assert_allclose(stepper.qd, expected.qd, rtol=0, atol=atol)
    np.testing.assert_allclose(stepper.t, expected.t, rtol=0, atol=atol)
    np.testing.assert_array_equal(stepper.diverged, expected.diverged)


BACKENDS = pytest.mark.parametrize("backend", ["xla", "c"])


@BACKENDS
def test_stepper_equals_the_reference_rollout_step_by_step(rrpr, case, backend):
    states, taus = case
    stepper = jaxarm.Simulator(rrpr, dt=DT).stepper(rrpr, states, backend=backend)
    _, trajectory = _reference(rrpr, states, taus)
    for k, tau in enumerate(taus):
        stepper.step(tau if k % 2 else jnp.asarray(tau))  # NumPy and JAX torques alike
        _assert_state(stepper, jax.tree.map(lambda x: x[:, k], trajectory), STATE_TOL)
    assert stepper.diverged.tolist() == [False, True, False]
    chex.assert_trees_all_close(stepper.state, jax.tree.map(lambda x: x[:, -1], trajectory), rtol=0, atol=STATE_TOL)


@BACKENDS
def test_stepper_in_float32_follows_the_float64_reference(rrpr, case, backend):
    states, taus = case
    robot32 = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), rrpr)
    states32 = jax.tree.map(lambda x: x.astype(jnp.float32) if jnp.issubdtype(x.dtype, jnp.floating) else x, states)
    stepper = jaxarm.Simulator(robot32, dt=DT).stepper(robot32, states32, backend=backend)
    for tau in taus:
        stepper.step(tau)  # float64 NumPy torques are cast to the stepper's dtype
    assert stepper.q.dtype == np.float32
    _assert_state(stepper, jax.tree.map(lambda x: x[:, -1], _reference(rrpr, states, taus)[1]), FLOAT32_TOL)


def test_new_values_reset_and_dt_reuse_the_compiled_step(rrpr, case):
    states, taus = case
    stepper = jaxarm.Simulator(rrpr, dt=DT).stepper(rrpr, states)
    stepper.step(taus[0])
    compiled = stepper._program._cache_size()
    heavier = rrpr.replace(mass=rrpr.mass * 1.5, viscous=rrpr.viscous * 2.0, q_upper=rrpr.q_upper * 0.9)
    stepper.set_robot(heavier, dt=DT / 2)
    stepper.reset(states)
    for tau in taus[:2]:
        stepper.step(tau)
    assert stepper._program._cache_size() == compiled
    _assert_state(stepper, jax.tree.map(lambda x: x[:, -1], _reference(heavier, states, taus[:2], DT / 2)[1]),
                  STATE_TOL)


def test_the_c_backend_takes_new_values_and_dt_without_a_new_build(rrpr, case):
    states, taus = case
    simulator = jaxarm.Simulator(rrpr, dt=DT)
    stepper = simulator.stepper(rrpr, states, backend="c")
    stepper.step(taus[0])
    program = stepper._program
    q_before = stepper.q
    heavier = rrpr.replace(mass=rrpr.mass * 1.5, viscous=rrpr.viscous * 2.0, q_upper=rrpr.q_upper * 0.9)
    stepper.set_robot(heavier, dt=DT / 2)
    stepper.reset(states)
    for tau in taus[:2]:
        stepper.step(tau)
    assert stepper._program is program
    assert simulator.stepper(heavier, states, backend="c")._program is program  # one build per layout
    _assert_state(stepper, jax.tree.map(lambda x: x[:, -1], _reference(heavier, states, taus[:2], DT / 2)[1]),
                  STATE_TOL)
    assert not np.array_equal(q_before, stepper.q) and not q_before.flags.writeable  # snapshots, as on XLA
    two = jax.tree.map(lambda x: x[:2], states)
    stepper.reset(two)  # the program steps one arm at a time: any batch size runs it
    stepper.step(taus[0, :2])
    assert stepper._program is program
    _assert_state(stepper, jax.tree.map(lambda x: x[:, 0], _reference(heavier, two, taus[:1, :2], DT / 2)[1]),
                  STATE_TOL)


@BACKENDS
def test_stepper_refuses_bad_input_by_name(rrpr, case, backend):
    states, taus = case
    simulator = jaxarm.Simulator(rrpr, dt=DT)
    stepper = simulator.stepper(rrpr, states, backend=backend)
    with pytest.raises(ValueError, match=r"tau has shape \(3, 3\); expected \(3, 4\)"):
        stepper.step(taus[0, :, :3])
    with pytest.raises(ValueError, match=r"tau has shape list; expected \(3, 4\)"):
        stepper.step(taus[0].tolist())
    with pytest.raises(ValueError, match=r"state.q has shape \(4,\); expected \(B, 4\)"):
        simulator.stepper(rrpr, sim.init_state(rrpr, states.q[0]))
    with pytest.raises(TypeError, match=r"state.q has dtype float32; the robot's is float64"):
        simulator.stepper(rrpr, jax.tree.map(lambda x: x.astype(jnp.float32), states))
    with pytest.raises(StructureMismatchError, match="dh_alpha"):
        stepper.set_robot(rrpr.replace(dh_alpha=rrpr.dh_alpha + 0.1))
    with pytest.raises(TypeError, match="must be concrete"):
        jax.jit(lambda r: simulator.stepper(r, states).q)(rrpr)
    with pytest.warns(jaxarm.StiffLimitWarning, match="Simulator.stepper: the joint-limit spring-damper"):
        stepper.set_robot(rrpr, dt=4 * DT)
    with pytest.raises(ValueError, match="dt is None"):
        jaxarm.Simulator(rrpr).stepper(rrpr, states)
    with pytest.raises(ValueError, match=r"backend='cuda'; expected one of \['xla', 'c'\]"):
        simulator.stepper(rrpr, states, backend="cuda")
