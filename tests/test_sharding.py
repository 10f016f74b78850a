"""Sharded == unsharded: a batch split over 2 (forced host) CPU devices gives the same rollout,
in the (B, T) layout of ``batched_rollout``, and a second call does not recompile. In the extended
tier, also per-arm robots and a specialised simulator, sharded.

XLA's device count is fixed when JAX starts, so the checks run in a fresh subprocess with
``XLA_FLAGS=--xla_force_host_platform_device_count=2``.
"""

import os
import subprocess
import sys
import textwrap

import pytest

SETUP = textwrap.dedent("""
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np
    import jaxarm
    from jaxarm import sim, sharding

    assert len(jax.devices()) == 2, jax.devices()
    robot = jaxarm.load_robot("rrpr")
    batch, steps = 6, 30
    q0 = jnp.asarray(jaxarm.sample_configurations(robot, batch, seed=0))
    states = sim.init_state(robot, q0)
    taus = jnp.asarray(np.random.default_rng(0).normal(size=(steps, batch, 4)))
    mesh = sharding.batch_mesh()
""")

SHARDED_EQUALS_SINGLE_DEVICE = textwrap.dedent("""
    final, traj = sharding.sharded_rollout(robot, states, taus, 1e-3, mesh)
    assert traj.q.shape == (batch, steps, 4), traj.q.shape  # (B, T, n) like batched_rollout
    assert len(final.q.sharding.device_set) == 2, final.q.sharding
    assert len(traj.q.sharding.device_set) == 2, traj.q.sharding
    one_device = lambda x: jax.device_put(x, jax.devices()[0])
    ref_final, ref_traj = sim.batched_rollout(robot, one_device(states), one_device(taus), 1e-3)
    np.testing.assert_allclose(np.asarray(final.q), np.asarray(ref_final.q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(traj.qd), np.asarray(ref_traj.qd), rtol=0, atol=1e-12)
    # (batched_rollout itself equals vmap of the reference rollout: tests/test_sim.py)

    # a second call (new values, same shapes and mesh) reuses the compiled program
    from jaxarm import simulator as simulator_module
    compiled = simulator_module._rollout_fast_math._cache_size()
    sharding.sharded_rollout(robot.replace(mass=robot.mass * 1.2), states, 0.5 * taus, 1e-3, mesh)
    assert simulator_module._rollout_fast_math._cache_size() == compiled, "second sharded call recompiled"

    try:
        sharding.shard_batch(sim.init_state(robot, q0[:3]), mesh)
    except ValueError as error:
        assert "multiple of 2" in str(error), error
    else:
        raise AssertionError("an odd batch must be refused")
""")

# each ~3 s of compiling (the sharded program and its single-device reference)
PER_ARM_ROBOTS_AND_SPECIALISED = textwrap.dedent("""
    final, _ = sim.batched_rollout(robot, states, taus, 1e-3, keep_trajectory=False)  # one robot, one device

    # per-arm robots (different masses) sharded with their states
    robots = jax.vmap(lambda s: robot.replace(mass=robot.mass * s))(jnp.linspace(0.5, 2.0, batch))
    final_r, _ = sharding.sharded_rollout(robots, states, taus, 1e-3, mesh, per_arm_robot=True,
                                          keep_trajectory=False)
    ref_r = jax.vmap(lambda r, s, u: sim.rollout(r, s, u, 1e-3)[0], in_axes=(0, 0, 1))(robots, states, taus)
    np.testing.assert_allclose(np.asarray(final_r.qd), np.asarray(ref_r.qd), rtol=0, atol=1e-10)
    assert not np.allclose(np.asarray(final_r.qd), np.asarray(final.qd))

    # a specialised simulator runs sharded too
    specialised = jaxarm.Simulator(robot, dt=1e-3)
    final_s, _ = sharding.sharded_rollout(robot, states, taus, None, mesh, simulator=specialised,
                                          keep_trajectory=False)
    np.testing.assert_allclose(np.asarray(final_s.q), np.asarray(final.q), rtol=0, atol=1e-10)
""")


def _run_on_two_devices(checks):
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2".strip()
    env = dict(os.environ, XLA_FLAGS=flags, JAX_PLATFORMS="cpu")
    script = SETUP + checks + 'print("SHARDING_OK")\n'
    result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0 and "SHARDING_OK" in result.stdout, result.stdout + result.stderr


def test_sharded_rollout_equals_single_device():
    _run_on_two_devices(SHARDED_EQUALS_SINGLE_DEVICE)


@pytest.mark.extended
def test_per_arm_robots_and_a_specialised_simulator_shard():
    _run_on_two_devices(PER_ARM_ROBOTS_AND_SPECIALISED)
