"""The users' dtype: every bundled model in float32 (JAX's default), in a process without x64.

The suite runs in float64 (``conftest.py``); the library's default for users is float32, and that gap
once hid an export MuJoCo refused (PUMA 560 link 3's moments meet the triangle inequality with
equality; float32 round-off broke it). This file runs one subprocess with x64 off that, for every
bundled model, loads it, checks the dtype, evaluates D, C qd + g and forward dynamics, runs a short
rollout, exports the MJCF and reloads it in MuJoCo (D against ``mj_fullM``), and evaluates the sysid
regressor (``Y theta == inverse_dynamics``). The small arms also get an env reset/step.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("mujoco")

# float32 tolerances, relative to the largest entry compared (eps32 = 1.2e-7; AD chains of a 7-DOF arm
# lose a few hundred ulps in the worst entry)
MUJOCO_D_RTOL = 1e-4       # our float32 D vs MuJoCo's float64 mj_fullM of the float32-exported model
REGRESSOR_RTOL = 1e-4      # Y theta vs inverse_dynamics, both float32

_SCRIPT = textwrap.dedent(r'''
    import json, sys, warnings
    import jax, jax.numpy as jnp, numpy as np, mujoco
    import jaxarm
    from jaxarm.sysid import regressor, robot_to_theta
    assert not jax.config.jax_enable_x64
    out = {}
    for name in jaxarm.list_robots():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            robot = jaxarm.load_robot(name)
        row = {"dtype": str(robot.mass.dtype), "dof": robot.dof}
        rng = np.random.default_rng(0)
        q = jnp.asarray(jaxarm.sample_configurations(robot, 1, seed=2)[0], jnp.float32)
        qd = jnp.asarray(rng.normal(size=robot.dof) * 0.3, jnp.float32)
        qdd = jnp.asarray(rng.normal(size=robot.dof), jnp.float32)
        # one program per model: three took 6.2 s on planar2 and 10.9 s on panda, one 3.1 s and 10.1 s
        D, Y, tau = jax.jit(lambda r, q, qd, qdd: (jaxarm.mass_matrix(r, q), regressor(r, q, qd, qdd),
                                                   jaxarm.inverse_dynamics(r, q, qd, qdd)))(robot, q, qd, qdd)
        D = np.asarray(D)
        row["D_dtype"] = str(D.dtype)
        row["regressor_err"] = float(jnp.max(jnp.abs(Y @ robot_to_theta(robot) - tau)) / jnp.max(jnp.abs(tau)))
        if not robot.singular_joints:
            state = jaxarm.init_state(robot, q)
            final, _ = jax.jit(lambda s, u: jaxarm.rollout(robot, s, u, 1e-3))(state, jnp.zeros((20, robot.dof), jnp.float32))
            row["rollout_finite"] = bool(jnp.all(jnp.isfinite(final.q))) and not bool(final.diverged)
            row["rollout_dtype"] = str(final.q.dtype)
        if robot.is_rigid and not robot.singular_joints:
            model = mujoco.MjModel.from_xml_string(jaxarm.to_mjcf(robot, mass_floor=1e-9, inertia_floor=1e-9))
            data = mujoco.MjData(model)
            data.qpos[:] = np.asarray(q, np.float64)
            mujoco.mj_forward(model, data)
            full = np.zeros((model.nv, model.nv))
            mujoco.mj_fullM(model, data, full)
            row["mujoco_D_err"] = float(np.max(np.abs(full - D)) / np.max(np.abs(full)))
        if robot.dof <= 4 and not robot.singular_joints:
            import gymnasium as gym
            env = gym.make("jaxarm/Reach-v0", robot=name)
            obs, _ = env.reset(seed=0)
            obs, reward, *_ = env.step(env.action_space.sample())
            row["env_obs_dtype"] = str(obs.dtype)
            row["env_finite"] = bool(np.all(np.isfinite(obs))) and bool(np.isfinite(reward))
        out[name] = row
    print("RESULT" + json.dumps(out))
''')


@pytest.fixture(scope="module")
def float32_results():
    env = dict(os.environ, JAX_ENABLE_X64="0")
    run = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, env=env, timeout=1800)
    assert run.returncode == 0, run.stderr[-4000:]
    line = next(l for l in run.stdout.splitlines() if l.startswith("RESULT"))
    return json.loads(line[len("RESULT"):])


def test_every_bundled_model_in_float32(float32_results):
    import jaxarm

    assert sorted(float32_results) == jaxarm.list_robots()
    for name, row in float32_results.items():
        assert row["dtype"] == "float32" and row["D_dtype"] == "float32", (name, row)
        assert row["regressor_err"] < REGRESSOR_RTOL, (name, row)
        if "rollout_finite" in row:
            assert row["rollout_finite"] and row["rollout_dtype"] == "float32", (name, row)


def test_every_rigid_bundled_model_exports_to_mujoco_in_float32(float32_results):
    exported = {name: row for name, row in float32_results.items() if "mujoco_D_err" in row}
    assert {"puma560", "panda", "ur5e", "so101", "rrpr", "stanford", "planar2"} <= set(exported)
    for name, row in exported.items():
        assert row["mujoco_D_err"] < MUJOCO_D_RTOL, (name, row)


def test_small_arms_env_step_in_float32(float32_results):
    stepped = {name: row for name, row in float32_results.items() if "env_finite" in row}
    assert {"rrpr", "planar2"} <= set(stepped)
    for name, row in stepped.items():
        assert row["env_finite"] and row["env_obs_dtype"] == "float32", (name, row)
