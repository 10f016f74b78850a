"""Identification data: synthetic generation, joint-log checks, and derivative estimation.

Logs are read by ``jaxarm.sysid.readers.read_log`` (CSV, NPZ, one-value-per-line text, ROS 2 bags
and MCAP files; ``docs/sysid-logs.md`` gives every format and key); ``load_log`` is its path-only
form, kept for the CSV/NPZ layout:

* CSV columns ``t, q1..qn, [qd1..qdn], [qdd1..qddn], tau1..taun`` (any column order, extra
  columns ignored). ``t`` in seconds, strictly increasing; ``q`` in rad (revolute) or m
  (prismatic); ``tau`` in N m or N. Velocities and accelerations are optional: qd alone (what
  most arms report), qd and qdd, or neither; qdd without qd is refused.
* NPZ arrays ``t`` (N,), ``q`` (N, n), optional ``qd`` (N, n) and ``qdd`` (N, n), ``tau`` (N, n).

Every reader ends in one check (``_validated_log``), which raises ``LogFormatError`` (a
``ValueError``) naming the file and the problem: mismatched shapes or lengths, a joint count
that differs from the robot's, a non-finite value (with its row and joint), or time that does
not strictly increase (with the first offending row). Time need not be uniformly spaced: real
arms log with jitter (the Panda log of Gaz et al. 2019 steps from 0.7 to 8.8 ms), and the filters
below work on the true time axis. ``uneven_steps`` still says whether a log is uniform, for the
code that needs one fixed step (the simulator, the shooting fit): ``resample`` gives it one.

Derivatives (``local_polynomial``, ``estimate_derivatives``, ``with_derivatives``): at every
sample, the polynomial of degree ``polyorder`` that fits the ``window`` samples centred on it
(least squares, in those samples' own times) is differentiated at the sample's own time. On
uniformly spaced time this is the Savitzky-Golay filter (Savitzky & Golay 1964), computed by
``scipy.signal.savgol_filter``; on uneven time it is the same estimator with each window's design
matrix built from its real times (local polynomial regression with a uniform kernel, Fan &
Gijbels 1996, "Local Polynomial Modelling and Its Applications", ch. 3). The filter is symmetric
in samples (zero phase on uniform time: no lag between q, qdd and tau, which would bias the
inertial estimates), exact for polynomials of degree <= polyorder on any time axis, attenuates
content above roughly ``(polyorder + 1) / (3.2 window dt)`` Hz (Schafer 2011, "What is a
Savitzky-Golay filter?", IEEE Signal Processing Magazine), and amplifies white encoder noise of
std ``sigma`` into qdd noise of order ``sigma / (window^2.5 dt^2)`` times a constant of a few units
to a few tens; the same filter is applied to ``tau`` when ``filter_torque`` is set, so that torque
and accelerations share its (small) amplitude distortion. When a log carries qd but not qdd, the
logged qd is used: it is smoothed by the same filter and differentiated once for qdd (one
differentiation fewer than from q, so less noise). ``docs/sysid.md`` quotes the accuracy on the
shipped configs, ``docs/sysid-logs.md`` the cost of uneven time.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import numbers
from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.dynamics import inverse_dynamics, mass_matrix
from jaxarm.errors import LogFormatError  # one class for every log error (a ValueError)
from jaxarm.robot import Robot
from jaxarm.sysid.excitation import FourierTrajectory, _batched_inverse_dynamics, evaluate

__all__ = [
    "SysIdData",
    "LogFormatError",
    "STEP_RTOL",
    "uneven_steps",
    "generate_data",
    "tracking_gains",
    "closed_loop_log",
    "load_log",
    "save_log",
    "local_polynomial",
    "estimate_derivatives",
    "with_derivatives",
    "DERIVATIVES_FROM",
    "prepare_logs",
    "resample",
    "RESAMPLE_METHODS",
    "split_blocks",
    "split_at_gaps",
    "drop_repeated_states",
    "time_slice",
]


@dataclasses.dataclass(frozen=True)
class SysIdData:
    """A joint log.

    Attributes:
        t: (N,) times [s], strictly increasing (not necessarily uniformly spaced)
        q: (N, n) joint positions [rad | m]
        tau: (N, n) joint efforts [N m | N]
        qd, qdd: (N, n) velocities / accelerations, or None when not logged
        source: where the log came from (a file, a topic), for messages; "" when made in memory
    """

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    source: str = ""

    @property
    def dof(self) -> int:
        return int(self.q.shape[1])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def slice(self, start: int, stop: int, step: int | None = None) -> "SysIdData":
        """Samples ``start:stop:step`` (``source`` kept)."""
        cut = lambda x: None if x is None else x[start:stop:step]
        return SysIdData(t=self.t[start:stop:step], q=self.q[start:stop:step], tau=self.tau[start:stop:step],
                         qd=cut(self.qd), qdd=cut(self.qdd), source=self.source)


def _tracking_rollout(robot, traj, t, dt, kp, kd, integrator, substeps, controller=None, dynamics="reference"):
    """``robot`` (the plant) under ``tau = ID_controller(q_des) + kp e + kd e_dot`` (controller
    default: the plant itself), stepped with ``dynamics``."""
    from jaxarm.sim import acceleration, init_state, step

    q_des, qd_des, qdd_des = evaluate(traj, t)
    ff = jax.vmap(inverse_dynamics, in_axes=(None, 0, 0, 0))(robot if controller is None else controller,
                                                             q_des, qd_des, qdd_des)
    state = init_state(robot, q_des[0], qd_des[0])

    def body(s, k):
        tau = ff[k] + kp[k] * (q_des[k] - s.q) + kd[k] * (qd_des[k] - s.qd)
        tau = jnp.clip(tau, -robot.effort_limit, robot.effort_limit)
        qdd = acceleration(robot, s.q, s.qd, tau, dynamics=dynamics)
        nxt = step(robot, s, tau, dt, integrator=integrator, substeps=substeps, dynamics=dynamics)
        return nxt, (s.q, s.qd, qdd, tau)

    _, (q, qd, qdd, tau) = jax.lax.scan(body, state, jnp.arange(t.shape[0]))
    return q, qd, qdd, tau


def _inertia_along(robot, q_des):
    """(T, n) diagonal of the mass matrix (armature included) along the reference positions."""
    return jax.vmap(lambda q_: jnp.diagonal(mass_matrix(robot, q_)))(q_des)


_inertia_along_jit = jax.jit(_inertia_along)


def tracking_gains(robot: Robot, traj: FourierTrajectory, t, *, frequency: float = 20.0,
                   damping_ratio: float = 1.0, kp=None, kd=None):
    """Per-step PD gains for ``generate_data(method="simulate")``.

    By default every joint gets the same closed-loop bandwidth: ``kp_j(t) = D_jj(q_des(t)) w^2``,
    ``kd_j(t) = 2 zeta w D_jj(q_des(t))`` (gain scheduling on the reference, so the loop stays
    linear in the state). Fixed gains do not suit every robot: ``kd = 40`` on ``rrpr``'s wrist
    (``D_44`` about 2e-3 kg m^2) puts the damping pole at ``kd / D_44`` = 2e4 1/s, far outside the
    stability region of an explicit integrator at millisecond steps (Euler needs
    ``h kd / D_jj < 2``), while the same gains are soft on the PUMA's shoulder. With inertia
    scaling the poles sit at ``-zeta w +- w sqrt(zeta^2 - 1)`` for every joint, so ``w h << 1``
    is the one stability condition.

    Args:
        t: (T,) times [s]; frequency: closed-loop natural frequency ``w`` [rad/s];
        damping_ratio: ``zeta``; kp, kd: scalars or (n,) fixed gains overriding the scaling.

    Returns:
        kp, kd: each (T, n).
    """
    if not frequency > 0 or not damping_ratio >= 0:
        raise ValueError(f"tracking_gains: frequency={frequency!r} must be > 0 and "
                         f"damping_ratio={damping_ratio!r} >= 0")
    dtype = robot.mass.dtype
    t = jnp.asarray(t, dtype=dtype)
    q_des = evaluate(traj, t)[0]
    inertia = _inertia_along_jit(robot, q_des)
    shape = inertia.shape
    kp = inertia * frequency**2 if kp is None else jnp.broadcast_to(jnp.asarray(kp, dtype=dtype), shape)
    kd = inertia * (2.0 * damping_ratio * frequency) if kd is None else jnp.broadcast_to(jnp.asarray(kd, dtype=dtype), shape)
    return kp, kd


_tracking_rollout_jit = jax.jit(_tracking_rollout, static_argnums=(6, 7), static_argnames=("dynamics",))


def closed_loop_log(plant: Robot, controller: Robot, traj: FourierTrajectory, t, *, frequency: float = 20.0,
                    damping_ratio: float = 1.0, integrator: str = "rk4", substeps: int = 1,
                    dynamics: str = "reference") -> SysIdData:
    """Noise-free log of ``plant`` tracking ``traj`` under the controller's law.

    ``tau = ID_controller(q_des) + kp e + kd e_dot`` with ``tracking_gains(controller, ...)``
    (inertia-scaled PD), simulated with ``jaxarm.sim`` from the reference's first state. This is
    the simulation IDIM-IV needs (``jaxarm.sysid.estimators.iv``): the estimated model as the
    plant, the experiment's reference and control law, no measurement noise.

    Args:
        t: (T,) uniformly spaced sample times [s] (the log's); frequency [rad/s], damping_ratio:
            the PD loop (``tracking_gains``).
        dynamics: ``"reference"`` (default) or ``"fast"`` (docs/sysid.md, "Simulations").

    Returns:
        ``SysIdData`` with ``q``, ``qd``, ``qdd`` (plant's) and the applied ``tau``.
    """
    from jaxarm.sim import _check_dynamics

    _check_dynamics("closed_loop_log", dynamics, None)  # on the host, by the caller's name
    t = np.asarray(t, dtype=np.float64)
    dt = float(np.mean(np.diff(t)))
    dtype = plant.mass.dtype
    kp, kd = tracking_gains(controller, traj, t, frequency=frequency, damping_ratio=damping_ratio)
    q, qd, qdd, tau = _closed_loop_jit(plant, traj, jnp.asarray(t, dtype=dtype), dt, kp, kd, integrator, substeps,
                                       controller, dynamics=dynamics)
    q, qd, qdd, tau = (np.asarray(x, dtype=np.float64) for x in (q, qd, qdd, tau))
    return SysIdData(t=t, q=q, tau=tau, qd=qd, qdd=qdd)


_closed_loop_jit = jax.jit(_tracking_rollout, static_argnums=(6, 7), static_argnames=("dynamics",))


def generate_data(robot: Robot, traj: FourierTrajectory, *, duration: float, rate: float,
                  encoder_noise: float = 0.0, torque_noise: float = 0.0, seed: int = 0,
                  method: str = "inverse_dynamics", derivatives: str = "exact",
                  start: float = 0.0, tracking_frequency: float = 20.0, tracking_damping: float = 1.0,
                  kp=None, kd=None, integrator: str = "rk4", substeps: int = 4, dynamics: str = "reference"):
    """Sample the true robot along an excitation trajectory and add measurement noise.

    Args:
        robot: the true model.
        duration: [s]; rate: sample rate [Hz] (``N = round(duration * rate)`` samples).
        encoder_noise: std of white noise added to q [rad | m].
        torque_noise: std of white noise added to tau, as a fraction of each joint's RMS torque.
        method: ``"inverse_dynamics"`` (tau from inverse dynamics along the designed trajectory)
            or ``"simulate"`` (the true model is simulated with ``jaxarm.sim`` under
            feed-forward + PD tracking, ``tau = ID(q_des) + kp e + kd e_dot``; the applied tau,
            the simulated q, qd and the model's qdd are logged). The gains scale with each
            joint's inertia along the reference (``tracking_gains``): closed-loop natural
            frequency ``tracking_frequency`` [rad/s], damping ratio ``tracking_damping``;
            ``kp``, ``kd`` (scalars or (n,)) replace them with fixed gains.
        derivatives: ``"exact"`` logs the noise-free qd, qdd; ``"none"`` logs q and tau only
            (estimate them with ``with_derivatives``).
        start: time of the first sample [s] (a held-out set can start elsewhere on the period).
        integrator, substeps, dynamics: the simulation of ``method="simulate"`` (``jaxarm.sim.step``;
            ``dynamics`` ``"reference"`` or ``"fast"``: docs/sysid.md, "Simulations").

    Returns:
        (noisy ``SysIdData``, noise-free ``SysIdData``, per-joint torque noise std (n,)).
    """
    if method not in ("inverse_dynamics", "simulate"):
        raise ValueError(f"generate_data: method={method!r}; expected 'inverse_dynamics' or 'simulate'")
    if derivatives not in ("exact", "none"):
        raise ValueError(f"generate_data: derivatives={derivatives!r}; expected 'exact' or 'none'")
    from jaxarm.sim import _check_dynamics

    _check_dynamics("generate_data", dynamics, None)
    count = int(round(duration * rate))
    dt = 1.0 / rate
    dtype = robot.mass.dtype
    t = jnp.asarray(start + dt * np.arange(count), dtype=dtype)
    if method == "inverse_dynamics":
        q, qd, qdd = evaluate(traj, t)
        tau = _batched_inverse_dynamics(robot, q, qd, qdd)
    else:
        kp_t, kd_t = tracking_gains(robot, traj, t, frequency=tracking_frequency,
                                    damping_ratio=tracking_damping, kp=kp, kd=kd)
        q, qd, qdd, tau = _tracking_rollout_jit(robot, traj, t, dt, kp_t, kd_t, integrator, substeps,
                                                dynamics=dynamics)
    q, qd, qdd, tau = (np.asarray(x, dtype=np.float64) for x in (q, qd, qdd, tau))
    clean = SysIdData(t=np.asarray(t, dtype=np.float64), q=q, tau=tau, qd=qd, qdd=qdd)
    noisy, tau_std = add_measurement_noise(clean, encoder_noise=encoder_noise, torque_noise=torque_noise,
                                           seed=seed, derivatives=derivatives)
    return noisy, clean, tau_std


def add_measurement_noise(clean: SysIdData, *, encoder_noise: float, torque_noise: float, seed: int,
                          derivatives: str = "exact"):
    """The noise model of ``generate_data`` on a noise-free log (same seed, same draw).

    Args:
        clean: noise-free log with ``qd``, ``qdd``.
        encoder_noise: std of white noise added to q [rad | m]; torque_noise: std of white noise
            added to tau, as a fraction of each joint's RMS torque; derivatives: ``"exact"`` keeps
            the noise-free qd, qdd, ``"none"`` drops them.

    Returns:
        (noisy ``SysIdData``, per-joint torque noise std (n,)).
    """
    if derivatives not in ("exact", "none"):
        raise ValueError(f"add_measurement_noise: derivatives={derivatives!r}; expected 'exact' or 'none'")
    rng = np.random.default_rng(seed)
    tau_std = torque_noise * np.sqrt(np.mean(clean.tau**2, axis=0))
    noisy_q = clean.q + encoder_noise * rng.standard_normal(clean.q.shape)
    noisy_tau = clean.tau + tau_std[None, :] * rng.standard_normal(clean.tau.shape)
    if derivatives == "exact":
        return SysIdData(t=clean.t, q=noisy_q, tau=noisy_tau, qd=clean.qd, qdd=clean.qdd), tau_std
    return SysIdData(t=clean.t, q=noisy_q, tau=noisy_tau), tau_std


def _name(data: SysIdData, fallback: str = "the log") -> str:
    return data.source or fallback


def _validated_log(origin, t, q, tau, qd=None, qdd=None, dof=None) -> SysIdData:
    """The checked ``SysIdData`` (``source=origin``) of arrays read from ``origin`` (module docstring).

    Raises:
        LogFormatError: naming ``origin``, the array and the first offending entry.
    """
    arrays = {"t": t, "q": q, "tau": tau, "qd": qd, "qdd": qdd}
    if t.ndim != 1:
        raise LogFormatError(f"{origin}: t has shape {t.shape}; expected (N,)")
    for key, value in arrays.items():
        if value is None or key == "t":
            continue
        if value.ndim != 2:
            raise LogFormatError(f"{origin}: {key} has shape {value.shape}; expected (N, n)")
    lengths = {k: v.shape[0] for k, v in arrays.items() if v is not None}
    if len(set(lengths.values())) > 1:
        raise LogFormatError(f"{origin}: mismatched lengths {lengths}; every array needs one row per time sample")
    widths = {k: v.shape[1] for k, v in arrays.items() if v is not None and k != "t"}
    if len(set(widths.values())) > 1:
        raise LogFormatError(f"{origin}: mismatched joint counts {widths}; expected the same n for q, qd, qdd, tau")
    n = q.shape[1]
    if dof is not None and n != dof:
        raise LogFormatError(f"{origin}: the log has {n} joints (q1..q{n}); the robot has {dof}")
    for key, value in arrays.items():
        if value is None:
            continue
        bad = np.argwhere(~np.isfinite(value))
        if bad.size:
            where = f"row {bad[0][0]}" + (f", joint {bad[0][1] + 1}" if value.ndim == 2 else "")
            raise LogFormatError(f"{origin}: {key} holds {bad.shape[0]} non-finite value(s) (NaN/inf), "
                                 f"first at {where}: {float(value[tuple(bad[0])])!r}")
    if t.shape[0] < 2:
        raise LogFormatError(f"{origin}: {t.shape[0]} sample(s); expected at least 2")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        what = "repeats" if steps[k] == 0 else "follows"
        raise LogFormatError(f"{origin}: time must strictly increase; t[{k + 1}] = {float(t[k + 1])!r} {what} "
                             f"t[{k}] = {float(t[k])!r}")
    if qdd is not None and qd is None:
        raise LogFormatError(f"{origin}: log has qdd but not qd; give qd (with or without qdd), or neither")
    return SysIdData(t=t, q=q, tau=tau, qd=qd, qdd=qdd, source=str(origin))


# Relative tolerance on the sample interval below which a log counts as uniformly spaced (its
# derivatives then come from scipy's Savitzky-Golay filter, and a fixed-step simulation can run on it).
STEP_RTOL = 1e-6


def uneven_steps(t) -> str | None:
    """None when the (N,) times ``t`` are uniformly spaced (every step within ``STEP_RTOL`` of the
    median step, plus 1e-12 s), else a sentence with the first irregular step, in plain numbers."""
    steps = np.diff(np.asarray(t, dtype=np.float64))
    dt = float(np.median(steps))
    bad = np.flatnonzero(np.abs(steps - dt) > STEP_RTOL * dt + 1e-12)
    if not bad.size:
        return None
    k = int(bad[0])
    return (f"time is not uniformly spaced: steps range from {float(steps.min()):.9g} to {float(steps.max()):.9g} s "
            f"(median {dt:.9g} s; {bad.size} step(s) off it by more than {STEP_RTOL:g} relative), first at row {k}: "
            f"t[{k + 1}] - t[{k}] = {float(t[k + 1]):.9g} - {float(t[k]):.9g} = {float(steps[k]):.9g} s")


def load_log(path: str | Path, dof: int | None = None) -> SysIdData:
    """Read a joint log from a path, validating it: ``readers.read_log(path, dof)``.

    Args:
        path: ``.csv`` or ``.npz`` file (module docstring), or a ROS 2 bag (directory, ``.mcap``,
            ``.db3``) with ``sensor_msgs/msg/JointState`` on ``/joint_states`` (``read_log``).
        dof: expected joint count (the robot's), or None.

    Raises:
        LogFormatError: with the file, the problem and the offending value.
    """
    from jaxarm.sysid.readers import read_log

    return read_log(path, dof)


def save_log(path: str | Path, data: SysIdData) -> Path:
    """Write a log as CSV or NPZ (by suffix) in the format ``load_log`` reads."""
    path = Path(path)
    n = data.dof
    groups = [("q", data.q), ("qd", data.qd), ("qdd", data.qdd), ("tau", data.tau)]
    if path.suffix.lower() == ".npz":
        np.savez(path, t=data.t, **{k: v for k, v in groups if v is not None})
        return path
    header = ["t"] + [f"{k}{j + 1}" for k, v in groups if v is not None for j in range(n)]
    table = np.column_stack([data.t] + [v for _, v in groups if v is not None])
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(table.tolist())
    return path


# ---------------------------------------------------------------- derivatives on the true time axis

_CHUNK_ELEMENTS = 1 << 22  # design-matrix entries built at once (32 MiB of float64): bounds memory on long logs


def _check_window(caller, n, window, polyorder):
    if window % 2 == 0 or window <= polyorder or polyorder < 0:
        raise ValueError(f"{caller}: window={window} must be odd and > polyorder={polyorder} >= 0")
    if n < window:
        raise ValueError(f"{caller}: {n} samples < window={window}")


def local_polynomial(t, x, window: int, polyorder: int, derivatives: Sequence[int] = (0, 1, 2)):
    """Local polynomial least squares on the true time axis, differentiated at each sample's own time.

    For sample ``i`` the window is the ``window`` samples centred on it (the first or last
    ``window`` samples within ``window // 2`` of an end); the degree-``polyorder`` polynomial that
    fits them in their times ``t`` is differentiated ``d`` times at ``t[i]``. On uniform time this
    equals ``scipy.signal.savgol_filter(x, window, polyorder, deriv=d, delta=dt, mode="interp")``
    to round-off; on uneven time each window gets its own design matrix (module docstring). Built
    vectorised, a chunk of windows at a time: each window's Vandermonde matrix in its times scaled
    to [-1, 1] (so its normal equations stay well conditioned), one batched solve, so N = 20 000
    with a 51-sample window takes a fraction of a second.

    Args:
        t: (N,) strictly increasing times [s]; x: (N,) or (N, ...) samples.
        window: odd number of samples > polyorder; polyorder: degree >= 0.
        derivatives: the orders ``d`` >= 0 to return (above ``polyorder`` the derivative is 0, as in scipy).

    Returns:
        a tuple with one array shaped like ``x`` per order, in ``x``'s units per s^d.

    Raises:
        ValueError: a bad window, order, or time axis (named).
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if t.ndim != 1 or x.shape[:1] != t.shape:
        raise ValueError(f"local_polynomial: t has shape {t.shape} and x {x.shape}; expected (N,) and (N, ...)")
    _check_window("local_polynomial", t.shape[0], window, polyorder)
    orders = [int(d) for d in derivatives]
    if any(d < 0 for d in orders):
        raise ValueError(f"local_polynomial: derivatives={orders}; expected orders >= 0")
    steps = np.diff(t)
    if np.any(~np.isfinite(t)) or np.any(steps <= 0):
        raise ValueError("local_polynomial: t must be finite and strictly increasing")
    flat = x.reshape(x.shape[0], -1)
    n, half, powers = t.shape[0], window // 2, np.arange(polyorder + 1)
    starts = np.clip(np.arange(n) - half, 0, n - window)
    falling = {d: np.array([math.perm(k, d) for k in powers], dtype=np.float64) for d in orders}  # k!/(k-d)!
    out = [np.empty_like(flat) for _ in orders]
    chunk = max(1, _CHUNK_ELEMENTS // (window * (polyorder + 1)))
    for lo in range(0, n, chunk):
        rows = np.arange(lo, min(n, lo + chunk))
        index = starts[rows, None] + np.arange(window)[None, :]
        centre = t[starts[rows] + half]
        u = t[index] - centre[:, None]
        scale = np.max(np.abs(u), axis=1)                      # each window's half-span: u / scale in [-1, 1]
        scale = np.where(scale > 0, scale, 1.0)                 # a one-sample window
        u = u / scale[:, None]
        vander = np.empty((rows.size, polyorder + 1, window))  # (C, p+1, W): row k holds u^k
        vander[:, 0] = 1.0
        for k in range(1, polyorder + 1):
            np.multiply(vander[:, k - 1], u, out=vander[:, k])
        gram = vander @ np.swapaxes(vander, 1, 2)               # normal equations, well conditioned on [-1, 1]
        coef = np.linalg.solve(gram, vander @ flat[index])      # (C, p+1, m)
        e = (t[rows] - centre) / scale                          # where each sample sits in its window
        for slot, d in enumerate(orders):
            at = falling[d] * e[:, None] ** np.maximum(powers - d, 0)   # d-th derivative of the monomials at e
            out[slot][rows] = np.einsum("ck,ckm->cm", at, coef) / scale[:, None] ** d
    return tuple(o.reshape(x.shape) for o in out)


def _filtered(t, x, window, polyorder, derivatives):
    """``local_polynomial`` of ``x``, computed by scipy's Savitzky-Golay filter when ``t`` is uniform."""
    if uneven_steps(t) is None:
        from scipy.signal import savgol_filter

        dt = float(np.mean(np.diff(t)))
        return tuple(savgol_filter(x, window, polyorder, deriv=d, delta=dt, axis=0, mode="interp")
                     for d in derivatives)
    return local_polynomial(t, x, window, polyorder, derivatives)


def estimate_derivatives(t: np.ndarray, q: np.ndarray, window: int = 31, polyorder: int = 4):
    """Smoothed positions and their first two derivatives by the local polynomial filter (module docstring).

    Args:
        t: (N,) strictly increasing times [s] (uniform or not); q: (N, n) positions.
        window: odd window length in samples; polyorder: local polynomial degree (< window).

    Returns:
        q_smooth, qd, qdd: each (N, n).

    Raises:
        ValueError: a bad window, or time that does not strictly increase.
    """
    t = np.asarray(t, dtype=np.float64)
    _check_window("estimate_derivatives", q.shape[0], window, polyorder)
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ValueError(f"estimate_derivatives: time must strictly increase; t[{k + 1}] = {float(t[k + 1])!r} "
                         f"after t[{k}] = {float(t[k])!r}")
    return _filtered(t, q, window, polyorder, (0, 1, 2))


DERIVATIVES_FROM = ("auto", "position", "velocity")


def with_derivatives(data: SysIdData, window: int = 31, polyorder: int = 4,
                     filter_torque: bool = True, trim: bool = True, *, derivatives_from: str = "auto") -> SysIdData:
    """A log with qd, qdd estimated by the local polynomial filter (q smoothed too).

    Args:
        filter_torque: smooth tau with the same filter (parallel filtering keeps tau and the
            regressor consistent).
        trim: drop ``window // 2`` samples at each end, where the fit is one-sided.
        derivatives_from: ``"position"``: qd, qdd from q (any logged qd, qdd ignored);
            ``"velocity"``: the logged qd smoothed, qdd its derivative (needs qd);
            ``"auto"`` (default): ``"velocity"`` when the log has qd but not qdd, else ``"position"``.

    Raises:
        ValueError: a bad window or ``derivatives_from``, or ``"velocity"`` without a logged qd.
    """
    if derivatives_from not in DERIVATIVES_FROM:
        raise ValueError(f"with_derivatives: derivatives_from={derivatives_from!r}; expected one of "
                         f"{list(DERIVATIVES_FROM)}")
    use = derivatives_from
    if use == "auto":
        use = "velocity" if data.qd is not None and data.qdd is None else "position"
    if use == "velocity" and data.qd is None:
        raise ValueError(f"with_derivatives: derivatives_from='velocity' but {_name(data)} has no logged qd")
    if uneven_steps(data.t) is not None:  # one design per window for every channel: one local_polynomial call
        _check_window("with_derivatives", len(data), window, polyorder)
        n = data.dof
        channels = [data.q] + ([data.qd] if use == "velocity" else []) + ([data.tau] if filter_torque else [])
        d0, d1, d2 = local_polynomial(data.t, np.concatenate(channels, axis=1), window, polyorder, (0, 1, 2))
        q = d0[:, :n]
        qd, qdd = (d0[:, n:2 * n], d1[:, n:2 * n]) if use == "velocity" else (d1[:, :n], d2[:, :n])
        tau = d0[:, -n:] if filter_torque else data.tau
    else:
        if use == "position":
            q, qd, qdd = estimate_derivatives(data.t, data.q, window, polyorder)
        else:
            _check_window("with_derivatives", len(data), window, polyorder)
            (q,) = _filtered(data.t, data.q, window, polyorder, (0,))
            qd, qdd = _filtered(data.t, data.qd, window, polyorder, (0, 1))
        tau = _filtered(data.t, data.tau, window, polyorder, (0,))[0] if filter_torque else data.tau
    out = SysIdData(t=data.t, q=q, tau=tau, qd=qd, qdd=qdd, source=data.source)
    if trim:
        half = window // 2
        out = out.slice(half, len(out) - half)
    return out


def prepare_logs(logs: Sequence[SysIdData], *, window: int = 31, polyorder: int = 4, decimate: int = 1,
                 filter_torque: bool = True, trim: bool = True) -> list[SysIdData]:
    """Every log ready for the regressor, each filtered on its own (no filter runs across a seam).

    Per log: with qd and qdd logged, they are used as they are (no filter, no trim); otherwise
    ``with_derivatives`` (qd, qdd from the logged qd when there is one, else from q; ``tau``
    filtered when ``filter_torque``; ``trim`` drops the one-sided ends). Then every
    ``decimate``-th sample. Fit on ``np.concatenate`` of the results' rows: each row of the
    regressor depends on one log only.

    Args:
        logs: the logs (uneven time allowed); window, polyorder, filter_torque, trim: the
            filter (``with_derivatives``); decimate: keep every ``decimate``-th sample (>= 1).

    Returns:
        one prepared ``SysIdData`` per log, in order, each with qd and qdd.

    Raises:
        ValueError: naming the log (index and source) that is too short for the filter, or that
            keeps fewer than 2 samples.
    """
    if int(decimate) < 1:
        raise ValueError(f"prepare_logs: decimate={decimate!r}; expected an integer >= 1")
    out = []
    for k, log in enumerate(logs):
        label = f"log {k}" + (f" ({log.source})" if log.source else "")
        if log.qd is not None and log.qdd is not None:
            ready = log
        else:
            try:
                ready = with_derivatives(log, window, polyorder, filter_torque=filter_torque, trim=trim)
            except ValueError as err:
                raise ValueError(f"prepare_logs: {label}: {err}") from None
        ready = ready.slice(None, None, int(decimate))
        if len(ready) < 2:
            raise ValueError(f"prepare_logs: {label} keeps {len(ready)} sample(s) after the filter's trim and "
                             f"decimate={decimate}; expected at least 2")
        out.append(ready)
    return out


# ---------------------------------------------------------------- resampling and time blocks

RESAMPLE_METHODS = ("linear", "cubic")


def resample(data: SysIdData, rate: float, method: str = "cubic") -> SysIdData:
    """The log interpolated onto the uniform grid ``t[0] + k / rate`` within ``[t[0], t[-1]]``.

    For code that needs one fixed step (the simulation-error fit, ``free_simulation``).
    Every logged channel (q, qd, qdd, tau) is interpolated by ``method``, column by column:

    * ``"linear"``: piecewise linear (``numpy.interp``); error <= h^2 max|x''| / 8 over a step h.
    * ``"cubic"`` (default): the not-a-knot cubic spline through the samples
      (``scipy.interpolate.CubicSpline``); error O(h^4 max|x''''|), C2-continuous, so
      derivatives taken afterwards are not kinked at the samples.

    Interpolation does not filter: measurement noise passes through (coloured where samples are
    sparse), and a ``rate`` below the log's own rate aliases content above the new Nyquist rate,
    so resample at or above the log's median rate and low-pass (``with_derivatives``, decimate)
    after. ``docs/sysid-logs.md`` compares this route with filtering on the true time axis.

    Args:
        rate: the grid's rate [Hz] (> 0); method: one of ``RESAMPLE_METHODS``.

    Returns:
        ``SysIdData`` on the uniform grid (``source`` kept).

    Raises:
        ValueError: a bad rate or method.
    """
    if method not in RESAMPLE_METHODS:
        raise ValueError(f"resample: method={method!r}; expected one of {list(RESAMPLE_METHODS)}")
    if isinstance(rate, bool) or not (isinstance(rate, numbers.Real) and math.isfinite(rate) and rate > 0):
        raise ValueError(f"resample: rate={rate!r}; expected a finite rate > 0 [Hz]")
    t = np.asarray(data.t, dtype=np.float64)
    count = int(np.floor((t[-1] - t[0]) * rate * (1 + 1e-12))) + 1
    grid = t[0] + np.arange(count) / rate
    grid = grid[grid <= t[-1]]
    if method == "linear":
        interp = lambda x: np.stack([np.interp(grid, t, x[:, j]) for j in range(x.shape[1])], axis=1)
    else:
        from scipy.interpolate import CubicSpline

        interp = lambda x: CubicSpline(t, x, axis=0, bc_type="not-a-knot")(grid)
    opt = lambda x: None if x is None else interp(x)
    return SysIdData(t=grid, q=interp(data.q), tau=interp(data.tau), qd=opt(data.qd), qdd=opt(data.qdd),
                     source=data.source)


def time_slice(data: SysIdData, start: float | None = None, stop: float | None = None) -> SysIdData:
    """The samples with ``start <= t < stop``, in the log's own time [s] (``None``: that end open).

    Raises:
        ValueError: fewer than 2 samples fall in the slice (naming the log and its time span).
    """
    t = data.t
    lo = 0 if start is None else int(np.searchsorted(t, float(start), side="left"))
    hi = len(data) if stop is None else int(np.searchsorted(t, float(stop), side="left"))
    if hi - lo < 2:
        raise ValueError(f"time_slice: [{start!r}, {stop!r}) s holds {max(hi - lo, 0)} sample(s) of {_name(data)} "
                         f"(t from {float(t[0]):.9g} to {float(t[-1]):.9g} s); expected at least 2")
    return data.slice(lo, hi)


def drop_repeated_states(data: SysIdData) -> tuple[SysIdData, int]:
    """The log without the rows that repeat the previous row's positions (and velocities, when
    logged) exactly, under a later timestamp; and how many were dropped.

    A logger that polls the robot faster than the robot publishes reads the same state twice and
    stamps it with its own (later) clock, so the repeat sits at the wrong time: a derivative filter
    would read it as the arm standing still for a step. The first row of each run is kept. A real
    arm at rest repeats its encoder readings too; then the dropped rows held no motion.

    Raises:
        ValueError: fewer than 2 rows left.
    """
    same = np.all(data.q[1:] == data.q[:-1], axis=1)
    if data.qd is not None:
        same &= np.all(data.qd[1:] == data.qd[:-1], axis=1)
    keep = np.concatenate([[True], ~same])
    if keep.sum() < 2:
        raise ValueError(f"drop_repeated_states: {_name(data)} keeps {int(keep.sum())} row(s); expected at least 2")
    pick = lambda x: None if x is None else x[keep]
    out = SysIdData(t=data.t[keep], q=data.q[keep], tau=data.tau[keep], qd=pick(data.qd), qdd=pick(data.qdd),
                    source=data.source)
    return out, int((~keep).sum())


def split_at_gaps(data: SysIdData, max_step: float) -> list[SysIdData]:
    """The log cut where a time step exceeds ``max_step`` [s]: one log per stretch without a gap.

    A window of the derivative filter that spans a dropout (a lost connection, a paused
    recording) fits one polynomial across it; cut there and ``prepare_logs`` the pieces instead,
    so the gap is a seam that no filter crosses. Every sample is kept, in one piece or another.

    Raises:
        ValueError: ``max_step`` not a positive number.
    """
    if isinstance(max_step, bool) or not (isinstance(max_step, numbers.Real) and max_step > 0):
        raise ValueError(f"split_at_gaps: max_step={max_step!r}; expected a step > 0 [s]")
    cuts = np.flatnonzero(np.diff(data.t) > max_step) + 1
    edges = [0, *cuts.tolist(), len(data)]
    return [data.slice(lo, hi) for lo, hi in zip(edges[:-1], edges[1:])]


def split_blocks(data: SysIdData, folds: int) -> list[SysIdData]:
    """The log cut into ``folds`` contiguous time blocks of equal duration (for cross-validation).

    Block ``k`` holds the samples with ``t0 + k D / folds <= t < t0 + (k + 1) D / folds``
    (``D = t[-1] - t0``; the last block includes ``t[-1]``). Each block is a log of its own:
    filter each one separately (``prepare_logs``), so no filter runs across a block's edge.

    Raises:
        ValueError: ``folds`` < 1, or a block with fewer than 2 samples (a gap in the log; the
            message names the block and its time range).
    """
    if not isinstance(folds, (int, np.integer)) or folds < 1:
        raise ValueError(f"split_blocks: folds={folds!r}; expected an integer >= 1")
    t = data.t
    edges = t[0] + (t[-1] - t[0]) * np.arange(folds + 1) / folds
    cuts = np.searchsorted(t, edges, side="left")
    cuts[-1] = len(data)
    blocks = []
    for k in range(folds):
        lo, hi = int(cuts[k]), int(cuts[k + 1])
        if hi - lo < 2:
            raise ValueError(f"split_blocks: block {k} of {folds} ([{float(edges[k]):.9g}, {float(edges[k + 1]):.9g}) s) "
                             f"of {_name(data)} holds {hi - lo} sample(s); expected at least 2 (fewer folds?)")
        blocks.append(data.slice(lo, hi))
    return blocks
