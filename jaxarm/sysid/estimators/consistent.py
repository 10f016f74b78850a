"""Physically consistent least squares over log-Cholesky variables.

Minimises the (weighted) torque residual over a parameterisation that can only produce physical
bodies: per link the log-Cholesky factor of the 4x4 pseudo-inertia (Rucker & Wensing 2022,
"Smooth parameterization of rigid-body inertia", IEEE RA-L 7(2)) ``J = U U^T``, ``U = e^alpha
[[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]]`` -- positive mass
``e^{2 alpha}``, positive-definite ``J`` hence inertia about the COM positive definite with the
triangle inequality -- and per joint ``softplus`` of free variables for armature, viscous and
Coulomb friction. Torque is linear in the standard vector, so the stacked regressor is formed
once and every optimiser step costs a matrix-vector product. Directions the data cannot see are
held by a weak quadratic pull toward a prior model (``prior_weight``); they are reported as
non-identifiable, not claimed. Solvers: ``jaxarm.sysid.estimators.solvers``.

``fit_consistent_regularized`` extends it for real logs: the rigid body fitted jointly with a
``jaxarm.sysid.joint_models.JointModel`` (sensor offsets, nonlinear friction), on the raw rows,
regularised toward the prior by the log-det divergence of each link's pseudo-inertia (Lee,
Wensing & Park 2020) and solved by damped Newton with the exact Hessian, which stops on its own
criterion (the Newton decrement). ``jaxarm.sysid.estimators.crossval`` chooses its weight.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxarm.inertia_order import REGRESSOR_INERTIA_ORDER, inertia_matrix_from6
from jaxarm.sysid import joint_models as jm
from jaxarm.sysid.estimators import solvers
from jaxarm.sysid.estimators.solvers import Convergence
from jaxarm.sysid.parameters import pseudo_inertia_to_link_parameters

__all__ = ["ConsistentFit", "fit_consistent", "log_cholesky_to_theta", "theta_to_log_cholesky",
           "log_cholesky_to_link", "link_to_log_cholesky", "unconstrained_start", "SOLVERS",
           "RegularizedFit", "fit_consistent_regularized", "log_det_divergence", "NEWTON_TOL", "NEWTON_ATOL"]


SOLVERS = ("lm", "lbfgs", "optimistix_lm")


def _flip(m):
    return m[::-1, ::-1]


def _pseudo_from_phi(phi):
    """4x4 pseudo-inertia ``U U^T`` of a link's log-Cholesky variables (``log_cholesky_to_link``)."""
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = (phi[k] for k in range(10))
    zero, one = jnp.zeros_like(alpha), jnp.ones_like(alpha)
    U = jnp.exp(alpha) * jnp.stack([
        jnp.stack([jnp.exp(d1), s12, s13, t1]),
        jnp.stack([zero, jnp.exp(d2), s23, t2]),
        jnp.stack([zero, zero, jnp.exp(d3), t3]),
        jnp.stack([zero, zero, zero, one]),
    ])
    return U @ U.T


def log_cholesky_to_link(phi: jax.Array) -> jax.Array:
    """(10,) standard link parameters from the 10 log-Cholesky variables
    ``[alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3]`` (Rucker & Wensing 2022, eq. 12)."""
    return pseudo_inertia_to_link_parameters(_pseudo_from_phi(phi))


def link_to_log_cholesky(link10: np.ndarray, floor: float = 1e-9) -> np.ndarray:
    """Inverse of ``log_cholesky_to_link``; a non-PD pseudo-inertia is first lifted to
    eigenvalues >= ``floor`` times its largest (so any model can seed the fit)."""
    J = _pseudo_np(link10)
    eig, vec = np.linalg.eigh(J)
    eig = np.maximum(eig, floor * max(float(eig.max()), 1e-12))
    J = (vec * eig[None, :]) @ vec.T
    L = np.linalg.cholesky(_flip(J))
    U = _flip(L)  # upper triangular with U U^T = J
    scale = U[3, 3]
    V = U / scale
    return np.array([np.log(scale), np.log(V[0, 0]), np.log(V[1, 1]), np.log(V[2, 2]),
                     V[0, 1], V[1, 2], V[0, 2], V[0, 3], V[1, 3], V[2, 3]])


def _pseudo_np(link10):
    link10 = np.asarray(link10, dtype=np.float64)
    m, h = link10[0], link10[1:4]
    inertia = inertia_matrix_from6(link10[4:10], REGRESSOR_INERTIA_ORDER)
    sigma = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    J = np.zeros((4, 4))
    J[:3, :3], J[:3, 3], J[3, :3], J[3, 3] = sigma, h, h, m
    return J


def _softplus_inverse(x):
    x = np.maximum(np.asarray(x, dtype=np.float64), 1e-9)
    return x + np.log(-np.expm1(-x))


def log_cholesky_to_theta(phi: jax.Array, dof: int) -> jax.Array:
    """(13 n,) standard vector from the (13 n,) consistent variables (10 per link, then raw joint terms)."""
    links = jax.vmap(log_cholesky_to_link)(phi[: 10 * dof].reshape(dof, 10)).reshape(-1)
    return jnp.concatenate([links, jax.nn.softplus(phi[10 * dof:])])


def theta_to_log_cholesky(theta, dof: int) -> np.ndarray:
    """Inverse of ``log_cholesky_to_theta`` (non-physical links are lifted, see ``link_to_log_cholesky``)."""
    theta = np.asarray(theta, dtype=np.float64)
    links = [link_to_log_cholesky(theta[10 * i: 10 * i + 10]) for i in range(dof)]
    return np.concatenate(links + [_softplus_inverse(theta[10 * dof:])])


@dataclasses.dataclass(frozen=True)
class ConsistentFit:
    """Attributes:
        theta: (13 n,) physically consistent estimate of the standard vector
        phi: (13 n,) its log-Cholesky / softplus variables
        history: loss at the start and after every iteration (squared residual normalised by
            the weighted squared torque, plus the prior pull)
        convergence: how the solver stopped (``solvers.Convergence``)
    """

    theta: np.ndarray
    phi: np.ndarray
    history: list
    convergence: Convergence | None = None


def fit_consistent(W, y, dof: int, prior_theta, *, projection=None, weights=None, init_theta=None,
                   prior_weight: float = 1e-8, steps: int = 200, tol: float = 1e-14,
                   solver: str = "lm", refresh: int = 20, chi2_tol: float | None = None,
                   progress: bool = False) -> ConsistentFit:
    """Physically consistent least squares over log-Cholesky variables.

    The weighted residual is compressed once by a QR decomposition, ``w W = Q R``, so that
    ``|w (W theta - y)|^2 = |R theta - Q^T w y|^2 + const``; each step then costs O(p^2).

    Args:
        W: (N n, 13 n) full stacked regressor; y: (N n,) measured efforts.
        prior_theta: (13 n,) prior model; sets the scale of each parameter and holds the
            directions the data cannot see.
        projection: (b, 13 n) base-parameter map ``K`` (``BaseParameters.projection``). When
            given, the prior pulls only on the directions ``K`` cannot see (its null space, in
            parameters scaled by the prior's magnitudes), so it does not bias an identifiable
            combination unless the consistency constraint is active (then the two trade off at
            ``prior_weight``); without it the pull acts on every parameter.
        weights: (n,) per-joint row weights (e.g. 1 / noise std); default ones.
        init_theta: starting point; default: the unconstrained least-squares solution (base
            parameters from the data, the rest from the prior; ``unconstrained_start``) lifted
            into the consistent set by ``theta_to_log_cholesky``. Measured on rrpr it cuts the
            iterations to a given loss by 10-30x against starting at the prior (docs/sysid.md).
        prior_weight: weight of the mean squared scaled pull relative to the weighted squared
            residual normalised by the weighted squared torque.
        steps: maximum iterations; stops when the loss has not fallen by more than ``tol``
            (relative) for ``solvers.PATIENCE`` iterations in a row.
        solver: ``"lm"`` -- Levenberg-Marquardt (More 1978) on the compressed residual with the
            Jacobian from ``jax.jacfwd`` (default); ``"lbfgs"`` -- ``optax.lbfgs`` with its zoom
            line search, on the same loss in whitened variables (``solvers.whitened_lbfgs``: the
            Gauss-Newton matrix at the current point, recomputed every ``refresh`` iterations,
            maps the variables so that the loss is nearly isotropic). docs/sysid.md compares them.
            ``"optimistix_lm"`` -- ``optimistix.LevenbergMarquardt`` (optional dependency; its
            own Cauchy stopping rule, no per-iteration history).
        refresh: L-BFGS iterations between recomputations of the whitening (``"lbfgs"`` only).
        chi2_tol: also count an iteration as stalled when it lowers the weighted residual sum of
            squares ``|w (W theta - y)|^2`` by at most this much. With ``w`` = 1 / noise std
            (WLS weights) that sum is chi^2; ``jaxarm-sysid`` uses 1e-4, with which the shipped
            PUMA fit stops within 0.01 of the chi^2 of 1000 iterations (1e-3 stopped it 1.1 above:
            docs/sysid.md), where the relative ``tol`` alone never fires (the fit creeps along the
            consistency boundary). None: off. ``lm`` and ``lbfgs`` only.
    """
    if solver not in SOLVERS:
        raise ValueError(f"fit_consistent: solver={solver!r}; expected one of {list(SOLVERS)}")
    W, y = jnp.asarray(W), jnp.asarray(y)
    rows, p = W.shape
    weights = jnp.ones((dof,), dtype=W.dtype) if weights is None else jnp.asarray(weights, dtype=W.dtype)
    w = jnp.tile(weights, rows // dof)
    Q, R = jnp.linalg.qr(W * w[:, None])
    c = Q.T @ (w * y)
    data_scale = jnp.sqrt(jnp.sum((w * y) ** 2)) + 1e-300
    prior = jnp.asarray(prior_theta, dtype=W.dtype)
    scale = jnp.maximum(jnp.abs(prior), 1e-2 * jnp.max(jnp.abs(prior)))
    if projection is None:
        null = jnp.eye(p, dtype=W.dtype)
    else:
        K = np.asarray(projection, dtype=np.float64) * np.asarray(scale)[None, :]
        _, sv, vt = np.linalg.svd(K)
        rank = int(np.sum(sv > 1e-10 * sv[0]))
        null = jnp.asarray(vt[rank:], dtype=W.dtype)  # rows span the unseen directions
    pull_scale = jnp.sqrt(prior_weight / p)

    def residuals(phi):
        theta = log_cholesky_to_theta(phi, dof)
        return jnp.concatenate([(R @ theta - c) / data_scale, pull_scale * (null @ ((theta - prior) / scale))])

    if init_theta is None:
        init_theta = unconstrained_start(np.asarray(R), np.asarray(c), projection, np.asarray(prior), np.asarray(scale))
    phi = jnp.asarray(theta_to_log_cholesky(init_theta, dof), dtype=W.dtype)
    atol = 0.0 if chi2_tol is None else float(chi2_tol) / float(data_scale) ** 2
    text = None if chi2_tol is None else f"chi^2 decrease <= {chi2_tol:g}"
    if solver == "lm":
        phi, history, conv = solvers.levenberg_marquardt(residuals, phi, steps, tol, "consistent fit (LM)", progress,
                                                         atol=atol, atol_text=text)
    elif solver == "lbfgs":
        phi, history, conv = solvers.whitened_lbfgs(residuals, phi, steps, tol, refresh, "consistent fit (L-BFGS)",
                                                    progress, atol=atol, atol_text=text)
    else:
        phi, history, conv = solvers.optimistix_lm(residuals, phi, steps)
    return ConsistentFit(theta=np.asarray(log_cholesky_to_theta(phi, dof)), phi=np.asarray(phi), history=history,
                         convergence=conv)


def unconstrained_start(R, c, projection, prior, scale):
    """(p,) minimiser of ``|R theta - c|`` that equals the prior off the identifiable subspace.

    ``R theta`` depends on ``theta`` only through the base parameters ``K theta``, so in the
    scaled variables ``u = theta / scale`` the data fix ``K' u`` (``K' = K diag(scale)``) and the
    rest is the prior's: ``u = K'^+ v + (1 - K'^+ K') u_prior`` with ``v`` from a full-rank least
    squares problem (columns normalised). Without a projection, ``K = 1``.
    """
    K = np.eye(R.shape[1]) if projection is None else np.asarray(projection, dtype=np.float64)
    Ks_pinv = np.linalg.pinv(K * scale[None, :])
    A = (R * scale[None, :]) @ Ks_pinv
    norms = np.linalg.norm(A, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    v = np.linalg.lstsq(A / norms[None, :], c, rcond=None)[0] / norms
    u_prior = prior / scale
    u = Ks_pinv @ v + u_prior - Ks_pinv @ (K * scale[None, :]) @ u_prior
    return u * scale


# --- The regularised fit with a joint model ------------------------------------------------------

NEWTON_TOL = 1e-10
# The objective is normalised by the weighted squared torque, so 1e-15 is at float64's resolution of its data term.
NEWTON_ATOL = 1e-15


def log_det_divergence(J, J0):
    """Log-det (Bregman) divergence ``d(J || J0) = -log det(J0^-1 J) + tr(J0^-1 J) - 4`` of two
    4x4 pseudo-inertias (Lee, Wensing & Park 2020, "Geometric robot dynamic identification: a
    convex programming approach", IEEE T-RO 36(2), eq. 18): zero iff ``J == J0``, ``+inf`` at the
    boundary of the physical set, and invariant to the units and frame of the link."""
    A = jnp.linalg.solve(J0, J)
    _, logdet = jnp.linalg.slogdet(A)
    return -logdet + jnp.trace(A) - 4.0


def _log_cholesky_log_det(phi):
    """``log det J`` of a link's log-Cholesky variables: ``2 (4 alpha + d1 + d2 + d3)`` (U triangular)."""
    return 2.0 * (4.0 * phi[0] + phi[1] + phi[2] + phi[3])


@dataclasses.dataclass(frozen=True)
class RegularizedFit:
    """A physically consistent fit with a joint model, regularised toward the prior.

    Attributes:
        theta: (13 n,) rigid-body vector: the consistent links and armature; its ``fv``/``fc``
            entries are the identified ones when ``joint_model`` is None, else 0 (the friction is
            in ``joint_params``; ``jaxarm.sysid.joint_models.to_robot`` puts it on a Robot).
        joint_model: the ``JointModel`` fitted (None: the regressor's own friction columns).
        joint_params: ``{name: (n,)}`` identified joint-model parameters ({} without a model).
        x: the unconstrained variables at the optimum (a warm start for ``init_x``).
        history: the objective at the start and after every iteration.
        convergence: how the solver stopped (``solvers.Convergence``).
        terms: the objective's parts at the optimum: ``data`` (normalised squared residual),
            ``divergence`` (summed log-det divergence), ``joint_pull``, ``conditioning``.
        regularization: the weight used.
    """

    theta: np.ndarray
    joint_model: object
    joint_params: dict
    x: np.ndarray
    history: list
    convergence: Convergence
    terms: dict
    regularization: float

    def predict(self, W, qd) -> np.ndarray:
        """(N n,) predicted efforts at the (N n, 13 n) regressor rows ``W`` and (N, n) velocities ``qd``."""
        return np.asarray(_predict(jnp.asarray(W), jnp.asarray(qd), jnp.asarray(self.theta), self.joint_model,
                                   {k: jnp.asarray(v) for k, v in self.joint_params.items()}))


def _predict(W, qd, theta, spec, params):
    dof = theta.shape[0] // 13
    if spec is None:
        return W @ theta
    return W[:, : 11 * dof] @ theta[: 11 * dof] + jm.joint_torque(spec, params, qd).reshape(-1)


def _newton_system(objective, x):
    """``(value, V^T g, V, |lam| floored, max |lam|, Newton decrement)`` of ``objective`` at ``x``."""
    value, grad = jax.value_and_grad(objective)(x)
    hess = jax.hessian(objective)(x)
    lam, V = jnp.linalg.eigh(0.5 * (hess + hess.T))
    top = jnp.max(jnp.abs(lam))
    mag = jnp.maximum(jnp.abs(lam), 1e-14 * top)
    gv = V.T @ grad
    return value, gv, V, mag, top, 0.5 * jnp.sum(gv**2 / mag)


@jax.jit
def _newton_step(gv, V, mag, top, mu):
    return -V @ (gv / (mag + mu * top))


def _damped_newton(value_of, system_of, x, steps, tol, desc, progress, atol=0.0):
    """Minimise an objective by damped Newton steps with its exact Hessian.

    ``system_of(x)`` returns ``(value, V^T g, V, |lam|, max |lam|, decrement)`` for the Hessian
    ``H = V diag(lam) V^T`` (``jax.hessian``; p ~ 100, so it is cheap), made positive definite as
    in saddle-free Newton (Dauphin et al. 2014, "Identifying and attacking the saddle point
    problem in high-dimensional non-convex optimization", NeurIPS): ``|lam|``, floored at 1e-14
    of the largest. The step ``-V diag(1 / (|lam| + mu max|lam|)) V^T g`` is accepted when it
    lowers ``value_of`` (then ``mu`` falls threefold, else it rises tenfold, as in
    Levenberg-Marquardt); ``mu`` starts at 1e-6.

    Stops when the Newton decrement ``g^T |H|^-1 g / 2`` (the decrease a full Newton step
    predicts; Boyd & Vandenberghe 2004, "Convex Optimization", sec. 9.5.1) is at most ``tol``
    times the objective or at most ``atol``, or when ``solvers.PATIENCE`` steps in a row were rejected while the
    decrement was at most 1e-4 of the objective (the arithmetic's floor).

    Returns:
        (x, history, Convergence).
    """
    from tqdm.auto import tqdm

    value, gv, V, mag, top, decrement = system_of(x)
    history = [float(value)]
    mu, rejected, criterion = 1e-6, 0, None
    bar = tqdm(range(steps), desc=desc, disable=not progress)
    rule = f"Newton decrement <= {tol:g} x objective or <= {atol:g}"
    for _ in bar:
        if float(decrement) <= max(tol * float(value), atol):
            criterion = rule
            break
        new_x = x + _newton_step(gv, V, mag, top, jnp.asarray(mu, dtype=x.dtype))
        new_value = value_of(new_x)
        if bool(jnp.isfinite(new_value)) and float(new_value) < float(value):
            x, mu, rejected = new_x, max(mu / 3.0, 1e-15), 0
            value, gv, V, mag, top, decrement = system_of(x)
        else:
            mu, rejected = mu * 10.0, rejected + 1
            if rejected >= solvers.PATIENCE and float(decrement) <= 1e-4 * float(value):
                criterion = (f"no decrease in {solvers.PATIENCE} consecutive damped steps with the Newton "
                             f"decrement <= 1e-4 x objective (the arithmetic's floor)")
        history.append(float(value))
        bar.set_postfix(loss=f"{history[-1]:.6e}", decrement=f"{float(decrement):.2e}", refresh=False)
        if criterion:
            break
    bar.close()
    done = len(history) - 1
    if criterion is None and float(decrement) <= max(tol * float(value), atol):
        criterion = rule
    return x, history, Convergence(converged=criterion is not None, criterion=criterion or "max_steps",
                                   iteration=done, iterations=done, max_steps=steps)


# The regularised objective as pure functions of (x, problem) with the joint model static, so that
# one compilation serves every fit of the same shapes (cross-validation folds padded to equal rows).

def _unpack(x, problem, spec):
    n = problem["qd"].shape[1]
    k_rb = problem["W"].shape[1]
    links = jax.vmap(log_cholesky_to_link)(x[: 10 * n].reshape(n, 10)).reshape(-1)
    rest = jax.nn.softplus(x[10 * n: k_rb])
    names = () if spec is None else jm.parameter_names(spec)
    raw = {name: x[k_rb + k * n: k_rb + (k + 1) * n] for k, name in enumerate(names)}
    params = jm.constrain(spec, raw) if spec is not None else {}
    return links, rest, params


def _predicted(theta_rb, params, problem, spec):
    out = problem["W"] @ theta_rb
    return out if spec is None else out + jm.joint_torque(spec, params, problem["qd"]).reshape(-1)


def _terms(x, problem, spec):
    """(data, divergence, joint_pull, conditioning) at the unconstrained point ``x``."""
    n = problem["qd"].shape[1]
    links, rest, params = _unpack(x, problem, spec)
    theta_rb = jnp.concatenate([links, rest])
    residual = problem["w"] * (_predicted(theta_rb, params, problem, spec) - problem["y"])
    data = jnp.sum(residual**2) / problem["data_scale"]
    phis = x[: 10 * n].reshape(n, 10)
    traces = jnp.einsum("nij,nji->n", problem["J0_inv"], jax.vmap(_pseudo_from_phi)(phis))
    logdets = jax.vmap(_log_cholesky_log_det)(phis)
    divergence = jnp.sum(-(logdets - problem["logdet_J0"]) + traces - 4.0)
    names = () if spec is None else jm.parameter_names(spec)
    z = jnp.concatenate([rest] + [params[k] for k in names])
    joint_pull = jnp.sum(problem["pull_diag"] * (z - problem["z_prior"]) ** 2)
    k_rb = theta_rb.shape[0]
    conditioning = jnp.sum(((theta_rb - problem["prior"][:k_rb]) / problem["scale"][:k_rb]) ** 2) / k_rb
    return data, divergence, joint_pull, conditioning


def _objective(x, problem, spec):
    data, divergence, joint_pull, conditioning = _terms(x, problem, spec)
    return (data + problem["regularization"] * divergence + problem["joint_regularization"] * joint_pull
            + problem["prior_weight"] * conditioning)


_objective_jit = jax.jit(_objective, static_argnames="spec")
_terms_jit = jax.jit(_terms, static_argnames="spec")
_system_jit = jax.jit(lambda x, problem, spec: _newton_system(lambda x_: _objective(x_, problem, spec), x),
                      static_argnames="spec")


def _pull_diagonal(problem, spec, z_prior):
    """Diagonal of the data term's Gauss-Newton matrix in the armature and joint parameters at the prior."""
    n = problem["qd"].shape[1]
    k_rb = problem["W"].shape[1]
    names = () if spec is None else jm.parameter_names(spec)

    def scaled_torque(z):
        params = {name: z[k_rb - 10 * n + k * n: k_rb - 10 * n + (k + 1) * n] for k, name in enumerate(names)}
        theta_rb = jnp.concatenate([problem["prior"][: 10 * n], z[: k_rb - 10 * n]])
        return problem["w"] * _predicted(theta_rb, params, problem, spec) / jnp.sqrt(problem["data_scale"])

    return jnp.sum(jax.jacfwd(scaled_torque)(z_prior) ** 2, axis=0)


_pull_diagonal_jit = jax.jit(_pull_diagonal, static_argnames="spec")


def fit_consistent_regularized(W, y, qd, dof: int, prior_theta, *, joint_model=None, prior_joint=None,
                               regularization: float = 0.0, joint_regularization: float | None = None,
                               weights=None, row_weights=None, prior_weight: float = 1e-8, init_x=None,
                               steps: int = 200, tol: float = NEWTON_TOL, progress: bool = False) -> RegularizedFit:
    """Physically consistent fit of the rigid body and a joint model, regularised toward the prior.

    Minimises, over the log-Cholesky variables of every link (as ``fit_consistent``), the
    armature (``softplus``) and the joint model's unconstrained variables
    (``joint_models.constrain``: offsets free, levels >= 0, scales > 0)::

        |w (W_rb theta_rb + tau_joint(qd) - y)|^2 / |w y|^2                        (data)
          + regularization * sum_i d(J_i || J0_i)                                  (Lee et al. 2020)
          + joint_regularization * sum_k D_kk (z_k - z0_k)^2                        (joint pull)
          + prior_weight * mean(((theta_rb - theta0) / scale)^2)                   (conditioning)

    on the raw weighted rows (the joint model may be nonlinear, so the QR compression of
    ``fit_consistent`` does not apply). ``d`` is ``log_det_divergence`` of the link's
    pseudo-inertia to the prior's (a non-PD prior link is first lifted, as ``link_to_log_cholesky``
    does); it is unit-free and grows to infinity at the physical boundary. The joint pull acts on
    the armature and every joint-model parameter ``z_k`` (constrained values), each weighted by
    ``D_kk``, the diagonal of the data term's Gauss-Newton matrix at the prior: a change ``dz``
    costs what the data term would charge if its torque were orthogonal to everything else (ridge
    on column-normalised parameters). The conditioning term (``fit_consistent``'s pull, scales
    ``max(|theta0|, 1e-2 max |theta0|)``) only keeps directions the data cannot see from
    drifting when ``regularization`` is 0; at 0 the problem can still have flat valleys along
    the physical boundary (measured on the Panda log: docs/sysid-real-joints.md), so use a
    weight > 0 where the excitation is weak.

    Solver: damped (saddle-free) Newton with the exact Hessian (``_damped_newton``); it stops on
    the Newton decrement ``<= tol`` x objective (or ``<= NEWTON_ATOL``: float64's resolution of
    the normalised data term, reached by noise-free fits) and says so in ``convergence``.

    Args:
        W: (N n, 13 n) stacked regressor (``stacked_regressor``); with a joint model only its
            first 11 n columns (links, armature) are used.
        y: (N n,) measured efforts; qd: (N, n) the velocities of those rows (for the joint model).
        prior_theta: (13 n,) prior model (``robot_to_theta``): the pseudo-inertias ``J0``, the
            armature prior and, without ``prior_joint``, the friction prior.
        joint_model: ``jaxarm.sysid.joint_models.JointModel``, or None for the regressor's own
            ``fv``/``fc`` columns (then fitted as armature is: softplus, joint pull).
        prior_joint: ``{name: (n,)}`` prior / start of the joint model; default
            ``parameters_from_friction`` of the prior's ``fv``, ``fc`` at the spec's ``coulomb_velocity``.
        regularization: weight of the summed divergence, relative to the data term (>= 0).
        joint_regularization: weight of the joint pull; default ``regularization``.
        weights: (n,) per-joint row weights (e.g. 1 / noise std); default ones.
        row_weights: (N n,) extra per-row weights multiplied in (0 drops a row: padding, seams).
        init_x: unconstrained start (``RegularizedFit.x`` of an earlier fit); default the better
            (lower objective) of the prior and the unconstrained least-squares solution lifted into
            the consistent set.
        steps: iteration budget; tol: Newton-decrement stopping tolerance (relative).

    Raises:
        ValueError: shapes that do not match ``dof``, a negative weight.
    """
    W = jnp.asarray(W)
    dtype = W.dtype
    y = jnp.asarray(y, dtype=dtype)
    qd = jnp.asarray(qd, dtype=dtype)
    rows, n = W.shape[0], dof
    if W.ndim != 2 or W.shape[1] != 13 * n or rows % n or y.shape != (rows,) or qd.shape != (rows // n, n):
        raise ValueError(f"fit_consistent_regularized: W {W.shape}, y {y.shape}, qd {qd.shape}; expected "
                         f"(N*{n}, {13 * n}), (N*{n},), (N, {n})")
    for name, value in (("regularization", regularization), ("joint_regularization", joint_regularization),
                        ("prior_weight", prior_weight)):
        if value is not None and not float(value) >= 0:
            raise ValueError(f"fit_consistent_regularized: {name}={value!r}; expected a number >= 0")
    joint_regularization = regularization if joint_regularization is None else joint_regularization
    prior = jnp.asarray(prior_theta, dtype=dtype)
    if prior.shape != (13 * n,):
        raise ValueError(f"fit_consistent_regularized: prior_theta of shape {prior.shape}; expected ({13 * n},)")
    weights = jnp.ones((n,), dtype=dtype) if weights is None else jnp.asarray(weights, dtype=dtype)
    w = jnp.tile(weights, rows // n)
    if row_weights is not None:
        row_weights = jnp.asarray(row_weights, dtype=dtype)
        if row_weights.shape != (rows,):
            raise ValueError(f"fit_consistent_regularized: row_weights of shape {row_weights.shape}; "
                             f"expected ({rows},)")
        w = w * row_weights
    spec = joint_model
    if spec is None:
        W_rb, names, prior_joint = W, (), {}
    else:
        W_rb, names = W[:, : 11 * n], jm.parameter_names(spec)
        if prior_joint is None:
            prior_joint = jm.parameters_from_friction(spec, prior[11 * n: 12 * n], prior[12 * n:],
                                                      spec.coulomb_velocity)
        prior_joint = {k: jnp.asarray(prior_joint[k], dtype=dtype) for k in names}
    k_rb = W_rb.shape[1]  # 11 n or 13 n
    phi0_links = np.stack([link_to_log_cholesky(link) for link in np.asarray(prior[: 10 * n]).reshape(n, 10)])
    J0 = jax.vmap(_pseudo_from_phi)(jnp.asarray(phi0_links, dtype=dtype))
    z_prior = jnp.concatenate([prior[10 * n: k_rb]] + [prior_joint[k] for k in names])
    problem = dict(W=W_rb, y=y, qd=qd, w=w, data_scale=jnp.sum((w * y) ** 2) + 1e-300,
                   J0_inv=jnp.linalg.inv(J0),
                   logdet_J0=jax.vmap(_log_cholesky_log_det)(jnp.asarray(phi0_links, dtype=dtype)),
                   z_prior=z_prior, prior=prior,
                   scale=jnp.maximum(jnp.abs(prior), 1e-2 * jnp.max(jnp.abs(prior))),
                   regularization=jnp.asarray(regularization, dtype=dtype),
                   joint_regularization=jnp.asarray(joint_regularization, dtype=dtype),
                   prior_weight=jnp.asarray(prior_weight, dtype=dtype))
    problem["pull_diag"] = jnp.zeros_like(z_prior)
    problem["pull_diag"] = _pull_diagonal_jit(problem, spec, z_prior)
    objective = lambda x_: _objective_jit(x_, problem, spec)

    def pack(links_phi, rest, params):
        raw = jm.unconstrain(spec, params) if spec is not None else {}
        return jnp.concatenate([jnp.asarray(links_phi, dtype=dtype).reshape(-1),
                                jnp.asarray(_softplus_inverse(np.asarray(rest)), dtype=dtype)]
                               + [jnp.asarray(raw[k], dtype=dtype) for k in names])

    if init_x is None:
        floor = 1e-6 * max(float(jnp.max(jnp.abs(prior[10 * n:]))), 1e-3)
        kinds = jm.parameter_kinds(spec) if spec is not None else {}
        lift = lambda name, v: jnp.maximum(v, floor) if kinds[name] == "nonnegative" else v
        candidates = [pack(phi0_links, np.maximum(np.asarray(prior[10 * n: k_rb]), floor),
                           {k: lift(k, v) for k, v in prior_joint.items()})]
        # Unconstrained least squares of the linear part (nonlinear joint parameters at the prior).
        lin = jm.linear_names(spec) if spec is not None else ()
        A = W_rb if not lin else jnp.concatenate([W_rb, jm.stacked_columns(spec, prior_joint, qd)], axis=1)
        A_np, b_np = np.asarray(A * w[:, None]), np.asarray(w * y)
        norms = np.linalg.norm(A_np, axis=0)
        norms = np.where(norms > 0, norms, 1.0)
        sol = np.linalg.lstsq(A_np / norms[None, :], b_np, rcond=1e-10)[0] / norms
        ls_params = dict(prior_joint)
        for k, name in enumerate(lin):
            ls_params[name] = lift(name, jnp.asarray(sol[k_rb + k * n: k_rb + (k + 1) * n], dtype=dtype))
        ls_phi = np.stack([link_to_log_cholesky(sol[10 * i: 10 * i + 10]) for i in range(n)])
        candidates.append(pack(ls_phi, np.maximum(sol[10 * n: k_rb], floor), ls_params))
        values = [float(objective(x0)) for x0 in candidates]
        x = candidates[int(np.nanargmin(values))]
    else:
        x = jnp.asarray(init_x, dtype=dtype)
    x, history, conv = _damped_newton(objective, lambda x_: _system_jit(x_, problem, spec), x, steps, tol,
                                      "consistent fit (Newton)", progress, atol=NEWTON_ATOL)
    links, rest, params = _unpack(x, problem, spec)
    theta = np.asarray(jnp.concatenate([links, rest, jnp.zeros((13 * n - k_rb,), dtype=dtype)]))
    parts = dict(zip(("data", "divergence", "joint_pull", "conditioning"),
                     (float(v) for v in _terms_jit(x, problem, spec))))
    return RegularizedFit(theta=theta, joint_model=spec, joint_params={k: np.asarray(v) for k, v in params.items()},
                          x=np.asarray(x), history=history, convergence=conv, terms=parts,
                          regularization=float(regularization))
