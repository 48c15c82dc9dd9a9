"""The multiple-shooting NLP of NonlinearMPC and the SQP iterations that solve it.

Variables ``z = [u_0 .. u_{N-1}, x_1 .. x_N, eps]`` (``eps`` only with soft constraints), parameters
``p = [x_0, r_1 .. r_N, u_prev]``. The NLP is::

    min_z  J(z, p) = ||R(z, p)||^2             (the quadratic tracking cost as a residual vector R)
    s.t.   c(z, p) = 0                         (x_{k+1} - F(x_k, u_k), k = 0..N-1)
           lg <= G(z, p) <= ug                 (du, output, soft-state, polytope and nonlinear rows)
           lz <= z <= uz                       (input and hard state bounds, eps >= 0)

Each SQP iteration solves the QP in the step ``dz`` with the linearised constraints and the
Gauss-Newton Hessian ``2 J_R' J_R`` or the exact Hessian of the Lagrangian (eigenvalues clipped to
make it convex), on OSQP (sparse, all of z) or DAQP (condensed: the state steps eliminated through
the linearised dynamics). Multipliers follow one sign convention: ``grad J + Jc' yc + JG' yG + yz = 0``.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import daqp
import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ...errors import InvalidParameterError
from ...qp import Status, daqp_outcome, osqp_outcome, quiet_stdout

FloatArray = NDArray[np.float64]

__all__ = ["Transcription", "transcribe_nlp", "sqp", "Iterate", "SQPResult"]

_BIG = 1e30
_EPS = float(np.finfo(np.float64).eps)
_PATIENCE = 8  # iterations of tiny steps without the best KKT residual halving, before "stalled"
OSQP_SETTINGS: dict[str, Any] = {"eps_abs": 1e-6, "eps_rel": 1e-6, "eps_prim_inf": 1e-9, "eps_dual_inf": 1e-9,
                                 "polishing": True, "polish_refine_iter": 10, "max_iter": 100_000,
                                 "verbose": False}


def _sqrt_weight(W: FloatArray) -> FloatArray | None:
    """S with S' S = W (None when W = 0)."""
    if not np.any(W):
        return None
    eig, V = np.linalg.eigh(W)
    S: FloatArray = (V * np.sqrt(np.clip(eig, 0.0, None))).T
    return S


@dataclass(frozen=True, eq=False)
class Transcription:
    """The NLP's sizes, bounds and CasADi functions (see the module docstring)."""

    __slots__ = ("N", "nx", "nu", "ny", "nz", "nc", "ng", "soft", "lz", "uz", "lg", "ug", "evaluate", "qp_data",
                 "dynamics", "output", "x_index", "free_index", "row_names")
    N: int
    nx: int
    nu: int
    ny: int
    nz: int
    nc: int
    ng: int
    soft: bool
    lz: FloatArray
    uz: FloatArray
    lg: FloatArray
    ug: FloatArray
    evaluate: Any      # (z, p) -> (J, c, G)
    qp_data: Any       # (z, p, yc, yG) -> (J, grad J, H, c, Jc, G, JG)
    dynamics: Any      # F(x, u)
    output: Any        # h(x, u)
    x_index: NDArray[np.intp]
    free_index: NDArray[np.intp]
    row_names: tuple[str, ...]

    def split(self, z: FloatArray) -> tuple[FloatArray, FloatArray, float]:
        """``z`` as (U (N, nu), X (N, nx) = x_1..x_N, eps)."""
        N, nx, nu = self.N, self.nx, self.nu
        eps = float(z[-1]) if self.soft else 0.0
        return z[: N * nu].reshape(N, nu), z[N * nu: N * nu + N * nx].reshape(N, nx), eps

    def rollout(self, x0: FloatArray, U: FloatArray) -> FloatArray:
        """x_1..x_N of the model from x0 under U."""
        X = np.empty((self.N, self.nx))
        x = x0
        for k in range(self.N):
            x = np.asarray(self.dynamics(x, U[k]), dtype=np.float64).reshape(self.nx)
            X[k] = x
        return X

    def pack(self, U: FloatArray, X: FloatArray, eps: float) -> FloatArray:
        parts = [U.reshape(-1), X.reshape(-1)] + ([np.array([eps])] if self.soft else [])
        return np.concatenate(parts)


def transcribe_nlp(system: Any, N: int, weights: Mapping[str, FloatArray], u_ref: FloatArray, x_ref: FloatArray,
                   resolved: Any, nonlinear: Any, n_nonlinear: int, soft_nonlinear: bool,
                   hessian: str) -> Transcription:
    """Build the NLP's CasADi functions for ``system`` (a NonlinearSystem) and the resolved design."""
    traced = system._sym is ca.SX and (nonlinear is None or nonlinear.is_a("SXFunction"))
    sym: Any = ca.SX if traced else ca.MX
    nx, nu, ny = system.nx, system.nu, system.ny
    bounds, polytopes, soft_vectors = resolved.bounds, resolved.polytopes, resolved.soft
    soft = resolved.rho > 0.0 or soft_nonlinear
    nz = N * nu + N * nx + int(soft)
    z: Any = sym.sym("z", nz)
    p: Any = sym.sym("p", nx + N * ny + nu)
    U = [z[k * nu:(k + 1) * nu] for k in range(N)]
    X = [p[:nx]] + [z[N * nu + k * nx: N * nu + (k + 1) * nx] for k in range(N)]
    eps = z[nz - 1] if soft else 0.0
    r = [None] + [p[nx + (k - 1) * ny: nx + k * ny] for k in range(1, N + 1)]
    u_prev = p[nx + N * ny:]
    F, h = system._F, system._h
    zero_u = ca.DM.zeros(nu, 1)
    Y = [None] + [h(X[k], zero_u) for k in range(1, N + 1)]
    dU = [U[k] - (u_prev if k == 0 else U[k - 1]) for k in range(N)]

    # cost residuals R with J = ||R||^2
    S = {name: _sqrt_weight(W) for name, W in weights.items()}
    residuals: list[Any] = []
    for k in range(1, N + 1):
        if S["Qy"] is not None:
            residuals.append(ca.mtimes(ca.DM(S["Qy"]), Y[k] - r[k]))
        if S["Qx"] is not None:
            residuals.append(ca.mtimes(ca.DM(S["Qx"]), X[k] - ca.DM(x_ref)))
    for k in range(N):
        if S["Ru"] is not None:
            residuals.append(ca.mtimes(ca.DM(S["Ru"]), U[k] - ca.DM(u_ref)))
        if S["Rdu"] is not None:
            residuals.append(ca.mtimes(ca.DM(S["Rdu"]), dU[k]))
    if S["P"] is not None:
        residuals.append(ca.mtimes(ca.DM(S["P"]), X[N] - ca.DM(x_ref)))
    if soft:
        residuals.append(np.sqrt(resolved.rho) * eps)
    R = ca.vertcat(*residuals) if residuals else sym(0, 1)
    J = ca.sumsqr(R) if residuals else sym(0.0)

    c = ca.vertcat(*[X[k + 1] - F(X[k], U[k]) for k in range(N)])

    rows: list[Any] = []
    lg: list[FloatArray] = []
    ug: list[FloatArray] = []
    names: list[str] = []

    def add(expr: Any, lo: FloatArray, hi: FloatArray, name: str) -> None:
        keep = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))
        if keep.size:
            rows.append(expr[keep.tolist()])
            lg.append(lo[keep])
            ug.append(hi[keep])
            names.extend([name] * keep.size)

    def add_soft(expr: Any, lo: FloatArray, hi: FloatArray, v_lo: FloatArray, v_hi: FloatArray, name: str) -> None:
        inf = np.full(lo.size, np.inf)
        add(expr - eps * ca.DM(v_hi), -inf, hi, name)
        add(expr + eps * ca.DM(v_lo), lo, inf, name)

    lo_du, hi_du = bounds["du"]
    for k in range(N):
        add(dU[k], lo_du, hi_du, f"du[{k}]")
    lo_y, hi_y = bounds["y"]
    for k in range(1, N + 1):
        if "y" in soft_vectors:
            add_soft(Y[k], lo_y, hi_y, soft_vectors["y"][0], soft_vectors["y"][1], f"y[{k}]")
        else:
            add(Y[k], lo_y, hi_y, f"y[{k}]")
    lo_x, hi_x = bounds["x"]
    if "x" in soft_vectors:
        for k in range(1, N + 1):
            add_soft(X[k], lo_x, hi_x, soft_vectors["x"][0], soft_vectors["x"][1], f"x[{k}]")
    for field, poly in polytopes.items():
        G, g = ca.DM(poly.A), np.asarray(poly.b, dtype=np.float64)
        relax = eps if field in soft_vectors else 0.0
        span = range(N) if field in ("u", "du") else range(1, N + 1)
        for k in span:
            value = {"u": U, "du": dU, "x": X, "y": Y}[field][k]
            add(ca.mtimes(G, value) - relax, np.full(g.size, -np.inf), g, f"{field}-polytope[{k}]")
    if resolved.terminal_set is not None:
        T = resolved.terminal_set
        add(ca.mtimes(ca.DM(T.A), X[N]), np.full(T.b.size, -np.inf), np.asarray(T.b, dtype=np.float64),
            "terminal_set")
    if nonlinear is not None:
        for k in range(N):
            add(nonlinear(X[k], U[k]) - (eps if soft_nonlinear else 0.0), np.full(n_nonlinear, -np.inf),
                np.zeros(n_nonlinear), f"g[{k}]")
    Gexpr = ca.vertcat(*rows) if rows else sym(0, 1)

    x_lo = np.full(nx, -np.inf) if "x" in soft_vectors else lo_x  # soft state bounds are rows, not bounds
    x_hi = np.full(nx, np.inf) if "x" in soft_vectors else hi_x
    lz = np.concatenate([np.tile(bounds["u"][0], N), np.tile(x_lo, N)] + ([np.zeros(1)] if soft else []))
    uz = np.concatenate([np.tile(bounds["u"][1], N), np.tile(x_hi, N)] + ([np.full(1, np.inf)] if soft else []))
    nc, ng = N * nx, int(Gexpr.size1())
    yc: Any = sym.sym("yc", nc)
    yG: Any = sym.sym("yG", ng)
    Jc, JG = ca.jacobian(c, z), ca.jacobian(Gexpr, z)
    grad = ca.gradient(J, z)
    if hessian == "gauss-newton":
        JR = ca.jacobian(R, z)
        H = 2.0 * ca.mtimes(JR.T, JR)
    else:
        H, _ = ca.hessian(J + ca.dot(yc, c) + (ca.dot(yG, Gexpr) if ng else 0.0), z)
    evaluate = ca.Function("nlp_evaluate", [z, p], [J, c, Gexpr])
    qp_data = ca.Function("nlp_qp_data", [z, p, yc, yG], [J, grad, H, c, Jc, Gexpr, JG])
    x_index = np.arange(N * nu, N * nu + N * nx)
    free_index = np.setdiff1d(np.arange(nz), x_index)
    return Transcription(N, nx, nu, ny, nz, nc, ng, soft, lz, uz,
                         np.concatenate(lg) if lg else np.zeros(0), np.concatenate(ug) if ug else np.zeros(0),
                         evaluate, qp_data, F, h, x_index, free_index, tuple(names))


# -- one QP ------------------------------------------------------------------------------------------
@dataclass
class _QP:
    """The QP of one SQP iteration: min 1/2 d'Hd + q'd s.t. Jc d = -c, lG <= JG d <= uG, ld <= d <= ud."""

    H: Any
    convexify: bool
    q: FloatArray
    Jc: Any
    c: FloatArray
    JG: Any
    lG: FloatArray
    uG: FloatArray
    ld: FloatArray
    ud: FloatArray


_STEP_STATUSES = (Status.OPTIMAL, Status.INACCURATE)  # QP outcomes whose step the SQP may take


@dataclass
class _QPOutcome:
    status: Status
    d: FloatArray
    y: FloatArray          # [yc, yG, yz]
    iterations: int
    seconds: float
    message: str


def _solve_osqp(tr: Transcription, qp: _QP, options: Mapping[str, Any], y0: FloatArray | None = None) -> _QPOutcome:
    nz = tr.nz
    A = sp.vstack([qp.Jc, qp.JG, sp.identity(nz, format="csc")], format="csc")
    lower = np.concatenate([-qp.c, qp.lG, qp.ld])
    upper = np.concatenate([-qp.c, qp.uG, qp.ud])
    model = osqp.OSQP()
    start = time.perf_counter()
    H = _convexify(qp.H) if qp.convexify else qp.H
    model.setup(P=sp.triu(H, format="csc"), q=qp.q, A=A, l=np.maximum(lower, -_BIG), u=np.minimum(upper, _BIG),
                **{**OSQP_SETTINGS, **options})
    if y0 is not None:  # the multipliers converge along the SQP iterations: start the QP's duals there
        model.warm_start(x=np.zeros(nz), y=y0)
    with quiet_stdout():
        res = model.solve(raise_error=False)
    seconds = time.perf_counter() - start
    status, message = osqp_outcome(int(res.info.status_val))
    d = np.asarray(res.x, dtype=np.float64)
    y = np.asarray(res.y, dtype=np.float64)
    if status in _STEP_STATUSES and not (np.all(np.isfinite(d)) and np.all(np.isfinite(y))):
        status, message = Status.NUMERICAL_ERROR, message + ", but its point is not finite"
    return _QPOutcome(status, d, y, int(res.info.iter), seconds, message)


def _solve_daqp(tr: Transcription, qp: _QP, options: Mapping[str, Any], y0: FloatArray | None = None) -> _QPOutcome:
    """Condense out the state steps (d_X = M d_free + m from the linearised dynamics), solve with DAQP."""
    xi, fi = tr.x_index, tr.free_index
    start = time.perf_counter()
    Jc = sp.csc_matrix(qp.Jc)
    Ex, Ef = Jc[:, xi].tocsc(), Jc[:, fi].toarray()
    lu = spla.splu(Ex)
    M = -lu.solve(Ef) if Ef.size else np.zeros((xi.size, fi.size))
    m = -lu.solve(qp.c)
    nz, nf = tr.nz, fi.size
    # sparse products throughout (threaded BLAS on small dense products is slow on a shared machine);
    # the state steps are one contiguous block of z, between the inputs and the slack
    T = sp.lil_matrix((nz, nf))
    T[fi, np.arange(nf)] = 1.0
    T = sp.vstack([T[: xi[0]], sp.csr_matrix(M), T[xi[-1] + 1:]], format="csr") if xi.size else T.tocsr()
    t = np.zeros(nz)
    t[xi] = m
    H, JG = sp.csr_matrix(qp.H), sp.csr_matrix(qp.JG)
    Hc = (T.T @ (H @ T)).toarray()
    if qp.convexify:  # the reduced Hessian is what has to be positive definite
        Hc = _convexify(Hc).toarray()
    fc = T.T @ (H @ t + qp.q)
    rows_A = [(JG @ T).toarray(), M]
    rows_l = [qp.lG - JG @ t, qp.ld[xi] - m]
    rows_u = [qp.uG - JG @ t, qp.ud[xi] - m]
    A = np.vstack(rows_A)
    lower, upper = np.concatenate(rows_l), np.concatenate(rows_u)
    keep = np.isfinite(lower) | np.isfinite(upper)
    A, lower, upper = A[keep], lower[keep], upper[keep]
    bl = np.maximum(np.concatenate([qp.ld[fi], lower]), -_BIG)
    bu = np.minimum(np.concatenate([qp.ud[fi], upper]), _BIG)
    sense = np.zeros(bl.size, dtype=np.int32)
    settings = {"primal_tol": 1e-9, **options}
    d_free, _, flag, info = daqp.solve(0.5 * (Hc + Hc.T), fc, np.ascontiguousarray(A), bu, bl, sense, **settings)
    flag = int(flag)
    status, message = daqp_outcome(flag)
    d = T @ np.asarray(d_free, dtype=np.float64) + t
    lam = np.asarray(info["lam"], dtype=np.float64)
    ng = tr.ng
    yz = np.zeros(nz)
    yz[fi] = lam[:nf]
    row_lam = np.zeros(keep.size)
    row_lam[keep] = lam[nf:]
    yG = row_lam[:ng]
    yz[xi] = row_lam[ng:]
    # equality multipliers from the state block of stationarity: Ex' yc = -(H d + q + JG' yG + yz)_X
    rest = H @ d + qp.q + JG.T @ yG + yz
    yc = -lu.solve(rest[xi], trans="T")
    seconds = time.perf_counter() - start
    return _QPOutcome(status, d, np.concatenate([yc, yG, yz]), int(info["iterations"]), seconds, message)


def check_solver_options(solver: str, options: Mapping[str, Any], owner: str) -> None:
    """Raise InvalidParameterError for settings the QP solver does not take (checked on a 1-variable QP)."""
    if solver == "daqp":
        allowed = set(inspect.signature(daqp.solve).parameters) - {"H", "f", "A", "bupper", "blower", "sense"}
        unknown = sorted(set(options) - allowed)
        if unknown:
            raise InvalidParameterError(f"solver_options of {owner} has unknown DAQP setting(s) {unknown}; DAQP "
                                        f"takes {sorted(allowed)}.")
        return
    try:
        osqp.OSQP().setup(P=sp.csc_matrix(np.eye(1)), q=np.zeros(1), A=sp.csc_matrix(np.eye(1)), l=-np.ones(1),
                          u=np.ones(1), **{**OSQP_SETTINGS, **options})
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"solver_options of {owner} were rejected by OSQP: {exc}") from exc


def _convexify(H: Any) -> Any:
    """The symmetric H with eigenvalues raised to at least 1e-6 times the largest (for the exact Hessian)."""
    dense = H.toarray() if sp.issparse(H) else np.asarray(H)
    dense = 0.5 * (dense + dense.T)
    eig, V = scipy.linalg.eigh(dense)
    floor = 1e-6 * max(float(np.abs(eig).max(initial=0.0)), 1e-12)
    if eig.min() >= floor:
        return sp.csc_matrix(dense)
    return sp.csc_matrix((V * np.maximum(eig, floor)) @ V.T)


# -- SQP -------------------------------------------------------------------------------------------
@dataclass
class Iterate:
    """A primal-dual point of the NLP (z, and multipliers y = [yc, yG, yz])."""

    z: FloatArray
    y: FloatArray


@dataclass
class SQPResult:
    status: Status
    iterate: Iterate
    cost: float
    kkt: float
    infeasibility: float
    iterations: int
    qp_time: float
    message: str
    history: list[float]


def _violation(tr: Transcription, c: FloatArray, G: FloatArray, z: FloatArray) -> tuple[float, float]:
    """(l1 norm, inf norm) of the constraint violation at z."""
    parts = [np.abs(c), np.maximum(G - tr.ug, 0.0), np.maximum(tr.lg - G, 0.0),
             np.maximum(z - tr.uz, 0.0), np.maximum(tr.lz - z, 0.0)]
    flat = np.concatenate(parts)
    return float(flat.sum()), float(flat.max(initial=0.0))


def _sparse(value: Any) -> Any:
    return sp.csc_matrix(value.sparse()) if isinstance(value, ca.DM) else sp.csc_matrix(np.asarray(value))


class _Data:
    """The NLP's values and derivatives at one point."""

    __slots__ = ("J", "grad", "H", "c", "Jc", "G", "JG")

    def __init__(self, tr: Transcription, z: FloatArray, p: FloatArray, y: FloatArray) -> None:
        nc, ng = tr.nc, tr.ng
        out = tr.qp_data(z, p, y[:nc], y[nc:nc + ng])
        self.J = float(out[0])
        self.grad = np.asarray(out[1], dtype=np.float64).reshape(-1)
        self.H = _sparse(out[2])
        self.c = np.asarray(out[3], dtype=np.float64).reshape(-1)
        self.Jc = _sparse(out[4])
        self.G = np.asarray(out[5], dtype=np.float64).reshape(-1)
        self.JG = _sparse(out[6])

    def kkt(self, tr: Transcription, z: FloatArray, y: FloatArray) -> tuple[float, float]:
        """(KKT residual, constraint violation): max of |stationarity|_inf and the violation's inf norm."""
        nc, ng = tr.nc, tr.ng
        stationarity = self.grad + self.Jc.T @ y[:nc] + self.JG.T @ y[nc:nc + ng] + y[nc + ng:]
        _, infeasibility = _violation(tr, self.c, self.G, z)
        return max(float(np.abs(stationarity).max(initial=0.0)), infeasibility), infeasibility


def sqp(tr: Transcription, p: FloatArray, start: Iterate, *, mode: str, hessian: str, solver: str,
        max_iter: int, tol: float, regularization: float, solver_options: Mapping[str, Any]) -> SQPResult:
    """SQP from ``start``: full SQP with an l1-merit backtracking line search (``mode="sqp"``), or one full
    step (``"rti"`` and ``"ltv"``).

    Mode ``"sqp"`` is OPTIMAL only when the KKT residual is at most ``tol``. It is INACCURATE (with the
    last accepted iterate, the one of least merit) when it stalls: the step falls below round-off of z, or
    no step length decreases the merit by more than its round-off. A step whose merit change is within
    that round-off of zero is accepted, since the merit cannot resolve it. In modes ``"rti"`` and ``"ltv"``
    the status is that of the one QP (the method's definition); the KKT residual is reported alongside.
    """
    mu = 0.0  # l1 merit penalty, raised as the steps need (mode 'sqp')
    z = np.clip(start.z, tr.lz, tr.uz)
    y = start.y.copy()
    solve_qp = _solve_daqp if solver == "daqp" else _solve_osqp
    nz = tr.nz
    data = _Data(tr, z, p, y)
    kkt, infeasibility = data.kkt(tr, z, y)
    history = [kkt]
    qp_time = 0.0
    iterations = 0
    status, message = Status.ITERATION_LIMIT, f"SQP stopped after {max_iter} iterations"
    best = (kkt, z, y, data.J, infeasibility)  # the iterate of least KKT residual, and when it was found
    best_at = 0
    steps: list[float] = []  # each accepted step's inf-norm relative to 1 + |z|
    if mode == "sqp" and kkt <= tol:
        status, message = Status.OPTIMAL, f"SQP converged in 0 iterations (KKT residual {kkt:.2e})"
        return SQPResult(status, Iterate(z, y), data.J, kkt, infeasibility, 0, 0.0, message, history)
    for _ in range(max_iter if mode == "sqp" else 1):
        H = data.H
        if regularization:
            H = H + regularization * sp.identity(nz, format="csc")
        qp = _QP(H, hessian == "exact", data.grad, data.Jc, data.c, data.JG, tr.lg - data.G, tr.ug - data.G,
                 tr.lz - z, tr.uz - z)
        out = solve_qp(tr, qp, solver_options, y)
        qp_time += out.seconds
        iterations += 1
        if out.status not in _STEP_STATUSES:
            status, message = out.status, f"QP of SQP iteration {iterations} failed: {out.message}"
            break
        d = out.d
        alpha = 1.0
        if mode == "sqp":
            # penalty large enough for d to be a descent direction of the l1 merit (Nocedal & Wright 18.36)
            l1, _ = _violation(tr, data.c, data.G, z)
            if l1 > 0.0:
                mu = max(mu, (float(data.grad @ d) + 0.5 * float(d @ (H @ d))) / (0.5 * l1))
            phi0 = data.J + mu * l1
            slope = float(data.grad @ d) - mu * l1
            # round-off of the merit: its terms are sums of many products, each good to a few ulps
            noise = 64.0 * _EPS * (abs(data.J) + mu * l1 + 1.0)
            while True:
                trial = np.clip(z + alpha * d, tr.lz, tr.uz)
                J_t, c_t, G_t = tr.evaluate(trial, p)
                l1_t, _ = _violation(tr, np.asarray(c_t).reshape(-1), np.asarray(G_t).reshape(-1), trial)
                if float(J_t) + mu * l1_t <= phi0 + 1e-4 * alpha * min(slope, 0.0) + noise or alpha < 1e-8:
                    break
                alpha *= 0.5
            if alpha < 1e-8:
                status, message = Status.INACCURATE, (
                    f"SQP stalled: the line search found no decrease of the merit at iteration {iterations} "
                    f"(KKT residual {kkt:.2e} > tol {tol:.1e})")
                break
        z_old = z
        z = np.clip(z + alpha * d, tr.lz, tr.uz)
        y = y + alpha * (out.y - y)
        data = _Data(tr, z, p, y)
        kkt, infeasibility = data.kkt(tr, z, y)
        history.append(kkt)
        if mode != "sqp":
            status, message = out.status, f"one QP step ({mode}); {out.message}"
            break
        if kkt <= tol:
            status, message = Status.OPTIMAL, f"SQP converged in {iterations} iterations (KKT residual {kkt:.2e})"
            break
        step = float(np.abs(z - z_old).max(initial=0.0))
        scale = 1.0 + float(np.abs(z).max(initial=0.0))
        steps.append(step / scale)
        if kkt < 0.5 * best[0]:
            best, best_at = (kkt, z, y, data.J, infeasibility), iterations
        if step <= 16.0 * _EPS * scale:
            status, message = Status.INACCURATE, (
                f"SQP stalled at iteration {iterations}: the step is below round-off of z "
                f"(KKT residual {kkt:.2e} > tol {tol:.1e})")
            break
        if iterations - best_at >= _PATIENCE and max(steps[-_PATIENCE:]) <= np.sqrt(_EPS):
            kkt, z, y, J, infeasibility = best
            status, message = Status.INACCURATE, (
                f"SQP stalled: {_PATIENCE} tiny steps without the KKT residual halving (best {kkt:.2e} > "
                f"tol {tol:.1e}; derivatives by finite differences, or round-off, set such a floor)")
            return SQPResult(status, Iterate(z, y), J, kkt, infeasibility, iterations, qp_time, message, history)
    return SQPResult(status, Iterate(z, y), data.J, kkt, infeasibility, iterations, qp_time, message, history)
