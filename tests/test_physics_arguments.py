"""Physics arguments checked on the host at every public entry: ``dt`` and the dtype of the inputs.

A zero, negative, infinite or NaN step runs without error and integrates nothing, backwards or NaN;
each entry refuses it by name with its value. Integer and list inputs become the robot's float
dtype; float16 is refused by name.
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import sim

BAD_DT = [0.0, -1e-3, math.nan, math.inf]


@pytest.fixture(scope="module")
def arm():
    robot = jaxarm.load_robot("planar2")
    state = sim.init_state(robot, jnp.zeros(robot.dof))
    return robot, state


def _batch(robot):
    return sim.init_state(robot, jnp.zeros((2, robot.dof)))


@pytest.mark.parametrize("dt", BAD_DT)
def test_bad_dt_refused_by_every_entry(arm, dt):
    robot, state = arm
    n = robot.dof
    states, taus = _batch(robot), jnp.zeros((3, 2, n))
    match = rf"dt={dt!r}".replace("(", r"\(").replace(")", r"\)")
    calls = {
        "step": lambda: jaxarm.step(robot, state, jnp.zeros(n), dt),
        "rollout": lambda: jaxarm.rollout(robot, state, jnp.zeros((3, n)), dt),
        "batched_rollout": lambda: jaxarm.batched_rollout(robot, states, taus, dt),
        "Simulator": lambda: jaxarm.Simulator(robot, dt=dt),
        "Simulator.rollout": lambda: jaxarm.Simulator(robot).rollout(robot, states, taus, dt),
        "Simulator.step": lambda: jaxarm.Simulator(robot).step(robot, states, taus[0], dt),
        "Simulator.stepper": lambda: jaxarm.Simulator(robot).stepper(robot, states, dt),
    }
    for caller, call in calls.items():
        with pytest.raises(ValueError, match=match):
            call()


def test_dt_of_wrong_type_refused(arm):
    robot, state = arm
    with pytest.raises(ValueError, match="dt='0.01'"):
        jaxarm.step(robot, state, jnp.zeros(robot.dof), "0.01")


def test_integer_and_list_inputs_become_the_float_dtype(arm):
    robot, state = arm
    n = robot.dof
    as_float = jaxarm.step(robot, state, jnp.asarray([1.0, -1.0]), 1e-3)
    listed = sim.SimState(q=[0] * n, qd=np.zeros(n, dtype=int), t=state.t, diverged=state.diverged)
    as_ints = jaxarm.step(robot, listed, [1, -1], 1e-3)
    assert as_ints.q.dtype == robot.mass.dtype and as_ints.qd.dtype == robot.mass.dtype
    np.testing.assert_array_equal(as_ints.q, as_float.q)
    np.testing.assert_array_equal(as_ints.qd, as_float.qd)


def test_float16_refused_by_name(arm):
    robot, state = arm
    with pytest.raises(ValueError, match="tau has dtype float16"):
        jaxarm.step(robot, state, jnp.zeros(robot.dof, jnp.float16), 1e-3)
    with pytest.raises(ValueError, match="taus has dtype float16"):
        jaxarm.Simulator(robot).rollout(robot, _batch(robot), jnp.zeros((3, 2, robot.dof), jnp.float16), 1e-3)
