"""Structural properties of the Lagrangian dynamics at random points inside the limits (float64).

Each property holds for any correct rigid-body model, independently of its numbers
(Spong, Hutchinson & Vidyasagar, *Robot Modeling and Control*, 2006, sec. 7.5):
D symmetric positive definite, D_dot - 2C skew-symmetric, energy conservation when
no force acts, and the algebraic ties between the public functions. The energy
test integrates with an RK4 written here, not with jaxarm code.
"""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm

# Physical models: every bundled one except the seed reproduction (whose D is singular).
# puma560 / stanford are added by another change; they are tested once their YAML exists.
_REQUIRED = ("puma560", "stanford")  # swept even if list_robots() lost them: loading then fails
N_POINTS = 8


def _physical_params():
    """One pytest param per physical model.

    Compiling D, C, D_dot and forward dynamics of a 6-DOF arm costs ~10 s of CPU per model, so
    arms with more than 4 joints are opt-in (``-m slow``): tests/test_pinocchio.py already checks
    their D, C, g against Pinocchio, which implies these properties. planar2 runs with -m extended:
    rrpr (R and P joints, a telescoping link) is the default case, and tests/test_planar2.py checks
    planar2's D, C, g against Spong's closed form. The ``xdist_group`` keeps a model's tests on one
    worker under ``pytest -n 2 --dist loadgroup`` (one compilation).
    """
    params = []
    for name in sorted((set(jaxarm.list_robots()) - {"rrpr_seed"}) | set(_REQUIRED)):
        marks = [pytest.mark.xdist_group(f"properties-{name}")]
        if jaxarm.load_robot(name, check_mass_matrix=False).dof > 4:
            marks.append(pytest.mark.slow)
        elif name == "planar2":
            marks.append(pytest.mark.extended)
        params.append(pytest.param(name, marks=marks, id=name))
    return params


PHYSICAL = _physical_params()

# float64 tolerances, relative to the norm of the quantities compared.
_RTOL = 1e-10


def _random_state(robot, count, seed):
    rng = np.random.default_rng(seed)
    q = jaxarm.sample_configurations(robot, count, seed=seed)
    qd = rng.uniform(-1.0, 1.0, size=(count, robot.dof))
    tau = rng.uniform(-1.0, 1.0, size=(count, robot.dof)) * np.minimum(np.asarray(robot.effort_limit), 10.0)
    return jnp.asarray(q), jnp.asarray(qd), jnp.asarray(tau)


def _with_friction(robot):
    """Friction on every joint, also for models that ship without it."""
    return robot.replace(viscous=robot.viscous + 0.3, coulomb=robot.coulomb + 0.2)


def _quantities(robot, q, qd, tau):
    """Everything the property tests compare, at one state (vmapped and jitted below)."""
    D, D_dot = jax.jvp(lambda q_: jaxarm.mass_matrix(robot, q_), (q,), (qd,))
    qdd = jaxarm.forward_dynamics(robot, q, qd, tau)
    return dict(
        D=D,
        D_dot=D_dot,
        C=jaxarm.coriolis_matrix(robot, q, qd),
        C_qd=jaxarm.coriolis_force(robot, q, qd),
        g=jaxarm.gravity_vector(robot, q),
        grad_V=jax.grad(jaxarm.potential_energy, argnums=1)(robot, q),
        V=jaxarm.potential_energy(robot, q),
        T=jaxarm.kinetic_energy(robot, q, qd),
        J=jaxarm.geometric_jacobian(robot, q),
        dp_dq=jax.jacfwd(jaxarm.end_effector_position, argnums=1)(robot, q),
        R=jaxarm.end_effector_pose(robot, q)[:3, :3],
        qdd=qdd,
        tau_back=jaxarm.inverse_dynamics(robot, q, qd, qdd),
    )


_batched_quantities = jax.jit(jax.vmap(_quantities, in_axes=(None, 0, 0, 0)))
_batched_potential = jax.jit(jax.vmap(jaxarm.potential_energy, in_axes=(None, 0)))
_batched_pose = jax.jit(jax.vmap(jaxarm.end_effector_pose, in_axes=(None, 0)))


@pytest.fixture(scope="module", params=PHYSICAL)
def evaluated(request):
    robot = _with_friction(jaxarm.load_robot(request.param))
    q, qd, tau = _random_state(robot, N_POINTS, seed=7)
    out = {k: np.asarray(v) for k, v in _batched_quantities(robot, q, qd, tau).items()}
    return request.param, robot, np.asarray(q), np.asarray(qd), np.asarray(tau), out


def _assert_close(name, field, actual, expected, rtol=_RTOL):
    scale = max(float(np.abs(expected).max()), 1e-12)
    err = float(np.abs(actual - expected).max())
    assert err <= rtol * scale, f"{name}: {field} differs by {err:.3g} (scale {scale:.3g}, rtol {rtol})"


def test_mass_matrix_symmetric_positive_definite(evaluated):
    name, _, _, _, _, out = evaluated
    D = out["D"]
    _assert_close(name, "D - D^T", D, np.swapaxes(D, 1, 2))
    eig = np.linalg.eigvalsh(0.5 * (D + np.swapaxes(D, 1, 2)))
    # Positive definite with margin: the smallest eigenvalue is far above round-off of the largest.
    assert np.all(eig[:, 0] > 1e-8 * eig[:, -1]), f"{name}: eigenvalues of D {eig}"


def test_d_dot_minus_2c_is_skew_symmetric(evaluated):
    name, _, _, _, _, out = evaluated
    N = out["D_dot"] - 2.0 * out["C"]
    scale = np.abs(out["D_dot"]).max() + np.abs(out["C"]).max()
    err = np.abs(N + np.swapaxes(N, 1, 2)).max()
    assert err <= _RTOL * scale, f"{name}: |N + N^T| = {err:.3g} (scale {scale:.3g})"
    # The check has teeth: C is not itself skew and D_dot is not zero at these points.
    assert np.abs(out["D_dot"]).max() > 1e-6 * scale


def test_inverse_of_forward_dynamics_is_identity_with_friction(evaluated):
    name, robot, _, qd, tau, out = evaluated
    assert np.all(np.asarray(robot.coulomb) > 0) and np.all(np.asarray(robot.viscous) > 0)
    _assert_close(name, "inverse_dynamics(forward_dynamics(tau))", out["tau_back"], tau)


def test_forward_dynamics_solves_the_equation_of_motion(evaluated):
    """D qdd + C qd + g + friction == tau, assembled here from the parts (not via inverse_dynamics)."""
    name, robot, _, qd, tau, out = evaluated
    friction = np.asarray(robot.viscous) * qd + np.asarray(robot.coulomb) * np.tanh(qd / float(robot.coulomb_velocity))
    lhs = np.einsum("bij,bj->bi", out["D"], out["qdd"]) + np.einsum("bij,bj->bi", out["C"], qd) + out["g"] + friction
    _assert_close(name, "D qdd + C qd + g + friction", lhs, tau)


def test_gravity_is_gradient_of_potential(evaluated):
    name, robot, q, _, _, out = evaluated
    _assert_close(name, "g vs jax.grad(V)", out["g"], out["grad_V"])
    # Independent of AD: central differences of V.
    h = 1e-6
    eye = np.eye(robot.dof)
    fd = np.stack([
        (np.asarray(_batched_potential(robot, jnp.asarray(q + h * eye[k])))
         - np.asarray(_batched_potential(robot, jnp.asarray(q - h * eye[k])))) / (2 * h)
        for k in range(robot.dof)
    ], axis=-1)
    _assert_close(name, "g vs finite differences of V", out["g"], fd, rtol=1e-7)


def test_coriolis_force_matches_christoffel_form(evaluated):
    name, _, _, qd, _, out = evaluated
    _assert_close(name, "coriolis_force vs coriolis_matrix @ qd", out["C_qd"],
                  np.einsum("bij,bj->bi", out["C"], qd))


def test_kinetic_energy_is_quadratic_form_of_mass_matrix(evaluated):
    name, _, _, qd, _, out = evaluated
    _assert_close(name, "T vs 1/2 qd^T D qd", out["T"], 0.5 * np.einsum("bi,bij,bj->b", qd, out["D"], qd))


def test_geometric_jacobian_linear_rows_are_position_derivative(evaluated):
    name, _, _, _, _, out = evaluated
    _assert_close(name, "J[:3] vs jacfwd(end_effector_position)", out["J"][:, :3, :], out["dp_dq"])


def test_geometric_jacobian_angular_rows_match_finite_differences(evaluated):
    """omega = vee(R_dot R^T) with R_dot from central differences along qd."""
    name, robot, q, qd, _, out = evaluated
    h = 1e-6
    r_plus = np.asarray(_batched_pose(robot, jnp.asarray(q + h * qd)))[:, :3, :3]
    r_minus = np.asarray(_batched_pose(robot, jnp.asarray(q - h * qd)))[:, :3, :3]
    skew = np.einsum("bij,bkj->bik", (r_plus - r_minus) / (2 * h), out["R"])
    omega = np.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], axis=-1)
    _assert_close(name, "J[3:] qd vs vee(R_dot R^T)", np.einsum("bij,bj->bi", out["J"][:, 3:, :], qd),
                  omega, rtol=1e-7)


# --- energy conservation with an independent integrator -------------------------------


def _rk4_energy_drift(robot, q0, qd0, dt, steps):
    """(b,) max |E(t) - E(0)| [J] along tau = 0 trajectories, by classical RK4 written here in numpy.

    Only the right-hand side (forward dynamics) and T, V come from jaxarm; the batched
    evaluator of the property tests is reused so no further compilation is needed.
    """
    zero_tau = jnp.zeros_like(jnp.asarray(q0))

    def f(q, qd):
        out = _batched_quantities(robot, jnp.asarray(q), jnp.asarray(qd), zero_tau)
        return qd, np.asarray(out["qdd"]), np.asarray(out["T"]) + np.asarray(out["V"])

    q, qd = np.asarray(q0), np.asarray(qd0)
    _, _, e0 = f(q, qd)
    drift = np.zeros_like(e0)
    for step in range(steps + 1):
        k1q, k1v, energy = f(q, qd)  # energy of the current state comes with the first stage
        drift = np.maximum(drift, np.abs(energy - e0))
        if step == steps:
            break
        k2q, k2v, _ = f(q + dt / 2 * k1q, qd + dt / 2 * k1v)
        k3q, k3v, _ = f(q + dt / 2 * k2q, qd + dt / 2 * k2v)
        k4q, k4v, _ = f(q + dt * k3q, qd + dt * k3v)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        qd = qd + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return drift, e0


def test_energy_conserved_and_rk4_error_is_fourth_order(evaluated):
    name, robot, q, qd, _, out = evaluated
    robot = robot.replace(viscous=0.0 * robot.viscous, coulomb=0.0 * robot.coulomb)
    duration, dt = 0.4, 0.01
    drifts = []
    for k in range(3):  # dt, dt/2, dt/4
        drift, e0 = _rk4_energy_drift(robot, q, qd, dt / 2**k, int(round(duration / dt)) * 2**k)
        drifts.append(drift)
    scale = np.abs(e0) + out["T"] + 1.0  # [J]
    # Conserved: at the finest step the drift is a tiny fraction of the energy scale.
    assert np.all(drifts[-1] < 1e-6 * scale), f"{name}: energy drift {drifts[-1]} (scale {scale})"
    # Global RK4 error is C dt^4 (1 + O(dt)): halving dt divides it by ~16. The O(dt) correction
    # and the drift being a max over the trajectories move the ratio by a few units, so accept
    # 12-20; a 2nd- or 3rd-order error (wrong C or g) would give ~4 or ~8, a 5th-order one ~32.
    worst = [float(d.max()) for d in drifts]
    ratios = [worst[i] / worst[i + 1] for i in range(2)]
    print(f"{name}: max energy drift {worst} J, ratios {ratios}")
    assert all(12.0 <= r <= 20.0 for r in ratios), f"{name}: drifts {worst}, ratios {ratios}"


# --- the seed reproduction model --------------------------------------------------------


@pytest.fixture(scope="module")
def seed_robot():
    with pytest.warns(jaxarm.SingularMassMatrixWarning, match="joint 4"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", jaxarm.PhysicalConsistencyWarning)  # point-mass links
            robot = jaxarm.load_robot("rrpr_seed")
    return robot


def test_seed_model_evaluates_d_c_g(seed_robot):
    q, qd, _ = _random_state(seed_robot, 4, seed=11)
    batched = jax.jit(jax.vmap(
        lambda q_, qd_: (jaxarm.mass_matrix(seed_robot, q_), jaxarm.coriolis_matrix(seed_robot, q_, qd_),
                         jaxarm.gravity_vector(seed_robot, q_)),
    ))
    D, C, g = (np.asarray(x) for x in batched(q, qd))
    assert D.shape == (4, 4, 4) and C.shape == (4, 4, 4) and g.shape == (4, 4)
    assert np.all(np.isfinite(D)) and np.all(np.isfinite(C)) and np.all(np.isfinite(g))
    # The singularity is the one the warning names: joint 4's row and column of D vanish.
    assert np.abs(D[:, 3, :]).max() <= 1e-12 * np.abs(D).max()
    assert seed_robot.singular_joints == (3,)


def test_seed_model_forward_dynamics_refuses(seed_robot):
    q = jnp.asarray(jaxarm.sample_configurations(seed_robot, 1)[0])
    with pytest.raises(jaxarm.SingularMassMatrixError, match="joint 4"):
        jaxarm.forward_dynamics(seed_robot, q, jnp.zeros(4), jnp.zeros(4))
    with pytest.raises(jaxarm.SingularMassMatrixError, match="joint 4"):
        jax.jit(jaxarm.forward_dynamics)(seed_robot, q, jnp.zeros(4), jnp.zeros(4))
