"""Derivatives of the dynamics: AD against finite differences, and jit / vmap / grad composition (float64).

``jax.test_util.check_grads`` compares forward- and reverse-mode AD with central
differences along a random direction (jaxsim's ``tests/test_api_model.py`` does the
same with ``eps = finfo.resolution ** (1/3)``). Central differences err by
~eps^2 |f'''| + resolution / eps ~ 1e-10 relative here, so 1e-6 is a tolerance with
margin that a wrong derivative (an O(1) relative error) cannot meet.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import jaxarm
from tiers import tiered

EPS = float(np.finfo(np.float64).resolution) ** (1 / 3)  # 1e-5
TOL = dict(atol=1e-6, rtol=1e-6)


@pytest.fixture(scope="module")
def robot():
    # 4 DOF with a prismatic joint, armature and friction: every term of the dynamics is live.
    return jaxarm.load_robot("rrpr")


@pytest.fixture(scope="module")
def state(robot):
    rng = np.random.default_rng(5)
    q = jnp.asarray(jaxarm.sample_configurations(robot, 1, seed=5)[0])
    qd = jnp.asarray(rng.uniform(-1.0, 1.0, robot.dof))
    tau = jnp.asarray(rng.uniform(-1.0, 1.0, robot.dof))
    return q, qd, tau


def _wrt_state_and_parameters(robot, state, fn):
    """fn(robot, q, qd, tau) as a jitted function of (q, qd, tau, mass, inertia, com).

    One random direction of ``check_grads`` moves all six at once, so a wrong derivative
    with respect to any of them fails the check (and each check compiles only once).
    The inertia enters in g m^2 (1e-3 kg m^2): the wrist's moments are ~5e-4 kg m^2, and a
    finite-difference step of 1e-5 kg m^2 would be a 0.4 % change of a quantity that D^-1
    depends on nonlinearly; in g m^2 the same eps is a relative step like the others'.
    """

    def f(q, qd, tau, mass, inertia_g_m2, com):
        return fn(robot.replace(mass=mass, inertia=1e-3 * inertia_g_m2, com=com), q, qd, tau)

    return jax.jit(f), (*state, robot.mass, 1e3 * robot.inertia, robot.com)


_FUNCTIONS = {
    "mass_matrix": lambda r, q, qd, tau: jaxarm.mass_matrix(r, q),
    "coriolis_force": lambda r, q, qd, tau: jaxarm.coriolis_force(r, q, qd),
    "gravity_vector": lambda r, q, qd, tau: jaxarm.gravity_vector(r, q),
    "forward_dynamics": jaxarm.forward_dynamics,
}


# forward_dynamics chains D, C qd and g; each part alone is checked with -m extended.
@pytest.mark.parametrize("fname", tiered(_FUNCTIONS, ("forward_dynamics",)))
def test_check_grads_wrt_state_and_mass_inertia_com(robot, state, fname):
    f, args = _wrt_state_and_parameters(robot, state, _FUNCTIONS[fname])
    # First order: what sysid and trajectory optimisation use; second order is checked below
    # where it is cheap to compile.
    check_grads(f, args, order=1, modes=["fwd", "rev"], eps=EPS, **TOL)


def test_check_grads_second_order_gravity(robot, state):
    """d^2 g / dq^2 (the Hessian of d V / d q): nested fwd-over-fwd and rev-over-rev AD."""
    check_grads(jax.jit(lambda q: jaxarm.gravity_vector(robot, q)), state[:1], order=2,
                modes=["fwd", "rev"], eps=EPS, **TOL)


def test_check_grads_telescoping_seed_model(state):
    """The seed's q3-dependent link 3 (COM and inertia move with q3) is differentiable too.

    ``C(q, qd) qd = D_dot qd - dT/dq`` differentiates T in q and qd, where the telescoping
    COM and inertia enter.
    """
    with pytest.warns(UserWarning):  # triangle inequality and singular D, both expected here
        seed = jaxarm.load_robot("rrpr_seed")
    check_grads(jax.jit(lambda q, qd: jaxarm.coriolis_force(seed, q, qd)), state[:2], order=1,
                modes=["fwd", "rev"], eps=EPS, **TOL)


# --- jit / vmap / grad composition ------------------------------------------------------


def _all(robot, q, qd, tau):
    return (jaxarm.mass_matrix(robot, q), jaxarm.coriolis_force(robot, q, qd),
            jaxarm.gravity_vector(robot, q), jaxarm.forward_dynamics(robot, q, qd, tau))


_all_jit = jax.jit(_all)


def _assert_trees_close(actual, expected, what):
    for k, (a, e) in enumerate(zip(actual, expected)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(e), rtol=1e-12, atol=1e-12 * float(np.abs(e).max()),
                                   err_msg=f"{what}: output {k}")


def test_vmap_over_configurations_and_parameters_matches_a_loop(robot):
    """One vmap over a batch of states *and* of models (sysid and domain randomisation vmap
    over the Robot's arrays), against a loop of unbatched jitted calls."""
    rng = np.random.default_rng(9)
    q = jnp.asarray(jaxarm.sample_configurations(robot, 3, seed=9))
    qd = jnp.asarray(rng.uniform(-1, 1, q.shape))
    tau = jnp.asarray(rng.uniform(-1, 1, q.shape))
    masses = robot.mass[None, :] * jnp.asarray([0.5, 1.0, 2.0])[:, None]
    inertias = robot.inertia[None] * jnp.asarray([1.5, 1.0, 0.7])[:, None, None, None]

    def batched(m, inertia, q, qd, tau):
        return _all(robot.replace(mass=m, inertia=inertia), q, qd, tau)

    out = jax.jit(jax.vmap(batched))(masses, inertias, q, qd, tau)
    assert out[0].shape == (3, robot.dof, robot.dof) and out[3].shape == (3, robot.dof)
    for b in range(3):
        expected = _all_jit(robot.replace(mass=masses[b], inertia=inertias[b]), q[b], qd[b], tau[b])
        _assert_trees_close([x[b] for x in out], expected, f"batch element {b}")
    # The parameters matter: the same state with the base model gives other accelerations.
    assert not np.allclose(np.asarray(out[3][0]), np.asarray(_all_jit(robot, q[0], qd[0], tau[0])[3]))


def test_grad_through_the_whole_robot_pytree():
    """jax.grad of a loss of forward dynamics w.r.t. every array field of the Robot, under jit.

    On planar2 with friction added (a small model: this is about the Robot being a pytree
    that gradients flow through, the per-function checks above cover the rrpr physics).
    """
    robot = jaxarm.load_robot("planar2")
    robot = robot.replace(viscous=robot.viscous + 0.2, coulomb=robot.coulomb + 0.1, armature=robot.armature + 0.01)
    q, qd, tau = jnp.asarray([0.3, -0.7]), jnp.asarray([0.5, 0.2]), jnp.asarray([1.0, -0.5])

    def loss(r):
        return jnp.sum(jaxarm.forward_dynamics(r, q, qd, tau) ** 2)

    grads = jax.jit(jax.grad(loss))(robot)
    assert isinstance(grads, jaxarm.Robot) and grads.joint_types == robot.joint_types
    for field in ("dh_a", "dh_alpha", "dh_d", "mass", "com", "inertia", "armature", "viscous",
                  "coulomb", "gravity"):
        g = np.asarray(getattr(grads, field))
        assert g.shape == np.shape(getattr(robot, field)) and np.all(np.isfinite(g)), field
    # Directional derivative along the masses vs a central difference (independent of AD).
    direction = jnp.asarray(np.random.default_rng(2).normal(size=robot.dof))
    h = 1e-6
    loss_jit = jax.jit(loss)
    fd = (loss_jit(robot.replace(mass=robot.mass + h * direction))
          - loss_jit(robot.replace(mass=robot.mass - h * direction))) / (2 * h)
    np.testing.assert_allclose(float(jnp.dot(grads.mass, direction)), float(fd), rtol=1e-6)
