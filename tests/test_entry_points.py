"""Every entry point reaches the simulator's program: ``batched_rollout`` equals ``Simulator.rollout``.

``jaxarm.batched_rollout`` of a concrete robot runs the program a ``jaxarm.Simulator`` built for the
same robot compiles (its structure folded): the states are equal (float64, to round-off), and after
the Simulator's call the batched call compiles nothing new. DH arms and an arm with URDF placements
(``so101``, converted from its URDF); rrpr by default, the others ``-m extended``.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import sim, simulator as simulator_module
from tiers import tiered

ARMS = tiered(("rrpr", "puma560", "so101", "panda"), ("rrpr",), marks={"panda": pytest.mark.slow})


@pytest.mark.parametrize("name", ARMS)
def test_batched_rollout_equals_simulator(name):
    robot = jaxarm.load_robot(name)
    batch, steps, dt = 3, 25, 1e-3
    q0 = jnp.asarray(jaxarm.sample_configurations(robot, batch, seed=2))
    states = sim.init_state(robot, q0, 0.2 * jnp.ones_like(q0))
    taus = jnp.asarray(np.random.default_rng(1).normal(size=(steps, batch, robot.dof)))
    final, trajectory = jaxarm.Simulator(robot, dt=dt).rollout(robot, states, taus)
    programs = simulator_module._rollout_fast_math._cache_size()
    final_b, trajectory_b = jaxarm.batched_rollout(robot, states, taus, dt)
    assert simulator_module._rollout_fast_math._cache_size() == programs, "batched_rollout compiled its own program"
    for field in ("q", "qd", "t", "diverged"):
        np.testing.assert_allclose(getattr(final_b, field), getattr(final, field), rtol=0, atol=1e-12,
                                   err_msg=f"{name} final {field}")
        np.testing.assert_allclose(getattr(trajectory_b, field), getattr(trajectory, field), rtol=0, atol=1e-12,
                                   err_msg=f"{name} trajectory {field}")
    assert float(jnp.max(jnp.abs(final.q - states.q))) > 1e-4  # the arms moved
