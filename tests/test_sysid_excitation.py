"""optimize_excitation: lowers the condition number of the base regressor and keeps the limits.

The condition number is recomputed here from the regressor on a finer grid (200 points per
period, not the optimiser's 32) with numpy's SVD, so the check does not reuse the optimiser's
own objective."""

import jax.numpy as jnp
import numpy as np

import jaxarm
from jaxarm.sysid import (
    base_parameters,
    evaluate,
    fit_to_limits,
    limit_ratios,
    optimize_excitation,
    random_fourier,
    stacked_regressor,
)

MARGIN = 0.1


def _condition(robot, traj, columns, points=200):
    q, qd, qdd = evaluate(traj, jnp.asarray(np.linspace(0.0, traj.period, points, endpoint=False)))
    W = np.asarray(stacked_regressor(robot, q, qd, qdd))[:, columns]
    sv = np.linalg.svd(W, compute_uv=False)
    return sv[0] / sv[-1]


def test_optimize_excitation_lowers_condition_number_within_limits():
    robot = jaxarm.load_robot("planar2")
    start = fit_to_limits(robot, random_fourier(robot, 3, 5.0, seed=0), margin=MARGIN)
    bp = base_parameters(robot, seed=0)
    optimised, history = optimize_excitation(robot, start, bp.independent, steps=50, points=32, margin=MARGIN)
    before, after = _condition(robot, start, bp.independent), _condition(robot, optimised, bp.independent)
    assert after < 0.8 * before, (before, after)
    assert len(history) == 50 and history[-1] < history[0]
    for limit, ratio in limit_ratios(robot, optimised).items():
        assert np.all(ratio <= 1.0 - MARGIN + 1e-9), (limit, ratio)
