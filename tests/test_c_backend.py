"""The C backend: a traced jaxpr translated to C (``jaxarm._jaxpr_c``) and ``Simulator.stepper(backend="c")``.

Independent truth: JAX itself. Every translated program is compared with the same function run by
XLA, on random inputs, and the stepper on every bundled model with the XLA stepper (which
tests/test_stepper.py ties to the reference rollout), limits and friction engaged.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxarm
from jaxarm import _jaxpr_c, sim
from tiers import tiered

# float64, relative to 1 + |x|: XLA (fast math) and C (IEEE) round differently, nothing more.
PROGRAM_TOL = 1e-12
STEPPER_TOL = 1e-9  # 25 steps of an arm, limits and friction engaged
MODELS = ["rrpr", "planar2", "puma560", "stanford", "ur5e", "so101", "panda"]


def _translated(fn, *args):
    program = _jaxpr_c.CProgram(jax.make_jaxpr(fn)(*args))
    return program(*[np.asarray(a) for a in args])


def _assert_same(fn, *args):
    expected = jax.tree.leaves(jax.jit(fn)(*args))
    got = _translated(fn, *args)
    assert len(got) == len(expected)
    for g, e in zip(got, expected):
        e = np.asarray(e)
        assert g.shape == e.shape and g.dtype == e.dtype
        if e.dtype.kind == "f":
            np.testing.assert_allclose(g, e, rtol=PROGRAM_TOL, atol=PROGRAM_TOL)
        else:
            np.testing.assert_array_equal(g, e)


def test_elementwise_primitives_match_xla():
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.normal(size=(3, 4)) * 3)
    y = jnp.asarray(rng.normal(size=(3, 4)))
    x = x.at[0, 0].set(jnp.nan).at[0, 1].set(2.5).at[0, 2].set(-0.5)  # NaN through max/min; rounding ties

    def fn(x, y):
        return (jnp.maximum(x, y), jnp.minimum(x, 0.3), jnp.sin(x) * jnp.cos(y) + jnp.tanh(x) / (1 + y ** 2),
                jnp.sqrt(jnp.abs(x)), jax.lax.rsqrt(1 + y ** 2), jnp.exp(y), jnp.log1p(jnp.abs(y)),
                jnp.arctan2(x, y), jnp.fmod(x, 1.3), jnp.sign(x), jnp.floor(x), jnp.ceil(x),
                jnp.round(x), jax.lax.round(x, jax.lax.RoundingMethod.AWAY_FROM_ZERO), x ** -2,
                jnp.clip(x, -1.0, 1.0), jnp.isfinite(x), (x > y) & ~(y < 0) | (x == y), jax.nn.sigmoid(y),
                jnp.where(x > 0, x, y), x.astype(jnp.int32) * 3 + 1, (x > 0).astype(x.dtype),
                jax.lax.select_n(jnp.clip(y * 2, 0, 2).astype(jnp.int32), x, y, x * y))

    _assert_same(fn, x, y)


def test_layout_reductions_contractions_and_control_flow_match_xla():
    rng = np.random.default_rng(1)
    a = jnp.asarray(rng.normal(size=(2, 3, 4)))
    b = jnp.asarray(rng.normal(size=(2, 4, 5)))

    def fn(a, b):
        scanned, ys = jax.lax.scan(lambda c, x: (c * 0.9 + jnp.sum(x), c + x[0]), jnp.zeros(()), a.reshape(6, 4),
                                   reverse=True)
        count = jax.lax.while_loop(lambda s: s[1] < 10.0, lambda s: (s[0] + 1, s[1] + jnp.abs(s[0] + a[0, 0, 0])),
                                   (jnp.int32(0), jnp.float64(0)))
        branch = jax.lax.switch(jnp.clip(jnp.int32(a[0, 0, 1] * 2 + 1), 0, 2),
                                [lambda v: v * 2, lambda v: -v, lambda v: v + 1], b[0])
        return (jnp.einsum("bij,bjk->bik", a, b), a @ b[0], jnp.sum(a, axis=1), jnp.max(a, axis=(0, 2)),
                jnp.min(a), jnp.all(a > -1.5, axis=0), jnp.any(a > 1.0), jnp.prod(a[0], axis=1),
                jnp.transpose(a, (2, 0, 1)), a[:, ::2, 1:], jnp.flip(a, 1), jnp.concatenate([a, 2 * a], axis=1),
                jnp.stack([a[0], a[1]], axis=2), jnp.broadcast_to(a[:, None, :, 0], (2, 5, 3)),
                jnp.pad(a[0], ((1, 0), (2, 1))), jax.lax.pad(a[0], 0.5, ((0, 0, 1), (1, 1, 0))),
                jnp.arange(6.0).reshape(2, 3) * a[0, 0, 0], scanned, ys, count, branch, jnp.linalg.norm(a[0, 0]))

    _assert_same(fn, a, b)


def test_untranslatable_primitives_and_a_missing_compiler_are_named(rrpr, monkeypatch, tmp_path):
    spd = jnp.eye(3) * 2.0
    with pytest.raises(NotImplementedError, match="does not translate primitive 'cholesky'"):
        _translated(jnp.linalg.cholesky, spd)
    states = sim.init_state(rrpr, jnp.zeros((1, 4)))
    with pytest.raises(NotImplementedError, match=r"backend='c'\): .*dynamics='reference'.*use backend='xla'"):
        jaxarm.Simulator(rrpr, dt=1e-3, dynamics="reference").stepper(rrpr, states, backend="c")
    monkeypatch.setenv("JAXARM_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.raises(RuntimeError, match=r"needs a C compiler: \$CC='/nonexistent/cc' is not an executable"):
        _translated(lambda x: x + 1, spd)


def _limit_crossing_case(robot, batch=3, seed=0):
    """States near and past the joint limits with velocities toward them, and torques; float64."""
    rng = np.random.default_rng(seed)
    q = np.asarray(jaxarm.sample_configurations(robot, batch, seed=seed))
    lower, upper = np.asarray(robot.q_lower), np.asarray(robot.q_upper)
    finite = np.isfinite(lower) & np.isfinite(upper)
    q[0, finite] = upper[finite] - 1e-3  # arm 0 at its upper limits, moving out
    qd = rng.normal(size=q.shape)
    qd[0] = np.abs(qd[0]) + 0.5
    effort = np.asarray(robot.effort_limit)
    taus = rng.normal(size=(25, batch, robot.dof)) * np.where(np.isfinite(effort), 0.2 * effort, 5.0)
    return sim.init_state(robot, jnp.asarray(q), jnp.asarray(qd)), taus


@pytest.mark.parametrize("name", tiered(MODELS, default={"rrpr"}))
def test_the_c_stepper_equals_the_xla_stepper_on_every_model(name):
    robot = jaxarm.load_robot(name)
    states, taus = _limit_crossing_case(robot)
    simulator = jaxarm.Simulator(robot, dt=1e-3)
    xla = simulator.stepper(robot, states)
    c = simulator.stepper(robot, states, backend="c")
    for tau in taus:
        xla.step(tau)
        c.step(tau)
    assert np.isfinite(c.q).all() and np.ptp(c.q - np.asarray(states.q)) > 1e-3  # the arms moved
    for field in ("q", "qd", "t", "diverged"):
        expected, got = getattr(xla, field), getattr(c, field)
        np.testing.assert_allclose(got, expected, rtol=STEPPER_TOL, atol=STEPPER_TOL, err_msg=field)


def test_the_c_stepper_runs_rk4_with_substeps_as_xla_does(rrpr):
    states, taus = _limit_crossing_case(rrpr, seed=3)
    simulator = jaxarm.Simulator(rrpr, dt=2e-3, integrator="rk4", substeps=3)
    xla, c = simulator.stepper(rrpr, states), simulator.stepper(rrpr, states, backend="c")
    for tau in taus[:10]:
        xla.step(tau)
        c.step(tau)
    np.testing.assert_allclose(c.q, xla.q, rtol=STEPPER_TOL, atol=STEPPER_TOL)
    np.testing.assert_allclose(c.qd, xla.qd, rtol=STEPPER_TOL, atol=STEPPER_TOL)


def test_loops_over_constants_and_integer_reductions_match_xla():
    x = jnp.asarray(np.random.default_rng(2).normal(size=(4, 3)))

    def fn(x):
        ones = jnp.ones((1,))  # a one-element constant scanned over: its one slice is itself
        total, _ = jax.lax.scan(lambda c, k: (c + k * x[0, 0], None), 0.0, ones)
        counts = (x > 0).astype(jnp.int32)
        return (total, jnp.sum(counts, axis=0), jnp.max(counts - 5, axis=0), jnp.min(counts + 5), jnp.all(x > -5.0),
                jnp.cumsum(x, axis=0)[-1], jnp.clip(counts, 0, 0))

    _assert_same(fn, x)
