"""The record of one closed-loop simulation, with its metrics, figure and CSV export."""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .._docstrings import shared_doc
from ..qp import Status
from . import _metrics

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["SimulationResult"]

FloatArray = NDArray[np.float64]
Bounds = tuple[FloatArray, FloatArray]


def _csv_headers(names: Mapping[str, Sequence[str]], with_commanded: bool) -> list[str]:
    """Column names: t, states, outputs, references, inputs (, commanded inputs), status, solve_time."""
    groups = [("x", list(names["x"])), ("y", list(names["y"])),
              ("r", [f"r_{n}" for n in names["y"]]), ("u", list(names["u"]))]
    if with_commanded:
        groups.append(("u_commanded", [f"{n}_commanded" for n in names["u"]]))
    flat = [n for _, group in groups for n in group] + ["t", "status", "solve_time"]
    headers = ["t"]
    for kind, group in groups:
        clash = any(flat.count(n) > 1 for n in group)
        headers += [f"{kind}.{n}" if clash else n for n in group]
    return headers + ["status", "solve_time"]


def _freeze(value: Any) -> None:
    """Make the arrays in ``value`` (an array, or a mapping or tuple of them, one level down) read-only."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    elif isinstance(value, Mapping):
        for item in value.values():
            _freeze(item)
    elif isinstance(value, tuple):
        for item in value:
            if isinstance(item, np.ndarray):
                item.flags.writeable = False


@dataclass(frozen=True, eq=False, repr=False)
class SimulationResult:
    """A closed-loop trajectory of ``T`` steps produced by :func:`recede.simulate`.

    Sample ``t`` of the state, output and reference is at time ``t * dt``; input ``t`` is held
    over ``[t dt, (t + 1) dt)``. All arrays are read-only float64, time first.

    Attributes
    ----------
    t : ndarray, shape (T + 1,)
        Sample times in seconds.
    x : ndarray, shape (T + 1, nx)
        Plant states.
    u : ndarray, shape (T, nu)
        Inputs applied to the plant (after actuator saturation, if any).
    u_commanded : ndarray, shape (T, nu)
        Inputs the controller asked for (equal to ``u`` without actuator limits).
    y : ndarray, shape (T + 1, ny)
        Plant outputs ``C x + Dv v`` (the measured outputs the controller saw).
    r : ndarray, shape (T + 1, ny)
        Reference at each sample (zeros when none was given).
    v : ndarray, shape (T + 1, nv)
        Measured disturbance at each sample.
    status : tuple of Status, length T
        Status of each step's solve (OPTIMAL or FALLBACK; a failed solve stops the simulation).
    solve_time : ndarray, shape (T,)
        Solve time of each step in seconds, as the controller reported it.
    iterations : ndarray of int, shape (T,)
        Solver iterations per step.
    cost : ndarray, shape (T,)
        Optimal value of each step's problem (DESIGN.md's objective; NaN on FALLBACK steps).
    slack : ndarray, shape (T,)
        Soft-constraint slack ``eps`` of each step (0 without soft constraints, NaN on FALLBACK
        steps).
    bounds : dict
        The controller's bounds ``{"u", "du", "y", "x"} -> (lo, hi)`` (empty if it has none).
    names : dict
        The plant's channel names ``{"x", "u", "y", "v"} -> tuple of str``.
    weights : dict
        The controller's resolved weights ``{"Qy", "Qx", "Ru", "Rdu"}`` that it exposes (and
        ``"u_ref"``, the input target of the ``Ru`` term, when it has one).
    u0 : ndarray, shape (nu,)
        The input before the first step (``u_{-1}``).
    actuator_limits : (lo, hi) or None
        The saturation applied between controller and plant.
    dt : float
        Sample time in seconds.
    """

    # __slots__ written out: dataclass(slots=True) with frozen=True raises TypeError instead of
    # AttributeError for an unknown attribute on Python 3.11.
    __slots__ = ("t", "x", "u", "u_commanded", "y", "r", "v", "status", "solve_time", "iterations",
                 "cost", "slack", "bounds", "names", "weights", "cost_kind", "u0", "actuator_limits", "dt")

    t: FloatArray
    x: FloatArray
    u: FloatArray
    u_commanded: FloatArray
    y: FloatArray
    r: FloatArray
    v: FloatArray
    status: tuple[Status, ...]
    solve_time: FloatArray
    iterations: NDArray[np.int64]
    cost: FloatArray
    slack: FloatArray
    bounds: Mapping[str, Bounds]
    names: Mapping[str, tuple[str, ...]]
    weights: Mapping[str, FloatArray]
    cost_kind: str | None
    u0: FloatArray
    actuator_limits: Bounds | None
    dt: float

    def __setstate__(self, state: Any) -> None:
        """Restore from pickle or copy: the frozen fields are set past the dataclass guard."""
        slots = state[1] if isinstance(state, tuple) else state
        for name, value in slots.items():
            _freeze(value)  # unpickled and deep-copied arrays are new: read-only again, as documented
            object.__setattr__(self, name, value)

    @property
    def steps(self) -> int:
        """Number of simulated steps T."""
        return int(self.u.shape[0])

    def __repr__(self) -> str:
        counts = {k: v for k, v in _metrics.status_counts(self.status).items() if v}
        summary = ", ".join(f"{v} {k}" for k, v in counts.items()) or "no steps"
        return (
            f"SimulationResult(steps={self.steps}, dt={self.dt:g} s, nx={self.x.shape[1]}, "
            f"nu={self.u.shape[1]}, ny={self.y.shape[1]}, status: {summary})"
        )

    def metrics(self) -> dict[str, Any]:
        """Closed-loop performance figures, as a JSON-serialisable dict.

        Returns
        -------
        dict
            ``steps``, ``dt``, ``duration`` (s);
            ``tracking``: per output name, ``rms``, ``max_abs``, ``steady_state_rms`` and
            ``steady_state_max_abs`` (over the last 20 % of the samples), ``final`` (signed
            error at the end) and ``weighted`` (whether ``Qy`` weighs it);
            ``cost``: the closed-loop sum of DESIGN.md's stage cost with the controller's own
            weights and norm (``total`` and the ``y``, ``x``, ``u``, ``du`` terms), None when the
            controller's cost is not of those forms (``cost_kind`` None);
            ``violation``: worst excess over each bound kind ``u``, ``du``, ``y``, ``x``
            (0.0 when satisfied or unbounded, None if the bound does not fit the plant), and
            ``violation_by_channel``: the same per kind and channel name;
            ``peak``: largest ``|u|``, ``|du|`` and ``|y|`` per channel;
            ``status``: count of steps per status name;
            ``solve_time``: ``p50``, ``p90``, ``p99``, ``max``, ``mean`` in seconds;
            ``iterations``: ``mean`` and ``max``; ``max_slack``.
        """
        names = self.names
        u_ref = self.weights.get("u_ref")
        du = np.diff(np.vstack([self.u0, self.u]), axis=0)
        return {
            "steps": self.steps,
            "dt": float(self.dt),
            "duration": float(self.steps * self.dt),
            "tracking": _metrics.tracking_errors(self.y, self.r, names["y"], self._output_weight()),
            "cost": None if self.cost_kind is None else _metrics.closed_loop_cost(
                self.x, self.u, self.y, self.r, self.u0, self.weights, u_ref, self.cost_kind),
            "violation": _metrics.worst_violations(self.x, self.u_commanded, self.y, self.u0,
                                                   self.bounds),
            "violation_by_channel": _metrics.channel_violations(
                self.x, self.u_commanded, self.y, self.u0, self.bounds, names),
            "peak": {
                "u": _metrics.peaks(self.u, names["u"]),
                "du": _metrics.peaks(du, names["u"]),
                "y": _metrics.peaks(self.y, names["y"]),
            },
            "status": _metrics.status_counts(self.status),
            "solve_time": _metrics.percentiles(self.solve_time),
            "iterations": {
                "mean": float(np.mean(self.iterations)) if self.steps else 0.0,
                "max": int(np.max(self.iterations)) if self.steps else 0,
            },
            "max_slack": float(np.max(self.slack[np.isfinite(self.slack)], initial=0.0)),
        }

    def _output_weight(self) -> FloatArray | None:
        """The controller's ``Qy``; zeros when its cost is known and has no output term (no output is
        tracked); None when nothing is known of its cost (every output counts as tracked)."""
        Qy = self.weights.get("Qy")
        if Qy is None and self.cost_kind is not None:
            return np.zeros((self.y.shape[1], self.y.shape[1]))
        return Qy

    def _input_band(self) -> Bounds | None:
        """The tighter of the controller's input bounds and the actuator limits."""
        nu = self.u.shape[1]
        lo, hi = np.full(nu, -np.inf), np.full(nu, np.inf)
        for pair in (self.bounds.get("u"), self.actuator_limits):
            if pair is not None and pair[0].shape[0] == nu:
                lo, hi = np.maximum(lo, pair[0]), np.minimum(hi, pair[1])
        return lo, hi

    @shared_doc
    def plot(
        self,
        *,
        states: bool = False,
        units: Mapping[str, Sequence[str | None]] | None = None,
        title: str | None = None, figure: Figure | None = None, figsize: tuple[float, float] | None = None,
    ) -> Figure:
        """Outputs with references, inputs, constraint bands and a status strip.

        Parameters
        ----------
        states : bool, default False
            Also draw one panel per state.
        units : mapping, optional
            Units per channel of ``"y"``, ``"u"``, ``"x"`` for the axis labels.
        .. shared:: figure

        Returns
        -------
        matplotlib.figure.Figure
            Outputs (solid) against references (dashed; none for an output the controller
            does not weigh) and output bounds, then inputs as
            zero-order-hold staircases against input bounds (the commanded input dotted when an
            actuator saturates), the commanded increments ``du`` when they are bounded, then
            states if asked; steps that used the fallback move are
            marked in a strip at the bottom.
        """
        series: dict[str, FloatArray] = {"y": self.y, "u": self.u}
        bands: dict[str, Bounds | None] = {"y": self.bounds.get("y"), "u": self._input_band()}
        names = dict(self.names)
        rate = self.bounds.get("du")
        if rate is not None and (np.isfinite(rate[0]).any() or np.isfinite(rate[1]).any()):
            series["du"] = np.diff(np.vstack([self.u0, self.u_commanded]), axis=0)
            bands["du"] = rate
            names["du"] = tuple(f"Δ{n}" for n in self.names["u"])
        if states:
            series["x"] = self.x
        if states and "x" in self.bounds and self.bounds["x"][0].shape[0] == self.x.shape[1]:
            bands["x"] = self.bounds["x"]
        overlays = {}
        if self.actuator_limits is not None and not np.array_equal(self.u, self.u_commanded):
            overlays["u"] = {"commanded": self.u_commanded}
        fallback = np.array([s is Status.FALLBACK for s in self.status], dtype=bool)
        reference = self.r.copy()
        Qy = self._output_weight()
        if Qy is not None and Qy.ndim == 2 and Qy.shape[1] == reference.shape[1]:
            reference[:, ~np.any(Qy != 0, axis=0)] = np.nan  # an unweighted output (zero column) tracks nothing
        du_units = {"du": units["u"]} if units and "u" in units else {}
        from ..plot import plot_trajectories  # matplotlib loads on the first plot

        return plot_trajectories(
            self.t, series, {k: v for k, v in bands.items() if v is not None}, names,
            references={"y": reference}, overlays=overlays, units={**(units or {}), **du_units},
            labels={"y": "output", "u": "applied" if overlays else "input", "du": "commanded du",
                    "x": "state"},
            events={"fallback move": fallback}, title=title, figure=figure, figsize=figsize,
        )

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the trajectory as CSV, one row per sample.

        Parameters
        ----------
        path : str or path-like
            Output file. The header row names the columns: ``t``, the states, the outputs, the
            references ``r_<output>``, the applied inputs (then ``<input>_commanded`` when an
            actuator saturates), ``status`` and ``solve_time``. When a name of one kind is
            also used by another, every column of that kind is qualified (``x.theta``). The
            last row (time T) has no input, status or solve time: those cells are empty.
        """
        with_commanded = self.actuator_limits is not None
        headers = _csv_headers(self.names, with_commanded)
        nu = self.u.shape[1]
        with open(path, "w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle)
            writer.writerow(headers)
            for k in range(self.t.shape[0]):
                row = [repr(float(self.t[k]))]
                row += [repr(float(z)) for z in (*self.x[k], *self.y[k], *self.r[k])]
                if k < self.steps:
                    row += [repr(float(z)) for z in self.u[k]]
                    if with_commanded:
                        row += [repr(float(z)) for z in self.u_commanded[k]]
                    row += [self.status[k].name, repr(float(self.solve_time[k]))]
                else:
                    row += [""] * (nu * (2 if with_commanded else 1) + 2)
                writer.writerow(row)
