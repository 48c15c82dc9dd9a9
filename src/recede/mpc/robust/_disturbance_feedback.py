"""DisturbanceFeedbackMPC: affine disturbance feedback (Goulart, Kerrigan and Maciejowski 2006)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, Controller, Export, Step
from ..._docstrings import shared_doc
from ..._validate import as_choice
from ...sets import Polytope
from ...systems import LinearSystem
from .._constraints import Constraints
from .._formulation import Expression, QPBuilder
from .._robust_core import (Plan, RobustCore, core_cost_terms,
                           core_feasible_set, core_step, core_summary, robust_views)
from .._robust_design import (Check, RobustCertificate, add_polytope, admissible, inclusion_check, invariance_check,
                      invariant_set, nominal_expressions, resolve_robust)
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["DisturbanceFeedbackMPC"]

_OWNER = "DisturbanceFeedbackMPC"
_BACKOFF = 1e-7  # relative back-off of the robust rows, above OSQP's polished accuracy (about 1e-8)


@shared_doc
class DisturbanceFeedbackMPC(Controller):
    """Robust MPC over affine disturbance-feedback policies (Goulart, Kerrigan, Maciejowski 2006).

    The planned inputs are ``u_k = v_k + sum_{j<k} M_{k,j} w_j`` (the notes' "disturbance feedback", equivalent
    to affine state feedback), and the QP over ``v`` and the lower block-triangular ``M`` asks, for every
    disturbance sequence in ``W^N``::

        x_k in X (k < N),   u_k in U (k < N),   x_N in Xf

    with the nominal cost (``w = 0``) of :class:`TubeMPC`. Each robust row ``a' x_k <= b`` becomes, by LP
    duality, ``nominal + sum_j h_w' lam_j <= b`` with ``lam_j >= 0`` and ``H_w' lam_j`` equal to the row's
    coefficient of ``w_j`` (``W = {w : H_w w <= h_w}``): convex, with no enumeration of disturbance
    sequences; its size grows as ``N^2``. Xf is the maximal RPI set of ``x+ = (A + B K) x + w`` inside
    ``{X, K x in U}`` (or the given terminal set). The move is ``u = v_0``; the problem is recursively
    feasible. The QP is large and sparse, with a Hessian singular in ``M`` and the multipliers: the default
    solver is OSQP (sparse, polished); ``solver="daqp"`` runs DAQP with proximal iterations (``eps_prox``),
    about 5x slower per step here. The robust rows are backed off by ``1e-7 (1 + |b|)`` so that the
    solver's tolerance never turns into a constraint violation.

    Parameters
    ----------
    .. shared:: robust_common
    solver : {"osqp", "daqp"}
        QP backend.
    solver_options : mapping, optional
        Backend settings.
    """

    __slots__ = ("_core", "terminal_set", "_m_index", "_n_v")
    _core: RobustCore
    terminal_set: Polytope
    _m_index: dict[tuple[int, int], int]
    _n_v: int
    model, horizon, K, disturbance, constraint_sets, bounds, Qx, Ru, qp, layout, solver = robust_views()
    _step, _summary, cost_terms, feasible_set = core_step, core_summary, core_cost_terms, core_feasible_set

    def __init__(self, model: LinearSystem, disturbance: Any, horizon: int, *, weights: Weights | None = None,
                 constraints: Constraints | None = None, K: Any = None, on_failure: str = "raise",
                 solver: str = "osqp", solver_options: Mapping[str, Any] | None = None) -> None:
        as_choice(solver, "solver", owner=_OWNER, choices=("osqp", "daqp"))
        setup = resolve_robust(_OWNER, model, disturbance, horizon, weights, constraints, K, interior=False)
        A, B, N = setup.A, setup.B, setup.horizon
        nx, nu = B.shape
        if setup.terminal_set is None:
            Xf = invariant_set(setup.A_K, admissible(setup.X, setup.U, setup.K), setup.W, "terminal set (MRPI)",
                               _OWNER)
        else:
            Xf = setup.terminal_set
        Wp = setup.W if isinstance(setup.W, Polytope) else setup.W.to_polytope()
        Hw, hw = Wp.A[np.isfinite(Wp.b)], Wp.b[np.isfinite(Wp.b)]
        q = Hw.shape[0]

        # rows with a disturbance-dependent part: (stage k, kind, row vector); x rows for k = 1..N-1 and the
        # terminal rows at k = N, u rows for k = 1..N-1 (u_0 = v_0 sees no disturbance)
        robust_rows: list[tuple[int, str, FloatArray, float]] = []
        for k in range(1, N):
            robust_rows += [(k, "x", a, float(b_)) for a, b_ in zip(setup.X.A, setup.X.b)]
            robust_rows += [(k, "u", g, float(h_)) for g, h_ in zip(setup.U.A, setup.U.b)]
        robust_rows += [(N, "x", a, float(b_)) for a, b_ in zip(Xf.A, Xf.b)]

        n_v = N * nu
        m_index: dict[tuple[int, int], int] = {}
        pos = n_v
        for i in range(1, N):
            for j in range(i):
                m_index[(i, j)] = pos
                pos += nu * nx
        lam_start = pos
        n_lam = q * sum(k for k, _, _, _ in robust_rows)
        nz = lam_start + n_lam
        powers = [np.linalg.matrix_power(A, p) for p in range(N + 1)]

        X = nominal_expressions(A, B, N, nz, 0, (np.zeros((nx, nz)), np.eye(nx)))
        b = QPBuilder(nz, nx, False)
        for k in range(N):
            b.cost(X[k], setup.Qt)
            Su = np.zeros((nu, nz))
            Su[:, k * nu:(k + 1) * nu] = np.eye(nu)
            b.cost(Expression(Su, np.zeros((nu, nx)), np.zeros(nu)), setup.R)
        b.cost(X[N], setup.P_total)
        # stage 0: x_0 = x in X (a condition on x alone) and u_0 = v_0 in U
        add_polytope(b, setup.X, X[0])
        S0 = np.zeros((nu, nz))
        S0[:, :nu] = np.eye(nu)
        U0 = Polytope(setup.U.A, setup.U.b - _BACKOFF * (1.0 + np.abs(setup.U.b)))
        add_polytope(b, U0, Expression(S0, np.zeros((nu, nx)), np.zeros(nu)))

        lam = lam_start
        for k, kind, a, rhs in robust_rows:
            if kind == "x":
                nominal = Expression(a @ X[k].S, a @ X[k].T, np.zeros(1))
            else:
                Sv = np.zeros(nz)
                Sv[k * nu:(k + 1) * nu] = a
                nominal = Expression(Sv, np.zeros(nx), np.zeros(1))
            S_row = np.array(nominal.S, dtype=np.float64).reshape(1, nz)
            for j in range(k):
                # coefficient of w_j: c = a' A^{k-1-j} + sum_{j<i<k} a' A^{k-1-i} B M_{i,j}   (x rows)
                #                     c = g' M_{k,j}                                          (u rows)
                Sc = np.zeros((nx, nz))  # c' as an affine function of z: Sc z + c0
                c0 = np.zeros(nx)
                if kind == "x":
                    c0 = powers[k - 1 - j].T @ a
                    for i in range(j + 1, k):
                        coef = a @ powers[k - 1 - i] @ B  # (nu,)
                        _add_m(Sc, m_index[(i, j)], coef, nu, nx)
                else:
                    _add_m(Sc, m_index[(k, j)], a, nu, nx)
                # H_w' lam - c' = 0
                Se = -Sc.copy()
                Se[:, lam:lam + q] += Hw.T
                b.equal(Expression(Se, np.zeros((nx, nx)), -c0))
                S_row[0, lam:lam + q] += hw
                lam += q
            backed_off = rhs - _BACKOFF * (1.0 + abs(rhs))  # OSQP's tolerance must not become a violation
            b.bound(Expression(S_row, nominal.T.reshape(1, nx), np.zeros(1)), np.array([-np.inf]),
                    np.array([backed_off]))
        lb = np.full(nz, -np.inf)
        lb[lam_start:] = 0.0
        qp = b.finish(lb, np.full(nz, np.inf))
        options = {"eps_prox": 1e-6, "iter_limit": 20_000} if solver == "daqp" else {}
        core = RobustCore(setup, qp, _OWNER, keep_inaccurate=self.on_failure == "raise", solver=solver,
                          solver_options={**options, **(solver_options or {})})
        self._set(_core=core, terminal_set=Xf, _m_index=m_index, _n_v=n_v)

    @property
    def tightened(self) -> dict[str, Any]:
        """No fixed tightening: the robust rows are dualised. ``{"terminal": Xf}``."""
        return {"terminal": self.terminal_set}

    def feedback(self, z: FloatArray) -> FloatArray:
        """The gains ``M`` of a QP solution ``z`` as an array (N, N, nu, nx), zero on and above the diagonal."""
        N, nu, nx = self.horizon, self.nu, self.nx
        M = np.zeros((N, N, nu, nx))
        for (i, j), start in self._m_index.items():
            M[i, j] = z[start:start + nu * nx].reshape(nu, nx)
        return M

    # -- the per-step path (the move is v_0; a fallback plays the plan's disturbance feedback) ------------------
    def _fallback(self, failed: Step, u_prev: Any) -> Step:
        return self._core.fallback(failed, self._memory, self._planned_move)

    def _planned_move(self, plan: Plan, age: int, x: FloatArray) -> FloatArray:
        """``v_age + sum_j M_{age,j} w_j`` of the plan, with the disturbances seen since it was made; ``K x``
        beyond its horizon."""
        if age >= self.horizon:
            return np.asarray(self.K @ x)
        core = self._core
        s = core.setup
        u = core.plan_nominal(plan)[1][age].copy()
        for j in range(age):  # the disturbances seen since the plan, from the states and moves
            w = plan.states[j + 1] - s.A @ plan.states[j] - s.B @ plan.moves[j]
            start = self._m_index[(age, j)]
            u += plan.z[start:start + self.nu * self.nx].reshape(self.nu, self.nx) @ w
        return u

    # -- the protocol ----------------------------------------------------------------------------
    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """X and U as given ("hard", imposed on every disturbance sequence by the dualised rows) and Xf on x_N;
        no fixed tightened set."""
        return self._core.nominal_specs() + (ConstraintSpec("x_N", "hard", set=self.terminal_set),)

    def export(self) -> Export:
        """The QP in ``theta = x`` over ``(v, M, multipliers)``; ``extra["move"]`` maps its solution z to ``u = v_0``,
        ``extra["m_index"]`` locates the blocks ``M_{i,j}`` in z (row-major (nu, nx) from that index);
        ``extra["fallback"]`` is ``"disturbance_feedback"`` (the plan's ``v_age + sum_j M_{age,j} w_j``)."""
        return self._core.exported({"controller": self, "m_index": dict(self._m_index),
                                    "fallback": "disturbance_feedback"})

    def certificate(self) -> RobustCertificate:
        """LP checks: Xf robustly invariant for ``A + B K`` with ``K Xf`` inside U, and Xf inside X."""
        s = self._core.setup
        Xf = self.terminal_set
        checks: tuple[Check, ...] = (
            invariance_check("Xf robustly invariant for A + B K with K Xf inside U", Xf, s.A_K, s.W, s.U, s.K),
            inclusion_check("Xf inside X", [Xf], s.X),
        )
        return RobustCertificate(_OWNER, checks)


def _add_m(Sc: FloatArray, start: int, coef: FloatArray, nu: int, nx: int) -> None:
    """Add ``coef' M`` (a row over the nx columns of M, M stored row-major at ``start``) to the rows of Sc."""
    for p in range(nu):
        for col in range(nx):
            Sc[col, start + p * nx + col] += coef[p]
