"""A concrete robot and a few step settings as one flat device buffer, and back inside a jit.

A small program's per-call cost from Python is mostly its argument buffers (docs/simulator.md,
"Latency"): the robot's ~30 leaves as one buffer cost one buffer's handling, not thirty.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def pack(robot, settings) -> tuple | None:
    """(buffer, treedef, shapes) of ``robot``'s leaves followed by the floats ``settings``; ``None``
    where the leaves do not share one floating dtype (the caller then takes its general path)."""
    leaves, treedef = jax.tree.flatten(robot)
    dtypes = {jnp.result_type(leaf) for leaf in leaves}
    if len(dtypes) != 1 or not jnp.issubdtype(next(iter(dtypes)), jnp.floating):
        return None
    flat = np.concatenate([np.ravel(np.asarray(leaf)) for leaf in leaves]
                          + [np.asarray([float(s) for s in settings])])
    return jnp.asarray(flat, dtypes.pop()), treedef, tuple(np.shape(leaf) for leaf in leaves)


def unpack(buffer, treedef, shapes, n_settings: int):
    """Inverse of ``pack`` (traced): (robot, settings as a tuple of 0-d arrays)."""
    leaves, start = [], 0
    for shape in shapes:
        size = int(np.prod(shape, dtype=int))
        leaves.append(buffer[start:start + size].reshape(shape))
        start += size
    return jax.tree.unflatten(treedef, leaves), tuple(buffer[start + i] for i in range(n_settings))
