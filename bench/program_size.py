"""Size of the programs JAX traces for the reference dynamics and for a gradient through the simulator.

``python bench/program_size.py [MODEL ...]`` (default: rrpr so101 panda ur5e)

Counts the jaxpr equations (nested ones included) of ``forward_kinematics``, ``mass_matrix``,
``inverse_dynamics`` and the sysid ``regressor`` at one configuration, and of ``jax.grad`` of the
summed squared final state of a 20-step ``Simulator.rollout`` (batch 8, robot passed as an argument).
Tracing and XLA's compile time grow with these counts (docs/simulator.md, "What gradients cost"); the
counts themselves do not depend on the machine's load. float64, as the test suite traces.
"""

from __future__ import annotations

import argparse

import jax
import jax.extend
import jax.numpy as jnp


def equations(jaxpr) -> int:
    """Equations of ``jaxpr`` and of every jaxpr nested in its equations' parameters."""
    total = 0
    for eqn in jaxpr.eqns:
        total += 1
        for param in eqn.params.values():
            if isinstance(param, jax.extend.core.ClosedJaxpr):
                total += equations(param.jaxpr)
            elif isinstance(param, jax.extend.core.Jaxpr):
                total += equations(param)
    return total


def sizes(name: str) -> dict:
    import jaxarm
    from jaxarm.sysid import regressor

    robot = jaxarm.load_robot(name)
    q = jnp.linspace(0.1, 0.5, robot.dof)
    count = lambda f, *args: equations(jax.make_jaxpr(f)(*args).jaxpr)
    out = {"forward_kinematics": count(jaxarm.forward_kinematics, robot, q),
           "mass_matrix": count(jaxarm.mass_matrix, robot, q),
           "inverse_dynamics": count(jaxarm.inverse_dynamics, robot, q, q, q),
           "regressor": count(regressor, robot, q, q, q)}
    if not robot.singular_joints:
        sim = jaxarm.Simulator(robot, dt=1e-3)
        states = jax.vmap(lambda q0: jaxarm.init_state(robot, q0))(jnp.tile(q, (8, 1)))
        taus = jnp.full((20, 8, robot.dof), 0.1)

        def loss(r, u):
            final, _ = sim.rollout(r, states, u)
            return jnp.sum(final.q ** 2) + jnp.sum(final.qd ** 2)

        out["grad of a 20-step rollout"] = count(jax.grad(loss, argnums=(0, 1)), robot, taus)
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="*", default=["rrpr", "so101", "panda", "ur5e"])
    args = parser.parse_args(argv)
    with jax.enable_x64(True):
        for name in args.models:
            print(name + ": " + ", ".join(f"{k} {v}" for k, v in sizes(name).items()), flush=True)


if __name__ == "__main__":
    main()
