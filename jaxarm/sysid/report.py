"""Metrics, tables and plots of an identification run.

Relative errors use ``|est - true| / max(|true|, floor)`` with ``floor = 1e-6 max |true|``
so that base parameters whose true value is zero (e.g. products of inertia of symmetric links)
are judged on an absolute scale instead of dividing by zero.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["relative_errors", "torque_rmse", "markdown_table", "plot_convergence", "plot_torques",
           "residual_spectrum", "plot_residuals", "plot_residual_spectra"]


def relative_errors(estimate, truth, floor: float = 1e-6) -> np.ndarray:
    """(b,) ``|estimate - truth| / max(|truth|, floor * max|truth|)``."""
    estimate, truth = np.asarray(estimate, dtype=float), np.asarray(truth, dtype=float)
    scale = np.maximum(np.abs(truth), floor * max(float(np.abs(truth).max()), 1e-300))
    return np.abs(estimate - truth) / scale


def torque_rmse(predicted, measured) -> np.ndarray:
    """(n,) per-joint RMS of ``predicted - measured`` [N m | N]; inputs (N, n)."""
    return np.sqrt(np.mean((np.asarray(predicted) - np.asarray(measured)) ** 2, axis=0))


def _fmt(x):
    return "" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.6g}"


def markdown_table(labels, columns: dict) -> str:
    """A markdown table: one row per label, one column per entry of ``columns`` (name -> (b,) values or None)."""
    names = [k for k, v in columns.items() if v is not None]
    lines = ["| base parameter | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for r, label in enumerate(labels):
        cells = [_fmt(float(columns[k][r])) for k in names]
        lines.append(f"| `{label}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_convergence(path: Path, histories: dict, title: str = "fit convergence") -> Path:
    """Loss per iteration (log scale), one line per fit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for name, history in histories.items():
        ax.semilogy(np.arange(len(history)), np.maximum(np.asarray(history), 1e-300), label=name)
    ax.set_xlabel("iteration")
    ax.set_ylabel("loss")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _per_joint_figure(path: Path, n: int, draw, *, width: float, row_height: float, title: str, xlabel: str,
                      legend_columns: int) -> Path:
    """One subplot per joint, shared x axis; ``draw(ax, j)`` fills subplot ``j``. Saved to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(n, 1, figsize=(width, row_height * n), sharex=True, squeeze=False)
    for j in range(n):
        draw(axes[j, 0], j)
    axes[0, 0].set_title(title)
    axes[0, 0].legend(fontsize=7, ncol=legend_columns)
    axes[-1, 0].set_xlabel(xlabel)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_torques(path: Path, t, measured, predictions: dict, title: str = "held-out torque prediction") -> Path:
    """Measured vs predicted efforts per joint on the held-out log."""
    measured = np.asarray(measured)

    def draw(ax, j):
        ax.plot(t, measured[:, j], color="0.6", lw=0.8, label="measured")
        for name, pred in predictions.items():
            ax.plot(t, np.asarray(pred)[:, j], lw=1.0, label=name)
        ax.set_ylabel(f"tau{j + 1}")

    return _per_joint_figure(path, measured.shape[1], draw, width=7, row_height=1.8, title=title, xlabel="t [s]",
                             legend_columns=3)


def _uniform(t, x):
    """``x`` (N, n) sampled at the (N,) times ``t`` (possibly uneven), linearly interpolated onto a
    uniform grid at the median step; returns (grid, values, step)."""
    t = np.asarray(t, dtype=float)
    step = float(np.median(np.diff(t)))
    grid = t[0] + step * np.arange(int(np.floor((t[-1] - t[0]) / step)) + 1)
    x = np.asarray(x, dtype=float)
    return grid, np.stack([np.interp(grid, t, x[:, j]) for j in range(x.shape[1])], axis=1), step


def residual_spectrum(t, residual, segment: float | None = None):
    """Welch power spectral density of torque residuals, per joint.

    Uneven sample times are first interpolated linearly onto a uniform grid at the median step
    (Welch needs one); ``segment`` is the Welch segment length [s] (Hann window, half overlap;
    default a third of the record, so that slow excitations are resolved).

    Args:
        t: (N,) times [s]; residual: (N, n) predicted minus measured effort [N m | N].

    Returns:
        frequencies (F,) [Hz], psd (F, n) [(N m)^2 / Hz].
    """
    from scipy.signal import welch

    grid, values, step = _uniform(t, residual)
    segment = (grid[-1] - grid[0]) / 3.0 if segment is None else segment
    per_segment = max(8, min(values.shape[0], int(round(segment / step))))
    freq, psd = welch(values, fs=1.0 / step, nperseg=per_segment, axis=0, detrend="constant")
    return freq, psd


def plot_residuals(path: Path, t, measured, predictions: dict, title: str = "held-out torque residuals") -> Path:
    """Residual (predicted minus measured) per joint over time, one line per model."""
    measured = np.asarray(measured)

    def draw(ax, j):
        for name, pred in predictions.items():
            ax.plot(t, np.asarray(pred)[:, j] - measured[:, j], lw=0.7, label=name)
        ax.axhline(0.0, color="0.5", lw=0.5)
        ax.set_ylabel(f"res{j + 1}")

    return _per_joint_figure(path, measured.shape[1], draw, width=8, row_height=1.6, title=title, xlabel="t [s]",
                             legend_columns=4)


def plot_residual_spectra(path: Path, t, measured, predictions: dict,
                          title: str = "held-out residual spectrum (Welch)") -> Path:
    """Per-joint power spectral density of each model's residual (``residual_spectrum``), log-log."""
    measured = np.asarray(measured)
    spectra = {name: residual_spectrum(t, np.asarray(pred) - measured) for name, pred in predictions.items()}

    def draw(ax, j):
        for name, (freq, psd) in spectra.items():
            ax.loglog(freq[1:], np.maximum(psd[1:, j], 1e-300), lw=0.8, label=name)
        ax.set_ylabel(f"PSD{j + 1}")

    return _per_joint_figure(path, measured.shape[1], draw, width=7, row_height=1.6, title=title,
                             xlabel="frequency [Hz]", legend_columns=4)
