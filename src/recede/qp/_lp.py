"""Linear programs through HiGHS directly: one call, or many tiny LPs sharing their constraints.

The set code (support functions, redundancy removal, Chebyshev centres, invariant-set iterations)
solves thousands of LPs that differ only in their cost vector or a few row bounds. ``LinearProgram``
passes the constraint data to one silent ``highspy.Highs`` object once (``passModel``) and then
changes only the cost (``changeColsCost``) or row bounds (``changeRowsBounds``), so every solve
warm-starts from the previous basis (primal simplex after a cost change, dual simplex after a
bound change). ``add_rows`` appends inequalities to a live model (the invariant-set iterations
grow their sets this way), ``maximize_many`` gives support values ``max d' x`` for many directions.
``solve_lp`` is the one-shot form; it reuses one ``Highs`` object per thread.
The HiGHS ``threads`` option is left at its default: HiGHS refuses to run when it disagrees with
the global scheduler another ``Highs`` user (cvxpy, say) already started.

All LPs here minimise ``c' x`` subject to ``A_ub x <= b_ub``, ``A_eq x = b_eq`` and
``lo <= x <= hi``; with ``bounds=None`` the variables are free (unlike ``scipy.optimize.linprog``,
whose default is ``x >= 0``).
"""

from __future__ import annotations

import os
import sys
import threading
from dataclasses import dataclass
from typing import Any

import highspy
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._frozen import view
from .._validate import as_bounds, as_float, as_matrix, as_vector
from ..errors import DimensionError, InvalidParameterError
from ._highs import highs_outcome
from ._status import Status

FloatArray = NDArray[np.float64]

__all__ = ["LPResult", "LinearProgram", "solve_lp"]

_MS = highspy.HighsModelStatus


@dataclass(frozen=True, slots=True)
class LPResult:
    """The outcome of one LP solve.

    Attributes
    ----------
    x : ndarray, shape (n,)
        The minimiser when ``status`` is OPTIMAL; NaN otherwise.
    value : float
        The optimal value ``c' x``; ``+inf`` when infeasible, ``-inf`` when unbounded, NaN on a
        solver failure.
    status : Status
        OPTIMAL, INFEASIBLE, UNBOUNDED, ITERATION_LIMIT or NUMERICAL_ERROR.
    """

    x: FloatArray
    value: float
    status: Status


_SETTLED = (_MS.kOptimal, _MS.kInfeasible, _MS.kUnbounded, _MS.kUnboundedOrInfeasible)
_PRIMAL, _DUAL = 4, 1  # HiGHS simplex_strategy values
_BOUNDS_STRATEGY = _DUAL
_BANNER_SHOWN: list[bool] = []
_LOCAL = threading.local()


def _quiet_construct() -> highspy.Highs:
    """A Highs object; the first construction prints a banner on fd 1, which we swallow."""
    if _BANNER_SHOWN:
        return highspy.Highs()
    _BANNER_SHOWN.append(True)
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):  # pragma: no cover - no real stdout
        return highspy.Highs()
    try:
        with open(os.devnull, "w") as sink:
            os.dup2(sink.fileno(), 1)
            return highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _new_highs() -> highspy.Highs:
    h = _quiet_construct()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("presolve", "off")
    h.setOptionValue("solver", "simplex")
    return h


def _rowwise(A: FloatArray) -> tuple[NDArray[np.int32], NDArray[np.int32], FloatArray]:
    """Row-wise sparse (start, index, value) of a dense matrix, zeros dropped."""
    mask = A != 0.0
    starts = np.zeros(A.shape[0] + 1, dtype=np.int32)
    np.cumsum(mask.sum(axis=1), out=starts[1:])
    index = np.nonzero(mask)[1].astype(np.int32)
    return starts, index, np.ascontiguousarray(A[mask], dtype=np.float64)


def _sparse_matrix(value: Any, name: str, owner: str, n: int | None) -> Any:
    """A scipy.sparse constraint matrix as finite float64 CSR (``n`` columns when given)."""
    M = sp.csr_array(value, dtype=np.float64, copy=True)
    if n is not None and M.shape[1] != n:
        raise DimensionError(f"{name} of {owner} must have shape (p, n) = (any, {n}); got shape {M.shape}.")
    if not np.isfinite(M.data).all():
        raise InvalidParameterError(f"{name} of {owner} must not contain NaN or infinite values.")
    M.eliminate_zeros()
    return M


class LinearProgram:
    """An LP with fixed constraint matrices, solved for many cost vectors or right-hand sides.

    ``minimise c' x  subject to  A_ub x <= b_ub,  A_eq x = b_eq,  lo <= x <= hi``.

    Parameters
    ----------
    A_ub : array_like or scipy.sparse matrix, shape (m, n)
        Inequality matrix (``m`` may be 0; pass ``np.zeros((0, n))``).
    b_ub : array_like, shape (m,)
        Inequality right-hand side; ``+inf`` entries are rows that never bind. NaN and ``-inf``
        are rejected (InvalidParameterError naming ``b_ub``).
    bounds : (lo, hi) pair, optional
        Variable bounds, each a scalar, a vector of ``n`` or None (unbounded); default free
        variables.
    A_eq : array_like or scipy.sparse matrix, shape (p, n), optional
        Equality matrix (a sparse matrix reaches HiGHS row by row, without a dense copy).
    b_eq : array_like, shape (p,), optional
        Equality right-hand side (finite).

    tolerance : float, optional
        Primal and dual feasibility tolerance of the simplex method (HiGHS' default 1e-7 if
        omitted). The set computations use 1e-10 so that support values are exact to about that.

    Notes
    -----
    One silent ``highspy.Highs`` object per instance holds the model; ``solve`` changes only the
    cost and, if asked, the inequality right-hand side, so consecutive solves warm-start.
    HiGHS' "unbounded or infeasible" answer is resolved by a feasibility solve; any other unsettled
    answer (a numerical failure of the warm start) by one cold solve.
    """

    __slots__ = ("_highs", "_n", "_m", "_p", "_b_ub", "_cols", "_rows", "_lower", "_strategy", "_pending")

    def __init__(self, A_ub: Any, b_ub: Any, bounds: Any = None, A_eq: Any = None,
                 b_eq: Any = None, *, tolerance: float | None = None) -> None:
        self._setup(A_ub, b_ub, bounds, A_eq, b_eq, "LinearProgram", None)
        if tolerance is not None:
            tol = as_float(tolerance, "tolerance", owner="LinearProgram", minimum=0.0, strict=True)
            self._highs.setOptionValue("primal_feasibility_tolerance", tol)
            self._highs.setOptionValue("dual_feasibility_tolerance", tol)

    def _setup(self, A_ub: Any, b_ub: Any, bounds: Any, A_eq: Any, b_eq: Any, owner: str,
               highs: highspy.Highs | None, strategy: int = _PRIMAL) -> None:
        sparse = sp.issparse(A_ub) or sp.issparse(A_eq)
        A = _sparse_matrix(A_ub, "A_ub", owner, None) if sp.issparse(A_ub) else as_matrix(A_ub, "A_ub", owner=owner)
        n = A.shape[1]
        b = as_vector(b_ub, "b_ub", owner=owner, size=A.shape[0], label="rows of A_ub",
                      allow_inf=True, broadcast=False)
        if (b == -np.inf).any():
            raise InvalidParameterError(f"b_ub of {owner} must not contain -inf (no point satisfies it).")
        if A_eq is None:
            E = np.zeros((0, n))
            e = np.zeros(0)
            if b_eq is not None:
                raise InvalidParameterError(f"b_eq of {owner} was given without A_eq.")
        else:
            E = _sparse_matrix(A_eq, "A_eq", owner, n) if sp.issparse(A_eq) else as_matrix(
                A_eq, "A_eq", owner=owner, shape=(None, n), labels=("p", "n"))
            if b_eq is None:
                raise InvalidParameterError(f"A_eq of {owner} was given without b_eq.")
            e = as_vector(b_eq, "b_eq", owner=owner, size=E.shape[0], label="rows of A_eq",
                          broadcast=False)
        if n == 0:
            raise DimensionError(f"A_ub of {owner} must have at least one column (variable).")
        if bounds is None:
            lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
        else:
            lo, hi = as_bounds(bounds, "bounds", owner=owner, size=n, label="n")
        if sparse:  # HiGHS takes the rows as they are: no dense copy of a large LP
            full = sp.vstack([sp.csr_array(A), sp.csr_array(E)], format="csr")
            starts, index = full.indptr.astype(np.int32), full.indices.astype(np.int32)
            values = np.ascontiguousarray(full.data, dtype=np.float64)
        else:
            full = np.vstack([A, E])
            starts, index, values = _rowwise(full)
        lp = highspy.HighsLp()
        lp.num_col_ = n
        lp.num_row_ = full.shape[0]
        lp.col_cost_ = np.zeros(n)
        lp.col_lower_ = lo
        lp.col_upper_ = hi
        lp.row_lower_ = np.concatenate([np.full(A.shape[0], -np.inf), e])
        lp.row_upper_ = np.concatenate([b, e])
        lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
        lp.a_matrix_.num_col_ = n
        lp.a_matrix_.num_row_ = full.shape[0]
        lp.a_matrix_.start_ = starts
        lp.a_matrix_.index_ = index
        lp.a_matrix_.value_ = values
        h = _new_highs() if highs is None else highs
        h.clearSolver()
        h.passModel(lp)
        h.setOptionValue("simplex_strategy", strategy)
        self._strategy = strategy
        self._pending = strategy
        self._highs = h
        self._n = n
        self._m = A.shape[0]
        self._p = E.shape[0]
        self._b_ub = b.copy()
        self._cols = np.arange(n, dtype=np.int32)
        self._rows = np.arange(A.shape[0], dtype=np.int32)
        self._lower = np.full(A.shape[0], -np.inf)

    n: int = view("_n", "Number of variables.")

    @property
    def b_ub(self) -> FloatArray:
        """The current inequality right-hand side (a copy)."""
        return self._b_ub.copy()

    n_inequalities: int = view("_m", "Number of inequality rows (those added by ``add_rows`` included).")

    def add_rows(self, A_ub: Any, b_ub: Any) -> None:
        """Append inequality rows ``A_ub x <= b_ub``; the basis is kept (the next solve warm-starts).

        Parameters
        ----------
        A_ub : array_like, shape (k, n)
            New rows (finite; ``k`` may be 0).
        b_ub : array_like, shape (k,)
            Their right-hand side (``+inf`` allowed; NaN and ``-inf`` rejected).
        """
        owner = "LinearProgram.add_rows"
        A = as_matrix(A_ub, "A_ub", owner=owner, shape=(None, self._n), labels=("k", "n"))
        b = as_vector(b_ub, "b_ub", owner=owner, size=A.shape[0], label="rows of A_ub", allow_inf=True,
                      broadcast=False)
        if (b == -np.inf).any():
            raise InvalidParameterError(f"b_ub of {owner} must not contain -inf (no point satisfies it).")
        self._add_rows(A, b)

    def _add_rows(self, A: FloatArray, b: FloatArray) -> None:
        """``add_rows`` without validation (finite A with n columns, b without NaN or -inf)."""
        k = A.shape[0]
        if k == 0:
            return
        starts, index, values = _rowwise(A)
        first = self._m + self._p  # HiGHS index of the next row (equalities sit after the first m rows)
        self._highs.addRows(k, np.full(k, -np.inf), np.minimum(b, highspy.kHighsInf),
                            int(starts[-1]), starts[:-1], index, values)
        self._rows = np.concatenate([self._rows, np.arange(first, first + k, dtype=np.int32)])
        self._b_ub = np.concatenate([self._b_ub, b])
        self._lower = np.full(self._rows.shape[0], -np.inf)
        self._m += k
        self._pending = _BOUNDS_STRATEGY  # new rows cut the basis point off: dual simplex repairs it

    def set_b_ub(self, b_ub: Any, rows: Any = None) -> None:
        """Change the inequality right-hand side, all of it or the listed ``rows``.

        Parameters
        ----------
        b_ub : array_like
            New values (``+inf`` allowed: the row is switched off).
        rows : array_like of int, optional
            Row indices to change; default every row.
        """
        if rows is None:
            idx = np.arange(self._m, dtype=np.int32)
        else:
            idx = np.asarray(rows, dtype=np.int32).reshape(-1)
            if idx.size and (idx.min() < 0 or idx.max() >= self._m):
                raise InvalidParameterError(
                    f"rows of LinearProgram.set_b_ub must be in 0..{self._m - 1}; got {idx.tolist()}.")
        vals = np.asarray(b_ub, dtype=np.float64).reshape(-1)
        if vals.shape[0] != idx.shape[0] or np.isnan(vals).any() or (vals == -np.inf).any():
            raise InvalidParameterError(
                f"b_ub of LinearProgram.set_b_ub must have {idx.shape[0]} entries, none NaN or -inf.")
        if idx.shape[0]:
            self._pending = _BOUNDS_STRATEGY  # the basis stays dual feasible when bounds change
            self._highs.changeRowsBounds(  # type: ignore[attr-defined]
                idx.shape[0], self._rows[idx], self._lower[: idx.shape[0]], vals)
            self._b_ub[idx] = vals

    def solve(self, c: Any) -> LPResult:
        """Minimise ``c' x`` over the current constraints.

        Parameters
        ----------
        c : array_like, shape (n,)
            Cost vector (finite).

        Returns
        -------
        LPResult
        """
        cost = as_vector(c, "c", owner="LinearProgram.solve", size=self._n, label="n")
        return self._solve(cost)

    def _solve(self, cost: FloatArray) -> LPResult:
        h = self._highs
        if self._pending != self._strategy:  # primal after cost changes, dual after bound changes
            h.setOptionValue("simplex_strategy", self._pending)
            self._strategy = self._pending
        self._pending = _PRIMAL
        h.changeColsCost(self._n, self._cols, cost)
        h.run()
        status = h.getModelStatus()
        if status not in _SETTLED:  # a warm start gone wrong (NUMERICAL_ERROR, say): once more, cold
            h.clearSolver()
            h.run()
            status = h.getModelStatus()
        if status == _MS.kOptimal:
            x = np.array(h.getSolution().col_value, dtype=np.float64)
            return LPResult(x, float(h.getInfo().objective_function_value), Status.OPTIMAL)
        if status == _MS.kUnboundedOrInfeasible:
            feasible = self._solve(np.zeros(self._n)).status is Status.OPTIMAL
            h.changeColsCost(self._n, self._cols, cost)
            status = _MS.kUnbounded if feasible else _MS.kInfeasible
        mapped, _ = highs_outcome(status)
        if mapped is Status.OPTIMAL:  # pragma: no cover - handled above
            mapped = Status.NUMERICAL_ERROR
        value = {Status.INFEASIBLE: np.inf, Status.UNBOUNDED: -np.inf}.get(mapped, np.nan)
        return LPResult(np.full(self._n, np.nan), float(value), mapped)

    def minimize_many(self, costs: Any, *, return_x: bool = False) -> Any:
        """Minimise ``c' x`` for every row ``c`` of ``costs``, warm-starting each solve.

        Parameters
        ----------
        costs : array_like, shape (k, n)
            One cost vector per row.
        return_x : bool, default False
            Also return the minimisers.

        Returns
        -------
        values : ndarray, shape (k,)
            Optimal values (``+inf`` infeasible, ``-inf`` unbounded, NaN on failure).
        statuses : list of Status
        x : ndarray, shape (k, n)
            Only with ``return_x``: one minimiser per row (NaN where the status is not OPTIMAL).
        """
        C = as_matrix(costs, "costs", owner="LinearProgram.minimize_many", shape=(None, self._n),
                      labels=("k", "n"))
        values = np.empty(C.shape[0])
        X = np.full(C.shape, np.nan) if return_x else None
        statuses: list[Status] = []
        for i in range(C.shape[0]):
            res = self._solve(C[i])
            values[i] = res.value
            statuses.append(res.status)
            if X is not None:
                X[i] = res.x
            if res.status is Status.INFEASIBLE:  # every other cost is infeasible too
                values[i + 1:] = np.inf
                statuses.extend([Status.INFEASIBLE] * (C.shape[0] - i - 1))
                break
        return (values, statuses, X) if return_x else (values, statuses)

    def __repr__(self) -> str:
        return f"LinearProgram(n={self._n}, inequalities={self._m}, equalities={self._p})"


def _shared_highs() -> highspy.Highs:
    """One Highs object per thread, reused by every one-shot LP."""
    h = getattr(_LOCAL, "highs", None)
    if h is None:
        h = _new_highs()
        _LOCAL.highs = h
    return h


def shared_program(A_ub: FloatArray, b_ub: FloatArray, bounds: Any = None) -> LinearProgram:
    """A LinearProgram on the thread's shared Highs object (valid until the next shared use).

    For library code that solves a batch of LPs and discards the program before building the
    next one: it saves constructing a Highs object per batch.
    """
    program = LinearProgram.__new__(LinearProgram)
    program._setup(A_ub, b_ub, bounds, None, None, "LinearProgram", _shared_highs())
    return program


def solve_lp(c: Any, A_ub: Any, b_ub: Any, bounds: Any = None, A_eq: Any = None,
             b_eq: Any = None) -> LPResult:
    """Solve one LP ``min c' x  s.t.  A_ub x <= b_ub, A_eq x = b_eq, lo <= x <= hi`` with HiGHS.

    Parameters
    ----------
    c : array_like, shape (n,)
        Cost vector.
    A_ub : array_like or scipy.sparse matrix, shape (m, n)
        Inequality matrix (may have 0 rows).
    b_ub : array_like, shape (m,)
        Inequality right-hand side (``+inf`` allowed).
    bounds : (lo, hi) pair, optional
        Variable bounds (scalars, vectors or None); default free variables.
    A_eq : array_like or scipy.sparse matrix, shape (p, n), optional
        Equality matrix. With a sparse ``A_ub`` or ``A_eq`` the rows reach HiGHS without a dense copy and
        the LP is solved by presolve and the interior-point method with crossover (for large LPs; dense
        ones go to a shared warm-started simplex).
    b_eq : array_like, shape (p,), optional
        Equality right-hand side.

    Returns
    -------
    LPResult
        ``x``, ``value`` and ``status`` (INFEASIBLE and UNBOUNDED are reported, never raised).

    Raises
    ------
    InvalidParameterError, DimensionError
        Non-numeric, NaN or mis-shaped data (the message names the argument).

    See Also
    --------
    LinearProgram : the same LP solved for many costs with warm starts.
    """
    cost = as_vector(c, "c", owner="solve_lp")
    A = _sparse_matrix(A_ub, "A_ub", "solve_lp", None) if sp.issparse(A_ub) else as_matrix(
        A_ub, "A_ub", owner="solve_lp")
    if A.shape[0] * A.shape[1] == 0 and A.shape[1] != cost.shape[0]:
        A = np.zeros((A.shape[0], cost.shape[0]))
    if A.shape[1] != cost.shape[0]:
        raise DimensionError(
            f"A_ub of solve_lp must have n={cost.shape[0]} columns to match c; got shape {A.shape}.")
    program = LinearProgram.__new__(LinearProgram)
    sparse = sp.issparse(A) or sp.issparse(A_eq)
    if sparse:
        program._setup(A, b_ub, bounds, A_eq, b_eq, "solve_lp", _large_highs(), _DUAL)
    else:
        program._setup(A, b_ub, bounds, A_eq, b_eq, "solve_lp", _shared_highs())
    return program._solve(cost)


def _large_highs() -> highspy.Highs:
    """A Highs object for one large sparse LP: presolve, then the interior-point method with crossover (a
    vertex solution; the crossover's simplex is the dual one), several times faster than a cold primal
    simplex on such LPs; feasibility tolerances 1e-9 (HiGHS' default 1e-7) as the set code uses."""
    h = _new_highs()
    h.setOptionValue("presolve", "on")
    h.setOptionValue("solver", "ipm")
    h.setOptionValue("primal_feasibility_tolerance", 1e-9)
    h.setOptionValue("dual_feasibility_tolerance", 1e-9)
    return h


# Build the calling thread's solver now: HiGHS prints its banner on the first construction in a
# process, and doing that here (quietly) keeps every later ``highspy.Highs()`` silent too.
_shared_highs()
