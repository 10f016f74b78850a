"""The one rule for a joint's usable position range (where configurations are sampled or bounded).

A joint's limits ``[q_lower, q_upper]`` may be infinite on either side (a continuous revolute
joint, an unbounded prismatic stroke). Whatever samples joint positions or needs a finite range
(``jaxarm.sample_configurations``, the envs' ``sampling_limits``, the sysid excitation's
``position_range``) uses ``joint_ranges``. With the defaults ``(dl, du)`` = ``[-pi, pi]`` rad
for revolute joints and ``[0, 1]`` m for prismatic joints (``DEFAULT_REVOLUTE_RANGE``,
``DEFAULT_PRISMATIC_RANGE``) it replaces

* an infinite lower side by ``min(dl, min(q_upper, du) - ONE_SIDED_WIDTH)``, then
* an infinite upper side by ``max(du, lower + MIN_WIDTH)`` (``lower`` as replaced above).

Finite limits are kept as they are; there is no margin here (callers that keep away from the
limits, such as ``jaxarm.sysid.fit_to_limits``'s ``margin``, apply it to the returned range).

What that gives:

* a joint unbounded on both sides: the default range, ``[-pi, pi]`` rad (a continuous joint's
  full turn) or ``[0, 1]`` m;
* only the lower side unbounded: from ``dl`` (or ``ONE_SIDED_WIDTH`` below ``q_upper`` where that is
  lower) up to ``q_upper``;
* only the upper side unbounded: up to ``du``, or ``MIN_WIDTH`` above a lower limit beyond it.

The lower-side rule takes ``min``: with ``max`` a revolute joint unbounded on both sides would get
``[pi - 1, pi]`` and a finite ``q_upper`` below ``dl`` an empty range.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["joint_ranges", "DEFAULT_REVOLUTE_RANGE", "DEFAULT_PRISMATIC_RANGE", "ONE_SIDED_WIDTH",
           "MIN_WIDTH"]

DEFAULT_REVOLUTE_RANGE = (-math.pi, math.pi)  # [rad], for a side that is unbounded
DEFAULT_PRISMATIC_RANGE = (0.0, 1.0)  # [m]
ONE_SIDED_WIDTH = 1.0  # [rad | m]: width of the range below the upper bound, for an unbounded lower side
MIN_WIDTH = 1e-3  # [rad | m]: least width above the lower bound, for an unbounded upper side


def joint_ranges(robot, xp=np):
    """(lower, upper), each (n,): ``robot``'s position limits with unbounded sides replaced.

    The rule is the module docstring's.

    Args:
        robot: a ``jaxarm.Robot`` (only ``q_lower``, ``q_upper`` and ``is_revolute`` are read).
        xp: ``numpy`` (default): host float64 arrays, computed in float64 whatever the robot's
            dtype. ``jax.numpy``: jax arrays in the robot's dtype, traceable (the limits may be
            traced, e.g. a robot carried in a jitted env's state).
    """
    if xp is np:
        lower, upper = np.array(robot.q_lower, dtype=float), np.array(robot.q_upper, dtype=float)
    else:
        lower, upper = robot.q_lower, robot.q_upper
    revolute = xp.asarray(robot.is_revolute)
    default_lower = xp.where(revolute, DEFAULT_REVOLUTE_RANGE[0], DEFAULT_PRISMATIC_RANGE[0])
    default_upper = xp.where(revolute, DEFAULT_REVOLUTE_RANGE[1], DEFAULT_PRISMATIC_RANGE[1])
    lower = xp.where(xp.isfinite(lower), lower,
                     xp.minimum(default_lower, xp.minimum(upper, default_upper) - ONE_SIDED_WIDTH))
    upper = xp.where(xp.isfinite(upper), upper, xp.maximum(default_upper, lower + MIN_WIDTH))
    return lower, upper
