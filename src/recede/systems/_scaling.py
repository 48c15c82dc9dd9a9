"""Diagonal scaling of a linear system's states, inputs, outputs and measured disturbances.

The notes' advice: numbers should range in about [-1, 1]; replace ``y`` by ``y / y_max``. With
``x = Sx x_s``, ``u = Su u_s``, ``y = Sy y_s``, ``v = Sv v_s`` (S diagonal, positive) the scaled
system is

    x_s+ = Sx^-1 A Sx x_s + Sx^-1 B Su u_s + Sx^-1 Bv Sv v_s,
    y_s  = Sy^-1 C Sx x_s + Sy^-1 D Su u_s + Sy^-1 Dv Sv v_s,

which has the same input-output behaviour in physical units.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_factors, checked_keywords
from ._control_interop import as_linear_system
from ._linear import LinearSystem

__all__ = ["Scaling", "scale"]

FloatArray = NDArray[np.float64]
_OWNER = "scale"


@dataclass(frozen=True, eq=False)
class Scaling:
    """A scaled system and its factors: physical = factor * scaled, entry by entry.

    Attributes
    ----------
    system : LinearSystem
        The system in scaled units (same names and sample time).
    x, u, y, v : ndarray
        Positive factors, shapes (nx,), (nu,), (ny,), (nv,): ``x = x_factor * x_s`` and so on.
    """

    __slots__ = ("system", "x", "u", "y", "v")
    system: LinearSystem
    x: FloatArray
    u: FloatArray
    y: FloatArray
    v: FloatArray

    def __repr__(self) -> str:
        def text(arr: FloatArray) -> str:
            return np.array2string(arr, precision=3, separator=", ")
        return (f"Scaling(nx={self.system.nx}, nu={self.system.nu}, ny={self.system.ny}; x={text(self.x)}, "
                f"u={text(self.u)}, y={text(self.y)})")


@checked_keywords
def scale(system: LinearSystem, *, x: Any = None, u: Any = None, y: Any = None, v: Any = None) -> Scaling:
    """The system in scaled units ``x = Sx x_s``, ``u = Su u_s``, ``y = Sy y_s``, ``v = Sv v_s``.

    Parameters
    ----------
    system : LinearSystem
        The system in physical units (a discrete-time python-control model is read as one).
    x : array_like, shape (nx,), optional
        State factors (positive; a scalar broadcasts; ones when omitted), e.g. each state's range.
    u : array_like, shape (nu,), optional
        Input factors, e.g. ``u_max``.
    y : array_like, shape (ny,), optional
        Output factors, e.g. ``y_max`` (the notes: use ``y / y_max``).
    v : array_like, shape (nv,), optional
        Measured-disturbance factors.

    Returns
    -------
    Scaling
        The scaled system (``A_s = Sx^-1 A Sx``, ``B_s = Sx^-1 B Su``, ``C_s = Sy^-1 C Sx``,
        ``D_s = Sy^-1 D Su``, ``Bv_s = Sx^-1 Bv Sv``, ``Dv_s = Sy^-1 Dv Sv``) and the factors.

    Raises
    ------
    InvalidParameterError
        ``system`` is not a LinearSystem, or a factor is not positive and finite.
    DimensionError
        A factor vector has the wrong length.
    """
    system = as_linear_system(system, "system", _OWNER)
    sx = as_factors(x, "x", system.nx, "nx", _OWNER)
    su = as_factors(u, "u", system.nu, "nu", _OWNER)
    sy = as_factors(y, "y", system.ny, "ny", _OWNER)
    sv = as_factors(v, "v", system.nv, "nv", _OWNER)
    A = system.A * sx[None, :] / sx[:, None]
    B = system.B * su[None, :] / sx[:, None]
    C = system.C * sx[None, :] / sy[:, None]
    D = system.D * su[None, :] / sy[:, None]
    Bv = system.Bv * sv[None, :] / sx[:, None]
    Dv = system.Dv * sv[None, :] / sy[:, None]
    scaled = LinearSystem(A, B, C, D, dt=system.dt, Bv=Bv if system.nv else None,
                          Dv=Dv if system.nv else None, names=system.names)
    factors = []
    for arr in (sx, su, sy, sv):
        arr = np.array(arr, dtype=np.float64)
        arr.flags.writeable = False
        factors.append(arr)
    return Scaling(scaled, *factors)
