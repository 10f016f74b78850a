"""The velocity-implicit integrator ``"implicitfast"``, the velocity-limit damper and ``damping=``.

Independent truths:

* a damped single joint, ``J qdd = -b qd``: the exact solution of the implicit step's recurrence,
  ``qd_k = qd_0 / (1 + h b / J)^k`` and ``q_k = q_0 + h sum_{i=1..k} qd_i``, and the closed form of the ODE,
  ``qd(t) = qd_0 exp(-b t / J)``, ``q(t) = q_0 + qd_0 J / b (1 - exp(-b t / J))``, to which it converges at
  first order;
* MuJoCo's own ``implicitfast`` on the exported MJCF (armature, damping; limits off in both, Coulomb 0);
* an RK4 reference at 0.1 ms, against which the implicit step must be at least as accurate as
  semi-implicit Euler at the same step (issue 30's accuracy bar);
* central finite differences and the reference route's plain JAX autodiff for the fast route's
  hand-written JVP rule;
* JAX itself (XLA) for the C backend's translation.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import integrators, physics, sim
from jaxarm.mjcf import to_mjcf

EXACT_TOL = 1e-12  # float64 recurrences of a 1-DOF joint
MUJOCO_TOL = 1e-8  # 2 s, same integrator and step, float64 [rad | m]
GRADIENT_TOL = 1e-8  # fast JVP vs reference autodiff, relative to 1 + |g|
FD_TOL = 1e-5  # central differences, eps 1e-6, relative to 1 + |g|
# |qd| may exceed the velocity limit under full effort by at most this fraction: the damper's steady
# excess F / (m_j c) with c = DEFAULT_VELOCITY_LIMIT_RATE (up to 12 % on the Panda's light wrist) plus the
# transients of joint-limit contacts (up to 26 % measured on joint 6).
VELOCITY_MARGIN = 0.3


def _one_joint(inertia=0.5, viscous=2.0, coulomb=0.0, armature=0.0, velocity_limit=None):
    """A rotor about the vertical z axis (no gravity torque): ``D = inertia + armature``."""
    link = {"name": "rotor", "joint": "R", "dh": {"a": 0.0, "alpha": 0.0, "d": 0.0, "theta": 0.0}, "mass": 1.0,
            "com": [0.0, 0.0, 0.0], "inertia": [0.3, 0.3, inertia, 0.0, 0.0, 0.0], "viscous": viscous,
            "coulomb": coulomb, "armature": armature}
    if velocity_limit is not None:
        link["velocity_limit"] = velocity_limit
    return jaxarm.robot_from_dict({"name": "one", "convention": "standard", "gravity": [0.0, 0.0, -9.81],
                                   "coulomb_velocity": 0.1, "links": [link]})


def _roll(robot, q0, qd0, steps, h, integrator, dynamics="reference", **options):
    state = sim.init_state(robot, jnp.atleast_1d(jnp.asarray(q0, jnp.float64)),
                           jnp.atleast_1d(jnp.asarray(qd0, jnp.float64)))
    taus = jnp.zeros((steps, robot.dof))
    _, traj = jax.jit(lambda s: sim.rollout(robot, s, taus, h, integrator=integrator, dynamics=dynamics,
                                            **options))(state)
    return np.asarray(traj.q), np.asarray(traj.qd), np.asarray(traj.diverged)


@pytest.mark.parametrize("dynamics", ["reference", "fast"])
def test_damped_joint_is_the_exact_implicit_recurrence(dynamics):
    J, b, h, steps, qd0 = 0.5, 2.0, 0.01, 100, 3.0
    q, qd, _ = _roll(_one_joint(J, b), 0.2, qd0, steps, h, "implicitfast", dynamics)
    k = np.arange(1, steps + 1)
    qd_exact = qd0 / (1.0 + h * b / J) ** k
    np.testing.assert_allclose(qd[:, 0], qd_exact, rtol=EXACT_TOL, atol=EXACT_TOL)
    np.testing.assert_allclose(q[:, 0], 0.2 + h * np.cumsum(qd_exact), rtol=EXACT_TOL, atol=EXACT_TOL)


def test_damped_joint_converges_to_the_closed_form_at_first_order():
    J, b, qd0, t_end = 0.5, 2.0, 3.0, 1.0
    errors = []
    for h in (4e-3, 2e-3, 1e-3):
        steps = int(round(t_end / h))
        q, qd, _ = _roll(_one_joint(J, b), 0.0, qd0, steps, h, "implicitfast")
        decay = np.exp(-b * t_end / J)
        errors.append(max(abs(qd[-1, 0] - qd0 * decay), abs(q[-1, 0] - qd0 * J / b * (1.0 - decay))))
    assert errors[-1] < 5e-3, errors
    for coarse, fine in zip(errors, errors[1:]):
        assert 1.8 < coarse / fine < 2.2, errors  # O(h)


@pytest.mark.parametrize("dynamics", ["reference", "fast"])
def test_unconditionally_stable_where_euler_blows_up(dynamics):
    """b h / J = 5 > 2: semi-implicit Euler multiplies qd by 1 - 5 = -4 each step; the implicit step by 1/6."""
    J, b, h, steps, qd0 = 0.5, 2.0, 1.25, 40, 3.0
    _, qd_euler, _ = _roll(_one_joint(J, b), 0.0, qd0, steps, h, "semi_implicit_euler", dynamics)
    assert np.abs(qd_euler[10, 0]) > 1e5 * qd0
    q, qd, diverged = _roll(_one_joint(J, b), 0.0, qd0, steps, h, "implicitfast", dynamics)
    assert not diverged.any()
    np.testing.assert_allclose(qd[:, 0], qd0 / 6.0 ** np.arange(1, steps + 1), rtol=EXACT_TOL, atol=1e-300)
    assert np.all(np.diff(np.abs(qd[:, 0])) <= 0.0)


@pytest.mark.parametrize("integrator", ["semi_implicit_euler", "implicitfast"])
def test_damping_argument_equals_viscous_friction(integrator):
    """``damping=b`` on a frictionless joint steps exactly as viscous friction ``b`` does (and, under the
    implicit step, is implicit: at b h / J = 5 it decays by 1/6 per step)."""
    J, b, h = 0.5, 2.0, 1.25 if integrator == "implicitfast" else 0.01
    viscous, bare = _one_joint(J, b), _one_joint(J, 0.0)
    state = sim.init_state(bare, jnp.array([0.1]), jnp.array([3.0]))
    tau = jnp.array([0.7])
    for dynamics in ("reference", "fast"):
        a = sim.step(viscous, state, tau, h, integrator=integrator, dynamics=dynamics)
        c = sim.step(bare, state, tau, h, integrator=integrator, dynamics=dynamics, damping=jnp.array([b]))
        np.testing.assert_allclose(np.asarray(c.qd), np.asarray(a.qd), rtol=EXACT_TOL, atol=EXACT_TOL)
        np.testing.assert_allclose(np.asarray(c.q), np.asarray(a.q), rtol=EXACT_TOL, atol=EXACT_TOL)
    if integrator == "implicitfast":
        np.testing.assert_allclose(np.asarray(c.qd), (3.0 + h * 0.7 / J) / 6.0, rtol=EXACT_TOL)


def test_coulomb_slope_is_the_derivative_of_friction():
    qd = jnp.linspace(-1.0, 1.0, 41)
    slope = physics.friction_slope(qd, 0.3, 0.5, 0.1)
    derivative = jax.vmap(jax.grad(lambda v: physics.friction(v, 0.3, 0.5, 0.1)))(qd)
    np.testing.assert_allclose(np.asarray(slope), np.asarray(derivative), rtol=1e-13, atol=1e-13)
    assert physics.friction_slope(qd, 0.0, 0.0, 0.1) == 0.0  # folded zeros stay Python numbers


def test_limit_contact_stability_bound_of_the_implicit_step():
    """The limit spring stays explicit: stable for w h < 2 zeta + 2 sqrt(zeta^2 + 1) (4.83 at zeta = 1),
    checked by stepping the contact ``e'' = -w^2 e - 2 zeta w e'`` directly."""
    w, zeta = 300.0, 1.0
    for wh, stable in ((4.7, True), (5.0, False)):
        h = wh / w
        rho = integrators.limit_step_amplification("implicitfast", h, w, zeta)
        assert (rho < 1.0) == stable, (wh, rho)
        e, v = 1e-3, 0.0
        for _ in range(400):
            v = (v - h * w * w * e) / (1.0 + 2.0 * zeta * w * h)
            e = e + h * v
        assert (abs(e) < 1e-3) == stable, (wh, e)


def _mujoco_case(name, h, seconds=2.0):
    """The robot (armature 0.1 added, Coulomb 0, no limits), its MuJoCo model at step h, a start state and
    an open-loop torque program that moves it without chaos (no gravity, 5 % of the effort limits)."""
    mujoco = pytest.importorskip("mujoco")
    robot = jaxarm.load_robot(name)
    robot = robot.replace(coulomb=jnp.zeros(robot.dof), armature=robot.armature + 0.1,
                          gravity=jnp.zeros(3), velocity_limit=jnp.full(robot.dof, jnp.inf))
    free = robot.without_limits()
    model = mujoco.MjModel.from_xml_string(to_mjcf(robot, timestep=h, integrator="implicitfast", mass_floor=1e-12))
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
    q0 = np.asarray(jaxarm.sample_configurations(robot, 1, seed=3)[0])
    qd0 = 0.5 * np.random.default_rng(3).normal(size=robot.dof)
    effort = np.where(np.isfinite(np.asarray(robot.effort_limit)), np.asarray(robot.effort_limit), 10.0)
    program = lambda t: 0.05 * effort * np.sin(2 * np.pi * (0.5 + 0.1 * np.arange(robot.dof)) * t[:, None])
    return mujoco, free, model, q0, qd0, program, int(round(seconds / h))


def _ours(robot, q0, qd0, program, h, step, steps, integrator):
    """Our trajectory at step ``step``, the torque held over each interval of ``h`` (states at multiples of h)."""
    fine = int(round(h / step))
    u = np.repeat(program(np.arange(steps) * h), fine, axis=0)
    _, traj = jax.jit(lambda s, u: sim.rollout(robot, s, u, step, integrator=integrator, dynamics="fast"))(
        sim.init_state(robot, jnp.asarray(q0), jnp.asarray(qd0)), jnp.asarray(u))
    return np.asarray(traj.q)[fine - 1::fine]


@pytest.mark.parametrize("name, seconds", [("rrpr", 0.5), pytest.param("rrpr", 2.0, marks=pytest.mark.extended),
                                           pytest.param("panda", 2.0, marks=pytest.mark.extended)])
def test_matches_mujoco_implicitfast_and_beats_euler_against_rk4(name, seconds):
    h = 1e-3
    mujoco, robot, model, q0, qd0, program, steps = _mujoco_case(name, h, seconds)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = q0, qd0
    taus, theirs = program(np.arange(steps) * h), np.zeros((steps, robot.dof))
    for k in range(steps):
        data.ctrl[:] = taus[k]
        mujoco.mj_step(model, data)
        theirs[k] = data.qpos
    ours = _ours(robot, q0, qd0, program, h, h, steps, "implicitfast")
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=MUJOCO_TOL, err_msg=f"{name}: vs MuJoCo implicitfast")
    reference = _ours(robot, q0, qd0, program, h, 1e-4, steps, "rk4")
    assert np.abs(reference - q0).max() > 0.1, "the arm should move"
    euler = _ours(robot, q0, qd0, program, h, h, steps, "semi_implicit_euler")
    error_implicit, error_euler = np.abs(ours - reference).max(), np.abs(euler - reference).max()
    assert error_implicit <= error_euler, (error_implicit, error_euler)


def _full_effort(robot, sign_pattern, seconds, dt, substeps, **options):
    sign = np.where(np.arange(robot.dof) % 2 == 0, 1.0, sign_pattern)
    tau = jnp.asarray(sign * np.asarray(robot.effort_limit))
    steps = int(round(seconds / dt))
    state = sim.init_state(robot, jnp.asarray(jaxarm.sample_configurations(robot, 1, seed=0)[0]))
    _, traj = jax.jit(lambda s: sim.rollout(robot, s, jnp.broadcast_to(tau, (steps, robot.dof)), dt,
                                            substeps=substeps, dynamics="fast", **options))(state)
    return np.asarray(traj.qd), np.asarray(traj.diverged)


@pytest.mark.parametrize("name, limits", [
    ("rrpr", "with position limits"),
    pytest.param("panda", "with position limits", marks=pytest.mark.extended),
    pytest.param("panda", "without position limits", marks=pytest.mark.extended)])
def test_velocity_limits_hold_under_maximal_effort(name, limits):
    """Every joint at its effort limit for 1 s at the Reach envs' step (5 ms, 4 substeps): |qd_j| stays
    within VELOCITY_MARGIN of the limit. Without the damper the same arm exceeds it many times over."""
    robot = jaxarm.load_robot(name)
    if limits == "without position limits":
        robot = robot.without_limits()
    v_max = np.asarray(robot.velocity_limit)
    qd, diverged = _full_effort(robot, -1.0, 1.0, 5e-3, 4, integrator="implicitfast")
    assert not diverged.any()
    ratio = np.abs(qd).max(axis=0) / v_max
    assert ratio.max() <= 1.0 + VELOCITY_MARGIN, ratio
    assert ratio.max() > 0.99, ratio  # the limits were reached
    unlimited, _ = _full_effort(robot, -1.0, 1.0, 5e-3, 4, integrator="implicitfast", velocity_limits=False)
    assert (np.nanmax(np.abs(unlimited), axis=0) / v_max).max() > 3.0


def test_velocity_limits_default_off_for_explicit_integrators():
    robot = _one_joint(0.5, 0.0, velocity_limit=57.29577951308232)  # 1 rad/s
    state = sim.init_state(robot, jnp.array([0.0]), jnp.array([2.0]))
    tau = jnp.array([0.0])
    for integrator in ("semi_implicit_euler", "rk4"):
        default = sim.step(robot, state, tau, 1e-3, integrator=integrator)
        off = sim.step(robot, state, tau, 1e-3, integrator=integrator, velocity_limits=False)
        on = sim.step(robot, state, tau, 1e-3, integrator=integrator, velocity_limits=True)
        np.testing.assert_array_equal(np.asarray(default.qd), np.asarray(off.qd))
        np.testing.assert_array_equal(np.asarray(default.qd), [2.0])  # free, frictionless
        # explicit Euler on the damper: qd' = qd - h c (qd - v)
        if integrator == "semi_implicit_euler":
            np.testing.assert_allclose(np.asarray(on.qd), 2.0 - 1e-3 * sim.DEFAULT_VELOCITY_LIMIT_RATE, rtol=1e-12)
    implicit = sim.step(robot, state, tau, 1e-3, integrator="implicitfast")  # on by default: e' = e / (1 + h c)
    np.testing.assert_allclose(np.asarray(implicit.qd), 1.0 + 1.0 / (1.0 + 1e-3 * sim.DEFAULT_VELOCITY_LIMIT_RATE),
                               rtol=1e-12)
    with pytest.warns(integrators.StiffLimitWarning, match="velocity-limit damper"):
        sim.step(robot, state, tau, 5e-3, integrator="semi_implicit_euler", velocity_limits=True)
    with pytest.raises(ValueError, match="velocity_limits='yes'"):
        sim.step(robot, state, tau, 1e-3, velocity_limits="yes")


def test_a_joint_that_crosses_its_velocity_limit_in_a_step_is_braked_in_that_step():
    """From rest below the limit, a torque that would carry the joint 1 rad/s past it in one step: the
    step is taken on the damper's branch, ``e' = (e + h F / J) / (1 + h c)`` (exact for one joint)."""
    J, h, v = 0.5, 1e-3, 1.0
    robot = _one_joint(J, 0.0, velocity_limit=np.degrees(v))
    state = sim.init_state(robot, jnp.array([0.0]), jnp.array([0.5]))
    force = (v + 1.0 - 0.5) * J / h
    c = sim.DEFAULT_VELOCITY_LIMIT_RATE
    for dynamics in ("reference", "fast"):
        nxt = sim.step(robot, state, jnp.array([force]), h, integrator="implicitfast", dynamics=dynamics)
        np.testing.assert_allclose(np.asarray(nxt.qd), v + (0.5 - v + h * force / J) / (1.0 + h * c), rtol=1e-12)


def _gradient_case(name):
    """``name`` past a joint limit and beyond a velocity limit, with Coulomb friction and extra damping."""
    robot = jaxarm.load_robot(name)
    n = robot.dof
    robot = robot.replace(coulomb=jnp.full(n, 0.3), velocity_limit=jnp.full(n, 1.5))
    q = jnp.asarray(jaxarm.sample_configurations(robot, 1, seed=2)[0]).at[1].set(robot.q_upper[1] + 0.01)
    qd = jnp.array([2.0, 0.4, -1.7, 0.05][:n])
    tau = jnp.array([3.0, -2.0, 1.0, 0.5][:n])
    damping = jnp.array([0.5, 1.0, 2.0, 0.1][:n])
    return robot, q, qd, tau, damping


# Gradients through rollouts compile for about a minute on a shared 2-core machine: extended tier; the
# default tier checks one step's forward-mode derivative (test_one_step_tangent_matches_reference).
GRADIENT_MODELS = [pytest.param("planar2", marks=pytest.mark.extended), pytest.param("rrpr", marks=pytest.mark.extended)]


def test_one_step_tangent_matches_reference_and_finite_differences():
    """One implicit step of planar2 past a limit and over its velocity limits, Coulomb friction and damping=:
    the fast route's JVP rule against the reference route's autodiff and central differences, along one
    direction in (q, qd, tau, damping, mass)."""
    robot, q, qd, tau, damping = _gradient_case("planar2")
    rng = np.random.default_rng(5)
    x = (q, qd, tau, damping, robot.mass)
    direction = tuple(jnp.asarray(rng.normal(size=np.shape(a))) for a in x)

    def next_state(dynamics):
        def f(q_, qd_, u, b, m):
            s = sim.step(robot.replace_unchecked(mass=m), sim.init_state(robot, q_, qd_), u, 2e-3,
                         integrator="implicitfast", dynamics=dynamics, damping=b)
            return jnp.concatenate([s.q, s.qd])
        return jax.jit(lambda *a: jax.jvp(f, a, direction))

    fast_step = next_state("fast")
    _, fast = fast_step(*x)
    _, reference = next_state("reference")(*x)
    np.testing.assert_allclose(np.asarray(fast), np.asarray(reference), rtol=GRADIENT_TOL, atol=GRADIENT_TOL)
    eps = 1e-6
    plus = fast_step(*[a + eps * d for a, d in zip(x, direction)])[0]
    minus = fast_step(*[a - eps * d for a, d in zip(x, direction)])[0]
    fd = (np.asarray(plus) - np.asarray(minus)) / (2 * eps)
    np.testing.assert_allclose(np.asarray(fast), fd, rtol=FD_TOL, atol=FD_TOL * (1 + np.abs(fd).max()))
    assert np.abs(np.asarray(fast)).max() > 1e-3


def _loss(dynamics, robot, q, qd, tau, damping, steps=3, dt=2e-3):
    state = sim.init_state(robot, q, qd)
    final, _ = sim.rollout(robot, state, jnp.broadcast_to(tau, (steps, robot.dof)), dt, integrator="implicitfast",
                           dynamics=dynamics, damping=damping)
    return jnp.sum(jnp.sin(final.q)) + 0.1 * jnp.sum(final.qd ** 2)


@pytest.mark.parametrize("name", GRADIENT_MODELS)
def test_fast_route_gradient_matches_reference_and_finite_differences(name):
    robot, q, qd, tau, damping = _gradient_case(name)
    args = (robot.mass, q, qd, tau, damping)

    def loss(dynamics):
        return lambda m, q_, qd_, u, b: _loss(dynamics, robot.replace(mass=m), q_, qd_, u, b)

    fast = jax.jit(jax.grad(loss("fast"), argnums=range(5)))(*args)
    reference = jax.jit(jax.grad(loss("reference"), argnums=range(5)))(*args)
    for name, f, r in zip(("mass", "q", "qd", "tau", "damping"), fast, reference):
        np.testing.assert_allclose(np.asarray(f), np.asarray(r), rtol=GRADIENT_TOL, atol=GRADIENT_TOL, err_msg=name)
    value = jax.jit(loss("fast"))
    eps = 1e-6
    for index, name in enumerate(("mass", "q", "qd", "tau", "damping")):
        x = np.asarray(args[index])
        fd = np.zeros_like(x)
        for i in range(x.size):
            step = np.zeros_like(x)
            step[i] = eps
            plus = [a if k != index else jnp.asarray(x + step) for k, a in enumerate(args)]
            minus = [a if k != index else jnp.asarray(x - step) for k, a in enumerate(args)]
            fd[i] = (value(*plus) - value(*minus)) / (2 * eps)
        g = np.asarray(fast[index])
        np.testing.assert_allclose(g, fd, rtol=FD_TOL, atol=FD_TOL * (1 + np.abs(g).max()), err_msg=name)


@pytest.mark.parametrize("name", GRADIENT_MODELS)
def test_forward_mode_and_vmap_of_the_fast_route(name):
    robot, q, qd, tau, damping = _gradient_case(name)
    tangent = jnp.array([0.3, -0.2, 0.1, 0.4][:robot.dof])
    f = lambda dyn: (lambda u: _loss(dyn, robot, q, qd, u, damping))
    _, fast = jax.jvp(f("fast"), (tau,), (tangent,))
    _, reference = jax.jvp(f("reference"), (tau,), (tangent,))
    np.testing.assert_allclose(float(fast), float(reference), rtol=GRADIENT_TOL)
    batch = jnp.stack([tau, -tau, 2 * tau])
    values = jax.vmap(f("fast"))(batch)
    np.testing.assert_allclose(np.asarray(values), [float(f("reference")(u)) for u in batch], rtol=1e-12)


@pytest.mark.parametrize("name", GRADIENT_MODELS)
def test_simulator_and_batched_rollout_match_the_reference_rollout(name):
    robot = jaxarm.load_robot(name)
    n = robot.dof
    robot = robot.replace(velocity_limit=jnp.full(n, 1.5), coulomb=jnp.full(n, 0.2))
    rng = np.random.default_rng(0)
    q = jnp.asarray(jaxarm.sample_configurations(robot, 3, seed=1))
    states = sim.init_state(robot, q, jnp.asarray(rng.normal(size=(3, n))))
    taus = jnp.asarray(rng.normal(size=(20, 3, n)) * 5.0)
    expected, _ = jax.vmap(lambda s, u: sim.rollout(robot, s, u, 2e-3, integrator="implicitfast"),
                           in_axes=(0, 1))(states, taus)
    simulator = jaxarm.Simulator(robot, dt=2e-3, integrator="implicitfast")
    for final in (simulator.rollout(robot, states, taus)[0],
                  sim.batched_rollout(robot, states, taus, 2e-3, integrator="implicitfast", keep_trajectory=False)[0]):
        np.testing.assert_allclose(np.asarray(final.q), np.asarray(expected.q), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(np.asarray(final.qd), np.asarray(expected.qd), rtol=1e-10, atol=1e-10)
    one = simulator.step(robot, states, taus[0])
    first, _ = jax.vmap(lambda s, u: sim.rollout(robot, s, u[None], 2e-3, integrator="implicitfast"),
                        in_axes=(0, 0))(states, taus[0])
    np.testing.assert_allclose(np.asarray(one.qd), np.asarray(first.qd), rtol=1e-10, atol=1e-10)


def test_c_backend_runs_the_implicit_step():
    robot = jaxarm.load_robot("rrpr").replace(velocity_limit=jnp.full(4, 1.5))
    rng = np.random.default_rng(4)
    states = sim.init_state(robot, jnp.asarray(jaxarm.sample_configurations(robot, 2, seed=4)),
                            jnp.asarray(rng.normal(size=(2, 4)) * 2.0))
    simulator = jaxarm.Simulator(robot, dt=2e-3, integrator="implicitfast")
    xla = simulator.stepper(robot, states)
    c = simulator.stepper(robot, states, backend="c")
    for _ in range(20):
        tau = rng.normal(size=(2, 4)) * 5.0
        xla.step(tau)
        c.step(tau)
    np.testing.assert_allclose(c.q, xla.q, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(c.qd, xla.qd, rtol=1e-9, atol=1e-9)
