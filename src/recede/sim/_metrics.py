"""Closed-loop performance figures computed from a simulated trajectory (plain arrays in, JSON out)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..qp import Status

__all__ = [
    "tracking_errors",
    "closed_loop_cost",
    "worst_violations",
    "channel_violations",
    "status_counts",
    "percentiles",
    "peaks",
]

FloatArray = NDArray[np.float64]

#: Excess over a bound, relative to max(1, |bound|), below which it counts as satisfied (solver
#: round-off, not a violation).
VIOLATION_TOLERANCE = 1e-9

#: Fraction of the run, at its end, over which the steady-state error is measured.
STEADY_STATE_FRACTION = 0.2


def _tail(length: int) -> int:
    """Number of trailing samples in the steady-state window (at least one)."""
    return max(1, math.ceil(STEADY_STATE_FRACTION * length))


def tracking_errors(
    y: FloatArray, r: FloatArray, names: Sequence[str], Qy: FloatArray | None = None
) -> dict[str, dict[str, Any]]:
    """RMS, max-abs and steady-state tracking error ``y - r`` per output.

    The steady-state figures use the last 20 % of the samples; ``final`` is the signed error at
    the last sample; ``weighted`` says whether the controller's ``Qy`` weighs the output at all, i.e. its
    column is nonzero (for a PSD Qy, its diagonal entry is; an LP's Qy may be (m, ny)); a zero-weight output
    has no reference to track, so its "error" is just its value.
    """
    error = y - r
    tail = error[-_tail(error.shape[0]) :]
    result: dict[str, dict[str, Any]] = {}
    for i, name in enumerate(names):
        weighted = True if Qy is None or Qy.size == 0 else bool(np.any(Qy[:, i] != 0))  # (m, ny) inside a norm too
        result[name] = {
            "rms": float(np.sqrt(np.mean(error[:, i] ** 2))),
            "max_abs": float(np.max(np.abs(error[:, i]))),
            "steady_state_rms": float(np.sqrt(np.mean(tail[:, i] ** 2))),
            "steady_state_max_abs": float(np.max(np.abs(tail[:, i]))),
            "final": float(error[-1, i]),
            "weighted": weighted,
        }
    return result


def _quadratic(z: FloatArray, W: FloatArray | None) -> float:
    """Sum over rows of z_t' W z_t (0 when W is absent or does not fit)."""
    if W is None or W.size == 0 or W.shape != (z.shape[1], z.shape[1]):
        return 0.0
    return float(np.einsum("ti,ij,tj->", z, W, z))


def _one_norm(z: FloatArray, W: FloatArray | None) -> float:
    """Sum over rows of ||W z_t||_1 (0 when W is absent or does not fit)."""
    if W is None or W.size == 0 or W.shape[1] != z.shape[1]:
        return 0.0
    return float(np.abs(z @ W.T).sum())


def _inf_norm(z: FloatArray, W: FloatArray | None) -> float:
    """Sum over rows of ||W z_t||_inf (0 when W is absent or does not fit)."""
    if W is None or W.size == 0 or W.shape[1] != z.shape[1]:
        return 0.0
    return float(np.abs(z @ W.T).max(axis=1, initial=0.0).sum())


def closed_loop_cost(
    x: FloatArray,
    u: FloatArray,
    y: FloatArray,
    r: FloatArray,
    u0: FloatArray,
    weights: Mapping[str, FloatArray],
    u_ref: FloatArray | None = None,
    kind: str = "quadratic",
) -> dict[str, float]:
    """DESIGN.md's stage cost summed along the closed loop, with each term's share.

    ``sum_{t=0..T-1} (y_{t+1} - r_{t+1})' Qy (.) + x_{t+1}' Qx x_{t+1}
    + (u_t - u_ref)' Ru (.) + du_t' Rdu du_t`` with ``du_t = u_t - u_{t-1}``, ``u_{-1} = u0``; for
    ``kind`` ``"1-norm"`` / ``"inf-norm"`` each term is ``||W e_t||_1`` / ``||W e_t||_inf`` instead (the LP
    form). A weight whose size does not match the plant (a controller on an augmented model) is skipped.
    """
    term = {"quadratic": _quadratic, "1-norm": _one_norm, "inf-norm": _inf_norm}[kind]
    du = np.diff(np.vstack([u0, u]), axis=0)
    offset = u if u_ref is None else u - u_ref
    terms = {
        "y": term(y[1:] - r[1:], weights.get("Qy")),
        "x": term(x[1:], weights.get("Qx")),
        "u": term(offset, weights.get("Ru")),
        "du": term(du, weights.get("Rdu")),
    }
    return {"total": float(sum(terms.values())), **terms}


def _excess(z: FloatArray, bounds: tuple[FloatArray, FloatArray] | None) -> FloatArray | None:
    """Per channel, the largest excess of z over [lo, hi] (0 within round-off); None if unfit."""
    if bounds is None:
        return np.zeros(z.shape[1])
    lo, hi = bounds
    if lo.shape[0] != z.shape[1]:
        return None
    if z.shape[0] == 0:
        return np.zeros(z.shape[1])
    with np.errstate(invalid="ignore"):
        excess = np.max(np.maximum(lo - z, z - hi), axis=0)
    scale = np.maximum(1.0, np.maximum(np.abs(np.where(np.isfinite(lo), lo, 0.0)),
                                       np.abs(np.where(np.isfinite(hi), hi, 0.0))))
    return np.where(excess > VIOLATION_TOLERANCE * scale, excess, 0.0)


def _samples(x: FloatArray, u: FloatArray, y: FloatArray, u0: FloatArray) -> dict[str, FloatArray]:
    """What each bound kind is checked on (see worst_violations)."""
    return {"u": u, "du": np.diff(np.vstack([u0, u]), axis=0), "y": y[1:], "x": x[1:]}


def worst_violations(
    x: FloatArray,
    u: FloatArray,
    y: FloatArray,
    u0: FloatArray,
    bounds: Mapping[str, tuple[FloatArray, FloatArray]],
) -> dict[str, float | None]:
    """Largest amount by which any sample exceeds a bound, per kind (0.0 if none does).

    ``u`` and ``du`` are checked on the controller's commanded moves (``du`` from ``u0``);
    ``y`` and ``x`` on the plant's samples 1..T (sample 0 is the initial condition, which no
    controller can change). Excesses within round-off (``1e-9 * max(1, |bound|)``) count as
    satisfied. ``None`` marks a bound whose size does not fit the plant.
    """
    result: dict[str, float | None] = {}
    for kind, z in _samples(x, u, y, u0).items():
        excess = _excess(z, bounds.get(kind))
        result[kind] = None if excess is None else float(np.max(excess, initial=0.0))
    return result


def channel_violations(
    x: FloatArray,
    u: FloatArray,
    y: FloatArray,
    u0: FloatArray,
    bounds: Mapping[str, tuple[FloatArray, FloatArray]],
    names: Mapping[str, Sequence[str]],
) -> dict[str, dict[str, float]]:
    """As :func:`worst_violations`, channel by channel (``du`` channels named after inputs)."""
    result: dict[str, dict[str, float]] = {}
    for kind, z in _samples(x, u, y, u0).items():
        excess = _excess(z, bounds.get(kind))
        labels = names["u" if kind == "du" else kind]
        result[kind] = {} if excess is None else {
            label: float(value) for label, value in zip(labels, excess, strict=True)}
    return result


def status_counts(statuses: Iterable[Status]) -> dict[str, int]:
    """How many steps ended with each status (every status listed, zeros included)."""
    counts = {status.name: 0 for status in Status}
    for status in statuses:
        counts[status.name] += 1
    return counts


def percentiles(values: FloatArray) -> dict[str, float]:
    """p50, p90, p99, max and mean of per-step values (solve times in seconds)."""
    if values.size == 0:
        return {"p50": 0.0, "p90": 0.0, "p99": 0.0, "max": 0.0, "mean": 0.0}
    p50, p90, p99 = np.percentile(values, [50, 90, 99])
    return {
        "p50": float(p50),
        "p90": float(p90),
        "p99": float(p99),
        "max": float(np.max(values)),
        "mean": float(np.mean(values)),
    }


def peaks(values: FloatArray, names: Sequence[str]) -> dict[str, float]:
    """Largest magnitude per channel."""
    if values.shape[0] == 0:
        return {name: 0.0 for name in names}
    return {name: float(np.max(np.abs(values[:, i]))) for i, name in enumerate(names)}
