"""DAQP (dense dual active-set): its exit flags, and the backend on a persistent ``daqp.Model``.

The flag table follows DAQP 0.11's ``csrc/include/constants.h``. Positive flags come with a point:
only ``EXIT_OPTIMAL`` (1) is a solve to DAQP's tolerances (``primal_tol`` and the dual ones); the other
positive flags (soft rows relaxed, a hierarchical stop, an inexact optimum, an unproven integer
optimum) are INACCURATE. An infeasibility verdict on a QP that has a feasible point is a numerical
failure, so ``DaqpBackend`` confirms INFEASIBLE by an LP before reporting it.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import daqp
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..errors import InvalidParameterError, SolverError
from ._lp import solve_lp
from ._parametric import ParametricQP, QPResult
from ._status import Status

FloatArray = NDArray[np.float64]

__all__ = ["DAQP_INF", "DAQP_FLAGS", "daqp_outcome", "DaqpBackend"]

DAQP_INF = 1e30  # DAQP's infinity (DAQP_INF in its constants.h)

DAQP_FLAGS: dict[int, tuple[Status, str]] = {
    5: (Status.INACCURATE, "integer-feasible, optimality not proven (branch and bound stopped early)"),
    4: (Status.INACCURATE, "optimal but inexact (a constraint violated by more than primal_tol, or a "
                           "regularised branch and bound that may be suboptimal)"),
    3: (Status.INACCURATE, "hierarchical QP stopped early"),
    2: (Status.INACCURATE, "optimal only with DAQP's soft constraints relaxed"),
    1: (Status.OPTIMAL, "optimal"),
    -1: (Status.INFEASIBLE, "infeasible"),
    -2: (Status.NUMERICAL_ERROR, "cycling"),
    -3: (Status.UNBOUNDED, "unbounded"),
    -4: (Status.ITERATION_LIMIT, "iteration limit reached"),
    -5: (Status.NUMERICAL_ERROR, "nonconvex problem (Hessian not positive semidefinite)"),
    -6: (Status.NUMERICAL_ERROR, "overdetermined initial working set"),
    -7: (Status.ITERATION_LIMIT, "time limit reached"),
    -8: (Status.NUMERICAL_ERROR, "problem type not supported"),
}


def daqp_outcome(flag: int) -> tuple[Status, str]:
    """``(Status, message)`` for a DAQP exit flag; a flag DAQP 0.11 does not define is NUMERICAL_ERROR."""
    status, meaning = DAQP_FLAGS.get(flag, (Status.NUMERICAL_ERROR, "not an exit flag of DAQP 0.11"))
    return status, f"DAQP exit flag {flag}: {meaning}"


class DaqpBackend:
    """DAQP on the dense data; the workspace and the working set persist between solves."""

    name = "daqp"

    def __init__(self, qp: ParametricQP, options: Mapping[str, Any] | None = None) -> None:
        nz = qp.n_variables
        self._qp = qp
        qp = _augmented(qp)
        H = np.array(qp.H.toarray() if sp.issparse(qp.H) else qp.H, dtype=np.float64, order="C")
        A = np.asarray(qp.A.toarray() if sp.issparse(qp.A) else qp.A, dtype=np.float64)
        # Rows without decision variables are conditions on theta alone: DAQP would drop them, so
        # they are checked here, and only the other rows go to DAQP.
        zero = ~np.any(A != 0.0, axis=1)
        self._rows = np.flatnonzero(~zero)
        self._check = np.flatnonzero(zero)
        self._nz = nz
        self._f0, self._Ft = qp.f0, np.ascontiguousarray(qp.F.T)
        keep = self._rows
        self._wl = np.clip(qp.wl[keep], -DAQP_INF, DAQP_INF)
        self._wu = np.clip(qp.wu[keep], -DAQP_INF, DAQP_INF)
        self._Sl, self._Su = np.ascontiguousarray(qp.Sl[keep]), np.ascontiguousarray(qp.Su[keep])
        self._check_data = (qp.wl[zero], qp.Sl[zero], qp.wu[zero], qp.Su[zero])
        n_rows = keep.size
        self._bu = np.concatenate([np.minimum(qp.ub, DAQP_INF), np.full(n_rows, DAQP_INF)])
        self._bl = np.concatenate([np.maximum(qp.lb, -DAQP_INF), np.full(n_rows, -DAQP_INF)])
        sense = np.zeros(nz + n_rows, dtype=np.int32)
        sense[nz:][qp.equality[keep]] = 5
        self._active_map = np.concatenate([np.arange(nz), nz + keep])
        self._model = daqp.Model()
        settings = self._model.settings
        settings["presolve"] = 0  # presolve drops rows judged redundant at setup-time bounds
        if options:
            unknown = set(options) - set(settings)
            if unknown:
                raise InvalidParameterError(
                    f"solver_options for DAQP has unknown key(s) {sorted(unknown)}; "
                    f"DAQP takes {sorted(settings)}."
                )
            settings.update(options)
        self._model.settings = settings
        flag = self._model.setup(H, qp.f0.copy(), np.ascontiguousarray(A[keep]), self._bu.copy(),
                                 self._bl.copy(), sense)[0]
        if flag < 0:
            raise SolverError(
                f"DAQP could not set up the QP (exit flag {flag}); the Hessian may be singular. "
                "Add a positive input or input-increment weight."
            )
        # Per-solve vectors from one matrix-vector product: out = M theta + c is laid out as
        # [f (nz) | bupper (nz + rows) | blower (nz + rows)], and the three are views of it.
        nth, n_b = qp.n_parameters, nz + n_rows
        M = np.zeros((nz + 2 * n_b, nth))
        M[:nz] = self._Ft
        M[2 * nz: nz + n_b] = self._Su
        M[nz + n_b + nz:] = self._Sl
        self._M = M
        self._c = np.concatenate([qp.f0, self._bu[:nz], self._wu, self._bl[:nz], self._wl])
        self._out = np.empty(nz + 2 * n_b)
        self._views = (self._out[:nz], self._out[nz: nz + n_b], self._out[nz + n_b:])
        # DAQP numbers its constraints like QPResult.active unless rows were set aside above
        self._renumber = n_rows != qp.n_constraints
        self._has_check = bool(self._check.size)
        self._augmented = qp is not self._qp
        # exit flag -> (status, message, has a point?), so that solve() does no Enum look-ups
        self._outcomes = {flag: (*daqp_outcome(flag), flag > 0) for flag in DAQP_FLAGS}

    def _theta_conditions_hold(self, theta: FloatArray) -> bool:
        wl, Sl, wu, Su = self._check_data
        lower, upper = wl + Sl @ theta, wu + Su @ theta
        tol = 1e-9 * (1.0 + np.abs(theta).max(initial=0.0))
        return bool(np.all(lower <= tol) and np.all(upper >= -tol))

    def solve(self, theta: FloatArray, active: bool = True) -> QPResult:
        if self._has_check and not self._theta_conditions_hold(theta):
            return QPResult(np.full(self._nz, np.nan), float("nan"), Status.INFEASIBLE, 0, 0.0, (),
                            "a constraint that no input can change is violated at this parameter")
        out = self._out
        self._M.dot(theta, out=out)
        np.add(out, self._c, out=out)
        f, bupper, blower = self._views
        model = self._model
        if not active:  # the lean path of ctrl(x): no timing, no active set
            model.update(f=f, bupper=bupper, blower=blower)
            z, fval, flag, info = model.solve()
            outcome = self._outcomes.get(flag)
            if outcome is not None and outcome[0] is Status.OPTIMAL:
                return tuple.__new__(QPResult, (z, fval, Status.OPTIMAL, info["iterations"], 0.0, (), outcome[1]))
            return self._finish(theta, z, fval, int(flag), info, 0.0, False)
        start = time.perf_counter()
        model.update(f=f, bupper=bupper, blower=blower)
        z, fval, flag, info = model.solve()
        return self._finish(theta, z, fval, int(flag), info, time.perf_counter() - start, True)

    def _finish(self, theta: FloatArray, z: FloatArray, fval: float, flag: int, info: Mapping[str, Any],
                elapsed: float, active: bool) -> QPResult:
        outcome = self._outcomes.get(flag)
        status, message, has_point = outcome or (*daqp_outcome(flag), False)
        found: tuple[int, ...] = ()
        if status is Status.OPTIMAL:
            if active:
                index = info["lam"].nonzero()[0]
                found = tuple((self._active_map[index] if self._renumber else index).tolist())
        elif status is Status.INFEASIBLE:
            status, message = self._confirm_infeasible(theta, message)
        if not has_point:
            z = np.full(self._nz, np.nan)
        if self._augmented and has_point:  # the objective of the QP as posed (without the equality penalty)
            fval = 0.5 * float(z @ (self._qp.H @ z)) + float((self._qp.f0 + theta @ self._qp.F) @ z)
        return QPResult(z, float(fval), status, int(info["iterations"]), elapsed, found, message)

    def _confirm_infeasible(self, theta: FloatArray, message: str) -> tuple[Status, str]:
        """INFEASIBLE only when an LP on HiGHS agrees that no z meets the bounds and rows at ``theta``."""
        qp = self._qp
        _, lower, upper = qp.vectors(theta)
        A = np.asarray(qp.A.toarray() if sp.issparse(qp.A) else qp.A, dtype=np.float64)
        eq = qp.equality
        ineq = ~eq
        up, lo = np.isfinite(upper) & ineq, np.isfinite(lower) & ineq
        A_ub = np.vstack([A[up], -A[lo]])
        b_ub = np.concatenate([upper[up], -lower[lo]])
        lp = solve_lp(np.zeros(self._nz), A_ub, b_ub, bounds=(qp.lb, qp.ub),
                      A_eq=A[eq] if eq.any() else None, b_eq=upper[eq] if eq.any() else None)
        if lp.status is Status.INFEASIBLE:
            return Status.INFEASIBLE, message + " (confirmed by an LP)"
        if lp.status is Status.OPTIMAL:
            return Status.NUMERICAL_ERROR, (
                f"{message}, but an LP finds a point that meets every bound and row: DAQP lost accuracy "
                f"(the linear cost term reaches {float(np.abs(qp.f0 + theta @ qp.F).max(initial=0.0)):.1e})")
        return Status.NUMERICAL_ERROR, f"{message}, not confirmed by an LP ({lp.status.name})"


def _augmented(qp: ParametricQP) -> ParametricQP:
    """``qp`` with ``rho/2 |A_eq z - e(theta)|^2`` added to its objective, for equality rows ``A_eq z = e``.

    The term vanishes on every feasible point, so the minimiser and the optimal value are those of ``qp``;
    but a Hessian that is only positive definite on the equalities' null space (the sparse MPC form, whose
    unweighted states make H singular) becomes positive definite, and DAQP solves it by its exact active-set
    iterations instead of its proximal ones (whose answers are good in objective, not in the argmin).
    ``rho`` is the Hessian's scale over the rows' scale. A QP without equality rows is returned as it is.
    """
    eq = np.flatnonzero(qp.equality)
    if eq.size == 0:
        return qp
    A = qp.A.toarray() if sp.issparse(qp.A) else np.asarray(qp.A)
    H = qp.H.toarray() if sp.issparse(qp.H) else np.asarray(qp.H)
    Ae, w, S = A[eq], qp.wl[eq], qp.Sl[eq]
    rho = max(float(np.abs(H).max(initial=0.0)), 1.0) / max(float(np.abs(Ae).max(initial=0.0)) ** 2, 1e-300)
    rho = min(max(rho, 1.0), 1e6) if np.isfinite(rho) else 1.0
    return ParametricQP(H + rho * Ae.T @ Ae, qp.F - rho * S.T @ Ae, qp.f0 - rho * Ae.T @ w, qp.A, qp.wl, qp.Sl,
                        qp.wu, qp.Su, qp.lb, qp.ub, qp.equality, qp.Y + rho * S.T @ S, qp.y0 + rho * S.T @ w,
                        qp.c0 + 0.5 * rho * float(w @ w))
