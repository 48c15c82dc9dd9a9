"""The convexified tube problem of DC-TMPC: geometry, data, one solve by cutting planes on Clarabel.

A tube cross-section lives in coordinates ``zeta = T x``. A box is ``lo <= zeta <= hi`` (parameters
``(lo, hi)``, 2^n vertices); a simplex is ``zeta >= lo, 1' zeta <= alpha`` (parameters ``(lo, alpha)``,
n + 1 vertices). Every facet row is ``e' zeta <= sign * theta[index]`` (one parameter per row), and every
vertex is linear in the parameters, so a point of the tube's vertex set is affine in the decision vector.

For a DC model ``f = g - h`` and a facet direction ``c = T' e`` (in x), ``c' f = G_c - H_c`` with
``G_c = c+' g + c-' h`` and ``H_c = c+' h + c-' g`` both convex. Linearising ``H_c`` at the seed makes
``G_c - lin(H_c)`` a convex over-estimate of ``c' f``; its maximum over a cross-section is attained at a
vertex, so the vertex constraints bound the true image. The convex constraints are imposed by Kelley
cutting planes (exact first-order cuts of ``G_c``, always valid); a final forward pass recomputes the
smallest tube the convexified model allows for the chosen moves, so the returned tube is exact.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ...qp import Status, solve_lp
from ...systems import dc_parts

FloatArray = NDArray[np.float64]

BACK_OFF = 1e-5  # relative tightening of the linear constraints in the convex problems

__all__ = ["Geometry", "make_geometry", "TubeData", "ConvexSolve", "solve_convexified", "minimal_tube"]


@dataclass(frozen=True, eq=False)
class Geometry:
    """A cross-section family: ``p`` parameters, vertex maps ``V (nv, n, p)`` (zeta = V_i theta), and
    facet rows ``E (nf, n)`` with ``e_r' zeta <= sign_r * theta[index_r]``."""

    __slots__ = ("name", "n", "p", "V", "E", "index", "sign")
    name: str
    n: int
    p: int
    V: FloatArray
    E: FloatArray
    index: NDArray[np.intp]
    sign: FloatArray

    def rhs(self, theta: FloatArray) -> FloatArray:
        """Right-hand sides of the facet rows."""
        return np.asarray(self.sign * theta[self.index])

    def from_rhs(self, rhs: FloatArray) -> FloatArray:
        """Parameters from facet right-hand sides (every parameter has exactly one row)."""
        theta = np.empty(self.p)
        theta[self.index] = self.sign * rhs
        return theta

    def point(self, zeta: FloatArray) -> FloatArray:
        """The degenerate cross-section {zeta}."""
        return self.from_rhs(self.E @ zeta)


def make_geometry(name: str, n: int) -> Geometry:
    """The box or simplex family in n dimensions."""
    eye = np.eye(n)
    if name == "box":
        V = []
        for bits in itertools.product((0.0, 1.0), repeat=n):
            b = np.asarray(bits)
            V.append(np.hstack([np.diag(1.0 - b), np.diag(b)]))  # lo where bit 0, hi where bit 1
        E = np.vstack([eye, -eye])
        index = np.concatenate([np.arange(n, 2 * n), np.arange(n)])
        sign = np.concatenate([np.ones(n), -np.ones(n)])
        return Geometry("box", n, 2 * n, np.asarray(V), E, index, sign)
    # simplex: vertices lo and lo + (alpha - 1'lo) e_i
    V = [np.hstack([eye, np.zeros((n, 1))])]
    for i in range(n):
        Vi = np.hstack([eye - np.outer(eye[i], np.ones(n)), eye[i][:, None]])
        V.append(Vi)
    E = np.vstack([-eye, np.ones((1, n))])
    index = np.arange(n + 1)
    sign = np.concatenate([-np.ones(n), [1.0]])
    return Geometry("simplex", n, n + 1, np.asarray(V), E, index, sign)


@dataclass(frozen=True, eq=False)
class TubeData:
    """What one convexified problem needs besides the seed (fixed for a controller)."""

    __slots__ = ("geometry", "Tinv", "C", "K", "nx", "nu", "N", "Gx", "gx", "Gu", "gu", "Gt", "gt", "Lq", "Lr",
                 "Lp", "q", "r", "qN", "x_ref", "u_ref", "w_bar")
    geometry: Geometry
    Tinv: FloatArray
    C: FloatArray          # facet directions in x: rows c_r = T' e_r
    K: FloatArray
    nx: int
    nu: int
    N: int
    Gx: FloatArray
    gx: FloatArray
    Gu: FloatArray
    gu: FloatArray
    Gt: FloatArray
    gt: FloatArray
    Lq: FloatArray         # Q = Lq Lq'
    Lr: FloatArray
    Lp: FloatArray
    q: FloatArray
    r: FloatArray
    qN: FloatArray
    x_ref: FloatArray
    u_ref: FloatArray
    w_bar: FloatArray      # support of W in each facet direction (zeros without W)

    @property
    def n_vertices(self) -> int:
        return int(self.geometry.V.shape[0])

    def layout(self) -> tuple[int, int, int]:
        """Offsets of (theta_1..theta_N, gamma_0..gamma_N) and the size of the decision vector."""
        nv = self.N * self.nu
        nt = nv + self.N * self.geometry.p
        return nv, nt, nt + self.N + 1

    def vertex_maps(self, x0: FloatArray) -> tuple[list[FloatArray], list[FloatArray]]:
        """Per step k = 0..N: offsets a (nverts_k, nx) and maps M (nverts_k, nx, nz), x = a + M z."""
        geo, N, nx = self.geometry, self.N, self.nx
        t0, _, nz = self.layout()
        a_list, M_list = [x0[None, :].copy()], [np.zeros((1, nx, nz))]
        for k in range(1, N + 1):
            M = np.zeros((geo.V.shape[0], nx, nz))
            cols = slice(t0 + (k - 1) * geo.p, t0 + k * geo.p)
            M[:, :, cols] = np.einsum("ij,vjp->vip", self.Tinv, geo.V)
            a_list.append(np.zeros((geo.V.shape[0], nx)))
            M_list.append(M)
        return a_list, M_list

    def input_maps(self, a: FloatArray, M: FloatArray, k: int) -> tuple[FloatArray, FloatArray]:
        """u = K x + v_k at the vertices: offsets (nv, nu) and maps (nv, nu, nz)."""
        au = a @ self.K.T
        Mu = np.einsum("ij,vjz->viz", self.K, M)
        Mu[:, :, k * self.nu:(k + 1) * self.nu] += np.eye(self.nu)
        return au, Mu

    def stage_cost(self, X: FloatArray, U: FloatArray | None) -> FloatArray:
        """Stage (U given) or terminal (U None) cost at the rows of X."""
        dx = X - self.x_ref
        if U is None:
            return np.asarray(np.sum((dx @ self.Lp) ** 2, axis=1) + X @ self.qN)
        du = U - self.u_ref
        return np.asarray(np.sum((dx @ self.Lq) ** 2, axis=1) + np.sum((du @ self.Lr) ** 2, axis=1)
                          + X @ self.q + U @ self.r)


def _facet_functions(parts: tuple[FloatArray, ...], C: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray,
                                                                               FloatArray]:
    """G_c, H_c and their gradients for every facet direction: (m, nf) and (m, nf, n_in)."""
    g, h, jg, jh = parts
    Cp, Cm = np.maximum(C, 0.0), np.maximum(-C, 0.0)
    G = g @ Cp.T + h @ Cm.T
    H = h @ Cp.T + g @ Cm.T
    dG = np.einsum("rj,mji->mri", Cp, jg) + np.einsum("rj,mji->mri", Cm, jh)
    dH = np.einsum("rj,mji->mri", Cp, jh) + np.einsum("rj,mji->mri", Cm, jg)
    return G, H, dG, dH


def model_parts(model: Any, P: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """g, h, Jg, Jh of a DC model on a batch of points."""
    return dc_parts(model, P)


@dataclass(frozen=True, eq=False)
class ConvexSolve:
    """One convexified problem's outcome: moves v (N, nu), tube parameters (N+1, p), cost, status."""

    __slots__ = ("v", "theta", "cost", "status", "rounds", "cuts", "violation", "solve_time", "message")
    v: FloatArray
    theta: FloatArray
    cost: float
    status: Status
    rounds: int
    cuts: int
    violation: float
    solve_time: float
    message: str


def _clarabel_round(nz: int, cost_vec: FloatArray, A_fixed: FloatArray, b_fixed: FloatArray, cut_A: list[FloatArray],
                    cut_b: list[FloatArray], soc_A: list[FloatArray], soc_b: list[FloatArray], soc_dims: list[int],
                    settings: Any) -> FloatArray | str:
    """One cutting-plane round on Clarabel: the minimiser, or Clarabel's status name on failure."""
    lin_rows = np.hstack([np.vstack([A_fixed, *cut_A]), np.concatenate([b_fixed, *cut_b])[:, None]])
    # collapsed tubes repeat rows (coincident vertices); duplicates only hurt the interior-point solver
    lin_rows = np.unique(np.round(lin_rows, 12), axis=0)
    A = np.vstack([lin_rows[:, :-1], *soc_A])
    rhs = np.concatenate([lin_rows[:, -1], *soc_b])
    cones: list[Any] = [clarabel.NonnegativeConeT(lin_rows.shape[0])]
    cones += [clarabel.SecondOrderConeT(d) for d in soc_dims]
    sol = clarabel.DefaultSolver(sp.csc_matrix((nz, nz)), cost_vec, sp.csc_matrix(A), rhs, cones, settings).solve()
    name = str(sol.status).split(".")[-1]
    if name not in ("Solved", "AlmostSolved"):
        return name
    return np.asarray(sol.x, dtype=np.float64)


class _Linearisation:
    """H_c of every branch linearised at the seed points, per step: value and gradient."""

    def __init__(self, data: TubeData, branches: list[Any], Pseed: FloatArray) -> None:
        self.H0, self.dH0 = [], []
        for model in branches:
            _, H, _, dH = _facet_functions(model_parts(model, Pseed), data.C)
            self.H0.append(H)      # (N, nf)
            self.dH0.append(dH)    # (N, nf, n_in)
        self.P0 = Pseed


def minimal_tube(data: TubeData, branches: list[Any], lin: _Linearisation, x0: FloatArray,
                 v: FloatArray) -> tuple[FloatArray, list[FloatArray], list[FloatArray]]:
    """The smallest tube the convexified model allows for moves v: parameters (N+1, p) (row 0 is the
    point x0), vertices per step and the vertex inputs per step."""
    geo, N = data.geometry, data.N
    T = np.linalg.inv(data.Tinv)
    theta = np.empty((N + 1, geo.p))
    theta[0] = geo.point(T @ x0)
    verts, inputs = [x0[None, :]], []
    for k in range(N):
        X = verts[k]
        U = X @ data.K.T + v[k]
        inputs.append(U)
        P = np.hstack([X, U])
        req = np.full(geo.E.shape[0], -np.inf)
        for b, model in enumerate(branches):
            G, _, _, _ = _facet_functions(model_parts(model, P), data.C)
            Hlin = lin.H0[b][k] + np.einsum("ri,mi->mr", lin.dH0[b][k], P - lin.P0[k])
            req = np.maximum(req, (G - Hlin).max(axis=0))
        theta[k + 1] = geo.from_rhs(req + data.w_bar)
        verts.append(np.einsum("ij,vjp,p->vi", data.Tinv, geo.V, theta[k + 1]))
    return theta, verts, inputs


def tube_cost(data: TubeData, verts: list[FloatArray], inputs: list[FloatArray]) -> float:
    """Sum over k of the max stage cost over the tube's vertices, plus the terminal term."""
    total = sum(float(data.stage_cost(verts[k], inputs[k]).max()) for k in range(data.N))
    return total + float(data.stage_cost(verts[data.N], None).max())


def tube_violation(data: TubeData, verts: list[FloatArray], inputs: list[FloatArray]) -> float:
    """Largest constraint excess over the tube's vertices (<= 0 when every constraint holds)."""
    worst = -np.inf
    for k in range(1, data.N + 1):
        if data.Gx.size:
            worst = max(worst, float((verts[k] @ data.Gx.T - data.gx).max()))
    for k in range(data.N):
        if data.Gu.size:
            worst = max(worst, float((inputs[k] @ data.Gu.T - data.gu).max()))
    if data.Gt.size:
        worst = max(worst, float((verts[data.N] @ data.Gt.T - data.gt).max()))
    return worst


def solve_convexified(data: TubeData, branches: list[Any], x0: FloatArray, Pseed: FloatArray, *,
                      cut_tolerance: float, max_rounds: int, solver: str = "clarabel") -> tuple[ConvexSolve,
                                                                                            _Linearisation]:
    """Solve the convexified tube problem linearised at the seed points ``Pseed (N, nx + nu)``.

    ``solver="highs"``: every convex row (the DC rows and the quadratic costs at the vertices) by cutting
    planes, each round an LP on HiGHS (dual simplex: robust on the degenerate, duplicated rows of tubes
    that collapse). ``solver="clarabel"``: the costs as second-order cones, the DC rows by cuts.
    """
    start = time.perf_counter()
    lin = _Linearisation(data, branches, Pseed)
    geo, N, nx, nu = data.geometry, data.N, data.nx, data.nu
    t0, g0, nz = data.layout()
    a_list, M_list = data.vertex_maps(x0)
    pts = []  # per k: (a_p (nv, n_in), A_p (nv, n_in, nz))
    for k in range(N):
        au, Mu = data.input_maps(a_list[k], M_list[k], k)
        pts.append((np.hstack([a_list[k], au]), np.concatenate([M_list[k], Mu], axis=1)))
    # -- fixed rows: linear constraints and the cost cones -------------------------------------------------
    lin_A: list[FloatArray] = []
    lin_b: list[FloatArray] = []

    def add_rows(G: FloatArray, g: FloatArray, a: FloatArray, M: FloatArray) -> None:
        """G (a_i + M_i z) <= g for every vertex i."""
        if G.size == 0:
            return
        backed = g - BACK_OFF * np.maximum(1.0, np.abs(g))  # room for the cutting planes' residual
        lin_A.append(np.einsum("rj,vjz->vrz", G, M).reshape(-1, nz))
        lin_b.append((backed[None, :] - a @ G.T).reshape(-1))

    for k in range(1, N + 1):
        add_rows(data.Gx, data.gx, a_list[k], M_list[k])
    for k in range(N):
        ap, Ap = pts[k]
        add_rows(data.Gu, data.gu, ap[:, nx:], Ap[:, nx:, :])
    add_rows(data.Gt, data.gt, a_list[N], M_list[N])
    # cross-section consistency: the facet rows of each section must admit its own vertices
    for k in range(1, N + 1):
        cols = slice(t0 + (k - 1) * geo.p, t0 + k * geo.p)
        for Vi in geo.V:
            rows = np.zeros((geo.E.shape[0], nz))
            rows[:, cols] = geo.E @ Vi
            rows[np.arange(geo.E.shape[0]), t0 + (k - 1) * geo.p + geo.index] -= geo.sign
            lin_A.append(rows)
            lin_b.append(np.zeros(geo.E.shape[0]))
    soc_A: list[FloatArray] = []
    soc_b: list[FloatArray] = []
    soc_dims: list[int] = []
    conic = solver == "clarabel"
    for k in range(N + 1 if conic else 0):
        if k < N:
            ap, Ap = pts[k]
            L = np.zeros((nx + nu, nx + nu))
            L[:nx, :nx], L[nx:, nx:] = data.Lq, data.Lr
            ref = np.concatenate([data.x_ref, data.u_ref])
            lin_c = np.concatenate([data.q, data.r])
        else:
            ap, Ap = a_list[N], M_list[N]
            L, ref, lin_c = data.Lp, data.x_ref, data.qN
        quadratic = bool(np.any(L != 0))
        for i in range(ap.shape[0]):
            # t = gamma_k - lin_c' p ;  cone (t + 1, t - 1, 2 L'(p - ref))  <=>  ||L'(p - ref)||^2 <= t
            e_t = np.zeros(nz)
            e_t[g0 + k] = 1.0
            e_t -= lin_c @ Ap[i]
            c_t = -float(lin_c @ ap[i])
            if not quadratic:
                lin_A.append(-e_t[None, :])
                lin_b.append(np.array([c_t]))
                continue
            W = 2.0 * L.T @ Ap[i]
            w0 = 2.0 * L.T @ (ap[i] - ref)
            E = np.vstack([e_t, e_t, W])
            e0 = np.concatenate([[c_t + 1.0, c_t - 1.0], w0])
            soc_A.append(-E)
            soc_b.append(e0)
            soc_dims.append(E.shape[0])
    # -- the convex (DC) rows, by cuts -----------------------------------------------------------------------
    nf = geo.E.shape[0]
    cut_A: list[FloatArray] = []
    cut_b: list[FloatArray] = []
    # per step k and branch: the instances (vertex i, facet r); rhs parameter of step k+1
    rhs_cols = [t0 + k * geo.p + geo.index for k in range(N)]

    def add_cuts(k: int, b: int, mask: FloatArray, Pcut: FloatArray, G: FloatArray, dG: FloatArray) -> int:
        """Cuts of G_c at the points Pcut (nv, n_in) (values G, gradients dG there) for the instances
        mask (nv, nf) of step k, branch b."""
        if not mask.any():
            return 0
        ap, Ap = pts[k]
        dH0 = lin.dH0[b][k]
        vi, ri = np.nonzero(mask)
        slope = dG[vi, ri] - dH0[ri]                                         # (m, n_in)
        rows = np.einsum("mi,miz->mz", slope, Ap[vi])
        rows[np.arange(vi.size), rhs_cols[k][ri]] -= geo.sign[ri]
        const = (G[vi, ri] - np.einsum("mi,mi->m", dG[vi, ri], Pcut[vi]) - lin.H0[b][k][ri]
                 + np.einsum("mi,i->m", dH0[ri], lin.P0[k]) + data.w_bar[ri])
        rhs = -(const + np.einsum("mi,mi->m", slope, ap[vi]))
        norms = np.maximum(np.linalg.norm(rows, axis=1), 1e-12)  # unit rows keep Clarabel well scaled
        cut_A.append(rows / norms[:, None])
        cut_b.append(rhs / norms)
        return int(vi.size)

    n_cuts = 0
    for b, model in enumerate(branches):
        G0, _, dG0, _ = _facet_functions(model_parts(model, Pseed), data.C)
        for k in range(N):
            nvk = pts[k][0].shape[0]
            n_cuts += add_cuts(k, b, np.ones((nvk, nf), dtype=bool), np.repeat(Pseed[k][None, :], nvk, axis=0),
                               np.repeat(G0[k][None], nvk, axis=0), np.repeat(dG0[k][None], nvk, axis=0))
    offsets = np.cumsum([0] + [pts[k][0].shape[0] for k in range(N)])
    Qm, Rm, Pm = data.Lq @ data.Lq.T, data.Lr @ data.Lr.T, data.Lp @ data.Lp.T
    cost_pts = [pts[k] for k in range(N)] + [(a_list[N], M_list[N])]

    def cost_value(k: int, Pk: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Stage (k < N) or terminal cost and its gradient at the points Pk."""
        if k < N:
            X, U = Pk[:, :nx], Pk[:, nx:]
            grad = np.hstack([2 * (X - data.x_ref) @ Qm + data.q, 2 * (U - data.u_ref) @ Rm + data.r])
            return data.stage_cost(X, U), grad
        return data.stage_cost(Pk, None), 2 * (Pk - data.x_ref) @ Pm + data.qN

    def add_cost_cuts(k: int, mask: FloatArray, Pk: FloatArray) -> int:
        if conic or not mask.any():
            return 0
        ap, Ap = cost_pts[k]
        idx = np.flatnonzero(mask)
        val, grad = cost_value(k, Pk[idx])
        rows = np.einsum("mi,miz->mz", grad, Ap[idx])
        rows[:, g0 + k] -= 1.0
        rhs = -val + np.einsum("mi,mi->m", grad, Pk[idx]) - np.einsum("mi,mi->m", grad, ap[idx])
        norms = np.maximum(np.linalg.norm(rows, axis=1), 1e-12)
        cut_A.append(rows / norms[:, None])
        cut_b.append(rhs / norms)
        return int(idx.size)

    for k in range(N + 1):
        ap = cost_pts[k][0]
        if k < N:
            seed_point = Pseed[k]
        else:
            g_last, h_last, _, _ = model_parts(branches[0], Pseed[N - 1:N])
            seed_point = (g_last - h_last)[0]
        n_cuts += add_cost_cuts(k, np.ones(ap.shape[0], dtype=bool), np.repeat(seed_point[None, :], ap.shape[0], 0))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = 1e-8
    settings.tol_feas = 1e-9
    cost_vec = np.zeros(nz)
    cost_vec[g0:] = 1.0
    status, message, z = Status.NUMERICAL_ERROR, "", np.zeros(nz)
    violation = np.inf
    rounds = 0
    A_fixed = np.vstack(lin_A) if lin_A else np.zeros((0, nz))
    b_fixed = np.concatenate(lin_b) if lin_b else np.zeros(0)
    keep = np.any(A_fixed != 0.0, axis=1)
    A_fixed, b_fixed = A_fixed[keep], b_fixed[keep]  # rows without variables are 0 <= b (checked below)
    norms = np.linalg.norm(A_fixed, axis=1)
    A_fixed, b_fixed = A_fixed / norms[:, None], b_fixed / norms
    for rounds in range(1, max_rounds + 1):
        if not conic:
            lp = solve_lp(cost_vec, np.vstack([A_fixed, *cut_A]), np.concatenate([b_fixed, *cut_b]))
            if lp.status is not Status.OPTIMAL:
                status, message = lp.status, f"HiGHS status {lp.status.name} in cutting-plane round {rounds}"
                break
            z = np.asarray(lp.x, dtype=np.float64)
            status, message = Status.OPTIMAL, "HiGHS optimal"
        else:
            z_or_fail = _clarabel_round(nz, cost_vec, A_fixed, b_fixed, cut_A, cut_b, soc_A, soc_b, soc_dims, settings)
            if isinstance(z_or_fail, str):
                name = z_or_fail
                if rounds > 1 and "Infeasible" not in name:
                    # more cuts only made the problem harder for Clarabel: keep the last round's point (the
                    # final forward pass makes the tube exact) and say that the cuts did not converge
                    status = Status.INACCURATE
                    message = f"Clarabel status {name} in cutting-plane round {rounds}; kept round {rounds - 1}"
                    break
                status = Status.INFEASIBLE if "Infeasible" in name else Status.NUMERICAL_ERROR
                message = f"Clarabel status {name} in cutting-plane round {rounds}"
                break
            z = z_or_fail
            status, message = Status.OPTIMAL, "Clarabel solved"
        violation, added = 0.0, 0
        for k in range(N + 1 if not conic else 0):   # the cost epigraphs
            ap, Ap = cost_pts[k]
            Pk = ap + np.einsum("viz,z->vi", Ap, z)
            val, _ = cost_value(k, Pk)
            excess = val - z[g0 + k]
            added += add_cost_cuts(k, excess > cut_tolerance * (1.0 + abs(z[g0 + k])), Pk)
        # evaluate every DC row at z; cut the violated ones
        P_all = np.vstack([pts[k][0] + np.einsum("viz,z->vi", pts[k][1], z) for k in range(N)])
        for bi, model in enumerate(branches):
            G_all, _, dG_all, _ = _facet_functions(model_parts(model, P_all), data.C)
            for k in range(N):
                sl = slice(offsets[k], offsets[k + 1])
                P, G = P_all[sl], G_all[sl]
                rhs = geo.sign * z[rhs_cols[k]]
                Hlin = lin.H0[bi][k] + np.einsum("ri,mi->mr", lin.dH0[bi][k], P - lin.P0[k])
                excess = G - Hlin + data.w_bar - rhs
                scale = 1.0 + np.abs(rhs)
                mask = excess > cut_tolerance * scale
                violation = max(violation, float((excess / scale).max()))
                added += add_cuts(k, bi, mask, P, G, dG_all[sl])
        n_cuts += added
        if added == 0:
            break
        if rounds == max_rounds and status is Status.OPTIMAL:  # cuts still violated: the relaxation is loose
            status = Status.INACCURATE
            message += f"; {added} cut(s) still violated after {max_rounds} round(s) (max violation {violation:.2e})"
    v = z[:t0].reshape(N, nu)
    theta = np.zeros((N + 1, geo.p))
    has_point = status is Status.OPTIMAL or status is Status.INACCURATE
    if has_point:
        theta[1:] = z[t0:g0].reshape(N, geo.p)
    cost = float(z[g0:].sum()) if has_point else float("nan")
    return ConvexSolve(v, theta, cost, status, rounds, n_cuts, violation, time.perf_counter() - start,
                       message), lin
