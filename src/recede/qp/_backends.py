"""The backend protocol and the registry: set up once, then per solve update the vectors and warm-start.

DaqpBackend   dense dual active-set solver (``_daqp``), the default
OsqpBackend   sparse ADMM solver (``_osqp``), polished to high accuracy
Both are OnlineBackends: per-solve bounds (``QPBounds``) and a new cost (``set_cost``) on the same problem.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .._validate import as_choice
from ._daqp import DaqpBackend
from ._osqp import OsqpBackend
from ._parametric import ParametricQP, QPBounds, QPResult

FloatArray = NDArray[np.float64]

__all__ = ["QPBackend", "OnlineBackend", "DaqpBackend", "OsqpBackend", "make_backend", "BACKENDS"]


class QPBackend(Protocol):
    """What a controller needs from a solver: one persistent problem, solved for new vectors.

    ``solve`` returns a QPResult whose ``z`` is finite for OPTIMAL and INACCURATE and NaN otherwise.
    """

    name: str

    def solve(self, theta: FloatArray, active: bool = True) -> QPResult:
        """Solve at ``theta``; ``active=False`` skips collecting the active set."""
        ...


class OnlineBackend(QPBackend, Protocol):
    """A backend whose bounds change per solve and whose cost changes without a new problem (DAQP, OSQP)."""

    def solve(self, theta: FloatArray, active: bool = True, bounds: QPBounds | None = None) -> QPResult:
        """Solve at ``theta``, with ``bounds`` in place of the QP's constant bound vectors when given."""
        ...

    def set_cost(self, H: Any, F: FloatArray, f0: FloatArray) -> None:
        """Solve with this Hessian and linear term ``f0 + F' theta`` from now on (the rows unchanged)."""
        ...


BACKENDS = {"daqp": DaqpBackend, "osqp": OsqpBackend}


def make_backend(
    qp: ParametricQP, solver: str, options: Mapping[str, Any] | None = None, *, owner: str | None = None
) -> QPBackend:
    """Set up the named backend on ``qp``."""
    as_choice(solver, "solver", owner=owner, choices=BACKENDS)
    cls: Any = BACKENDS[solver]
    backend: QPBackend = cls(qp, options)
    return backend
