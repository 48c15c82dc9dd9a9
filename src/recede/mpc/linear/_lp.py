"""LPMPC: DESIGN.md's linear MPC problem with 1- or inf-norm costs, compiled once into an LP.

The prediction (``transcribe(problem, "condensed")``), the constraint rows, the parameter vector
theta and the fallback policy are LinearMPC's own; only the objective differs. Each quadratic term
``e' W e`` becomes ``||W e||_p`` stage by stage, written with epigraph slacks (the notes' "Linear MPC
based on LP"): for ``p = inf`` one slack ``t`` per stage and term with ``-t <= (W e)_i <= t``, for
``p = 1`` one slack per row. The LP::

    min_{z, t}  1' t + rho * eps
    s.t.        G [z; t] <= b0 + B_theta theta,   lb <= z <= ub,   t >= 0

has a constant objective and a right-hand side affine in theta, so a solve only changes ``b_ub``
and HiGHS warm-starts from the previous basis (dual simplex).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, Controller, CostTerms, Step
from ..._validate import describe
from ...errors import InvalidParameterError
from ...qp import LinearProgram, Status
from ...sets import Polytope
from ...systems import LinearSystem
from .._constraints import Constraints
from .._design import DesignedController, LinearDesign, resolve_design
from .._epigraph import EpigraphBuilder
from .._formulation import Expression, ParameterLayout, Problem
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["LPMPC"]

_OWNER = "LPMPC"


class LPMPC(DesignedController):
    """Linear MPC with 1- or inf-norm stage costs, solved as one LP per step (HiGHS, dual simplex).

    The plant, horizon, move blocking and every constraint are those of :class:`LinearMPC`
    (DESIGN.md's linear MPC problem); only the cost differs: each quadratic term ``e' W e`` is
    replaced by the norm ``||W e||_p``, summed stage by stage.

    Parameters
    ----------
    model : LinearSystem
        Prediction model (``D`` must be zero); measured disturbances ``v`` are supported.
    horizon : int
        Prediction horizon N >= 1.
    norm : {"inf", 1}
        The norm p of every cost term: ``"inf"`` (``max_i |(W e)_i|``, one slack per stage and term)
        or ``1`` (``sum_i |(W e)_i|``, one slack per row).
    control_horizon : int, optional
        Number of free moves Nu (1 <= Nu <= N; default N); ``u_k = u_{Nu-1}`` for k >= Nu.
    weights : Weights, optional
        The matrices W, used INSIDE the norm: ``Weights(y=Qy)`` gives ``||Qy (y_k - r_k)||_p``, not
        ``||.||`` of a square root. A vector is ``diag(vector)``, a scalar ``s * I``. Terms: ``y``
        (k = 1..N), ``x`` (k = 1..N), ``u`` on ``u_k - u_ref`` and ``du`` (k = 0..N-1), ``terminal``
        ``P`` on ``x_N - x_ref``. ``terminal="lqr"`` is rejected (it is a quadratic construction).
    constraints : Constraints, optional
        Bounds, polytopes, soft outputs/states and a terminal set, exactly as in LinearMPC. The soft
        slack is penalised linearly, ``rho * eps`` (not ``rho * eps^2``), as this is an LP; with
        ``rho`` above the largest dual multiplier of the softened rows the soft constraints are exact.
        ``terminal_set="mpi"`` uses the MPI set of LinearMPC's LQR (weights read as quadratic ones).
    on_failure : {"raise", "fallback"}
        What ``ctrl(x)`` does when a solve fails: raise, or apply the next move of the last optimal
        plan (``solve`` then reports status FALLBACK and the failure in ``cause``), as LinearMPC.
    u_ref, x_ref : array_like, optional
        Targets of the input term and of the terminal term (default zeros).

    Notes
    -----
    .. math::

        \\min \\sum_{k=1}^{N} \\|Q_y (y_k - r_k)\\|_p + \\|Q_x x_k\\|_p
        + \\sum_{k=0}^{N-1} \\|R_u (u_k - u_{ref})\\|_p + \\|R_{du} \\Delta u_k\\|_p
        + \\|P (x_N - x_{ref})\\|_p + \\rho \\epsilon

    subject to LinearMPC's constraints. The LP optimum need not be unique; HiGHS returns a vertex,
    which is why small-signal inputs are typically less smooth than with the QP (the notes'
    "LP-based vs. QP-based MPC"). ``solve(x, r=, u_prev=, v=)`` takes the arguments of
    :meth:`LinearMPC.solve`; ``Solution.cost`` is the LP objective, ``iterations`` is 0 (the LP
    adapter does not report it) and ``active_set`` is empty.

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
    """

    __slots__ = ("norm", "_lp", "_cost", "_b0", "_Bth", "_nz", "_G")
    norm: str | int
    _lp: LinearProgram
    _cost: FloatArray
    _b0: FloatArray
    _Bth: FloatArray
    _nz: int
    _G: FloatArray

    def __init__(
        self,
        model: LinearSystem,
        horizon: int,
        *,
        norm: str | int = "inf",
        control_horizon: int | None = None,
        weights: Weights | None = None,
        constraints: Constraints | None = None,
        on_failure: str = "raise",
        u_ref: Any = None,
        x_ref: Any = None,
    ) -> None:
        if isinstance(norm, bool) or norm not in ("inf", 1, np.inf):
            raise InvalidParameterError(
                f"The 'norm' parameter of {_OWNER} must be 'inf' or 1; got {describe(norm)} instead.")
        p: str | int = "inf" if norm in ("inf", np.inf) else 1
        base = resolve_design(_OWNER, model, horizon, control_horizon, weights, constraints, 0, u_ref, x_ref,
                              lqr_terminal=False)
        design = LinearDesign.transcribed(_OWNER, base, "condensed")
        G, b0, Bth, cost, lp, nz = _build_lp(design.qp, design.layout, design.expressions, base.problem, p)
        self._set(design=design, norm=p, _lp=lp, _cost=cost, _b0=b0, _Bth=Bth, _nz=nz, _G=G)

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

    def cost_terms(self) -> CostTerms:
        """The norms of the cost, with the matrices used inside them."""
        return self.design.cost_terms("inf-norm" if self.norm == "inf" else "1-norm")

    def _summary(self) -> str:
        n, m = self.lp_shape
        return (f"nx={self.nx}, nu={self.nu}, ny={self.ny}, nv={self.nv}, horizon={self.horizon}, "
                f"control_horizon={self.control_horizon}, norm={self.norm!r}, on_failure={self.on_failure!r}; "
                f"LP: {n} variables, {m} rows, {self.layout.size} parameters")


def _rows(S: Any) -> FloatArray:
    return np.asarray(S.toarray() if hasattr(S, "toarray") else S, dtype=np.float64)


def _build_lp(qp: Any, layout: ParameterLayout, expr: dict[str, Expression], problem: Problem,
              p: str | int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, LinearProgram, int]:
    """The LP ``min cost' w  s.t.  G w <= b0 + Bth theta`` over ``w = [z, t]``, and its HiGHS model."""
    nz, nth = qp.n_variables, layout.size
    nx, nu = problem.B.shape
    ny = problem.C.shape[0]
    N = problem.horizon
    b = EpigraphBuilder(nz, nth)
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
            b.norm(S, T, c, problem.Qy, p)
        b.norm(*block(X, XS, k, nx), problem.Qx, p)
    for k in range(N):
        S, T, c = block(U, US, k, nu)
        b.norm(S, T, c - problem.u_ref, problem.Ru, p)
        if k == 0:
            T0 = np.zeros((nu, nth))
            if layout.u_prev is not None:
                T0[:, layout.u_prev] = -np.eye(nu)
            b.norm(S, T + T0, c, problem.Rdu, p)
        else:
            S1, T1, c1 = block(U, US, k - 1, nu)
            b.norm(S - S1, T - T1, c - c1, problem.Rdu, p)
    S, T, c = block(X, XS, N, nx)
    b.norm(S, T, c - problem.x_ref, problem.P, p)
    G, b0, Bth = b.finish()
    n = G.shape[1]
    cost = np.concatenate([np.zeros(nz), np.ones(n - nz)])
    if problem.constraints.soft:
        cost[nz - 1] = problem.constraints.rho
    lower = np.concatenate([qp.lb, np.zeros(n - nz)])
    upper = np.concatenate([qp.ub, np.full(n - nz, np.inf)])
    lp = LinearProgram(G, np.full(G.shape[0], np.inf), bounds=(lower, upper))
    return G, b0, Bth, cost, lp, nz
