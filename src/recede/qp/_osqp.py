"""OSQP (sparse ADMM): its status values, its settings, and the backend on a persistent ``osqp.OSQP``.

The status table follows OSQP 1.x's ``osqp_api_constants.h`` (``SolverStatus`` in Python). ``SOLVED``
meets ``eps_abs``/``eps_rel``; ``SOLVED_INACCURATE`` is INACCURATE (its point is returned); an
infeasibility certificate that only meets the looser tolerance is a NUMERICAL_ERROR, not a verdict.
OSQP prints some polishing messages even with ``verbose=False`` (its Python module writes them to
``sys.stdout``); ``quiet_stdout`` swaps ``sys.stdout`` for a sink around a solve (one solve at a time,
under a lock; another thread's printing in that window is lost too).
"""

from __future__ import annotations

import contextlib
import io
import sys
import threading
import time
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from ..errors import InvalidParameterError
from ._parametric import ParametricQP, QPBounds, QPResult
from ._status import Status

FloatArray = NDArray[np.float64]

__all__ = ["OSQP_FLAGS", "OSQP_DEFAULTS", "osqp_outcome", "quiet_stdout", "OsqpBackend"]

OSQP_FLAGS: dict[int, tuple[Status, str]] = {
    1: (Status.OPTIMAL, "solved"),
    2: (Status.INACCURATE, "solved inaccurate (tolerances met only loosely)"),
    3: (Status.INFEASIBLE, "primal infeasible"),
    4: (Status.NUMERICAL_ERROR, "primal infeasible inaccurate (certificate below tolerance)"),
    5: (Status.UNBOUNDED, "dual infeasible"),
    6: (Status.NUMERICAL_ERROR, "dual infeasible inaccurate (certificate below tolerance)"),
    7: (Status.ITERATION_LIMIT, "maximum iterations reached"),
    8: (Status.ITERATION_LIMIT, "time limit reached"),
    9: (Status.NUMERICAL_ERROR, "problem nonconvex"),
    10: (Status.NUMERICAL_ERROR, "interrupted"),
    11: (Status.NUMERICAL_ERROR, "unsolved"),
}

OSQP_DEFAULTS: dict[str, Any] = {
    "eps_abs": 1e-8, "eps_rel": 1e-8, "eps_prim_inf": 1e-9, "eps_dual_inf": 1e-9,
    "polishing": True, "polish_refine_iter": 10, "max_iter": 200_000, "warm_starting": True,
    "verbose": False,
}


def osqp_outcome(status_val: int) -> tuple[Status, str]:
    """``(Status, message)`` for an OSQP status value; one OSQP 1.x does not define is NUMERICAL_ERROR."""
    status, meaning = OSQP_FLAGS.get(status_val, (Status.NUMERICAL_ERROR, "not a status value of OSQP 1.x"))
    return status, f"OSQP: {meaning}"


_LOCK = threading.Lock()


class _Discard(io.TextIOBase):
    """A text stream that drops what is written to it."""

    def write(self, text: str) -> int:
        return len(text)


_DISCARD = _Discard()


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Discard what is printed on ``sys.stdout`` inside the block (OSQP's Python module prints through it)."""
    with _LOCK:
        saved = sys.stdout
        sys.stdout = _DISCARD
        try:
            yield
        finally:
            sys.stdout = saved


class OsqpBackend:
    """OSQP on the sparse data, simple bounds as identity rows on top of A, polished.

    ``solve(theta, bounds=QPBounds(...))`` solves with other constant bound vectors (same rows); ``set_cost``
    changes the Hessian and the linear term: OSQP's ``update(Px=...)`` (a numeric refactorisation of its KKT
    matrix) when the new Hessian's pattern lies within the one set up, else a new setup on the new Hessian.
    """

    name = "osqp"

    def __init__(self, qp: ParametricQP, options: Mapping[str, Any] | None = None) -> None:
        nz = qp.n_variables
        self._nz = nz
        self._qp = qp
        self._A = sp.vstack([sp.identity(nz, format="csc"), sp.csc_matrix(qp.A)], format="csc")
        l_, u_ = np.concatenate([qp.lb, qp.wl]), np.concatenate([qp.ub, qp.wu])
        settings = dict(OSQP_DEFAULTS)
        settings.update(options or {})
        self._settings = settings
        self._setup(qp.H, qp.f0, l_, u_)
        # Per-solve vectors from one matrix-vector product: out = M theta + c is laid out as
        # [q (nz) | l (nz + rows) | u (nz + rows)], and the three are views of it.
        nth, n_b = qp.n_parameters, nz + qp.n_constraints
        M = np.zeros((nz + 2 * n_b, nth))
        M[:nz] = qp.F.T
        M[2 * nz: nz + n_b] = qp.Sl
        M[nz + n_b + nz:] = qp.Su
        self._M = M
        self._c = np.concatenate([qp.f0, l_, u_])
        self._out = np.empty(nz + 2 * n_b)
        self._views = (self._out[:nz], self._out[nz: nz + n_b], self._out[nz + n_b:])

    def _setup(self, H: Any, f0: FloatArray, l_: FloatArray, u_: FloatArray) -> None:
        P = sp.triu(sp.csc_matrix(H), format="csc")
        P.sort_indices()
        model = osqp.OSQP()
        try:
            with quiet_stdout():
                model.setup(P=P, q=f0.copy(), A=self._A, l=l_.copy(), u=u_.copy(), **self._settings)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"OSQP rejected the problem or solver_options: {exc}") from exc
        self._model = model
        self._keys = _pattern_keys(P)

    def set_cost(self, H: Any, F: FloatArray, f0: FloatArray) -> None:
        """Solve with the Hessian ``H``, linear term ``f0 + F' theta`` from now on (the rows unchanged)."""
        nz = self._nz
        P = sp.triu(sp.csc_matrix(H), format="csc")
        P.sort_indices()
        keys = _pattern_keys(P)
        at = np.searchsorted(self._keys, keys)
        inside = bool(np.all(at < self._keys.size)) and bool(np.all(self._keys[np.minimum(at, self._keys.size - 1)]
                                                                  == keys))
        if inside:  # the same pattern or a part of it: new values, one numeric refactorisation
            values = np.zeros(self._keys.size)
            values[at] = P.data
            self._model.update(Px=values)
        else:  # entries outside the pattern set up: a new setup (its own symbolic factorisation)
            n_b = (self._c.size - nz) // 2  # c = [q (nz) | l (n_b) | u (n_b)]
            self._setup(H, f0, self._c[nz: nz + n_b], self._c[nz + n_b:])
        self._M[:nz] = F.T
        self._c[:nz] = f0

    def solve(self, theta: FloatArray, active: bool = True, bounds: QPBounds | None = None) -> QPResult:
        out = self._out
        self._M.dot(theta, out=out)
        if bounds is None:
            np.add(out, self._c, out=out)
        else:
            nz = self._nz
            np.add(out, np.concatenate([self._c[:nz], bounds.lb, bounds.wl, bounds.ub, bounds.wu]), out=out)
        f, lower, upper = self._views
        if (lower > upper).any():
            # an equality row's two bounds come from two rows of one product and may differ in the last
            # bits; only a gap beyond round-off makes the row infeasible
            crossed = lower - upper > 1e-9 * (1.0 + np.abs(upper))
            if crossed.any():
                row = int(np.argmax(crossed))
                return QPResult(np.full(self._nz, np.nan), float("nan"), Status.INFEASIBLE, 0, 0.0, (),
                                f"row {row} has lower bound above upper bound")
            np.minimum(lower, upper, out=lower)
        start = time.perf_counter()
        self._model.update(q=f, l=lower, u=upper)
        with quiet_stdout():
            res = self._model.solve(raise_error=False)
        elapsed = time.perf_counter() - start
        status, message = osqp_outcome(int(res.info.status_val))
        z = np.asarray(res.x, dtype=np.float64)
        if status not in (Status.OPTIMAL, Status.INACCURATE) or not np.all(np.isfinite(z)):
            if status in (Status.OPTIMAL, Status.INACCURATE):
                status, message = Status.NUMERICAL_ERROR, message + ", but its point is not finite"
            z = np.full(self._nz, np.nan)
        found: tuple[int, ...] = ()
        if status is Status.OPTIMAL and active:
            y = np.abs(np.asarray(res.y))
            found = tuple(np.flatnonzero(y > 1e-9 * max(1.0, float(y.max(initial=0.0)))).tolist())
        return QPResult(z, float(res.info.obj_val), status, int(res.info.iter), elapsed, found, message)


def _pattern_keys(P: Any) -> NDArray[np.int64]:
    """The entries of a CSC matrix with sorted indices as sorted keys ``column * rows + row``."""
    cols = np.repeat(np.arange(P.shape[1], dtype=np.int64), np.diff(P.indptr))
    return cols * P.shape[0] + P.indices.astype(np.int64)
