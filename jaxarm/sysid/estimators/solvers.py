"""Nonlinear least-squares loops shared by the consistent fit and the simulation-error fit.

Each solver minimises ``|residuals(x)|^2`` and returns ``(x, history, Convergence)``:
``history`` is the loss at the start and after every iteration, and ``Convergence`` says whether
a stopping rule was met, which one and at which iteration (``jaxarm-sysid`` writes it to
``metrics.json`` and ``report.md``).

* ``levenberg_marquardt`` -- Levenberg's damped Gauss-Newton (More 1978, "The
  Levenberg-Marquardt algorithm: implementation and theory", LNM 630), one jitted step per
  iteration and the loss read back on the host.
* ``whitened_lbfgs`` -- ``optax.lbfgs`` in variables whitened by the Gauss-Newton matrix.
* ``optimistix_lm`` -- ``optimistix.LevenbergMarquardt`` (Kidger & Rader; the Equinox family),
  the whole loop in one compiled ``lax.while_loop``. Optional dependency, imported lazily.
  ``docs/sysid.md`` compares it with ``levenberg_marquardt`` on the shipped consistent fits.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

__all__ = ["Convergence", "levenberg_marquardt", "whitened_lbfgs", "optimistix_lm", "PATIENCE"]

# Iterations without a relative loss decrease above ``tol`` before a solver stops. For LM a
# rejected step raises the damping tenfold, so 10 in a row shrink the step by ~1e10: converged.
PATIENCE = 10


@dataclasses.dataclass(frozen=True)
class Convergence:
    """How a solver stopped.

    Attributes:
        converged: a stopping rule was met (False: the iteration budget ran out first).
        criterion: the rule, in words (or ``"max_steps"`` when none was met).
        iteration: the iteration at which the rule was met (the last iteration run otherwise).
        iterations: iterations run (``len(history) - 1``).
        max_steps: the budget.
    """

    converged: bool
    criterion: str
    iteration: int
    iterations: int
    max_steps: int

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def sentence(self) -> str:
        if self.converged:
            return (f"converged at iteration {self.iteration} of {self.max_steps} allowed "
                    f"({self.criterion})")
        return f"did not converge: stopped after the {self.max_steps} allowed iterations ({self.criterion})"


def _record(history, value, accepted, stalls, tol, atol, atol_text, bar):
    """Append one iteration's loss and apply the stop rules shared by the solvers.

    Returns the new stall count and the criterion that stops the fit (``None`` to go on): an
    iteration stalls unless it was ``accepted`` and lowered the loss by more than
    ``max(tol * previous, atol)``; ``PATIENCE`` stalls in a row, or a zero loss, stop.
    """
    previous = history[-1]
    history.append(float(value))
    bar.set_postfix(loss=f"{history[-1]:.4e}", refresh=False)
    stalls = 0 if accepted and previous - history[-1] > max(tol * previous, atol) else stalls + 1
    if history[-1] == 0.0:
        return stalls, "zero loss"
    if stalls >= PATIENCE:
        return stalls, _stall_rule(tol, atol, atol_text)
    return stalls, None


def _stall_rule(tol, atol=0.0, atol_text=None):
    rule = f"relative loss decrease <= {tol:g}"
    if atol > 0:
        rule += f" or {atol_text or f'absolute decrease <= {atol:g}'}"
    return rule + f" for {PATIENCE} consecutive iterations"


def levenberg_marquardt(residuals, x, steps, tol, desc, progress, jacobian=None, atol: float = 0.0,
                        atol_text: str | None = None):
    """Levenberg's damped Gauss-Newton (More 1978) with the Jacobian from ``jax.jacfwd``.

    Minimises ``|residuals(x)|^2``; the damping ``mu`` (relative to the mean diagonal of
    ``J^T J``) falls threefold after an accepted step and rises tenfold after a rejected one.
    Stops when the loss has not fallen by more than ``max(tol * loss, atol)`` for ``PATIENCE``
    iterations in a row, or is exactly zero.

    Args:
        jacobian: function of ``x`` returning ``d residuals / d x`` (default ``jax.jacfwd(residuals)``).
        atol: absolute loss decrease below which an iteration counts as stalled (0: off);
            atol_text: how the report names it (e.g. in chi^2 units).

    Returns:
        (x, history, Convergence): the final point, the loss after every iteration (first entry:
        start) and how it stopped. ``Convergence.iteration`` is the iteration at which the stall
        rule fired, i.e. the last of the ``PATIENCE`` stalled ones.
    """
    from tqdm.auto import tqdm

    def loss(x_):
        return jnp.sum(residuals(x_) ** 2)

    @jax.jit
    def lm_step(x_, mu):
        r = residuals(x_)
        J = (jax.jacfwd(residuals) if jacobian is None else jacobian)(x_)
        H = J.T @ J
        damp = mu * jnp.full((H.shape[0],), jnp.mean(jnp.diagonal(H)))
        trial = x_ - jnp.linalg.solve(H + jnp.diag(damp), J.T @ r)
        new, old = loss(trial), jnp.sum(r**2)
        better = jnp.isfinite(new) & (new < old)
        return (jnp.where(better, trial, x_), jnp.where(better, jnp.maximum(mu / 3.0, 1e-12), mu * 10.0),
                jnp.where(better, new, old), better, old)

    mu = jnp.asarray(1e-3, dtype=x.dtype)
    # The starting loss comes from the first step's program: evaluated on its own (eagerly, op by
    # op, or as a second program) it costs as much as tracing the residuals again.
    history = None if steps > 0 else [float(jax.jit(loss)(x))]
    stalls, criterion = 0, None
    bar = tqdm(range(steps), desc=desc, disable=not progress)
    for _ in bar:
        x, mu, value, better, start = lm_step(x, mu)
        history = history or [float(start)]
        stalls, criterion = _record(history, value, bool(better), stalls, tol, atol, atol_text, bar)
        if criterion:
            break
    bar.close()
    done = len(history) - 1
    return x, history, Convergence(converged=criterion is not None, criterion=criterion or "max_steps",
                                   iteration=done, iterations=done, max_steps=steps)


def whitened_lbfgs(residuals, x, steps, tol, refresh, desc, progress, floor: float = 1e-12, atol: float = 0.0,
                   atol_text: str | None = None):
    """``optax.lbfgs`` (zoom line search) on ``|residuals(x)|^2`` in whitened variables.

    The consistent-fit loss is badly scaled (its Gauss-Newton matrix ``H = J^T J`` spans ~20
    decades: masses against small products of inertia, identifiable directions against the
    weak prior pull), which stalls any first-order method. So L-BFGS runs on ``z`` with
    ``x = x_0 + P z``, ``P = V diag(max(lambda, floor lambda_max))^-1/2`` from ``H(x_0) = V
    diag(lambda) V^T``: near ``x_0`` the loss in ``z`` has a Hessian close to the identity (the
    preconditioning of Nocedal & Wright 2006, sec. 7.2, with the Gauss-Newton matrix). Every
    ``refresh`` iterations ``x_0`` moves to the current point and ``P`` and the L-BFGS memory
    are renewed, because ``H`` changes along the nonlinear log-Cholesky map.

    Returns:
        (x, history, Convergence) as ``levenberg_marquardt`` (same stall rule).
    """
    import optax
    from tqdm.auto import tqdm

    def loss(x_):
        return jnp.sum(residuals(x_) ** 2)

    @jax.jit
    def whitening(x0):
        J = jax.jacfwd(residuals)(x0)
        eig, V = jnp.linalg.eigh(J.T @ J)
        return V / jnp.sqrt(jnp.maximum(eig, floor * eig[-1]))[None, :]

    opt = optax.lbfgs()

    def loss_z(z, x0, P):
        return loss(x0 + P @ z)

    value_and_grad = optax.value_and_grad_from_state(loss_z)

    @jax.jit
    def update(z, state, x0, P):
        value, grad = value_and_grad(z, x0, P, state=state)
        updates, state = opt.update(grad, state, z, value=value, grad=grad,
                                    value_fn=lambda z_: loss_z(z_, x0, P))
        # The zoom line search leaves the loss at the new point in the state.
        return optax.apply_updates(z, updates), state, optax.tree_utils.tree_get(state, "value"), value

    # The starting loss from the first update (as in levenberg_marquardt above).
    history = None if steps > 0 else [float(jax.jit(loss)(x))]
    stalls, criterion = 0, None
    bar = tqdm(range(steps), desc=desc, disable=not progress)
    z = state = P = None
    for k in bar:
        if k % refresh == 0:
            x = x if z is None else x + P @ z
            P = whitening(x)
            z = jnp.zeros_like(x)
            state = opt.init(z)
        z, state, value, start = update(z, state, x, P)
        history = history or [float(start)]
        stalls, criterion = _record(history, value, True, stalls, tol, atol, atol_text, bar)
        if criterion:
            break
    bar.close()
    done = len(history) - 1
    return x + P @ z, history, Convergence(converged=criterion is not None, criterion=criterion or "max_steps",
                                           iteration=done, iterations=done, max_steps=steps)


def optimistix_lm(residuals, x, steps, rtol=1e-10, atol=1e-14):
    """``optimistix.least_squares`` with ``optimistix.LevenbergMarquardt(rtol, atol)``.

    The whole loop runs in one compiled ``lax.while_loop``, so no per-iteration history is
    available: the history holds the start and the final loss only. optimistix stops on its
    Cauchy criterion (step and loss change both within ``atol + rtol |.|``, max-norm).

    Returns:
        (x, history, Convergence).
    """
    try:
        import optimistix as optx
    except ImportError as err:  # optional: only this solver needs it
        raise ImportError('solver "optimistix_lm" needs optimistix: pip install optimistix') from err

    def loss(x_):
        return jnp.sum(residuals(x_) ** 2)

    solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)

    @jax.jit
    def solve(x0):
        sol = optx.least_squares(lambda y, _: residuals(y), solver, x0, max_steps=steps, throw=False)
        return sol.value, sol.stats["num_steps"], sol.result == optx.RESULTS.successful

    start = float(loss(x))
    x, num, ok = solve(x)
    num, ok = int(num), bool(ok)
    criterion = f"optimistix Cauchy termination (rtol={rtol:g}, atol={atol:g})" if ok else "max_steps"
    return x, [start, float(loss(x))], Convergence(converged=ok, criterion=criterion, iteration=num,
                                                   iterations=num, max_steps=steps)
