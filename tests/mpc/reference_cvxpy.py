"""Independent cvxpy reference for the linear MPC problem of DESIGN.md.

This module is the cross-check route for ``recede.LinearMPC``: it builds the problem of the section "The linear
MPC problem (what LinearMPC solves, exactly)" of DESIGN.md directly, with explicit state variables, and shares no
code with ``recede.mpc``.  Only NumPy and cvxpy are used (no recede import), so a mistake in recede cannot leak in.

Problem (plant ``x+ = A x + B u + Bv v``, ``y = C x + Dv v``)::

    min  sum_{k=1..N} (y_k - r_k)' Qy (y_k - r_k) + sum_{k=1..N} x_k' Qx x_k
       + sum_{k=0..N-1} (u_k - u_ref)' Ru (u_k - u_ref) + du_k' Rdu du_k
       + (x_N - x_ref)' P (x_N - x_ref) + rho * eps^2
    s.t. u_min <= u_k <= u_max, du_min <= du_k <= du_max, Gu u_k <= gu          k = 0..N-1
         y_min - eps*Vmin <= y_k <= y_max + eps*Vmax                             k = 1..N
         x_min <= x_k <= x_max, Gx x_k <= gx                                     k = 1..N
           (with ``soft_x``: x_min - eps*Wmin <= x_k <= x_max + eps*Wmax, Gx x_k <= gx + eps, the same eps)
         A_f x_N <= b_f
         u_k = u_{Nu-1} for k >= Nu,  du_k = u_k - u_{k-1},  u_{-1} = u_prev,  eps >= 0 (eps = 0 if not soft)

``r`` is ``(ny,)`` (held) or ``(Nr, ny)`` (row ``k-1`` is the reference of ``y_k``, last row held beyond ``Nr``);
``v`` is ``(nv,)`` (held) or ``(Nv, nv)`` (row ``k`` is ``v`` at ``t+k``, last row held).  The returned cost is
the objective value above (the full sum, constants included, not halved), evaluated in NumPy from the solver's
optimal point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import cvxpy as cp
import numpy as np

__all__ = ["ReferenceMPC", "ReferenceSolution", "objective", "reference_solve", "CLARABEL_TIGHT"]

#: Clarabel settings used by default: far tighter than any tolerance the cross-check asserts.
CLARABEL_TIGHT: dict[str, Any] = {
    "tol_gap_abs": 1e-10,
    "tol_gap_rel": 1e-10,
    "tol_feas": 1e-10,
    "tol_ktratio": 1e-8,
    "max_iter": 500,
}


class ReferenceSolution(NamedTuple):
    """Reference optimum: ``u0`` (nu,), ``U`` (N, nu), ``cost`` (objective value), ``status`` (cvxpy status),
    ``X`` (N+1, nx), ``Y`` (N, ny) outputs y_1..y_N, ``eps`` (slack, 0.0 if hard), ``n_active`` (number of
    inequality constraints active at the optimum, soft slack counted when eps > 0), ``prob_value`` (cvxpy's own
    objective value, for checking ``cost``)."""

    u0: np.ndarray
    U: np.ndarray
    cost: float
    status: str
    X: np.ndarray
    Y: np.ndarray
    eps: float
    n_active: int
    prob_value: float


def _mat(value: Any, rows: int, cols: int) -> np.ndarray:
    """None -> zeros; scalar -> scalar*I (square only); vector -> diagonal; matrix -> itself."""
    if value is None:
        return np.zeros((rows, cols))
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return float(arr) * np.eye(rows)
    if arr.ndim == 1:
        return np.diag(arr)
    if arr.shape != (rows, cols):
        raise ValueError(f"expected shape {(rows, cols)}, got {arr.shape}")
    return arr


def _pair(value: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """None -> (-inf, inf); (lo, hi) with scalars broadcast; scalar/vector c -> (-c, c)."""
    if value is None:
        return np.full(n, -np.inf), np.full(n, np.inf)
    if isinstance(value, tuple) and len(value) == 2:
        lo = np.broadcast_to(np.asarray(value[0], dtype=float), (n,)).copy()
        hi = np.broadcast_to(np.asarray(value[1], dtype=float), (n,)).copy()
        return lo, hi
    c = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    return -c, c


def _preview(value: Any, rows: int, cols: int) -> np.ndarray:
    """(cols,) held -> (rows, cols); (R, cols) -> first rows, last row held."""
    if cols == 0:
        return np.zeros((rows, 0))
    if value is None:
        return np.zeros((rows, cols))
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1:
        return np.tile(arr, (rows, 1))
    out = np.empty((rows, cols))
    m = min(rows, arr.shape[0])
    out[:m] = arr[:m]
    out[m:] = arr[-1]
    return out


def _factor(Q: np.ndarray) -> np.ndarray:
    """W with W W' = Q for a symmetric PSD Q (eigen factor; tiny negative eigenvalues clipped)."""
    Qs = 0.5 * (Q + Q.T)
    lam, V = np.linalg.eigh(Qs)
    if lam.size and lam.min() < -1e-9 * max(1.0, abs(lam).max()):
        raise ValueError(f"weight is not PSD (min eigenvalue {lam.min():.3g})")
    return V * np.sqrt(np.clip(lam, 0.0, None))


@dataclass(frozen=True)
class _Data:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Bv: np.ndarray
    Dv: np.ndarray
    N: int
    Nu: int
    Qy: np.ndarray
    Qx: np.ndarray
    Ru: np.ndarray
    Rdu: np.ndarray
    P: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    du_lo: np.ndarray
    du_hi: np.ndarray
    y_lo: np.ndarray
    y_hi: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray
    Gx: Any  # ndarray or None
    gx: Any  # ndarray or None
    Gu: Any  # ndarray or None
    gu: Any  # ndarray or None
    rho: float | None
    v_min: np.ndarray
    v_max: np.ndarray
    w_min: np.ndarray   # relaxation of the x bounds (zeros: hard)
    w_max: np.ndarray
    gx_soft: float      # relaxation of the Gx rows (1.0 soft, 0.0 hard)
    Af: Any  # ndarray or None
    bf: Any  # ndarray or None
    u_ref: np.ndarray
    x_ref: np.ndarray


def _poly(value: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
    if value is None:
        return None, None
    if hasattr(value, "A") and hasattr(value, "b"):
        G, g = value.A, value.b
    else:
        G, g = value
    return np.atleast_2d(np.asarray(G, dtype=float)), np.asarray(g, dtype=float).ravel()


class ReferenceMPC:
    """The DESIGN.md problem built once in cvxpy with ``x``, ``r``, ``u_prev``, ``v`` as parameters.

    Parameters
    ----------
    model : object with ``A``, ``B``, ``C`` and optionally ``Bv``, ``Dv`` (e.g. a ``recede.LinearSystem``;
        a feedthrough ``D`` of ``u`` is not part of the problem and must be zero).
    horizon, control_horizon : N and Nu (Nu defaults to N).
    Qy, Qx, Ru, Rdu, P : weights (None = 0, vector = diagonal, matrix). ``P`` is the terminal weight (already
        resolved: pass ``P_dare - Qt`` yourself for an "lqr" terminal).
    bounds : mapping with optional keys "u", "du", "y", "x" -> (lo, hi) pair or scalar/vector c for (-c, c).
    polytopes : mapping with optional keys "x", "u" -> (G, g) pair or object with ``A``, ``b``.
    soft : None (hard), rho (float) with Vmin = Vmax = 1, or {"rho": rho, "v_min": [...], "v_max": [...]}.
    soft_x : None (the state constraints hard), or like ``soft`` for the state bounds (Wmin, Wmax) and the
        polytope rows ``Gx x <= gx + eps`` (unit relaxation). One slack: with both, their rho must agree.
    terminal_set : None, (A_f, b_f) pair or object with ``A``, ``b``.
    u_ref, x_ref : references of the Ru and terminal terms (default 0).
    """

    def __init__(
        self,
        model: Any,
        horizon: int,
        control_horizon: int | None = None,
        *,
        Qy: Any = None,
        Qx: Any = None,
        Ru: Any = None,
        Rdu: Any = None,
        P: Any = None,
        bounds: dict[str, Any] | None = None,
        polytopes: dict[str, Any] | None = None,
        soft: Any = None,
        terminal_set: Any = None,
        u_ref: Any = None,
        x_ref: Any = None,
        soft_x: Any = None,
    ) -> None:
        A = np.atleast_2d(np.asarray(model.A, dtype=float))
        B = np.atleast_2d(np.asarray(model.B, dtype=float))
        nx, nu = B.shape
        C = np.eye(nx) if getattr(model, "C", None) is None else np.atleast_2d(np.asarray(model.C, dtype=float))
        ny = C.shape[0]
        D = getattr(model, "D", None)
        if D is not None and np.size(D) and np.any(np.asarray(D) != 0):
            raise ValueError("the reference problem has no input feedthrough D")
        Bv = getattr(model, "Bv", None)
        Dv = getattr(model, "Dv", None)
        nv = 0
        for M in (Bv, Dv):
            if M is not None and np.size(M):
                nv = np.asarray(M).shape[1]
        Bv = np.zeros((nx, nv)) if Bv is None or not np.size(Bv) else np.asarray(Bv, dtype=float).reshape(nx, nv)
        Dv = np.zeros((ny, nv)) if Dv is None or not np.size(Dv) else np.asarray(Dv, dtype=float).reshape(ny, nv)
        N = int(horizon)
        Nu = N if control_horizon is None else int(control_horizon)
        if not 1 <= Nu <= N:
            raise ValueError(f"need 1 <= control_horizon <= horizon, got {Nu}, {N}")
        bounds = dict(bounds or {})
        polytopes = dict(polytopes or {})
        u_lo, u_hi = _pair(bounds.get("u"), nu)
        du_lo, du_hi = _pair(bounds.get("du"), nu)
        y_lo, y_hi = _pair(bounds.get("y"), ny)
        x_lo, x_hi = _pair(bounds.get("x"), nx)
        Gx, gx = _poly(polytopes.get("x"))
        Gu, gu = _poly(polytopes.get("u"))
        Af, bf = _poly(terminal_set)
        rho: float | None
        if soft is None:
            rho, v_min, v_max = None, np.ones(ny), np.ones(ny)
        elif isinstance(soft, dict):
            rho = float(soft["rho"])
            v_min = np.broadcast_to(np.asarray(soft.get("v_min", 1.0), dtype=float), (ny,)).copy()
            v_max = np.broadcast_to(np.asarray(soft.get("v_max", 1.0), dtype=float), (ny,)).copy()
        else:
            rho, v_min, v_max = float(soft), np.ones(ny), np.ones(ny)
        w_min, w_max, gx_soft = np.zeros(nx), np.zeros(nx), 0.0
        if soft_x is not None:
            spec = soft_x if isinstance(soft_x, dict) else {"rho": soft_x}
            if rho is not None and float(spec["rho"]) != rho:
                raise ValueError("soft and soft_x share one slack: their rho must agree")
            if rho is None:  # only the state constraints are soft: the outputs stay hard
                v_min, v_max = np.zeros(ny), np.zeros(ny)
            rho = float(spec["rho"])
            w_min = np.broadcast_to(np.asarray(spec.get("v_min", 1.0), dtype=float), (nx,)).copy()
            w_max = np.broadcast_to(np.asarray(spec.get("v_max", 1.0), dtype=float), (nx,)).copy()
            gx_soft = 1.0
        self.data = _Data(
            A=A, B=B, C=C, Bv=Bv, Dv=Dv, N=N, Nu=Nu,
            Qy=_mat(Qy, ny, ny), Qx=_mat(Qx, nx, nx), Ru=_mat(Ru, nu, nu), Rdu=_mat(Rdu, nu, nu),
            P=_mat(P, nx, nx),
            u_lo=u_lo, u_hi=u_hi, du_lo=du_lo, du_hi=du_hi, y_lo=y_lo, y_hi=y_hi, x_lo=x_lo, x_hi=x_hi,
            Gx=Gx, gx=gx, Gu=Gu, gu=gu, rho=rho, v_min=v_min, v_max=v_max, w_min=w_min, w_max=w_max,
            gx_soft=gx_soft, Af=Af, bf=bf,
            u_ref=np.zeros(nu) if u_ref is None else np.broadcast_to(np.asarray(u_ref, float), (nu,)).copy(),
            x_ref=np.zeros(nx) if x_ref is None else np.broadcast_to(np.asarray(x_ref, float), (nx,)).copy(),
        )
        self.nx, self.nu, self.ny, self.nv = nx, nu, ny, nv
        self._build()

    # ------------------------------------------------------------------ problem
    def _build(self) -> None:
        d = self.data
        N, Nu, nx, nu, ny, nv = d.N, d.Nu, self.nx, self.nu, self.ny, self.nv
        self.p_x0 = cp.Parameter(nx, name="x0")
        self.p_r = cp.Parameter((N, ny), name="r")          # row k-1: reference of y_k
        self.p_uprev = cp.Parameter(nu, name="u_prev")
        self.p_v = cp.Parameter((N + 1, max(nv, 1)), name="v")  # row k: v_k (unused column if nv = 0)
        X = cp.Variable((N + 1, nx), name="X")               # x_0..x_N
        U = cp.Variable((N, nu), name="U")                   # u_0..u_{N-1}
        eps = cp.Variable(nonneg=True, name="eps") if d.rho is not None else None
        self.X, self.U, self.eps = X, U, eps

        cons: list[Any] = [X[0] == self.p_x0]
        for k in range(N):
            xk1 = d.A @ X[k] + d.B @ U[k]
            if nv:
                xk1 = xk1 + d.Bv @ self.p_v[k, :nv]
            cons.append(X[k + 1] == xk1)
        for k in range(Nu, N):
            cons.append(U[k] == U[Nu - 1])
        Y = []  # y_1..y_N
        for k in range(1, N + 1):
            yk = d.C @ X[k]
            if nv:
                yk = yk + d.Dv @ self.p_v[k, :nv]
            Y.append(yk)
        DU = [U[0] - self.p_uprev] + [U[k] - U[k - 1] for k in range(1, N)]
        self._Y, self._DU = Y, DU

        # ---- cost (weights factored as W W' so that e' Q e = ||W' e||^2; the cost reported is recomputed below)
        terms: list[Any] = []
        Wy, Wx, Wu, Wdu, Wp = (_factor(M) for M in (d.Qy, d.Qx, d.Ru, d.Rdu, d.P))
        for k in range(1, N + 1):
            if np.any(Wy):
                terms.append(cp.sum_squares(Wy.T @ (Y[k - 1] - self.p_r[k - 1])))
            if np.any(Wx):
                terms.append(cp.sum_squares(Wx.T @ X[k]))
        for k in range(N):
            if np.any(Wu):
                terms.append(cp.sum_squares(Wu.T @ (U[k] - d.u_ref)))
            if np.any(Wdu):
                terms.append(cp.sum_squares(Wdu.T @ DU[k]))
        if np.any(Wp):
            terms.append(cp.sum_squares(Wp.T @ (X[N] - d.x_ref)))
        if eps is not None:
            terms.append(d.rho * cp.square(eps))
        if not terms:
            terms.append(cp.Constant(0.0))

        # ---- inequality constraints
        def finite(v: np.ndarray) -> np.ndarray:
            return np.flatnonzero(np.isfinite(v))

        for k in range(N):
            for e, lo, hi in ((U[k], d.u_lo, d.u_hi), (DU[k], d.du_lo, d.du_hi)):
                i_lo, i_hi = finite(lo), finite(hi)
                if i_lo.size:
                    cons.append(e[i_lo] >= lo[i_lo])
                if i_hi.size:
                    cons.append(e[i_hi] <= hi[i_hi])
            if d.Gu is not None:
                cons.append(d.Gu @ U[k] <= d.gu)
        for k in range(1, N + 1):
            yk = Y[k - 1]
            i_lo, i_hi = finite(d.y_lo), finite(d.y_hi)
            if i_lo.size:
                if eps is None:
                    cons.append(yk[i_lo] >= d.y_lo[i_lo])
                else:
                    cons.append(yk[i_lo] >= d.y_lo[i_lo] - eps * d.v_min[i_lo])
            if i_hi.size:
                if eps is None:
                    cons.append(yk[i_hi] <= d.y_hi[i_hi])
                else:
                    cons.append(yk[i_hi] <= d.y_hi[i_hi] + eps * d.v_max[i_hi])
            i_lo, i_hi = finite(d.x_lo), finite(d.x_hi)
            if d.gx_soft and eps is not None:
                if i_lo.size:
                    cons.append(X[k][i_lo] >= d.x_lo[i_lo] - eps * d.w_min[i_lo])
                if i_hi.size:
                    cons.append(X[k][i_hi] <= d.x_hi[i_hi] + eps * d.w_max[i_hi])
                if d.Gx is not None:
                    cons.append(d.Gx @ X[k] <= d.gx + eps)
            else:
                if i_lo.size:
                    cons.append(X[k][i_lo] >= d.x_lo[i_lo])
                if i_hi.size:
                    cons.append(X[k][i_hi] <= d.x_hi[i_hi])
                if d.Gx is not None:
                    cons.append(d.Gx @ X[k] <= d.gx)
        if d.Af is not None:
            cons.append(d.Af @ X[N] <= d.bf)
        self.problem = cp.Problem(cp.Minimize(cp.sum(terms) if len(terms) > 1 else terms[0]), cons)

    # ------------------------------------------------------------------ solve
    def solve(
        self, x: Any, r: Any = None, u_prev: Any = None, v: Any = None, *, solver: str = "CLARABEL",
        **solver_opts: Any,
    ) -> ReferenceSolution:
        """Solve at ``x`` with ``r``, ``u_prev``, ``v`` (see the module docstring). ``solver`` is passed to cvxpy
        explicitly; Clarabel gets ``CLARABEL_TIGHT`` unless ``solver_opts`` are given."""
        d = self.data
        N, nx, nu, ny, nv = d.N, self.nx, self.nu, self.ny, self.nv
        self.p_x0.value = np.asarray(x, dtype=float).reshape(nx)
        self.p_r.value = _preview(r, N, ny)
        self.p_uprev.value = np.zeros(nu) if u_prev is None else np.asarray(u_prev, float).reshape(nu)
        self.p_v.value = _preview(v, N + 1, nv) if nv else np.zeros((N + 1, 1))
        if not solver_opts and solver.upper() == "CLARABEL":
            solver_opts = dict(CLARABEL_TIGHT)
        try:
            self.problem.solve(solver=solver, **solver_opts)
            status = self.problem.status
        except cp.error.SolverError as exc:  # pragma: no cover - reported as a status
            status = f"solver_error: {exc}"
        if status not in ("optimal", "optimal_inaccurate") or self.U.value is None:
            nan = np.full((N, nu), np.nan)
            return ReferenceSolution(nan[0].copy(), nan, np.nan, status, np.full((N + 1, nx), np.nan),
                                     np.full((N, ny), np.nan), np.nan, 0, np.nan)
        U = np.array(self.U.value, dtype=float)
        eps = float(np.asarray(self.eps.value).item()) if self.eps is not None else 0.0
        eps = max(eps, 0.0)
        X = simulate(d, self.p_x0.value, U, self.p_v.value[:, :nv] if nv else None)
        Y = X[1:] @ d.C.T + (self.p_v.value[1:, :nv] @ d.Dv.T if nv else 0.0)
        cost = objective(d, X, U, eps, self.p_r.value, self.p_uprev.value, Y)
        n_active = _count_active(d, X, U, Y, eps, self.p_uprev.value)
        return ReferenceSolution(U[0].copy(), U, cost, status, X, Y, eps, n_active, float(self.problem.value))


def simulate(d: _Data, x0: np.ndarray, U: np.ndarray, V: np.ndarray | None) -> np.ndarray:
    """States x_0..x_N from the dynamics (re-simulated so that the cost does not rely on solver equalities)."""
    X = np.empty((d.N + 1, d.A.shape[0]))
    X[0] = x0
    for k in range(d.N):
        X[k + 1] = d.A @ X[k] + d.B @ U[k] + (d.Bv @ V[k] if V is not None else 0.0)
    return X


def objective(d: _Data, X: np.ndarray, U: np.ndarray, eps: float, R: np.ndarray, u_prev: np.ndarray,
              Y: np.ndarray) -> float:
    """DESIGN.md's objective value at a trajectory (full sum, not halved)."""
    cost = 0.0
    for k in range(1, d.N + 1):
        e = Y[k - 1] - R[k - 1]
        cost += e @ d.Qy @ e + X[k] @ d.Qx @ X[k]
    prev = u_prev
    for k in range(d.N):
        eu = U[k] - d.u_ref
        du = U[k] - prev
        cost += eu @ d.Ru @ eu + du @ d.Rdu @ du
        prev = U[k]
    eN = X[d.N] - d.x_ref
    cost += eN @ d.P @ eN
    if d.rho is not None:
        cost += d.rho * eps**2
    return float(cost)


def _count_active(d: _Data, X: np.ndarray, U: np.ndarray, Y: np.ndarray, eps: float, u_prev: np.ndarray,
                  tol: float = 1e-6) -> int:
    """Number of inequality constraints within ``tol`` of their bound at the optimum."""
    n = 0

    def near(val: np.ndarray, bound: np.ndarray) -> int:
        m = np.isfinite(bound)
        return int(np.sum(np.abs(val[..., m] - bound[m]) <= tol * np.maximum(1.0, np.abs(bound[m]))))

    DU = np.diff(np.vstack([u_prev, U]), axis=0)
    n += near(U, d.u_lo) + near(U, d.u_hi) + near(DU, d.du_lo) + near(DU, d.du_hi)
    n += near(Y, d.y_lo - eps * d.v_min) + near(Y, d.y_hi + eps * d.v_max)
    n += near(X[1:], d.x_lo - eps * d.w_min) + near(X[1:], d.x_hi + eps * d.w_max)
    if d.Gu is not None:
        n += near(U @ d.Gu.T, d.gu)
    if d.Gx is not None:
        n += near(X[1:] @ d.Gx.T, d.gx + eps * d.gx_soft)
    if d.Af is not None:
        n += near(X[-1] @ d.Af.T, d.bf)
    if eps > tol:
        n += 1
    return n


def reference_solve(
    model: Any,
    horizon: int,
    control_horizon: int | None = None,
    *,
    Qy: Any = None,
    Qx: Any = None,
    Ru: Any = None,
    Rdu: Any = None,
    P: Any = None,
    bounds: dict[str, Any] | None = None,
    polytopes: dict[str, Any] | None = None,
    soft: Any = None,
    terminal_set: Any = None,
    soft_x: Any = None,
    x: Any,
    r: Any = None,
    u_prev: Any = None,
    v: Any = None,
    u_ref: Any = None,
    x_ref: Any = None,
    solver: str = "CLARABEL",
    **solver_opts: Any,
) -> ReferenceSolution:
    """One-shot reference solve: ``ReferenceMPC(...).solve(x, r, u_prev, v, solver=solver)``.

    Returns a ``ReferenceSolution``; ``(u0, U, cost, status)`` are its first four fields.
    """
    ref = ReferenceMPC(model, horizon, control_horizon, Qy=Qy, Qx=Qx, Ru=Ru, Rdu=Rdu, P=P, bounds=bounds,
                       polytopes=polytopes, soft=soft, terminal_set=terminal_set, u_ref=u_ref, x_ref=x_ref,
                       soft_x=soft_x)
    return ref.solve(x, r, u_prev, v, solver=solver, **solver_opts)
