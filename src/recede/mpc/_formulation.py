"""Transcription of DESIGN.md's linear MPC problem into a ParametricQP.

Two transcriptions give the same optimum:

condensed  z = [u_0..u_{Nu-1}, eps]; states eliminated (the notes' H, F, G, W, S); dense data
sparse     z = [x_1..x_N, u_0..u_{Nu-1}, eps]; dynamics as equality rows; scipy.sparse data

The parameter vector is ``theta = [x, r_1..r_N, u_prev, v_0..v_{d+N}]`` where each block is present
only when the problem uses it (``ParameterLayout``); ``d`` is the input delay.
Every predicted quantity is an affine expression ``S z + T theta + c``, built for all stages at once (a stack
of ``stages`` blocks of ``n`` rows); cost terms and constraint rows are built from those expressions alone, so
both transcriptions share all of that code. The transcription keeps what per-call changes need: the cost terms
before weighting (``CostTerm``; ``quadratic_cost`` weighs them, at design and per call alike) and where each
per-stage bound enters the QP (``BoundSources``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..qp import ParametricQP
from ._constraints import ResolvedConstraints

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

__all__ = ["ParameterLayout", "Problem", "Expression", "QPBuilder", "CostTerm", "CostData", "BoundSources",
           "Transcription", "quadratic_cost", "layout_for", "transcribe"]

#: the fields whose per-stage bounds a transcription records (``BoundSources``), in this order
BOUND_FIELDS = ("u", "du", "y", "x", "e")


@dataclass(frozen=True, slots=True)
class ParameterLayout:
    """Where each block sits in theta (``None`` when the problem does not use it)."""

    x: slice
    r: slice | None
    u_prev: slice | None
    v: slice | None
    size: int


@dataclass(frozen=True, slots=True)
class Problem:
    """Everything the transcription needs, already resolved to the model's sizes.

    ``Qy``, ``Qx``, ``Ru``, ``Rdu`` are (n, n), or (N, n, n) for a weight given per stage (row i for stage
    k = i + 1 for ``Qy``, ``Qx``; k = i for ``Ru``, ``Rdu``). ``contraction`` is ``(alpha, M)``:
    ``||M x_1||_inf <= alpha ||M x_0||_inf``, rows whose bounds a controller sets per solve.
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    Bv: FloatArray
    Dv: FloatArray
    horizon: int
    control_horizon: int
    input_delay: int
    Qy: FloatArray
    Qx: FloatArray
    Ru: FloatArray
    Rdu: FloatArray
    P: FloatArray
    u_ref: FloatArray
    x_ref: FloatArray
    constraints: ResolvedConstraints
    tail_gain: FloatArray | None = None  # u_k = K x_k for k >= Nu (None: u_k = u_{Nu-1}, moves held)
    contraction: tuple[float, FloatArray] | None = None


class Expression:
    """Stacked affine expression ``S z + T theta + c`` with ``rows`` rows per stage."""

    __slots__ = ("S", "T", "c")

    def __init__(self, S: Any, T: FloatArray, c: FloatArray) -> None:
        self.S, self.T, self.c = S, T, c

    def evaluate(self, z: FloatArray, theta: FloatArray) -> FloatArray:
        """The expression's value at ``(z, theta)``."""
        return np.asarray(self.S @ z) + self.T @ theta + self.c

    def rows(self, start: int, stop: int) -> Expression:
        """Rows ``start:stop`` of the expression."""
        return Expression(self.S[start:stop], self.T[start:stop], self.c[start:stop])


def _uses(weight: FloatArray) -> bool:
    return bool(np.any(weight != 0.0))


def layout_for(problem: Problem) -> ParameterLayout:
    """Choose the theta blocks that ``problem`` uses."""
    nx, nu = problem.B.shape
    ny, nv = problem.C.shape[0], problem.Bv.shape[1]
    cons = problem.constraints
    n_x = nx + problem.input_delay * nu
    pos = n_x
    r = u_prev = v = None
    if _uses(problem.Qy) or cons.tracking is not None:
        r = slice(pos, pos + problem.horizon * ny)
        pos = r.stop
    du_lo, du_hi = cons.stage_bounds.get("du", cons.bounds["du"])
    if _uses(problem.Rdu) or np.isfinite(du_lo).any() or np.isfinite(du_hi).any() or "du" in cons.polytopes:
        u_prev = slice(pos, pos + nu)
        pos = u_prev.stop
    if nv:
        v = slice(pos, pos + (problem.input_delay + problem.horizon + 1) * nv)
        pos = v.stop
    return ParameterLayout(slice(0, n_x), r, u_prev, v, pos)


class QPBuilder:
    """Accumulates cost terms and constraint rows from expressions.

    ``bound(..., source=(lo_index, hi_index))`` records, for every row it emits, which entry of a vector of
    bounds each side comes from (``row_sources``: -1 for a side that is fixed), and the row's offset ``c``, so
    that a row's bounds can be recomputed from changed bounds (``lo - c``, ``hi - c``).
    """

    def __init__(self, nz: int, n_theta: int, sparse: bool) -> None:
        self.nz, self.nth, self.sparse = nz, n_theta, sparse
        self.H: Any = sp.csr_matrix((nz, nz)) if sparse else np.zeros((nz, nz))
        self.F = np.zeros((n_theta, nz))
        self.f0 = np.zeros(nz)
        self.Y = np.zeros((n_theta, n_theta))
        self.y0 = np.zeros(n_theta)
        self.c0 = 0.0
        self.rows: list[tuple[Any, FloatArray, FloatArray, FloatArray, bool]] = []
        self._sources: list[tuple[IntArray, IntArray, FloatArray]] = []
        self.n_rows = 0

    def cost(self, e: Expression, W: FloatArray) -> None:
        """Add ``(S z + T theta + c)' W (S z + T theta + c)``; W is block-diagonal-expanded."""
        if not _uses(W):
            return
        if self.sparse:
            WS = sp.csr_matrix(W) @ e.S
            self.H = self.H + 2.0 * (e.S.T @ WS)
            WS_dense = WS.toarray()
        else:
            WS_dense = W @ e.S
            self.H += 2.0 * e.S.T @ WS_dense
        WT = W @ e.T
        self.F += 2.0 * e.T.T @ WS_dense
        self.f0 += 2.0 * WS_dense.T @ e.c
        self.Y += 2.0 * e.T.T @ WT
        self.y0 += 2.0 * WT.T @ e.c
        self.c0 += float(e.c @ W @ e.c)

    def bound(self, e: Expression, lo: FloatArray, hi: FloatArray, eps_lo: Any = None,
              eps_hi: Any = None, source: tuple[IntArray, IntArray] | None = None) -> None:
        """Add ``lo <= S z + T theta + c <= hi``, relaxed by ``eps*eps_lo`` / ``eps*eps_hi``; ``source`` indexes
        each entry's lower and upper bound in a vector of bounds (see the class docstring)."""
        keep_lo, keep_hi = np.isfinite(lo), np.isfinite(hi)
        src_lo, src_hi = source if source is not None else (None, None)
        if eps_lo is None and eps_hi is None:
            keep = keep_lo | keep_hi
            self._add(e, keep, lo, hi, None, sources=(src_lo, src_hi))
            return
        zero = np.zeros(lo.shape[0])
        self._add(e, keep_hi, np.full_like(hi, -np.inf), hi, zero if eps_hi is None else -np.asarray(eps_hi),
                  sources=(None, src_hi))
        self._add(e, keep_lo, lo, np.full_like(lo, np.inf), zero if eps_lo is None else np.asarray(eps_lo),
                  sources=(src_lo, None))

    def equal(self, e: Expression) -> None:
        """Add ``S z + T theta + c = 0``."""
        zero = np.zeros(e.c.shape[0])
        keep = np.ones(e.c.shape[0], dtype=bool)
        self._add(e, keep, zero, zero, None, equality=True)

    def _add(self, e: Expression, keep: NDArray[np.bool_], lo: FloatArray, hi: FloatArray,
             eps_coef: FloatArray | None, equality: bool = False,
             sources: tuple[IntArray | None, IntArray | None] = (None, None)) -> None:
        if not keep.any():
            return
        idx = np.flatnonzero(keep)
        S = e.S[idx]
        if eps_coef is not None:
            col = np.zeros((idx.size, self.nz))
            col[:, self.nz - 1] = np.broadcast_to(eps_coef, keep.shape)[idx]
            S = S + (sp.csr_matrix(col) if self.sparse else col)
        self.rows.append((S, lo[idx] - e.c[idx], hi[idx] - e.c[idx], -e.T[idx], equality))
        none = np.full(idx.size, -1, dtype=np.intp)
        self._sources.append((none if sources[0] is None else np.asarray(sources[0], dtype=np.intp)[idx],
                              none if sources[1] is None else np.asarray(sources[1], dtype=np.intp)[idx],
                              np.array(e.c[idx], dtype=np.float64)))
        self.n_rows += idx.size

    def row_sources(self) -> tuple[IntArray, IntArray, FloatArray]:
        """Per row: the index of its lower and upper bound in the vector of bounds (-1: fixed), its offset c."""
        if not self._sources:
            return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp), np.zeros(0)
        lo, hi, offset = (np.concatenate([part[i] for part in self._sources]) for i in range(3))
        return lo, hi, offset

    def finish(self, lb: FloatArray, ub: FloatArray, cost: CostData | None = None) -> ParametricQP:
        """The ParametricQP of the rows and the cost accumulated (or ``cost``, from ``quadratic_cost``)."""
        if self.rows:
            stack = sp.vstack if self.sparse else np.vstack
            A = stack([row[0] for row in self.rows])
            wl = np.concatenate([row[1] for row in self.rows])
            wu = np.concatenate([row[2] for row in self.rows])
            S = np.vstack([row[3] for row in self.rows])
            eq = np.concatenate([np.full(row[1].shape[0], row[4]) for row in self.rows])
        else:
            A = sp.csr_matrix((0, self.nz)) if self.sparse else np.zeros((0, self.nz))
            wl = wu = np.zeros(0)
            S = np.zeros((0, self.nth))
            eq = np.zeros(0, dtype=bool)
        if cost is None:
            H = sp.csc_matrix(0.5 * (self.H + self.H.T)) if self.sparse else 0.5 * (self.H + self.H.T)
            cost = CostData(H, self.F, self.f0, 0.5 * (self.Y + self.Y.T), self.y0, self.c0)
        A = sp.csc_matrix(A) if self.sparse else A
        return ParametricQP(H=cost.H, F=cost.F, f0=cost.f0, A=A, wl=wl, Sl=S.copy(), wu=wu, Su=S,
                            lb=lb, ub=ub, equality=eq, Y=cost.Y, y0=cost.y0, c0=cost.c0)


# -- the cost, from its terms and weights -------------------------------------------------------------------
class CostTerm(NamedTuple):
    """One quadratic cost term before weighting: ``expression`` stacks ``stages`` blocks of ``size`` rows."""

    expression: Expression
    stages: int
    size: int


class CostData(NamedTuple):
    """The cost part of a ParametricQP: ``1/2 z'Hz + (f0 + F'theta)'z + 1/2 theta'Y theta + y0'theta + c0``."""

    H: Any
    F: FloatArray
    f0: FloatArray
    Y: FloatArray
    y0: FloatArray
    c0: float


def _stagewise(W: FloatArray, M: Any, stages: int, size: int) -> Any:
    """``blockdiag(W_1..W_stages) @ M`` for M with ``stages * size`` rows; W is (m, size), the same at every
    stage, or (stages, m, size), one per stage."""
    if sp.issparse(M):
        if W.ndim == 2:
            big = sp.kron(sp.identity(stages, format="csr"), sp.csr_matrix(W), format="csr")
        else:
            big = sp.block_diag([sp.csr_matrix(w) for w in W], format="csr")
        return big @ M
    cols = M.shape[1]
    return np.matmul(W, M.reshape(stages, size, cols)).reshape(stages * W.shape[-2], cols)


def quadratic_cost(terms: Mapping[str, CostTerm], weights: Mapping[str, FloatArray], nz: int, nth: int,
                   sparse: bool) -> CostData:
    """The QP's cost data for the weights ``weights[name]`` ((n, n), or (stages, n, n) per stage) of ``terms``.

    The sum of ``e_k' W_k e_k`` over each term's stages; a term whose weight is zero (or that is not in
    ``weights``) is absent. The weighted terms are stacked, so that H, F and Y are one product each (a few large
    BLAS calls rather than many small ones). The design and per-call weights go through this one function.
    """
    used = [(e, _stagewise(W, e.S, stages, size), _stagewise(W, e.T, stages, size),
             _stagewise(W, e.c[:, None], stages, size)[:, 0])
            for name, (e, stages, size) in terms.items()
            if (W := weights.get(name)) is not None and _uses(W)]
    if not used:
        H: Any = sp.csc_matrix((nz, nz)) if sparse else np.zeros((nz, nz))
        return CostData(H, np.zeros((nth, nz)), np.zeros(nz), np.zeros((nth, nth)), np.zeros(nth), 0.0)
    stack = sp.vstack if sparse else np.vstack
    S, WS = stack([u[0].S for u in used]), stack([u[1] for u in used])
    T, WT = np.vstack([u[0].T for u in used]), np.vstack([u[2] for u in used])
    c, Wc = np.concatenate([u[0].c for u in used]), np.concatenate([u[3] for u in used])
    cols = np.flatnonzero(np.any(T != 0.0, axis=0))  # the parameters the cost depends on
    T, WT = T[:, cols], WT[:, cols]
    F, Y, y0 = np.zeros((nth, nz)), np.zeros((nth, nth)), np.zeros(nth)
    if sparse:
        H = 2.0 * (S.T @ WS)
        F[cols] = 2.0 * np.asarray((WS.T @ T).T)
        f0 = 2.0 * np.asarray(WS.T @ c).reshape(-1)
        Y[np.ix_(cols, cols)] = 2.0 * (T.T @ WT)
    else:  # [S T c]' W [S T c] in one product: H, F, Y, f0, y0 (one BLAS call, however many terms)
        K = np.hstack([S, T, c[:, None]])
        G = 2.0 * (K.T @ np.hstack([WS, WT, Wc[:, None]]))
        m = cols.size
        H, F[cols], f0 = G[:nz, :nz], G[nz: nz + m, :nz], G[nz + m, :nz]
        Y[np.ix_(cols, cols)] = G[nz: nz + m, nz: nz + m]
        y0[cols] = G[nz + m, nz: nz + m]
        return CostData(0.5 * (H + H.T), F, f0, 0.5 * (Y + Y.T), y0, 0.5 * float(G[nz + m, nz + m]))
    y0[cols] = 2.0 * (WT.T @ c)
    H = sp.csc_matrix(0.5 * (H + H.T)) if sparse else 0.5 * (H + H.T)
    return CostData(H, F, f0, 0.5 * (Y + Y.T), y0, float(c @ Wc))


# -- where the bounds go -----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class BoundSources:
    """Where each per-stage bound of a design enters its QP: what per-call bounds are applied through.

    ``beta`` holds the design's per-stage bounds: for each field of ``fields`` (name -> ``(start, n)``), its
    lower bounds (N, n) flattened from ``start``, then its upper bounds. Rows: ``wl[rows_lo] = beta[src_lo] -
    off_lo`` and ``wu[rows_hi] = beta[src_hi] - off_hi``. Simple bounds: ``lb[lb_at] = beta[lb_from].max(1)``
    and ``ub[ub_at] = beta[ub_from].min(1)`` (a held move takes the tightest bounds over its stages).
    ``implied`` marks the entries of beta met without a row (the zero increments of held moves); ``terminal``
    and ``contraction`` are the row ranges of the terminal set and of the contraction constraint.
    """

    __slots__ = ("beta", "fields", "horizon", "rows_lo", "src_lo", "off_lo", "rows_hi", "src_hi", "off_hi",
                 "lb_at", "lb_from", "ub_at", "ub_from", "implied", "terminal", "contraction")
    beta: FloatArray
    fields: dict[str, tuple[int, int]]
    horizon: int
    rows_lo: IntArray
    src_lo: IntArray
    off_lo: FloatArray
    rows_hi: IntArray
    src_hi: IntArray
    off_hi: FloatArray
    lb_at: IntArray
    lb_from: IntArray
    ub_at: IntArray
    ub_from: IntArray
    implied: NDArray[np.bool_]
    terminal: slice | None
    contraction: slice | None


class Transcription(NamedTuple):
    """What ``transcribe`` returns: the QP, theta's layout, the predictions X, Y, U, the cost terms before
    weighting and where the bounds enter the QP."""

    qp: ParametricQP
    layout: ParameterLayout
    expressions: dict[str, Expression]
    terms: dict[str, CostTerm]
    sources: BoundSources


def transcribe(problem: Problem, formulation: str) -> Transcription:
    """Build the ParametricQP, its parameter layout and the predicted X, Y, U expressions.

    The returned expressions give ``X`` (x_0..x_N stacked), ``Y`` (y_0..y_N) and ``U``
    (u_0..u_{N-1}) as affine functions of ``(z, theta)``.
    """
    sparse = formulation == "sparse"
    A, B, C, Bv, Dv = problem.A, problem.B, problem.C, problem.Bv, problem.Dv
    nx, nu = B.shape
    ny, nv = C.shape[0], Bv.shape[1]
    N, Nu, d = problem.horizon, problem.control_horizon, problem.input_delay
    cons = problem.constraints
    soft = bool(cons.soft)
    lay = layout_for(problem)
    nth = lay.size
    n_state_vars = N * nx if sparse else 0
    u_start = n_state_vars
    nz = n_state_vars + Nu * nu + int(soft)
    K = problem.tail_gain if Nu < N else None
    free = Nu if K is not None else N  # u_k is a (possibly held) free move for k < free, K x_k beyond

    def theta_rows(block: slice | None, offset: int, count: int) -> FloatArray:
        T = np.zeros((count, nth))
        if block is not None:
            T[:, block.start + offset: block.start + offset + count] = np.eye(count)
        return T

    def selection(rows: int, cols: IntArray) -> Any:
        """``rows`` rows picking the entries ``cols`` of z (dense, or CSR in the sparse form)."""
        if sparse:
            return sp.csr_matrix((np.ones(rows), cols, np.arange(rows + 1)), shape=(rows, nz))
        S = np.zeros((rows, nz))
        S[np.arange(rows), cols] = 1.0
        return S

    # the free moves: u_k = z[u_start + min(k, Nu-1) nu + i] for k < free
    move_cols = (u_start + np.minimum(np.arange(free), Nu - 1)[:, None] * nu + np.arange(nu)).reshape(-1)
    # v of model time k (t + d + k) in theta, k = 0..N
    Tv = np.zeros(((N + 1) * nv, nth))
    if nv:
        Tv[:, lay.v.start + d * nv: lay.v.start + (d + N + 1) * nv] = np.eye((N + 1) * nv)  # type: ignore[union-attr]

    # x_0 of the prediction: the measured state, or x(t+d) predicted over the input delay.
    T0 = np.zeros((nx, nth))
    T0[:, :nx] = np.linalg.matrix_power(A, d)
    for j in range(d):  # queued input j (oldest first) is u(t-d+j)
        Aj = np.linalg.matrix_power(A, d - 1 - j)
        T0[:, nx + j * nu: nx + (j + 1) * nu] = Aj @ B
        if nv:
            T0 += Aj @ Bv @ theta_rows(lay.v, j * nv, nv)

    b = QPBuilder(nz, nth, sparse)
    TX = np.zeros(((N + 1) * nx, nth))
    TX[:nx] = T0
    cX = np.zeros((N + 1) * nx)
    if sparse:  # x_1..x_N are variables; the dynamics are equality rows
        SX = sp.vstack([sp.csr_matrix((nx, nz)), sp.eye(N * nx, nz, format="csr")], format="csr")
        step = sp.kron(sp.eye(N, k=-1, format="csr"), sp.csr_matrix(A), format="csr")  # A x_{k-1}, k >= 2
        if K is not None:  # u_{k-1} = K x_{k-1} for k-1 >= Nu
            late = sp.diags((np.arange(N) >= free).astype(float), format="csr")
            step = step + sp.kron(late @ sp.eye(N, k=-1, format="csr"), sp.csr_matrix(B @ K), format="csr")
        held = sp.csr_matrix((np.ones(free), np.minimum(np.arange(free), Nu - 1), np.r_[np.arange(free + 1),
                              np.full(N - free, free)]), shape=(N, Nu))
        S_dyn = sp.hstack([sp.eye(N * nx, format="csr") - step,
                           -sp.kron(held, sp.csr_matrix(B), format="csr"), sp.csr_matrix((N * nx, int(soft)))],
                          format="csr")
        T_dyn = -(Bv @ Tv[:N * nv].reshape(N, nv, nth)).reshape(N * nx, nth) if nv else np.zeros((N * nx, nth))
        T_dyn[:nx] -= A @ T0
        # x_k - A x_{k-1} - B u_{k-1} - Bv v_{k-1} = 0   (x_0 is theta-affine)
        b.equal(Expression(S_dyn, T_dyn, np.zeros(N * nx)))
    else:  # x_k = A x_{k-1} + B u_{k-1} + Bv v_{k-1}, the states eliminated
        SX = np.zeros(((N + 1) * nx, nz))
        for k in range(1, N + 1):
            now, prev = slice(k * nx, (k + 1) * nx), slice((k - 1) * nx, k * nx)
            SX[now] = A @ SX[prev]
            TX[now] = A @ TX[prev]
            if k - 1 < free:
                SX[now, move_cols[(k - 1) * nu: k * nu]] += B
            else:
                SX[now] += B @ K @ SX[prev]  # type: ignore[operator]
                TX[now] += B @ K @ TX[prev]  # type: ignore[operator]
            if nv:
                TX[now] += Bv @ Tv[(k - 1) * nv: k * nv]
    X = Expression(SX, TX, cX)
    SY = _stagewise(C, SX, N + 1, nx)
    TY = _stagewise(C, TX, N + 1, nx)
    if nv:
        TY += (Dv @ Tv.reshape(N + 1, nv, nth)).reshape((N + 1) * ny, nth)
    Y = Expression(SY, TY, np.zeros((N + 1) * ny))
    SU = selection(free * nu, move_cols)
    TU, cU = np.zeros((N * nu, nth)), np.zeros(N * nu)
    if K is not None:  # u_k = K x_k, k = Nu..N-1
        tail = X.rows(free * nx, N * nx)
        SU = (sp.vstack if sparse else np.vstack)([SU, _stagewise(K, tail.S, N - free, nx)])
        TU[free * nu:] = _stagewise(K, tail.T, N - free, nx)
        if sparse:
            SU = sp.csr_matrix(SU)
    U = Expression(SU, TU, cU)
    # du_k = u_k - u_{k-1}, u_{-1} = u_prev
    before = (sp.vstack([sp.csr_matrix((nu, nz)), SU[:-nu]], format="csr") if sparse
              else np.vstack([np.zeros((nu, nz)), SU[:-nu]]))
    TdU = TU - np.vstack([np.zeros((nu, nth)), TU[:-nu]])
    TdU[:nu] -= theta_rows(lay.u_prev, 0, nu)
    dU = Expression(SU - before, TdU, cU - np.r_[np.zeros(nu), cU[:-nu]])

    # cost (DESIGN.md's objective, term by term)
    Xs, Ys = X.rows(nx, (N + 1) * nx), Y.rows(ny, (N + 1) * ny)
    track = Expression(Ys.S, Ys.T - theta_rows(lay.r, 0, N * ny), Ys.c) if lay.r is not None else None
    xN = X.rows(N * nx, (N + 1) * nx)
    terms = {"x": CostTerm(Xs, N, nx), "u": CostTerm(Expression(SU, TU, cU - np.tile(problem.u_ref, N)), N, nu),
             "du": CostTerm(dU, N, nu), "terminal": CostTerm(Expression(xN.S, xN.T, xN.c - problem.x_ref), 1, nx)}
    if track is not None:
        terms = {"y": CostTerm(track, N, ny), **terms}
    if soft:
        terms["slack"] = CostTerm(Expression(selection(1, np.array([nz - 1])), np.zeros((1, nth)), np.zeros(1)),
                                  1, 1)
    weights = {"y": problem.Qy, "x": problem.Qx, "u": problem.Ru, "du": problem.Rdu, "terminal": problem.P,
               "slack": np.array([[cons.rho]])}
    cost = quadratic_cost(terms, weights, nz, nth, sparse)

    # the per-stage bounds (row k of (N, n); infinite where free), flattened into beta: lo then hi per field
    def per_stage(name: str) -> tuple[FloatArray, FloatArray]:
        if name in cons.stage_bounds:
            return cons.stage_bounds[name]
        lo, hi = cons.bounds[name]
        return np.tile(lo, (N, 1)), np.tile(hi, (N, 1))

    staged = {name: per_stage(name) for name in ("u", "du", "y", "x")}
    if cons.tracking is not None:
        staged["e"] = cons.tracking
    fields: dict[str, tuple[int, int]] = {}
    parts, pos = [], 0
    for name, (lo, hi) in staged.items():
        fields[name] = (pos, lo.shape[1])
        parts += [lo.reshape(-1), hi.reshape(-1)]
        pos += 2 * lo.size
    beta = np.concatenate(parts)

    def source(name: str, first: int, last: int) -> tuple[IntArray, IntArray]:
        """Where the bounds of stages first..last-1 of ``name`` sit in beta."""
        start, n = fields[name]
        lo_at = start + np.arange(first * n, last * n)
        return lo_at, lo_at + N * n

    # constraint rows (a field's bounds per stage, row k of (N, n); infinite rows are not emitted)
    moved = N if K is not None else Nu  # held moves: du_k = 0 for k >= Nu, inside every stage's bounds
    du_lo, du_hi = staged["du"]
    b.bound(dU.rows(0, moved * nu), du_lo[:moved].reshape(-1), du_hi[:moved].reshape(-1),
            source=source("du", 0, moved))
    for name, items, size in (("y", Ys, ny), ("x", Xs, nx)):
        lo, hi = staged[name]
        relax = cons.soft.get(name)
        eps_lo = np.tile(relax[0], N) if relax else None
        eps_hi = np.tile(relax[1], N) if relax else None
        b.bound(items, lo.reshape(-1), hi.reshape(-1), eps_lo, eps_hi, source=source(name, 0, N))
    if cons.tracking is not None and track is not None:  # lo <= y_k - r_k <= hi, k = 1..N
        e_lo, e_hi = cons.tracking
        b.bound(track, e_lo.reshape(-1), e_hi.reshape(-1), source=source("e", 0, N))
    poly_items = {"u": (U, nu), "du": (dU, nu), "y": (Ys, ny), "x": (Xs, nx)}
    for name, poly in cons.polytopes.items():
        mask = cons.polytope_stages.get(name, np.ones(N, dtype=bool))
        if name == "u" and K is None:  # u_k = u_{Nu-1} for k >= Nu: a constrained stage there constrains the held move
            mask = np.append(mask[:Nu - 1], mask[Nu - 1:].any())
        elif name in ("u", "du"):
            mask = mask[:moved]
        e, size = poly_items[name]
        stages = np.flatnonzero(mask)
        if stages.size == 0:
            continue
        picked = Expression(*_stage_rows(e, stages, size))
        G = np.asarray(poly.A)
        row = Expression(_stagewise(G, picked.S, stages.size, size), _stagewise(G, picked.T, stages.size, size),
                         _stagewise(G, picked.c[:, None], stages.size, size)[:, 0])
        m = stages.size * G.shape[0]
        ones = np.ones(m) if name in cons.soft else None
        b.bound(row, np.full(m, -np.inf), np.tile(np.asarray(poly.b), stages.size), None, ones)
    terminal = None
    if cons.terminal_set is not None:
        Af, bf = cons.terminal_set.A, cons.terminal_set.b
        first = b.n_rows
        b.bound(Expression(_stagewise(Af, xN.S, 1, nx), Af @ xN.T, Af @ xN.c), np.full(bf.shape[0], -np.inf),
                np.array(bf))
        terminal = slice(first, b.n_rows)

    u_lo, u_hi = staged["u"]
    u_start_beta = fields["u"][0]
    if K is not None:  # the tail's inputs K x_k are rows; the free moves are simple bounds
        b.bound(U.rows(Nu * nu, N * nu), u_lo[Nu:].reshape(-1), u_hi[Nu:].reshape(-1), source=source("u", Nu, N))
        lb_from = u_start_beta + np.arange(Nu * nu)[:, None]
    else:  # the held move u_{Nu-1} is applied at k = Nu-1..N-1: all their bounds (the tightest of them)
        stage = np.minimum(np.arange(Nu)[:, None] + np.arange(N - Nu + 1)[None, :], N - 1)
        stage[: Nu - 1] = np.arange(Nu - 1)[:, None]
        lb_from = (u_start_beta + stage[:, None, :] * nu + np.arange(nu)[None, :, None]).reshape(Nu * nu, -1)
    ub_from = lb_from + N * nu
    lb_at = ub_at = u_start + np.arange(Nu * nu)
    lb = np.concatenate([np.full(n_state_vars, -np.inf), beta[lb_from].max(axis=1), np.zeros(int(soft))])
    ub = np.concatenate([np.full(n_state_vars, np.inf), beta[ub_from].min(axis=1), np.full(int(soft), np.inf)])

    contraction = None
    if problem.contraction is not None:  # |M x_1|_inf <= alpha |M x_0|_inf: bounds set per solve (here +-1)
        M = problem.contraction[1]
        x1 = X.rows(nx, 2 * nx)
        first = b.n_rows
        b.bound(Expression(_stagewise(M, x1.S, 1, nx), M @ x1.T, M @ x1.c), -np.ones(M.shape[0]),
                np.ones(M.shape[0]))
        contraction = slice(first, b.n_rows)

    qp = b.finish(lb, ub, cost)
    implied = np.zeros(beta.size, dtype=bool)
    du_at = source("du", moved, N)
    implied[du_at[0]] = implied[du_at[1]] = True
    src_lo, src_hi, offset = b.row_sources()
    has_lo, has_hi = np.flatnonzero(src_lo >= 0), np.flatnonzero(src_hi >= 0)
    sources = BoundSources(beta, fields, N, has_lo, src_lo[has_lo], offset[has_lo], has_hi, src_hi[has_hi],
                           offset[has_hi], lb_at, lb_from, ub_at, ub_from, implied, terminal, contraction)
    for arr in (beta, implied):
        arr.flags.writeable = False
    return Transcription(qp, lay, {"X": X, "Y": Y, "U": U}, terms, sources)



def _stage_rows(e: Expression, stages: IntArray, size: int) -> tuple[Any, FloatArray, FloatArray]:
    """The rows of the listed stages of a stacked expression (blocks of ``size`` rows)."""
    rows = (stages[:, None] * size + np.arange(size)).reshape(-1)
    return e.S[rows], e.T[rows], e.c[rows]
