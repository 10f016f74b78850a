"""``jaxarm/Reach-v1`` and ``jaxarm/ReachGoal-v1`` (issue 30): registered, checked by Gymnasium's and
SB3's env checkers, batched by ``make_vec``; divergence never pays (the reward bound, on an arm that
diverges on its first step); ``jaxarm/Reach-v0`` unchanged (its defaults, and its rewards against the
documented formula on states stepped by ``jaxarm.sim.step`` directly); ``make_params``' errors echo
values cut short.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm.envs import ENV_IDS, core, register_envs
from jaxarm.joint_ranges import joint_ranges
from jaxarm.envs.reach import ENV_KWARGS, ENV_KWARGS_V1, ReachEnvV1, ReachGoalEnvV1

register_envs()

V1, GOAL_V1 = "jaxarm/Reach-v1", "jaxarm/ReachGoal-v1"

# Reach-v0's documented kwargs and defaults (docs/envs.md, "Arguments"), written out here, not read.
V0_DEFAULTS = {
    "action_mode": "torque", "distance_weight": 1.0, "action_weight": 0.01, "success_threshold": 0.05,
    "horizon": 100, "control_hz": 50.0, "substeps": 4, "integrator": "semi_implicit_euler", "q_noise": 0.1,
    "qd_noise": 0.1, "mass_range": (1.0, 1.0), "inertia_range": (1.0, 1.0), "friction_range": (1.0, 1.0),
    "pd_frequency": 10.0, "pd_damping": 1.0, "limit_frequency": 100.0, "dynamics": None,
}


def _planar2_huge_effort():
    """planar2 whose effort limits are absurd (1e300 N m): full torque diverges it on the first step."""
    robot = jaxarm.load_robot("planar2")
    return robot.replace(effort_limit=jnp.full_like(robot.effort_limit, 1e300))


# --- v0 unchanged ---

def test_v0_defaults_are_as_documented_and_v1_adds_only_its_options():
    assert ENV_KWARGS == V0_DEFAULTS
    added = {k: v for k, v in ENV_KWARGS_V1.items() if k not in V0_DEFAULTS}
    changed = {k: v for k, v in ENV_KWARGS_V1.items() if k in V0_DEFAULTS and v != V0_DEFAULTS[k]}
    assert added == {"divergence_penalty": True, "velocity_limits": None, "pd_implicit_damping": True}
    assert changed == {"integrator": "implicitfast"}
    params = gym.make("jaxarm/Reach-v0", robot="planar2").unwrapped.params
    assert not params.divergence_penalty and params.velocity_limits is None and not params.pd_implicit_damping
    with pytest.raises(TypeError, match="unknown keyword argument.*divergence_penalty"):
        gym.make("jaxarm/Reach-v0", robot="planar2", divergence_penalty=True)


@pytest.mark.parametrize("action_mode", ["torque", pytest.param("pd", marks=pytest.mark.extended)])
def test_v0_rewards_follow_the_formula_on_states_stepped_by_sim(action_mode):
    """Reach-v0's rewards for fixed actions: ``-||tip - target|| - 0.01 ||a||^2`` on the states that
    ``jaxarm.sim.step`` gives with v0's options (semi-implicit Euler, 4 x 5 ms, limit frequency 100),
    the PD law written out from its documented form."""
    env = gym.make("jaxarm/Reach-v0", robot="planar2", action_mode=action_mode, horizon=6).unwrapped
    env.reset(seed=3)
    robot, state = env.robot, env.state
    q, qd, target = state.sim.q, state.sim.qd, np.asarray(state.target)
    lo, hi = (np.asarray(x) for x in joint_ranges(robot))
    rng = np.random.default_rng(0)
    sim_state = jaxarm.SimState(q=q, qd=qd, t=state.sim.t, diverged=state.sim.diverged)
    for k in range(6):
        a = rng.uniform(-1.2, 1.2, robot.dof)  # some beyond [-1, 1]: clipped
        ac = np.clip(a, -1, 1)
        if action_mode == "torque":
            tau = ac * np.asarray(robot.effort_limit)
        else:
            qk, qdk = np.asarray(sim_state.q), np.asarray(sim_state.qd)
            d_jj = np.diag(np.asarray(jaxarm.mass_matrix(robot, sim_state.q)))
            q_star = lo + 0.5 * (ac + 1) * (hi - lo)
            tau = d_jj * (100.0 * (q_star - qk) - 20.0 * qdk) + np.asarray(jaxarm.gravity_vector(robot, sim_state.q))
        sim_state = jaxarm.sim.step(robot, sim_state, jnp.asarray(tau), 0.02, integrator="semi_implicit_euler",
                                    substeps=4, limit_frequency=100.0)
        tip = np.asarray(jaxarm.end_effector_position(robot, sim_state.q))
        expected = -np.linalg.norm(tip - target) - 0.01 * np.sum(ac**2)
        _, reward, terminated, truncated, info = env.step(a)
        assert reward == pytest.approx(expected, abs=1e-9)
        assert info["distance"] == pytest.approx(np.linalg.norm(tip - target), abs=1e-9)
        assert not terminated and truncated == (k == 5)


def test_v0_divergence_is_not_penalised_and_v1_is():
    """The same arm diverging on its first step: v0 rewards it as any step (-distance - action cost),
    v1 gives the bound."""
    robot = _planar2_huge_effort()
    rewards = {}
    for env_id in ("jaxarm/Reach-v0", V1):
        env = gym.make(env_id, robot=robot, horizon=20).unwrapped
        env.reset(seed=0)
        _, rewards[env_id], terminated, truncated, info = env.step(np.ones(2))
        assert terminated and info["diverged"] and not truncated
        if env_id == V1:
            worst = -1.0 * env.params.distance_bound - 0.01 * 2
            assert rewards[V1] == pytest.approx(20 * worst, rel=1e-12)
        else:
            assert rewards[env_id] == pytest.approx(-info["distance"] - 0.01 * 2, abs=1e-9)


# --- registration, checkers, make_vec ---

def test_v1_ids_are_registered_for_make_and_make_vec():
    assert {V1, GOAL_V1} <= set(ENV_IDS)
    assert type(gym.make(V1, robot="planar2").unwrapped) is ReachEnvV1
    assert type(gym.make(GOAL_V1, robot="planar2")) is ReachGoalEnvV1  # bare: compute_reward visible
    for env_id, cls in ((V1, "ReachVectorEnvV1"), (GOAL_V1, "ReachGoalVectorEnvV1")):
        venv = gym.make_vec(env_id, num_envs=3, robot="planar2", horizon=4)
        assert type(venv).__name__ == cls and venv.single_env.params.divergence_penalty
        assert venv.single_env.params.integrator == "implicitfast" and venv.single_env.params.pd_implicit_damping is True


@pytest.mark.extended
@pytest.mark.parametrize("env_id", [V1, GOAL_V1])
def test_v1_make_vec_reproduces_single_envs(env_id):
    venv = gym.make_vec(env_id, num_envs=3, robot="planar2", horizon=4)
    venv.reset(seed=5)
    single = gym.make(env_id, robot="planar2", horizon=4).unwrapped
    single.reset(seed=6)  # env 1 of the batch
    actions = np.random.default_rng(1).uniform(-1, 1, (4, 3, 2))
    for a in actions:
        _, rewards, *_ = venv.step(a)
        assert rewards[1] == pytest.approx(single.step(a[1])[1], abs=1e-6)


@pytest.mark.parametrize("env_id", [V1, pytest.param(GOAL_V1, marks=pytest.mark.extended)])
def test_v1_passes_gymnasium_and_sb3_checkers(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning at all: v1 is the latest version
        env = gym.make(env_id, robot="planar2", horizon=10, render_mode="rgb_array")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
        sb3_check_env(env, warn=True)  # as made (the goal env is made bare)


def test_jaxvecenv_builds_through_the_registry():
    from jaxarm.envs.sb3 import JaxVecEnv

    env = JaxVecEnv(2, V1, robot="planar2", horizon=3)
    assert env.single_env.spec.id == V1 and env.batch.params.divergence_penalty
    with pytest.raises(TypeError, match="max_episode_steps"):
        JaxVecEnv(2, V1, robot="planar2", max_episode_steps=3)


# --- the bound ---

def test_reward_bound_for_an_arm_that_diverges_on_its_first_step():
    """v1: an episode whose arm diverges on its first step returns ``horizon * worst``, no more than the
    return of any episode that does not diverge: each of its ``horizon`` rewards is >= ``worst``, checked on
    episodes of the nominal arm under full-effort and random actions, and ``worst`` is a true floor of
    the distance term (tip-target distances of 4000 random configurations and targets stay below it)."""
    horizon = 30
    env = gym.make(V1, robot=_planar2_huge_effort(), horizon=horizon).unwrapped
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.ones(2))
    assert terminated and info["diverged"]
    diverged_return = reward
    worst = float(core.worst_reward(env.params))

    nominal = jaxarm.load_robot("planar2")
    lo, hi = (np.asarray(x) for x in joint_ranges(nominal))
    qs = np.random.default_rng(0).uniform(lo, hi, (8000, 2))
    tips = np.asarray(jax.vmap(lambda q: jaxarm.end_effector_position(nominal, q))(jnp.asarray(qs)))
    distances = np.linalg.norm(tips[:4000] - tips[4000:], axis=1)
    assert distances.max() <= env.params.distance_bound and -distances.max() - 0.02 >= worst

    ok = gym.make(V1, robot=nominal, horizon=horizon).unwrapped
    rng = np.random.default_rng(1)
    returns = []
    for episode, pattern in enumerate(["ones", "minus ones", "uniform", "sign"]):
        ok.reset(seed=10 + episode)
        total, done = 0.0, False
        while not done:
            a = {"ones": np.ones(2), "minus ones": -np.ones(2), "uniform": rng.uniform(-1, 1, 2),
                 "sign": np.sign(rng.uniform(-1, 1, 2))}[pattern]
            _, r, terminated, truncated, info = ok.step(a)
            assert not info["diverged"] and worst <= r <= 0.0
            total += r
            done = terminated or truncated
        returns.append(total)
    assert diverged_return == pytest.approx(horizon * worst) and all(diverged_return <= ret for ret in returns)
    assert horizon * worst <= min(returns)  # the non-diverging worst case bounds them all


def test_core_penalty_on_a_nan_action_and_the_floor():
    """Through the core (the jitted trainers' path): a non-finite action diverges the arm on its first step
    and is rewarded ``horizon * worst``; v0's core gives a finite ordinary reward."""
    robot = jaxarm.load_robot("planar2")
    for penalty in (True,):  # v0's core on a NaN action: tests/test_envs.py
        params = core.make_params(robot, horizon=7, divergence_penalty=penalty)
        _, state = core.reset(jax.random.PRNGKey(0), params)
        _, _, reward, terminated, _, info = jax.jit(core.step)(state, jnp.full((2,), jnp.nan), params)
        assert bool(terminated) and bool(info["diverged"])
        if penalty:
            bound = 2.0 * core.reach_bound(robot)
            assert float(reward) == pytest.approx(7 * (-bound - 0.01 * 2), rel=1e-12)
        else:
            assert -2.0 * core.reach_bound(robot) - 0.02 <= float(reward) < 0


def test_goal_v1_compute_reward_relabels_the_penalty():
    env = gym.make(GOAL_V1, robot=_planar2_huge_effort(), horizon=12)
    obs, _ = env.reset(seed=0)
    obs, reward, terminated, _, info = env.step(np.ones(2))
    assert terminated and info["diverged"]
    worst = -env.params.distance_bound  # dense, action_weight 0 in the goal env
    assert reward == pytest.approx(12 * worst)
    assert env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) == reward
    batch = env.compute_reward(np.stack([obs["achieved_goal"]] * 2), np.stack([obs["desired_goal"]] * 2),
                               np.array([info, {"diverged": False}], dtype=object))
    assert batch[0] == reward and worst <= batch[1] <= 0
    # SB3's HER without copy_info_dict passes empty infos: no penalty, the ordinary reward
    assert worst <= env.compute_reward(obs["achieved_goal"], obs["desired_goal"], {}) <= 0


# --- make_params' messages ---

@pytest.mark.parametrize("name, value, expected", [
    ("mass_range", np.arange(100000.0), "expected [low, high]"),
    ("action_mode", "x" * 100000, "expected one of ['torque', 'pd']"),
    ("action_mode", np.zeros(100000), "expected one of ['torque', 'pd']"),
    ("horizon", list(range(100000)), "expected a positive int"),
    ("pd_frequency", "y" * 100000, "expected a number"),
    ("integrator", ["z"] * 100000, "expected one of"),
    ("divergence_penalty", np.ones(100000), "expected True or False"),
])
def test_make_params_errors_echo_values_cut_short(name, value, expected):
    with pytest.raises(ValueError) as err:
        core.make_params(jaxarm.load_robot("planar2"), **{name: value})
    message = str(err.value)
    assert message.startswith(f"{name}=") and expected in message and len(message) < 400
