"""Shard a batch of arms across devices with ``jax.sharding`` (one mesh axis, ``"batch"``).

Each arm is independent, so the simulator is embarrassingly parallel: put the leading
batch axis of states (and of per-arm robots, if any) on a 1-D device mesh and let XLA's
SPMD partitioner split the vmapped rollout; no collective is needed and the results are
bit-identical to one device. The same code runs over several processes (hosts): call
``jax.distributed.initialize()`` on every process first, then ``batch_mesh()`` spans
``jax.devices()`` of all of them, every process calls ``sharded_rollout`` with the same (whole)
inputs, computes the rows of its own devices, and ``to_host`` gathers the result
(tests/test_multiprocess.py; docs/scaling.md).

Reference: JAX "Distributed arrays and automatic parallelization",
https://docs.jax.dev/en/latest/notebooks/Distributed_arrays_and_automatic_parallelization.html
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxarm import sim
from jaxarm.robot import Robot

__all__ = ["BATCH_AXIS", "batch_mesh", "batch_sharding", "shard_batch", "sharded_rollout", "place", "to_host"]

BATCH_AXIS = "batch"


def batch_mesh(devices=None) -> Mesh:
    """A 1-D ``Mesh`` named ``"batch"`` over ``devices`` (default: all of ``jax.devices()``)."""
    devices = jax.devices() if devices is None else list(devices)
    return Mesh(np.asarray(devices), (BATCH_AXIS,))


def batch_sharding(mesh: Mesh, axis: int = 0) -> NamedSharding:
    """Split array axis ``axis`` over the mesh's ``"batch"`` axis; other axes replicated."""
    return NamedSharding(mesh, PartitionSpec(*([None] * axis), BATCH_AXIS))


def _check_divisible(tree, mesh, axis, what):
    count = mesh.shape[BATCH_AXIS]
    for leaf in jax.tree.leaves(tree):
        if np.ndim(leaf) <= axis or np.shape(leaf)[axis] % count:
            raise ValueError(
                f"{what}: a leaf of shape {np.shape(leaf)} cannot be split on axis {axis} over "
                f"{count} devices; expected that axis to be a multiple of {count} (pad the batch)")


def shard_batch(tree, mesh: Mesh, axis: int = 0):
    """``jax.device_put`` every leaf of ``tree`` split along ``axis`` over the mesh."""
    _check_divisible(tree, mesh, axis, "shard_batch")
    return jax.device_put(tree, batch_sharding(mesh, axis))


def place(tree, shardings):
    """Global arrays from host values that every process holds whole: leaf ``x`` becomes an array
    with sharding ``s`` (``shardings`` a matching pytree, or one sharding for every leaf) whose shards
    on this process's devices are cut from ``x``.

    ``jax.make_array_from_callback`` builds them, so nothing is sent between processes; in one
    process it is ``jax.device_put``.
    """
    if not isinstance(shardings, jax.sharding.Sharding):
        return jax.tree.map(lambda x, s: _place_leaf(x, s), tree, shardings)
    return jax.tree.map(lambda x: _place_leaf(x, shardings), tree)


def _place_leaf(x, sharding):
    if sharding.is_fully_addressable:
        return jax.device_put(x, sharding)
    host = np.asarray(x)
    return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])


def to_host(tree):
    """Every leaf as a numpy array of its global shape, on every process.

    Arrays split over other processes' devices are gathered (``process_allgather``, a collective:
    every process must call ``to_host`` at the same point); arrays this process holds whole
    (one process, or replicated) are copied without communication.
    """
    from jax.experimental import multihost_utils

    def leaf(x):
        if not isinstance(x, jax.Array) or x.is_fully_addressable:
            return np.asarray(jax.device_get(x))
        if x.is_fully_replicated:
            return np.asarray(x.addressable_data(0))
        return np.asarray(multihost_utils.process_allgather(x, tiled=True))

    return jax.tree.map(leaf, tree)


def sharded_rollout(robot: Robot, states: sim.SimState, taus: jax.Array, dt: float, mesh: Mesh, *,
                    per_arm_robot: bool = False, simulator=None, keep_trajectory: bool = True, **options):
    """Open-loop rollout of a batch of arms split across the mesh: ``batched_rollout`` on sharded inputs.

    The inputs are placed on the mesh (states and torques split on their batch axis, the robot
    replicated or, per arm, split) and the simulator's one jitted program runs on them; XLA's SPMD
    partitioner splits it along the batch and the outputs stay split. The program is jitted once at
    module level, so a second call with the same shapes and mesh reuses it (tested: no retrace).

    Args:
        robot: one model for every arm, or (``per_arm_robot=True``) a robot whose array
            fields carry a leading (B,) axis (e.g. domain randomisation).
        states: ``SimState`` with leading (B,) axis; B a multiple of the device count.
        taus: (T, B, n) efforts.
        dt: step length [s].
        mesh: from ``batch_mesh``.
        simulator: a ``jaxarm.Simulator`` to run (e.g. one specialised on the robot's structure);
            default: ``batched_rollout``'s (nothing folded), built from ``options``.
        keep_trajectory: as for ``batched_rollout``.
        **options: ``integrator``, ``substeps``, ``limit_frequency``, ``limit_damping_ratio``,
            ``dynamics`` (only without ``simulator``).

    Returns:
        (final_states, trajectory) as ``batched_rollout``: q, qd (B, n) / (B, T, n), t, diverged (B,) /
        (B, T), split on the batch axis (axis 0). Over several processes each holds the rows of its
        own devices; ``to_host`` gathers them.
    """
    from jaxarm.simulator import Simulator

    robot_axis = 0 if per_arm_robot else None
    if simulator is None:
        simulator = Simulator(robot, specialise=False, _robot_axis=robot_axis, _caller="sharded_rollout", **options)
    elif options:
        raise ValueError(f"sharded_rollout: options {sorted(options)} are the simulator's; pass them to "
                         "jaxarm.Simulator, not here, when simulator= is given")
    states = shard_batch(states, mesh)
    taus = shard_batch(taus, mesh, axis=1)
    robot = shard_batch(robot, mesh) if per_arm_robot else jax.device_put(robot, NamedSharding(mesh, PartitionSpec()))
    return simulator.rollout(robot, states, taus, dt, robot_axis=robot_axis, keep_trajectory=keep_trajectory,
                             _caller="sharded_rollout")
