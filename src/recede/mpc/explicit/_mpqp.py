"""Multiparametric QP: the exact piecewise-affine solution of a ParametricQP over a parameter polytope.

The QP (``recede.qp.ParametricQP`` with a dense, positive definite ``H``) is written one-sided,
``G z <= W + S theta`` (finite simple bounds and rows; equality rows kept once and always active).
For an active set ``A`` with linearly independent rows ``G_A`` the KKT conditions give, with
``M = G_A H^-1 G_A'``,

    lambda(theta) = -M^-1 (W_A + S_A theta + G_A H^-1 (f0 + F' theta))
    z(theta)      = -H^-1 (f0 + F' theta + G_A' lambda(theta)),

and the critical region is ``{theta in Theta : G_i z(theta) <= W_i + S_i theta (i inactive),
lambda_i(theta) >= 0 (i active inequality)}`` (Chebyshev ball and redundancy removal by DAQP).
Regions are found by exploring across facets (Tondel, Johansen, Bemporad 2003; Spjotvold et al.
2006). For theta of at most 4 entries a facet is first crossed at the centroid of its vertices, with
the neighbour's active set guessed from the facet's row (an inactive row joins, or an active row
with a vanishing multiplier leaves) and accepted only if its region holds the stepped point; that
settles the facet when the neighbour holds all of the facet's vertices. Otherwise every facet is
covered by stepping a short distance across it from the Chebyshev centre of the still-uncovered
part of the facet and solving the QP there. Rows that hold with equality at the optimum but are linearly
dependent (duplicates, degenerate vertices) or weakly active are resolved by trying linearly
independent subsets until the region is full-dimensional and holds the point; lower-dimensional
regions are never kept.
"""

from __future__ import annotations

import itertools
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import daqp
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import HalfspaceIntersection, QhullError

from ..._frozen import Frozen
from ...errors import DimensionError, InvalidParameterError, RecedeWarning
from ...qp import ParametricQP, Status, make_backend, solve_lp
from ...sets import Polytope

FloatArray = NDArray[np.float64]

__all__ = ["CriticalRegion", "MPQPSolution", "solve_mpqp"]

_OWNER = "solve_mpqp"


@dataclass(frozen=True, eq=False)
class CriticalRegion(Frozen):
    """One critical region of an mpQP: ``z*(theta) = F theta + g`` for theta in ``polytope``.

    Attributes
    ----------
    polytope : Polytope
        The region in theta-space (irredundant rows, intersected with the parameter bound).
    F : ndarray (n_variables, n_parameters)
    g : ndarray (n_variables,)
        The affine optimiser on the region.
    active_set : tuple of int
        Active constraints in ``QPResult.active``'s numbering (``i < n_variables`` the simple bound of
        ``z_i``, ``n_variables + j`` row ``j``), equality rows included.
    sides : tuple of (int, int)
        The same with the side: ``(index, +1)`` upper bound, ``(index, -1)`` lower, ``(index, 0)`` equality.
    value : tuple of ndarray
        ``(Q, q, c)`` with ``1/2 z'Hz + (f0 + F'theta)'z = 1/2 theta'Q theta + q'theta + c`` on the region
        (the theta-only terms of the QP not included).
    center : ndarray (n_parameters,)
        The Chebyshev centre of the region.
    radius : float
        Its Chebyshev radius.
    """

    __slots__ = ("polytope", "F", "g", "active_set", "sides", "value", "center", "radius")
    polytope: Polytope
    F: FloatArray
    g: FloatArray
    active_set: tuple[int, ...]
    sides: tuple[tuple[int, int], ...]
    value: tuple[FloatArray, FloatArray, float]
    center: FloatArray
    radius: float


@dataclass(frozen=True, eq=False)
class MPQPSolution(Frozen):
    """The partition found by ``solve_mpqp``.

    Attributes
    ----------
    regions : tuple of CriticalRegion
    bound : Polytope
        The parameter region explored (the given bound with the parameter-only rows of the QP).
    build_time : float
        Wall time in seconds.
    qp_solves : int
        QPs solved at stepped points.
    """

    __slots__ = ("regions", "bound", "build_time", "qp_solves")
    regions: tuple[CriticalRegion, ...]
    bound: Polytope
    build_time: float
    qp_solves: int


class _Rows:
    """The one-sided rows ``G z <= W + S theta`` with their QP numbering, side and equality flag."""

    def __init__(self, qp: ParametricQP) -> None:
        nz, n = qp.n_variables, qp.n_parameters
        A = np.asarray(qp.A.toarray() if sp.issparse(qp.A) else qp.A, dtype=np.float64)
        eye, zero = np.eye(nz), np.zeros(n)
        # (g, w, s, QP index, side): g z <= w + s theta; side +1 upper, -1 lower, 0 equality
        rows: list[tuple[FloatArray, float, FloatArray, int, int]] = []
        for i in range(nz):
            if np.isfinite(qp.ub[i]):
                rows.append((eye[i], float(qp.ub[i]), zero, i, 1))
            if np.isfinite(qp.lb[i]):
                rows.append((-eye[i], float(-qp.lb[i]), zero, i, -1))
        pure_A: list[FloatArray] = []
        pure_b: list[float] = []
        for j in range(qp.n_constraints):
            row, k, eq = A[j], nz + j, bool(qp.equality[j])
            sides = []
            if eq or np.isfinite(qp.wu[j]):
                sides.append((row, float(qp.wu[j]), np.asarray(qp.Su[j]), k, 0 if eq else 1))
            if eq or np.isfinite(qp.wl[j]):
                sides.append((-row, float(-qp.wl[j]), -np.asarray(qp.Sl[j]), k, 0 if eq else -1))
            if not np.any(row != 0.0):  # a condition on theta alone: 0 <= w + s theta
                for _, w, s_, _, _ in sides:
                    pure_A.append(-s_)
                    pure_b.append(w)
                continue
            rows.extend(sides[:1] if eq else sides)
        self.G = np.array([t[0] for t in rows]).reshape(-1, nz)
        self.W = np.array([t[1] for t in rows], dtype=np.float64)
        self.S = np.array([t[2] for t in rows]).reshape(-1, n)
        self.index = np.array([t[3] for t in rows], dtype=np.intp)
        self.side = np.array([t[4] for t in rows], dtype=np.intp)
        self.eq = self.side == 0
        self.pure = (np.array(pure_A).reshape(-1, n), np.array(pure_b, dtype=np.float64))


class _Solver:
    """The exploration state: data, found regions, the QP backend for stepped points."""

    def __init__(self, qp: ParametricQP, bound: Polytope, tol: float) -> None:
        self.qp = qp
        H = np.asarray(qp.H.toarray() if sp.issparse(qp.H) else qp.H, dtype=np.float64)
        eig = np.linalg.eigvalsh(0.5 * (H + H.T))
        if eig.min() <= 1e-12 * max(1.0, float(eig.max())):
            raise InvalidParameterError(
                f"The QP of {_OWNER} must have a positive definite Hessian (min eigenvalue {eig.min():.3g}); "
                "use the condensed formulation with a positive input or input-increment weight.")
        self.H = H
        self.Hinv = np.linalg.inv(H)
        self.rows = _Rows(qp)
        self.tol = tol
        self.backend = make_backend(qp, "daqp", {"primal_tol": 1e-10, "dual_tol": 1e-10}, owner=_OWNER)
        pA, pb = self.rows.pure
        Ab = np.vstack([bound.A, pA]) if pA.size else bound.A
        bb = np.concatenate([bound.b, pb]) if pb.size else bound.b
        self.bound = Polytope(Ab, bb).minimal()
        self.regions: list[CriticalRegion] = []
        self.keys: list[tuple[int, ...]] = []  # active set (rows of _Rows) of each region
        self.seen: dict[tuple[int, ...], int] = {}
        self.origin: dict[tuple[int, ...], NDArray[np.intp]] = {}  # per active set: where each region row comes from
        self.qp_solves = 0
        self.unresolved = 0  # facet pieces given up on (no full-dimensional region found there)
        # stacked region rows for fast "already covered?" checks
        self._stack_A: list[FloatArray] = []
        self._stack_b: list[FloatArray] = []
        self._cached: tuple[FloatArray, FloatArray, NDArray[np.intp]] | None = None

    # -- laws ----------------------------------------------------------------------------------
    def law(self, act: tuple[int, ...]) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None:
        """``(Fz, gz, Fl, gl)``: z = Fz theta + gz, lambda_A = Fl theta + gl; None if G_A is dependent."""
        r, qp, Hinv = self.rows, self.qp, self.Hinv
        Ft = qp.F.T
        if not act:
            return -Hinv @ Ft, -Hinv @ qp.f0, np.zeros((0, qp.n_parameters)), np.zeros(0)
        idx = list(act)
        GA = r.G[idx]
        M = GA @ Hinv @ GA.T
        if np.linalg.matrix_rank(GA, tol=1e-9 * max(1.0, float(np.abs(GA).max()))) < len(idx):
            return None
        Minv = np.linalg.inv(M)
        Fl = -Minv @ (r.S[idx] + GA @ Hinv @ Ft)
        gl = -Minv @ (r.W[idx] + GA @ Hinv @ qp.f0)
        Fz = -Hinv @ (Ft + GA.T @ Fl)
        gz = -Hinv @ (qp.f0 + GA.T @ gl)
        return Fz, gz, Fl, gl

    def region(self, act: tuple[int, ...]) -> CriticalRegion | None:
        """The full-dimensional critical region of ``act`` (row numbers of ``_Rows``), or None."""
        laws = self.law(act)
        if laws is None:
            return None
        Fz, gz, Fl, gl = laws
        r = self.rows
        n_rows = r.G.shape[0]
        is_active = np.zeros(n_rows, dtype=bool)
        is_active[list(act)] = True
        inactive = np.flatnonzero(~is_active)
        # primal: G_i (Fz th + gz) <= W_i + S_i th
        Gi = r.G[inactive]
        A1 = Gi @ Fz - r.S[inactive]
        b1 = r.W[inactive] - Gi @ gz
        ineq = [k for k, i in enumerate(act) if not r.eq[i]]
        A = np.vstack([A1, -Fl[ineq], self.bound.A])
        b = np.concatenate([b1, gl[ineq], self.bound.b])
        # where each row comes from: row i + 1 (primal, crossing adds i), -(i + 1) (lambda_i >= 0,
        # crossing drops i), 0 (the bound)
        origin = np.concatenate([inactive + 1, -np.array(act, dtype=np.intp)[ineq] - 1,
                                 np.zeros(self.bound.b.shape[0], dtype=np.intp)])
        # rows with no theta dependence either hold (drop) or make the region empty
        norms = np.sqrt(np.einsum("ij,ij->i", A, A))
        const = norms <= 1e-10 * max(1.0, float(np.abs(b).max(initial=0.0)))
        if np.any(b[const] < -self.tol):
            return None
        live = np.flatnonzero(~const)
        A, b, norms, origin = A[live], b[live], norms[live], origin[live]
        A, b = A / norms[:, None], b / norms
        first = _unique_rows(A, b)
        if first is not None:
            A, b, origin = A[first], b[first], origin[first]
        ball = _ball(A, b)
        if ball is None or ball[1] <= self.tol:
            return None  # empty or lower-dimensional
        center, radius = ball
        keep = np.asarray(daqp.minrep(A, b)) == 0  # DAQP's redundancy removal: 1 = redundant (inputs untouched)
        P = Polytope(A[keep], b[keep])
        self.origin[tuple(act)] = origin[keep]
        qp = self.qp
        # value: 1/2 (Fz th + gz)' H (Fz th + gz) + (f0 + F' th)'(Fz th + gz)
        Q = Fz.T @ self.H @ Fz + qp.F @ Fz + Fz.T @ qp.F.T
        q = Fz.T @ self.H @ gz + qp.F @ gz + Fz.T @ qp.f0
        c = float(0.5 * gz @ self.H @ gz + qp.f0 @ gz)
        active = tuple(sorted({int(r.index[i]) for i in act}))
        for arr in (Fz, gz, Q, q, center):
            arr.flags.writeable = False
        sides = tuple(sorted((int(r.index[i]), int(r.side[i])) for i in act))
        return CriticalRegion(P, Fz, gz, active, sides, (0.5 * (Q + Q.T), q, c), center, float(radius))

    # -- active set at a point -----------------------------------------------------------------
    def region_at(self, theta: FloatArray) -> CriticalRegion | None | bool:
        """The critical region holding ``theta`` (new or found); False if the QP is infeasible there, None
        when no region is found (the QP failed for another reason, or no active set passed the checks)."""
        self.qp_solves += 1
        res = self.backend.solve(theta)
        if res.status is Status.INFEASIBLE:
            return False
        if res.status is not Status.OPTIMAL:
            return None  # a numerical failure is not evidence of infeasibility: the caller counts it
        z = res.z
        r = self.rows
        slack = r.W + r.S @ theta - r.G @ z
        scale = 1e-7 * (1.0 + np.abs(r.W).max(initial=0.0) + np.abs(theta).max(initial=0.0))
        cand = np.flatnonzero((slack <= scale) | r.eq)
        eqs = [int(i) for i in np.flatnonzero(r.eq)]
        # the solver's working set, mapped to one-sided rows
        tried: set[tuple[int, ...]] = set()
        solver_rows = set(eqs)
        for k in res.active:
            rows_k = [int(i) for i in cand if r.index[i] == k]
            if rows_k:
                solver_rows.add(min(rows_k, key=lambda i: slack[i]))
        attempts: list[tuple[int, ...]] = [tuple(sorted(solver_rows))]
        # strongly active rows by a nonnegative least-squares fit of the stationarity condition
        attempts.append(tuple(sorted(set(eqs) | set(self._strong(z, theta, cand)))))
        for act in attempts:
            if act in tried:
                continue
            tried.add(act)
            found = self._accept(act, theta)
            if found is not None:
                return found
        # degenerate: linearly independent subsets of the candidates, largest first
        free = [int(i) for i in cand if not r.eq[i]]
        budget = 4096
        for size in range(len(free), -1, -1):
            for sub in itertools.combinations(free, size):
                act = tuple(sorted(set(eqs) | set(sub)))
                if act in tried:
                    continue
                tried.add(act)
                budget -= 1
                found = self._accept(act, theta)
                if found is not None:
                    return found
                if budget <= 0:
                    return None
        return None

    def _strong(self, z: FloatArray, theta: FloatArray, cand: NDArray[np.intp]) -> list[int]:
        from scipy.optimize import nnls

        r = self.rows
        if cand.size == 0:
            return []
        grad = self.H @ z + self.qp.f0 + theta @ self.qp.F
        GA = r.G[cand]
        lam, _ = nnls(GA.T, -grad)
        return [int(i) for i, lv in zip(cand, lam) if lv > 1e-9 and not r.eq[i]]

    def _accept(self, act: tuple[int, ...], theta: FloatArray) -> CriticalRegion | None:
        key = act
        if key in self.seen:
            old = self.regions[self.seen[key]]
            return old if _inside(old.polytope, theta, 1e-7) else None
        reg = self.region(act)
        if reg is None or not _inside(reg.polytope, theta, 1e-7):
            return None
        self.seen[key] = len(self.regions)
        self.keys.append(key)
        self.regions.append(reg)
        self._stack_A.append(reg.polytope.A)
        self._stack_b.append(reg.polytope.b)
        self._cached = None
        return reg

    def covering(self, theta: FloatArray, tol: float = 1e-9) -> int:
        """Index of a found region holding ``theta`` (-1 if none)."""
        if not self.regions:
            return -1
        if self._cached is None:
            starts = np.cumsum([0] + [a.shape[0] for a in self._stack_A[:-1]]).astype(np.intp)
            self._cached = (np.vstack(self._stack_A), np.concatenate(self._stack_b), starts)
        A, b, starts = self._cached
        hit = np.flatnonzero(np.maximum.reduceat(A @ theta - b, starts) <= tol)
        return int(hit[0]) if hit.size else -1


_BIG = 1e30  # DAQP's infinity


def _inside(P: Polytope, theta: FloatArray, tol: float) -> bool:
    """``P.contains(theta, tol)`` without the input checks (theta is ours)."""
    return bool(np.all(P.A @ theta <= P.b + tol))


def _unique_rows(A: FloatArray, b: FloatArray) -> NDArray[np.intp] | None:
    """Indices of the unit-norm rows to keep, one per distinct row (the tightest ``b``); None if all are distinct."""
    m = A.shape[0]
    if m <= 1:
        return None
    same = np.triu(A @ A.T >= 1.0 - 1e-12, 1)
    if not same.any():
        return None
    keep = np.ones(m, dtype=bool)
    for i, j in zip(*np.nonzero(same)):
        if keep[i] and keep[j]:
            keep[j if b[i] <= b[j] else i] = False
    return np.flatnonzero(keep)


def _ball(A: FloatArray, b: FloatArray, a_eq: FloatArray | None = None, b_eq: float = 0.0
          ) -> tuple[FloatArray, float] | None:
    """Chebyshev centre and radius of ``{A theta <= b}`` (within ``a_eq' theta = b_eq`` if given); None if empty.

    One small dense LP, solved by DAQP (proximal-point LP, tens of microseconds); a status other than
    optimal or infeasible, or an answer that fails the feasibility check, is solved again by HiGHS.
    The radius is capped at 1e6.
    """
    m, n = A.shape
    k = m if a_eq is None else m + 1
    M = np.empty((k, n + 1))
    M[:m, :n] = A
    upper = np.empty(n + 1 + k)
    lower = np.empty(n + 1 + k)
    upper[:n], lower[:n] = _BIG, -_BIG
    upper[n], lower[n] = 1e6, 0.0
    upper[n + 1:n + 1 + m], lower[n + 1:n + 1 + m] = b, -_BIG
    sense = np.zeros(n + 1 + k, dtype=np.int32)
    if a_eq is None:
        M[:m, n] = np.sqrt(np.einsum("ij,ij->i", A, A))
    else:  # the ball within the hyperplane: row norms of the projection onto it
        proj = A - np.outer(A @ a_eq, a_eq) / float(a_eq @ a_eq)
        M[:m, n] = np.sqrt(np.einsum("ij,ij->i", proj, proj))
        M[m, :n], M[m, n] = a_eq, 0.0
        upper[-1] = lower[-1] = b_eq
        sense[-1] = 5  # equality
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    x, _, flag, _ = daqp.solve(None, cost, M, upper, lower, sense, eps_prox=1e-2)
    if flag == -1:
        return None
    scale = 1e-8 * (1.0 + float(np.abs(b).max(initial=0.0)))
    if flag == 1 and np.all(M[:m] @ x <= b + scale) and (a_eq is None or abs(a_eq @ x[:n] - b_eq) <= scale):
        return x[:n], float(x[n])
    res = solve_lp(cost, M[:m], b, bounds=(np.append(np.full(n, -np.inf), 0.0), np.append(np.full(n, np.inf), 1e6)),
                   A_eq=None if a_eq is None else M[m:], b_eq=None if a_eq is None else [b_eq])
    if res.status is not Status.OPTIMAL:
        return None
    return res.x[:n], float(res.x[n])


def _facet_center(A: FloatArray, b: FloatArray, i: int, extra: list[tuple[FloatArray, float]]
                  ) -> tuple[FloatArray, float] | None:
    """Chebyshev centre (within the hyperplane ``A_i theta = b_i``) of the facet piece."""
    others = np.arange(A.shape[0]) != i
    if extra:
        R = np.vstack([A[others], np.array([e[0] for e in extra])])
        rhs = np.concatenate([b[others], [e[1] for e in extra]])
    else:
        R, rhs = A[others], b[others]
    return _ball(R, rhs, A[i], float(b[i]))


def solve_mpqp(qp: ParametricQP, bound: Polytope, *, tol: float = 1e-8, step: float = 1e-6,
               max_regions: int = 100_000,
               progress: Callable[[int, int], None] | None = None) -> MPQPSolution:
    """Solve the mpQP ``qp`` exactly over the bounded parameter polytope ``bound``.

    Parameters
    ----------
    qp : ParametricQP
        Dense data with a positive definite ``H`` (a condensed LinearMPC's ``mpc.qp``).
    bound : Polytope
        Bounded set of parameters theta (dimension ``qp.n_parameters``) to partition.
    tol : float, default 1e-8
        Regions with a Chebyshev radius at most ``tol`` count as lower-dimensional and are skipped.
    step : float, default 1e-6
        Distance stepped across a facet (relative to ``1 + |theta|``) to find the neighbour.
    max_regions : int, default 100000
        Stop (with InvalidParameterError) beyond this many regions.
    progress : callable, optional
        Called as ``progress(regions_found, facets_left)`` after each region is explored.

    Returns
    -------
    MPQPSolution
        The critical regions (in the order found), the bound explored, build time and QP count.

    Raises
    ------
    DimensionError, InvalidParameterError
        A bound of the wrong dimension or unbounded, a singular Hessian, too many regions.
    """
    start = time.perf_counter()
    if not isinstance(bound, Polytope):
        raise InvalidParameterError(f"bound of {_OWNER} must be a Polytope; got {type(bound).__name__}.")
    if bound.dim != qp.n_parameters:
        raise DimensionError(f"bound of {_OWNER} must have dimension n_parameters={qp.n_parameters}; "
                             f"got {bound.dim}.")
    if qp.is_sparse:
        raise InvalidParameterError(f"qp of {_OWNER} must be dense (a condensed LinearMPC); got sparse data.")
    if not bound.is_bounded():
        raise InvalidParameterError(f"bound of {_OWNER} must be bounded; got {bound!r}.")
    solver = _Solver(qp, bound, tol)
    empty = MPQPSolution((), solver.bound, time.perf_counter() - start, 0)
    if solver.bound.is_empty():
        return empty
    # a first region: the QP at the Chebyshev centre of the bound, else of the feasible parameters
    seed = _seed(solver)
    if seed is None:
        return MPQPSolution((), solver.bound, time.perf_counter() - start, solver.qp_solves)
    queue = [0]
    done = 0
    while queue:
        k = queue.pop()
        reg = solver.regions[k]
        A, b = reg.polytope.A, reg.polytope.b
        before = len(solver.regions)
        V = _vertices(A, b, reg.center) if A.shape[1] <= _VERTEX_DIM else None
        act = solver.keys[k]
        origin = solver.origin[act]
        for i in range(A.shape[0]):
            if origin[i] == 0 and _on_bound(A[i], b[i], solver.bound):
                continue
            if V is None or not _cross_at_centroid(solver, act, origin[i], A, b, V, i, step):
                _cover_facet(solver, A, b, i, step)
        queue.extend(range(before, len(solver.regions)))
        done += 1
        if len(solver.regions) > max_regions:
            raise InvalidParameterError(f"{_OWNER} found more than max_regions={max_regions} regions; "
                                        "shrink the parameter region or raise max_regions.")
        if progress is not None:
            progress(len(solver.regions), len(queue))
    if solver.unresolved:
        warnings.warn(f"{_OWNER}: {solver.unresolved} facet piece(s) could not be crossed into a full-dimensional "
                      "region; the partition may leave gaps there (try a smaller step).", RecedeWarning, stacklevel=2)
    return MPQPSolution(tuple(solver.regions), solver.bound, time.perf_counter() - start, solver.qp_solves)


def _seed(solver: _Solver) -> CriticalRegion | None:
    """A first region: at the Chebyshev centre of the feasible parameters, or nearby points."""
    r, bound = solver.rows, solver.bound
    n, nz = bound.dim, r.G.shape[1]
    # Chebyshev centre in theta of {(theta, z) : G z - S theta <= W, theta in bound}
    Aineq = np.vstack([np.column_stack([-r.S[~r.eq], r.G[~r.eq]]),
                       np.column_stack([bound.A, np.zeros((bound.A.shape[0], nz))])])
    bineq = np.concatenate([r.W[~r.eq], bound.b])
    norms = np.linalg.norm(Aineq[:, :n], axis=1)
    Aeq = np.column_stack([-r.S[r.eq], r.G[r.eq], np.zeros(int(r.eq.sum()))]) if r.eq.any() else None
    cost = np.zeros(n + nz + 1)
    cost[-1] = -1.0
    res = solve_lp(cost, np.column_stack([Aineq, norms]), bineq,
                   bounds=(np.r_[np.full(n + nz, -np.inf), 0.0], None),
                   A_eq=Aeq, b_eq=r.W[r.eq] if r.eq.any() else None)
    if res.status is not Status.OPTIMAL or res.x[-1] <= solver.tol:
        return None
    center = res.x[:n]
    rng = np.random.default_rng(0)
    radius = float(res.x[-1])
    for trial in range(50):
        theta = center if trial == 0 else center + 0.5 * radius * rng.uniform(-1, 1, n) / np.sqrt(n)
        found = solver.region_at(theta)
        if isinstance(found, CriticalRegion):
            return found
    return None


def _on_bound(a: FloatArray, b: float, bound: Polytope) -> bool:
    """True when the facet ``a' theta <= b`` is (a facet of) the parameter bound."""
    nb = np.linalg.norm(bound.A, axis=1)
    na = float(np.linalg.norm(a))
    same = np.abs(bound.A / nb[:, None] - a / na).max(axis=1) <= 1e-9
    return bool(np.any(same & (np.abs(bound.b / nb - b / na) <= 1e-9 * (1 + abs(b / na)))))


_VERTEX_DIM = 4  # up to this theta dimension, facets are first crossed at the centroid of their vertices


def _vertices(A: FloatArray, b: FloatArray, center: FloatArray) -> FloatArray | None:
    """Vertices of the bounded region ``{A theta <= b}`` from its Chebyshev centre (None if Qhull fails)."""
    if A.shape[1] == 1:
        a = A[:, 0]
        return np.array([[np.max(b[a < 0] / a[a < 0])], [np.min(b[a > 0] / a[a > 0])]])
    if A.shape[1] == 2:  # irredundant rows of a polygon: consecutive normals (by angle) meet at the vertices
        order = np.argsort(np.arctan2(A[:, 1], A[:, 0]))
        P, q = A[order], b[order]
        P2, q2 = np.roll(P, -1, axis=0), np.roll(q, -1)
        det = P[:, 0] * P2[:, 1] - P[:, 1] * P2[:, 0]
        if np.any(det <= 1e-12):
            return None
        return np.column_stack([(q * P2[:, 1] - q2 * P[:, 1]) / det, (P[:, 0] * q2 - P2[:, 0] * q) / det])
    try:
        return np.asarray(HalfspaceIntersection(np.column_stack([A, -b]), center).intersections)
    except QhullError:
        return None


def _cross_at_centroid(solver: _Solver, act: tuple[int, ...], origin: int, A: FloatArray, b: FloatArray,
                       V: FloatArray, i: int, step: float) -> bool:
    """Cover facet ``i`` of the region of ``act`` by one step from the centroid of the facet's vertices.

    The neighbour is first guessed from where the facet comes from (a primal row becomes active, or an
    active row with a vanishing multiplier leaves the set) and accepted only if its region holds the
    stepped point; otherwise the QP is solved there. True when the region found holds every vertex
    of the facet (so the whole facet), or when the step leaves the feasible set (then, by convexity,
    the whole facet is on its boundary). False leaves the facet to :func:`_cover_facet` (it borders
    several regions, or a degenerate case).
    """
    n = A.shape[1]
    scale = 1.0 + float(np.abs(V).max())
    on = np.abs(V @ A[i] - b[i]) <= 1e-9 * scale
    if np.count_nonzero(on) < n:
        return False
    Vi = V[on]
    theta = Vi.mean(axis=0) + step * scale * A[i]
    if not _inside(solver.bound, theta, 0.0):
        return False
    k = solver.covering(theta)
    if k >= 0:
        reg = solver.regions[k]
    else:
        guess: CriticalRegion | None = None
        if origin > 0:
            guess = solver._accept(tuple(sorted(act + (int(origin) - 1,))), theta)
        elif origin < 0:
            guess = solver._accept(tuple(j for j in act if j != -int(origin) - 1), theta)
        if guess is None:
            found = solver.region_at(theta)
            if found is False:
                return True
            if not isinstance(found, CriticalRegion):
                return False
            guess = found
        reg = guess
    P = reg.polytope
    return bool(np.all(Vi @ P.A.T <= P.b + 1e-7 * scale))


def _cover_facet(solver: _Solver, A: FloatArray, b: FloatArray, i: int, step: float) -> None:
    """Find the regions beyond facet ``i`` until the whole facet is covered (or beyond the feasible set)."""
    pieces: list[list[tuple[FloatArray, float]]] = [[]]
    a = A[i] / np.linalg.norm(A[i])
    guard = 0
    while pieces and guard < 200:
        guard += 1
        extra = pieces.pop()
        fc = _facet_center(A, b, i, extra)
        if fc is None or fc[1] <= solver.tol:
            continue
        point, rad = fc
        eps = min(step * (1.0 + float(np.abs(point).max())), 0.5 * rad)
        theta = point + eps * a
        if not _inside(solver.bound, theta, 0.0):
            continue
        k = solver.covering(theta)
        if k < 0:
            found = solver.region_at(theta)
            if found is False:
                continue  # beyond the feasible set: by convexity the whole piece is
            if not isinstance(found, CriticalRegion):
                solver.unresolved += 1
                continue
            reg = found
        else:
            reg = solver.regions[k]
        # the part of the piece outside reg still needs a neighbour: split on reg's rows
        RA, Rb = reg.polytope.A, reg.polytope.b
        kept: list[tuple[FloatArray, float]] = []
        for j in range(RA.shape[0]):
            c = RA[j] / np.linalg.norm(RA[j])
            d = Rb[j] / np.linalg.norm(RA[j])
            if abs(abs(c @ a) - 1.0) <= 1e-9:
                continue  # parallel to the facet
            piece = extra + kept + [(-c, -d)]
            fc2 = _facet_center(A, b, i, piece)
            if fc2 is not None and fc2[1] > solver.tol:
                pieces.append(piece)
            kept.append((c, d))
    if pieces:
        solver.unresolved += len(pieces)
