"""The single reach envs: checkers, determinism, observation/reward definitions, PD mode,
randomisation, divergence handling, rendering, bad input, HER reward equality."""

from __future__ import annotations

import dataclasses
import warnings

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm.envs import core, register_envs
from jaxarm.envs.reach import ReachEnv, ReachGoalEnv

register_envs()

REACH, GOAL = "jaxarm/Reach-v0", "jaxarm/ReachGoal-v0"
# Observations leave as float32: compare with float64 references at float32 resolution.
F32_ATOL = 1e-5


def _split(obs, robot):
    """Cut the flat observation along the documented table."""
    r = int(np.sum(robot.is_revolute))
    n = robot.dof
    p = n - r
    sizes = [r, r, p, n, 3, 3, 3]
    return dict(zip(core.OBS_LAYOUT, np.split(np.asarray(obs, dtype=float), np.cumsum(sizes)[:-1])))


def test_register_envs_idempotent():
    register_envs()
    register_envs()
    assert REACH in gym.registry and GOAL in gym.registry
    assert gym.registry[REACH].vector_entry_point == "jaxarm.envs.vector:ReachVectorEnv"


@pytest.mark.parametrize("env_id", [REACH, GOAL])
def test_gymnasium_and_sb3_checkers_pass_without_warnings(env_id, capsys):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning fails the test
        # but Gymnasium's own notice that a v1 of this id exists (its versioning convention)
        warnings.filterwarnings("ignore", message=f".*{env_id} is out of date.*upgrading to version `v1`",
                                category=DeprecationWarning)
        env = gym.make(env_id, render_mode="rgb_array")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
        env.close()


def test_real_arm_env_steps_on_the_fast_path():
    """A real arm from its URDF-generated model (so101, 5 DOF) gets the fast dynamics by default
    (until 2026-12-15 arms above 4 DOF fell back to the reference path) and passes Gymnasium's checker."""
    from gymnasium.utils.env_checker import check_env

    env = gym.make(REACH, robot="so101")
    assert env.unwrapped.params.dynamics == "fast"
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert np.all(np.isfinite(obs)) and np.isfinite(reward) and not info["diverged"]
    env.close()


@pytest.mark.parametrize("action_mode", ["torque", "pd"])
def test_seeded_episodes_reproduce(action_mode):
    actions = np.random.default_rng(0).uniform(-1, 1, (12, 4)).astype(np.float32)

    def run(seed):
        env = gym.make(REACH, action_mode=action_mode)
        out = [env.reset(seed=seed)[0]]
        for i, a in enumerate(actions):
            obs, r, term, trunc, _ = env.step(a)
            out.append(np.append(obs, r))
            if i % 4 == 3:  # unseeded resets continue the seeded key stream
                out.append(env.reset()[0])
        return np.concatenate(out)

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[:20], c[:20])


def test_observation_table_matches_state(rrpr):
    env = ReachEnv(rrpr)
    obs, info = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(3):
        obs, *_ = env.step(env.action_space.sample())
    s = env.state
    q, qd, target = (np.asarray(x, dtype=float) for x in (s.sim.q, s.sim.qd, s.target))
    tip = np.asarray(jaxarm.end_effector_position(rrpr, jnp.asarray(q)))
    parts = _split(obs, rrpr)
    rev = rrpr.is_revolute
    np.testing.assert_allclose(parts["sin_q_revolute"], np.sin(q[rev]), atol=F32_ATOL)
    np.testing.assert_allclose(parts["cos_q_revolute"], np.cos(q[rev]), atol=F32_ATOL)
    np.testing.assert_allclose(parts["q_prismatic"], q[~rev], atol=F32_ATOL)
    # Velocities are clipped into the documented bounds (+-10x the velocity limit).
    low, high = (np.asarray(b, dtype=float) for b in core.observation_bounds(rrpr))
    n_rev = int(rev.sum())
    v = slice(2 * n_rev + int((~rev).sum()), 2 * n_rev + int((~rev).sum()) + rrpr.dof)
    np.testing.assert_allclose(parts["qd"], np.clip(qd, low[v], high[v]), atol=1e-4)
    np.testing.assert_allclose(parts["tip"], tip, atol=F32_ATOL)
    np.testing.assert_allclose(parts["target"], target, atol=F32_ATOL)
    np.testing.assert_allclose(parts["tip_minus_target"], tip - target, atol=F32_ATOL)
    assert obs.dtype == np.float32 and obs.shape == (20,) and env.observation_space.contains(obs)


@pytest.mark.parametrize("name", ["rrpr", "stanford", "planar2"])
def test_observation_slices_follow_the_documented_table(name):
    """``core.observation_slices`` (what the adapters cut goals and distances with) against the
    test's own split of the table (one prismatic joint in rrpr and stanford, none in planar2)."""
    robot = jaxarm.load_robot(name)
    n = core.observation_size(robot)
    flat = np.arange(n, dtype=float)
    expected = _split(flat, robot)
    slices = core.observation_slices(robot)
    assert list(slices) == list(core.OBS_LAYOUT)
    for key, values in expected.items():
        np.testing.assert_array_equal(flat[slices[key]], values, err_msg=key)
    goal = core.goal_observation(flat[None], slices)
    np.testing.assert_array_equal(goal["achieved_goal"][0], expected["tip"])
    np.testing.assert_array_equal(goal["desired_goal"][0], expected["target"])


def test_packed_step_outputs_round_trip(rrpr):
    """``pack_step`` then ``unpack_step`` returns every output by name, booleans as booleans."""
    obs = jnp.arange(4.0)
    info = {"distance": jnp.asarray([0.25, 0.5]), "is_success": jnp.asarray([True, False]),
            "diverged": jnp.asarray([False, True]), "action_cost": jnp.asarray([0.125, 2.0])}
    packed = np.asarray(core.pack_step(jnp.stack([obs, obs + 1]), jnp.asarray([-1.0, -3.0]),
                                       jnp.asarray([False, True]), jnp.asarray([True, False]), info))
    assert packed.shape == (2, 4 + len(core.STEP_OUTPUTS))
    np.testing.assert_array_equal(packed[:, :4], [[0, 1, 2, 3], [1, 2, 3, 4]])
    out = core.unpack_step(packed)
    np.testing.assert_array_equal(out["reward"], [-1.0, -3.0])
    np.testing.assert_array_equal(out["terminated"], [False, True])
    np.testing.assert_array_equal(out["truncated"], [True, False])
    for key, value in info.items():
        np.testing.assert_array_equal(out[key], np.asarray(value), err_msg=key)
        assert out[key].dtype == np.asarray(value).dtype or key in ("distance", "action_cost")


def test_reward_is_negative_distance_minus_action_cost(rrpr):
    env = ReachEnv(rrpr, action_weight=0.3, distance_weight=2.0)
    env.reset(seed=1)
    a = np.array([0.5, -0.2, 0.1, 1.0], np.float32)
    obs, r, *_ , info = env.step(a)
    tip, target = _split(obs, rrpr)["tip"], _split(obs, rrpr)["target"]
    d = np.linalg.norm(tip - target)
    np.testing.assert_allclose(info["distance"], d, atol=1e-5)
    np.testing.assert_allclose(r, -2.0 * d - 0.3 * np.sum(a.astype(float) ** 2), atol=1e-5)
    assert info["is_success"] == (d < 0.05)


def test_targets_are_reachable_on_planar2():
    """planar2: l1 = l2 = 1 m in the x-y plane (Spong 7.4.1), so every target has z = 0 and |p| <= 2."""
    env = ReachEnv("planar2")
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        target = _split(obs, env.robot)["target"]
        assert abs(target[2]) < 1e-6 and np.linalg.norm(target) <= 2.0 + 1e-6


def test_torque_mode_scales_actions_to_effort_limits(rrpr):
    env = ReachEnv(rrpr, action_mode="torque")
    env.reset(seed=2)
    s0 = env.state
    a = np.array([0.3, -0.7, 0.5, -1.0])
    env.step(a.astype(np.float32))
    # Independent path: the simulator driven with the effort the docs promise.
    expected = jax.jit(jaxarm.step, static_argnames=("substeps",))(s0.robot, s0.sim, jnp.asarray(a.astype(np.float32), dtype=float) * rrpr.effort_limit,
                           0.02, substeps=4, limit_frequency=100.0)
    np.testing.assert_allclose(np.asarray(env.state.sim.q), np.asarray(expected.q), rtol=1e-12, atol=1e-12)


def test_pd_mode_holds_still_with_gravity_compensation(rrpr):
    """Commanding the current joints in PD mode keeps the arm still; zero torque lets it fall."""
    lo, hi = (np.asarray(x) for x in core.sampling_limits(rrpr))
    def drift(mode):
        env = ReachEnv(rrpr, action_mode=mode, q_noise=0.0, qd_noise=0.0)
        env.reset(seed=0)
        q0 = np.asarray(env.state.sim.q)
        hold = 2 * (q0 - lo) / (hi - lo) - 1 if mode == "pd" else np.zeros(4)
        for _ in range(25):
            env.step(hold.astype(np.float32))
        return np.max(np.abs(np.asarray(env.state.sim.q) - q0))
    assert drift("pd") < 0.01  # Coulomb friction and the wrist offset leave mm / mrad
    assert drift("torque") > 0.1


def test_pd_effort_of_the_fast_path_equals_the_controllers_law(rrpr):
    """The PD action mode's diag D(q) and g(q) come from the row path (one pass of its kinematics) when
    ``dynamics="fast"``; the effort equals ``controllers.pd_gravity`` with ``inertia_scaled_gains`` of
    ``jaxarm.dynamics`` (what ``dynamics="reference"`` runs) at random states and actions."""
    q = jnp.asarray(jaxarm.sample_configurations(rrpr, 5, seed=3))
    qd = jnp.asarray(np.random.default_rng(3).normal(size=q.shape))
    actions = jnp.asarray(np.random.default_rng(4).uniform(-1, 1, size=q.shape))
    states = jaxarm.init_state(rrpr, q, qd)
    effort = lambda params: jax.jit(jax.vmap(lambda s, a: core.effort(params, s, a)))(states, actions)
    fast = effort(core.make_params(rrpr, action_mode="pd", dynamics="fast"))
    reference = effort(core.make_params(rrpr, action_mode="pd", dynamics="reference"))
    np.testing.assert_allclose(fast, reference, rtol=0, atol=1e-10)  # float64 [N m | N]
    assert np.max(np.abs(np.asarray(reference))) > 1.0  # gravity and feedback terms are not trivially zero
    # Gradients (jax.APG differentiates through the effort) w.r.t. the masses and the state, against
    # central differences.
    params = core.make_params(rrpr, action_mode="pd", dynamics="fast")

    def loss(scale, q_):
        robot = params.robot.replace(mass=params.robot.mass * scale)
        run = lambda s, a: core.effort(dataclasses.replace(params, robot=robot), s, a)
        return jnp.sum(jnp.sin(jax.vmap(run)(jaxarm.init_state(robot, q_, qd), actions)))
    loss = jax.jit(loss)
    scale = jnp.ones(4)
    d_scale, d_q = jax.jit(jax.grad(loss, argnums=(0, 1)))(scale, q)
    eps = 1e-6
    for i in range(4):
        e = jnp.zeros(4).at[i].set(eps)
        np.testing.assert_allclose(d_scale[i], (loss(scale + e, q) - loss(scale - e, q)) / (2 * eps), rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(d_q[1, i], (loss(scale, q.at[1, i].add(eps)) - loss(scale, q.at[1, i].add(-eps)))
                                   / (2 * eps), rtol=1e-6, atol=1e-7)


def test_pd_targets_are_reached(rrpr):
    """The PD law settles at the commanded joints up to the Coulomb friction band.

    Near rest the PD force balances Coulomb friction: |q* - q| ~ f_c / (D_jj w^2) (gravity is
    compensated exactly by the nominal model), w = pd_frequency = 10 rad/s. The smoothed
    Coulomb model (tanh(qd / v_c)) lets joints creep on, so after 1.2 s allow twice the band.
    """
    env = ReachEnv(rrpr, action_mode="pd")
    env.reset(seed=5)
    a = np.array([0.4, -0.3, 0.5, 0.2], np.float32)
    lo, hi = (np.asarray(x) for x in core.sampling_limits(rrpr))
    for _ in range(60):
        env.step(a)
    q = np.asarray(env.state.sim.q)
    q_star = lo + (a.astype(float) + 1) / 2 * (hi - lo)
    dead_band = np.asarray(rrpr.coulomb) / (np.diag(np.asarray(jaxarm.mass_matrix(rrpr, jnp.asarray(q)))) * 100.0)
    assert np.all(np.abs(q - q_star) <= 2.0 * dead_band + 1e-4), (q - q_star, dead_band)
    assert np.max(np.abs(np.asarray(env.state.sim.qd))) < 0.1  # still creeping, slowly


def test_truncation_at_horizon_and_no_termination():
    env = ReachEnv("planar2", horizon=7)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2, np.float32))[2:4] for _ in range(7)]
    assert flags[:-1] == [(False, False)] * 6 and flags[-1] == (False, True)


def test_domain_randomisation_scales_per_episode(rrpr):
    params = core.make_params(rrpr, mass_range=(0.5, 1.5), inertia_range=(0.8, 1.2), friction_range=(0.0 + 0.1, 2.0))
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    _, states = jax.jit(jax.vmap(core.reset, in_axes=(0, None)))(keys, params)  # a vmap over robots, no rebuild
    ratio = np.asarray(states.robot.mass) / np.asarray(rrpr.mass)[None, :]
    assert ratio.min() >= 0.5 and ratio.max() <= 1.5 and ratio.std() > 0.1
    inertia_ratio = np.asarray(states.robot.inertia)[:, 0, 0, 0] / float(rrpr.inertia[0, 0, 0])
    assert inertia_ratio.min() >= 0.8 and inertia_ratio.max() <= 1.2
    # Friction: one factor per episode for viscous and Coulomb alike.
    fv = np.asarray(states.robot.viscous) / np.asarray(rrpr.viscous)[None, :]
    fc = np.asarray(states.robot.coulomb) / np.asarray(rrpr.coulomb)[None, :]
    np.testing.assert_allclose(fv, fc, rtol=1e-12)
    np.testing.assert_allclose(fv, fv[:, :1] * np.ones((1, 4)), rtol=1e-12)
    # The randomised plant is simulated: the same action gives different motions.
    obs, nxt, *_ = jax.jit(jax.vmap(core.step, in_axes=(0, 0, None)))(states, jnp.ones((64, 4)), params)
    assert np.std(np.asarray(nxt.sim.qd)[:, 0]) > 0
    # Off by default: the nominal robot.
    _, s = jax.jit(core.reset)(jax.random.PRNGKey(1), core.make_params(rrpr))
    np.testing.assert_array_equal(np.asarray(s.robot.mass), np.asarray(rrpr.mass))


def test_diverged_state_ends_episode_with_finite_observation(rrpr):
    """A non-finite effort (only reachable through the core) diverges the simulator."""
    params = core.make_params(rrpr)
    obs, state = core.reset(jax.random.PRNGKey(0), params)
    obs, state, reward, terminated, truncated, info = jax.jit(core.step)(state, jnp.full((4,), jnp.nan), params)
    assert bool(terminated) and bool(info["diverged"]) and not bool(truncated)
    assert np.all(np.isfinite(np.asarray(obs))) and np.isfinite(float(reward))


@pytest.mark.parametrize("bad, match", [
    (np.array([np.nan, 0, 0, 0]), "NaN or inf"),
    (np.array([np.inf, 0, 0, 0]), "NaN or inf"),
    (np.zeros(3), r"shape \(3,\); expected \(4,\)"),
    (np.zeros((2, 4)), r"shape \(2, 4\)"),
    ("left", "not numeric"),
])
def test_bad_actions_raise(bad, match):
    env = ReachEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(bad)


def test_bad_construction_raises():
    with pytest.raises(TypeError, match=r"unknown keyword argument\(s\) \['gravity'\]"):
        gym.make(REACH, gravity=3)
    with pytest.raises(ValueError, match="action_mode='joint'"):
        ReachEnv(action_mode="joint")
    with pytest.raises(ValueError, match="horizon=0"):
        ReachEnv(horizon=0)
    with pytest.raises(ValueError, match="mass_range"):
        ReachEnv(mass_range=(1.5, 0.5))
    with pytest.raises(ValueError, match="render_mode='ansi'"):
        ReachEnv(render_mode="ansi")
    with pytest.raises(jaxarm.RobotSpecError, match="unknown robot 'nosuch'"):
        ReachEnv("nosuch")
    with pytest.raises(RuntimeError, match="before reset"):
        ReachEnv().step(np.zeros(4))


def test_robot_argument_forms(tmp_path, rrpr):
    import shutil
    from pathlib import Path

    path = tmp_path / "arm.yaml"
    shutil.copy(Path(jaxarm.__file__).parent / "models" / "planar2.yaml", path)
    for robot in ("planar2", str(path), jaxarm.load_robot("planar2")):
        env = ReachEnv(robot)
        assert env.action_space.shape == (2,) and env.observation_space.shape == (2 * 2 + 2 + 9,)


def test_render_changes_with_q_and_target():
    env = ReachEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame0 = env.render()
    assert frame0.dtype == np.uint8 and frame0.ndim == 3 and frame0.shape[2] == 3
    s = env.state
    env._state = s.__class__(sim=s.sim.__class__(q=s.sim.q + jnp.array([0.8, -0.5, 0.1, 0.0]), qd=s.sim.qd,
                                                  t=s.sim.t, diverged=s.sim.diverged),
                             robot=s.robot, target=s.target, steps=s.steps)
    frame_q = env.render()
    env._state = s.__class__(sim=s.sim, robot=s.robot, target=s.target + jnp.array([0.2, -0.2, 0.1]), steps=s.steps)
    frame_t = env.render()
    env._state = s
    frame_back = env.render()
    assert np.mean(frame0 != frame_q) > 0.001 and np.mean(frame0 != frame_t) > 0.0005
    np.testing.assert_array_equal(frame0, frame_back)  # same state, same picture
    assert env.metadata["render_fps"] == 50 and ReachEnv(control_hz=25).metadata["render_fps"] == 25
    env.close()


def test_goal_env_reward_equals_compute_reward_to_the_bit():
    env = ReachGoalEnv(action_weight=0.05, horizon=10)
    obs, _ = env.reset(seed=0)
    ags, dgs, infos, rewards = [], [], [], []
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        ags.append(obs["achieved_goal"]); dgs.append(obs["desired_goal"]); infos.append(info); rewards.append(r)
        assert r == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
    batch = env.compute_reward(np.array(ags), np.array(dgs), np.array(infos, dtype=object))
    np.testing.assert_array_equal(batch, np.array(rewards))
    # Relabelled goals: the reward is the negative distance minus the stored action cost.
    relabel = env.compute_reward(np.array(ags), np.array(ags[::-1]), np.array(infos, dtype=object))
    d = np.linalg.norm(np.array(ags, dtype=float) - np.array(ags[::-1], dtype=float), axis=1)
    np.testing.assert_allclose(relabel, -d - np.array([i["action_cost"] for i in infos]), rtol=1e-12)
    with pytest.raises(ValueError, match="copy_info_dict=True"):
        env.compute_reward(np.array(ags), np.array(dgs), np.array([{}] * 10, dtype=object))


def test_goal_env_sparse_reward():
    env = ReachGoalEnv(reward_type="sparse")
    obs, _ = env.reset(seed=0)
    obs, r, *_ = env.step(np.zeros(4, np.float32))
    assert r == -1.0  # the start is never within 5 cm of the target at mid-range for this seed
    g = obs["achieved_goal"]
    assert env.compute_reward(g, g, {}) == 0.0
