"""Quadratic programs whose vectors are affine in a parameter vector theta.

The form (the notes' condensed QP, written two-sided so that box rows stay one row)::

    min_z  1/2 z' H z + (f0 + F' theta)' z + 1/2 theta' Y theta + y0' theta + c0
    s.t.   lb <= z <= ub                                  (simple bounds, constant)
           wl + Sl theta <= A z <= wu + Su theta          (rows; ``equality`` marks wl = wu rows)

``F`` has shape (n_parameters, n_variables) as in the notes (the cost term is ``theta' F z``).
All data is built once; per solve only the three vectors ``f``, ``lower``, ``upper`` change.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._frozen import Frozen
from ..errors import DimensionError
from ._status import Status

FloatArray = NDArray[np.float64]
Matrix = Any  # a dense ndarray or a scipy.sparse matrix

__all__ = ["ParametricQP", "QPResult", "QPBounds"]


def _dense(M: Matrix) -> FloatArray:
    return np.asarray(M.toarray() if sp.issparse(M) else M, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class ParametricQP(Frozen):
    """A parametric QP; see the module docstring for the exact form (pickled as its fields)."""

    # __slots__ written out: dataclass(slots=True) breaks frozen __setattr__ on Python 3.11
    __slots__ = ("H", "F", "f0", "A", "wl", "Sl", "wu", "Su", "lb", "ub", "equality", "Y", "y0", "c0")

    H: Matrix
    F: FloatArray
    f0: FloatArray
    A: Matrix
    wl: FloatArray
    Sl: FloatArray
    wu: FloatArray
    Su: FloatArray
    lb: FloatArray
    ub: FloatArray
    equality: NDArray[np.bool_]
    Y: FloatArray
    y0: FloatArray
    c0: float

    def __post_init__(self) -> None:
        nz, nth, nc = self.n_variables, self.n_parameters, self.n_constraints
        shapes = {
            "H": (self.H.shape, (nz, nz)), "F": (self.F.shape, (nth, nz)), "f0": (self.f0.shape, (nz,)),
            "A": (self.A.shape, (nc, nz)), "wl": (self.wl.shape, (nc,)), "Sl": (self.Sl.shape, (nc, nth)),
            "wu": (self.wu.shape, (nc,)), "Su": (self.Su.shape, (nc, nth)), "lb": (self.lb.shape, (nz,)),
            "ub": (self.ub.shape, (nz,)), "equality": (self.equality.shape, (nc,)),
            "Y": (self.Y.shape, (nth, nth)), "y0": (self.y0.shape, (nth,)),
        }
        for name, (got, want) in shapes.items():
            if tuple(got) != want:
                raise DimensionError(f"{name} of ParametricQP must have shape {want}; got {tuple(got)}.")
        dense = [m for m in (self.H, self.A) if isinstance(m, np.ndarray)]
        for value in (*dense, self.F, self.f0, self.wl, self.Sl, self.wu, self.Su, self.lb, self.ub,
                      self.equality, self.Y, self.y0):
            value.flags.writeable = False

    @property
    def n_variables(self) -> int:
        """Number of decision variables (length of z)."""
        return int(self.f0.shape[0])

    @property
    def n_parameters(self) -> int:
        """Length of theta."""
        return int(self.F.shape[0])

    @property
    def n_constraints(self) -> int:
        """Number of general constraint rows (simple bounds not counted)."""
        return int(self.wl.shape[0])

    @property
    def is_sparse(self) -> bool:
        """True when H and A are scipy.sparse matrices."""
        return bool(sp.issparse(self.H))

    def vectors(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The linear cost term and the row bounds ``(f, lower, upper)`` at ``theta``."""
        return self.f0 + theta @ self.F, self.wl + self.Sl @ theta, self.wu + self.Su @ theta

    def objective(self, z: FloatArray, theta: FloatArray) -> float:
        """The full objective, constant terms included, at ``(z, theta)``."""
        Hz = self.H @ z
        return float(
            0.5 * z @ Hz + (self.f0 + theta @ self.F) @ z
            + 0.5 * theta @ self.Y @ theta + self.y0 @ theta + self.c0
        )

    def one_sided(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The notes' form ``G z <= W + S theta``: simple bounds first, then rows, finite rows only.

        Equality rows appear as two inequalities.
        """
        nz, nth = self.n_variables, self.n_parameters
        eye = np.eye(nz)
        A = _dense(self.A)
        zero = np.zeros((nz, nth))
        blocks_G = [eye, -eye, A, -A]
        blocks_W = [self.ub, -self.lb, self.wu, -self.wl]
        blocks_S = [zero, zero, self.Su, -self.Sl]
        G = np.vstack(blocks_G)
        W = np.concatenate(blocks_W)
        S = np.vstack(blocks_S)
        keep = np.isfinite(W)
        return G[keep], W[keep], S[keep]


class QPBounds(NamedTuple):
    """Constant parts of a ParametricQP's bounds for one solve, in place of ``lb``, ``ub``, ``wl``, ``wu`` (the same
    shapes; the theta terms ``Sl``, ``Su`` stay): how a controller changes bounds per call without a new setup."""

    lb: FloatArray
    ub: FloatArray
    wl: FloatArray
    wu: FloatArray


class QPResult(NamedTuple):
    """What a backend returns: the primal point, status and solver statistics.

    ``active`` indexes the active constraints in one numbering: ``i < n_variables`` is the simple
    bound of ``z_i``, ``n_variables + j`` is row ``j`` of ``A`` (empty when not asked for or not
    optimal). ``objective`` is ``1/2 z'Hz + f'z`` without the theta-only terms; ``solve_time`` is
    wall time in seconds. A NamedTuple: immutable and cheap to build on the per-step path.
    """

    z: FloatArray
    objective: float
    status: Status
    iterations: int
    solve_time: float
    active: tuple[int, ...]
    message: str
