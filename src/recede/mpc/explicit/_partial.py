"""PartialEnumerationMPC: a table of the critical regions met online, the QP for the rest (the notes' partial
enumeration, after Pannocchia, Rawlings and Wright 2007)."""

from __future__ import annotations

import time
from collections import OrderedDict
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._validate import as_int, checked_keywords, describe
from ...errors import InvalidParameterError
from ...qp import Status
from ...sets import Polytope
from .._predictive import _Predictor, rebuild_controller, reject_keywords
from ._explicit import parameter_bound
from ..linear._linear import LinearMPC
from ._mpqp import CriticalRegion, _Solver
from .._solution import Solution

FloatArray = NDArray[np.float64]

__all__ = ["PartialEnumerationMPC"]

_OWNER = "PartialEnumerationMPC"


class _Table:
    """Mutable per-controller state: the cached regions (least recently used first) and the counters."""

    __slots__ = ("regions", "stack", "hits", "misses", "evictions", "infeasible")

    def __init__(self) -> None:
        self.regions: OrderedDict[tuple[tuple[int, int], ...], CriticalRegion] = OrderedDict()
        self.stack: tuple[FloatArray, FloatArray, NDArray[np.intp], list[Any]] | None = None
        self.hits = self.misses = self.evictions = self.infeasible = 0


class PartialEnumerationMPC:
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
    The table lives in the controller (it learns along the loop, the controller's only per-loop state);
    ``statistics`` reports hits, misses, QP solves, evictions and the table size. ``replace(**changes)``
    takes this class's arguments and the LinearMPC's (those go to ``mpc.replace``) and starts with an
    empty table; pickling does the same (the table is not shipped).
    """

    __slots__ = ("_args", "mpc", "bound", "max_regions", "_solver", "_table")
    _loop_state: tuple[str, ...] = ("_table",)  # per-loop state, reset between Monte Carlo runs
    _args: dict[str, Any]
    mpc: LinearMPC
    bound: Polytope
    max_regions: int
    _solver: _Solver
    _table: _Table

    @checked_keywords
    def __init__(self, mpc: LinearMPC, region: Polytope | None = None, *, parameter_region: Polytope | None = None,
                 max_regions: int = 100) -> None:
        if not isinstance(mpc, LinearMPC) or mpc.formulation != "condensed":
            raise InvalidParameterError(f"The 'mpc' parameter of {_OWNER} must be a condensed LinearMPC; got "
                                        f"{describe(mpc)}.")
        size = as_int(max_regions, "max_regions", owner=_OWNER, minimum=1)
        bound = parameter_bound(mpc, region, parameter_region, _OWNER)
        solver = _Solver(mpc.qp, bound, 1e-8)
        args = dict(mpc=mpc, region=region, parameter_region=parameter_region, max_regions=max_regions)
        for name, value in dict(_args=args, mpc=mpc, bound=solver.bound, max_regions=size, _solver=solver,
                                _table=_Table()).items():
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{_OWNER} is immutable apart from its table; use replace(...) for a changed design.")

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the constructor arguments: unpickling gives a fresh controller with an empty table."""
        return rebuild_controller, (type(self), self._args)

    def replace(self, **changes: Any) -> PartialEnumerationMPC:
        """A new controller (empty table) with some arguments changed; LinearMPC arguments go to ``mpc.replace``.

        Parameters
        ----------
        **changes
            ``mpc``, ``region``, ``parameter_region``, ``max_regions``, or any argument of :class:`LinearMPC`.

        Returns
        -------
        PartialEnumerationMPC
        """
        own = {k: v for k, v in changes.items() if k in self._args}
        design = {k: v for k, v in changes.items() if k not in self._args}
        args = {**self._args, **own}
        if design:  # an unknown name raises UnknownParameterError in LinearMPC.__init__
            if not isinstance(args["mpc"], LinearMPC):
                raise InvalidParameterError(f"The 'mpc' parameter of {_OWNER} must be a condensed LinearMPC; got "
                                            f"{describe(args['mpc'])}.")
            args["mpc"] = args["mpc"].replace(**design)
        return PartialEnumerationMPC(**args)

    nx = property(lambda self: self.mpc.nx, doc="Length of the state solve expects.")
    nu = property(lambda self: self.mpc.nu, doc="Number of inputs.")
    ny = property(lambda self: self.mpc.ny, doc="Number of outputs.")
    nv = property(lambda self: self.mpc.nv, doc="Number of measured disturbances.")
    horizon = property(lambda self: self.mpc.horizon, doc="Prediction horizon N.")
    dt = property(lambda self: self.mpc.dt, doc="Sample time in seconds.")
    bounds = property(lambda self: self.mpc.bounds, doc="The MPC's resolved bounds.")

    @property
    def statistics(self) -> dict[str, int]:
        """``calls``, ``hits`` (served by the table), ``misses`` (QP solved), ``infeasible``, ``evictions`` and
        ``regions`` (the table's size now)."""
        t = self._table
        return {"calls": t.hits + t.misses, "hits": t.hits, "misses": t.misses, "infeasible": t.infeasible,
                "evictions": t.evictions, "regions": len(t.regions)}

    def _lookup(self, theta: FloatArray) -> CriticalRegion | None:
        t = self._table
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
        t = self._table
        key = cr.sides
        if key in t.regions:
            t.regions.move_to_end(key)
            return
        t.regions[key] = cr
        while len(t.regions) > self.max_regions:
            t.regions.popitem(last=False)
            t.evictions += 1
        t.stack = None

    def solve(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> Solution:
        """The MPC's solution at ``x``, from the table when theta lies in a cached region.

        Parameters
        ----------
        x, r, u_prev, v : array_like
            As in :meth:`LinearMPC.solve`.

        Returns
        -------
        Solution
            ``message`` says ``"cached law"`` (a hit), ``"new region, QP solved"`` (a miss, now cached) or is the
            QP's own (infeasible, a degenerate active set, or theta outside the bound).
        """
        if unknown:
            reject_keywords(f"{_OWNER}.solve", unknown)
        start = time.perf_counter()
        mpc = self.mpc
        theta = mpc._theta(x, r, u_prev, v)
        t = self._table
        cr = self._lookup(theta)
        if cr is not None:
            t.hits += 1
            t.regions.move_to_end(cr.sides)
            return self._from_law(cr, theta, start, "cached law")
        t.misses += 1
        if self.bound.contains(theta, tol=0.0):
            found = self._solver.region_at(theta)  # one QP solve, then the region of its active set
            if isinstance(found, CriticalRegion):
                self._remember(found)
                return self._from_law(found, theta, start, "new region, QP solved")
        sol = mpc.solve(x, r=r, u_prev=u_prev, v=v)  # infeasible, degenerate or outside the bound
        if not sol.ok:
            t.infeasible += 1
        return sol

    def _from_law(self, cr: CriticalRegion, theta: FloatArray, start: float, message: str) -> Solution:
        mpc = self.mpc
        z = cr.F @ theta + cr.g
        U = z[mpc._u_index]
        U.flags.writeable = False
        qp = mpc.qp
        cost = float(0.5 * z @ (qp.H @ z) + (qp.f0 + theta @ qp.F) @ z + 0.5 * theta @ qp.Y @ theta
                     + qp.y0 @ theta + qp.c0)
        slack = float(z[-1]) if mpc._resolved.soft else 0.0
        return Solution(U[0].copy(), U, cost, Status.OPTIMAL, 0, time.perf_counter() - start, cr.active_set,
                        slack, message, None, _Predictor(mpc, z, theta))

    def __call__(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> FloatArray:
        """The move at ``x`` (see :meth:`solve`); raises InfeasibleError / SolverError as the MPC would."""
        if unknown:
            reject_keywords(f"{_OWNER}.__call__", unknown)
        theta = self.mpc._theta(x, r, u_prev, v)
        cr = self._lookup(theta)
        if cr is not None:  # a hit: the first move of the cached law, no Solution built
            t = self._table
            t.hits += 1
            t.regions.move_to_end(cr.sides)
            first = self.mpc._u_index[0]
            move: FloatArray = cr.F[first] @ theta + cr.g[first]
            return move
        sol = self.solve(x, r=r, u_prev=u_prev, v=v)
        if not sol.usable:
            sol.raise_for_status()
        return sol.u

    def __repr__(self) -> str:
        s = self.statistics
        return (f"{_OWNER}(regions={s['regions']}/{self.max_regions}, calls={s['calls']}, hits={s['hits']}, "
                f"misses={s['misses']}, evictions={s['evictions']})")
