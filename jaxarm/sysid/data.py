"""Identification data: synthetic generation, CSV/NPZ logs, and derivative estimation.

Log format (CSV with a header row, or NPZ):

* CSV columns ``t, q1..qn, [qd1..qdn], [qdd1..qddn], tau1..taun`` (any column order, extra
  columns ignored). ``t`` in seconds, strictly increasing; ``q`` in rad (revolute) or m
  (prismatic); ``tau`` in N m or N. Velocities and accelerations are optional, but all of a
  group or none.
* NPZ arrays ``t`` (N,), ``q`` (N, n), optional ``qd`` (N, n) and ``qdd`` (N, n), ``tau`` (N, n).

``load_log`` raises ``LogFormatError`` (a ``ValueError``) naming the file and the problem:
a missing column/array, a non-finite value (with its row and column), time that does not
strictly increase (with the first offending row), time that is not uniformly spaced (every step
within ``STEP_RTOL`` = 1e-6 of the median; the first irregular step, in plain numbers), arrays of
mismatched lengths, or a joint count that differs from the robot's.

When velocities/accelerations are absent, ``estimate_derivatives`` fits a local polynomial of
degree ``polyorder`` over a centred window of ``window`` samples at every sample and
differentiates it (Savitzky & Golay 1964; ``scipy.signal.savgol_filter``). The filter is
symmetric (zero phase: no time lag, which matters because a lag between q, qdd and tau biases
the inertial estimates). It is exact for polynomials of degree <= polyorder, attenuates
content above roughly ``(polyorder + 1) / (3.2 window dt)`` Hz (Schafer 2011, "What is a
Savitzky-Golay filter?", IEEE Signal Processing Magazine), and amplifies white encoder noise
of std ``sigma`` into qdd noise of order ``sigma / (window^2.5 dt^2)`` times a constant of a few
units to a few tens; the same filter is applied to ``tau`` when ``filter_torque`` is set, so that
torque and accelerations share its (small) amplitude distortion. ``docs/sysid.md`` quotes the
accuracy it reaches on the shipped configs.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.dynamics import inverse_dynamics, mass_matrix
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
    "estimate_derivatives",
    "with_derivatives",
]


class LogFormatError(ValueError):
    """A joint log (CSV/NPZ) is missing data or holds invalid values."""


@dataclasses.dataclass(frozen=True)
class SysIdData:
    """A joint log.

    Attributes:
        t: (N,) times [s]
        q: (N, n) joint positions [rad | m]
        tau: (N, n) joint efforts [N m | N]
        qd, qdd: (N, n) velocities / accelerations, or None when not logged
    """

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None

    @property
    def dof(self) -> int:
        return int(self.q.shape[1])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def slice(self, start: int, stop: int) -> "SysIdData":
        """Samples ``start:stop``."""
        cut = lambda x: None if x is None else x[start:stop]
        return SysIdData(t=self.t[start:stop], q=self.q[start:stop], tau=self.tau[start:stop],
                         qd=cut(self.qd), qdd=cut(self.qdd))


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


def _check_arrays(origin, t, q, tau, qd, qdd, dof):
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
        raise LogFormatError(f"{origin}: time must strictly increase; t[{k + 1}] = {float(t[k + 1])!r} "
                             f"follows t[{k}] = {float(t[k])!r}")
    irregular = uneven_steps(t)
    if irregular is not None:
        raise LogFormatError(f"{origin}: {irregular}")


# Relative tolerance on the sample interval: the derivative filter, the simulator and the
# shooting fit all assume one fixed step.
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
            f"t[{k + 1}] - t[{k}] = {float(t[k + 1]):.9g} - {float(t[k]):.9g} = {float(steps[k]):.9g} s; "
            "resample the log to a fixed rate")


def _csv_arrays(path):
    with open(path, newline="") as handle:
        reader = csv.reader(handle)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise LogFormatError(f"{path}: empty file; expected a header row t, q1..qn, tau1..taun") from None
        rows = []
        for number, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(header):
                raise LogFormatError(f"{path}: line {number} has {len(row)} fields; the header has {len(header)} "
                                     "(mismatched lengths)")
            try:
                rows.append([float(x) if x.strip() else np.nan for x in row])
            except ValueError as err:
                raise LogFormatError(f"{path}: line {number}: {err}") from None
    data = np.array(rows, dtype=np.float64).reshape(-1, len(header))
    columns = {name: data[:, k] for k, name in enumerate(header)}

    def group(prefix, required):
        keys = sorted((k for k in columns if k.startswith(prefix) and k[len(prefix):].isdigit()),
                      key=lambda k: int(k[len(prefix):]))
        if not keys:
            if required:
                raise LogFormatError(f"{path}: no {prefix}1..{prefix}n columns; header is {header} "
                                     f"(expected t, q1..qn, [qd1..qdn], [qdd1..qddn], tau1..taun)")
            return None
        expected = [f"{prefix}{j + 1}" for j in range(len(keys))]
        if keys != expected:
            raise LogFormatError(f"{path}: columns {keys} are not {expected}: a joint column is missing")
        return np.stack([columns[k] for k in keys], axis=1)

    if "t" not in columns:
        raise LogFormatError(f"{path}: no 't' column; header is {header}")
    return columns["t"], group("q", True), group("tau", True), group("qd", False), group("qdd", False)


def load_log(path: str | Path, dof: int | None = None) -> SysIdData:
    """Read a CSV or NPZ joint log (module docstring), validating it.

    Args:
        path: ``.csv`` or ``.npz`` file.
        dof: expected joint count (the robot's), or None.

    Raises:
        LogFormatError: with the file, the problem and the offending value.
    """
    path = Path(path)
    if not path.is_file():
        raise LogFormatError(f"{path}: no such log file")
    if path.suffix.lower() == ".csv":
        t, q, tau, qd, qdd = _csv_arrays(path)
    elif path.suffix.lower() == ".npz":
        with np.load(path) as archive:
            missing = [k for k in ("t", "q", "tau") if k not in archive.files]
            if missing:
                raise LogFormatError(f"{path}: missing array(s) {missing}; it holds {archive.files} "
                                     "(expected t, q, [qd], [qdd], tau)")
            get = lambda k: np.asarray(archive[k], dtype=np.float64) if k in archive.files else None
            t, q, tau, qd, qdd = get("t"), get("q"), get("tau"), get("qd"), get("qdd")
    else:
        raise LogFormatError(f"{path}: unknown log format {path.suffix!r}; expected .csv or .npz")
    _check_arrays(str(path), t, q, tau, qd, qdd, dof)
    if (qd is None) != (qdd is None):
        raise LogFormatError(f"{path}: log has {'qd' if qd is not None else 'qdd'} but not "
                             f"{'qdd' if qd is not None else 'qd'}; give both or neither")
    return SysIdData(t=t, q=q, tau=tau, qd=qd, qdd=qdd)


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


def estimate_derivatives(t: np.ndarray, q: np.ndarray, window: int = 31, polyorder: int = 4):
    """Zero-phase Savitzky-Golay smoothing and differentiation (module docstring).

    Args:
        t: (N,) uniformly spaced times [s]; q: (N, n) positions.
        window: odd window length in samples; polyorder: local polynomial degree (< window).

    Returns:
        q_smooth, qd, qdd: each (N, n).
    """
    from scipy.signal import savgol_filter

    if window % 2 == 0 or window <= polyorder:
        raise ValueError(f"estimate_derivatives: window={window} must be odd and > polyorder={polyorder}")
    if q.shape[0] < window:
        raise ValueError(f"estimate_derivatives: {q.shape[0]} samples < window={window}")
    irregular = uneven_steps(t)
    if irregular is not None:
        raise ValueError(f"estimate_derivatives: {irregular}")
    dt = float(np.mean(np.diff(t)))
    smooth = lambda x, d: savgol_filter(x, window, polyorder, deriv=d, delta=dt, axis=0, mode="interp")
    return smooth(q, 0), smooth(q, 1), smooth(q, 2)


def with_derivatives(data: SysIdData, window: int = 31, polyorder: int = 4,
                     filter_torque: bool = True, trim: bool = True) -> SysIdData:
    """A log with qd, qdd estimated by ``estimate_derivatives`` (q smoothed too).

    Args:
        filter_torque: smooth tau with the same filter (parallel filtering keeps tau and the
            regressor consistent).
        trim: drop ``window // 2`` samples at each end, where the fit is one-sided.
    """
    from scipy.signal import savgol_filter

    q, qd, qdd = estimate_derivatives(data.t, data.q, window, polyorder)
    tau = savgol_filter(data.tau, window, polyorder, axis=0, mode="interp") if filter_torque else data.tau
    out = SysIdData(t=data.t, q=q, tau=tau, qd=qd, qdd=qdd)
    if trim:
        half = window // 2
        out = out.slice(half, len(out) - half)
    return out
