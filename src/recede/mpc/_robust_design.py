"""What the robust MPC controllers share: checked sets and gains, nominal predictions, certificates.

Every robust controller here is for ``x+ = A x + B u + w`` with ``w`` in a bounded set W, constraints
``x in X`` (from ``Constraints(x=, y=)``, output rows mapped through C) and ``u in U``. Its nominal cost is

    sum_{k=0..N-1} xbar_k' Qt xbar_k + ubar_k' R ubar_k  +  xbar_N' (Qt + P) xbar_N

with ``Qt = Qx + C' Qy C`` and ``P`` the terminal weight (``"lqr"``: ``P_dare - Qt``, so that the weight on
``xbar_N`` is the DARE solution, as in DESIGN.md). The ``k = 0`` term matters only where ``xbar_0`` is a
decision variable (tube MPC).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._validate import as_int, as_matrix, describe
from ..control import dare, dlqr
from ..errors import DimensionError, InvalidParameterError, RecedeWarning
from ..qp import ParametricQP, Status, solve_lp
from ..sets import Box, Polytope, Zonotope, is_invariant, maximal_invariant_set
from ..systems import LinearSystem, as_linear_system
from ._constraints import ResolvedConstraints
from ._design import checked_design
from ._formulation import Expression, ParameterLayout, QPBuilder
from ._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["RobustSetup", "resolve_robust", "Check", "CERTIFICATE_RTOL", "RobustCertificate", "tighten", "nominal_expressions",
           "state_layout", "check_disturbance", "check_gain", "linear_image", "nonempty", "invariant_set",
           "admissible", "rollout"]

_TOL = 1e-9
# Certificate margins are LP values (HiGHS support functions) compared with the sets' right-hand sides: each is
# good to HiGHS's feasibility tolerance (1e-7) relative to the numbers compared. A check holds when
# margin >= -CERTIFICATE_RTOL * (1 + |b_i| + sum of the |support values| on that row), its scale.
CERTIFICATE_RTOL = 1e-7


@dataclass(frozen=True, eq=False)
class RobustSetup:
    """A robust design's checked data: model matrices, sets (as Polytopes), weights, gain, horizon."""

    __slots__ = ("model", "A", "B", "C", "W", "X", "U", "Qt", "R", "P_total", "K", "horizon", "resolved",
                 "terminal_set")
    model: LinearSystem
    A: FloatArray
    B: FloatArray
    C: FloatArray
    W: Any                      # the disturbance set as given (Polytope, Box or Zonotope)
    X: Polytope                 # state constraint set, output rows mapped through C
    U: Polytope                 # input constraint set
    Qt: FloatArray              # Qx + C' Qy C
    R: FloatArray
    P_total: FloatArray         # weight on xbar_N: Qt + P
    K: FloatArray               # feedback gain, u = K x
    horizon: int
    resolved: ResolvedConstraints
    terminal_set: Polytope | None   # given by the user, or None (computed by the controller)

    @property
    def A_K(self) -> FloatArray:
        """The closed-loop matrix ``A + B K``."""
        return np.asarray(self.A + self.B @ self.K)


def check_disturbance(W: Any, n: int, owner: str, name: str = "disturbance", *, interior: bool) -> Any:
    """Check that W is a bounded, non-empty set of dimension n containing the origin (in its interior).

    A Zonotope is checked through its halfspace form (disturbance sets have few generators).
    """
    if not isinstance(W, (Polytope, Zonotope)):
        raise InvalidParameterError(
            f"The '{name}' parameter of {owner} must be a Polytope, Box or Zonotope (the set w lies in); "
            f"got {describe(W)}.")
    if W.dim != n:
        raise DimensionError(f"The '{name}' set of {owner} has dimension {W.dim}; the model has nx={n}.")
    poly = W if isinstance(W, Polytope) else W.to_polytope()
    if poly.is_empty():
        raise InvalidParameterError(f"The '{name}' set of {owner} is empty.")
    if not poly.is_bounded():
        raise InvalidParameterError(f"The '{name}' set of {owner} must be bounded; it is unbounded.")
    norms = np.linalg.norm(poly.A, axis=1)
    # the distance from w = 0 to the nearest face (negative outside): b_i / |a_i|
    worst = float(np.min(poly.b / np.where(norms > 0, norms, 1.0))) if poly.n_constraints else np.inf
    if worst < -_TOL:
        raise InvalidParameterError(
            f"The '{name}' set of {owner} must contain the origin (w = 0); its nearest face is violated "
            f"by {-worst:.3g} at w = 0.")
    if interior and worst <= _TOL:
        raise InvalidParameterError(
            f"The '{name}' set of {owner} must contain the origin in its interior (full-dimensional), as "
            "the minimal robust invariant set approximation needs; inflate it slightly (e.g. add a small "
            "Box) if some states are not disturbed.")
    return W


def check_gain(K: Any, A: FloatArray, B: FloatArray, owner: str, name: str = "K") -> FloatArray:
    """Check that ``u = K x`` stabilises ``(A, B)``: spectral radius of ``A + B K`` below 1."""
    nx, nu = B.shape
    K_ = as_matrix(K, name, owner=owner, shape=(nu, nx), labels=("nu", "nx"))
    rho = float(np.max(np.abs(np.linalg.eigvals(A + B @ K_))))
    if rho >= 1.0 - 1e-9:
        raise InvalidParameterError(
            f"The '{name}' parameter of {owner} must stabilise the model (spectral radius of A + B K below 1, "
            f"with u = K x); got spectral radius {rho:.6g}. The sign convention is u = K x, so the LQR gain "
            "of rc.dlqr works as it is.")
    return K_


def _constraint_sets(cons: ResolvedConstraints, C: FloatArray, owner: str) -> tuple[Polytope, Polytope]:
    nx, nu = C.shape[1], cons.bounds["u"][0].shape[0]
    rows: list[FloatArray] = []
    rhs: list[FloatArray] = []
    for name, M in (("x", np.eye(nx)), ("y", C)):
        lo, hi = cons.bounds[name]
        up, down = np.isfinite(hi), np.isfinite(lo)
        rows += [M[up], -M[down]]
        rhs += [hi[up], -lo[down]]
        if name in cons.polytopes:
            rows.append(cons.polytopes[name].A @ M)
            rhs.append(np.asarray(cons.polytopes[name].b))
    X = Polytope(np.vstack(rows), np.concatenate(rhs)) if sum(r.shape[0] for r in rows) else \
        Polytope(np.zeros((0, nx)), np.zeros(0))
    lo, hi = cons.bounds["u"]
    up, down = np.isfinite(hi), np.isfinite(lo)
    u_rows = [np.eye(nu)[up], -np.eye(nu)[down]]
    u_rhs = [hi[up], -lo[down]]
    if "u" in cons.polytopes:
        u_rows.append(cons.polytopes["u"].A)
        u_rhs.append(np.asarray(cons.polytopes["u"].b))
    U = Polytope(np.vstack(u_rows), np.concatenate(u_rhs))
    for label, S in (("state/output (Constraints x=, y=)", X), ("input (Constraints u=)", U)):
        if S.n_constraints and S.is_empty():
            raise InvalidParameterError(f"The {label} constraints of {owner} are empty.")
        if S.n_constraints and float(np.min(S.b)) < 0.0:
            raise InvalidParameterError(
                f"The {label} constraint set of {owner} must contain the origin (the robust designs regulate "
                f"to x = 0, u = 0); a row is violated by {-float(np.min(S.b)):.3g} there.")
    return X, U


def resolve_robust(owner: str, model: Any, disturbance: Any, horizon: Any, weights: Any, constraints: Any,
                   K: Any, *, interior: bool, check: Callable[[Any, int, str], Any] | None = None) -> RobustSetup:
    """Check a robust design's arguments and resolve them (see the module docstring for the cost).

    ``check(disturbance, nx, owner)`` replaces the bounded-set check (stochastic MPC passes a distribution)."""
    model = as_linear_system(model, "model", owner)
    if np.any(model.D != 0) or model.nv:
        raise InvalidParameterError(
            f"The 'model' of {owner} must have no direct feedthrough and no measured disturbance (D = 0, nv = 0); "
            f"got max |D| = {float(np.abs(model.D).max()) if model.D.size else 0.0:g}, nv = {model.nv}.")
    nx, nu, ny = model.nx, model.nu, model.ny
    N = as_int(horizon, "horizon", owner=owner, minimum=1)
    W = check_disturbance(disturbance, nx, owner, interior=interior) if check is None else \
        check(disturbance, nx, owner)
    weights, constraints = checked_design(weights, constraints, owner,
                                          Weights(x=np.ones(nx), u=np.ones(nu), terminal="lqr"))
    if weights.du is not None:
        raise InvalidParameterError(f"Weights.du has no meaning in {owner}: its nominal cost weighs x and u only.")
    if constraints.soft:
        raise InvalidParameterError(
            f"{owner} enforces its constraints robustly (hard); Constraints.soft is not supported. Use LinearMPC "
            "for softened constraints.")
    if constraints.du is not None:
        raise InvalidParameterError(f"Constraints.du is not supported by {owner} (its tightening covers x and u).")
    terminal = constraints.terminal_set
    if isinstance(terminal, str):
        raise InvalidParameterError(
            f"Constraints.terminal_set='mpi' is for LinearMPC; {owner} computes its own (robust) terminal set "
            "when terminal_set is None, or takes a Polytope.")
    if terminal is not None and terminal.dim != nx:
        raise DimensionError(f"Constraints.terminal_set of {owner} has dimension {terminal.dim}; nx={nx}.")
    resolved = constraints.resolve({"u": nu, "du": nu, "y": ny, "x": nx}, owner)
    X, U = _constraint_sets(resolved, model.C, owner)

    Qy, Qx, R, _, P_given = weights.resolve(nx, nu, ny, owner=owner)
    Qt = Qx + model.C.T @ Qy @ model.C
    r_min = float(np.linalg.eigvalsh(R).min())
    if r_min <= 1e-12 * max(1.0, float(np.abs(R).max())):
        raise InvalidParameterError(
            f"Weights.u of {owner} must be positive definite (the nominal QP and the LQR gain need it); got "
            f"min eigenvalue {r_min:.3g}.")
    P_total = dare(model.A, model.B, Qt, R) if isinstance(P_given, str) else Qt + P_given
    P_total = 0.5 * (P_total + P_total.T)
    K_ = dlqr(model.A, model.B, Qt, R)[0] if K is None else check_gain(K, model.A, model.B, owner)
    return RobustSetup(model, model.A, model.B, model.C, W, X, U, Qt, R, P_total, K_, N, resolved,
                       terminal)


def tighten(S: Polytope, E: Any, M: FloatArray | None = None) -> Polytope:
    """The Pontryagin difference ``S - M E`` (``Polytope.pontryagin_difference``: rows ``a' x <= b - h_E(M' a)``)."""
    return S.pontryagin_difference(E, through=M)


def nonempty(S: Polytope, what: str, owner: str) -> Polytope:
    """Raise, naming the set, when a tightened set is empty or lost the origin."""
    if S.n_constraints and (S.is_empty() or float(np.min(S.b)) < -_TOL):
        detail = "is empty" if S.is_empty() else f"excludes the origin (by {-float(np.min(S.b)):.3g})"
        raise InvalidParameterError(
            f"The {what} of {owner} {detail}: the disturbance set is too large for these constraints (shrink "
            "the 'disturbance' set, relax the constraints, or choose another K).")
    return S


def invariant_set(A_cl: FloatArray, X: Polytope, W: Any, what: str, owner: str) -> Polytope:
    """The maximal (robust) positively invariant set inside X, or an error naming ``what`` when it is empty."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecedeWarning)  # the empty set is reported below, naming the set
        S = maximal_invariant_set(A_cl, X, W)
    return nonempty(S, what, owner)


def admissible(X: Polytope, U: Polytope, K: FloatArray) -> Polytope:
    """``{x in X : K x in U}``: where the terminal law ``u = K x`` meets the (tightened) constraints."""
    return Polytope(np.vstack([X.A, U.A @ K]), np.concatenate([X.b, U.b]))


def rollout(setup: RobustSetup, x0: FloatArray, Ubar: FloatArray) -> FloatArray:
    """The nominal states ``xbar_0..xbar_N`` of ``xbar+ = A xbar + B ubar`` from ``x0``, shape (N+1, nx)."""
    Xbar = np.empty((Ubar.shape[0] + 1, setup.A.shape[0]))
    Xbar[0] = x0
    for k in range(Ubar.shape[0]):
        Xbar[k + 1] = setup.A @ Xbar[k] + setup.B @ Ubar[k]
    return Xbar


def linear_image(W: Any, M: FloatArray) -> Any:
    """``M W`` as a set whose support is exact (a Zonotope for a Box or a Zonotope; a Polytope otherwise)."""
    if isinstance(W, Box):
        return M @ Zonotope.from_box(W)
    return M @ W


def state_layout(nx: int) -> ParameterLayout:
    """The parameter layout ``theta = x`` (so that ``recede.sets.feasible_set`` can project the QP)."""
    return ParameterLayout(slice(0, nx), None, None, None, nx)


def nominal_expressions(A: FloatArray, B: FloatArray, N: int, nz: int, u_start: int,
                        x0: tuple[Any, FloatArray]) -> list[Expression]:
    """``xbar_0..xbar_N`` as affine expressions in ``(z, theta)``; ``ubar_k`` is ``z[u_start + k nu + :nu]``.

    ``x0 = (S0, T0)`` gives ``xbar_0 = S0 z + T0 theta``.
    """
    nx, nu = B.shape
    S0, T0 = x0
    X = [Expression(np.asarray(S0, dtype=np.float64), np.asarray(T0, dtype=np.float64), np.zeros(nx))]
    for k in range(N):
        Su = np.zeros((nx, nz))
        Su[:, u_start + k * nu: u_start + (k + 1) * nu] = B
        X.append(Expression(A @ X[-1].S + Su, A @ X[-1].T, np.zeros(nx)))
    return X


def add_polytope(builder: QPBuilder, S: Polytope, e: Expression) -> None:
    """Add the rows ``S.A e <= S.b`` of an affine expression ``e``."""
    if S.n_constraints == 0:
        return
    row = Expression(S.A @ e.S, S.A @ e.T, S.A @ e.c)
    builder.bound(row, np.full(S.n_constraints, -np.inf), np.asarray(S.b, dtype=np.float64))


def nominal_qp(setup: RobustSetup, nz: int, u_start: int, X: Sequence[Expression],
               state_sets: Sequence[Polytope], input_sets: Sequence[Polytope], terminal: Polytope,
               extra: Callable[[QPBuilder], None] | None = None, bounds: FloatArray | None = None) -> ParametricQP:
    """The condensed nominal QP: the module docstring's cost, ``xbar_k in state_sets[k]`` (k < N),
    ``ubar_k in input_sets[k]``, ``xbar_N in terminal``, plus the rows ``extra`` adds and the simple
    bounds ``-bounds <= z <= bounds`` (none by default)."""
    nx, nu = setup.B.shape
    N = setup.horizon
    b = QPBuilder(nz, nx, False)
    for k in range(N):
        b.cost(X[k], setup.Qt)
        Su = np.zeros((nu, nz))
        Su[:, u_start + k * nu: u_start + (k + 1) * nu] = np.eye(nu)
        u_k = Expression(Su, np.zeros((nu, nx)), np.zeros(nu))
        b.cost(u_k, setup.R)
        add_polytope(b, state_sets[k], X[k])
        add_polytope(b, input_sets[k], u_k)
    b.cost(X[N], setup.P_total)
    add_polytope(b, terminal, X[N])
    if extra is not None:
        extra(b)
    ub = np.full(nz, np.inf) if bounds is None else bounds
    return b.finish(-ub, ub)


@dataclass(frozen=True)
class Check:
    """One checked condition: ``ok`` when ``margin >= -tolerance`` (``margin`` is the smallest slack over its
    rows, in the units of the sets; ``tolerance`` is the allowance for the round-off of the LPs behind it,
    scaled to the data of the tightest row; see ``CERTIFICATE_RTOL``)."""

    name: str
    ok: bool
    margin: float
    detail: str
    tolerance: float = 0.0


@dataclass(frozen=True)
class RobustCertificate:
    """What a robust controller's ``certificate()`` checked, by LPs: ``ok`` when every check holds."""

    controller: str
    checks: tuple[Check, ...]

    @property
    def ok(self) -> bool:
        """True when every check holds."""
        return all(c.ok for c in self.checks)

    @property
    def worst(self) -> float:
        """The smallest margin over all checks."""
        return min((c.margin for c in self.checks), default=float("inf"))

    def __repr__(self) -> str:
        lines = [f"RobustCertificate({self.controller}: {'ok' if self.ok else 'FAILED'}, worst margin "
                 f"{self.worst:.3g})"]
        lines += [f"  [{'ok' if c.ok else 'FAIL'}] {c.name}: margin {c.margin:.3g} (tolerance {c.tolerance:.1e}; "
                  f"{c.detail})" for c in self.checks]
        return "\n".join(lines)


def inclusion_check(name: str, parts: Sequence[Any], outer: Polytope) -> Check:
    """A Minkowski sum inside ``outer``, by support functions: each part is a set S or a pair ``(S, M)`` meaning
    ``M S``; the check is ``sum h_S(M' a_i) <= b_i`` for every row of outer (margins: ``b_i`` minus the sum;
    exact, one LP or a closed form per set and row)."""
    if outer.n_constraints == 0:
        return Check(name, True, float("inf"), "no rows to check")
    total = np.zeros(outer.n_constraints)
    scale = 1.0 + np.abs(outer.b)
    for part in parts:
        S, M = part if isinstance(part, tuple) else (part, None)
        h = np.atleast_1d(S.support(outer.A if M is None else outer.A @ M))
        total += h
        scale = scale + np.abs(h)
    margins = outer.b - total
    tolerances = CERTIFICATE_RTOL * scale
    i = int(np.argmin(margins + tolerances))  # the row closest to failing, relative to its own allowance
    ok = bool(np.all(margins >= -tolerances))
    return Check(name, ok, float(np.min(margins)), f"support of a sum of {len(parts)} set(s) against "
                 f"{outer.n_constraints} rows", float(tolerances[i]))


def invariance_check(name: str, S: Polytope, A_cl: FloatArray, W: Any = None, U: Polytope | None = None,
                     K: FloatArray | None = None) -> Check:
    """``A_cl S (+ W)`` inside S and ``K S`` inside U, by LPs (``recede.sets.is_invariant``)."""
    scale = 1.0 + float(np.abs(S.b).max(initial=0.0))
    if U is not None:
        scale = max(scale, 1.0 + float(np.abs(U.b).max(initial=0.0)))
    tol = CERTIFICATE_RTOL * scale
    cert = is_invariant(S, A_cl, W, U, K, tol=tol)
    return Check(name, cert.ok, cert.worst, cert.checked, tol)


def zonotope_rpi_check(name: str, E: Zonotope, A_cl: FloatArray, W: Any) -> Check:
    """``A_cl E + W`` inside E, by the zonotope containment LP of Sadraddini and Tedrake (2019).

    ``Z1 = (c1, G1)`` is inside ``Z2 = (c2, G2)`` when some ``Gamma``, ``beta`` have ``G2 Gamma = G1``,
    ``G2 beta = c1 - c2`` and every row sum of ``|[Gamma, beta]|`` at most 1 (a sufficient condition). Here
    ``Z1 = (A_cl c_E + c_W, [A_cl G_E, G_W])`` and ``Z2 = E``; one HiGHS LP minimises the largest row sum
    ``t`` (``|.|`` through ``Gamma = Gamma+ - Gamma-`` with both parts nonnegative) and the margin is
    ``1 - t``. The data are divided by the largest ``|G_E|`` entry first (``Gamma`` and ``beta`` are
    unchanged), so the equality residual, checked and reported, is relative to E's generators.

    When E has the generator structure of ``minimal_invariant_set``'s zonotope (``scale (W + A_cl W + ... +
    A_cl^{s-1} W)``) a certificate is first written down directly (block i of the image onto block i + 1 of
    E, the last block onto the first by least squares, the centre by least squares); when it holds, no LP is
    needed (the LP over hundreds of generators takes minutes: 2 q^2 unknowns)."""
    Wz = Zonotope.from_box(W) if isinstance(W, Box) else W
    if not isinstance(Wz, Zonotope):
        return Check(name, False, float("-inf"), "W is not a Box or Zonotope")
    G2 = np.asarray(E.generators, dtype=np.float64)
    n, q = G2.shape
    size = max(float(np.abs(G2).max(initial=0.0)), np.finfo(np.float64).tiny)
    direct = _structured_containment(E, A_cl, Wz, size)
    if direct is not None:
        t, residual = direct
        tol = CERTIFICATE_RTOL * (1.0 + t)
        if residual <= tol and 1.0 - t >= -tol:
            return Check(name, True, 1.0 - t, f"zonotope containment by E's generator structure, {q} generators, "
                                              f"residual {residual:.1e}", tol)
    # right-hand side [G1, c1 - c2] of G2 [Gamma, beta] = ..., one column per generator of Z1 and the centre
    M = np.column_stack([A_cl @ G2, np.asarray(Wz.generators), A_cl @ E.center + Wz.center - E.center]) / size
    cols = M.shape[1]
    # unknowns Y = [Gamma, beta] (q x cols) by rows as y+ - y- (y+, y- >= 0), then t: G2 Y = M, |Y| 1 <= t
    G = sp.kron(sp.csr_array(G2 / size), sp.eye_array(cols), format="csr")
    R = sp.kron(sp.eye_array(q), sp.csr_array(np.ones((1, cols))), format="csr")
    A_eq = sp.hstack([G, -G, sp.csr_array((n * cols, 1))], format="csr")
    A_ub = sp.hstack([R, R, sp.csr_array(-np.ones((q, 1)))], format="csr")
    nv = 2 * q * cols
    cost = np.zeros(nv + 1)
    cost[-1] = 1.0
    lo = np.concatenate([np.zeros(nv), [-np.inf]])
    res = solve_lp(cost, A_ub, np.zeros(q), (lo, np.inf), A_eq, M.reshape(-1))
    if res.status is not Status.OPTIMAL:
        return Check(name, False, float("-inf"), f"zonotope containment LP over {q} generators: "
                                                 f"{res.status.name}", 0.0)
    Y = (res.x[:q * cols] - res.x[q * cols:nv]).reshape(q, cols)
    t = float(np.abs(Y).sum(axis=1).max(initial=0.0))
    residual = float(np.abs(G2 @ Y / size - M).max(initial=0.0))
    margin = 1.0 - t
    # an LP value compared with 1 and equality rows of order 1: HiGHS's feasibility tolerance, relative
    tol = CERTIFICATE_RTOL * (1.0 + t)
    ok = residual <= tol and margin >= -tol
    return Check(name, ok, margin, f"zonotope containment LP, {q} generators, residual {residual:.1e}", tol)


def _structured_containment(E: Zonotope, A_cl: FloatArray, Wz: Zonotope, size: float) -> tuple[float, float] | None:
    """``(t, residual)`` of the direct containment certificate of ``A_cl E + W`` in ``E`` when
    ``E = c + scale [G_W, A_cl G_W, ..., A_cl^{s-1} G_W]`` (None otherwise): ``Gamma`` maps block i of
    ``A_cl G_E`` onto block i + 1 of E, the last one onto the first by least squares, ``G_W`` onto the first
    block divided by scale, ``beta`` solves the centre by least squares; ``t`` is the largest row sum of
    ``|[Gamma, beta]|`` and the residual (relative to ``size``, the largest ``|G_E|``) that of the equalities."""
    G, GE = np.asarray(Wz.generators, dtype=np.float64), np.asarray(E.generators, dtype=np.float64)
    k = G.shape[1]
    if k == 0 or GE.shape[1] % k or not np.any(G):
        return None
    s = GE.shape[1] // k
    blocks = [GE[:, i * k:(i + 1) * k] for i in range(s)]
    scale = float(np.sum(blocks[0] * G) / np.sum(G * G))
    if not scale > 0.0:
        return None
    residual = float(np.abs(blocks[0] - scale * G).max())
    for i in range(s - 1):
        residual = max(residual, float(np.abs(A_cl @ blocks[i] - blocks[i + 1]).max()))
    if residual > 1e-6 * size:  # not that structure: leave it to the LP
        return None
    Lam, *_ = np.linalg.lstsq(blocks[0], A_cl @ blocks[-1], rcond=None)
    residual = max(residual, float(np.abs(blocks[0] @ Lam - A_cl @ blocks[-1]).max()))
    centre_gap = np.asarray(A_cl @ E.center + Wz.center - E.center, dtype=np.float64)
    beta, *_ = np.linalg.lstsq(GE, centre_gap, rcond=None)
    residual = max(residual, float(np.abs(GE @ beta - centre_gap).max()))
    rows = np.ones(GE.shape[1])
    rows[:k] = np.abs(Lam).sum(axis=1) + 1.0 / scale
    rows += np.abs(beta)
    return float(rows.max()), residual / size
