"""Simulation-error fit through the differentiable simulator, and free simulation.

For logs of positions and commanded efforts only: the model is simulated with
``jaxarm.sim.step`` over short windows (multiple shooting; Bock & Plitt 1984, "A multiple
shooting algorithm for direct solution of optimal control problems", IFAC), each window starting
from its own free initial state, and the misfit between simulated and measured positions plus a
continuity penalty between consecutive windows is minimised by Levenberg-Marquardt
(``solvers.levenberg_marquardt``) over log-scale factors of selected parameters (positivity by
construction) and the window start states, with the Jacobian from ``jax.jacfwd``.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.robot import Robot
from jaxarm.sysid.estimators import solvers
from jaxarm.sysid.estimators.solvers import Convergence

__all__ = ["SimulationErrorFit", "fit_simulation_error", "free_simulation", "SCALABLE"]

SCALABLE = ("mass", "viscous", "coulomb", "armature")


def _scaled_robot(robot: Robot, free, log_scales):
    fields = {}
    for (field, index), s in zip(free, log_scales):
        current = fields.get(field, getattr(robot, field))
        fields[field] = current.at[index].multiply(jnp.exp(s))
    return robot.replace_unchecked(**fields)  # positive scales keep a physical robot physical


@dataclasses.dataclass(frozen=True)
class SimulationErrorFit:
    """Attributes:
        robot: the identified model
        scales: (k,) multiplicative factors found for the free parameters (value = init * scale)
        history: sum of squared residuals at the start and after every iteration
        convergence: how the solver stopped (``solvers.Convergence``)
    """

    robot: Robot
    scales: np.ndarray
    history: list
    convergence: Convergence | None = None


def _shooting_problem(robot, t, q, tau, free, *, window, position_noise, continuity_weight,
                      integrator, substeps, qd_init, velocity_unit, dynamics="reference"):
    """Residuals, their block-sparse Jacobian and the start point of ``fit_simulation_error``
    (variables: ``k`` log-scales, then ``(q, qd)`` corrections of every window's start node)."""
    from jaxarm.sim import init_state, step

    for field, index in free:
        if field not in SCALABLE:
            raise ValueError(f"fit_simulation_error: free field {field!r}; expected one of {list(SCALABLE)}")
        if not 0 <= index < robot.dof:
            raise ValueError(f"fit_simulation_error: joint index {index} out of range 0..{robot.dof - 1}")
        if float(getattr(robot, field)[index]) <= 0:
            raise ValueError(f"fit_simulation_error: initial {field}[{index}] must be > 0 to be scaled")
    dtype = robot.mass.dtype
    t, q, tau = (np.asarray(x, dtype=np.float64) for x in (t, q, tau))
    dt = float(np.mean(np.diff(t)))
    windows = (q.shape[0] - 1) // window
    if windows < 1:
        raise ValueError(f"fit_simulation_error: {q.shape[0]} samples < window + 1 = {window + 1}")
    used = windows * window
    n = robot.dof
    q_meas = jnp.asarray(q[: used + 1], dtype=dtype)
    tau_w = jnp.asarray(tau[:used].reshape(windows, window, -1), dtype=dtype)
    targets = jnp.asarray(q[1: used + 1].reshape(windows, window, -1), dtype=dtype)
    if qd_init is None:
        qd_init = np.gradient(q, dt, axis=0)
    nodes0 = jnp.stack([q_meas[:-1:window], jnp.asarray(qd_init[: used: window], dtype=dtype)], axis=1)
    # Node corrections are solved for in units of the noise (positions) and of a velocity scale.
    node_unit = jnp.asarray([position_noise, velocity_unit], dtype=dtype)[None, :, None]
    k = len(free)

    def simulate_window(model, node, taus):
        def body(s, tau_k):
            s = step(model, s, tau_k, dt, integrator=integrator, substeps=substeps, dynamics=dynamics)
            return s, (s.q, s.qd)

        _, (qs, qds) = jax.lax.scan(body, init_state(model, node[0], node[1]), taus)
        return qs, qds

    unit = node_unit[0]  # (2, 1)
    weight = jnp.sqrt(jnp.asarray(continuity_weight, dtype=dtype))

    def window_terms(scales_x, node_x, node_ref, taus, target):
        """One window: (window n,) scaled position misfit and its (2, n) end state (scaled)."""
        qs, qds = simulate_window(_scaled_robot(robot, free, scales_x), node_ref + unit * node_x.reshape(2, n), taus)
        return ((qs - target) / position_noise).reshape(-1), jnp.stack([qs[-1], qds[-1]]) / unit

    def split(x):
        return x[:k], x[k:].reshape(windows, 2 * n)

    def residuals(x):
        scales_x, node_x = split(x)
        misfit, end = jax.vmap(window_terms, in_axes=(None, 0, 0, 0, 0))(scales_x, node_x, nodes0, tau_w, targets)
        nodes = nodes0 + node_unit * node_x.reshape(windows, 2, n)
        parts = [misfit.reshape(-1), ((nodes[:, 0] - q_meas[:-1:window]) / position_noise).reshape(-1)]
        if windows > 1:
            parts.append((weight * (end[:-1] - nodes[1:] / node_unit)).reshape(-1))
        return jnp.concatenate(parts)

    def jacobian(x):
        # Window w depends only on the shared scales and its own node, so each window is
        # differentiated with k + 2 n tangents and the block-sparse Jacobian is assembled; a plain
        # jacfwd(residuals) would push all k + 2 n W tangents through every window.
        scales_x, node_x = split(x)
        (dm_ds, dm_dn), (de_ds, de_dn) = jax.vmap(jax.jacfwd(window_terms, argnums=(0, 1)),
                                                  in_axes=(None, 0, 0, 0, 0))(scales_x, node_x, nodes0, tau_w, targets)
        eye_w = jnp.eye(windows, dtype=dtype)
        block = lambda d, shift_eye: jnp.einsum("wrc,wv->wrvc", d, shift_eye).reshape(-1, windows * 2 * n)
        rows = [jnp.concatenate([dm_ds.reshape(-1, k), block(dm_dn, eye_w)], axis=1)]
        pick_q = jnp.concatenate([jnp.eye(n, dtype=dtype), jnp.zeros((n, n), dtype=dtype)], axis=1)
        node_rows = jnp.broadcast_to(pick_q, (windows, n, 2 * n))
        rows.append(jnp.concatenate([jnp.zeros((windows * n, k), dtype=dtype), block(node_rows, eye_w)], axis=1))
        if windows > 1:
            de_ds, de_dn = de_ds.reshape(windows, 2 * n, k)[:-1], de_dn.reshape(windows, 2 * n, 2 * n)[:-1]
            here = jnp.eye(windows - 1, windows, dtype=dtype)
            after = jnp.eye(windows - 1, windows, k=1, dtype=dtype)
            minus_one = jnp.broadcast_to(-jnp.eye(2 * n, dtype=dtype), (windows - 1, 2 * n, 2 * n))
            rows.append(weight * jnp.concatenate([
                de_ds.reshape(-1, k),
                jnp.einsum("wrc,wv->wrvc", de_dn, here).reshape(-1, windows * 2 * n)
                + jnp.einsum("wrc,wv->wrvc", minus_one, after).reshape(-1, windows * 2 * n)], axis=1))
        return jnp.concatenate(rows, axis=0)

    return residuals, jacobian, jnp.zeros((k + windows * 2 * n,), dtype=dtype)


def fit_simulation_error(robot: Robot, t, q, tau, free: Sequence[tuple], *, window: int = 20,
                         steps: int = 50, position_noise: float = 1e-3, continuity_weight: float = 1.0,
                         integrator: str = "rk4", substeps: int = 1, qd_init=None,
                         velocity_unit: float = 0.01, tol: float = 1e-10,
                         progress: bool = False, dynamics: str = "reference") -> SimulationErrorFit:
    """Fit selected parameters to a position-only log by multiple shooting through ``jaxarm.sim``.

    The log is cut into windows of ``window`` steps. Window ``w`` starts from a free state
    ``(q_w, qd_w)`` (initialised from the log: measured ``q`` and ``qd_init`` or finite
    differences) and is simulated with ``jaxarm.sim.step`` and the logged efforts held over each
    step. The residuals are the simulated-minus-measured positions of every window (node
    positions included) in units of ``position_noise``, plus ``sqrt(continuity_weight)`` times
    the mismatch between each window's end state and the next window's start. The free
    parameters (as log-scale factors, so they stay positive) and the node states are found
    together by Levenberg-Marquardt with the Jacobian from ``jax.jacfwd`` of the simulator,
    taken window by window (each window sees only the shared parameters and its own node).

    Args:
        robot: initial guess (geometry and all parameters that are not free).
        t: (N,) uniformly spaced times [s]; q: (N, n) measured positions; tau: (N, n) efforts
            applied over ``[t_k, t_{k+1})``.
        free: ``(field, joint_index)`` pairs with field in ``"mass"``, ``"viscous"``,
            ``"coulomb"``, ``"armature"``; each is fitted as ``init * exp(s)``.
        window: steps per shooting window.
        qd_init: (N, n) velocity estimates for the nodes (e.g. ``with_derivatives(..., trim=False).qd``);
            default central differences of ``q``.
        velocity_unit: scale of the node-velocity variables [rad/s | m/s] (conditioning only).
        dynamics: ``"reference"`` or ``"fast"`` (docs/sysid.md, "Simulations"): the same fit, no
            faster here, since ``jax.jacfwd`` of the fast step computes the reference tangents.
    """
    from jaxarm.sim import _check_dynamics

    _check_dynamics("fit_simulation_error", dynamics, None)
    residuals, jacobian, x0 = _shooting_problem(
        robot, t, q, tau, free, window=window, position_noise=position_noise,
        continuity_weight=continuity_weight, integrator=integrator, substeps=substeps,
        qd_init=qd_init, velocity_unit=velocity_unit, dynamics=dynamics)
    k = len(free)
    x, history, conv = solvers.levenberg_marquardt(residuals, x0, steps, tol, "simulation-error fit (LM)",
                                                   progress, jacobian=jacobian)
    scales = np.exp(np.asarray(x[:k]))
    return SimulationErrorFit(robot=_scaled_robot(robot, free, x[:k]), scales=scales, history=history,
                              convergence=conv)


def _free_rollout(model, q0, qd0, taus, dt, integrator, substeps, dynamics):
    from jaxarm.sim import init_state, rollout

    _, traj = rollout(model, init_state(model, q0, qd0), taus, dt, integrator=integrator, substeps=substeps,
                      dynamics=dynamics)
    return traj.q


# One compilation per robot structure and step settings, shared by every model compared.
@partial(jax.jit, static_argnums=(5, 6, 7))
def _free_rollouts(model, q0s, qd0s, taus, dt, integrator, substeps, dynamics):
    one = lambda q0, qd0, taus_: _free_rollout(model, q0, qd0, taus_, dt, integrator, substeps, dynamics)
    return jax.vmap(one)(q0s, qd0s, taus)


def free_simulation(robot: Robot, t, q, qd, tau, horizon: int, integrator: str = "rk4", substeps: int = 4,
                    dynamics: str = "reference"):
    """Open-loop simulation from logged states, restarted every ``horizon`` steps.

    Args:
        t: (N,) uniform times; q, qd: (N, n) logged states (restart points); tau: (N, n) efforts.
        integrator, substeps, dynamics: the simulation (``jaxarm.sim.rollout``; ``dynamics``
            ``"reference"`` or ``"fast"``: docs/sysid.md, "Simulations").

    Returns:
        (segments * horizon, n) simulated positions aligned with ``q[1 : segments * horizon + 1]``.
    """
    from jaxarm.sim import _check_dynamics

    _check_dynamics("free_simulation", dynamics, None)
    dt = float(np.mean(np.diff(np.asarray(t))))
    segments = (np.asarray(q).shape[0] - 1) // horizon
    used = segments * horizon
    dtype = robot.mass.dtype
    starts_q = jnp.asarray(np.asarray(q)[:used:horizon], dtype=dtype)
    starts_qd = jnp.asarray(np.asarray(qd)[:used:horizon], dtype=dtype)
    taus = jnp.asarray(np.asarray(tau)[:used].reshape(segments, horizon, -1), dtype=dtype)

    qs = _free_rollouts(robot, starts_q, starts_qd, taus, dt, integrator, substeps, dynamics)
    return np.asarray(qs).reshape(used, -1)
