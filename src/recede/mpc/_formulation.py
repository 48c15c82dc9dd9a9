"""Transcription of DESIGN.md's linear MPC problem into a ParametricQP.

Two transcriptions give the same optimum:

condensed  z = [u_0..u_{Nu-1}, eps]; states eliminated (the notes' H, F, G, W, S); dense data
sparse     z = [x_1..x_N, u_0..u_{Nu-1}, eps]; dynamics as equality rows; scipy.sparse data

The parameter vector is ``theta = [x, r_1..r_N, u_prev, v_0..v_{d+N}]`` where each block is present
only when the problem uses it (``ParameterLayout``); ``d`` is the input delay.
Every predicted quantity is an affine expression ``S z + T theta + c``; cost terms and constraint
rows are built from those expressions alone, so both transcriptions share all of that code.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..qp import ParametricQP
from ._constraints import ResolvedConstraints

FloatArray = NDArray[np.float64]

__all__ = ["ParameterLayout", "Problem", "Expression", "QPBuilder", "transcribe"]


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
    """Everything the transcription needs, already resolved to the model's sizes."""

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


class Expression:
    """Stacked affine expression ``S z + T theta + c`` with ``rows`` rows per stage."""

    __slots__ = ("S", "T", "c")

    def __init__(self, S: Any, T: FloatArray, c: FloatArray) -> None:
        self.S, self.T, self.c = S, T, c

    def evaluate(self, z: FloatArray, theta: FloatArray) -> FloatArray:
        """The expression's value at ``(z, theta)``."""
        return np.asarray(self.S @ z) + self.T @ theta + self.c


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
    """Accumulates cost terms and constraint rows from expressions."""

    def __init__(self, nz: int, n_theta: int, sparse: bool) -> None:
        self.nz, self.nth, self.sparse = nz, n_theta, sparse
        self.H: Any = sp.csr_matrix((nz, nz)) if sparse else np.zeros((nz, nz))
        self.F = np.zeros((n_theta, nz))
        self.f0 = np.zeros(nz)
        self.Y = np.zeros((n_theta, n_theta))
        self.y0 = np.zeros(n_theta)
        self.c0 = 0.0
        self.rows: list[tuple[Any, FloatArray, FloatArray, FloatArray, bool]] = []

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
              eps_hi: Any = None) -> None:
        """Add ``lo <= S z + T theta + c <= hi``, relaxed by ``eps*eps_lo`` / ``eps*eps_hi``."""
        keep_lo, keep_hi = np.isfinite(lo), np.isfinite(hi)
        if eps_lo is None and eps_hi is None:
            keep = keep_lo | keep_hi
            self._add(e, keep, lo, hi, None)
            return
        zero = np.zeros(lo.shape[0])
        self._add(e, keep_hi, np.full_like(hi, -np.inf), hi, zero if eps_hi is None else -np.asarray(eps_hi))
        self._add(e, keep_lo, lo, np.full_like(lo, np.inf), zero if eps_lo is None else np.asarray(eps_lo))

    def equal(self, e: Expression) -> None:
        """Add ``S z + T theta + c = 0``."""
        zero = np.zeros(e.c.shape[0])
        keep = np.ones(e.c.shape[0], dtype=bool)
        self._add(e, keep, zero, zero, None, equality=True)

    def _add(self, e: Expression, keep: NDArray[np.bool_], lo: FloatArray, hi: FloatArray,
             eps_coef: FloatArray | None, equality: bool = False) -> None:
        if not keep.any():
            return
        idx = np.flatnonzero(keep)
        S = e.S[idx]
        if eps_coef is not None:
            col = np.zeros((idx.size, self.nz))
            col[:, self.nz - 1] = np.broadcast_to(eps_coef, keep.shape)[idx]
            S = S + (sp.csr_matrix(col) if self.sparse else col)
        self.rows.append((S, lo[idx] - e.c[idx], hi[idx] - e.c[idx], -e.T[idx], equality))

    def finish(self, lb: FloatArray, ub: FloatArray) -> ParametricQP:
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
        H = sp.csc_matrix(0.5 * (self.H + self.H.T)) if self.sparse else 0.5 * (self.H + self.H.T)
        A = sp.csc_matrix(A) if self.sparse else A
        return ParametricQP(H=H, F=self.F, f0=self.f0, A=A, wl=wl, Sl=S.copy(), wu=wu, Su=S,
                            lb=lb, ub=ub, equality=eq, Y=0.5 * (self.Y + self.Y.T), y0=self.y0,
                            c0=self.c0)


def _block_diag(W: FloatArray, count: int) -> FloatArray:
    return np.asarray(np.kron(np.eye(count), W), dtype=np.float64)


def transcribe(problem: Problem, formulation: str) -> tuple[ParametricQP, ParameterLayout, dict[str, Expression]]:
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
    mat = sp.csr_matrix if sparse else np.asarray

    def select(start: int, count: int) -> Any:
        """Rows picking ``count`` entries of z from ``start``."""
        S = np.zeros((count, nz))
        S[:, start:start + count] = np.eye(count)
        return mat(S)

    def theta_rows(block: slice | None, offset: int, count: int) -> FloatArray:
        T = np.zeros((count, nth))
        if block is not None:
            T[:, block.start + offset: block.start + offset + count] = np.eye(count)
        return T

    def u_sel(k: int) -> Any:
        return select(u_start + min(k, Nu - 1) * nu, nu)

    def v_sel(k: int) -> FloatArray:  # model time k of the prediction is t + d + k
        return theta_rows(lay.v, (d + k) * nv, nv) if nv else np.zeros((0, nth))

    # x_0 of the prediction: the measured state, or x(t+d) predicted over the input delay.
    T0 = np.zeros((nx, nth))
    T0[:, :nx] = np.linalg.matrix_power(A, d)
    for j in range(d):  # queued input j (oldest first) is u(t-d+j)
        Aj = np.linalg.matrix_power(A, d - 1 - j)
        T0[:, nx + j * nu: nx + (j + 1) * nu] = Aj @ B
        if nv:
            T0 += Aj @ Bv @ theta_rows(lay.v, j * nv, nv)

    zero_S = mat(np.zeros((nx, nz)))
    X = [Expression(zero_S, T0, np.zeros(nx))]
    b = QPBuilder(nz, nth, sparse)
    K = problem.tail_gain if Nu < N else None
    tail: list[Expression] = []  # u_k = K x_k for k = Nu..N-1
    for k in range(1, N + 1):
        prev = X[-1]
        Tv = Bv @ v_sel(k - 1) if nv else 0.0
        if K is not None and k - 1 >= Nu:
            u = Expression(mat(K) @ prev.S, K @ prev.T, K @ prev.c)
            tail.append(u)
            if sparse:
                X.append(Expression(select((k - 1) * nx, nx), np.zeros((nx, nth)), np.zeros(nx)))
                b.equal(Expression(X[-1].S - mat(A) @ prev.S - mat(B) @ u.S, -(A @ prev.T) - Tv - B @ u.T,
                                   -(B @ u.c)))
            else:
                X.append(Expression(A @ prev.S + B @ u.S, A @ prev.T + Tv + B @ u.T, A @ prev.c + B @ u.c))
            continue
        if sparse:
            X.append(Expression(select((k - 1) * nx, nx), np.zeros((nx, nth)), np.zeros(nx)))
            # x_k - A x_{k-1} - B u_{k-1} - Bv v_{k-1} = 0   (x_0 is theta-affine)
            dyn = Expression(X[-1].S - mat(A) @ prev.S - mat(B) @ u_sel(k - 1),
                             -(A @ prev.T) - Tv, np.zeros(nx))
            b.equal(dyn)
        else:
            X.append(Expression(A @ prev.S + B @ u_sel(k - 1), A @ prev.T + Tv, np.zeros(nx)))
    Y = [Expression(mat(C) @ x.S, C @ x.T + (Dv @ v_sel(k) if nv else 0.0), np.zeros(ny))
         for k, x in enumerate(X)]
    U = [Expression(u_sel(k), np.zeros((nu, nth)), np.zeros(nu)) for k in range(N - len(tail))] + tail
    dU = [Expression(U[0].S, -theta_rows(lay.u_prev, 0, nu), np.zeros(nu))]
    dU += [Expression(U[k].S - U[k - 1].S, U[k].T - U[k - 1].T, U[k].c - U[k - 1].c) for k in range(1, N)]

    def stack(items: list[Expression]) -> Expression:
        vstack = sp.vstack if sparse else np.vstack
        S = vstack([e.S for e in items])
        return Expression(sp.csr_matrix(S) if sparse else S, np.vstack([e.T for e in items]),
                          np.concatenate([e.c for e in items]))

    # cost (DESIGN.md's objective, term by term)
    Ystack, Xstack = stack(Y[1:]), stack(X[1:])
    if lay.r is not None:
        track = Expression(Ystack.S, Ystack.T - theta_rows(lay.r, 0, N * ny), Ystack.c)
        b.cost(track, _block_diag(problem.Qy, N))
    b.cost(Xstack, _block_diag(problem.Qx, N))
    Ustack = stack(U)
    b.cost(Expression(Ustack.S, Ustack.T, Ustack.c - np.tile(problem.u_ref, N)), _block_diag(problem.Ru, N))
    b.cost(stack(dU), _block_diag(problem.Rdu, N))
    xN = X[N]
    b.cost(Expression(xN.S, xN.T, xN.c - problem.x_ref), problem.P)
    if soft:
        b.cost(Expression(select(nz - 1, 1), np.zeros((1, nth)), np.zeros(1)), np.array([[cons.rho]]))

    # constraint rows (a field's bounds per stage, row k of (N, n); infinite rows are not emitted)
    def per_stage(name: str) -> tuple[FloatArray, FloatArray]:
        if name in cons.stage_bounds:
            return cons.stage_bounds[name]
        lo, hi = cons.bounds[name]
        return np.tile(lo, (N, 1)), np.tile(hi, (N, 1))

    moved = N if K is not None else Nu  # held moves: du_k = 0 for k >= Nu, inside every stage's bounds
    du_lo, du_hi = per_stage("du")
    b.bound(stack(dU[:moved]), du_lo[:moved].reshape(-1), du_hi[:moved].reshape(-1))
    for name, items, stages in (("y", Y[1:], N), ("x", X[1:], N)):
        lo, hi = per_stage(name)
        relax = cons.soft.get(name)
        eps_lo = np.tile(relax[0], stages) if relax else None
        eps_hi = np.tile(relax[1], stages) if relax else None
        b.bound(stack(items), lo.reshape(-1), hi.reshape(-1), eps_lo, eps_hi)
    if cons.tracking is not None:  # lo <= y_k - r_k <= hi, k = 1..N
        e_lo, e_hi = cons.tracking
        b.bound(Expression(Ystack.S, Ystack.T - theta_rows(lay.r, 0, N * ny), Ystack.c), e_lo.reshape(-1),
                e_hi.reshape(-1))
    poly_items = {"u": U[:moved], "du": dU[:moved], "y": Y[1:], "x": X[1:]}
    for name, poly in cons.polytopes.items():
        mask = cons.polytope_stages.get(name, np.ones(N, dtype=bool))
        if name == "u" and K is None:  # u_k = u_{Nu-1} for k >= Nu: a constrained stage there constrains the held move
            mask = np.append(mask[:Nu - 1], mask[Nu - 1:].any())
        for e, on in zip(poly_items[name], mask):
            if not on:
                continue
            row = Expression(mat(poly.A) @ e.S, poly.A @ e.T, poly.A @ e.c)
            ones = np.ones(poly.b.shape[0]) if name in cons.soft else None
            b.bound(row, np.full(poly.b.shape[0], -np.inf), np.array(poly.b), None, ones)
    if cons.terminal_set is not None:
        Af, bf = cons.terminal_set.A, cons.terminal_set.b
        b.bound(Expression(mat(Af) @ xN.S, Af @ xN.T, Af @ xN.c), np.full(bf.shape[0], -np.inf), np.array(bf))

    u_lo, u_hi = per_stage("u")
    if K is not None:  # the tail's inputs K x_k are rows; the free moves are simple bounds
        b.bound(stack(U[Nu:]), u_lo[Nu:].reshape(-1), u_hi[Nu:].reshape(-1))
        u_lo, u_hi = u_lo[:Nu].reshape(-1), u_hi[:Nu].reshape(-1)
    else:  # the held move u_{Nu-1} is applied at k = Nu-1..N-1: all their bounds
        u_lo = np.vstack([u_lo[:Nu - 1], u_lo[Nu - 1:].max(axis=0)]).reshape(-1)
        u_hi = np.vstack([u_hi[:Nu - 1], u_hi[Nu - 1:].min(axis=0)]).reshape(-1)
    lb = np.concatenate([np.full(n_state_vars, -np.inf), u_lo, np.zeros(int(soft))])
    ub = np.concatenate([np.full(n_state_vars, np.inf), u_hi, np.full(int(soft), np.inf)])
    qp = b.finish(lb, ub)
    return qp, lay, {"X": stack(X), "Y": stack(Y), "U": Ustack}
