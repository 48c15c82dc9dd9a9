"""The record of a Monte Carlo batch of closed loops: statuses, violations, costs, trajectories."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._docstrings import shared_doc
from .._frozen import Frozen
from .._validate import as_int, describe
from ..errors import InvalidParameterError
from ..sets import Box, Polytope
from ._constraint_rows import ConstraintRows
from ._mc_runner import FAILED, FALLBACK, OK, STATUS_NAMES

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["MonteCarloResult"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_PERCENTILES = (5, 50, 95)


@dataclass(frozen=True, eq=False, repr=False)
class MonteCarloResult(Frozen):
    """A batch of ``runs`` closed loops of ``steps`` steps produced by :func:`recede.monte_carlo`.

    Arrays are read-only, run first, then time. Status codes per step: 0 ok (the solve succeeded),
    1 fallback (the solve failed and the controller's fallback move was applied), 2 failed (the solve
    failed with no fallback, or the plant diverged: the run stopped there), 3 not run (after a stop).

    Attributes
    ----------
    runs, steps : int
        Number of runs and of steps per run.
    dt : float
        Sample time in seconds.
    modes : tuple of str
        The disturbance modes of the batch; ``mode[i]`` indexes it for run ``i``.
    mode : ndarray of int, shape (runs,)
        Mode of each run (runs are split across modes in blocks of ``len(x0s)``).
    x0s : ndarray, shape (k, nx)
        The initial states; run ``i`` starts from ``x0s[i % k]``.
    seed : dict
        ``entropy`` and ``spawn_key`` of the batch's SeedSequence (run ``i`` uses its child ``i``).
    status : ndarray of int8, shape (runs, steps)
        Status code of each step.
    completed : ndarray of int, shape (runs,)
        Steps simulated (``steps`` unless the run stopped).
    failures : dict
        Run index -> message, for the runs that stopped.
    x_final : ndarray, shape (runs, nx)
        The last simulated state of each run.
    cost : ndarray, shape (runs,)
        Closed-loop cost of each run's simulated steps, DESIGN.md's stage cost summed with the
        controller's weights (see :func:`recede.sim` metrics); 0 if the controller exposes no weights.
    constraints : dict
        Kind (``"x"``, ``"u"``, ``"du"``, ``"y"``) -> :class:`ConstraintRows` checked.
    violation_count : dict
        Kind -> int array (runs, rows): samples of the run outside each row.
    violation_max : dict
        Kind -> array (runs, rows): largest distance outside each row (0 where none).
    x, u, y, w, noise : ndarray or None
        Trajectories (runs, steps + 1, nx), (runs, steps, nu), (runs, steps + 1, ny) (the true
        outputs ``C x``), (runs, steps, nx) disturbances, (runs, steps, n) measurement noise (None
        without noise); NaN after a run stopped. All None with ``keep="summary"``.
    names : dict
        Channel names ``"x"``, ``"u"``, ``"y"``.
    weights : dict
        The controller weights used for the cost.
    reset : str
        How each run got fresh controller state: ``"state"`` (per-loop state restored in place,
        controller rebuilt once per chunk) or ``"replace"`` (rebuilt for every run).
    chunk_size : int
        Runs per chunk of work.
    executor : str
        Where the batch ran (``"serial"``, ``"processes (2 workers)"``, ``"dask (...)"``).
    elapsed : float
        Wall-clock seconds of the batch (excluding validation).
    cpu_seconds : float
        CPU seconds spent inside the chunks, summed over the processes that ran them (building the
        controllers, the loops, the summaries; not the transport).
    """

    __slots__ = ("runs", "steps", "dt", "modes", "mode", "x0s", "seed", "status", "completed", "failures",
                 "x_final", "cost", "constraints", "violation_count", "violation_max", "x", "u", "y", "w",
                 "noise", "names", "weights", "reset", "chunk_size", "executor", "elapsed", "cpu_seconds")

    runs: int
    steps: int
    dt: float
    modes: tuple[str, ...]
    mode: IntArray
    x0s: FloatArray
    seed: Mapping[str, Any]
    status: NDArray[np.int8]
    completed: IntArray
    failures: Mapping[int, str]
    x_final: FloatArray
    cost: FloatArray
    constraints: Mapping[str, ConstraintRows]
    violation_count: Mapping[str, IntArray]
    violation_max: Mapping[str, FloatArray]
    x: FloatArray | None
    u: FloatArray | None
    y: FloatArray | None
    w: FloatArray | None
    noise: FloatArray | None
    names: Mapping[str, tuple[str, ...]]
    weights: Mapping[str, FloatArray]
    reset: str
    chunk_size: int
    executor: str
    elapsed: float
    cpu_seconds: float

    # -- per step and per run ------------------------------------------------------------------
    @property
    def feasible_fraction(self) -> FloatArray:
        """Fraction of all runs whose solve succeeded (status ok) at each step, shape (steps,)."""
        out: FloatArray = np.mean(self.status == OK, axis=0) if self.runs else np.zeros(self.steps)
        return out

    @property
    def infeasible_count(self) -> IntArray:
        """Number of runs whose solve failed at each step (fallback applied or run stopped)."""
        out: IntArray = np.count_nonzero((self.status == FALLBACK) | (self.status == FAILED), axis=0)
        return out

    @property
    def failed_runs(self) -> IntArray:
        """Indices of the runs that stopped before the last step."""
        out: IntArray = np.flatnonzero(self.completed < self.steps)
        return out

    @property
    def kept(self) -> bool:
        """Whether trajectories were kept (``keep="all"``)."""
        return self.x is not None

    @property
    def steps_per_second(self) -> float:
        """Closed-loop steps simulated per wall-clock second."""
        total = float(np.sum(self.completed))
        return total / self.elapsed if self.elapsed > 0 else math.inf

    def status_counts(self) -> dict[str, int]:
        """Number of steps with each status code name over the whole batch."""
        return {name: int(np.count_nonzero(self.status == code)) for code, name in enumerate(STATUS_NAMES)}

    # -- violations ------------------------------------------------------------------------------
    def violations(self) -> dict[str, list[dict[str, Any]]]:
        """Per kind, one entry per constraint row: ``label``, ``samples`` (violating samples over the
        batch), ``runs`` (runs with at least one), ``max`` (largest distance outside)."""
        result: dict[str, list[dict[str, Any]]] = {}
        for kind, rows in self.constraints.items():
            count, worst = self.violation_count[kind], self.violation_max[kind]
            result[kind] = [
                {"label": rows.labels[j], "samples": int(count[:, j].sum()),
                 "runs": int(np.count_nonzero(count[:, j])),
                 "max": float(worst[:, j].max(initial=0.0))}
                for j in range(rows.n_rows)
            ]
        return result

    @property
    def violating_runs(self) -> IntArray:
        """Indices of the runs that violated any checked constraint row at least once."""
        any_bad = np.zeros(self.runs, dtype=bool)
        for count in self.violation_count.values():
            any_bad |= np.any(count > 0, axis=1)
        out: IntArray = np.flatnonzero(any_bad)
        return out

    @property
    def total_violations(self) -> int:
        """Violating (sample, row) pairs over the whole batch."""
        return int(sum(int(c.sum()) for c in self.violation_count.values()))

    # -- cost ------------------------------------------------------------------------------------
    def cost_statistics(self) -> dict[str, float | int]:
        """Mean, std, min, p5, p50, p95, max of the cost over the runs that completed every step.

        ``n`` says how many runs that is; with none the figures are absent (only ``n = 0``).
        """
        done = self.cost[self.completed == self.steps]
        stats: dict[str, float | int] = {"n": int(done.size)}
        if done.size == 0:
            return stats
        p5, p50, p95 = np.percentile(done, _PERCENTILES)
        stats.update(mean=float(done.mean()), std=float(done.std()), min=float(done.min()), p5=float(p5),
                     p50=float(p50), p95=float(p95), max=float(done.max()))
        return stats

    # -- reports ---------------------------------------------------------------------------------
    def __repr__(self) -> str:
        nx = self.x0s.shape[1]
        return (f"MonteCarloResult(runs={self.runs}, steps={self.steps}, nx={nx}, modes={list(self.modes)}, "
                f"failed runs={self.failed_runs.size}, violating runs={self.violating_runs.size}, "
                f"kept={'all' if self.kept else 'summary'})")

    def summary(self) -> str:
        """A readable multi-line report: feasibility, violations per row, cost statistics."""
        lines = [repr(self)]
        counts = self.status_counts()
        lines.append(f"  steps: {counts['ok']} ok, {counts['fallback']} fallback, {counts['failed']} failed, "
                     f"{counts['not_run']} not run; lowest per-step feasible fraction "
                     f"{float(self.feasible_fraction.min(initial=1.0)):.4f}")
        for mode_index, name in enumerate(self.modes):
            members = self.mode == mode_index
            lines.append(f"  mode {name!r}: {int(members.sum())} runs, "
                         f"{int(np.count_nonzero(self.completed[members] < self.steps))} failed")
        violations = self.violations()
        if not violations:
            lines.append("  constraints: none to check")
        for kind, entries in violations.items():
            lines.append(f"  {kind} constraints ({self.constraints[kind].source}):")
            width = max(len(e["label"]) for e in entries)
            for e in entries:
                lines.append(f"    {e['label']:<{width}}  {e['samples']:>8d} samples in {e['runs']:>6d} runs, "
                             f"max {e['max']:.3g}")
        stats = self.cost_statistics()
        if stats["n"]:
            lines.append(f"  cost over {stats['n']} completed runs: mean {stats['mean']:.6g}, "
                         f"std {stats['std']:.3g}, p5 {stats['p5']:.6g}, p50 {stats['p50']:.6g}, "
                         f"p95 {stats['p95']:.6g}, max {stats['max']:.6g}")
        else:
            lines.append("  cost: no run completed")
        lines.append(f"  {self.executor}, chunk_size={self.chunk_size}, reset={self.reset!r}, "
                     f"{self.elapsed:.3g} s ({self.steps_per_second:.4g} steps/s, {self.cpu_seconds:.3g} CPU s in chunks)")
        return "\n".join(lines)

    def to_dict(self, *, trajectories: bool = False) -> dict[str, Any]:
        """A JSON-serialisable summary (and the trajectories as nested lists if asked).

        Parameters
        ----------
        trajectories : bool, default False
            Include ``x``, ``u``, ``w`` (and ``noise``) when kept; NaN entries become None.

        Returns
        -------
        dict
            ``runs``, ``steps``, ``dt``, ``modes``, ``mode_runs``, ``seed``, ``status_counts``,
            ``feasible_fraction`` and ``infeasible_count`` per step, ``failures``, ``constraints``
            (rows), ``violations`` (per row), ``violating_runs``, ``cost`` (statistics),
            ``reset``, ``chunk_size``, ``executor``, ``elapsed``, ``cpu_seconds``, ``steps_per_second``.
        """
        result: dict[str, Any] = {
            "runs": self.runs, "steps": self.steps, "dt": self.dt, "modes": list(self.modes),
            "mode_runs": {name: int(np.count_nonzero(self.mode == i)) for i, name in enumerate(self.modes)},
            "seed": {"entropy": str(self.seed["entropy"]), "spawn_key": list(self.seed["spawn_key"])},
            "status_counts": self.status_counts(),
            "feasible_fraction": self.feasible_fraction.tolist(),
            "infeasible_count": [int(c) for c in self.infeasible_count],
            "failures": {str(k): v for k, v in self.failures.items()},
            "constraints": {k: rows.to_dict() for k, rows in self.constraints.items()},
            "violations": self.violations(),
            "violating_runs": int(self.violating_runs.size),
            "cost": self.cost_statistics(),
            "reset": self.reset, "chunk_size": self.chunk_size, "executor": self.executor,
            "elapsed": self.elapsed, "cpu_seconds": self.cpu_seconds, "steps_per_second": self.steps_per_second,
        }
        if trajectories and self.kept:
            for key in ("x", "u", "w", "noise"):
                value = getattr(self, key)
                if value is not None:
                    cells = value.astype(object)
                    cells[~np.isfinite(value)] = None
                    result[key] = cells.tolist()
        return result

    # -- figure ----------------------------------------------------------------------------------
    @shared_doc
    def plot(
        self,
        *,
        dims: Sequence[int] = (0, 1),
        max_runs: int = 200,
        phase: bool | None = None,
        title: str | None = None, figure: Figure | None = None, figsize: tuple[float, float] | None = None,
    ) -> Figure:
        """State trajectories overlaid, the state constraint set, and violation markers.

        Parameters
        ----------
        dims : (int, int), default (0, 1)
            The two states of the phase plane.
        max_runs : int, default 200
            Draw at most this many runs (the first ones, plus every violating run up to this cap).
        phase : bool, optional
            Phase plane (default when nx >= 2) or each state over time.
        .. shared:: figure

        Returns
        -------
        matplotlib.figure.Figure
            Grey trajectories (violating runs in red), start points, samples outside the state
            constraints marked with crosses, the state constraint set (projected, clipped to the
            plotted area) shaded; over time, box bounds as bands.

        Raises
        ------
        InvalidParameterError
            If the trajectories were not kept (``keep="summary"``) or ``dims`` is invalid.
        """
        if self.x is None:
            raise InvalidParameterError(
                "MonteCarloResult.plot needs the trajectories; run monte_carlo(..., keep='all').")
        max_runs = as_int(max_runs, "max_runs", owner="MonteCarloResult.plot", minimum=1)
        nx = self.x.shape[2]
        if phase is None:
            phase = nx >= 2
        dims_t = tuple(int(d) for d in dims) if isinstance(dims, (tuple, list)) else ()
        if phase and (len(dims_t) != 2 or len(set(dims_t)) != 2 or not all(0 <= d < nx for d in dims_t)):
            raise InvalidParameterError(
                f"The 'dims' parameter of MonteCarloResult.plot must be two distinct state indices in "
                f"0..{nx - 1}; got {describe(dims)}.")
        bad = self.violating_runs
        chosen = sorted(set(range(min(self.runs, max_runs))) | set(bad[:max_runs].tolist()))[: max(max_runs, 1)]
        flagged = np.zeros(self.runs, dtype=bool)
        flagged[bad] = True
        rows = self.constraints.get("x")
        marks = self._violation_points(self.x, rows, chosen)
        polygon = None
        bands = None
        if rows is not None and phase:
            polygon = _projected_polygon(rows, dims_t, self.x[chosen])
        if rows is not None and not phase:
            bands = _box_bands(rows, nx)
        from ..plot import plot_monte_carlo  # matplotlib loads on the first plot

        return plot_monte_carlo(
            self.x[chosen], t=np.arange(self.steps + 1, dtype=np.float64) * self.dt, violating=flagged[chosen], marks=marks,
            polygon=polygon, bands=bands, dims=dims_t if phase else None, names=self.names["x"], title=title,
            figure=figure, figsize=figsize,
        )

    @staticmethod
    def _violation_points(x: FloatArray, rows: ConstraintRows | None, chosen: list[int]) -> FloatArray:
        """States (samples 1..T of the chosen runs) outside the state constraint rows."""
        if rows is None:
            return np.zeros((0, x.shape[2]))
        X = x[chosen, 1:, :].reshape(-1, x.shape[2])
        X = X[np.all(np.isfinite(X), axis=1)]
        bad = np.any(rows.excess(X) > rows.tolerance, axis=1)
        out: FloatArray = X[bad]
        return out


def _projected_polygon(rows: ConstraintRows, dims: tuple[int, ...], X: FloatArray) -> FloatArray | None:
    """Vertices (counter-clockwise) of the state set projected on ``dims``, clipped to the data's box."""
    finite = X[np.all(np.isfinite(X), axis=-1)]
    if finite.size == 0:
        return None
    lo, hi = finite.min(axis=0), finite.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    # generous margins: the set is drawn beyond the data, the axis limits clip it
    clip = Box(lo - 2.0 * span - 1.0, hi + 2.0 * span + 1.0)
    try:
        region = (Polytope(rows.G, rows.g) & clip).project(list(dims))
        V = region.vertices()
    except Exception:  # noqa: BLE001 - a figure must not fail on a degenerate projection
        return None
    if V.shape[0] < 3:
        return None
    centre = V.mean(axis=0)
    order = np.argsort(np.arctan2(V[:, 1] - centre[1], V[:, 0] - centre[0]))
    out: FloatArray = V[order]
    return out


def _box_bands(rows: ConstraintRows, nx: int) -> tuple[FloatArray, FloatArray]:
    """Per-state bounds implied by single-state rows (infinite where none)."""
    lo, hi = np.full(nx, -np.inf), np.full(nx, np.inf)
    for a, b in zip(rows.G, rows.g, strict=True):
        nonzero = np.flatnonzero(np.abs(a) > 1e-12)
        if nonzero.size == 1:
            i = int(nonzero[0])
            if a[i] > 0:
                hi[i] = min(hi[i], b / a[i])
            else:
                lo[i] = max(lo[i], b / a[i])
    return lo, hi
