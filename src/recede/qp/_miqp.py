"""Mixed-integer QPs and LPs with binary variables: one data type, three solvers, one result type.

The problem (binary variables named by index; every other variable continuous)::

    min_z  1/2 z' H z + f' z
    s.t.   lb <= z <= ub,   lower <= A z <= upper,   z_i in {0, 1} for i in binary

``H = None`` makes it a MILP. Solvers (``MIQPSolver(problem, solver=...)``):

``"daqp"``   MIQP by DAQP's own branch-and-bound (binary constraints, sense flag 16), in C
``"bnb"``    MIQP by our branch-and-bound (best-first, bound pruning) over DAQP relaxations on one
             persistent workspace; it takes an incumbent (a binary assignment) as its first bound
``"highs"``  MILP by HiGHS' MIP solver; an incumbent is passed as a MIP start (``setSolution``)

A solver is set up once and then solved for new ``f``, ``lower``, ``upper`` vectors (the MPC
per-step path). Infeasibility is reported in ``MIQPResult.status``, never raised.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import daqp
import highspy
import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen
from .._validate import as_choice, as_int, as_matrix, as_vector, check_psd, describe
from ..errors import DimensionError, InvalidParameterError
from ._daqp import DAQP_INF as _DAQP_INF
from ._daqp import daqp_outcome
from ._highs import highs_outcome
from ._lp import _quiet_construct, _rowwise
from ._status import Status

FloatArray = NDArray[np.float64]

__all__ = ["MIQP", "MIQPResult", "MIQPSolver", "solve_miqp", "MIQP_SOLVERS"]

MIQP_SOLVERS = ("daqp", "bnb", "highs")
_INT_TOL = 1e-6  # a relaxed binary within this of 0 or 1 counts as integral


class MIQP(Frozen):
    """A mixed-integer QP (or LP, ``H=None``) with binary variables; see the module docstring.

    Parameters
    ----------
    H : array_like, shape (n, n), or None
        Symmetric positive semidefinite Hessian; None for a MILP.
    f : array_like, shape (n,)
        Linear cost.
    A : array_like, shape (m, n)
        Row matrix (m may be 0).
    lower, upper : array_like, shape (m,)
        Row bounds (infinities allowed; ``lower == upper`` is an equality row).
    lb, ub : array_like, shape (n,), optional
        Simple bounds (default free). Binary variables get ``[0, 1]`` intersected with these.
    binary : sequence of int
        Indices of the binary variables.
    """

    __slots__ = ("H", "f", "A", "lower", "upper", "lb", "ub", "binary")
    H: FloatArray | None
    f: FloatArray
    A: FloatArray
    lower: FloatArray
    upper: FloatArray
    lb: FloatArray
    ub: FloatArray
    binary: NDArray[np.intp]
    _immutable = "MIQP is immutable; build a new one."
    _fields = ("H", "f", "A", "lower", "upper", "lb", "ub", "binary")

    def __init__(self, H: Any, f: Any, A: Any, lower: Any, upper: Any, lb: Any = None, ub: Any = None, *,
                 binary: Any = ()) -> None:
        owner = "MIQP"
        f_ = as_vector(f, "f", owner=owner)
        n = f_.shape[0]
        H_ = None
        if H is not None:
            H_ = as_matrix(H, "H", owner=owner, shape=(n, n), labels=("n", "n"))
            check_psd(H_, "H", owner=owner)
            H_ = 0.5 * (H_ + H_.T)
        A_ = np.zeros((0, n)) if A is None else as_matrix(A, "A", owner=owner)
        if A_.size == 0:
            A_ = np.zeros((A_.shape[0] if A_.shape[1] in (0, n) else 0, n))
        if A_.shape[1] != n:
            raise DimensionError(f"A of {owner} must have n={n} columns to match f; got shape {A_.shape}.")
        m = A_.shape[0]
        lo = as_vector(np.full(m, -np.inf) if lower is None else lower, "lower", owner=owner, size=m,
                       label="rows of A", allow_inf=True)
        hi = as_vector(np.full(m, np.inf) if upper is None else upper, "upper", owner=owner, size=m,
                       label="rows of A", allow_inf=True)
        lb_ = as_vector(np.full(n, -np.inf) if lb is None else lb, "lb", owner=owner, size=n, label="n",
                        allow_inf=True)
        ub_ = as_vector(np.full(n, np.inf) if ub is None else ub, "ub", owner=owner, size=n, label="n",
                        allow_inf=True)
        for name, l, u in (("lower/upper", lo, hi), ("lb/ub", lb_, ub_)):
            if (l > u).any():
                i = int(np.argmax(l > u))
                raise InvalidParameterError(f"{name} of {owner} has lower > upper at entry {i} "
                                            f"({l[i]:g} > {u[i]:g}).")
        idx = np.asarray(binary, dtype=np.intp).reshape(-1) if len(binary) else np.zeros(0, dtype=np.intp)
        if idx.size and (idx.min() < 0 or idx.max() >= n or np.unique(idx).size != idx.size):
            raise InvalidParameterError(f"binary of {owner} must hold distinct indices in 0..{n - 1}; "
                                        f"got {describe(idx)}.")
        idx = np.sort(idx)
        lb_[idx] = np.maximum(lb_[idx], 0.0)
        ub_[idx] = np.minimum(ub_[idx], 1.0)
        if (lb_[idx] > ub_[idx]).any():
            raise InvalidParameterError(f"lb/ub of {owner} exclude both 0 and 1 for a binary variable.")
        for name, value in (("H", H_), ("f", f_), ("A", A_), ("lower", lo), ("upper", hi), ("lb", lb_),
                            ("ub", ub_), ("binary", idx)):
            if value is not None:
                value.flags.writeable = False
            object.__setattr__(self, name, value)

    @property
    def n_variables(self) -> int:
        """Number of variables n."""
        return int(self.f.shape[0])

    @property
    def n_constraints(self) -> int:
        """Number of rows m of A."""
        return int(self.A.shape[0])

    @property
    def n_binary(self) -> int:
        """Number of binary variables."""
        return int(self.binary.shape[0])

    @property
    def is_linear(self) -> bool:
        """True for a MILP (no Hessian, or an all-zero one)."""
        return self.H is None or not np.any(self.H)

    def objective(self, z: Any) -> float:
        """``1/2 z' H z + f' z`` at z."""
        za = np.asarray(z, dtype=np.float64)
        quad = 0.0 if self.H is None else 0.5 * float(za @ self.H @ za)
        return quad + float(self.f @ za)

    def __repr__(self) -> str:
        kind = "MILP" if self.is_linear else "MIQP"
        return f"MIQP({kind}: {self.n_variables} variables ({self.n_binary} binary), {self.n_constraints} rows)"


class MIQPResult(NamedTuple):
    """What a mixed-integer solve returns (QPResult's fields, plus the branch-and-bound node count).

    ``z`` is the minimiser (binaries exactly 0.0 or 1.0) when ``status`` is OPTIMAL, the best integer-
    feasible point found when it is INACCURATE (unproven optimum, or DAQP's inexact flag), NaN otherwise;
    ``objective`` is ``1/2 z'Hz + f'z`` (``+inf`` when infeasible); ``iterations`` counts the QP/LP
    solver's iterations over all nodes where the solver reports them; ``nodes`` is the number of
    branch-and-bound nodes; ``solve_time`` is wall time in seconds.
    """

    z: FloatArray
    objective: float
    status: Status
    iterations: int
    solve_time: float
    nodes: int
    message: str


def _failed(n: int, status: Status, iterations: int, elapsed: float, nodes: int, message: str) -> MIQPResult:
    value = {Status.INFEASIBLE: np.inf, Status.UNBOUNDED: -np.inf}.get(status, np.nan)
    return MIQPResult(np.full(n, np.nan), float(value), status, iterations, elapsed, nodes, message)


class MIQPSolver(Frozen):
    """A mixed-integer problem set up once on one solver, then solved for new vectors.

    Parameters
    ----------
    problem : MIQP
        The problem; its ``f``, ``lower``, ``upper`` are the defaults of :meth:`solve`.
    solver : {"daqp", "bnb", "highs"}, default "daqp" for a MIQP, "highs" for a MILP
        See the module docstring. ``"highs"`` needs a MILP; ``"daqp"`` and ``"bnb"`` a MIQP.
    options : mapping, optional
        ``"daqp"``: DAQP settings; ``"bnb"``: DAQP settings plus ``max_nodes`` (default 100000);
        ``"highs"``: HiGHS options (``mip_rel_gap`` defaults to 1e-9 here, not HiGHS' 1e-4).
    """

    __slots__ = ("problem", "solver", "_impl")
    problem: MIQP
    solver: str
    _impl: Any
    _immutable = "MIQPSolver is immutable."

    def __init__(self, problem: MIQP, solver: str | None = None, options: Mapping[str, Any] | None = None) -> None:
        owner = "MIQPSolver"
        if not isinstance(problem, MIQP):
            raise InvalidParameterError(f"The 'problem' parameter of {owner} must be a MIQP; got {describe(problem)}.")
        if solver is None:
            solver = "highs" if problem.is_linear else "daqp"
        as_choice(solver, "solver", owner=owner, choices=MIQP_SOLVERS)
        if solver == "highs" and not problem.is_linear:
            raise InvalidParameterError(
                f"The 'solver' parameter of {owner} is 'highs', which solves MILPs only, but the problem has a "
                "nonzero H; use solver='daqp' or 'bnb'.")
        if solver != "highs" and problem.H is None:
            raise InvalidParameterError(
                f"The 'solver' parameter of {owner} is {solver!r}, a MIQP solver, but the problem is a MILP (H=None); "
                "use solver='highs'.")
        impl: _Daqp | _BranchAndBound | _Highs
        if solver == "highs":
            impl = _Highs(problem, options)
        elif solver == "daqp":
            impl = _Daqp(problem, options)
        else:
            impl = _BranchAndBound(problem, options)
        object.__setattr__(self, "problem", problem)
        object.__setattr__(self, "solver", solver)
        object.__setattr__(self, "_impl", impl)

    def solve(self, f: Any = None, lower: Any = None, upper: Any = None, *, incumbent: Any = None) -> MIQPResult:
        """Solve with new cost and row bounds (None keeps the problem's own).

        Parameters
        ----------
        f : array_like, shape (n,), optional
            Linear cost.
        lower, upper : array_like, shape (m,), optional
            Row bounds.
        incumbent : array_like, shape (n_binary,) or (n,), optional
            A guess of the binaries (in the order of ``problem.binary``) or of all of z: ``"bnb"`` solves the
            QP with those binaries fixed and uses it as the first bound, ``"highs"`` passes it as a MIP start;
            ``"daqp"`` ignores it (its branch-and-bound has no incumbent input).

        Returns
        -------
        MIQPResult
        """
        p = self.problem
        n, m = p.n_variables, p.n_constraints
        f_ = p.f if f is None else as_vector(f, "f", owner="MIQPSolver.solve", size=n, label="n")
        lo = p.lower if lower is None else as_vector(lower, "lower", owner="MIQPSolver.solve", size=m,
                                                     label="rows of A", allow_inf=True)
        hi = p.upper if upper is None else as_vector(upper, "upper", owner="MIQPSolver.solve", size=m,
                                                     label="rows of A", allow_inf=True)
        guess = None
        if incumbent is not None:
            arr = np.asarray(incumbent, dtype=np.float64).reshape(-1)
            if arr.shape[0] == n:
                arr = arr[p.binary]
            if arr.shape[0] != p.n_binary or not np.isfinite(arr).all():
                raise DimensionError(f"incumbent of MIQPSolver.solve must have n_binary={p.n_binary} or n={n} "
                                     f"finite entries; got {describe(np.asarray(incumbent))}.")
            guess = (arr > 0.5).astype(np.float64)
        if (lo > hi).any():
            return _failed(n, Status.INFEASIBLE, 0, 0.0, 0, "a row has lower bound above upper bound")
        return self._impl.solve(f_, lo, hi, guess)

    def __repr__(self) -> str:
        return f"MIQPSolver(solver={self.solver!r}; {self.problem!r})"


def solve_miqp(problem: MIQP, *, solver: str | None = None, incumbent: Any = None,
               options: Mapping[str, Any] | None = None) -> MIQPResult:
    """Solve one mixed-integer QP/LP (``MIQPSolver(problem, solver, options).solve(incumbent=incumbent)``).

    Parameters
    ----------
    problem : MIQP
        The problem.
    solver : {"daqp", "bnb", "highs"}, optional
        Default "daqp" for a MIQP, "highs" for a MILP.
    incumbent : array_like, optional
        A binary guess (see :meth:`MIQPSolver.solve`).
    options : mapping, optional
        Solver settings (see :class:`MIQPSolver`).

    Returns
    -------
    MIQPResult
    """
    return MIQPSolver(problem, solver, options).solve(incumbent=incumbent)


# -- DAQP -------------------------------------------------------------------------------------------

def _daqp_model(p: MIQP, options: Mapping[str, Any] | None, binary_sense: bool,
                extra: Sequence[str] = ()) -> tuple[Any, NDArray[np.int32], dict[str, Any]]:
    """A DAQP model on the problem's data (bounds first, then rows); returns it, its sense vector and the
    options DAQP did not take (those named in ``extra``)."""
    n, m = p.n_variables, p.n_constraints
    assert p.H is not None
    model = daqp.Model()
    settings = model.settings
    settings["presolve"] = 0  # DAQP's presolve drops rows judged redundant at setup-time bounds; ours change
    rest: dict[str, Any] = {}
    for key, value in (options or {}).items():
        if key in extra:
            rest[key] = value
        elif key in settings:
            settings[key] = value
        else:
            raise InvalidParameterError(f"options for the MIQP solver have unknown key {key!r}; it takes "
                                        f"{sorted([*settings, *extra])}.")
    model.settings = settings
    sense = np.zeros(n + m, dtype=np.int32)
    if binary_sense:
        sense[p.binary] = 16
    sense[n:][p.lower == p.upper] = 5
    bu = np.clip(np.concatenate([p.ub, p.upper]), -_DAQP_INF, _DAQP_INF)
    bl = np.clip(np.concatenate([p.lb, p.lower]), -_DAQP_INF, _DAQP_INF)
    flag = model.setup(np.array(p.H, order="C"), p.f.copy(), np.array(p.A, order="C"), bu, bl, sense.copy())[0]
    if flag < 0:
        raise InvalidParameterError(f"DAQP could not set up the MIQP (exit flag {flag}).")
    return model, sense, rest


class _Daqp:
    """DAQP's branch-and-bound on binary simple bounds."""

    def __init__(self, p: MIQP, options: Mapping[str, Any] | None) -> None:
        self.p = p
        self.options = options
        self.model, self.sense, _ = _daqp_model(p, options, True)
        self.bu = np.clip(p.ub, -_DAQP_INF, _DAQP_INF)
        self.bl = np.clip(p.lb, -_DAQP_INF, _DAQP_INF)
        self.certifier: _BranchAndBound | None = None

    def solve(self, f: FloatArray, lower: FloatArray, upper: FloatArray, guess: FloatArray | None) -> MIQPResult:
        p = self.p
        bu = np.concatenate([self.bu, np.clip(upper, -_DAQP_INF, _DAQP_INF)])
        bl = np.concatenate([self.bl, np.clip(lower, -_DAQP_INF, _DAQP_INF)])
        start = time.perf_counter()
        # the sense vector is passed each time: DAQP would otherwise start from the previous solve's state
        self.model.update(f=f.copy(), bupper=bu, blower=bl, sense=self.sense.copy())
        z, fval, flag, info = self.model.solve()
        elapsed = time.perf_counter() - start
        status, message = daqp_outcome(int(flag))
        nodes, iters = int(info.get("nodes", 0)), int(info.get("iterations", 0))
        if status is not Status.OPTIMAL and status is not Status.INACCURATE:
            return _failed(p.n_variables, status, iters, elapsed, nodes, message)
        z = np.array(z, dtype=np.float64)
        z[p.binary] = np.round(z[p.binary])
        if status is Status.INACCURATE:
            return self._certify(f, lower, upper, z, message, iters, nodes, elapsed)
        return MIQPResult(z, _value(p, f, z), status, iters, elapsed, nodes, message)

    def _certify(self, f: FloatArray, lower: FloatArray, upper: FloatArray, z: FloatArray, message: str,
                 iters: int, nodes: int, elapsed: float) -> MIQPResult:
        """DAQP's B&B regularises singular Hessians and then only bounds its suboptimality (exit flag 4):
        prove or improve its answer by our branch-and-bound, with DAQP's binaries as the incumbent."""
        if self.certifier is None:
            self.certifier = _BranchAndBound(self.p, self.options)
        res = self.certifier.solve(f, lower, upper, z[self.p.binary])
        total = elapsed + res.solve_time
        if res.status is Status.OPTIMAL:
            return res._replace(iterations=iters + res.iterations, nodes=nodes + res.nodes, solve_time=total,
                                message=f"{message}; proved optimal by branch-and-bound ({res.nodes} node(s))")
        return MIQPResult(z, _value(self.p, f, z), Status.INACCURATE, iters + res.iterations, total,
                          nodes + res.nodes, f"{message}; branch-and-bound could not prove it ({res.message})")


def _value(p: MIQP, f: FloatArray, z: FloatArray) -> float:
    quad = 0.0 if p.H is None else 0.5 * float(z @ p.H @ z)
    return quad + float(f @ z)


# -- our branch-and-bound over DAQP relaxations -----------------------------------------------------

class _BranchAndBound:
    """Best-first branch-and-bound: each node fixes some binaries; its relaxation is one DAQP solve on the
    persistent workspace (only the bounds change, so DAQP warm-starts from the previous working set).
    Children are bounded by their parent's relaxation value; a node whose bound is not below the incumbent
    (less a tolerance) is pruned, and the search stops when the best open bound reaches the incumbent."""

    def __init__(self, p: MIQP, options: Mapping[str, Any] | None) -> None:
        self.p = p
        self.model, self.sense, rest = _daqp_model(p, options, False, extra=("max_nodes",))
        self.max_nodes = as_int(rest.get("max_nodes", 100_000), "max_nodes", owner="MIQPSolver", minimum=1)
        self.bu0 = np.clip(p.ub, -_DAQP_INF, _DAQP_INF)
        self.bl0 = np.clip(p.lb, -_DAQP_INF, _DAQP_INF)
        self.reset = False

    def _relax(self, f: FloatArray, rows: tuple[FloatArray, FloatArray], fixed: dict[int, float],
               first: bool) -> tuple[Status, FloatArray, float, int]:
        bu, bl = self.bu0.copy(), self.bl0.copy()
        for i, v in fixed.items():
            bu[i] = bl[i] = v
        model = self.model
        data: dict[str, Any] = {"bupper": np.concatenate([bu, rows[1]]), "blower": np.concatenate([bl, rows[0]])}
        if first:
            data["f"] = f.copy()
        if self.reset or first:  # start a solve, or follow a failed node, from no active constraint
            data["sense"] = self.sense.copy()
        model.update(**data)
        z, fval, flag, info = model.solve()
        status, _ = daqp_outcome(int(flag))
        iterations = int(info.get("iterations", 0))
        self.reset = status is not Status.OPTIMAL
        return status, np.asarray(z, dtype=np.float64), float(fval), iterations

    def solve(self, f: FloatArray, lower: FloatArray, upper: FloatArray, guess: FloatArray | None) -> MIQPResult:
        p = self.p
        binary = p.binary
        rows = (np.clip(lower, -_DAQP_INF, _DAQP_INF), np.clip(upper, -_DAQP_INF, _DAQP_INF))
        start = time.perf_counter()
        best, best_z, iters, nodes = np.inf, None, 0, 0
        first = True
        if guess is not None:
            status, z, fval, it = self._relax(f, rows, dict(zip(binary.tolist(), guess.tolist())), True)
            first, iters, nodes = False, iters + it, 1
            if status is Status.OPTIMAL:
                best, best_z = fval, z
        tol = 1e-9
        counter = 0
        heap: list[tuple[float, int, int, dict[int, float]]] = [(-np.inf, 0, counter, {})]
        failure: Status | None = None
        while heap:
            bound, depth, _, fixed = heapq.heappop(heap)
            if bound >= best - tol * (1.0 + abs(best)):
                break  # best-first: every open node is at least as bad
            if nodes >= self.max_nodes:
                failure = Status.ITERATION_LIMIT
                break
            status, z, fval, it = self._relax(f, rows, fixed, first)
            first = False
            nodes, iters = nodes + 1, iters + it
            if status is Status.INFEASIBLE:
                continue
            if status is not Status.OPTIMAL:
                failure = status
                continue
            if fval >= best - tol * (1.0 + abs(best)):
                continue
            values = z[binary]
            frac = np.abs(values - np.round(values))
            if frac.max(initial=0.0) <= _INT_TOL:
                polished = True
                if fixed.keys() != set(binary.tolist()) and frac.max(initial=0.0) > 0.0:
                    # integral up to the tolerance: polish with the binaries fixed exactly
                    exact = dict(zip(binary.tolist(), np.round(values).tolist()))
                    status, zp, fp, it = self._relax(f, rows, exact, False)
                    nodes, iters = nodes + 1, iters + it
                    polished = status is Status.OPTIMAL
                    if polished:
                        z, fval = zp, fp
                if polished:
                    if fval < best:
                        best, best_z = fval, z
                    continue
                # the rounded binaries are infeasible (the relaxation leaned on a tiny fraction): branch
            j = int(binary[int(np.argmax(frac))])
            near = float(np.round(z[j]))
            for value in (near, 1.0 - near):  # the nearer side first among equal bounds
                counter += 1
                heapq.heappush(heap, (fval, -(depth + 1), counter, {**fixed, j: value}))
        elapsed = time.perf_counter() - start
        if best_z is None:
            status = failure or Status.INFEASIBLE
            return _failed(p.n_variables, status, iters, elapsed, nodes, f"branch-and-bound: {status.name.lower()} "
                           f"after {nodes} node(s)")
        if failure is Status.ITERATION_LIMIT:  # an integer-feasible incumbent, optimality not proven
            z = best_z.copy()
            z[binary] = np.round(z[binary])
            return MIQPResult(z, _value(p, f, z), Status.INACCURATE, iters, elapsed, nodes,
                              f"branch-and-bound: node limit {self.max_nodes} reached (z is the incumbent)")
        z = best_z.copy()
        z[binary] = np.round(z[binary])
        return MIQPResult(z, _value(p, f, z), Status.OPTIMAL, iters, elapsed, nodes,
                          f"branch-and-bound: optimal after {nodes} node(s)")


# -- HiGHS MILP --------------------------------------------------------------------------------------

class _Highs:
    """HiGHS' MIP solver; the model is passed once, then only costs and row bounds change."""

    def __init__(self, p: MIQP, options: Mapping[str, Any] | None) -> None:
        self.p = p
        n, m = p.n_variables, p.n_constraints
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = n, m
        lp.col_cost_ = p.f.copy()
        lp.col_lower_, lp.col_upper_ = p.lb.copy(), p.ub.copy()
        lp.row_lower_, lp.row_upper_ = p.lower.copy(), p.upper.copy()
        starts, index, values = _rowwise(p.A)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
        lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = n, m
        lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = starts, index, values
        kinds = [highspy.HighsVarType.kContinuous] * n
        for i in p.binary.tolist():
            kinds[i] = highspy.HighsVarType.kInteger
        lp.integrality_ = kinds
        h = _quiet_construct()
        h.setOptionValue("output_flag", False)
        settings = {"mip_rel_gap": 1e-9, "mip_abs_gap": 1e-9, **(options or {})}
        for key, value in settings.items():
            if h.setOptionValue(key, value) != highspy.HighsStatus.kOk:
                raise InvalidParameterError(f"options for HiGHS: {key!r}={value!r} was rejected.")
        h.passModel(lp)
        self.h = h
        self.cols = np.arange(n, dtype=np.int32)
        self.rows = np.arange(m, dtype=np.int32)

    def solve(self, f: FloatArray, lower: FloatArray, upper: FloatArray, guess: FloatArray | None) -> MIQPResult:
        p, h = self.p, self.h
        n, m = p.n_variables, p.n_constraints
        start = time.perf_counter()
        h.changeColsCost(n, self.cols, np.array(f))
        if m:
            h.changeRowsBounds(m, self.rows, lower, upper)  # type: ignore[attr-defined]
        if guess is not None:
            h.setSolution(p.n_binary, p.binary.astype(np.int32), guess)
        h.run()
        status = h.getModelStatus()
        elapsed = time.perf_counter() - start
        info = h.getInfo()
        nodes = int(getattr(info, "mip_node_count", 0))
        iters = int(getattr(info, "simplex_iteration_count", 0))
        mapped, message = highs_outcome(status)
        if mapped is Status.OPTIMAL:
            z = np.array(h.getSolution().col_value, dtype=np.float64)
            z[p.binary] = np.round(z[p.binary])
            return MIQPResult(z, _value(p, f, z), Status.OPTIMAL, iters, elapsed, nodes, message)
        if status == highspy.HighsModelStatus.kUnboundedOrInfeasible:  # decide by the zero-cost problem
            h.changeColsCost(n, self.cols, np.zeros(n))
            h.run()
            feasible = h.getModelStatus() == highspy.HighsModelStatus.kOptimal
            h.changeColsCost(n, self.cols, np.array(f))
            mapped = Status.UNBOUNDED if feasible else Status.INFEASIBLE
            message += "; the zero-cost problem is " + ("feasible" if feasible else "infeasible")
        return _failed(n, mapped, iters, elapsed, nodes, message)
