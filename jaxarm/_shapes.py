"""Trace-time shape checks of the public physics functions (shapes are static under jit and vmap).

One rule: a per-joint argument has shape ``(n,)`` for an ``n``-joint robot; batches go through
``jax.vmap``. The error names the function, the argument, its shape and the expected one.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxarm.errors import ArgumentError


def check_joint_vectors(caller: str, robot, **arrays) -> None:
    """Raise ``ValueError`` unless every array in ``arrays`` has shape ``(robot.dof,)``."""
    n = robot.dof
    for name, value in arrays.items():
        shape = jnp.shape(value)
        if shape != (n,):
            raise ArgumentError(f"{caller}: {name} has shape {shape}; expected ({n},), one entry per joint of robot "
                             f"{robot.name!r} (use jax.vmap for a batch)")


def check_joint_index(caller: str, robot, i) -> None:
    if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < robot.dof:
        raise ArgumentError(f"{caller}: i={i!r}; expected a joint index 0..{robot.dof - 1} (a Python int)")


def check_scalar(caller: str, name: str, value) -> None:
    if jnp.shape(value) != ():
        raise ArgumentError(f"{caller}: {name} has shape {jnp.shape(value)}; expected () (one joint variable)")
