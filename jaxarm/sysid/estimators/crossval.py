"""The weight of the regularised consistent fit, chosen by cross-validation on time blocks.

Samples of one log are correlated in time (filtered derivatives, slow trajectories), so random
folds would leak: a held-out sample's neighbours would be in the training set. The folds here
are contiguous time blocks (Arlot & Celisse 2010, "A survey of cross-validation procedures for
model selection", Statist. Surv. 4, sec. 8.1, for dependent data). For each weight of a grid
and each fold, ``fit_consistent_regularized`` is fitted on the other blocks and scored by the
held-out block's torque mean squared error per joint. The chosen weight minimises the mean over
folds of the summed (over joints) MSE (``rule="min"``), or is the largest weight within one
standard error of that minimum (``rule="1se"``, Hastie, Tibshirani & Friedman 2009, "The
Elements of Statistical Learning", sec. 7.10: the most regularised model that the folds cannot
tell from the best).
"""

from __future__ import annotations

import dataclasses
import reprlib

import numpy as np

from jaxarm.sysid.estimators.consistent import RegularizedFit, fit_consistent_regularized

__all__ = ["CrossValidation", "cross_validate", "contiguous_blocks", "RULES"]

RULES = ("min", "1se")


@dataclasses.dataclass(frozen=True)
class CrossValidation:
    """Attributes:
        grid: (G,) regularisation weights tried, ascending.
        mse: (G, K, n) held-out torque MSE [(N m)^2 | N^2] per weight, fold and joint.
        summed: (G, K) ``mse`` summed over joints.
        mean: (G,) mean of ``summed`` over folds; se: (G,) its standard error (std / sqrt K).
        chosen: the weight chosen by ``rule``; chosen_index: its index in ``grid``.
        rule: ``"min"`` or ``"1se"`` (module docstring).
        converged: (G, K) bool: each fold's fit met its stopping rule.
        fold_blocks: for each fold, the indices of the blocks it holds out.
        fit: the final ``RegularizedFit`` on all blocks at ``chosen`` (None when ``refit=False``),
            reached along the grid from its largest weight down with warm starts, as the folds are.
    """

    grid: np.ndarray
    mse: np.ndarray
    summed: np.ndarray
    mean: np.ndarray
    se: np.ndarray
    chosen: float
    chosen_index: int
    rule: str
    converged: np.ndarray
    fold_blocks: tuple
    fit: RegularizedFit | None = None

    def table(self) -> list:
        """One dict per (weight, fold): ``{"regularization", "fold", "mse": [n], "summed", "converged"}``."""
        rows = []
        for g, weight in enumerate(self.grid):
            for k in range(self.mse.shape[1]):
                rows.append({"regularization": float(weight), "fold": k,
                             "mse": [float(v) for v in self.mse[g, k]], "summed": float(self.summed[g, k]),
                             "converged": bool(self.converged[g, k])})
        return rows


def contiguous_blocks(W, y, qd, dof: int, count: int) -> list:
    """Split one log's stacked rows into ``count`` contiguous time blocks of (nearly) equal length.

    Args:
        W: (N n, p) rows, sample-major; y: (N n,); qd: (N, n); count: blocks (>= 2).

    Returns:
        list of ``(W_k, y_k, qd_k)`` in time order.

    Raises:
        ValueError: ``count`` below 2 or above the number of samples, or mismatched shapes.
    """
    W, y, qd = np.asarray(W), np.asarray(y), np.asarray(qd)
    samples = qd.shape[0]
    if W.shape[0] != samples * dof or y.shape != (samples * dof,):
        raise ValueError(f"contiguous_blocks: W {W.shape}, y {y.shape}, qd {qd.shape}; expected "
                         f"({samples}*{dof}, p), ({samples}*{dof},)")
    if not (isinstance(count, (int, np.integer)) and 2 <= count <= samples):
        raise ValueError(f"contiguous_blocks: count={count!r}; expected an integer from 2 to {samples}")
    edges = np.linspace(0, samples, count + 1).round().astype(int)
    return [(W[a * dof: b * dof], y[a * dof: b * dof], qd[a:b]) for a, b in zip(edges[:-1], edges[1:])]


def _stack(blocks, rows):
    """Concatenate blocks and pad to ``rows`` rows with zero-weight copies of the last sample."""
    W = np.concatenate([b[0] for b in blocks])
    y = np.concatenate([b[1] for b in blocks])
    qd = np.concatenate([b[2] for b in blocks])
    dof = qd.shape[1]
    pad = rows - W.shape[0]
    row_weights = np.concatenate([np.ones(W.shape[0]), np.zeros(pad)])
    if pad:
        W = np.concatenate([W, np.repeat(W[-dof:], pad // dof, axis=0)])
        y = np.concatenate([y, np.repeat(y[-dof:], pad // dof)])
        qd = np.concatenate([qd, np.repeat(qd[-1:], pad // dof, axis=0)])
    return W, y, qd, row_weights


def cross_validate(blocks, dof: int, prior_theta, grid, *, folds: int | None = None, rule: str = "min",
                   joint_model=None, prior_joint=None, refit: bool = True, progress: bool = False,
                   **fit_kwargs) -> CrossValidation:
    """K-fold cross-validation of ``regularization`` over contiguous time blocks.

    Each fold holds out a contiguous group of blocks and fits on the rest
    (``fit_consistent_regularized``, with ``joint_model``, ``prior_joint`` and ``fit_kwargs``);
    the training sets are padded to equal rows with zero-weight rows so that one compilation
    serves every fold. Along the grid (descending), each fold's fit starts from its previous
    weight's optimum (warm start). Score: the held-out block's MSE per joint (unweighted).

    Args:
        blocks: sequence of ``(W_k, y_k, qd_k)`` in time order: (N_k n, 13 n) regressor rows,
            (N_k n,) efforts, (N_k, n) velocities (``contiguous_blocks`` splits one log; blocks of
            several logs may be concatenated in time order).
        dof: joints n; prior_theta: (13 n,) prior (``robot_to_theta``).
        grid: weights to try (>= 0; sorted here).
        folds: K; default ``len(blocks)`` (each block one fold); otherwise the blocks are grouped
            into K contiguous groups.
        rule: ``"min"`` (default) or ``"1se"`` (module docstring).
        refit: also fit all blocks at the chosen weight (``CrossValidation.fit``), warm-started
            down the grid: at small weights a cold start can need far more Newton iterations (on
            the Panda log at 1e-7: over 200 cold, 102 warm; docs/sysid-real-joints.md).
        progress: print one line per (weight, fold).

    Returns:
        ``CrossValidation``.

    Raises:
        ValueError: fewer than 2 folds, an unknown rule, an empty or negative grid.
    """
    if rule not in RULES:
        raise ValueError(f"cross_validate: rule={rule!r}; expected one of {list(RULES)}")
    grid = np.sort(np.asarray(grid, dtype=np.float64).reshape(-1))
    if grid.size == 0 or not np.all(grid >= 0):
        raise ValueError(f"cross_validate: grid={reprlib.repr(grid.tolist())}; expected one or more weights >= 0")
    blocks = [tuple(np.asarray(a) for a in b) for b in blocks]
    K = len(blocks) if folds is None else folds
    if not (isinstance(K, (int, np.integer)) and 2 <= K <= len(blocks)):
        raise ValueError(f"cross_validate: folds={folds!r} with {len(blocks)} blocks; expected 2 <= folds <= blocks")
    edges = np.linspace(0, len(blocks), K + 1).round().astype(int)
    fold_blocks = tuple(tuple(range(a, b)) for a, b in zip(edges[:-1], edges[1:]))
    sizes = [sum(blocks[i][0].shape[0] for i in range(len(blocks)) if i not in held) for held in fold_blocks]
    rows = max(sizes)
    G = grid.size
    mse = np.zeros((G, K, dof))
    converged = np.zeros((G, K), dtype=bool)
    for k, held in enumerate(fold_blocks):
        train = _stack([b for i, b in enumerate(blocks) if i not in held], rows)
        W_test = np.concatenate([blocks[i][0] for i in held])
        y_test = np.concatenate([blocks[i][1] for i in held])
        qd_test = np.concatenate([blocks[i][2] for i in held])
        x = None
        for g in range(G - 1, -1, -1):
            fit: RegularizedFit = fit_consistent_regularized(
                train[0], train[1], train[2], dof, prior_theta, joint_model=joint_model, prior_joint=prior_joint,
                regularization=float(grid[g]), row_weights=train[3], init_x=x, **fit_kwargs)
            x = fit.x
            error = (fit.predict(W_test, qd_test) - y_test).reshape(-1, dof)
            mse[g, k] = np.mean(error**2, axis=0)
            converged[g, k] = fit.convergence.converged
            if progress:
                print(f"cross-validation: fold {k + 1}/{K}, regularization {grid[g]:.3g}: held-out summed MSE "
                      f"{mse[g, k].sum():.5g}; {fit.convergence.sentence()}", flush=True)
    summed = mse.sum(axis=2)
    mean = summed.mean(axis=1)
    se = summed.std(axis=1, ddof=1) / np.sqrt(K)
    best = int(np.argmin(mean))
    if rule == "min":
        chosen = best
    else:
        within = np.flatnonzero(mean <= mean[best] + se[best])
        chosen = int(within.max())
    final = None
    if refit:
        W = np.concatenate([b[0] for b in blocks])
        y = np.concatenate([b[1] for b in blocks])
        qd = np.concatenate([b[2] for b in blocks])
        x = None
        for g in range(G - 1, chosen - 1, -1):
            final = fit_consistent_regularized(W, y, qd, dof, prior_theta, joint_model=joint_model,
                                               prior_joint=prior_joint, regularization=float(grid[g]), init_x=x,
                                               **fit_kwargs)
            x = final.x
            if progress:
                print(f"cross-validation: all blocks, regularization {grid[g]:.3g}: "
                      f"{final.convergence.sentence()}", flush=True)
    return CrossValidation(grid=grid, mse=mse, summed=summed, mean=mean, se=se, chosen=float(grid[chosen]),
                           chosen_index=chosen, rule=rule, converged=converged, fold_blocks=fold_blocks, fit=final)
