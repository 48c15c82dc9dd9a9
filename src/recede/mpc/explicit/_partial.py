"""PartialEnumerationMPC: a table of the critical regions met online, the QP for the rest (the notes' partial
enumeration, after Pannocchia, Rawlings and Wright 2007)."""

from __future__ import annotations

import dataclasses
import time
from collections import OrderedDict
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..._frozen import view
from ..._controller import ConstraintSpec, Controller, CostTerms, Export, FailurePolicy, Memory, Signals, Step
from ..._validate import as_int, describe
from ...errors import InvalidParameterError
from ...qp import Status
from ...sets import Polytope
from ..linear import LinearMPC
from ._explicit import parameter_bound
from ._mpqp import CriticalRegion, _Solver

FloatArray = NDArray[np.float64]

__all__ = ["PartialEnumerationMPC"]

_OWNER = "PartialEnumerationMPC"
_OPTIMAL = Status.OPTIMAL


class _Table(Memory):
    """Per-loop state: the last plan (Memory's), the cached regions (least recently used first) and the
    counters."""

    __slots__ = ("regions", "stack", "hits", "misses", "evictions", "infeasible")
    regions: OrderedDict[tuple[tuple[int, int], ...], CriticalRegion]
    stack: tuple[FloatArray, FloatArray, NDArray[np.intp], list[Any]] | None

    def reset(self) -> None:
        super().reset()
        self.regions = OrderedDict()
        self.stack = None
        self.hits = self.misses = self.evictions = self.infeasible = 0


class PartialEnumerationMPC(Controller):
    """A LinearMPC evaluated through a table of the critical regions it has met (partial enumeration).

    At each call the parameter theta (``mpc.parameters(x, r=, u_prev=, v=)``) is looked up in the table of
    cached critical regions. On a hit the region's affine law gives the plan, with no QP; on a miss the QP is
    solved, the critical region of its active set is computed (the same construction as
    :class:`ExplicitMPC`) and added to the table, evicting the least recently used region beyond
    ``max_regions`` (one QP solve per miss). The moves equal ``mpc``'s (to solver tolerance) wherever the QP
    is feasible; where it is not, ``solve`` returns the QP's own result (status INFEASIBLE, or the fallback of
    ``on_failure``). ``__call__`` on a hit returns the cached law's first move without building a Solution.

    Parameters
    ----------
    mpc : LinearMPC
        A condensed LinearMPC (positive definite Hessian).
    region : Polytope, optional
        Bounded set of states; cached regions are clipped to it (points outside go to the QP).
    parameter_region : Polytope, optional
        Bounded set over the whole theta, required when theta holds more than the state.
    max_regions : int, default 100
        Size of the table.

    Notes
    -----
    The table lives in the controller (it learns along the loop, the controller's only per-loop state besides
    ``mpc``'s fallback plan); ``statistics`` reports hits, misses, QP solves, evictions and the table size;
    ``reset()`` empties it. ``replace(**changes)`` takes this class's arguments and the LinearMPC's (those go
    to ``mpc.replace``) and starts with an empty table; pickling does the same (the table is not shipped).
    The failure policy is ``mpc``'s (``on_failure``): it decides where the QP is solved.
    """

    __slots__ = ("mpc", "bound", "max_regions", "_solver")
    mpc: LinearMPC
    bound: Polytope
    max_regions: int
    _solver: _Solver
    _memory: _Table

    _parts: ClassVar[tuple[str, ...]] = ("mpc",)
    _replace_through: ClassVar[str] = "mpc"

    def __init__(self, mpc: LinearMPC, region: Polytope | None = None, *, parameter_region: Polytope | None = None,
                 max_regions: int = 100) -> None:
        if not isinstance(mpc, LinearMPC) or mpc.formulation != "condensed":
            raise InvalidParameterError(f"The 'mpc' parameter of {_OWNER} must be a condensed LinearMPC; got "
                                        f"{describe(mpc)}.")
        if mpc.tail_gain is not None:
            raise InvalidParameterError(f"The 'mpc' parameter of {_OWNER} must have tail='hold': the law is read from "
                                        "the QP's variables, and tail='lqr' inputs are not among them.")
        size = as_int(max_regions, "max_regions", owner=_OWNER, minimum=1)
        bound = parameter_bound(mpc, region, parameter_region, _OWNER)
        solver = _Solver(mpc.qp, bound, 1e-8)
        self._set(mpc=mpc, bound=solver.bound, max_regions=size, _solver=solver,
                  _policy=FailurePolicy(mpc.on_failure, _OWNER))  # the inner controller's policy decides

    def _new_memory(self) -> _Table:
        return _Table()

    nx = property(lambda self: self.mpc.nx, doc="Length of the state solve expects.")
    nu = property(lambda self: self.mpc.nu, doc="Number of inputs.")
    ny = property(lambda self: self.mpc.ny, doc="Number of outputs.")
    nv = property(lambda self: self.mpc.nv, doc="Number of measured disturbances.")
    horizon = property(lambda self: self.mpc.horizon, doc="Prediction horizon N.")
    dt = property(lambda self: self.mpc.dt, doc="Sample time in seconds.")
    # read by sim.simulate (getattr) until it reads constraint_specs()
    bounds = property(lambda self: self.mpc.bounds, doc="The MPC's resolved bounds.")

    signals: Signals = view("mpc.signals", "The signal names and time unit of ``mpc``.")

    @property
    def statistics(self) -> dict[str, int]:
        """``calls``, ``hits`` (served by the table), ``misses`` (QP solved), ``infeasible``, ``evictions`` and
        ``regions`` (the table's size now)."""
        t = self._memory
        return {"calls": t.hits + t.misses, "hits": t.hits, "misses": t.misses, "infeasible": t.infeasible,
                "evictions": t.evictions, "regions": len(t.regions)}

    def _lookup(self, theta: FloatArray) -> CriticalRegion | None:
        t = self._memory
        if not t.regions:
            return None
        if t.stack is None:
            regs = list(t.regions.values())
            A = np.vstack([r.polytope.A for r in regs])
            b = np.concatenate([r.polytope.b for r in regs])
            starts = np.cumsum([0] + [r.polytope.b.shape[0] for r in regs[:-1]]).astype(np.intp)
            t.stack = (A, b + 1e-9 * (1.0 + np.abs(b).max()), starts, regs)
        A, b, starts, regs = t.stack
        hit = np.flatnonzero(np.maximum.reduceat(A @ theta - b, starts) <= 0.0)
        return regs[int(hit[0])] if hit.size else None

    def _remember(self, cr: CriticalRegion) -> None:
        t = self._memory
        key = cr.sides
        if key in t.regions:
            t.regions.move_to_end(key)
            return
        t.regions[key] = cr
        while len(t.regions) > self.max_regions:
            t.regions.popitem(last=False)
            t.evictions += 1
        t.stack = None

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """The law of a cached region holding theta; else the QP, whose active set's region is then cached; else
        (infeasible, degenerate, or theta outside the bound) ``mpc``'s own step, its failure policy applied.
        The message says ``"cached law"`` (a hit), ``"new region, QP solved"`` (a miss, now cached) or is the
        QP's own."""
        start = time.perf_counter()
        mpc = self.mpc
        theta = mpc.design.parameters.build(x, r, u_prev, v)
        t = self._memory
        cr = self._lookup(theta)
        if cr is not None:
            t.hits += 1
            t.regions.move_to_end(cr.sides)
            if not detail:  # the first move of the cached law, no plan
                first = mpc.design.u_index[0]
                return Step.brief(_OPTIMAL, cr.F[first] @ theta + cr.g[first], None, None, theta, "cached law")
            return self._from_law(cr, theta, start, "cached law")
        t.misses += 1
        if self.bound.contains(theta, tol=0.0):
            found = self._solver.region_at(theta)  # one QP solve, then the region of its active set
            if isinstance(found, CriticalRegion):
                self._remember(found)
                return self._from_law(found, theta, start, "new region, QP solved")
        step = mpc._policy.settle(mpc, mpc._step(x, r, u_prev, v, True), u_prev)  # infeasible, degenerate, outside
        if step.status is not _OPTIMAL:
            t.infeasible += 1
        return step

    def _from_law(self, cr: CriticalRegion, theta: FloatArray, start: float, message: str) -> Step:
        design = self.mpc.design
        z = cr.F @ theta + cr.g
        U = z[design.u_index]
        U.flags.writeable = False
        qp = design.qp
        cost = float(0.5 * z @ (qp.H @ z) + (qp.f0 + theta @ qp.F) @ z + 0.5 * theta @ qp.Y @ theta
                     + qp.y0 @ theta + qp.c0)
        slack = float(z[-1]) if design.resolved.soft else 0.0
        return Step(_OPTIMAL, U[0].copy(), U, U, theta, message, 0, time.perf_counter() - start, cost,
                    cr.active_set, slack, design.prediction.of(z, theta))

    # -- the protocol ------------------------------------------------------------------------------
    def cost_terms(self) -> CostTerms | None:
        """``mpc``'s quadratic cost (the cached laws are that QP's solutions; None for weights given per stage,
        as ``mpc``'s)."""
        return self.mpc.cost_terms()

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """``mpc``'s constraints."""
        return self.mpc.constraint_specs()

    def export(self) -> Export:
        """The parametric QP the table is built from (``mpc.export()``), with ``extra["bound"]``, the
        theta-polytope the cached regions are clipped to."""
        inner = self.mpc.export()
        return dataclasses.replace(inner, extra={**inner.extra, "bound": self.bound})

    def _summary(self) -> str:
        s = self.statistics
        return (f"regions={s['regions']}/{self.max_regions}, calls={s['calls']}, hits={s['hits']}, "
                f"misses={s['misses']}, evictions={s['evictions']}")
