"""The inverse-dynamics regressor ``tau = Y(q, qd, qdd) theta`` and the base parameters.

``Y`` is not typed in: it is the Jacobian of ``jaxarm.inverse_dynamics`` with respect to the
parameter vector of ``jaxarm.sysid.parameters``, taken in reverse mode (``jax.jacrev``: n
cotangents instead of the 13 n tangents of ``jax.jacfwd``, which gives the same matrix --
``tests/test_sysid_regressor.py`` compares them -- several times slower on the PUMA 560;
docs/sysid.md, "Wall time"). Torque is linear in that vector (Atkeson, An &
Hollerbach 1986), so the Jacobian does not depend on the point where it is taken; it is taken
at ``reference_theta`` (positive masses). ``tests/test_sysid_regressor.py`` checks
``Y @ theta == inverse_dynamics`` and compares ``Y`` with Pinocchio's
``computeJointTorqueRegressor``.

Base parameters (Gautier 1990, "Numerical calculation of the base inertial parameters of
robots", J. Robotic Systems 8(4); Khalil & Dombre 2002, sec. 12.3): stack ``Y`` at random
samples into ``W`` and take a QR decomposition with column pivoting ``W P = Q R``. The rank
``b`` is the number of diagonal entries of ``R`` above a relative tolerance; the first ``b``
pivoted columns are independent and the rest satisfy ``W_2 = W_1 beta`` with
``beta = R_11^{-1} R_12``. The base parameters are ``theta_b = theta_1 + beta theta_2`` and
``tau = W_1 theta_b`` exactly. Columns of ``W`` that are identically zero (parameters that never
affect the torque) are unidentifiable on their own.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from jaxarm.dynamics import inverse_dynamics
from jaxarm.model_io import sample_configurations
from jaxarm.robot import Robot
from jaxarm.sysid.parameters import parameter_names, reference_theta, theta_to_robot

__all__ = [
    "regressor",
    "stacked_regressor",
    "random_samples",
    "BaseParameters",
    "base_parameters",
]


def regressor(robot: Robot, q: jax.Array, qd: jax.Array, qdd: jax.Array) -> jax.Array:
    """(n, 13 n) regressor ``Y`` with ``inverse_dynamics(robot, q, qd, qdd) == Y @ robot_to_theta(robot)``.

    Args:
        robot: the geometry (DH table, gravity, coulomb_velocity); its parameters are not used,
            except the telescoping shape (``jaxarm.sysid.parameters``).
        q, qd, qdd: (n,) joint positions [rad | m], velocities, accelerations.
    """
    torque = lambda theta: inverse_dynamics(theta_to_robot(robot, theta), q, qd, qdd)
    return jax.jacrev(torque)(reference_theta(robot))


@jax.jit
def _stacked(robot, qs, qds, qdds):
    per_sample = jax.vmap(regressor, in_axes=(None, 0, 0, 0))(robot, qs, qds, qdds)
    return per_sample.reshape(-1, per_sample.shape[-1])


#: Sample count from which ``stacked_regressor`` shows a progress bar by default.
PROGRESS_FROM = 100_000


def stacked_regressor(robot: Robot, qs, qds, qdds, chunk: int = 128, progress: bool | None = None) -> np.ndarray:
    """(N n, 13 n) regressor rows of N samples, sample-major (rows ``k n .. k n + n - 1``).

    The rows are written chunk by chunk into one host array of the robot's dtype, so the memory
    needed is the result itself (``N n 13 n`` numbers) plus one chunk; ``check_regressor_memory``
    (``jaxarm.sysid.config``) refuses a size above its limit before anything is built.

    Args:
        qs, qds, qdds: (N, n) joint positions, velocities, accelerations.
        chunk: samples per compiled call; the last chunk is padded to it so that one
            compilation per robot structure serves every N.
        progress: a tqdm bar (on stderr) naming the result's size; ``None``: from
            ``PROGRESS_FROM`` samples on (a large log takes minutes and must not look like a hang).

    Returns:
        numpy array of ``robot.mass.dtype``.
    """
    dtype = np.dtype(robot.mass.dtype)
    qs, qds, qdds = (np.asarray(x, dtype=dtype) for x in (qs, qds, qdds))
    count, n = qs.shape[0], robot.dof
    for name, x in (("qs", qs), ("qds", qds), ("qdds", qdds)):
        if x.ndim != 2 or x.shape != (count, n):
            raise ValueError(f"stacked_regressor: {name} has shape {x.shape}; expected ({count}, {n}) like qs")
    columns = 13 * n
    out = np.empty((count * n, columns), dtype=dtype)
    if progress is None:
        progress = count >= PROGRESS_FROM
    from tqdm.auto import tqdm

    size = out.nbytes / 2**30
    with tqdm(total=count, desc=f"regressor rows ({count * n} x {columns}, {size:.2f} GiB)", unit="sample",
              disable=not progress, leave=False) as bar:
        for start in range(0, count, chunk):
            stop = min(start + chunk, count)
            block = [x[start:stop] for x in (qs, qds, qdds)]
            if stop - start < chunk:  # pad with the last sample: one compiled shape for every N
                block = [np.concatenate([x, np.repeat(x[-1:], chunk - (stop - start), axis=0)]) for x in block]
            rows = np.asarray(_stacked(robot, *block))
            out[start * n: stop * n] = rows[: (stop - start) * n]
            bar.update(stop - start)
    return out


def random_samples(robot: Robot, count: int, seed: int = 0, velocity_scale: float = 1.0,
                   acceleration_scale: float = 1.0):
    """(q, qd, qdd), each (count, n): positions uniform in the limits, rates standard normal."""
    rng = np.random.default_rng(seed)
    qs = sample_configurations(robot, count, seed=seed)
    qds = velocity_scale * rng.standard_normal((count, robot.dof))
    qdds = acceleration_scale * rng.standard_normal((count, robot.dof))
    return qs, qds, qdds


@dataclasses.dataclass(frozen=True)
class BaseParameters:
    """Identifiable combinations of the standard parameters.

    Attributes:
        independent: (b,) indices of the standard parameters kept (pivoted columns 1..b)
        dependent: (p - b,) indices regrouped into them
        beta: (b, p - b) ``theta_b = theta[independent] + beta @ theta[dependent]``
        names: (p,) names of the standard parameters
        labels: (b,) readable combinations, e.g. ``"ZZ1 + 0.4318*m2 + ..."``
        unidentifiable: names of parameters whose regressor column is zero (no effect on tau)
        singular_values: singular values of the column-normalised W (diagnostics)
    """

    independent: np.ndarray
    dependent: np.ndarray
    beta: np.ndarray
    names: tuple
    labels: tuple
    unidentifiable: tuple
    singular_values: np.ndarray

    @property
    def count(self) -> int:
        """Number of base parameters ``b``."""
        return int(self.independent.size)

    @property
    def projection(self) -> np.ndarray:
        """(b, p) matrix ``K`` with ``theta_b = K theta``."""
        p = len(self.names)
        K = np.zeros((self.count, p))
        K[np.arange(self.count), self.independent] = 1.0
        K[:, self.dependent] = self.beta
        return K

    def base(self, theta) -> np.ndarray:
        """(b,) base parameters of a (p,) standard vector (numpy or jax)."""
        return jnp.asarray(self.projection) @ theta

    def base_regressor(self, W) -> jax.Array:
        """(rows, b) columns of ``W`` for the independent parameters: ``tau = W_b theta_b``."""
        return W[:, self.independent]


def _label(name, coeffs, dep_names, digits=6):
    terms = [name]
    for c, dep in sorted(zip(coeffs, dep_names), key=lambda t: -abs(t[0])):
        if abs(c) < 1e-10:
            continue
        mag = f"{abs(c):.{digits}g}"
        coeff = "" if mag == "1" else f"{mag}*"
        terms.append(f"{'-' if c < 0 else '+'} {coeff}{dep}")
    return " ".join(terms)


#: Size [bytes] of the float64 columns considered above which ``base_parameters`` works on the
#: triangular factor of W instead of copies of W (the result is the same up to round-off, which
#: may pick another of equally valid base sets where columns tie).
_TALL_BYTES = 2**28


def _triangular_factor(W, columns, rows: int = 2**16) -> np.ndarray:
    """(min(m, p), p) float64 R with ``R^T R = Wc^T Wc`` for ``Wc = W[:, columns]`` (m rows), by QR
    of stacked chunks (``R_k = qr([R_{k-1}; W_k])``: Demmel, Grigori, Hoemmen & Langou 2012,
    "Communication-optimal parallel and sequential QR and LU factorizations", SIAM J. Sci. Comput.
    34(1)). Exactly zero columns stay exactly zero (Householder reflections map 0 to 0)."""
    R = np.zeros((0, len(columns)))
    for start in range(0, W.shape[0], rows):
        block = np.asarray(W[start:start + rows][:, columns], dtype=np.float64)
        R = scipy.linalg.qr(np.concatenate([R, block]), mode="r", check_finite=False)[0]
        R = R[: min(R.shape)]
    return R


def base_parameters(robot: Robot, W=None, *, columns=None, samples: int = 200, seed: int = 0,
                    tol: float = 1e-9) -> BaseParameters:
    """Base parameters by QR with column pivoting of a stacked regressor.

    Args:
        robot: the geometry.
        W: (rows, p) stacked regressor; by default ``samples`` random (q, qd, qdd).
        columns: optional subset of parameter indices to consider (e.g. ``inertial_indices``);
            the others are treated as known (absent from ``W``).
        tol: a pivot ``|R_kk|`` counts when above ``tol * |R_00|`` (column-normalised W).

    Returns:
        ``BaseParameters`` (indices refer to the full 13 n vector).
    """
    names = parameter_names(robot)
    if W is None:
        W = stacked_regressor(robot, *random_samples(robot, samples, seed))
    W = np.asarray(W)
    columns = np.arange(W.shape[1]) if columns is None else np.asarray(columns)
    # Only W^T W matters (column norms, pivoted QR, singular values: all invariant under W -> Q^T W),
    # so a tall W is first reduced to its triangular factor, chunk by chunk (memory: one chunk).
    tall = W.shape[0] * len(columns) * 8 > _TALL_BYTES
    Wc = _triangular_factor(W, columns) if tall else np.asarray(W[:, columns], np.float64)
    norms = np.linalg.norm(Wc, axis=0)
    scale_ref = max(float(norms.max()), 1e-300)
    zero = norms <= 1e-12 * scale_ref
    # Normalise columns so the rank decision does not depend on units (kg vs kg m^2).
    Wn = Wc / np.where(zero, 1.0, norms)[None, :]
    Wn[:, zero] = 0.0
    _, R, perm = scipy.linalg.qr(Wn, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    rank = int(np.sum(diag > tol * diag[0]))
    R11, R12 = R[:rank, :rank], R[:rank, rank:]
    beta_n = scipy.linalg.solve_triangular(R11, R12)
    indep_local, dep_local = perm[:rank], perm[rank:]
    # Undo the column normalisation: W_dep = W_indep diag(1/n_i) beta_n diag(n_d).
    n_i = norms[indep_local]
    n_d = np.where(zero[dep_local], 0.0, norms[dep_local])
    beta = (beta_n / n_i[:, None]) * n_d[None, :]
    beta[np.abs(beta) < 1e-12 * max(1.0, float(np.abs(beta).max(initial=0.0)))] = 0.0
    # Present base parameters in the order of the standard vector.
    order = np.argsort(indep_local)
    independent, beta = columns[indep_local[order]], beta[order]
    dependent = columns[dep_local]
    dep_names = [names[k] for k in dependent]
    labels = tuple(_label(names[k], beta[r], dep_names) for r, k in enumerate(independent))
    unidentifiable = tuple(names[columns[k]] for k in np.flatnonzero(zero))
    sv = np.linalg.svd(Wn, compute_uv=False)
    return BaseParameters(independent=independent, dependent=dependent, beta=beta,
                          names=tuple(names), labels=labels, unidentifiable=unidentifiable,
                          singular_values=sv)
