"""The two orders in which jaxarm writes a symmetric 3x3 inertia as 6 numbers, and one conversion.

An order is a tuple of six entry names, each two axis letters naming the entry ``I[row, col]``
of the upper triangle (``"xy"`` is ``I[0, 1]`` = ``I[1, 0]``):

* ``YAML_INERTIA_ORDER`` = ``("xx", "yy", "zz", "xy", "xz", "yz")``: moments first, then
  products. The robot YAML schema's 6-number ``inertia`` / ``inertia_per_q2``
  (``[ixx, iyy, izz, ixy, ixz, iyz]``, ``docs/robot-yaml.md``), which is also the order of URDF's
  ``<inertia>`` attributes and MuJoCo's ``fullinertia`` (``jaxarm.to_mjcf``).
* ``REGRESSOR_INERTIA_ORDER`` = ``("xx", "xy", "yy", "xz", "yz", "zz")``: the upper triangle
  column by column. Entries 5..10 of each link's standard parameters in system identification,
  ``[m, mx, my, mz, XX, XY, YY, XZ, YZ, ZZ]`` (Atkeson, An & Hollerbach 1986; Khalil & Dombre
  2002; Pinocchio's ``Inertia::toDynamicParameters``), named by
  ``jaxarm.sysid.LINK_PARAMETER_NAMES[4:]`` (the upper-cased names).

Neither order can change: saved YAML models and MJCF files use the first, the regressor's
parameter vector (and saved fits) the second. Code that packs or unpacks an inertia calls
``inertia6_from_matrix`` / ``inertia_matrix_from6`` with one of them instead of indexing by hand.
Both work on numpy arrays (host) and on jax arrays (traceable, differentiable) and only copy
entries, so values are exact.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["YAML_INERTIA_ORDER", "REGRESSOR_INERTIA_ORDER", "inertia6_from_matrix", "inertia_matrix_from6"]

YAML_INERTIA_ORDER = ("xx", "yy", "zz", "xy", "xz", "yz")
REGRESSOR_INERTIA_ORDER = ("xx", "xy", "yy", "xz", "yz", "zz")

_AXIS = {"x": 0, "y": 1, "z": 2}


@functools.lru_cache(maxsize=None)
def _pairs(order: tuple[str, ...]) -> tuple[tuple[int, int], ...]:
    """(row, col), row <= col, of each of the six names; checks that they name each entry once."""
    pairs = []
    for name in order:
        if not isinstance(name, str) or len(name) != 2 or any(c not in _AXIS for c in name):
            raise ValueError(f"inertia order {order!r}: entry {name!r} is not two of the letters x, y, z")
        pairs.append(tuple(sorted((_AXIS[name[0]], _AXIS[name[1]]))))
    if len(order) != 6 or len(set(pairs)) != 6:
        raise ValueError(f"inertia order {order!r}: expected each of the 6 entries xx, yy, zz, xy, xz, yz once")
    return tuple(pairs)


def _array_module(x):
    """(x as an array, its module): jax arrays (tracers too) stay jax, anything else is numpy."""
    return (x, jnp) if isinstance(x, jax.Array) else (np.asarray(x), np)


def inertia6_from_matrix(matrix, order):
    """(..., 3, 3) symmetric inertia -> (..., 6) entries in ``order`` (the upper triangle is read).

    Args:
        matrix: numpy or jax array (a jax array, possibly traced, gives a jax array).
        order: ``YAML_INERTIA_ORDER`` or ``REGRESSOR_INERTIA_ORDER`` (module docstring).
    """
    matrix, xp = _array_module(matrix)
    return xp.stack([matrix[..., r, c] for r, c in _pairs(tuple(order))], axis=-1)


def inertia_matrix_from6(six, order):
    """(..., 6) entries in ``order`` -> (..., 3, 3) symmetric inertia; inverse of ``inertia6_from_matrix``."""
    six, xp = _array_module(six)
    where = {pair: k for k, pair in enumerate(_pairs(tuple(order)))}
    entry = lambda r, c: six[..., where[(min(r, c), max(r, c))]]
    return xp.stack([xp.stack([entry(r, c) for c in range(3)], axis=-1) for r in range(3)], axis=-2)
