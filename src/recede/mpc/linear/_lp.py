"""LPMPC: DESIGN.md's linear MPC problem with 1-norm, inf-norm and convex PWA costs, compiled once into an LP.

The prediction (``transcribe(problem, "condensed")``), the constraint rows, the parameter vector
theta and the fallback policy are LinearMPC's own; only the objective differs. Each quadratic term
``e' W e`` becomes ``||W e||_p`` stage by stage, written with epigraph slacks (the notes' "Linear MPC
based on LP"): for ``p = inf`` one slack ``t`` per stage and term with ``-t <= (W e)_i <= t``, for
``p = 1`` one slack per row. A convex PWA cost ``max_j (F_j e + g_j)`` on a term adds one free slack
per stage with ``F e + g <= t`` (the notes' "Convex PWA optimization problems and LP"). The LP::

    min_{z, t}  1' t + rho * eps
    s.t.        G [z; t] <= b0 + B_theta theta,   lb <= z <= ub,   t_norm >= 0

has a constant objective and a right-hand side affine in theta, so a solve only changes ``b_ub``
and HiGHS warm-starts from the previous basis (dual simplex). Its recession cone ``{d : G d <= 0, ...}``
does not depend on theta, so whether the LP is unbounded (wherever it is feasible) is decided once, at
construction, by one LP over that cone.
"""

from __future__ import annotations

import dataclasses
import difflib
import time
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, Controller, CostTerms, Step
from ..._validate import describe
from ...errors import DimensionError, InvalidParameterError
from ...qp import LinearProgram, Status
from ...sets import Polytope
from ...systems import LinearSystem, as_linear_system
from .._constraints import Constraints
from .._design import DesignedController, LinearDesign, resolve_design
from .._epigraph import EpigraphBuilder
from .._formulation import Expression, ParameterLayout, Problem, transcribe
from .._lp_costs import TERMS, NormWeights, PWACost
from .._weights import StageWeights, Weights

FloatArray = NDArray[np.float64]

__all__ = ["LPMPC"]

_OWNER = "LPMPC"


class LPMPC(DesignedController):
    """Linear MPC with 1-norm, inf-norm and convex PWA stage costs, solved as one LP per step (HiGHS, dual simplex).

    The plant, horizon, move blocking and every constraint are those of :class:`LinearMPC`
    (DESIGN.md's linear MPC problem); only the cost differs: each quadratic term ``e' W e`` is
    replaced by the norm ``||W e||_p``, summed stage by stage, and convex piecewise-affine costs
    ``max_j (F_j e + g_j)`` may be added per term.

    Parameters
    ----------
    model : LinearSystem
        Prediction model (``D`` must be zero); measured disturbances ``v`` are supported.
    horizon : int
        Prediction horizon N >= 1.
    norm : {"inf", 1}
        The norm p of every weighted term: ``"inf"`` (``max_i |(W e)_i|``, one slack per stage and term)
        or ``1`` (``sum_i |(W e)_i|``, one slack per row).
    control_horizon : int, optional
        Number of free moves Nu (1 <= Nu <= N; default N); ``u_k = u_{Nu-1}`` for k >= Nu.
    weights : Weights or NormWeights, optional
        The matrices W, used INSIDE the norm: ``Weights(y=Qy)`` gives ``||Qy (y_k - r_k)||_p``, not
        ``||.||`` of a square root. A vector is ``diag(vector)``, a scalar ``s * I``. Terms: ``y``
        (k = 1..N), ``x`` (k = 1..N), ``u`` on ``u_k - u_ref`` and ``du`` (k = 0..N-1), ``terminal``
        ``P`` on ``x_N - x_ref``. A :class:`Weights` matrix is square, symmetric and PSD; a
        :class:`NormWeights` matrix is any real (m, n) matrix (``NormWeights(y=W)`` with W of shape
        (m, ny)). ``terminal="lqr"`` is rejected (it is a quadratic construction).
    costs : mapping, optional
        Convex piecewise-affine stage costs by term, ``{"y" | "x" | "u" | "du" | "terminal": PWACost(F, g)}``:
        ``max_j (F_j e_k + g_j)`` on the term's e at every stage of that term (as listed under ``weights``),
        added to the norm terms. F has the term's size as columns (ny, nx or nu).
    constraints : Constraints, optional
        Bounds, polytopes, soft outputs/states and a terminal set, exactly as in LinearMPC. The soft
        slack is penalised linearly, ``rho * eps`` (not ``rho * eps^2``), as this is an LP; with
        ``rho`` above the largest dual multiplier of the softened rows the soft constraints are exact.
        ``terminal_set="mpi"`` uses the MPI set of LinearMPC's LQR, the weights read as quadratic ones
        (a NormWeights W as ``W' W``; PWA costs do not enter it).
    on_failure : {"raise", "fallback"}
        What ``ctrl(x)`` does when a solve fails: raise, or apply the next move of the last optimal
        plan (``solve`` then reports status FALLBACK and the failure in ``cause``), as LinearMPC.
    u_ref, x_ref : array_like, optional
        Targets of the input term and of the terminal term (default zeros).

    Raises
    ------
    InvalidParameterError
        A bad norm, weight or cost; or PWA costs that make the LP unbounded below wherever it is feasible
        (the message names the terms): a cost ``max_j (F_j e + g_j)`` is bounded below on its own only if 0 is
        in the convex hull of the rows of F, otherwise the constraints must bound its e.
    DimensionError
        A weight or a cost whose columns do not match the term's size (the message names the term).

    Notes
    -----
    .. math::

        \\min \\sum_{k=1}^{N} \\|Q_y (y_k - r_k)\\|_p + \\|Q_x x_k\\|_p
        + \\sum_{k=0}^{N-1} \\|R_u (u_k - u_{ref})\\|_p + \\|R_{du} \\Delta u_k\\|_p
        + \\|P (x_N - x_{ref})\\|_p + \\sum_{\\text{terms}} \\sum_k \\max_j (F_j e_k + g_j) + \\rho \\epsilon

    subject to LinearMPC's constraints. The LP optimum need not be unique; HiGHS returns a vertex,
    which is why small-signal inputs are typically less smooth than with the QP (the notes'
    "LP-based vs. QP-based MPC"). ``solve(x, r=, u_prev=, v=)`` takes the arguments of
    :meth:`LinearMPC.solve`; ``Solution.cost`` is the LP objective (negative values are possible with
    PWA costs), ``iterations`` is 0 (the LP adapter does not report it) and ``active_set`` is empty.
    Since the LP's recession cone does not depend on theta, unboundedness is decided at construction;
    should HiGHS still find a solve unbounded, its status is UNBOUNDED (never a number).
    ``cost_terms()`` gives the norm matrices (kind "1-norm" or "inf-norm"), or None with PWA costs (no
    closed-loop cost of DESIGN.md's forms: simulate reports none). ``qp`` is the ParametricQP whose
    constraint rows and parameter layout the LP uses; its quadratic objective is not the LP's.

    Examples
    --------
    >>> import numpy as np, recede as rc
    >>> from recede.mpc import LPMPC
    >>> plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0)
    >>> ctrl = LPMPC(plant, 10, norm="inf", weights=rc.Weights(y=1.0, du=0.1),
    ...              constraints=rc.Constraints(u=(-1, 1)))
    >>> sol = ctrl.solve([2.0, 0.0], r=[0.0])
    >>> sol.status.name, round(sol.cost, 3)
    ('OPTIMAL', 3.4)

    A dead zone on the tracking error (no cost within 0.1 of the reference) instead of a norm:

    >>> dead_zone = rc.PWACost([[1.0], [-1.0], [0.0]], [-0.1, -0.1, 0.0])
    >>> ctrl = LPMPC(plant, 10, weights=rc.Weights(du=0.1), costs={"y": dead_zone},
    ...              constraints=rc.Constraints(u=(-1, 1)))
    >>> ctrl.solve([2.0, 0.0], r=[0.0]).status.name
    'OPTIMAL'
    """

    __slots__ = ("norm", "costs", "_lp", "_cost", "_b0", "_Bth", "_nz", "_G", "_norms", "_given")
    norm: str | int
    costs: Mapping[str, PWACost]
    _lp: LinearProgram
    _cost: FloatArray
    _b0: FloatArray
    _Bth: FloatArray
    _nz: int
    _G: FloatArray
    _norms: StageWeights
    _given: Weights | NormWeights

    def __init__(
        self,
        model: LinearSystem,
        horizon: int,
        *,
        norm: str | int = "inf",
        control_horizon: int | None = None,
        weights: Weights | NormWeights | None = None,
        costs: Mapping[str, PWACost] | None = None,
        constraints: Constraints | None = None,
        on_failure: str = "raise",
        u_ref: Any = None,
        x_ref: Any = None,
    ) -> None:
        if isinstance(norm, bool) or norm not in ("inf", 1, np.inf):
            raise InvalidParameterError(
                f"The 'norm' parameter of {_OWNER} must be 'inf' or 1; got {describe(norm)} instead.")
        p: str | int = "inf" if norm in ("inf", np.inf) else 1
        model = as_linear_system(model, "model", _OWNER)
        given: Weights | NormWeights = Weights() if weights is None else weights
        if not isinstance(given, (Weights, NormWeights)):
            raise InvalidParameterError(
                f"The 'weights' parameter of {_OWNER} must be a Weights or a NormWeights; got {describe(weights)}.")
        pwa = _checked_costs(costs, {"y": model.ny, "x": model.nx, "u": model.nu, "du": model.nu,
                                     "terminal": model.nx})
        norms = given.resolve(model.nx, model.nu, model.ny) if isinstance(given, NormWeights) else None
        quadratic = given if norms is None else _quadratic_reading(norms)
        base = resolve_design(_OWNER, model, horizon, control_horizon, quadratic, constraints, 0, u_ref, x_ref,
                              lqr_terminal=False)
        problem = base.problem
        if norms is None:  # a Weights: the design's own matrices (P is a matrix: "lqr" was refused)
            norms = StageWeights(problem.Qy, problem.Qx, problem.Ru, problem.Rdu, np.asarray(problem.P))
        for W in norms:
            np.asarray(W).flags.writeable = False
        marked = _with_parameters_for(problem, pwa)
        design = LinearDesign.transcribed(_OWNER, base, "condensed",
                                          None if marked is problem else transcribe(marked, "condensed"))
        G, b0, Bth, cost, lp, nz, lower, upper, owners = _build_lp(design.qp, design.layout, design.expressions,
                                                                   problem, norms, pwa, p)
        if pwa:
            _check_bounded(G, lower, upper, cost, nz, owners)
        self._set(design=design, norm=p, costs=MappingProxyType(pwa), _lp=lp, _cost=cost, _b0=b0, _Bth=Bth,
                  _nz=nz, _G=G, _norms=norms, _given=given)

    weights = property(lambda self: self._given, doc="The Weights or NormWeights as given (Weights() if omitted).")
    Qy = property(lambda self: self._norms.Qy, doc="Output weight inside the norm, shape (m, ny).")
    Qx = property(lambda self: self._norms.Qx, doc="State weight inside the norm, shape (m, nx).")
    Ru = property(lambda self: self._norms.Ru, doc="Input weight inside the norm, shape (m, nu).")
    Rdu = property(lambda self: self._norms.Rdu, doc="Input-increment weight inside the norm, shape (m, nu).")
    P = property(lambda self: self._norms.P, doc="Terminal weight inside the norm, shape (m, nx).")

    @property
    def lp_shape(self) -> tuple[int, int]:
        """``(variables, inequality rows)`` of the LP."""
        return int(self._G.shape[1]), int(self._G.shape[0])

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        design = self.design
        theta = design.parameters.build(x, r, u_prev, v)
        start = time.perf_counter()
        lp = self._lp
        if self._b0.shape[0]:
            lp.set_b_ub(self._b0 + self._Bth @ theta)
        res = lp.solve(self._cost)
        elapsed = time.perf_counter() - start
        if res.status is not Status.OPTIMAL:
            return Step(res.status, None, None, None, theta, f"HiGHS: {res.status.name.lower()}", 0, elapsed)
        z = res.x[: self._nz]
        U = z[design.u_index]
        U.flags.writeable = False
        slack = float(z[-1]) if design.resolved.soft else 0.0
        return Step(Status.OPTIMAL, U[0].copy(), U, U, theta, "HiGHS: optimal", 0, elapsed, float(res.value), (),
                    slack, design.prediction.of(z, theta))

    def cost_terms(self) -> CostTerms | None:
        """The norms of the cost, with the matrices used inside them ((m, n) each; the terms present); None when
        PWA costs are present (the cost is then of none of DESIGN.md's forms)."""
        if self.costs:
            return None
        p = self.design.base.problem
        names = ("Qy", "Qx", "Ru", "Rdu", "P")
        weights = {name: np.asarray(W) for name, W in zip(names, self._norms) if np.any(W)}
        return CostTerms("inf-norm" if self.norm == "inf" else "1-norm", weights, p.u_ref, p.x_ref)

    def _summary(self) -> str:
        n, m = self.lp_shape
        pwa = f", costs={list(self.costs)}" if self.costs else ""
        return (f"nx={self.nx}, nu={self.nu}, ny={self.ny}, nv={self.nv}, horizon={self.horizon}, "
                f"control_horizon={self.control_horizon}, norm={self.norm!r}{pwa}, on_failure={self.on_failure!r}; "
                f"LP: {n} variables, {m} rows, {self.layout.size} parameters")


def _checked_costs(costs: Any, sizes: dict[str, int]) -> dict[str, PWACost]:
    """``costs`` as ``{term: PWACost}`` in the order of TERMS, each with the term's size as columns."""
    if costs is None:
        return {}
    if not isinstance(costs, Mapping):
        raise InvalidParameterError(f"The 'costs' parameter of {_OWNER} must be a mapping {{term: PWACost}} with terms "
                                    f"{', '.join(map(repr, TERMS))}; got {describe(costs)}.")
    for key, value in costs.items():
        if key not in TERMS:
            close = difflib.get_close_matches(str(key).lower(), list(TERMS), n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise InvalidParameterError(f"The 'costs' parameter of {_OWNER} takes the terms "
                                        f"{', '.join(map(repr, TERMS))}; got {key!r}.{hint}")
        if not isinstance(value, PWACost):
            raise InvalidParameterError(f"costs[{key!r}] of {_OWNER} must be a PWACost(F, g); got {describe(value)}.")
        label, meaning = TERMS[key]
        if value.n != sizes[key]:
            raise DimensionError(f"costs[{key!r}] of {_OWNER} must have F with {label}={sizes[key]} columns (it acts "
                                 f"on {meaning}); got F of shape {value.F.shape}.")
    return {key: costs[key] for key in TERMS if key in costs}


def _quadratic_reading(norms: StageWeights) -> Weights:
    """NormWeights read as quadratic ones, ``W' W`` per term: what resolve_design needs (terminal_set="mpi")."""
    def gram(W: Any) -> FloatArray | None:
        W = np.asarray(W)
        return 0.5 * (W.T @ W + (W.T @ W).T) if np.any(W) else None

    return Weights(y=gram(norms.Qy), x=gram(norms.Qx), u=gram(norms.Ru), du=gram(norms.Rdu), terminal=gram(norms.P))


def _with_parameters_for(problem: Problem, pwa: dict[str, PWACost]) -> Problem:
    """The problem to transcribe: a PWA cost on y needs r in theta and one on du needs u_prev, which the
    transcription includes when Qy (Rdu) is nonzero; it is set to I for that where it is zero (the QP's objective
    is not the LP's, only its rows, layout and expressions are used)."""
    need_r = "y" in pwa and not np.any(problem.Qy)
    need_u_prev = "du" in pwa and not np.any(problem.Rdu)
    if not (need_r or need_u_prev):
        return problem
    return dataclasses.replace(problem, Qy=np.eye(problem.C.shape[0]) if need_r else problem.Qy,
                               Rdu=np.eye(problem.B.shape[1]) if need_u_prev else problem.Rdu)


def _rows(S: Any) -> FloatArray:
    return np.asarray(S.toarray() if hasattr(S, "toarray") else S, dtype=np.float64)


def _build_lp(qp: Any, layout: ParameterLayout, expr: dict[str, Expression], problem: Problem, norms: StageWeights,
              pwa: dict[str, PWACost], p: str | int
              ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, LinearProgram, int, FloatArray, FloatArray,
                         list[str | None]]:
    """The LP ``min cost' w  s.t.  G w <= b0 + Bth theta, lower <= w <= upper`` over ``w = [z, t]``, its HiGHS
    model, and per slack the PWA term it bounds (None for a norm's slack)."""
    nz, nth = qp.n_variables, layout.size
    nx, nu = problem.B.shape
    ny = problem.C.shape[0]
    N = problem.horizon
    b = EpigraphBuilder(nz, nth)
    owners: list[str | None] = []

    def term(name: str, S: FloatArray, T: FloatArray, c: FloatArray, W: FloatArray) -> None:
        """``||W e||_p`` and the term's PWA cost on one stage's ``e = S z + T theta + c``."""
        before = b.n_slack
        b.norm(S, T, c, W, p)
        owners.extend([None] * (b.n_slack - before))
        if name in pwa:
            b.pwa(S, T, c, pwa[name].F, pwa[name].g)
            owners.append(name)

    # LinearMPC's constraint rows  wl + Sl theta <= A z <= wu + Su theta, as one-sided rows
    A = _rows(qp.A)
    hi, lo = np.isfinite(qp.wu), np.isfinite(qp.wl)
    b.row(A[hi], np.asarray(qp.wu)[hi], np.asarray(qp.Su)[hi])
    b.row(-A[lo], -np.asarray(qp.wl)[lo], -np.asarray(qp.Sl)[lo])
    X, Y, U = expr["X"], expr["Y"], expr["U"]
    XS, YS, US = _rows(X.S), _rows(Y.S), _rows(U.S)

    def block(E: Expression, S: FloatArray, k: int, size: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        sl = slice(k * size, (k + 1) * size)
        return S[sl], np.array(E.T[sl]), np.array(E.c[sl])

    for k in range(1, N + 1):
        if layout.r is not None:
            S, T, c = block(Y, YS, k, ny)
            T[:, layout.r.start + (k - 1) * ny: layout.r.start + k * ny] -= np.eye(ny)
            term("y", S, T, c, norms.Qy)
        term("x", *block(X, XS, k, nx), norms.Qx)
    for k in range(N):
        S, T, c = block(U, US, k, nu)
        term("u", S, T, c - problem.u_ref, norms.Ru)
        if k == 0:
            T0 = np.zeros((nu, nth))
            if layout.u_prev is not None:
                T0[:, layout.u_prev] = -np.eye(nu)
            term("du", S, T + T0, c, norms.Rdu)
        else:
            S1, T1, c1 = block(U, US, k - 1, nu)
            term("du", S - S1, T - T1, c - c1, norms.Rdu)
    S, T, c = block(X, XS, N, nx)
    term("terminal", S, T, c - problem.x_ref, np.asarray(norms.P))
    G, b0, Bth = b.finish()
    n = G.shape[1]
    cost = np.concatenate([np.zeros(nz), np.ones(n - nz)])
    if problem.constraints.soft:
        cost[nz - 1] = problem.constraints.rho
    lower = np.concatenate([qp.lb, np.asarray(b.lower)])
    upper = np.concatenate([qp.ub, np.full(n - nz, np.inf)])
    lp = LinearProgram(G, np.full(G.shape[0], np.inf), bounds=(lower, upper))
    return G, b0, Bth, cost, lp, nz, lower, upper, owners


#: HiGHS' feasibility tolerance for the recession LP, and the cost decrease (per unit step) that counts as a ray.
_RAY_TOL, _RAY_DECREASE = 1e-10, 1e-6


def _check_bounded(G: FloatArray, lower: FloatArray, upper: FloatArray, cost: FloatArray, nz: int,
                   owners: list[str | None]) -> None:
    """Raise unless the LP is bounded below: no ray ``d`` of its recession cone (``G d <= 0``, ``d_i >= 0`` where
    a lower bound is finite, ``d_i <= 0`` where an upper one is) has ``cost' d < 0``. The cone does not depend on
    theta, so one LP over it (``d`` in the unit box) decides for every state, reference and input."""
    lo = np.where(np.isfinite(lower), 0.0, -1.0)
    hi = np.where(np.isfinite(upper), 0.0, 1.0)
    res = LinearProgram(G, np.zeros(G.shape[0]), bounds=(lo, hi), tolerance=_RAY_TOL).solve(cost)
    if res.status is not Status.OPTIMAL or res.value >= -_RAY_DECREASE:
        return
    t = res.x[nz:]
    terms = [name for name in TERMS if any(o == name and t[j] < -_RAY_DECREASE for j, o in enumerate(owners))]
    terms = terms or sorted({o for o in owners if o is not None}, key=list(TERMS).index)
    raise InvalidParameterError(
        f"The 'costs' parameter of {_OWNER} makes the LP unbounded below wherever it is feasible: the PWA cost on "
        f"{', '.join(map(repr, terms))} decreases without bound along a direction the constraints allow. A cost "
        "max_j (F_j e + g_j) is bounded below on its own only if 0 is in the convex hull of the rows of F (|e| is, a "
        "linear cost is not); otherwise bound its e with Constraints, or add rows to F.")
