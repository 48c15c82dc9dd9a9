"""Many closed-loop runs at once: a phase portrait (or states over time) with the constraint set."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon

from .._docstrings import shared_doc
from ..errors import DimensionError
from ._axes import BAND_COLOR, FloatArray, add_legend, new_figure, shade, style_axes

__all__ = ["plot_monte_carlo"]

_RUN_COLOR = "0.45"
_VIOLATING_COLOR = "#d62728"
_SET_COLOR = "#1f77b4"


@shared_doc
def plot_monte_carlo(
    x: FloatArray,
    *,
    t: FloatArray,
    violating: np.ndarray,
    marks: FloatArray,
    polygon: FloatArray | None = None,
    bands: tuple[FloatArray, FloatArray] | None = None,
    dims: tuple[int, ...] | None = (0, 1),
    names: Sequence[str] | None = None,
    title: str | None = None, figure: Figure | None = None, figsize: tuple[float, float] | None = None,
) -> Figure:
    """Overlay state trajectories of many runs.

    Parameters
    ----------
    x : ndarray, shape (runs, T + 1, nx)
        Trajectories (NaN after a run stopped).
    t : ndarray, shape (T + 1,)
        Sample times in seconds (for the over-time view).
    violating : ndarray of bool, shape (runs,)
        Runs drawn in red.
    marks : ndarray, shape (k, nx)
        States to mark with a cross (samples outside the state constraints).
    polygon : ndarray, shape (m, 2), optional
        Vertices, in order, of the state constraint set projected on ``dims`` (phase plane only).
    bands : (lo, hi), optional
        Per-state bounds for the over-time view.
    dims : (int, int) or None
        The phase-plane states; None draws each state over time.
    names : sequence of str, optional
        State names.
    .. shared:: figure

    Returns
    -------
    matplotlib.figure.Figure
    """
    if x.ndim != 3:
        raise DimensionError(f"x of plot_monte_carlo must have shape (runs, T + 1, nx); got shape {x.shape}.")
    nx = x.shape[2]
    labels = list(names) if names is not None and len(names) == nx else [f"x{i + 1}" for i in range(nx)]
    if dims is not None:
        fig = figure if figure is not None else Figure(figsize=figsize or (6.0, 5.0), layout="constrained")
        ax = fig.subplots()
        i, j = dims
        if polygon is not None:
            ax.add_patch(Polygon(polygon, closed=True, facecolor=_SET_COLOR, alpha=0.08, edgecolor=_SET_COLOR,
                                 lw=1.0, label="state constraints"))
        for run in range(x.shape[0]):
            bad = bool(violating[run])
            ax.plot(x[run, :, i], x[run, :, j], color=_VIOLATING_COLOR if bad else _RUN_COLOR,
                    lw=0.7 if bad else 0.5, alpha=0.6 if bad else 0.35, zorder=3 if bad else 2)
        ax.plot(x[:, 0, i], x[:, 0, j], "o", ms=3, color="k", zorder=4, label="start")
        if marks.shape[0]:
            ax.plot(marks[:, i], marks[:, j], "x", ms=5, color=_VIOLATING_COLOR, zorder=5,
                    label=f"violation ({marks.shape[0]})")
        finite = x[..., [i, j]].reshape(-1, 2)
        finite = finite[np.all(np.isfinite(finite), axis=1)]
        if finite.size:
            lo, hi = finite.min(axis=0), finite.max(axis=0)
            pad = 0.08 * np.maximum(hi - lo, 1e-6)
            ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
            ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
        ax.set_xlabel(labels[i])
        ax.set_ylabel(labels[j])
        style_axes(ax)
        handles: list[Any] = [Line2D([], [], color=_RUN_COLOR, lw=0.8, label=f"runs ({x.shape[0]})")]
        if np.any(violating):
            handles.append(Line2D([], [], color=_VIOLATING_COLOR, lw=0.8,
                                  label=f"violating runs ({int(np.count_nonzero(violating))})"))
        add_legend(ax, handles)
        if title:
            fig.suptitle(title)
        return fig
    fig, axes = new_figure(figure, nx, figsize, False)
    for k, ax in enumerate(axes):
        for run in range(x.shape[0]):
            bad = bool(violating[run])
            ax.plot(t, x[run, :, k], color=_VIOLATING_COLOR if bad else _RUN_COLOR, lw=0.6,
                    alpha=0.9 if bad else 0.35)
        values = x[:, :, k][np.isfinite(x[:, :, k])]
        if values.size:
            lo_v, hi_v = float(values.min()), float(values.max())
            pad = 0.08 * max(hi_v - lo_v, 1e-6)
            limits = (lo_v - pad, hi_v + pad)
            extra: list[Any] = []
            if bands is not None:
                lo, hi = float(bands[0][k]), float(bands[1][k])
                limits = (min(limits[0], lo - pad) if np.isfinite(lo) else limits[0],
                          max(limits[1], hi + pad) if np.isfinite(hi) else limits[1])
                if shade(ax, lo, hi, limits):
                    extra.append(Patch(color=BAND_COLOR, alpha=0.3, label="bound"))
            ax.set_ylim(*limits)
            add_legend(ax, extra)
        ax.set_ylabel(labels[k])
        style_axes(ax)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    return fig
