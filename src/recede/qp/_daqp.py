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
from ._parametric import ParametricQP, QPBounds, QPResult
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
    """DAQP on the dense data; the workspace and the working set persist between solves.

    ``solve(theta, bounds=QPBounds(...))`` solves with other constant bound vectors (same rows); ``set_cost``
    changes the Hessian and the linear term (DAQP refactors its Hessian, keeping the rows and the workspace).
    """

    name = "daqp"

    def __init__(self, qp: ParametricQP, options: Mapping[str, Any] | None = None) -> None:
        nz = qp.n_variables
        self._qp = qp
        self._cost = (qp.H, qp.F, qp.f0)  # the Hessian and linear term solved (set_cost changes them)
        self._augmentation = _augmentation(qp)
        H, F, f0 = self._augmented_cost(qp.H, qp.F, qp.f0)
        A = np.asarray(qp.A.toarray() if sp.issparse(qp.A) else qp.A, dtype=np.float64)
        # Rows without decision variables are conditions on theta alone: DAQP would drop them, so
        # they are checked here, and only the other rows go to DAQP.
        zero = ~np.any(A != 0.0, axis=1)
        self._rows = np.flatnonzero(~zero)
        self._check = np.flatnonzero(zero)
        self._nz = nz
        keep = self._rows
        self._check_data = (qp.wl[zero], qp.Sl[zero], qp.wu[zero], qp.Su[zero])
        n_rows = keep.size
        bu = np.concatenate([np.minimum(qp.ub, DAQP_INF), np.full(n_rows, DAQP_INF)])
        bl = np.concatenate([np.maximum(qp.lb, -DAQP_INF), np.full(n_rows, -DAQP_INF)])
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
        flag = self._model.setup(H, f0.copy(), np.ascontiguousarray(A[keep]), bu, bl, sense)[0]
        if flag < 0:
            raise SolverError(
                f"DAQP could not set up the QP (exit flag {flag}); the Hessian may be singular. "
                "Add a positive input or input-increment weight."
            )
        # Per-solve vectors from one matrix-vector product: out = M theta + c is laid out as
        # [f (nz) | bupper (nz + rows) | blower (nz + rows)], and the three are views of it.
        nth, n_b = qp.n_parameters, nz + n_rows
        M = np.zeros((nz + 2 * n_b, nth))
        M[:nz] = F.T
        M[2 * nz: nz + n_b] = qp.Su[keep]
        M[nz + n_b + nz:] = qp.Sl[keep]
        self._M = M
        self._renumber = n_rows != qp.n_constraints  # (then DAQP's rows are a subset of the QP's)
        self._c = self._constant(f0, QPBounds(qp.lb, qp.ub, qp.wl, qp.wu))
        self._out = np.empty(nz + 2 * n_b)
        self._views = (self._out[:nz], self._out[nz: nz + n_b], self._out[nz + n_b:])
        # DAQP numbers its constraints like QPResult.active unless rows were set aside above (_renumber)
        self._has_check = bool(self._check.size)
        # exit flag -> (status, message, has a point?), so that solve() does no Enum look-ups
        self._outcomes = {flag: (*daqp_outcome(flag), flag > 0) for flag in DAQP_FLAGS}

    def _constant(self, f0: FloatArray, bounds: QPBounds) -> FloatArray:
        """The constant part c of ``M theta + c`` for the (augmented) linear term f0 and these bounds."""
        keep = self._rows
        wu, wl = (bounds.wu, bounds.wl) if not self._renumber else (bounds.wu[keep], bounds.wl[keep])
        c = np.concatenate([f0, bounds.ub, wu, bounds.lb, wl])
        b = c[f0.shape[0]:]  # the bounds, within DAQP's infinity
        np.minimum(b, DAQP_INF, out=b)
        np.maximum(b, -DAQP_INF, out=b)
        return c

    def _augmented_cost(self, H: Any, F: FloatArray, f0: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The dense Hessian, F and f0 that DAQP solves (with the equality penalty of ``_augmentation``)."""
        Hd = np.array(H.toarray() if sp.issparse(H) else H, dtype=np.float64, order="C")
        if self._augmentation is None:
            return Hd, np.asarray(F), np.asarray(f0)
        rho, AtA, StA, Atw = self._augmentation
        return Hd + rho * AtA, F - rho * StA, f0 - rho * Atw

    def set_cost(self, H: Any, F: FloatArray, f0: FloatArray) -> None:
        """Solve with the Hessian ``H``, linear term ``f0 + F' theta`` from now on (the rows unchanged)."""
        Hd, Fa, fa = self._augmented_cost(H, F, f0)
        flag = self._model.update(H=Hd)
        if flag < 0:
            raise SolverError(f"DAQP could not refactor the new Hessian (exit flag {flag}); it may be singular. "
                              "Keep a positive input or input-increment weight.")
        nz = self._nz
        self._M[:nz] = Fa.T
        self._c[:nz] = fa
        self._cost = (H, F, f0)

    def _theta_conditions_hold(self, theta: FloatArray, check: tuple[FloatArray, ...]) -> bool:
        wl, Sl, wu, Su = check
        lower, upper = wl + Sl @ theta, wu + Su @ theta
        tol = 1e-9 * (1.0 + np.abs(theta).max(initial=0.0))
        return bool(np.all(lower <= tol) and np.all(upper >= -tol))

    def solve(self, theta: FloatArray, active: bool = True, bounds: QPBounds | None = None) -> QPResult:
        if bounds is None:
            c, check = self._c, self._check_data
        else:
            c = self._constant(self._c[: self._nz], bounds)
            zero = self._check
            check = (bounds.wl[zero], self._check_data[1], bounds.wu[zero], self._check_data[3])
        if self._has_check and not self._theta_conditions_hold(theta, check):
            return QPResult(np.full(self._nz, np.nan), float("nan"), Status.INFEASIBLE, 0, 0.0, (),
                            "a constraint that no input can change is violated at this parameter")
        out = self._out
        self._M.dot(theta, out=out)
        np.add(out, c, out=out)
        f, bupper, blower = self._views
        model = self._model
        if not active:  # the lean path of ctrl(x): no timing, no active set
            model.update(f=f, bupper=bupper, blower=blower)
            z, fval, flag, info = model.solve()
            outcome = self._outcomes.get(flag)
            if outcome is not None and outcome[0] is Status.OPTIMAL:
                return tuple.__new__(QPResult, (z, fval, Status.OPTIMAL, info["iterations"], 0.0, (), outcome[1]))
            return self._finish(theta, z, fval, int(flag), info, 0.0, False, bounds)
        start = time.perf_counter()
        model.update(f=f, bupper=bupper, blower=blower)
        z, fval, flag, info = model.solve()
        return self._finish(theta, z, fval, int(flag), info, time.perf_counter() - start, True, bounds)

    def _finish(self, theta: FloatArray, z: FloatArray, fval: float, flag: int, info: Mapping[str, Any],
                elapsed: float, active: bool, bounds: QPBounds | None) -> QPResult:
        outcome = self._outcomes.get(flag)
        status, message, has_point = outcome or (*daqp_outcome(flag), False)
        found: tuple[int, ...] = ()
        if status is Status.OPTIMAL:
            if active:
                index = info["lam"].nonzero()[0]
                found = tuple((self._active_map[index] if self._renumber else index).tolist())
        elif status is Status.INFEASIBLE:
            status, message = self._confirm_infeasible(theta, message, bounds)
        if not has_point:
            z = np.full(self._nz, np.nan)
        if self._augmentation is not None and has_point:  # the objective of the QP as posed (no equality penalty)
            H, F, f0 = self._cost
            fval = 0.5 * float(z @ (H @ z)) + float((f0 + theta @ F) @ z)
        return QPResult(z, float(fval), status, int(info["iterations"]), elapsed, found, message)

    def _confirm_infeasible(self, theta: FloatArray, message: str, bounds: QPBounds | None = None
                            ) -> tuple[Status, str]:
        """INFEASIBLE only when an LP on HiGHS agrees that no z meets the bounds and rows at ``theta``."""
        qp = self._qp
        given = bounds if bounds is not None else QPBounds(qp.lb, qp.ub, qp.wl, qp.wu)
        lower, upper = given.wl + qp.Sl @ theta, given.wu + qp.Su @ theta
        A = np.asarray(qp.A.toarray() if sp.issparse(qp.A) else qp.A, dtype=np.float64)
        eq = qp.equality
        ineq = ~eq
        up, lo = np.isfinite(upper) & ineq, np.isfinite(lower) & ineq
        A_ub = np.vstack([A[up], -A[lo]])
        b_ub = np.concatenate([upper[up], -lower[lo]])
        lp = solve_lp(np.zeros(self._nz), A_ub, b_ub, bounds=(given.lb, given.ub),
                      A_eq=A[eq] if eq.any() else None, b_eq=upper[eq] if eq.any() else None)
        if lp.status is Status.INFEASIBLE:
            return Status.INFEASIBLE, message + " (confirmed by an LP)"
        if lp.status is Status.OPTIMAL:
            f = self._cost[2] + theta @ self._cost[1]
            return Status.NUMERICAL_ERROR, (
                f"{message}, but an LP finds a point that meets every bound and row: DAQP lost accuracy "
                f"(the linear cost term reaches {float(np.abs(f).max(initial=0.0)):.1e})")
        return Status.NUMERICAL_ERROR, f"{message}, not confirmed by an LP ({lp.status.name})"


def _augmentation(qp: ParametricQP) -> tuple[float, FloatArray, FloatArray, FloatArray] | None:
    """``rho/2 |A_eq z - e(theta)|^2`` for the equality rows ``A_eq z = e`` of ``qp``: ``(rho, A_eq' A_eq,
    S' A_eq, A_eq' w)`` with ``e = w + S theta``, added to the Hessian, F and f0 (None without equality rows).

    The term vanishes on every feasible point, so the minimiser and the optimal value are those of ``qp``;
    but a Hessian that is only positive definite on the equalities' null space (the sparse MPC form, whose
    unweighted states make H singular) becomes positive definite, and DAQP solves it by its exact active-set
    iterations instead of its proximal ones (whose answers are good in objective, not in the argmin).
    ``rho`` is the Hessian's scale over the rows' scale (of the design's Hessian; it stays when the cost changes).
    """
    eq = np.flatnonzero(qp.equality)
    if eq.size == 0:
        return None
    Ae: Any = sp.csr_matrix(qp.A)[eq] if sp.issparse(qp.A) else np.asarray(qp.A)[eq]
    H_max = float(abs(qp.H).max()) if sp.issparse(qp.H) else float(np.abs(qp.H).max(initial=0.0))
    A_max = float(abs(Ae).max()) if sp.issparse(Ae) else float(np.abs(Ae).max(initial=0.0))
    w, S = qp.wl[eq], qp.Sl[eq]
    rho = max(H_max, 1.0) / max(A_max ** 2, 1e-300)
    rho = min(max(rho, 1.0), 1e6) if np.isfinite(rho) else 1.0
    AtA = Ae.T @ Ae
    AtA = np.asarray(AtA.toarray() if sp.issparse(AtA) else AtA)
    return rho, AtA, np.asarray((Ae.T @ S).T), np.asarray(Ae.T @ w).reshape(-1)
