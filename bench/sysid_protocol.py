"""Identification benchmark in BIRDy's protocol: OLS, WLS, IDIM-IV and the physically consistent fit.

Run from the repository root (tooling, not installed with the package)::

    python bench/sysid_protocol.py                               # puma560 and panda, 10 draws, + the anchor row
    python bench/sysid_protocol.py --robots puma560 --draws 5    # one robot
    python bench/sysid_protocol.py --quick                       # 2 draws of 6 s, 50 fit steps: a smoke run

In pieces, each a separate process (how docs/sysid-benchmark.md's table was made)::

    python bench/sysid_protocol.py --robots puma560
    python bench/sysid_protocol.py --robots panda --no-anchor --merge
    python bench/sysid_protocol.py --robots panda --anchor-only --merge

It writes ``docs/bench/sysid_protocol.json`` (``--out``; ``--quick`` writes
``runs/bench/sysid_protocol_quick.json``) and prints the markdown tables of
``docs/sysid-benchmark.md``.

The protocol (BIRDy, "Benchmark for Identification of Robot Dynamics": Leboutet, Roux, Janot,
Guadarrama-Olvera & Cheng, "Inertial Parameter Identification in Robotics: A Survey", Applied
Sciences 11(9), 4303, 2021; the numbers are those of github.com/TUM-ICS/BIRDy,
``Utils/SymbolicModelData/RobotDescriptionFiles/TX40.m`` and ``run_identification_benchmark.m``):

* sampling at 1 kHz;
* encoder noise, white, per joint ``[0.057, 0.057, 0.122, 0.114, 0.122, 0.172]`` mdeg (BIRDy's
  TX40; a seventh joint gets the sixth's value; ``--encoder-mdeg X`` sets one value for all);
* torque noise, white, ``0.05 N m`` per joint (BIRDy) **plus** our relative 1 % of each joint's
  RMS torque over the training log, independent, so the per-joint std is
  ``sigma_j = sqrt(0.05^2 + (0.01 rms_j)^2)``; the held-out log has the same sensor, same ``sigma_j``.

What is ours, not BIRDy's: the excitation (a random 5-harmonic Fourier series of period 10 s,
``fit_to_limits`` to 90 % of the position, velocity and effort limits, as configs/sysid/*.yaml);
the data are the inverse dynamics of the true model sampled along it (BIRDy simulates a PID loop
at 5 kHz with the noisy positions fed back); 20 s of training data (BIRDy: 10 s) and a 10 s
held-out log starting at 3.3 s (another phase of the period); velocities and accelerations by the
zero-phase Savitzky-Golay filter (window 251, degree 4; BIRDy: a 4th-order Butterworth at 50 Hz
and central differences), every 10th sample kept.

Each noise draw puts new encoder and torque noise on the same noise-free training and held-out
logs. Estimators per draw, all on the base parameters of the true model's structure:

* ``OLS``, ``WLS`` -- ``jaxarm.sysid.least_squares`` (WLS: per-joint weights re-estimated);
* ``IV`` -- IDIM-IV (Janot, Vandanjon & Gautier 2014): on draw 0, ``idim_iv`` re-simulates the
  estimate in closed loop until no base parameter moves by more than 0.05 SE (at most 2
  simulations); its final instruments serve every draw (a noise-free simulation, independent of
  every draw's noise; a closed-loop simulation of 20 s costs 1-1.5 min here, too much per draw);
* ``consistent`` -- ``fit_consistent`` on the WLS objective (PC-WLS in BIRDy's terms), started
  and pulled (on the directions the data cannot see) toward a prior: the truth with every
  parameter off by up to +-30 % (uniform), a new prior per draw;
* ``mass-only`` (anchor only) -- the link masses by WLS with everything else (COM, inertia about
  the COM, friction, armature) known: the problem in which "link masses recovered to x %" is a
  statement about the data.

Reported per draw and summarised as mean and std over the draws: relative errors of the base
parameters per group (``||est_g - true_g|| / ||true_g||``, groups by the *leading* standard
parameter of each base parameter: mass/first moment, rotational inertia, armature, viscous,
Coulomb; and over all of them), the largest relative error among the well-excited ones
(WLS relative standard error < 1 %), and the held-out torque RMSE per joint, in N m and over the
noise std ``sigma_j`` (1 is the floor: the noise itself). For the consistent fit also the
standard parameters per group -- link masses (mean of ``|dm_i| / m_i``), first moments,
rotational inertias about the frame origins, armature, viscous, Coulomb (norm ratio) -- next to
the prior's, and whether every link is physically consistent.

Identifiability of link masses: ``m_i`` is identifiable from joint torques iff its unit vector
lies in the row space of the base-parameter map ``K`` (``theta_b = K theta``), i.e. iff ``m_i``
is a fixed linear function of identifiable combinations; the distance ``||(1 - K^+ K) e_i||`` is
reported per mass. On a fixed-base arm a mass enters the torques only through regrouped
combinations with first moments and inertias (Khalil & Dombre 2002, ch. 12), so none is
identifiable on its own; what the consistent fit returns for them is the prior's value moved
only as far as the physical-consistency constraints and the identifiable combinations force.

``main`` runs inside ``jax.enable_x64(True)`` (scoped; as scripts/sysid_studies.py): importing
this file changes nothing in JAX's configuration.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import re
import sys
import time
import warnings
from pathlib import Path

import numpy as np

# BIRDy's TX40 encoder noise std per joint [mdeg] (TX40.m, "sd_q"; 0.057 ... 0.172 mdeg).
BIRDY_ENCODER_MDEG = (0.057, 0.057, 0.122, 0.114, 0.122, 0.172)
BIRDY_TORQUE_NOISE = 0.05   # [N m], BIRDy's "sd_tau" on every joint
RAD_PER_MDEG = np.pi / 180.0e3

BASE_GROUPS = ("m, first moment", "rotational inertia", "armature", "viscous", "Coulomb")
STANDARD_GROUPS = ("mass", "first moment", "rotational inertia", "armature", "viscous", "Coulomb")
ESTIMATORS = ("OLS", "WLS", "IV", "consistent")
# Masses-only fit: a link mass counts as determined by the data when its WLS relative standard error
# (mean over draws) is below this. On the panda at 5 % torque noise the gap is wide: m1 and m2 have
# 2300 % and 53 %, m3..m7 at most 1 %, so any limit between 2 % and 50 % picks the same links.
MASS_SE_LIMIT = 0.1


@dataclasses.dataclass(frozen=True)
class Protocol:
    """One benchmark setting (units in brackets; defaults: the table of docs/sysid-benchmark.md).

    Attributes:
        rate: sampling rate [Hz]; duration, heldout_duration: log lengths [s]; heldout_start [s].
        harmonics, period [s], margin, optimize_steps: the excitation (``random_fourier``,
            ``fit_to_limits``, ``optimize_excitation`` when ``optimize_steps > 0``).
        encoder_mdeg: one encoder noise std for every joint [mdeg], or None for BIRDy's per joint.
        torque_abs [N m | N], torque_rel (fraction of each joint's RMS torque): the two
            independent torque-noise components.
        window, polyorder, decimate: Savitzky-Golay derivative filter and decimation.
        prior_perturbation: the consistent fit's prior is the truth times ``1 + U(-p, p)``.
        fit_steps, chi2_tol: Levenberg-Marquardt budget and chi^2 stop rule of the consistent fit.
        iv_iterations, iv_tol: IDIM-IV closed-loop simulations at most, stop rule [SE].
        seed: excitation seed; noise and prior seeds derive from it and the draw.
    """

    rate: float = 1000.0
    duration: float = 20.0
    heldout_duration: float = 10.0
    heldout_start: float = 3.3
    harmonics: int = 5
    period: float = 10.0
    margin: float = 0.1
    optimize_steps: int = 0
    encoder_mdeg: float | None = None
    torque_abs: float = BIRDY_TORQUE_NOISE
    torque_rel: float = 0.01
    window: int = 251
    polyorder: int = 4
    decimate: int = 10
    prior_perturbation: float = 0.3
    fit_steps: int = 300
    chi2_tol: float = 1e-4
    iv_iterations: int = 2
    iv_tol: float = 0.05
    seed: int = 0


# ---------------------------------------------------------------- noise model

def encoder_sigma(dof: int, mdeg: float | None = None) -> np.ndarray:
    """(n,) encoder noise std [rad] (a prismatic joint gets the same number in m).

    BIRDy's TX40 values per joint when ``mdeg`` is None (joints beyond the sixth repeat the
    sixth's: the wrist encoders are the noisiest there), else ``mdeg`` on every joint.
    """
    if mdeg is not None:
        return np.full(dof, float(mdeg) * RAD_PER_MDEG)
    values = list(BIRDY_ENCODER_MDEG[:dof]) + [BIRDY_ENCODER_MDEG[-1]] * max(0, dof - len(BIRDY_ENCODER_MDEG))
    return np.asarray(values) * RAD_PER_MDEG


def torque_sigma(clean_tau: np.ndarray, absolute: float, relative: float) -> np.ndarray:
    """(n,) std of the sum of two independent white noises: ``absolute`` [N m | N] and
    ``relative`` times each joint's RMS torque of the noise-free (N, n) ``clean_tau``."""
    rms = np.sqrt(np.mean(np.asarray(clean_tau) ** 2, axis=0))
    return np.sqrt(absolute**2 + (relative * rms) ** 2)


def noisy_log(clean, q_sigma: np.ndarray, tau_sigma: np.ndarray, rng: np.random.Generator):
    """``clean`` (a ``SysIdData``) with white noise of (n,) std ``q_sigma`` on q and ``tau_sigma``
    on tau; velocities and accelerations dropped (they come from the filter, as from encoders)."""
    from jaxarm.sysid import SysIdData

    q = clean.q + q_sigma[None, :] * rng.standard_normal(clean.q.shape)
    tau = clean.tau + tau_sigma[None, :] * rng.standard_normal(clean.tau.shape)
    return SysIdData(t=clean.t, q=q, tau=tau)


def prepare(data, protocol: Protocol):
    """Savitzky-Golay qd, qdd (one-sided ends trimmed), then every ``decimate``-th sample.

    Returns:
        ``SysIdData`` with q (smoothed), qd, qdd and the *measured* (unfiltered) tau.
    """
    from jaxarm.sysid import SysIdData, with_derivatives

    f = with_derivatives(SysIdData(t=data.t, q=data.q, tau=data.tau), protocol.window, protocol.polyorder,
                         filter_torque=False)
    k = protocol.decimate
    return SysIdData(t=f.t[::k], q=f.q[::k], tau=f.tau[::k], qd=f.qd[::k], qdd=f.qdd[::k])


# ---------------------------------------------------------------- parameter groups and metrics

def _kind(name: str) -> str:
    """Standard-parameter name (``m3``, ``XZ5``, ``Ia2``, ...) -> its group in ``STANDARD_GROUPS``."""
    stem = name.rstrip("0123456789")
    return {"m": "mass", "mx": "first moment", "my": "first moment", "mz": "first moment",
            "Ia": "armature", "fv": "viscous", "fc": "Coulomb"}.get(stem, "rotational inertia")


def standard_groups(names) -> dict:
    """Group -> (k,) indices into the (13 n,) standard vector, every index in exactly one group."""
    kinds = [_kind(n) for n in names]
    return {g: np.array([i for i, k in enumerate(kinds) if k == g], dtype=int) for g in STANDARD_GROUPS}


def base_groups(bp) -> dict:
    """Group -> indices of the base parameters, by each one's leading (independent) standard
    parameter: ``ZZ2 + Ia2 + 0.4318*mx2`` counts as rotational inertia. Mass and first moments
    share a group because masses only ever enter regrouped with first moments."""
    kinds = [_kind(bp.names[k]) for k in bp.independent]
    kinds = ["m, first moment" if k in ("mass", "first moment") else k for k in kinds]
    return {g: np.array([i for i, k in enumerate(kinds) if k == g], dtype=int) for g in BASE_GROUPS}


def norm_error(estimate, truth) -> float:
    """``||estimate - truth|| / ||truth||`` (nan for an empty or all-zero group)."""
    estimate, truth = np.asarray(estimate, float), np.asarray(truth, float)
    scale = float(np.linalg.norm(truth))
    return float(np.linalg.norm(estimate - truth) / scale) if truth.size and scale > 0 else float("nan")


def mass_identifiability(bp, dof: int) -> np.ndarray:
    """(n,) distance ``||(1 - K^+ K) e_{m_i}||`` of each link mass's unit vector from the row space
    of the base-parameter map ``K``: 0 iff ``m_i`` is a linear function of the base parameters
    (identifiable from joint torques), 1 when nothing of it is."""
    K = np.asarray(bp.projection)
    P = np.linalg.pinv(K) @ K
    cols = 10 * np.arange(dof)
    return np.linalg.norm(np.eye(K.shape[1])[:, cols] - P[:, cols], axis=0)


def mass_directions(robot) -> tuple:
    """(theta_fixed (13 n,), B (13 n, n)) with ``robot_to_theta`` at masses ``m`` equal to
    ``theta_fixed + B m`` when each link's COM and inertia about the COM, the friction and the
    armature are held at the robot's: per link ``[m, m c, I_C + m S(c)^T S(c)]`` is affine in m."""
    import jax.numpy as jnp

    from jaxarm.sysid import robot_to_theta

    n = robot.dof
    theta = np.asarray(robot_to_theta(robot))
    unit = np.asarray(robot_to_theta(robot.replace_unchecked(mass=jnp.ones_like(robot.mass))))
    zero = np.asarray(robot_to_theta(robot.replace_unchecked(mass=jnp.zeros_like(robot.mass))))
    B = np.zeros((13 * n, n))
    for i in range(n):  # link i's 10 entries scale with its own mass only
        B[10 * i: 10 * i + 10, i] = unit[10 * i: 10 * i + 10] - zero[10 * i: 10 * i + 10]
    return zero, B


def _base_metrics(theta_b, truth_b, groups, well, Wh_b, tau_meas, tau_sigma, dof) -> dict:
    from jaxarm.sysid import relative_errors, torque_rmse

    rel = relative_errors(theta_b, truth_b)
    rmse = torque_rmse((Wh_b @ theta_b).reshape(-1, dof), tau_meas)
    return {"groups": {g: norm_error(np.asarray(theta_b)[i], truth_b[i]) for g, i in groups.items()},
            "all": norm_error(theta_b, truth_b), "theta_b": np.asarray(theta_b).tolist(),
            "max_rel_well_excited": float(rel[well].max()) if well.any() else float("nan"),
            "heldout_rmse": rmse.tolist(), "heldout_rmse_over_noise": (rmse / tau_sigma).tolist()}


def _standard_metrics(theta, truth, groups, identifiable) -> dict:
    theta, truth = np.asarray(theta, float), np.asarray(truth, float)
    m = groups["mass"]
    # A massless link (the PUMA's link 1) has no relative mass error; it is left out of the means.
    massive = truth[m] > 0
    mass_rel = np.where(massive, np.abs(theta[m] - truth[m]) / np.where(massive, truth[m], 1.0), np.nan)
    out = {g: norm_error(theta[i], truth[i]) for g, i in groups.items() if g != "mass"}
    chosen = identifiable & massive
    out.update(mass_mean_rel=float(np.nanmean(mass_rel)), mass_rel=mass_rel.tolist(),
               mass_mean_rel_identifiable=float(mass_rel[chosen].mean()) if chosen.any() else None)
    return out


# ---------------------------------------------------------------- one robot

@dataclasses.dataclass(frozen=True)
class Experiment:
    """What every draw shares: the true model, the excitation, the noise-free logs, the base
    parameters, the noise stds and IDIM-IV's instruments (None until ``with_instruments``)."""

    robot: object
    protocol: Protocol
    traj: object
    train_clean: object
    heldout_clean: object
    bp: object
    q_sigma: np.ndarray
    tau_sigma: np.ndarray
    timings: dict
    instruments: np.ndarray | None = None
    iv_changes: tuple = ()


def _load(robot):
    import jaxarm

    if not isinstance(robot, str):
        return robot
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return jaxarm.load_robot(robot)


def build_experiment(robot, protocol: Protocol, progress: bool = False) -> Experiment:
    """Excitation, noise-free logs (inverse dynamics of the truth along it), base parameters from
    the filtered noise-free training regressor, noise stds. ``robot``: a bundled name or a Robot."""
    from jaxarm.sysid import (base_parameters, fit_to_limits, generate_data, optimize_excitation, random_fourier,
                              stacked_regressor)

    robot, p, timings = _load(robot), protocol, {}
    start = time.perf_counter()
    traj = fit_to_limits(robot, random_fourier(robot, p.harmonics, p.period, seed=p.seed), margin=p.margin)
    if p.optimize_steps > 0:
        traj, _ = optimize_excitation(robot, traj, base_parameters(robot, seed=p.seed).independent,
                                      steps=p.optimize_steps, margin=p.margin, progress=progress)
    timings["excitation_s"] = time.perf_counter() - start
    start = time.perf_counter()
    _, train, _ = generate_data(robot, traj, duration=p.duration, rate=p.rate, seed=p.seed)
    _, heldout, _ = generate_data(robot, traj, duration=p.heldout_duration, rate=p.rate, start=p.heldout_start,
                                  seed=p.seed)
    timings["data_s"] = time.perf_counter() - start
    start = time.perf_counter()
    c = prepare(train, p)
    bp = base_parameters(robot, np.asarray(stacked_regressor(robot, c.q, c.qd, c.qdd)))
    timings["regressor_compile_and_base_parameters_s"] = time.perf_counter() - start
    return Experiment(robot=robot, protocol=p, traj=traj, train_clean=train, heldout_clean=heldout, bp=bp,
                      q_sigma=encoder_sigma(robot.dof, p.encoder_mdeg),
                      tau_sigma=torque_sigma(train.tau, p.torque_abs, p.torque_rel), timings=timings)


def draw_data(exp: Experiment, draw: int):
    """Draw ``draw``'s noisy logs, filtered: (W (N n, 13 n), y (N n,), Wh (M n, 13 n), tau_h (M, n))."""
    from jaxarm.sysid import stacked_regressor

    p = exp.protocol
    out = []
    for which, clean in enumerate((exp.train_clean, exp.heldout_clean)):
        rng = np.random.default_rng([p.seed, draw, which])
        d = prepare(noisy_log(clean, exp.q_sigma, exp.tau_sigma, rng), p)
        out += [np.asarray(stacked_regressor(exp.robot, d.q, d.qd, d.qdd)), d.tau]
    W, tau, Wh, tau_h = out
    return W, tau.reshape(-1), Wh, tau_h


def with_instruments(exp: Experiment, W, y) -> Experiment:
    """IDIM-IV on one draw's (W, y): closed-loop simulations of the estimate (the library's
    ``simulated_instruments``, RK4 at the log's 1 ms, the truth's feed-forward + inertia-scaled PD),
    starting from WLS; returns the experiment with the final instruments."""
    from jaxarm.sysid import least_squares, robot_to_theta
    from jaxarm.sysid.estimators import idim_iv, simulated_instruments

    p, bp = exp.protocol, exp.bp
    start = time.perf_counter()
    Wb = np.asarray(bp.base_regressor(W))
    wls = least_squares(Wb, y, exp.robot.dof, weighted=True)
    # The instruments depend on the base parameters only; the rest of the simulated model is the truth's.
    instruments = simulated_instruments(exp.robot, bp, np.asarray(robot_to_theta(exp.robot)), exp.traj,
                                        exp.train_clean.t, lambda d: prepare(d, p), integrator="rk4", substeps=1)
    fit = idim_iv(Wb, y, exp.robot.dof, instruments, wls, weighted=True, iterations=p.iv_iterations, tol=p.iv_tol)
    timings = dict(exp.timings, idim_iv_s=time.perf_counter() - start, idim_iv_simulations=fit.iterations)
    return dataclasses.replace(exp, instruments=fit.instruments, iv_changes=tuple(fit.changes), timings=timings)


def run_draw(exp: Experiment, draw: int, estimators=ESTIMATORS, mass_only: bool = False) -> dict:
    """All estimators on one noise draw; metrics per estimator (module docstring)."""
    from jaxarm.sysid import fit_consistent, instrumental_variables, is_physically_consistent, least_squares
    from jaxarm.sysid import robot_to_theta

    robot, p, bp, dof = exp.robot, exp.protocol, exp.bp, exp.robot.dof
    theta = np.asarray(robot_to_theta(robot))
    truth_b = np.asarray(bp.base(theta))
    bgroups, sgroups = base_groups(bp), standard_groups(bp.names)
    identifiable = mass_identifiability(bp, dof) < 1e-6
    W, y, Wh, tau_h = draw_data(exp, draw)
    Wb, Whb = np.asarray(bp.base_regressor(W)), np.asarray(bp.base_regressor(Wh))
    seconds, results = {}, {}
    start = time.perf_counter()
    wls = least_squares(Wb, y, dof, weighted=True)
    seconds["WLS"] = time.perf_counter() - start
    well = wls.std / np.maximum(np.abs(wls.theta), 1e-300) < 0.01
    metrics = lambda tb: _base_metrics(tb, truth_b, bgroups, well, Whb, tau_h, exp.tau_sigma, dof)
    if "OLS" in estimators:
        start = time.perf_counter()
        results["OLS"] = metrics(least_squares(Wb, y, dof, weighted=False).theta)
        seconds["OLS"] = time.perf_counter() - start
    if "WLS" in estimators:
        results["WLS"] = metrics(wls.theta)
    if "IV" in estimators:
        if exp.instruments is None:
            raise ValueError("run_draw: IV needs the experiment's instruments (with_instruments)")
        start = time.perf_counter()
        results["IV"] = metrics(instrumental_variables(Wb, y, exp.instruments, dof, weighted=True).theta)
        seconds["IV"] = time.perf_counter() - start
    out = {"draw": draw, "well_excited": int(well.sum())}
    if "consistent" in estimators:
        rng = np.random.default_rng([p.seed, draw, 2])
        prior = theta * (1.0 + p.prior_perturbation * rng.uniform(-1.0, 1.0, theta.shape))
        start = time.perf_counter()
        fit = fit_consistent(W, y, dof, prior, projection=bp.projection, weights=1.0 / wls.joint_sigma,
                             steps=p.fit_steps, chi2_tol=p.chi2_tol)
        seconds["consistent"] = time.perf_counter() - start
        results["consistent"] = metrics(np.asarray(bp.base(fit.theta)))
        results["prior"] = metrics(np.asarray(bp.base(prior)))
        out["standard"] = {"consistent": _standard_metrics(fit.theta, theta, sgroups, identifiable),
                           "prior": _standard_metrics(prior, theta, sgroups, identifiable)}
        out["consistent_fit"] = {"physical": bool(is_physically_consistent(fit.theta).all()),
                                 "iterations": fit.convergence.iterations, "converged": fit.convergence.converged}
    if mass_only:
        start = time.perf_counter()
        fixed, B = mass_directions(robot)
        ls = least_squares(W @ B, y - W @ fixed, dof, weighted=True)
        seconds["mass-only"] = time.perf_counter() - start
        m = np.asarray(robot.mass)
        scale = np.where(m > 0, m, np.nan)  # a massless link has no relative error
        out["mass_only"] = {"mass_rel": (np.abs(ls.theta - m) / scale).tolist(),
                            "mass_rel_se": (ls.std / scale).tolist()}
    out.update(base=results, seconds=seconds)
    return out


def _mean_std(values) -> dict | None:
    """Mean and std (population) of the finite values; None when there are none."""
    v = np.asarray([np.nan if x is None else x for x in values], dtype=float)
    v = v[np.isfinite(v)]
    return {"mean": float(v.mean()), "std": float(v.std()), "n": int(v.size)} if v.size else None


def summarize(draws: list) -> dict:
    """Mean and std over draws of every scalar metric; per-joint lists averaged per joint."""
    summary = {"base": {}, "standard": {}}
    for est in draws[0]["base"]:
        rows = [d["base"][est] for d in draws]
        s = {g: _mean_std([r["groups"][g] for r in rows]) for g in rows[0]["groups"]}
        s = {"groups": s}
        for key in ("all", "max_rel_well_excited"):
            s[key] = _mean_std([r[key] for r in rows])
        for key in ("heldout_rmse", "heldout_rmse_over_noise"):
            per_joint = np.asarray([r[key] for r in rows])
            s[key] = {"per_joint_mean": per_joint.mean(axis=0).tolist(), "mean_over_joints": _mean_std(per_joint.mean(axis=1)),
                      "max_over_joints": _mean_std(per_joint.max(axis=1))}
        summary["base"][est] = s
    if "standard" in draws[0]:
        for which in ("consistent", "prior"):
            rows = [d["standard"][which] for d in draws]
            s = {k: _mean_std([r[k] for r in rows]) for k in rows[0] if k != "mass_rel"}
            s["mass_rel_per_link_mean"] = np.mean(np.asarray([r["mass_rel"] for r in rows], dtype=float), axis=0).tolist()
            summary["standard"][which] = s
        fits = [d["consistent_fit"] for d in draws]
        summary["consistent_fit"] = {"physical_all_draws": all(f["physical"] for f in fits),
                                     "iterations": _mean_std([f["iterations"] for f in fits]),
                                     "converged_draws": int(sum(f["converged"] for f in fits))}
    if "mass_only" in draws[0]:
        rel = np.asarray([d["mass_only"]["mass_rel"] for d in draws], dtype=float)
        se = np.asarray([d["mass_only"]["mass_rel_se"] for d in draws], dtype=float)
        determined = se.mean(axis=0) < MASS_SE_LIMIT  # nan (massless link) compares False
        summary["mass_only"] = {"mass_mean_rel": _mean_std(np.nanmean(rel, axis=1)),
                                "mass_rel_per_link_mean": rel.mean(axis=0).tolist(),
                                "mass_rel_se_per_link_mean": se.mean(axis=0).tolist(),
                                "determined": determined.tolist(), "determined_rel_se_limit": MASS_SE_LIMIT,
                                "mass_mean_rel_determined": _mean_std(rel[:, determined].mean(axis=1))
                                if determined.any() else None}
    return summary


def filter_bias(exp: Experiment) -> dict:
    """The filter's own bias: noise-free positions and efforts through the same filter and the true
    noise weights; the WLS estimate's distance from the truth in units of the exact WLS standard
    errors of the noise model (noise-free regressor, known ``sigma_j``)."""
    from jaxarm.sysid import robot_to_theta, stacked_regressor

    bp, dof = exp.bp, exp.robot.dof
    c = prepare(exp.train_clean, exp.protocol)
    Wb = np.asarray(bp.base_regressor(np.asarray(stacked_regressor(exp.robot, c.q, c.qd, c.qdd))))
    w = np.tile(1.0 / exp.tau_sigma, len(c))
    theta_c = np.linalg.lstsq(Wb * w[:, None], c.tau.reshape(-1) * w, rcond=None)[0]
    se = np.sqrt(np.diagonal(np.linalg.inv((Wb * w[:, None]).T @ (Wb * w[:, None]))))
    z = (theta_c - np.asarray(bp.base(robot_to_theta(exp.robot)))) / se
    k = int(np.argmax(np.abs(z)))
    return {"max_abs_z": float(np.abs(z[k])), "parameter": bp.labels[k]}


def run_protocol(robot, protocol: Protocol = Protocol(), draws: int = 10, estimators=ESTIMATORS,
                 mass_only: bool = False, progress: bool = False, experiment: Experiment | None = None) -> dict:
    """The benchmark on one robot at one noise setting.

    Args:
        robot: bundled name or ``Robot`` (the truth). protocol: the setting. draws: noise draws.
        estimators: subset of ``ESTIMATORS``; WLS always runs (the weights and the well-excited set).
        mass_only: also the masses-only WLS (COM, inertia about the COM, friction, armature known).
        experiment: reuse one built for the same robot (its protocol's noise fields are replaced by
            ``protocol``'s; the logs, excitation and instruments are kept).

    Returns:
        JSON-ready dict: protocol, robot facts, timings, per-draw results and their summary.
    """
    from tqdm.auto import tqdm

    from jaxarm.sysid import robot_to_theta

    start = time.perf_counter()
    exp = build_experiment(robot, protocol, progress) if experiment is None else dataclasses.replace(
        experiment, protocol=protocol, q_sigma=encoder_sigma(experiment.robot.dof, protocol.encoder_mdeg),
        tau_sigma=torque_sigma(experiment.train_clean.tau, protocol.torque_abs, protocol.torque_rel))
    if "IV" in estimators and exp.instruments is None:
        exp = with_instruments(exp, *draw_data(exp, 0)[:2])
    rows = [run_draw(exp, k, estimators, mass_only)
            for k in tqdm(range(draws), desc=f"{exp.robot.name} draws", disable=not progress)]
    bp, dof = exp.bp, exp.robot.dof
    distance = mass_identifiability(bp, dof)
    totals = {k: float(sum(r["seconds"].get(k, 0.0) for r in rows)) for k in rows[0]["seconds"]}
    return {
        "robot": exp.robot.name, "dof": dof, "protocol": dataclasses.asdict(protocol), "draws": draws,
        "encoder_sigma_rad": exp.q_sigma.tolist(), "encoder_sigma_mdeg": (exp.q_sigma / RAD_PER_MDEG).tolist(),
        "torque_sigma": exp.tau_sigma.tolist(),
        "rms_torque": np.sqrt(np.mean(exp.train_clean.tau**2, axis=0)).tolist(),
        "samples": {"train_logged": len(exp.train_clean), "train_fitted": len(prepare(exp.train_clean, protocol)),
                    "heldout_logged": len(exp.heldout_clean), "heldout_fitted": len(prepare(exp.heldout_clean, protocol))},
        "base_count": bp.count, "standard_count": len(bp.names), "unidentifiable": list(bp.unidentifiable),
        "base_labels": list(bp.labels), "base_truth": np.asarray(bp.base(robot_to_theta(exp.robot))).tolist(),
        "base_groups": {g: [bp.labels[i] for i in idx] for g, idx in base_groups(bp).items()},
        "mass_rowspace_distance": distance.tolist(), "mass_identifiable": (distance < 1e-6).tolist(),
        "filter_bias": filter_bias(exp), "iv_changes_se": list(exp.iv_changes),
        "timings": dict(exp.timings, estimator_totals_s=totals, wall_s=time.perf_counter() - start),
        "summary": summarize(rows), "per_draw": rows,
    }


# ---------------------------------------------------------------- tables

def _pm(s, scale=100.0, digits=2) -> str:
    if s is None or not np.isfinite(s["mean"]):
        return "n/a"
    return f"{scale * s['mean']:.{digits}f} ± {scale * s['std']:.{digits}f}"


def tables(results: list) -> str:
    """Markdown tables of ``run_protocol`` results (percentages: mean ± std over draws)."""
    lines = []
    for r in results:
        s, label = r["summary"], r.get("label", r["robot"])
        groups = [g for g in BASE_GROUPS if r["base_groups"][g]]
        lines += [f"**{label}** ({r['dof']} joints, {r['base_count']} base parameters of {r['standard_count']}, "
                  f"{r['draws']} draws; torque noise std per joint "
                  + ", ".join(f"{x:.3g}" for x in r["torque_sigma"]) + " N m)", "",
                  "| estimator | " + " | ".join(f"{g} ({len(r['base_groups'][g])}) [%]" for g in groups)
                  + " | all [%] | well-excited, max [%] | held-out RMSE [N m] | RMSE / noise, mean (worst joint) |",
                  "|---" * (len(groups) + 5) + "|"]
        for est, b in s["base"].items():
            rmse = b["heldout_rmse"]["mean_over_joints"]
            ratio, worst = b["heldout_rmse_over_noise"]["mean_over_joints"], b["heldout_rmse_over_noise"]["max_over_joints"]
            lines.append(f"| {est} | " + " | ".join(_pm(b["groups"][g]) for g in groups)
                         + f" | {_pm(b['all'])} | {_pm(b['max_rel_well_excited'])} | "
                         f"{rmse['mean']:.4g} | {ratio['mean']:.3f} ({worst['mean']:.3f}) |")
        lines.append("")
        if s.get("standard"):
            st = s["standard"]
            lines += ["| standard parameters | mass, mean [%] | first moment [%] | rotational inertia [%] | armature [%] "
                      "| viscous [%] | Coulomb [%] |", "|---|---|---|---|---|---|---|"]
            for which in ("consistent", "prior"):
                x = st[which]
                lines.append(f"| {which} | {_pm(x['mass_mean_rel'])} | {_pm(x['first moment'])} | "
                             f"{_pm(x['rotational inertia'])} | {_pm(x['armature'])} | {_pm(x['viscous'])} | "
                             f"{_pm(x['Coulomb'])} |")
            lines.append("")
    return "\n".join(lines)


def anchor_table(r: dict) -> str:
    """The anchor rows: mean relative error of the link masses (percent)."""
    s = r["summary"]
    ident = [i + 1 for i, ok in enumerate(r["mass_identifiable"]) if ok]
    per_fit = ", ".join(f"{100 * x:.1f}" for x in s["standard"]["consistent"]["mass_rel_per_link_mean"])
    per_mo = ", ".join(f"{100 * x:.2f}" for x in s["mass_only"]["mass_rel_per_link_mean"])
    se_mo = ", ".join(f"{100 * x:.2f}" for x in s["mass_only"]["mass_rel_se_per_link_mean"])
    mo = s["mass_only"]
    determined = [i + 1 for i, ok in enumerate(mo["determined"]) if ok]
    lines = ["| estimator | link masses, mean rel. error, all [%] | identifiable / determined masses | their mean [%] "
             "| per link [%] |",
             "|---|---|---|---|---|",
             f"| consistent fit (all 13 n parameters free, +-{100 * r['protocol']['prior_perturbation']:g} % prior) | "
             f"{_pm(s['standard']['consistent']['mass_mean_rel'])} | {ident or 'none'} | "
             f"{_pm(s['standard']['consistent']['mass_mean_rel_identifiable'])} | {per_fit} |",
             f"| its prior | {_pm(s['standard']['prior']['mass_mean_rel'])} | | | "
             + ", ".join(f"{100 * x:.1f}" for x in s["standard"]["prior"]["mass_rel_per_link_mean"]) + " |",
             f"| masses only (COM, inertia about the COM, friction, armature known), WLS | "
             f"{_pm(mo['mass_mean_rel'])} | links {determined} (rel. SE < {100 * mo['determined_rel_se_limit']:g} %) | "
             f"{_pm(mo['mass_mean_rel_determined'], digits=3)} | {per_mo} (rel. SE {se_mo}) |"]
    return "\n".join(lines)


# ---------------------------------------------------------------- command

def dumps(record) -> str:
    """JSON text of a results record: floats to 6 significant digits, lists of numbers on one line
    (per-draw estimates would otherwise take a line per number)."""
    text = json.dumps(_jsonable(record), indent=1)
    return re.sub(r"\[[-+0-9.eE,\snul]*\]", lambda m: "[" + ", ".join(v.strip() for v in m.group(0)[1:-1].split(",")
                                                                     if v.strip()) + "]", text) + "\n"


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(f"{float(x):.6g}")  # 6 digits: the draws' spread is far above
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _run(args) -> int:
    quick = dict(duration=6.0, heldout_duration=4.0, heldout_start=1.3, fit_steps=50) if args.quick else {}
    base = Protocol(encoder_mdeg=args.encoder_mdeg, **quick,
                    **({"fit_steps": args.fit_steps} if args.fit_steps else {}))
    draws = args.draws or (2 if args.quick else 10)
    out = Path(args.out or ("runs/bench/sysid_protocol_quick.json" if args.quick else "docs/bench/sysid_protocol.json"))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    meta = {"date": datetime.date.today().isoformat(), "cores": cores, "load_at_start": os.getloadavg()[0],
            "command": "python bench/sysid_protocol.py " + " ".join(sys.argv[1:])}
    print(f"cores {cores}; load average at start {meta['load_at_start']:.2f}", flush=True)
    results, anchor = [], None
    for name in args.robots:
        start = time.perf_counter()
        exp = build_experiment(name, base, progress=True)
        if not args.anchor_only:
            print(f"== {name}: OLS, WLS, IV, consistent fit; BIRDy noise + 1 % relative", flush=True)
            r = run_protocol(name, base, draws, progress=True, experiment=exp)
            r["label"] = f"{name}, BIRDy noise (0.05 N m + 1 %)"
            r["timings"]["robot_wall_s"] = time.perf_counter() - start
            results.append(r)
            print(tables([r]), flush=True)
        if name == args.anchor_robot and not args.no_anchor:
            start = time.perf_counter()
            print(f"== {name}: anchor, 5 % relative torque noise", flush=True)
            p = dataclasses.replace(base, torque_abs=0.0, torque_rel=0.05)
            anchor = run_protocol(name, p, draws, estimators=("WLS", "consistent"), mass_only=True, progress=True,
                                  experiment=exp)
            anchor["label"] = f"{name}, anchor: 5 % torque noise (relative), BIRDy encoder noise"
            anchor["timings"]["robot_wall_s"] = time.perf_counter() - start
            print(tables([anchor]), flush=True)
            print(anchor_table(anchor), flush=True)
    meta["load_at_end"] = os.getloadavg()[0]
    record = {"runs": [meta], "results": results, "anchor": anchor}
    if args.merge and out.is_file():
        # Pieces of one benchmark run in separate processes (each under ~10 min on the shared machine).
        old = json.loads(out.read_text())
        labels = {r["label"] for r in results}
        record = {"runs": old.get("runs", []) + [meta],
                  "results": [r for r in old.get("results", []) if r["label"] not in labels] + results,
                  "anchor": anchor if anchor is not None else old.get("anchor")}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dumps(record))
    print(f"wrote {out}; load average at end {meta['load_at_end']:.2f}")
    return 0


def main(argv=None) -> int:
    import jax

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=["puma560", "panda"])
    parser.add_argument("--draws", type=int, default=None, help="noise draws per robot (default 10; --quick: 2)")
    parser.add_argument("--quick", action="store_true", help="6 s logs, 50 fit steps, 2 draws: a smoke run")
    parser.add_argument("--fit-steps", type=int, default=None, help="consistent-fit LM iterations at most (default 300)")
    parser.add_argument("--encoder-mdeg", type=float, default=None, help="one encoder noise std for all joints [mdeg]")
    parser.add_argument("--anchor-robot", default="panda", help="the 7-DOF arm of the anchor row")
    parser.add_argument("--no-anchor", action="store_true")
    parser.add_argument("--anchor-only", action="store_true", help="only the anchor rows (with --robots panda)")
    parser.add_argument("--merge", action="store_true",
                        help="add to --out's results (same labels replaced) instead of overwriting it")
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    with jax.enable_x64(True):  # identification needs float64 (as jaxarm-sysid); scoped, no global change
        return _run(args)


if __name__ == "__main__":
    sys.exit(main())
