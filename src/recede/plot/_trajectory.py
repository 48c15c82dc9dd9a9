"""Time-series figures: one panel per channel, references, constraint bands and a status strip.

These helpers take plain arrays, so any layer can use them. They build figures with the object API
(:class:`matplotlib.figure.Figure`), never through ``pyplot``'s global state, so they work on the
"Agg" backend, in threads and in web servers alike.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from numpy.typing import ArrayLike

from .._docstrings import shared_doc
from .._validate import as_vector
from ..errors import DimensionError, InvalidParameterError
from ._axes import (BAND_COLOR, GROUP_COLORS, REFERENCE_COLOR, add_legend, as_channels, axis_label, channel_bounds,
                    channel_labels, check_events, diverges, draw_series, events_strip, finite_range, new_figure,
                    padded_limits, shade, style_axes, symlog_axis, symlog_limits)

__all__ = ["plot_trajectories"]


@shared_doc
def plot_trajectories(
    t: ArrayLike,
    series: Mapping[str, ArrayLike],
    bands: Mapping[str, tuple[ArrayLike, ArrayLike]] | None = None,
    names: Mapping[str, Sequence[str]] | None = None,
    *,
    references: Mapping[str, ArrayLike] | None = None,
    overlays: Mapping[str, Mapping[str, ArrayLike]] | None = None,
    units: Mapping[str, Sequence[str | None]] | None = None,
    labels: Mapping[str, str] | None = None,
    events: Mapping[str, ArrayLike] | None = None,
    title: str | None = None, figure: Figure | None = None, figsize: tuple[float, float] | None = None,
) -> Figure:
    """Plot grouped time series, one panel per channel, with references and constraint bands.

    Parameters
    ----------
    t : array_like, shape (T + 1,)
        Sample times in seconds.
    series : mapping of str to array_like
        Group key (for example ``"y"``, ``"u"``) to an array of shape (T + 1, n) (samples, drawn
        as lines) or (T, n) (one value per step, drawn as a zero-order-hold staircase). Groups
        are drawn top to bottom in the mapping's order.
    bands : mapping of str to (lo, hi), optional
        Per-channel bounds of a group; the region outside ``[lo, hi]`` is shaded and the finite
        limits drawn dashed. Infinite bounds draw nothing.
    names : mapping of str to sequence of str, optional
        Channel names of each group (default ``<key>1, <key>2, ...``).
    references : mapping of str to array_like, optional
        Reference signals of a group, same shape as its series, drawn dashed (a channel whose
        reference is all NaN has none).
    overlays : mapping of str to mapping of str to array_like, optional
        Extra traces per group, ``{group: {legend label: array}}``, drawn dotted (for example
        the commanded input beside the applied, saturated one).
    units : mapping of str to sequence of str, optional
        Units per channel (or one str for the whole group), appended to the axis label as
        ``name [unit]`` unless the name already carries one in brackets.
    labels : mapping of str to str, optional
        Legend label of each group's trace (default: the group key).
    events : mapping of str to array_like of bool, optional
        Per-step flags, shape (T,), shown as coloured spans in a status strip under the panels
        (for example ``{"fallback": ..., "failed": ...}``). The strip is omitted when nothing
        is flagged.
    .. shared:: figure

    Returns
    -------
    matplotlib.figure.Figure
        The figure; time is on the shared x-axis, labelled in seconds.

    Raises
    ------
    DimensionError
        If an array does not match ``t`` or its group's channel count.
    InvalidParameterError
        If ``names`` or ``bands`` have the wrong length.
    """
    times = as_vector(t, "t")
    if times.shape[0] < 2:
        raise DimensionError(f"t must have at least 2 samples; got {times.shape[0]}.")
    groups = {key: as_channels(value, f"series[{key!r}]", times.shape[0]) for key, value in series.items()}
    if not groups:
        raise InvalidParameterError("series must contain at least one group; got an empty mapping.")
    flagged = check_events(events, times.shape[0] - 1)
    rows = sum(arr.shape[1] for arr in groups.values())
    fig, axes = new_figure(figure, rows, figsize, bool(flagged))
    row = 0
    for key, values in groups.items():
        count = values.shape[1]
        channel_names = channel_labels(names, key, count)
        lo, hi = channel_bounds(bands, key, count)
        ref = None
        if references and key in references and references[key] is not None:
            ref = as_channels(references[key], f"references[{key!r}]", times.shape[0])
            if ref.shape[1] != count:
                raise DimensionError(
                    f"references[{key!r}] must have {count} columns like series[{key!r}]; "
                    f"got {ref.shape[1]}."
                )
        extra = {label: as_channels(arr, f"overlays[{key!r}][{label!r}]", times.shape[0])
                 for label, arr in ((overlays or {}).get(key) or {}).items()}
        color = GROUP_COLORS.get(key, f"C{row % 10}")
        for i in range(count):
            ax = axes[row]
            row += 1
            style_axes(ax)
            shown = [values[:, i]]
            has_ref = ref is not None and not np.all(np.isnan(ref[:, i]))
            if ref is not None and has_ref:
                draw_series(ax, times, ref[:, i], color=REFERENCE_COLOR, lw=1.1, ls="--", label="reference")
            for label, arr in extra.items():
                draw_series(ax, times, arr[:, i], color=color, lw=1.0, ls=":", alpha=0.9, label=label)
                shown.append(arr[:, i])
            draw_series(ax, times, values[:, i], color=color, lw=1.6,
                  label=(labels or {}).get(key, key))
            reference = ref[:, i] if ref is not None and has_ref else None
            threshold = diverges(np.concatenate(shown), float(lo[i]), float(hi[i]), reference)
            if reference is not None:
                shown.append(reference)
            if threshold is None:
                limits = padded_limits(finite_range(shown), float(lo[i]), float(hi[i]))
            else:
                limits = symlog_limits(finite_range(shown), threshold)
                symlog_axis(ax, threshold, limits)
                ax.set_title(f"diverges: symlog scale, linear within ±{threshold:.3g}",
                             fontsize=7.5, loc="right", color="0.35")
            band = shade(ax, float(lo[i]), float(hi[i]), limits)
            handles = [Patch(facecolor=BAND_COLOR, alpha=0.25, label="constraint")] if band else []
            ax.set_ylabel(axis_label(channel_names[i], units, key, i), fontsize=9)
            add_legend(ax, handles)
    if flagged:
        events_strip(axes[-1], times, flagged)
    axes[-1].set_xlabel("time [s]", fontsize=9)
    axes[-1].set_xlim(times[0], times[-1])
    if title:
        fig.suptitle(textwrap.fill(title, 90), fontsize=10.5, fontweight="bold")
    return fig
