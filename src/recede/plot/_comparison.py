"""Several runs overlaid per channel, robust to a run that diverges."""

from __future__ import annotations

import textwrap
from collections.abc import Collection, Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from numpy.typing import ArrayLike

from .._docstrings import shared_doc
from .._validate import as_vector
from ..errors import DimensionError, InvalidParameterError
from ._axes import (BAND_COLOR, DIVERGENCE_FACTOR, FloatArray, REFERENCE_COLOR, add_legend, as_channels, axis_label,
                    channel_bounds, channel_labels, draw_series, finite_range, new_figure, padded_limits, shade,
                    style_axes)

__all__ = ["plot_comparison"]


def _divergent(peaks: Mapping[str, float]) -> set[str]:
    """Runs whose peak magnitude dwarfs the calmest run's (they would flatten the others)."""
    finite = [p for p in peaks.values() if np.isfinite(p)]
    if len(peaks) < 2 or not finite:
        return set()
    calm = max(min(finite), 1e-12)
    return {label for label, p in peaks.items() if not np.isfinite(p) or p > DIVERGENCE_FACTOR * calm}


@shared_doc
def plot_comparison(
    t: ArrayLike,
    runs: Mapping[str, Mapping[str, ArrayLike]],
    bands: Mapping[str, tuple[ArrayLike, ArrayLike]] | None = None,
    names: Mapping[str, Sequence[str]] | None = None,
    *,
    references: Mapping[str, ArrayLike] | None = None,
    groups: Collection[str] | None = None,
    units: Mapping[str, Sequence[str | None]] | None = None,
    title: str | None = None, figure: Figure | None = None, figsize: tuple[float, float] | None = None,
) -> Figure:
    """Overlay several runs, one panel per channel and one colour per run.

    A run whose peak is more than 20 times the calmest run's is not allowed to set the axis
    limits (it would flatten the others); it leaves the panel and a note gives its peak.

    Parameters
    ----------
    t : array_like, shape (T + 1,)
        Sample times in seconds, shared by all runs.
    runs : mapping of str to mapping of str to array_like
        Run label to ``{group: array}`` as in :func:`plot_trajectories`'s ``series``.
    bands : mapping of str to (lo, hi), optional
        Per-channel bounds of a group, shaded outside ``[lo, hi]``.
    names : mapping of str to sequence of str, optional
        Channel names of each group.
    references : mapping of str to array_like, optional
        One reference per group, drawn dashed.
    groups : collection of str, optional
        Groups to draw (default: those of the first run, in its order).
    units : mapping of str to sequence of str, optional
        Units per channel, appended to the axis labels.
    .. shared:: figure

    Returns
    -------
    matplotlib.figure.Figure
        The figure.

    Raises
    ------
    DimensionError
        If a run's arrays do not match ``t`` or each other.
    InvalidParameterError
        If ``runs`` is empty or a run lacks a requested group.
    """
    times = as_vector(t, "t")
    if not runs:
        raise InvalidParameterError("runs must contain at least one run; got an empty mapping.")
    first = next(iter(runs.values()))
    keys = list(groups) if groups is not None else list(first)
    data: dict[str, dict[str, FloatArray]] = {}
    for key in keys:
        data[key] = {}
        for label, run in runs.items():
            if key not in run:
                raise InvalidParameterError(f"run {label!r} has no group {key!r}; it has {sorted(run)}.")
            data[key][label] = as_channels(run[key], f"runs[{label!r}][{key!r}]", times.shape[0])
    rows = sum(next(iter(d.values())).shape[1] for d in data.values())
    fig, axes = new_figure(figure, rows, figsize, False)
    row = 0
    for key, by_run in data.items():
        count = next(iter(by_run.values())).shape[1]
        channel_names = channel_labels(names, key, count)
        lo, hi = channel_bounds(bands, key, count)
        ref = None
        if references and references.get(key) is not None:
            ref = as_channels(references[key], f"references[{key!r}]", times.shape[0])
            if ref.shape[1] != count:
                raise DimensionError(f"references[{key!r}] must have {count} columns; "
                                     f"got {ref.shape[1]}.")
        for i in range(count):
            ax = axes[row]
            row += 1
            style_axes(ax)
            peaks = {label: float(np.nanmax(np.abs(arr[:, i]))) if arr.size else 0.0
                     for label, arr in by_run.items()}
            wild = _divergent(peaks)
            shown = []
            if ref is not None and not np.all(np.isnan(ref[:, i])):
                draw_series(ax, times, ref[:, i], color=REFERENCE_COLOR, lw=1.1, ls="--", label="reference")
                shown.append(ref[:, i])
            for j, (label, arr) in enumerate(by_run.items()):
                draw_series(ax, times, arr[:, i], color=f"C{j}", lw=1.5, label=label)
                if label not in wild:
                    shown.append(arr[:, i])
            limits = padded_limits(finite_range(shown), float(lo[i]), float(hi[i]))
            band = shade(ax, float(lo[i]), float(hi[i]), limits)
            if wild:
                notes = ", ".join(f"{label} leaves the plot (peak |{channel_names[i]}| = "
                                  f"{peaks[label]:.3g})" for label in sorted(wild))
                ax.set_title(notes, fontsize=7.5, loc="right", color="0.35")
            handles = [Patch(facecolor=BAND_COLOR, alpha=0.25, label="constraint")] if band else []
            ax.set_ylabel(axis_label(channel_names[i], units, key, i), fontsize=9)
            add_legend(ax, handles)
    axes[-1].set_xlabel("time [s]", fontsize=9)
    axes[-1].set_xlim(times[0], times[-1])
    if title:
        fig.suptitle(textwrap.fill(title, 90), fontsize=10.5, fontweight="bold")
    return fig
