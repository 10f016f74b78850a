"""The one joint-range rule (``jaxarm.joint_ranges``) and the three places that use it."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

import jaxarm
from jaxarm.envs import core
from jaxarm.joint_ranges import joint_ranges
from jaxarm.sysid import position_range


def _with_limits(robot, lower, upper):
    return robot.replace(q_lower=jnp.asarray(lower, robot.q_lower.dtype),
                         q_upper=jnp.asarray(upper, robot.q_upper.dtype))


def test_finite_limits_are_kept_and_every_user_calls_the_rule():
    rrpr = jaxarm.load_robot("rrpr")
    lower, upper = joint_ranges(rrpr)
    assert lower.dtype == upper.dtype == np.float64
    np.testing.assert_array_equal(lower, np.asarray(rrpr.q_lower))
    np.testing.assert_array_equal(upper, np.asarray(rrpr.q_upper))
    for got in (position_range(rrpr), core.sampling_limits(rrpr), jax.jit(core.sampling_limits)(rrpr)):
        np.testing.assert_array_equal(np.asarray(got[0]), lower)
        np.testing.assert_array_equal(np.asarray(got[1]), upper)
    q = jaxarm.sample_configurations(rrpr, 200, seed=1)
    assert np.all((q >= lower) & (q <= upper))


def test_unbounded_sides():
    """The rule as documented in ``jaxarm.joint_ranges``: a revolute joint unbounded on both sides
    gets the full turn [-pi, pi] (the former copies gave [pi - 1, pi]); a finite upper limit below
    -pi still gives a non-empty range."""
    inf = math.inf
    robot = _with_limits(jaxarm.load_robot("rrpr"),  # joints R R P R
                         [-inf, -inf, -inf, 0.5], [inf, 0.5, inf, inf])
    lower, upper = joint_ranges(robot)
    np.testing.assert_allclose(lower, [-math.pi, -math.pi, 0.0, 0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(upper, [math.pi, 0.5, 1.0, math.pi], rtol=0, atol=1e-15)
    traced = jax.jit(lambda r: joint_ranges(r, xp=jnp))(robot)
    np.testing.assert_array_equal(np.asarray(traced[0]), lower)
    np.testing.assert_array_equal(np.asarray(traced[1]), upper)
    beyond = _with_limits(robot, [-inf, 4.0, -inf, -inf], [inf, inf, inf, inf])
    assert joint_ranges(beyond)[1][1] == 4.0 + 1e-3  # MIN_WIDTH above a lower limit past pi
    below = _with_limits(robot, [-inf, -inf, -inf, -inf], [-4.0, inf, inf, inf])
    assert tuple(joint_ranges(below)[0][:1]) == (-5.0,)  # ONE_SIDED_WIDTH below an upper limit past -pi
