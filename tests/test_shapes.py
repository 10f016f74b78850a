"""Every public physics function checks its argument shapes at trace time and names the argument."""

import jax.numpy as jnp
import pytest

import jaxarm
from jaxarm import sim

ROBOT = jaxarm.load_robot("rrpr")
GOOD = jnp.zeros(ROBOT.dof)
BAD = jnp.zeros(ROBOT.dof - 1)  # the case of the issue: a 3-vector for the 4-DOF arm

# (function, keyword arguments with exactly one of wrong shape, the argument the message must name)
CASES = [
    (jaxarm.kinetic_energy, dict(q=GOOD, qd=BAD), "qd"),
    (jaxarm.potential_energy, dict(q=BAD), "q"),
    (jaxarm.lagrangian, dict(q=BAD, qd=GOOD), "q"),
    (jaxarm.mass_matrix, dict(q=BAD), "q"),
    (jaxarm.christoffel_symbols, dict(q=BAD), "q"),
    (jaxarm.coriolis_matrix, dict(q=GOOD, qd=BAD), "qd"),
    (jaxarm.coriolis_force, dict(q=BAD, qd=GOOD), "q"),
    (jaxarm.gravity_vector, dict(q=jnp.zeros((2, ROBOT.dof))), "q"),
    (jaxarm.friction_torque, dict(qd=BAD), "qd"),
    (jaxarm.bias_force, dict(q=GOOD, qd=BAD), "qd"),
    (jaxarm.inverse_dynamics, dict(q=GOOD, qd=GOOD, qdd=BAD), "qdd"),
    (jaxarm.forward_dynamics, dict(q=GOOD, qd=GOOD, tau=BAD), "tau"),
    (jaxarm.forward_kinematics, dict(q=BAD), "q"),
    (jaxarm.end_effector_pose, dict(q=BAD), "q"),
    (jaxarm.end_effector_position, dict(q=BAD), "q"),
    (jaxarm.com_positions, dict(q=BAD), "q"),
    (jaxarm.geometric_jacobian, dict(q=BAD), "q"),
    (jaxarm.link_transform, dict(i=0, qi=GOOD), "qi"),
    (jaxarm.link_transform, dict(i=ROBOT.dof, qi=0.0), "i="),
    (jaxarm.acceleration, dict(q=GOOD, qd=GOOD, tau=BAD), "tau"),
    (jaxarm.step, dict(state=sim.init_state(ROBOT, GOOD), tau=BAD, dt=1e-3), "tau"),
    (jaxarm.step, dict(state=sim.init_state(ROBOT, jnp.zeros((2, ROBOT.dof))), tau=GOOD, dt=1e-3), "state.q"),
    (jaxarm.rollout, dict(state=sim.init_state(ROBOT, GOOD), taus=jnp.zeros((5, 3)), dt=1e-3), "taus"),
    (jaxarm.rollout, dict(state=sim.init_state(ROBOT, GOOD), taus=GOOD, dt=1e-3), "taus"),
]


@pytest.mark.parametrize("function, kwargs, argument", CASES,
                         ids=[f"{f.__name__}-{a}" for f, _, a in CASES])
def test_wrong_shape_names_argument_and_shapes(function, kwargs, argument):
    bad = next((v for k, v in kwargs.items() if argument.startswith(k)), None)
    with pytest.raises(ValueError) as error:
        function(ROBOT, **kwargs)
    message = str(error.value)
    assert function.__name__ in message and argument in message, message
    if bad is not None and hasattr(bad, "shape"):
        assert str(tuple(bad.shape)) in message, message


def test_right_shapes_pass():
    """The checks accept what the functions are documented to take (and under jit: shapes are static)."""
    import jax

    assert jaxarm.mass_matrix(ROBOT, GOOD).shape == (ROBOT.dof, ROBOT.dof)
    assert jax.jit(jaxarm.bias_force)(ROBOT, GOOD, GOOD).shape == (ROBOT.dof,)
    assert jax.vmap(jaxarm.gravity_vector, in_axes=(None, 0))(ROBOT, jnp.zeros((3, ROBOT.dof))).shape == (3, 4)
