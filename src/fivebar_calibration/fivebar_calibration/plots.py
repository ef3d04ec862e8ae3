"""PNG plots of a calibration: error maps (Figs. 4/13/16), convergence (Fig. 5/14), residuals.

Pure matplotlib on the Agg backend (no display, no rclpy). Inputs are plain arrays in SI; the
axes show mm and µm for people. Each function writes one PNG and returns its path.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

MM = 1e3


def _as_grid(points: np.ndarray, values: np.ndarray):
    """(X, Y, Z) for pcolormesh when points form a full rectangular lattice, else None."""
    xs, ys = np.unique(np.round(points[:, 0], 9)), np.unique(np.round(points[:, 1], 9))
    if xs.size * ys.size != points.shape[0] or xs.size < 2 or ys.size < 2:
        return None
    z = np.full((ys.size, xs.size), np.nan)
    ix = np.searchsorted(xs, np.round(points[:, 0], 9))
    iy = np.searchsorted(ys, np.round(points[:, 1], 9))
    z[iy, ix] = values
    return xs, ys, z


def _map(ax, points: np.ndarray, errors_mm: np.ndarray, title: str, vmax: float):
    grid = _as_grid(points, errors_mm)
    if grid is not None:
        xs, ys, z = grid
        art = ax.pcolormesh(xs * MM, ys * MM, z, shading='nearest', cmap='viridis', vmin=0.0,
                            vmax=vmax)
    else:
        art = ax.scatter(points[:, 0] * MM, points[:, 1] * MM, c=errors_mm, cmap='viridis',
                         vmin=0.0, vmax=vmax, s=80, marker='s')
    ax.set_title(title)
    ax.set_xlabel('x (mm)')
    ax.set_ylabel('y (mm)')
    ax.set_aspect('equal')
    return art


def error_maps(path: Path | str, points: np.ndarray, before: np.ndarray, after: np.ndarray,
               title: str = 'position error') -> Path:
    """Before/after maps of |error| over the sweep points (N, 2) m; errors (N,) m."""
    points = np.atleast_2d(points)
    b, a = np.asarray(before) * MM, np.asarray(after) * MM
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), constrained_layout=True)
    for ax, values, label in ((axes[0], b, 'before'), (axes[1], a, 'after')):
        vmax = float(np.nanmax(values)) if values.size and np.any(np.isfinite(values)) else 1.0
        art = _map(ax, points, values, f'{label}: mean {np.nanmean(values):.4f} mm, '
                   f'max {np.nanmax(values):.4f} mm', vmax or 1.0)
        fig.colorbar(art, ax=ax, label='|error| (mm)')
    fig.suptitle(title)
    return _save(fig, path)


def convergence(path: Path | str, history: Sequence[float], tolerance: float | None = None,
                title: str = 'iterative method: |E_G| per iteration') -> Path:
    """|E_G| history (m) of the iterative method, log scale (paper Fig. 5/14)."""
    h = np.asarray(history, dtype=float) * MM
    fig, ax = plt.subplots(figsize=(6.5, 4.2), constrained_layout=True)
    if h.size:
        ax.semilogy(np.arange(h.size), np.maximum(h, 1e-12), marker='.', lw=1)
    if tolerance is not None:
        ax.axhline(tolerance * MM, ls='--', color='grey', lw=0.8, label='tolerance')
        ax.legend()
    ax.set_xlabel('iteration')
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel('|E_G| (mm)')
    ax.set_title(title)
    ax.grid(True, which='both', alpha=0.3)
    return _save(fig, path)


def residual_vectors(path: Path | str, points: np.ndarray, before: np.ndarray,
                     after: np.ndarray) -> Path:
    """Error vectors (N, 2) m at the sweep points, before and after, each arrow scaled to fit."""
    points = np.atleast_2d(points) * MM
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), constrained_layout=True)
    for ax, vec, label in ((axes[0], np.atleast_2d(before), 'before'),
                           (axes[1], np.atleast_2d(after), 'after')):
        norm = np.linalg.norm(vec, axis=1)
        big = float(np.nanmax(norm)) if norm.size else 0.0
        span = float(np.ptp(points[:, 0])) if points.shape[0] > 1 else 1.0
        scale = (0.12 * span / (big * MM)) if big > 0 else 1.0
        ax.quiver(points[:, 0], points[:, 1], vec[:, 0] * MM * scale, vec[:, 1] * MM * scale,
                  angles='xy', scale_units='xy', scale=1.0, width=0.004)
        ax.scatter(points[:, 0], points[:, 1], s=6, color='k')
        ax.margins(0.15)
        ax.set_title(f'{label}: largest {big * 1e6:.1f} µm (arrows x{scale:.3g})')
        ax.set_xlabel('x (mm)')
        ax.set_ylabel('y (mm)')
        ax.set_aspect('equal')
    return _save(fig, path)


def _save(fig, path: Path | str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f'.{path.name}.tmp.png')
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path
