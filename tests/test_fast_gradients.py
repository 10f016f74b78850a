"""The fast route's derivatives against the reference route's and finite differences (float64).

The fast acceleration's JVP rule (``jaxarm.sim._accel_rows_jvp``: ``d qdd = D^-1 (d rhs - d tau_id)``
over the maximal-coordinates inverse dynamics) is checked against ``jax.jvp`` of the reference
acceleration (Christoffel route, ``cho_solve``: an independent formula) along random physical
directions in the state, the efforts and every parameter the dynamics read, with a joint in
joint-limit contact and without; and gradients through a ``Simulator`` rollout against the
reference simulator's and central differences. Every bundled arm; the JVP rules on rrpr by default,
the rest ``-m extended`` (``tests/test_simulator.py`` checks a rollout gradient against central
differences by default).
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import sim
from tiers import tiered

# rrpr in the default suite; planar2 and rrpr_seed (small, quick to compile) in the extended tier;
# the 5-7 DOF arms, whose gradient programs take minutes to compile on 2 cores, with -m slow.
_SLOW = {name: pytest.mark.slow for name in ("puma560", "stanford", "panda", "ur5e", "so101")}
ARMS = tiered(jaxarm.list_robots(), ("rrpr",), marks=_SLOW)
REL = 1e-8  # the two routes agree to round-off; a wrong term is an O(1) relative error


def _arm(name):
    robot = jaxarm.load_robot(name)
    if robot.singular_joints:  # rrpr_seed's last joint moves no inertia: give it a rotor
        robot = dataclasses.replace(robot, armature=robot.armature + 0.05, singular_joints=())
    return robot


def _direction(robot, rng):
    """A random tangent of the robot's physical parameters (symmetric inertias; no limits, base, tool)."""
    def leaf(x):
        x = jnp.asarray(x)
        return jnp.asarray(rng.normal(size=x.shape)) if jnp.issubdtype(x.dtype, jnp.floating) else x

    t = jax.tree.map(leaf, robot)
    sym = lambda a: a + jnp.swapaxes(a, -1, -2)
    zero = jnp.zeros_like
    telescoping = jnp.asarray([bool(x) for x in robot.telescoping] or [False] * robot.dof, float)
    # the q-dependent COM/inertia coefficients exist only on a telescoping link
    return dataclasses.replace(t, inertia=sym(t.inertia), com_per_q=telescoping[:, None] * t.com_per_q,
                               inertia_per_q2=telescoping[:, None, None] * sym(t.inertia_per_q2),
                               q_lower=zero(t.q_lower), q_upper=zero(t.q_upper), effort_limit=zero(t.effort_limit),
                               velocity_limit=zero(t.velocity_limit), base=zero(t.base), tool=zero(t.tool))


def _tangents(fn, robot, q, qd, tau, directions):
    return jax.jit(lambda r, q_, v, u, d: jax.jvp(fn, (r, q_, v, u), d))(robot, q, qd, tau, directions)


@pytest.mark.parametrize("name", ARMS)
def test_fast_acceleration_jvp_equals_reference(name):
    robot = _arm(name)
    n, rng = robot.dof, np.random.default_rng(7)
    q = jnp.asarray(jaxarm.sample_configurations(robot, 1, seed=3)[0])
    limited = [j for j in range(n) if np.isfinite(robot.q_upper[j])]
    cases = [("free", q)]
    if limited:  # past the limit, the spring acting
        cases.append(("in contact", q.at[limited[0]].set(robot.q_upper[limited[0]] + 0.02)))
    qd, tau = jnp.asarray(rng.normal(size=n)), jnp.asarray(rng.normal(size=n))
    directions = (_direction(robot, rng), *(jnp.asarray(rng.normal(size=n)) for _ in range(3)))
    fast = lambda r, q_, v, u: sim.acceleration(r, q_, v, u, dynamics="fast")
    reference = lambda r, q_, v, u: sim.acceleration(r, q_, v, u, dynamics="reference")
    for label, q_ in cases:
        (a_fast, t_fast), (a_ref, t_ref) = (_tangents(f, robot, q_, qd, tau, directions) for f in (fast, reference))
        np.testing.assert_allclose(a_fast, a_ref, rtol=1e-9, atol=1e-9 * float(jnp.max(jnp.abs(a_ref))),
                                   err_msg=f"{name} {label}: acceleration")
        scale = float(jnp.max(jnp.abs(t_ref)))
        assert scale > 1e-3, f"{name} {label}: the direction moves the acceleration"
        np.testing.assert_allclose(t_fast, t_ref, rtol=REL, atol=REL * scale, err_msg=f"{name} {label}: tangent")


def _rollout_case(robot, steps=30, batch=2):
    robot = robot.replace(coulomb=jnp.zeros(robot.dof))  # smooth: the finite differences stay accurate
    q0 = jnp.asarray(jaxarm.sample_configurations(robot, batch, seed=11))
    qd0 = 0.3 * jnp.asarray(np.random.default_rng(2).normal(size=q0.shape))
    taus = jnp.broadcast_to(jax.vmap(lambda q: jaxarm.gravity_vector(robot, q))(q0), (steps, batch, robot.dof))
    return robot, sim.init_state(robot, q0, qd0), taus * 1.02


@pytest.mark.parametrize("name", tiered(jaxarm.list_robots(), (), marks=_SLOW))  # none by default: the reference gradient compiles slowly
def test_rollout_gradients_equal_reference_and_finite_differences(name):
    """d loss / d (q0, masses, efforts) through ``Simulator.rollout``: the fast route (structure folded,
    each step checkpointed) against the reference simulator (1e-6 relative) and central differences."""
    robot, states, taus = _rollout_case(_arm(name))
    dt = 2e-3

    def loss_of(simulator):
        def loss(q0, mass, u):
            s = dataclasses.replace(states, q=q0)
            final, _ = simulator.rollout(robot.replace(mass=mass), s, u, dt, keep_trajectory=False)
            return jnp.sum(jnp.sin(final.q)) + 0.1 * jnp.sum(final.qd ** 2)
        return loss

    args = (states.q, robot.mass, taus)
    fast = loss_of(jaxarm.Simulator(robot, dt=dt))
    reference = loss_of(jaxarm.Simulator(robot, dt=dt, dynamics="reference"))
    g_fast = jax.jit(jax.grad(fast, argnums=(0, 1, 2)))(*args)
    g_ref = jax.jit(jax.grad(reference, argnums=(0, 1, 2)))(*args)
    for what, a, b in zip(("q0", "mass", "efforts"), g_fast, g_ref):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6 * float(jnp.max(jnp.abs(b))), err_msg=f"{name} d/d {what}")
    rng = np.random.default_rng(4)
    direction = tuple(jnp.asarray(rng.normal(size=np.shape(x))) for x in args)
    value = jax.jit(fast)
    eps = 1e-6
    plus = value(*(x + eps * d for x, d in zip(args, direction)))
    minus = value(*(x - eps * d for x, d in zip(args, direction)))
    fd = (float(plus) - float(minus)) / (2 * eps)
    ad = sum(float(jnp.vdot(g, d)) for g, d in zip(g_fast, direction))
    assert abs(ad - fd) <= 1e-5 * max(1.0, abs(fd)), f"{name}: AD {ad} vs central differences {fd}"


@pytest.mark.parametrize("name", ARMS)
def test_joint_inertia_and_gravity_jvp_equals_reference(name):
    """The PD action mode's (diag D, g) of the row path: its JVP rule against the reference's."""
    robot = _arm(name)
    rng = np.random.default_rng(8)
    q = jnp.asarray(jaxarm.sample_configurations(robot, 1, seed=4)[0])
    directions = (_direction(robot, rng), jnp.asarray(rng.normal(size=robot.dof)))
    structure = jaxarm.RobotStructure.generic(robot)  # nothing folded: every parameter's derivative is live
    fast = lambda r, q_: sim.joint_inertia_and_gravity(structure, r, q_)
    reference = lambda r, q_: (jnp.diagonal(jaxarm.mass_matrix(r, q_)), jaxarm.gravity_vector(r, q_))
    run = lambda f: jax.jit(lambda r, q_, d: jax.jvp(f, (r, q_), d))(robot, q, directions)
    (_, t_fast), (_, t_ref) = run(fast), run(reference)
    for label, a, b in zip(("diag D", "g"), t_fast, t_ref):
        np.testing.assert_allclose(a, b, rtol=REL, atol=REL * float(jnp.max(jnp.abs(b))), err_msg=f"{name}: {label}")
