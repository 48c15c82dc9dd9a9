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
from ._parametric import ParametricQP, QPResult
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
    """OSQP on the sparse data, simple bounds as identity rows on top of A, polished."""

    name = "osqp"

    def __init__(self, qp: ParametricQP, options: Mapping[str, Any] | None = None) -> None:
        nz = qp.n_variables
        self._nz = nz
        self._qp = qp
        H = sp.csc_matrix(qp.H)
        A = sp.vstack([sp.identity(nz, format="csc"), sp.csc_matrix(qp.A)], format="csc")
        self._l = np.concatenate([qp.lb, qp.wl])
        self._u = np.concatenate([qp.ub, qp.wu])
        settings = dict(OSQP_DEFAULTS)
        settings.update(options or {})
        self._model = osqp.OSQP()
        try:
            with quiet_stdout():
                self._model.setup(P=sp.triu(H, format="csc"), q=qp.f0.copy(), A=A, l=self._l.copy(),
                                  u=self._u.copy(), **settings)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"OSQP rejected the problem or solver_options: {exc}") from exc
        # Per-solve vectors from one matrix-vector product: out = M theta + c is laid out as
        # [q (nz) | l (nz + rows) | u (nz + rows)], and the three are views of it.
        nth, n_b = qp.n_parameters, nz + qp.n_constraints
        M = np.zeros((nz + 2 * n_b, nth))
        M[:nz] = qp.F.T
        M[2 * nz: nz + n_b] = qp.Sl
        M[nz + n_b + nz:] = qp.Su
        self._M = M
        self._c = np.concatenate([qp.f0, self._l, self._u])
        self._out = np.empty(nz + 2 * n_b)
        self._views = (self._out[:nz], self._out[nz: nz + n_b], self._out[nz + n_b:])

    def solve(self, theta: FloatArray, active: bool = True) -> QPResult:
        out = self._out
        self._M.dot(theta, out=out)
        np.add(out, self._c, out=out)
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
