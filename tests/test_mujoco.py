"""Cross-check against MuJoCo (an independent rigid-body engine) on the exported MJCF.

MuJoCo computes D with CRBA (``mj_fullM``) and ``C qd + g`` with RNEA (``qfrc_bias``);
we derive both from the Lagrangian by AD, so agreement to round-off checks the
DH -> MJCF frame mapping and our dynamics at once.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import _fast, sim
from jaxarm.mjcf import to_mjcf
from jaxarm.robot import SingularMassMatrixError
from jaxarm.structure import RobotStructure
from tiers import tiered

mujoco = pytest.importorskip("mujoco")

DYNAMICS_TOL = 1e-9  # D and C qd + g, float64
TRAJECTORY_TOL = 1e-8  # 1 s zero-torque trajectory, same integrator, dt = 1e-3 [rad | m]


RIGID_MODELS = ("rrpr", "puma560", "stanford", "panda", "ur5e")
DEFAULT_SUITE_MODELS = ("rrpr", "panda")  # the seed arm and a 7-DOF real arm; the rest: -m extended


def _crba_rnea(model, data, q, qd):
    """MuJoCo's D (``mj_fullM``) and ``C qd + g`` (``qfrc_bias``) at (q, qd)."""
    data.qpos[:], data.qvel[:] = q, qd
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return full, data.qfrc_bias.copy()


def _load(name, coulomb=True):
    robot = jaxarm.load_robot(name)
    if not coulomb:
        robot = robot.replace(coulomb=jnp.zeros(robot.dof))
    model = mujoco.MjModel.from_xml_string(to_mjcf(robot, timestep=1e-3, integrator="Euler", mass_floor=1e-12))
    return robot, model


@pytest.mark.parametrize("name", tiered(RIGID_MODELS, DEFAULT_SUITE_MODELS))
def test_mass_matrix_and_bias_match_mujoco(name):
    robot, model = _load(name)
    data = mujoco.MjData(model)
    assert model.nv == robot.dof
    rng = np.random.default_rng(0)
    mass_matrix = jax.jit(jaxarm.mass_matrix)
    bias = jax.jit(jaxarm.bias_force)
    for q in jaxarm.sample_configurations(robot, 5, seed=1):
        qd = rng.normal(size=robot.dof)
        full, qfrc_bias = _crba_rnea(model, data, q, qd)
        np.testing.assert_allclose(np.asarray(mass_matrix(robot, q)), full, rtol=0, atol=DYNAMICS_TOL,
                                   err_msg=f"{name}: D vs mj_fullM at q={q}")
        np.testing.assert_allclose(np.asarray(bias(robot, q, qd)), qfrc_bias, rtol=0, atol=DYNAMICS_TOL,
                                   err_msg=f"{name}: C qd + g vs qfrc_bias at q={q}, qd={qd}")


@pytest.mark.parametrize("name", tiered(RIGID_MODELS + ("so101",), DEFAULT_SUITE_MODELS))
def test_simulator_row_path_matches_mujoco(name):
    """The equations the Simulator steps (``jaxarm._fast``, default formulation, the robot's
    structure folded as ``Simulator(robot)`` folds it) against CRBA (``mj_fullM``) and RNEA
    (``qfrc_bias``) on every rigid bundled arm, 7-DOF panda included."""
    robot, model = _load(name)
    data = mujoco.MjData(model)
    structure = RobotStructure.of(robot)
    rows = lambda x: tuple(x[j] for j in range(robot.dof))

    @jax.jit
    def terms(r, q, qd):
        D, bias = _fast.dynamics_rows(structure.view(r), rows(q), rows(qd))
        stack = lambda xs: jnp.stack([jnp.broadcast_to(jnp.asarray(x, q.dtype), ()) for x in xs])
        return jnp.stack([stack(row) for row in D]), stack(bias)

    rng = np.random.default_rng(2)
    for q in jaxarm.sample_configurations(robot, 5, seed=4):
        qd = rng.normal(size=robot.dof)
        full, qfrc_bias = _crba_rnea(model, data, q, qd)
        D, bias = terms(robot, jnp.asarray(q), jnp.asarray(qd))
        np.testing.assert_allclose(np.asarray(D), full, rtol=0, atol=DYNAMICS_TOL, err_msg=f"{name}: row D")
        np.testing.assert_allclose(np.asarray(bias), qfrc_bias, rtol=0, atol=DYNAMICS_TOL,
                                   err_msg=f"{name}: row C qd + g ({_fast.FORMULATION})")


@pytest.mark.parametrize("name", tiered(RIGID_MODELS, DEFAULT_SUITE_MODELS))
def test_zero_torque_trajectory_matches_mujoco_euler(name):
    """1 s of free motion, MuJoCo ``Euler`` (eulerdamp off) vs our semi-implicit Euler.

    Both take ``qd += dt qdd; q += dt qd``. Joint limits are off in both (MuJoCo's are solver
    constraints, ours a spring-damper) and Coulomb friction is zero (``frictionloss`` is not
    our tanh); viscous damping stays on, explicit in both because eulerdamp is disabled.
    """
    robot, model = _load(name, coulomb=False)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
    free = robot.without_limits()
    data = mujoco.MjData(model)
    q0 = jaxarm.sample_configurations(robot, 1, seed=3)[0]
    qd0 = 0.5 * np.random.default_rng(3).normal(size=robot.dof)
    data.qpos[:], data.qvel[:] = q0, qd0
    steps = 1000
    reference = np.zeros((steps, robot.dof))
    for k in range(steps):
        mujoco.mj_step(model, data)
        reference[k] = data.qpos
    _, traj = jax.jit(lambda s: sim.rollout(free, s, jnp.zeros((steps, robot.dof)), 1e-3))(
        sim.init_state(free, jnp.asarray(q0), jnp.asarray(qd0)))
    assert float(np.max(np.abs(reference - q0[None]))) > 1e-2, "the arm should move in 1 s"
    np.testing.assert_allclose(np.asarray(traj.q), reference, rtol=0, atol=TRAJECTORY_TOL)


def test_implicit_damping_differs_when_eulerdamp_on():
    """With MuJoCo's default eulerdamp the damping is implicit: a visible, O(dt) difference."""
    robot = jaxarm.load_robot("rrpr").replace(coulomb=jnp.zeros(4), viscous=jnp.full(4, 5.0))
    finals = []
    for eulerdamp in (False, True):
        model = mujoco.MjModel.from_xml_string(to_mjcf(robot, eulerdamp=eulerdamp))
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
        data = mujoco.MjData(model)
        data.qpos[:] = [0.1, 0.5, 0.45, 0.0]
        data.qvel[:] = [2.0, -1.0, 0.3, 3.0]
        for _ in range(200):
            mujoco.mj_step(model, data)
        finals.append(data.qvel.copy())
    assert np.max(np.abs(finals[0] - finals[1])) > 1e-4


def test_export_refuses_telescoping_and_singular_models():
    with pytest.warns(Warning):
        seed = jaxarm.load_robot("rrpr_seed")
    with pytest.raises(ValueError, match="link 3"):
        to_mjcf(seed)
    rigid_singular = seed.replace(telescoping=(False,) * 4)
    with pytest.raises(SingularMassMatrixError, match="joint 4"):
        to_mjcf(rigid_singular)


def test_zero_principal_moment_needs_floor():
    planar = jaxarm.load_robot("planar2")
    with pytest.raises(ValueError, match="link 1 inertia"):
        to_mjcf(planar)
    model = mujoco.MjModel.from_xml_string(to_mjcf(planar, inertia_floor=1e-9))
    data = mujoco.MjData(model)
    data.qpos[:] = [0.3, -0.7]
    mujoco.mj_forward(model, data)
    full = np.zeros((2, 2))
    mujoco.mj_fullM(model, data, full)
    np.testing.assert_allclose(full, jaxarm.mass_matrix(planar, jnp.array([0.3, -0.7])), atol=1e-8)
