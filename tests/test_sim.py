"""Simulator tests: integrator order, energy, limits, saturation, divergence flags, batching,
gradients through time, recompiles, and the model-based controllers.

Independent truths: a fine-step RK4 reference for convergence order, closed-form error
dynamics for computed-torque control, the conserved energy of a frictionless arm, central
finite differences for gradients, and python loops for vmap.
"""

import dataclasses
import warnings

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import controllers, sim
from jaxarm.dynamics import kinetic_energy, potential_energy
from jaxarm.structure import RobotStructure

# Penetration allowed beyond a joint limit by the spring-damper contact model [m]:
# the static estimate F / (m_j w^2), m_j = 1 / (D^-1)_jj, is < 0.5 mm for the loads used here.
LIMIT_PENETRATION_TOL = 2e-3
GRAD_RTOL = 1e-5


def frictionless(robot, limits=False):
    n = robot.dof
    robot = robot.replace(coulomb=jnp.zeros(n), viscous=jnp.zeros(n), effort_limit=jnp.full(n, jnp.inf))
    return robot if limits else robot.without_limits()


def pendulum():
    """One revolute link swinging in a vertical plane: D is constant, so H is separable."""
    return jaxarm.robot_from_dict({
        "name": "pendulum", "gravity": [0.0, -9.81, 0.0],
        "links": [{"joint": "R", "dh": {"a": 1.0}, "mass": 1.0, "com": [-0.5, 0.0, 0.0],
                   "inertia": [0.0, 0.08333333333333333, 0.08333333333333333, 0.0, 0.0, 0.0]}],
    })


def energy(robot, q, qd):
    return kinetic_energy(robot, q, qd) + potential_energy(robot, q)


# A jitted loop with a traced step count and dt: one compile per integrator for every dt.
@jax.jit
def _free_flight_sie(robot, state, dt, steps):
    zero = jnp.zeros_like(state.q)
    return jax.lax.fori_loop(0, steps, lambda i, s: sim.step(robot, s, zero, dt), state)


@jax.jit
def _free_flight_rk4(robot, state, dt, steps):
    zero = jnp.zeros_like(state.q)
    return jax.lax.fori_loop(0, steps, lambda i, s: sim.step(robot, s, zero, dt, integrator="rk4"), state)


# ---------------------------------------------------------------- integrators

def test_integrator_order(rrpr):
    robot = frictionless(rrpr)
    state = sim.init_state(robot, jnp.array([0.3, 0.8, 0.45, 0.2]), jnp.array([1.0, -0.5, 0.2, 2.0]))
    horizon = 0.2
    ref = _free_flight_rk4(robot, state, horizon / 1600, 1600)

    def error(fn, steps):
        final = fn(robot, state, horizon / steps, steps)
        return float(jnp.max(jnp.abs(final.q - ref.q)) + jnp.max(jnp.abs(final.qd - ref.qd)))

    sie = [error(_free_flight_sie, k) for k in (50, 100, 200)]
    rk4 = [error(_free_flight_rk4, k) for k in (10, 20, 40)]
    sie_ratios = [sie[0] / sie[1], sie[1] / sie[2]]
    rk4_ratios = [rk4[0] / rk4[1], rk4[1] / rk4[2]]
    assert all(1.7 < r < 2.3 for r in sie_ratios), f"semi-implicit Euler errors {sie}, ratios {sie_ratios}"
    assert all(12.0 < r < 20.0 for r in rk4_ratios), f"RK4 errors {rk4}, ratios {rk4_ratios}"


def test_symplectic_euler_energy_bounded_on_separable_system():
    """Semi-implicit Euler is symplectic when D is constant: energy oscillates, no drift.

    RK4 at the same large step (w dt ~ 0.4) is more accurate per step but dissipates
    monotonically. (With configuration-dependent D the velocity-form update is not symplectic;
    see docs/simulator.md and the next test.)
    """
    robot = pendulum()
    state = sim.init_state(robot, jnp.array([0.5]), jnp.array([2.0]))
    dt, steps = 0.1, 5000  # 500 s, ~300 periods
    taus = jnp.zeros((steps, 1))
    energies = {}
    for integrator in ("semi_implicit_euler", "rk4"):
        _, traj = jax.jit(lambda s: sim.rollout(robot, s, taus, dt, integrator=integrator))(state)
        energies[integrator] = np.asarray(jax.vmap(lambda q, v: energy(robot, q, v))(traj.q, traj.qd))
    e0 = float(energy(robot, state.q, state.qd))
    sie = energies["semi_implicit_euler"] - e0
    first, last = np.abs(sie[: steps // 10]).max(), np.abs(sie[-steps // 10:]).max()
    assert first > 1e-3, "the energy error should be visible at this step (else the test says nothing)"
    assert last < 1.2 * first, f"symplectic Euler energy error grew from {first} to {last}"
    assert abs(sie[-steps // 10:].mean() - sie[: steps // 10].mean()) < 0.1 * first
    rk4 = energies["rk4"] - e0
    assert rk4[-1] < 1.5 * rk4[steps // 2] < 0, f"RK4 should lose energy steadily; {rk4[steps // 2]}, {rk4[-1]}"
    assert np.all(np.diff(rk4[::50]) < 0)


def test_energy_error_first_order_on_arm(rrpr):
    """On the 4-DOF arm (D(q) varies) the velocity-form update drifts; the drift is O(dt)."""
    robot = frictionless(rrpr)
    state = sim.init_state(robot, jnp.array([0.3, 0.8, 0.45, 0.2]), jnp.array([1.0, -0.5, 0.2, 2.0]))
    e0 = energy(robot, state.q, state.qd)
    drift = [float(jnp.abs(energy(robot, f.q, f.qd) - e0))
             for f in (_free_flight_sie(robot, state, 0.3 / k, k) for k in (300, 600))]
    assert 1.6 < drift[0] / drift[1] < 2.4, drift
    rk4 = _free_flight_rk4(robot, state, 0.3 / 300, 300)
    assert float(jnp.abs(energy(robot, rk4.q, rk4.qd) - e0)) < 1e-6


# ---------------------------------------------------------------- limits, saturation, divergence

@pytest.mark.parametrize("case", ["spin_outward", "gravity_down"])
def test_prismatic_stroke_holds(rrpr, case):
    """The rod stays in its stroke [0.25, 0.65] m under centrifugal load and under gravity."""
    if case == "spin_outward":
        # rod horizontal (q2 = pi/2 puts z2 in the x0-y0 plane), joint 1 spinning at 8 rad/s
        q0, qd0 = [0.0, np.pi / 2, 0.6, 0.0], [8.0, 0.0, 0.3, 0.0]
        limit_side = "upper"
    else:
        # rod nearly vertical with +q3 pointing up (q2 = 0.1), sliding down at 0.5 m/s
        q0, qd0 = [0.0, 0.1, 0.3, 0.0], [0.0, 0.0, -0.5, 0.0]
        limit_side = "lower"
    state = sim.init_state(rrpr, jnp.array(q0), jnp.array(qd0))
    _, traj = jax.jit(lambda s: sim.rollout(rrpr, s, jnp.zeros((1000, 4)), 1e-3))(state)
    q3 = np.asarray(traj.q[:, 2])
    lower, upper = float(rrpr.q_lower[2]), float(rrpr.q_upper[2])
    if limit_side == "upper":
        assert q3.max() > upper, "the rod should reach its upper stop in this scenario"
        assert q3.max() < upper + LIMIT_PENETRATION_TOL, f"penetration {q3.max() - upper} m"
    else:
        assert q3.min() < lower, "the rod should reach its lower stop in this scenario"
        assert q3.min() > lower - LIMIT_PENETRATION_TOL, f"penetration {lower - q3.min()} m"
    assert not bool(traj.diverged.any())


def test_effort_saturation(rrpr):
    state = sim.init_state(rrpr, jnp.array([0.1, 0.5, 0.4, 0.0]))
    one_step = jax.jit(lambda u: sim.step(rrpr, state, u, 1e-3))
    big = one_step(jnp.array([1e6, -1e6, 1e6, -1e6]))
    at_limit = one_step(rrpr.effort_limit * jnp.array([1.0, -1.0, 1.0, -1.0]))
    inside = one_step(0.5 * rrpr.effort_limit)
    np.testing.assert_array_equal(big.qd, at_limit.qd)
    assert not np.allclose(inside.qd, at_limit.qd)


def test_nonfinite_flagged_per_arm(rrpr):
    """A NaN command in arm 1 at step 2 flags arm 1 only; it keeps its last finite state."""
    q0 = jnp.asarray(jaxarm.sample_configurations(rrpr, 3, seed=1))
    batch = sim.init_state(rrpr, q0)
    taus = jnp.zeros((5, 3, 4)).at[2, 1, 0].set(jnp.nan)
    run = jax.vmap(lambda s, u: sim.rollout(rrpr, s, u, 1e-3), in_axes=(0, 1))
    final, traj = run(batch, taus)
    np.testing.assert_array_equal(final.diverged, [False, True, False])
    np.testing.assert_array_equal(traj.diverged[1], [False, False, True, True, True])
    np.testing.assert_array_equal(final.q[1], traj.q[1, 1])  # frozen at the state after step 1
    alone_fn = jax.jit(lambda s, u: sim.rollout(rrpr, s, u, 1e-3)[0])
    for arm in (0, 2):
        alone = alone_fn(sim.init_state(rrpr, q0[arm]), taus[:, arm])
        np.testing.assert_allclose(final.q[arm], alone.q, rtol=0, atol=1e-14)
    assert bool(jnp.all(jnp.isfinite(final.q)))


# ---------------------------------------------------------------- batching

def test_vmap_over_states_and_robots_equals_loop(rrpr):
    q0 = jnp.asarray(jaxarm.sample_configurations(rrpr, 4, seed=2))
    qd0 = jnp.asarray(np.random.default_rng(2).normal(size=(4, 4)))
    taus = jnp.asarray(np.random.default_rng(3).normal(size=(4, 4)))
    states = sim.init_state(rrpr, q0, qd0)
    scales = jnp.array([0.5, 1.0, 1.5, 2.0])
    robots = jax.vmap(lambda s: rrpr.replace(mass=rrpr.mass * s))(scales)

    over_states = jax.jit(jax.vmap(lambda s, u: sim.step(rrpr, s, u, 1e-3, integrator="rk4")))(states, taus)
    over_robots = jax.jit(jax.vmap(lambda r, s, u: sim.step(r, s, u, 1e-3, integrator="rk4")))(robots, states, taus)
    one_arm = jax.jit(lambda r, s, u: sim.step(r, s, u, 1e-3, integrator="rk4"))
    for i in range(4):
        s_i = sim.init_state(rrpr, q0[i], qd0[i])
        a = one_arm(rrpr, s_i, taus[i])
        b = one_arm(rrpr.replace(mass=rrpr.mass * scales[i]), s_i, taus[i])
        np.testing.assert_allclose(over_states.qd[i], a.qd, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(over_robots.qd[i], b.qd, rtol=1e-12, atol=1e-12)
    assert not np.allclose(over_robots.qd[0], over_robots.qd[3])


def _batched_case(rrpr):
    batch, steps = 5, 12
    q0 = jnp.asarray(jaxarm.sample_configurations(rrpr, batch, seed=8))
    qd0 = jnp.asarray(np.random.default_rng(8).normal(size=(batch, 4)))
    taus = jnp.asarray(5 * np.random.default_rng(9).normal(size=(steps, batch, 4))).at[3, 1, 0].set(jnp.nan)
    return sim.init_state(rrpr, q0, qd0), taus


def test_batched_rollout_equals_vmapped_rollout(rrpr):
    """The batched simulator (batch-last, its own FAST_MATH jit) is vmap(rollout) of the reference
    dynamics: a layout and compiler change only."""
    states, taus = _batched_case(rrpr)
    expected_final, expected = jax.jit(jax.vmap(
        lambda s, u: sim.rollout(rrpr, s, u, 2e-3, dynamics="reference"), in_axes=(0, 1)))(states, taus)
    final, trajectory = sim.batched_rollout(rrpr, states, taus, 2e-3)
    np.testing.assert_array_equal(final.diverged, [False, True, False, False, False])  # the NaN torque
    chex.assert_trees_all_close(final, expected_final, rtol=1e-10, atol=1e-10)
    chex.assert_trees_all_close(trajectory, expected, rtol=1e-10, atol=1e-10)
    with pytest.raises(ValueError, match=r"taus has shape \(12, 4, 4\); expected \(T, 5, 4\)"):
        sim.batched_rollout(rrpr, states, taus[:, :4], 2e-3)
    with pytest.raises(ValueError, match="integrator='euler'"):
        sim.batched_rollout(rrpr, states, taus, 2e-3, integrator="euler")


@pytest.mark.extended
def test_batched_rollout_with_per_arm_robots_and_rk4_equals_vmapped_rollout(rrpr):
    """The same with one robot per arm (robot_axis=0), and RK4 with sub-steps (the row path's stage
    and sub-step scans) with one shared robot; keep_trajectory=False (a program of its own) gives the
    same final state (the default suite checks it through jaxarm.Simulator, tests/test_simulator.py)."""
    states, taus = _batched_case(rrpr)
    expected_final, _ = jax.jit(jax.vmap(
        lambda s, u: sim.rollout(rrpr, s, u, 2e-3, dynamics="reference"), in_axes=(0, 1)))(states, taus)
    final_only, nothing = sim.batched_rollout(rrpr, states, taus, 2e-3, keep_trajectory=False)
    assert nothing is None
    chex.assert_trees_all_close(final_only, expected_final, rtol=1e-10, atol=1e-10)
    robots = jax.vmap(lambda s: rrpr.replace(mass=rrpr.mass * s))(jnp.linspace(0.5, 2.0, states.q.shape[0]))
    expected_final, expected = jax.jit(jax.vmap(
        lambda r, s, u: sim.rollout(r, s, u, 2e-3, dynamics="reference"), in_axes=(0, 0, 1)))(robots, states, taus)
    final, trajectory = sim.batched_rollout(robots, states, taus, 2e-3, robot_axis=0)
    np.testing.assert_array_equal(final.diverged, [False, True, False, False, False])
    chex.assert_trees_all_close(final, expected_final, rtol=1e-10, atol=1e-10)
    chex.assert_trees_all_close(trajectory, expected, rtol=1e-10, atol=1e-10)
    options = dict(integrator="rk4", substeps=2)
    expected_final, expected = jax.jit(jax.vmap(
        lambda s, u: sim.rollout(rrpr, s, u, 2e-3, dynamics="reference", **options), in_axes=(0, 1)))(states, taus)
    final, trajectory = sim.batched_rollout(rrpr, states, taus, 2e-3, **options)
    chex.assert_trees_all_close(final, expected_final, rtol=1e-10, atol=1e-10)
    chex.assert_trees_all_close(trajectory, expected, rtol=1e-10, atol=1e-10)


def test_no_recompile_across_parameter_changes(rrpr):
    @jax.jit
    @chex.assert_max_traces(n=1)
    def one_step(robot, state, tau):
        return sim.step(robot, state, tau, 1e-3)

    state = sim.init_state(rrpr, jnp.array([0.1, 0.5, 0.4, 0.0]))
    results = []
    for scale in (1.0, 1.3, 0.7):
        robot = rrpr.replace(mass=rrpr.mass * scale, viscous=rrpr.viscous * scale,
                             gravity=rrpr.gravity * scale)
        results.append(one_step(robot, state, jnp.ones(4)).qd)
    assert not np.allclose(results[0], results[1])
    chex.clear_trace_counter()


# ---------------------------------------------------------------- gradients through time

def _loss_setup(rrpr):
    # viscous friction only and no joint limits: smooth dynamics (limits: see docs/simulator.md)
    n = rrpr.dof
    robot = rrpr.replace(coulomb=jnp.zeros(n)).without_limits()
    q0 = jnp.array([0.2, 0.6, 0.45, 0.1])
    qd0 = jnp.array([0.3, -0.2, 0.05, 0.5])
    steps, dt = 500, 2e-3
    t = jnp.arange(steps, dtype=q0.dtype)[:, None] * dt  # float, so strict dtype promotion passes (conftest)
    taus = jaxarm.gravity_vector(robot, q0)[None, :] + 0.5 * jnp.sin(3.0 * t + jnp.arange(4, dtype=q0.dtype)[None, :])

    def loss(q0, qd0, taus, mass):
        final, traj = sim.rollout(robot.replace(mass=mass), sim.init_state(robot, q0, qd0), taus, dt)
        return jnp.sum(final.q**2) + 0.1 * jnp.sum(final.qd**2) + jnp.mean(traj.q[:, 2])

    return robot, loss, (q0, qd0, taus, robot.mass)


def test_gradients_through_rollout_match_finite_differences(rrpr):
    robot, loss, args = _loss_setup(rrpr)
    value, grads = jax.jit(jax.value_and_grad(loss, argnums=(0, 1, 2, 3)))(*args)
    assert np.isfinite(float(value)) and all(bool(jnp.all(jnp.isfinite(g))) for g in grads)
    loss_jit = jax.jit(loss)
    rng = np.random.default_rng(0)
    eps = 1e-6
    for k in range(4):
        direction = jax.tree.map(lambda x: jnp.zeros_like(x), list(args))
        direction[k] = jnp.asarray(rng.normal(size=args[k].shape))
        plus = [a + eps * d for a, d in zip(args, direction)]
        minus = [a - eps * d for a, d in zip(args, direction)]
        fd = (float(loss_jit(*plus)) - float(loss_jit(*minus))) / (2 * eps)
        ad = float(jnp.sum(grads[k] * direction[k]))
        assert abs(ad - fd) <= GRAD_RTOL * max(1.0, abs(fd)), f"argument {k}: AD {ad} vs FD {fd}"
    assert float(jnp.abs(grads[3][2])) > 0  # the rod mass matters to the loss


# ---------------------------------------------------------------- controllers

def test_gravity_compensation_holds_pose(rrpr):
    q0 = jnp.asarray(jaxarm.sample_configurations(rrpr, 1, seed=4)[0])
    final, (traj, taus) = jax.jit(lambda s: sim.rollout_closed_loop(
        rrpr, s, controllers.gravity_compensation, None, None, 1e-3, steps=500))(sim.init_state(rrpr, q0))
    np.testing.assert_allclose(final.q, q0, atol=1e-9)
    # and without it the arm falls
    fallen, _ = jax.jit(lambda s: sim.rollout(rrpr, s, jnp.zeros((500, 4)), 1e-3))(sim.init_state(rrpr, q0))
    assert float(jnp.max(jnp.abs(fallen.q - q0))) > 1e-2


def test_computed_torque_error_follows_closed_form(rrpr):
    """Perfect-model computed torque: e'' + 2w e' + w^2 e = 0, so e(t) = e0 (1 + w t) exp(-w t)."""
    robot = rrpr
    w = 10.0
    params = controllers.gains(robot, w**2)  # kd = 2 w: critical damping
    dt, steps = 5e-4, 1000
    t = jnp.arange(steps, dtype=robot.mass.dtype) * dt
    centre = jnp.array([0.2, 0.4, 0.45, 0.0])
    amp = jnp.array([0.3, 0.2, 0.05, 0.5])
    ref = controllers.Reference(
        q=centre[None] + amp[None] * jnp.sin(t)[:, None],
        qd=amp[None] * jnp.cos(t)[:, None],
        qdd=-amp[None] * jnp.sin(t)[:, None])
    e0 = jnp.array([0.02, -0.02, 0.01, 0.03])
    state = sim.init_state(robot, centre - e0, amp)  # q_d(0) = centre, qd_d(0) = amp: e'(0) = 0
    final, (traj, taus) = jax.jit(lambda s: sim.rollout_closed_loop(
        robot, s, controllers.computed_torque, ref, params, dt, integrator="rk4"))(state)
    assert bool(jnp.all(jnp.abs(taus) < robot.effort_limit[None])), "no saturation in this test"
    t_after = t + dt
    q_d_after = centre[None] + amp[None] * jnp.sin(t_after)[:, None]
    error = q_d_after - traj.q
    expected = e0[None] * ((1 + w * t_after) * jnp.exp(-w * t_after))[:, None]
    # The torque is held over each step (zero-order hold), an O(dt) perturbation of the law.
    np.testing.assert_allclose(error, expected, atol=2e-2 * float(jnp.max(jnp.abs(e0))))


def test_pd_gravity_reaches_setpoint(rrpr):
    target = jnp.array([0.5, 0.7, 0.5, -0.3])
    params = controllers.gains(rrpr, jnp.array([40.0, 40.0, 400.0, 4.0]), jnp.array([6.0, 6.0, 40.0, 0.4]))
    state = sim.init_state(rrpr, jnp.array([0.0, 0.3, 0.35, 0.0]))
    final, _ = jax.jit(lambda s: sim.rollout_closed_loop(
        rrpr, s, controllers.pd_gravity, controllers.reference_at(target), params, 1e-3, steps=4000))(state)
    # Coulomb friction leaves a small dead band of size f_c / kp
    np.testing.assert_allclose(final.q, target, atol=5e-3)
    plain, _ = jax.jit(lambda s: sim.rollout_closed_loop(
        rrpr, s, controllers.pd, controllers.reference_at(target), params, 1e-3, steps=4000))(state)
    assert float(jnp.max(jnp.abs(plain.q - target))) > 1e-2, "without g(q) PD has a steady-state error"


@pytest.mark.parametrize("dynamics", ["reference", "fast"])
def test_a_joint_alone_in_contact_oscillates_at_the_limit_frequency(dynamics):
    """The contact's share of joint j's acceleration is exactly the designed oscillator,
    ``-w^2 e - 2 zeta w qd_j``, whatever the other joints' coupling (``m_j = 1 / (D^-1)_jj``; the
    old ``D_jj`` scaling gave up to 5.8x the stiffness on the Panda, whose arm then diverged), and
    nothing in the other joints' own equations beyond the coupling of that one torque. Truth: the
    contact law's definition, against the same arm with its limits removed (the other joints are
    inside theirs, so joint j's is the only contact)."""
    name = "panda"  # 7 DOF, strongly coupled: D_jj (D^-1)_jj up to 34
    robot = jaxarm.load_robot(name)
    # limits far away rather than infinite: the same structure, so the fast path compiles once, not twice
    free = robot.replace(q_lower=jnp.full_like(robot.q_lower, -1e6), q_upper=jnp.full_like(robot.q_upper, 1e6))
    w, zeta, e, v = 100.0, 1.0, 0.01, -0.3
    rng = np.random.default_rng(3)
    # the fast path specialised on the structure (as the Simulator runs it): it compiles in a third of the time
    structure = RobotStructure.of(robot) if dynamics == "fast" else None
    accel = jax.jit(lambda r, q, qd: sim.acceleration(r, q, qd, jnp.zeros(robot.dof), limit_frequency=w,
                                                      limit_damping_ratio=zeta, dynamics=dynamics,
                                                      structure=structure))
    mass_matrix = jax.jit(jaxarm.mass_matrix)
    for j in range(robot.dof):
        q = jnp.asarray(jaxarm.sample_configurations(robot, 1, seed=10 + j)[0])
        q = q.at[j].set(robot.q_upper[j] + e)
        qd = jnp.asarray(rng.normal(size=robot.dof) * 0.1).at[j].set(v)
        others_inside = all(robot.q_lower[k] < q[k] < robot.q_upper[k] for k in range(robot.dof) if k != j)
        assert others_inside, (name, j)
        extra, D = np.asarray(accel(robot, q, qd) - accel(free, q, qd)), np.asarray(mass_matrix(robot, q))
        np.testing.assert_allclose(extra[j], -(w**2 * e + 2 * zeta * w * v), rtol=1e-9)
        torque = extra[j] / np.linalg.inv(D)[j, j]  # the one contact torque, recovered from joint j
        np.testing.assert_allclose(extra, np.linalg.solve(D, np.eye(robot.dof)[j] * torque), rtol=1e-8, atol=1e-9)


def test_stiff_limit_warning_at_the_stability_boundary(rrpr):
    """The host-side check flags exactly the steps at which the limit spring-damper (zeta = 1) is
    unstable: w h > 2 sqrt(2) - 2 for semi-implicit Euler (Jury's criterion on its 2x2 map) and
    w h > 2.785 for RK4 (the real-axis end of RK4's stability region)."""
    w = 300.0
    for integrator, boundary in (("semi_implicit_euler", 2 * np.sqrt(2) - 2), ("rk4", 2.785)):
        assert sim.limit_step_amplification(integrator, 0.99 * boundary / w, w, 1.0) < 1.0
        assert sim.limit_step_amplification(integrator, 1.01 * boundary / w, w, 1.0) > 1.0
    state = sim.init_state(rrpr, jnp.asarray(jaxarm.sample_configurations(rrpr, 1, seed=0)[0]))
    tau = jnp.zeros(4)
    with pytest.warns(sim.StiffLimitWarning, match=r"limit_frequency=300.0.*dt/substeps=0.005"):
        jax.eval_shape(lambda s: sim.step(rrpr, s, tau, 5e-3), state)
    with warnings.catch_warnings():
        warnings.simplefilter("error", sim.StiffLimitWarning)
        jax.eval_shape(lambda s: sim.step(rrpr, s, tau, 5e-3, substeps=4), state)
        jax.eval_shape(lambda s: sim.step(rrpr, s, tau, 5e-3, integrator="rk4"), state)
        unlimited = frictionless(rrpr)  # no finite limits: no contact to destabilise
        jax.eval_shape(lambda s: sim.step(unlimited, s, tau, 5e-3), state)


def test_without_limits_removes_every_range_and_nothing_else(rrpr):
    free = rrpr.without_limits()
    assert np.all(np.isneginf(free.q_lower)) and np.all(np.isposinf(free.q_upper))
    for field in dataclasses.fields(rrpr):
        if field.name not in ("q_lower", "q_upper"):
            np.testing.assert_array_equal(np.asarray(getattr(free, field.name)), np.asarray(getattr(rrpr, field.name)),
                                          err_msg=field.name)
    finite = np.isfinite(np.asarray(rrpr.q_upper))
    assert finite.any()
    q = jnp.where(finite, rrpr.q_upper + 0.05, 0.3)  # past every finite upper limit
    qd, tau = jnp.zeros(rrpr.dof), jnp.zeros(rrpr.dof)
    accel = jax.jit(sim.acceleration)
    np.testing.assert_allclose(accel(free, q, qd, tau), jaxarm.forward_dynamics(free, q, qd, tau), rtol=1e-12, atol=1e-12)
    assert not np.allclose(accel(rrpr, q, qd, tau), accel(free, q, qd, tau))  # the contact pushes back
