"""Excitation trajectories: finite Fourier series that respect the robot's limits.

Swevers, Ganseman, Tukel, De Schutter & Van Brussel, "Optimal robot excitation and
identification", IEEE Trans. Robotics and Automation 13(5), 1997, eq. (9): joint ``j`` follows

    q_j(t)   = q0_j + sum_l  a_jl / (w_f l) sin(w_f l t) - b_jl / (w_f l) cos(w_f l t)
    qd_j(t)  =        sum_l  a_jl cos(w_f l t) + b_jl sin(w_f l t)
    qdd_j(t) =        sum_l -a_jl w_f l sin(w_f l t) + b_jl w_f l cos(w_f l t)

with ``l = 1..L`` harmonics of the base frequency ``w_f = 2 pi / period``. The trajectory is
periodic, so data can be averaged over periods and the derivatives are exact.

``fit_to_limits`` shifts ``q0`` to centre each joint's swing in its position range and scales
each joint's coefficients until positions, velocities and efforts (inverse dynamics along the
trajectory) stay a margin inside the limits. ``optimize_excitation`` lowers the condition number
of the base regressor with optax (Swevers' criterion), with penalties that keep it inside the
limits; ``fit_to_limits`` is applied again afterwards so that the result is always feasible.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.dynamics import inverse_dynamics
from jaxarm.joint_ranges import joint_ranges
from jaxarm.robot import Robot

__all__ = [
    "FourierTrajectory",
    "evaluate",
    "random_fourier",
    "position_range",
    "limit_ratios",
    "fit_to_limits",
    "optimize_excitation",
]


@dataclasses.dataclass(frozen=True)
class FourierTrajectory:
    """Coefficients of a finite Fourier series per joint.

    Attributes:
        a, b: (n, L) velocity amplitudes of the cos / sin terms [rad/s | m/s]
        q0: (n,) position offset [rad | m]
        period: base period 2 pi / w_f [s] (static)
    """

    a: jax.Array
    b: jax.Array
    q0: jax.Array
    period: float

    @property
    def harmonics(self) -> int:
        return int(self.a.shape[1])


jax.tree_util.register_dataclass(FourierTrajectory, data_fields=["a", "b", "q0"], meta_fields=["period"])


def evaluate(traj: FourierTrajectory, t: jax.Array):
    """Positions, velocities and accelerations at times ``t``.

    Args:
        t: (T,) times [s].

    Returns:
        q, qd, qdd: each (T, n).
    """
    t = jnp.asarray(t, dtype=traj.a.dtype)
    wf = 2.0 * jnp.pi / traj.period
    l = jnp.arange(1, traj.harmonics + 1, dtype=traj.a.dtype)
    phase = wf * t[:, None] * l[None, :]  # (T, L)
    s, c = jnp.sin(phase), jnp.cos(phase)
    wl = wf * l
    q = traj.q0[None, :] + s @ (traj.a / wl[None, :]).T - c @ (traj.b / wl[None, :]).T
    qd = c @ traj.a.T + s @ traj.b.T
    qdd = -s @ (traj.a * wl[None, :]).T + c @ (traj.b * wl[None, :]).T
    return q, qd, qdd


def random_fourier(robot: Robot, harmonics: int = 5, period: float = 10.0, seed: int = 0) -> FourierTrajectory:
    """Random coefficients (standard normal, amplitude falling as 1/l), to be passed to ``fit_to_limits``."""
    rng = np.random.default_rng(seed)
    fall = 1.0 / np.arange(1, harmonics + 1)[None, :]
    a = rng.standard_normal((robot.dof, harmonics)) * fall
    b = rng.standard_normal((robot.dof, harmonics)) * fall
    lower, upper = position_range(robot)
    dtype = robot.mass.dtype
    return FourierTrajectory(a=jnp.asarray(a, dtype=dtype), b=jnp.asarray(b, dtype=dtype),
                             q0=jnp.asarray(0.5 * (lower + upper), dtype=dtype), period=float(period))


def position_range(robot: Robot):
    """(lower, upper) usable position limits, float64 numpy: ``jaxarm.joint_ranges.joint_ranges``.

    Unbounded sides are replaced by the rule ``jaxarm.sample_configurations`` samples in (see
    ``jaxarm.joint_ranges``); the ``margin`` of ``fit_to_limits`` applies inside this range.
    """
    return joint_ranges(robot)


# Inverse dynamics of one robot at a (T, n) batch of states, jitted; the one copy (jaxarm.sysid.data imports it).
_batched_inverse_dynamics = jax.jit(jax.vmap(inverse_dynamics, in_axes=(None, 0, 0, 0)))


def _grid(traj, points):
    return np.linspace(0.0, traj.period, points, endpoint=False)


def limit_ratios(robot: Robot, traj: FourierTrajectory, points: int = 400) -> dict:
    """Worst use of each limit along one period (<= 1 means inside).

    Returns:
        dict of (n,) arrays: ``position`` (largest excursion beyond the range centre, as a
        fraction of the half range), ``velocity`` (max |qd| / velocity_limit) and ``effort``
        (max |tau| / effort_limit, tau by inverse dynamics of ``robot``). Unbounded limits give 0.
    """
    q, qd, qdd = evaluate(traj, _grid(traj, points))
    lower, upper = position_range(robot)
    centre, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    q = np.asarray(q)
    position = np.max(np.abs(q - centre[None, :]), axis=0) / half
    vlim = np.asarray(robot.velocity_limit, dtype=float)
    velocity = np.where(np.isfinite(vlim), np.max(np.abs(np.asarray(qd)), axis=0) / vlim, 0.0)
    tau = np.asarray(_batched_inverse_dynamics(robot, jnp.asarray(q), qd, qdd))
    elim = np.asarray(robot.effort_limit, dtype=float)
    effort = np.where(np.isfinite(elim), np.max(np.abs(tau), axis=0) / elim, 0.0)
    return {"position": position, "velocity": velocity, "effort": effort}


def fit_to_limits(robot: Robot, traj: FourierTrajectory, margin: float = 0.1, points: int = 400,
                  max_iterations: int = 60) -> FourierTrajectory:
    """Centre and scale a trajectory so that it uses at most ``1 - margin`` of every limit.

    Position: each joint's swing is centred in its range and scaled to ``(1 - margin)`` of it
    (largest amplitude the limits allow). Velocity: coefficients scale linearly. Effort: torque
    is not linear in the scale (gravity does not shrink), so joints whose effort limit is hit
    are shrunk by 10% steps.

    Raises:
        ValueError: if the effort limit cannot be met even with a nearly static trajectory
            (gravity alone exceeds it), naming the joints.
    """
    lower, upper = position_range(robot)
    t = _grid(traj, points)
    a, b = np.asarray(traj.a, dtype=float), np.asarray(traj.b, dtype=float)
    vlim = np.asarray(robot.velocity_limit, dtype=float)
    budget = 1.0 - margin
    dtype = robot.mass.dtype

    def make(a_, b_, q0_):
        return FourierTrajectory(a=jnp.asarray(a_, dtype=dtype), b=jnp.asarray(b_, dtype=dtype),
                                 q0=jnp.asarray(q0_, dtype=dtype), period=traj.period)

    swing = np.asarray(evaluate(make(a, b, np.zeros(robot.dof)), t)[0])
    span = np.maximum(swing.max(axis=0) - swing.min(axis=0), 1e-12)
    scale = budget * (upper - lower) / span
    qd = np.asarray(evaluate(make(a, b, np.zeros(robot.dof)), t)[1])
    vmax = np.maximum(np.abs(qd).max(axis=0), 1e-12)
    scale = np.minimum(scale, np.where(np.isfinite(vlim), budget * vlim / vmax, np.inf))

    def centred(scale_):
        a_, b_ = a * scale_[:, None], b * scale_[:, None]
        sw = np.asarray(evaluate(make(a_, b_, np.zeros(robot.dof)), t)[0])
        q0 = 0.5 * (lower + upper) - 0.5 * (sw.max(axis=0) + sw.min(axis=0))
        return make(a_, b_, q0)

    result = centred(scale)
    for _ in range(max_iterations):
        effort = limit_ratios(robot, result, points)["effort"]
        over = effort > budget
        if not np.any(over):
            return result
        scale = np.where(over, 0.9 * scale, scale)
        result = centred(scale)
    joints = [j + 1 for j in np.flatnonzero(limit_ratios(robot, result, points)["effort"] > budget)]
    raise ValueError(
        f"fit_to_limits: joints {joints} of robot {robot.name!r} exceed {budget:.0%} of their effort "
        f"limits {np.asarray(robot.effort_limit).tolist()} even after shrinking the trajectory "
        f"{max_iterations} times; gravity alone may exceed them (raise effort_limit or margin)"
    )


def optimize_excitation(robot: Robot, traj: FourierTrajectory, base_columns, *, steps: int = 100,
                        learning_rate: float = 0.02, points: int = 64, margin: float = 0.1,
                        progress: bool = False):
    """Lower ``cond(W_b)`` of the base regressor along the trajectory with Adam (optax).

    Args:
        base_columns: (b,) indices of the base parameters (``BaseParameters.independent``).
        points: samples per period where the regressor is evaluated.

    Returns:
        (trajectory fitted to the limits, list of condition numbers per step).
    """
    import optax
    from tqdm.auto import tqdm

    from jaxarm.sysid.regressor import regressor

    lower, upper = (jnp.asarray(x, dtype=robot.mass.dtype) for x in position_range(robot))
    vlim = jnp.where(jnp.isfinite(robot.velocity_limit), robot.velocity_limit, 1e6)
    t = jnp.asarray(_grid(traj, points), dtype=robot.mass.dtype)
    cols = jnp.asarray(np.asarray(base_columns))
    budget = 1.0 - margin

    def loss(coeffs):
        tr = FourierTrajectory(a=coeffs[0], b=coeffs[1], q0=traj.q0, period=traj.period)
        q, qd, qdd = evaluate(tr, t)
        W = jax.vmap(regressor, in_axes=(None, 0, 0, 0))(robot, q, qd, qdd).reshape(-1, 13 * robot.dof)
        sv = jnp.linalg.svd(W[:, cols], compute_uv=False)
        centre, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
        pos = jax.nn.relu(jnp.abs(q - centre[None, :]) / half[None, :] - budget)
        vel = jax.nn.relu(jnp.abs(qd) / vlim[None, :] - budget)
        log_cond = jnp.log(sv[0] / sv[-1])
        return log_cond + 100.0 * (jnp.sum(pos**2) + jnp.sum(vel**2)), log_cond

    opt = optax.adam(learning_rate)
    coeffs = jnp.stack([traj.a, traj.b])
    state = opt.init(coeffs)

    @jax.jit
    def update(coeffs, state):
        (value, log_cond), grad = jax.value_and_grad(loss, has_aux=True)(coeffs)
        updates, state = opt.update(grad, state)
        return optax.apply_updates(coeffs, updates), state, log_cond

    history = []
    for _ in tqdm(range(steps), desc="excitation", disable=not progress):
        coeffs, state, log_cond = update(coeffs, state)
        history.append(float(jnp.exp(log_cond)))
    result = FourierTrajectory(a=coeffs[0], b=coeffs[1], q0=traj.q0, period=traj.period)
    return fit_to_limits(robot, result, margin=margin), history
