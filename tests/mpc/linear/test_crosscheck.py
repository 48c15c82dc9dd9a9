"""Independent cross-check of ``rc.LinearMPC`` against a cvxpy reference (tests/mpc/reference_cvxpy.py).

The reference is built from DESIGN.md's problem statement alone (explicit states, Clarabel at 1e-10); it is
itself checked against closed forms (the notes' double integrator, NumPy least squares on unconstrained problems)
and against a second QP solver (DAQP through cvxpy).  A seeded battery of random plants covers every weight and
constraint kind; each case is solved by LinearMPC in both formulations with both solvers.
"""

from __future__ import annotations

import functools
import importlib.util
import sys
import types
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg

import recede as rc

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

_spec = importlib.util.spec_from_file_location("_recede_reference_cvxpy",
                                               Path(__file__).parents[1] / "reference_cvxpy.py")
assert _spec is not None and _spec.loader is not None
ref_mod = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = ref_mod
_spec.loader.exec_module(ref_mod)
ReferenceMPC = ref_mod.ReferenceMPC
reference_solve = ref_mod.reference_solve

COMBOS = [(f, s) for f in ("condensed", "sparse") for s in ("daqp", "osqp")]
COMBO_IDS = [f"{f}-{s}" for f, s in COMBOS]
N_CASES = 28
# cases N_CASES.. soften the state constraints too (bounds and polytope rows, one slack with the outputs)
SOFT_X_CASES = range(N_CASES, N_CASES + 8)
TOL = 1e-6


def close(a: Any, b: Any, tol: float = TOL) -> bool:
    """|a - b| <= tol * max(1, |b|) elementwise."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return bool(np.all(np.abs(a - b) <= tol * np.maximum(1.0, np.abs(b))))


# ----------------------------------------------------------------------------------------------- case battery
@dataclass
class Case:
    """One random MPC problem: plant, raw weights/constraints (reference form) and the recede form."""

    index: int
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Bv: np.ndarray | None
    Dv: np.ndarray | None
    N: int
    Nu: int
    Qy: np.ndarray | None
    Qx: np.ndarray | None
    Ru: np.ndarray | None
    Rdu: np.ndarray | None
    terminal: Any                      # None, matrix or "lqr"
    kinds: dict[str, str]
    bounds: dict[str, Any]             # reference form: key -> (lo, hi)
    polytopes: dict[str, Any]          # reference form: key -> (G, g)
    soft: Any
    terminal_set: Any                  # (Af, bf) or None
    u_ref: np.ndarray | None
    x_ref: np.ndarray | None
    r: Any
    u_prev: np.ndarray | None
    v: Any
    resolved: bool                     # feed the reference with mpc's resolved matrices
    x0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ref: Any = None                    # ReferenceSolution at x0 (raw matrices)
    problem: Any = None                # the ReferenceMPC (compiled cvxpy problem) behind ``ref``
    soft_x: Any = None                 # None (state constraints hard) or like ``soft``, for x bounds and polytopes

    @property
    def nv(self) -> int:
        return 0 if self.Bv is None else self.Bv.shape[1]

    def P_raw(self) -> np.ndarray | None:
        """Terminal weight as DESIGN.md resolves it (computed here with SciPy, not recede)."""
        if isinstance(self.terminal, str):
            nx = self.A.shape[0]
            Qx = np.zeros((nx, nx)) if self.Qx is None else _as_mat(self.Qx)
            Qy = np.zeros((self.C.shape[0],) * 2) if self.Qy is None else _as_mat(self.Qy)
            Qt = Qx + self.C.T @ Qy @ self.C
            Pd = scipy.linalg.solve_discrete_are(self.A, self.B, Qt, _as_mat(self.Ru))
            return 0.5 * (Pd + Pd.T) - Qt
        return self.terminal

    def model_ns(self) -> types.SimpleNamespace:
        return types.SimpleNamespace(A=self.A, B=self.B, C=self.C, Bv=self.Bv, Dv=self.Dv)

    def reference(self, **override: Any) -> Any:
        kw: dict[str, Any] = dict(Qy=self.Qy, Qx=self.Qx, Ru=self.Ru, Rdu=self.Rdu, P=self.P_raw(),
                                  bounds=self.bounds, polytopes=self.polytopes, soft=self.soft,
                                  terminal_set=self.terminal_set, u_ref=self.u_ref, x_ref=self.x_ref,
                                  soft_x=self.soft_x)
        kw.update(override)
        return ReferenceMPC(self.model_ns(), self.N, self.Nu, **kw)

    # ---- recede form
    def plant(self) -> Any:
        kw: dict[str, Any] = {} if self.Bv is None else {"Bv": self.Bv, "Dv": self.Dv}
        return rc.LinearSystem(self.A, self.B, self.C, dt=1.0, **kw)

    def constraint_arg(self, key: str) -> Any:
        kind = self.kinds.get(key, "none")
        if kind == "none":
            return None
        if kind == "poly":
            return rc.Polytope(*self.polytopes[key])
        lo, hi = self.bounds[key]
        if kind == "box":
            return rc.Box(lo, hi)
        if kind == "scalar":
            return float(hi[0])                     # c means (-c, c), broadcast
        return (lo, hi)

    def mpc(self, formulation: str, solver: str, **extra: Any) -> Any:
        weights = rc.Weights(y=self.Qy, x=self.Qx, u=self.Ru, du=self.Rdu, terminal=self.terminal)
        ts = None
        if self.terminal_set is not None:
            ts = rc.Polytope(*self.terminal_set) if self.kinds["terminal_set"] == "poly" else self.terminal_set
        soft = {} if self.soft is None else {"y": self.soft}
        if self.soft_x is not None:
            soft["x"] = self.soft_x
        constraints = rc.Constraints(u=self.constraint_arg("u"), du=self.constraint_arg("du"),
                                     y=self.constraint_arg("y"), x=self.constraint_arg("x"),
                                     soft=soft or None, terminal_set=ts)
        kw: dict[str, Any] = {}
        if self.u_ref is not None:
            kw["u_ref"] = self.u_ref
        if self.x_ref is not None:
            kw["x_ref"] = self.x_ref
        kw.update(extra)
        return rc.LinearMPC(self.plant(), self.N, control_horizon=self.Nu, weights=weights,
                            constraints=constraints, formulation=formulation, solver=solver, **kw)

    def solve_kw(self) -> dict[str, Any]:
        kw: dict[str, Any] = {}
        if self.r is not None:
            kw["r"] = self.r
        if self.u_prev is not None:
            kw["u_prev"] = self.u_prev
        if self.v is not None:
            kw["v"] = self.v
        return kw

    def describe(self) -> str:
        return (f"case {self.index}: nx={self.A.shape[0]} nu={self.B.shape[1]} ny={self.C.shape[0]} nv={self.nv} "
                f"N={self.N} Nu={self.Nu} kinds={self.kinds} resolved={self.resolved}")


def _as_mat(w: Any) -> np.ndarray:
    w = np.asarray(w, float)
    return np.diag(w) if w.ndim == 1 else w


def _psd(rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    M = rng.normal(size=(n, n))
    Q = M @ M.T / n + lo * np.eye(n)
    return Q * (hi / max(1.0, np.linalg.eigvalsh(Q).max()))


def _weight(rng: np.random.Generator, n: int, kind: str, lo: float, hi: float) -> np.ndarray | None:
    if kind == "none":
        return None
    if kind == "vec":
        return rng.uniform(lo, hi, size=n)
    return _psd(rng, n, lo, hi)


def _plant_A(rng: np.random.Generator, nx: int, radius: float) -> np.ndarray:
    """A = S J S^-1 with J real-block-diagonal of spectral radius exactly ``radius``; S well conditioned."""
    J = np.zeros((nx, nx))
    i = 0
    mags = rng.uniform(0.4, radius, size=nx)
    mags[0] = radius
    while i < nx:
        if i + 1 < nx and rng.random() < 0.5:
            th = rng.uniform(0.2, 1.2)
            J[i:i + 2, i:i + 2] = mags[i] * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
            i += 2
        else:
            J[i, i] = mags[i] * (1 if rng.random() < 0.8 else -1)
            i += 1
    S = np.eye(nx) + 0.3 * rng.normal(size=(nx, nx))
    return S @ J @ np.linalg.inv(S)


def _bounds(rng: np.random.Generator, n: int, kind: str, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    bl = -rng.uniform(lo, hi, size=n)
    bh = rng.uniform(lo, hi, size=n)
    if kind == "scalar":
        c = rng.uniform(lo, hi)
        return np.full(n, -c), np.full(n, c)
    if kind == "pair_inf":
        if n == 1:
            if rng.random() < 0.5:
                bl[0] = -np.inf
            else:
                bh[0] = np.inf
        else:
            bl[rng.integers(n)] = -np.inf
            bh[rng.integers(n)] = np.inf
    return bl, bh


def _polytope(rng: np.random.Generator, n: int, rows: int, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    G = rng.normal(size=(rows, n))
    G /= np.linalg.norm(G, axis=1, keepdims=True)
    return G, rng.uniform(lo, hi, size=rows)


def _generate(i: int) -> Case:
    rng = np.random.default_rng(20240 + i)
    nx = 2 + i % 4
    nu = 1 + (i // 2) % 3
    ny = 1 + (i // 3) % 3
    nv = 1 if i % 3 == 1 else 0
    radius = (0.9, 1.0, 1.05, 1.1, 0.97, 1.0, 1.08)[i % 7]   # 1.0: marginally stable, > 1 unstable
    A = _plant_A(rng, nx, radius)
    B = rng.normal(size=(nx, nu)) * 0.7
    C = rng.normal(size=(ny, nx))
    Bv = rng.normal(size=(nx, nv)) * 0.3 if nv else None
    Dv = rng.normal(size=(ny, nv)) * 0.3 if nv else None
    N = int(rng.integers(3, 11))
    Nu = int(rng.integers(1, N)) if i % 3 == 0 else N
    kinds = {
        "u": ("pair", "box", "poly", "pair_inf", "scalar", "none", "pair")[i % 7],
        "du": ("none", "pair_inf", "scalar", "pair", "none")[i % 5],
        "y": ("pair_inf", "none", "pair", "pair_inf")[i % 4],
        "soft": ("none", "rho", "dict")[(i // 4) % 3],
        "x": ("none", "pair_inf", "poly", "box", "none")[(i + 2) % 5],
        "terminal_set": ("none", "poly", "none", "pair")[(i + 1) % 4],
        "terminal": ("none", "matrix", "lqr")[i % 3],
        "Qy": ("vec", "mat", "vec", "none")[i % 4] if i % 8 != 7 else "none",
        "Qx": ("none", "vec", "mat")[(i + 1) % 3],
        "Ru": ("vec", "mat", "none", "vec")[i % 4],
        "Rdu": ("none", "vec", "mat")[(i // 2) % 3],
        "refs": ("none", "vec", "preview", "preview", "vec")[i % 5],
        "uxref": ("none", "both", "u", "x")[i % 4],
        "v": ("none", "vec", "preview")[(i // 3) % 3] if nv else "none",
    }
    if kinds["Qy"] == "none" and kinds["Qx"] == "none":
        kinds["Qx"] = "vec"
    if kinds["Qy"] == "none":          # LinearMPC rejects r without an output weight (it would have no effect)
        kinds["refs"] = "none"
    if kinds["terminal"] == "lqr" and kinds["Ru"] == "none":
        kinds["Ru"] = "vec"
    if kinds["Ru"] == "none" and kinds["Rdu"] == "none":   # keep the QP strictly convex (unique first move)
        kinds["Rdu"] = "vec"
    if kinds["y"] == "none" and kinds["soft"] != "none":
        kinds["y"] = "pair"
    if i >= N_CASES:  # the soft-state cases: mostly polytopes, whose rows take the slack with unit weight
        j = i - N_CASES
        kinds["x"] = ("poly", "poly", "box", "poly", "pair_inf", "poly", "poly", "box")[j % 8]
        kinds["soft_x"] = ("rho", "dict")[j % 2]
        kinds["soft"] = ("none", "none", "rho", "dict")[j % 4] if kinds["soft_x"] == "rho" or j % 4 == 3 else "none"
    Qy = _weight(rng, ny, kinds["Qy"], 0.5, 3.0)
    Qx = _weight(rng, nx, kinds["Qx"], 0.05, 0.5)
    Ru = _weight(rng, nu, kinds["Ru"], 0.05, 0.5)
    Rdu = _weight(rng, nu, kinds["Rdu"], 0.05, 1.0)
    terminal: Any = {"none": None, "matrix": _psd(rng, nx, 0.1, 2.0), "lqr": "lqr"}[kinds["terminal"]]

    bounds: dict[str, Any] = {}
    polytopes: dict[str, Any] = {}
    if kinds["u"] == "poly":
        polytopes["u"] = _polytope(rng, nu, nu + 2, 0.4, 1.2)
    elif kinds["u"] != "none":
        bounds["u"] = _bounds(rng, nu, kinds["u"], 0.3, 1.2)
    if kinds["du"] != "none":
        bounds["du"] = _bounds(rng, nu, kinds["du"], 0.15, 0.6)
    if kinds["y"] != "none":
        bounds["y"] = _bounds(rng, ny, kinds["y"], 0.8, 2.5)
    if kinds["x"] == "poly":  # the soft-state cases take a smaller polytope, so that it binds
        polytopes["x"] = _polytope(rng, nx, nx + 2, *((1.5, 4.0) if i < N_CASES else (0.6, 1.5)))
    elif kinds["x"] != "none":
        bounds["x"] = _bounds(rng, nx, kinds["x"], 1.5, 4.0)
    soft: Any = None
    if kinds["soft"] == "rho":
        soft = 1e3
    elif kinds["soft"] == "dict":
        soft = {"rho": 1e3, "v_min": rng.uniform(0.5, 2.0, size=ny).tolist(),
                "v_max": rng.uniform(0.5, 2.0, size=ny).tolist()}
    terminal_set = None
    if kinds["terminal_set"] != "none":
        terminal_set = _polytope(rng, nx, 2 * nx, 0.8, 2.0)
    soft_x: Any = None
    if kinds.get("soft_x") == "rho":
        soft_x = 1e3
    elif kinds.get("soft_x") == "dict":
        soft_x = {"rho": 1e3, "v_min": rng.uniform(0.5, 2.0, size=nx).tolist(),
                  "v_max": rng.uniform(0.5, 2.0, size=nx).tolist()}

    u_ref = rng.uniform(-0.2, 0.2, size=nu) if kinds["uxref"] in ("both", "u") else None
    x_ref = rng.uniform(-0.3, 0.3, size=nx) if kinds["uxref"] in ("both", "x") else None
    r: Any = None
    if kinds["refs"] == "vec":
        r = rng.uniform(-1, 1, size=ny)
    elif kinds["refs"] == "preview":
        r = rng.uniform(-1, 1, size=(int(rng.integers(1, N)), ny))   # fewer rows than N: last row held
    v: Any = None
    if kinds["v"] == "vec":
        v = rng.uniform(-0.5, 0.5, size=nv)
    elif kinds["v"] == "preview":
        v = rng.uniform(-0.5, 0.5, size=(int(rng.integers(2, N)), nv))
    u_prev = None
    if i % 2 == 0:
        u_prev = rng.uniform(-0.1, 0.1, size=nu)
        if "u" in polytopes:
            u_prev *= 0.0
    case = Case(i, A, B, C, Bv, Dv, N, Nu, Qy, Qx, Ru, Rdu, terminal, kinds, bounds, polytopes, soft,
                terminal_set, u_ref, x_ref, r, u_prev, v, resolved=(i % 2 == 1), soft_x=soft_x)
    _choose_x0(case, rng)
    return case


def _choose_x0(case: Case, rng: np.random.Generator) -> None:
    """x0 along a random direction, as large as feasibility allows (so that constraints are active), capped."""
    ref = case.reference()
    kw = dict(r=case.r, u_prev=case.u_prev, v=case.v)
    nx = case.A.shape[0]
    if ref.solve(np.zeros(nx), **kw).status != "optimal":
        raise RuntimeError(f"case {case.index} infeasible at x0 = 0; change the seed")
    d = rng.normal(size=nx)
    d *= np.sqrt(nx) / np.linalg.norm(d)
    cap = 3.0 if case.soft_x is None else 8.0  # softened states: far enough out that the hard problem fails

    def feasible(problem: Any, s: float) -> bool:
        with warnings.catch_warnings():   # near the boundary Clarabel may say "inaccurate": count as infeasible
            warnings.simplefilter("ignore")
            return bool(problem.solve(s * d, **kw).status == "optimal")

    def largest_feasible(problem: Any) -> float:
        if feasible(problem, cap):
            return cap
        lo, hi = 0.0, cap
        for _ in range(10):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if feasible(problem, mid) else (lo, mid)
        return lo

    s_max = largest_feasible(ref)
    s = s_max if s_max == cap else 0.8 * s_max
    if case.soft is not None or case.soft_x is not None:
        # a moderate violation: a little beyond where the hard output bounds stop being satisfiable
        hard = case.reference(soft=None, soft_x=None)
        s_hard = largest_feasible(hard) if feasible(hard, 0.0) else 0.0
        s = min(s, 1.15 * s_hard) if s_hard > 0 else 0.5 * s
    case.x0 = s * d
    case.problem = ref
    case.ref = ref.solve(case.x0, **kw)
    assert case.ref.status == "optimal"


@functools.lru_cache(maxsize=None)
def get_case(i: int) -> Case:
    return _generate(i)


_resolved_cache: dict[bytes, Any] = {}


def _resolved_solution(case: Case, mpc: Any) -> Any:
    mats = [np.asarray(getattr(mpc, n), float) for n in ("Qy", "Qx", "Ru", "Rdu", "P")]
    bnds = {k: tuple(np.asarray(b, float) for b in mpc.bounds[k]) for k in ("u", "du", "y", "x")}
    key = b"".join(m.tobytes() for m in mats) + b"".join(b.tobytes() for p in bnds.values() for b in p)
    key = str(case.index).encode() + key
    if key not in _resolved_cache:
        ref = case.reference(Qy=mats[0], Qx=mats[1], Ru=mats[2], Rdu=mats[3], P=mats[4], bounds=bnds)
        _resolved_cache[key] = ref.solve(case.x0, r=case.r, u_prev=case.u_prev, v=case.v)
    return _resolved_cache[key]


# ----------------------------------------------------------------------------------------------- the reference
def test_reference_double_integrator_closed_form() -> None:
    """The notes' double integrator: N=2, Qy=1 (C=[1,0]), Ru=0.1, terminal P - C'C with P=I."""
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    H = np.array([[4.2, 2.0], [2.0, 2.2]])
    F = np.array([[2.0, 0.0], [6.0, 2.0]])
    model = types.SimpleNamespace(A=A, B=B, C=C)
    for x0 in (np.array([1.0, -0.5]), np.array([-2.0, 3.0]), np.array([0.3, 0.7])):
        sol = reference_solve(model, 2, Qy=1.0, Ru=0.1, P=np.eye(2) - C.T @ C, x=x0)
        ustar = -np.linalg.solve(H, F.T @ x0)
        assert sol.status == "optimal"
        np.testing.assert_allclose(sol.U.ravel(), ustar, atol=1e-8)
        # full objective: y1^2 + y2^2 + x2'(I - C'C)x2 + 0.1 (u0^2 + u1^2)
        x1 = A @ x0 + B[:, 0] * ustar[0]
        x2 = A @ x1 + B[:, 0] * ustar[1]
        cost = x1[0] ** 2 + x2 @ x2 + 0.1 * ustar @ ustar
        assert abs(sol.cost - cost) <= 1e-8 * max(1.0, cost)
        assert abs(sol.prob_value - cost) <= 1e-8 * max(1.0, cost)


def _lstsq_reference(case: Case, x0: np.ndarray) -> tuple[np.ndarray, float]:
    """Unconstrained DESIGN.md problem by stacked least squares in the free moves (NumPy only)."""
    A, B, C = case.A, case.B, case.C
    nx, nu = B.shape
    ny = C.shape[0]
    N, Nu = case.N, case.Nu
    nv = case.nv
    Qy = np.zeros((ny, ny)) if case.Qy is None else _as_mat(case.Qy)
    Qx = np.zeros((nx, nx)) if case.Qx is None else _as_mat(case.Qx)
    Ru = np.zeros((nu, nu)) if case.Ru is None else _as_mat(case.Ru)
    Rdu = np.zeros((nu, nu)) if case.Rdu is None else _as_mat(case.Rdu)
    P = case.P_raw()
    P = np.zeros((nx, nx)) if P is None else np.asarray(P)
    u_ref = np.zeros(nu) if case.u_ref is None else case.u_ref
    x_ref = np.zeros(nx) if case.x_ref is None else case.x_ref
    u_prev = np.zeros(nu) if case.u_prev is None else case.u_prev
    R = np.asarray(case.r if case.r is not None else np.zeros(ny), float)
    R = np.tile(R, (N, 1)) if R.ndim == 1 else np.vstack([R, np.tile(R[-1], (N - len(R), 1))])[:N]
    V = np.zeros((N + 1, nv))
    if nv and case.v is not None:
        Vg = np.asarray(case.v, float)
        V = np.tile(Vg, (N + 1, 1)) if Vg.ndim == 1 else np.vstack([Vg, np.tile(Vg[-1], (N + 1 - len(Vg), 1))])
    nz = Nu * nu
    # u_k = E_k z with blocking; x_k = a_k + M_k z
    E = [np.zeros((nu, nz)) for _ in range(N)]
    for k in range(N):
        j = min(k, Nu - 1)
        E[k][:, j * nu:(j + 1) * nu] = np.eye(nu)
    a, M = [x0.copy()], [np.zeros((nx, nz))]
    for k in range(N):
        a.append(A @ a[-1] + (case.Bv @ V[k] if nv else 0.0))
        M.append(A @ M[-1] + B @ E[k])

    def root(Q: np.ndarray) -> np.ndarray:
        lam, W = np.linalg.eigh(0.5 * (Q + Q.T))
        return (W * np.sqrt(np.clip(lam, 0, None))).T

    rows, rhs = [], []
    Ly, Lx, Lu, Ldu, Lp = root(Qy), root(Qx), root(Ru), root(Rdu), root(P)
    for k in range(1, N + 1):
        yk_a = C @ a[k] + (case.Dv @ V[k] if nv else 0.0) - R[k - 1]
        rows.append(Ly @ C @ M[k]); rhs.append(-Ly @ yk_a)
        rows.append(Lx @ M[k]); rhs.append(-Lx @ a[k])
    for k in range(N):
        rows.append(Lu @ E[k]); rhs.append(Lu @ u_ref)
        Dk = E[k] - (E[k - 1] if k else 0.0)
        rows.append(Ldu @ Dk); rhs.append(Ldu @ (u_prev if k == 0 else np.zeros(nu)))
    rows.append(Lp @ M[N]); rhs.append(-Lp @ (a[N] - x_ref))
    G, h = np.vstack(rows), np.concatenate(rhs)
    z = np.linalg.lstsq(G, h, rcond=None)[0]
    cost = float(np.sum((G @ z - h) ** 2))
    return (E[0] @ z), cost


@pytest.mark.parametrize("i", range(0, N_CASES, 3))
def test_reference_unconstrained_matches_least_squares(i: int) -> None:
    """With every constraint removed, the cvxpy reference equals an independent NumPy least-squares solve."""
    case = get_case(i)
    ref = case.reference(bounds={}, polytopes={}, soft=None, terminal_set=None)
    sol = ref.solve(case.x0, r=case.r, u_prev=case.u_prev, v=case.v)
    u0, cost = _lstsq_reference(case, case.x0)
    assert sol.status == "optimal"
    assert close(sol.u0, u0, 1e-7), (sol.u0, u0)
    assert close(sol.cost, cost, 1e-8), (sol.cost, cost)


@pytest.mark.parametrize("i", range(N_CASES))
def test_reference_agrees_with_second_solver(i: int) -> None:
    """Clarabel (tight) against DAQP (active set, through cvxpy) on every battery case."""
    case = get_case(i)
    other = case.problem.solve(case.x0, r=case.r, u_prev=case.u_prev, v=case.v, solver="DAQP")
    assert other.status == "optimal"
    assert close(case.ref.u0, other.u0, 1e-7), (case.ref.u0, other.u0)
    assert close(case.ref.cost, other.cost, 1e-8), (case.ref.cost, other.cost)
    assert abs(case.ref.cost - case.ref.prob_value) <= 1e-8 * max(1.0, abs(case.ref.cost))


def test_battery_covers_every_kind_with_active_constraints() -> None:
    cases = [get_case(i) for i in range(N_CASES)]
    count: dict[str, int] = {}
    for c in cases:
        for k, v in c.kinds.items():
            count[f"{k}={v}"] = count.get(f"{k}={v}", 0) + 1
        count[f"Nu<N={c.Nu < c.N}"] = count.get(f"Nu<N={c.Nu < c.N}", 0) + 1
        count[f"nv={c.nv}"] = count.get(f"nv={c.nv}", 0) + 1
        count[f"resolved={c.resolved}"] = count.get(f"resolved={c.resolved}", 0) + 1
        rad = max(abs(np.linalg.eigvals(c.A)))
        tag = "stable" if rad < 1 - 1e-9 else ("marginal" if rad < 1 + 1e-9 else "unstable")
        count[tag] = count.get(tag, 0) + 1
    need = ["u=pair", "u=box", "u=poly", "u=pair_inf", "u=scalar", "du=pair_inf", "du=scalar", "du=pair",
            "y=pair_inf", "y=pair", "soft=rho", "soft=dict", "x=pair_inf", "x=poly", "x=box",
            "terminal_set=poly", "terminal_set=pair", "terminal=matrix", "terminal=lqr", "Qy=vec", "Qy=mat",
            "Qx=vec", "Qx=mat", "Ru=vec", "Ru=mat", "Rdu=vec", "Rdu=mat", "refs=vec", "refs=preview",
            "uxref=both", "uxref=u", "uxref=x", "v=vec", "v=preview", "Nu<N=True", "nv=1", "resolved=True",
            "resolved=False", "stable", "marginal", "unstable"]
    missing = {k: count.get(k, 0) for k in need if count.get(k, 0) < 3}
    assert not missing, f"kinds covered fewer than 3 times: {missing}"
    sizes = {(c.A.shape[0], c.B.shape[1], c.C.shape[0]) for c in cases}
    assert {s[0] for s in sizes} == {2, 3, 4, 5} and {s[1] for s in sizes} == {1, 2, 3}
    assert {s[2] for s in sizes} == {1, 2, 3}
    active = sum(c.ref.n_active > 0 for c in cases)
    u_touch = 0
    for c in cases:
        lo, hi = c.bounds.get("u", (np.full(c.B.shape[1], -np.inf), np.full(c.B.shape[1], np.inf)))
        touch = bool(np.any(np.abs(c.ref.U - lo) <= 1e-6) or np.any(np.abs(c.ref.U - hi) <= 1e-6))
        if "u" in c.polytopes:
            G, g = c.polytopes["u"]
            touch = touch or bool(np.any(np.abs(c.ref.U @ G.T - g) <= 1e-6))
        u_touch += bool(touch)
    soft_used = sum(c.ref.eps > 1e-6 for c in cases)
    assert active >= 0.6 * N_CASES, f"only {active}/{N_CASES} cases have an active constraint"
    assert u_touch >= 0.3 * N_CASES, f"only {u_touch}/{N_CASES} cases have U on an input bound"
    assert soft_used >= 2, f"only {soft_used} cases use the soft slack"


# ----------------------------------------------------------------------------------------------- LinearMPC
@pytest.mark.parametrize("combo", COMBOS, ids=COMBO_IDS)
@pytest.mark.parametrize("i", range(N_CASES), ids=[f"case{i:02d}" for i in range(N_CASES)])
def test_linear_mpc_matches_reference(i: int, combo: tuple[str, str]) -> None:
    case = get_case(i)
    mpc = case.mpc(*combo)
    sol = mpc.solve(case.x0, **case.solve_kw())
    ref = _resolved_solution(case, mpc) if case.resolved else case.ref
    info = (f"{case.describe()} combo={combo}\n recede u={sol.u!r} cost={sol.cost!r} status={sol.status}"
            f" slack={sol.slack!r}\n reference u={ref.u0!r} cost={ref.cost!r} eps={ref.eps!r}")
    assert sol.status == rc.Status.OPTIMAL, info
    assert close(sol.u, ref.u0), info
    assert abs(sol.cost - ref.cost) <= TOL * max(1.0, abs(ref.cost)), info
    assert close(sol.U, ref.U, 1e-5), info
    if case.soft is not None or case.soft_x is not None:
        assert abs(sol.slack - ref.eps) <= 1e-5 * max(1.0, ref.eps), info


@pytest.mark.parametrize("combo", COMBOS, ids=COMBO_IDS)
@pytest.mark.parametrize("i", SOFT_X_CASES, ids=[f"case{i:02d}" for i in SOFT_X_CASES])
def test_soft_state_constraints_match_reference(i: int, combo: tuple[str, str]) -> None:
    """Softened state bounds and state polytopes (the polytope rows relaxed by eps) against the reference."""
    test_linear_mpc_matches_reference(i, combo)


def test_soft_state_cases_use_the_slack_on_polytope_rows() -> None:
    """The soft-state battery is not vacuous: the slack is in use and relaxed polytope rows are active."""
    cases = [get_case(i) for i in SOFT_X_CASES]
    assert sum(c.kinds["x"] == "poly" for c in cases) >= 4
    on_poly = 0
    for c in cases:
        if c.kinds["x"] != "poly" or c.ref.eps <= 1e-6:
            continue
        G, g = c.polytopes["x"]
        rows = c.ref.X[1:] @ G.T
        # a row of Gx x <= gx + eps is at its relaxed limit, beyond the hard one
        if np.any(np.abs(rows - (g + c.ref.eps)) <= 1e-6 * max(1.0, float(np.abs(g).max()))):
            on_poly += 1
    assert on_poly >= 2, f"only {on_poly} soft-state cases have a relaxed polytope row active"


@pytest.mark.parametrize("i", range(N_CASES), ids=[f"case{i:02d}" for i in range(N_CASES)])
def test_resolved_weights_and_bounds(i: int) -> None:
    """mpc.Qy/Qx/Ru/Rdu/P/bounds equal the raw data (terminal "lqr" as P_dare - Qt from SciPy's DARE)."""
    case = get_case(i)
    mpc = case.mpc("condensed", "daqp")
    nx, nu, ny = case.A.shape[0], case.B.shape[1], case.C.shape[0]
    for name, raw, n in (("Qy", case.Qy, ny), ("Qx", case.Qx, nx), ("Ru", case.Ru, nu), ("Rdu", case.Rdu, nu),
                         ("P", case.P_raw(), nx)):
        want = np.zeros((n, n)) if raw is None else _as_mat(raw)
        np.testing.assert_allclose(np.asarray(getattr(mpc, name)), want, atol=1e-9, rtol=1e-9, err_msg=name)
    for key, n in (("u", nu), ("du", nu), ("y", ny), ("x", nx)):
        lo, hi = case.bounds.get(key, (np.full(n, -np.inf), np.full(n, np.inf)))
        if case.kinds.get(key) == "poly":
            continue
        np.testing.assert_array_equal(np.asarray(mpc.bounds[key][0]), lo, err_msg=key)
        np.testing.assert_array_equal(np.asarray(mpc.bounds[key][1]), hi, err_msg=key)


# ----------------------------------------------------------------------------------------------- LQR equivalence
def _lqr_plant(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    nx, nu, ny = 3 + seed % 2, 1 + seed % 2, 2
    A = _plant_A(rng, nx, 1.05)
    B = rng.normal(size=(nx, nu))
    C = rng.normal(size=(ny, nx))
    return A, B, C, rng.uniform(0.5, 2.0, ny), rng.uniform(0.0, 0.3, nx), _psd(rng, nu, 0.1, 1.0)


@pytest.mark.parametrize("combo", COMBOS, ids=COMBO_IDS)
@pytest.mark.parametrize("N", [1, 3, 10])
@pytest.mark.parametrize("seed", [1, 2])
def test_unconstrained_lqr_terminal_is_lqr(seed: int, N: int, combo: tuple[str, str]) -> None:
    A, B, C, qy, qx, Ru = _lqr_plant(seed)
    Qt = np.diag(qx) + C.T @ np.diag(qy) @ C
    K, _ = rc.dlqr(A, B, Qt, Ru)
    Pd = scipy.linalg.solve_discrete_are(A, B, Qt, Ru)
    K_scipy = -np.linalg.solve(Ru + B.T @ Pd @ B, B.T @ Pd @ A)
    np.testing.assert_allclose(K, K_scipy, atol=1e-8)
    mpc = rc.LinearMPC(rc.LinearSystem(A, B, C, dt=0.1), N, control_horizon=N,
                       weights=rc.Weights(y=qy, x=qx, u=Ru, terminal="lqr"), formulation=combo[0], solver=combo[1])
    np.testing.assert_allclose(mpc.P, Pd - Qt, atol=1e-8)
    rng = np.random.default_rng(100 + seed)
    for _ in range(3):
        x = rng.normal(size=A.shape[0])
        sol = mpc.solve(x)
        assert sol.status == rc.Status.OPTIMAL
        assert close(sol.u, K_scipy @ x), (sol.u, K_scipy @ x)
        assert close(mpc(x), K_scipy @ x)
        # and the optimal cost is the LQR value without its k = 0 stage: x'(P_dare - Qt)x
        want = x @ (Pd - Qt) @ x
        assert abs(sol.cost - want) <= TOL * max(1.0, want), (sol.cost, want)


# ----------------------------------------------------------------------------------------------- infeasibility
_DI_A = np.array([[1.0, 1.0], [0.0, 1.0]])
_DI_B = np.array([[0.5], [1.0]])
_DI_C = np.array([[1.0, 0.0]])
_X_GOOD = np.array([0.0, 0.1])
_X_BAD = np.array([0.0, 5.0])     # position after one step >= 4.95 whatever |u| <= 0.1


def _di_mpc(kind: str, combo: tuple[str, str], **kw: Any) -> Any:
    cons = {"x": rc.Constraints(u=(-0.1, 0.1), x=([-1.0, -np.inf], [1.0, np.inf])),
            "y": rc.Constraints(u=(-0.1, 0.1), y=(-1.0, 1.0))}[kind]
    return rc.LinearMPC(rc.LinearSystem(_DI_A, _DI_B, _DI_C, dt=1.0), 5, weights=rc.Weights(y=1.0, u=0.1),
                        constraints=cons, formulation=combo[0], solver=combo[1], **kw)


@pytest.mark.parametrize("combo", COMBOS, ids=COMBO_IDS)
@pytest.mark.parametrize("kind", ["x", "y"])
def test_infeasible_status_and_raise(kind: str, combo: tuple[str, str]) -> None:
    model = types.SimpleNamespace(A=_DI_A, B=_DI_B, C=_DI_C)
    bounds = {"u": (-0.1, 0.1), kind: ([-1.0, -np.inf], [1.0, np.inf]) if kind == "x" else (-1.0, 1.0)}
    assert reference_solve(model, 5, Qy=1.0, Ru=0.1, bounds=bounds, x=_X_BAD).status == "infeasible"
    mpc = _di_mpc(kind, combo)
    sol = mpc.solve(_X_BAD)
    assert sol.status == rc.Status.INFEASIBLE, (sol.status, sol.message)
    assert not sol.ok and not sol.usable
    assert np.all(np.isnan(sol.u))
    with pytest.raises(rc.errors.InfeasibleError):
        mpc(_X_BAD)
    good = mpc.solve(_X_GOOD)          # the same controller still solves feasible problems
    assert good.status == rc.Status.OPTIMAL


@pytest.mark.parametrize("combo", COMBOS, ids=COMBO_IDS)
def test_fallback_uses_shifted_previous_plan(combo: tuple[str, str]) -> None:
    plan = _di_mpc("x", combo).solve(_X_GOOD)
    assert plan.status == rc.Status.OPTIMAL
    ref = reference_solve(types.SimpleNamespace(A=_DI_A, B=_DI_B, C=_DI_C), 5, Qy=1.0, Ru=0.1,
                          bounds={"u": (-0.1, 0.1), "x": ([-1.0, -np.inf], [1.0, np.inf])}, x=_X_GOOD)
    assert close(plan.U, ref.U), (plan.U, ref.U)

    mpc = _di_mpc("x", combo, on_failure="fallback")
    first = mpc.solve(_X_GOOD)
    assert first.status == rc.Status.OPTIMAL
    sol = mpc.solve(_X_BAD)
    assert sol.status == rc.Status.FALLBACK, (sol.status, sol.message)
    assert sol.cause == rc.Status.INFEASIBLE
    assert sol.usable and not sol.ok
    np.testing.assert_allclose(sol.u, first.U[1], atol=1e-12)
    assert np.all(sol.u >= -0.1 - 1e-9) and np.all(sol.u <= 0.1 + 1e-9)

    mpc2 = _di_mpc("x", combo, on_failure="fallback")
    mpc2(_X_GOOD)
    u = mpc2(_X_BAD)                   # the call path applies the fallback instead of raising
    np.testing.assert_allclose(u, first.U[1], atol=1e-9)
    assert np.all(u >= -0.1 - 1e-9) and np.all(u <= 0.1 + 1e-9)
