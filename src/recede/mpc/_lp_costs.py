"""The costs an LP-based MPC takes beyond quadratic weights: matrices inside a norm, and convex PWA stage costs.

NormWeights  the matrices W of ``||W e||_p`` per term: any real (m, n) matrix (not square, symmetric or PSD)
PWACost      a convex piecewise-affine function ``max_j (F_j e + g_j)`` of one term's e, as its rows (F, g)

Both are read by LPMPC (linear/); the quadratic controllers keep :class:`~recede.mpc.Weights` and refuse these.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen, view
from .._validate import as_matrix, as_vector, checked_keywords, describe
from ..errors import DimensionError, InvalidParameterError
from ._weights import StageWeights

FloatArray = NDArray[np.float64]

__all__ = ["NormWeights", "PWACost", "TERMS"]

#: The cost terms and the vector e each acts on (stage range in parentheses).
TERMS = {"y": ("ny", "the tracking error y_k - r_k (k = 1..N)"), "x": ("nx", "the state x_k (k = 1..N)"),
         "u": ("nu", "u_k - u_ref (k = 0..N-1)"), "du": ("nu", "du_k = u_k - u_{k-1} (k = 0..N-1)"),
         "terminal": ("nx", "x_N - x_ref")}


def _norm_weight(value: Any, name: str) -> FloatArray | None:
    """A weight of NormWeights whose column count is not known yet: scalar, vector (diagonal) or (m, n) matrix."""
    if value is None:
        return None
    where = f"NormWeights.{name}"
    if isinstance(value, str):
        hint = " ('lqr' is a quadratic construction: use Weights with LinearMPC)" if name == "terminal" else ""
        raise InvalidParameterError(f"{where} must be a scalar, a vector (diagonal) or a matrix{hint}; "
                                    f"got {value!r}.")
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{where} must be numeric (a number, a nested list or an array); "
                                    f"got {describe(value)}.") from exc
    if arr.ndim > 2:
        raise DimensionError(f"{where} must be a scalar, a vector (diagonal) or an (m, n) matrix; "
                             f"got shape {arr.shape}.")
    if not np.isfinite(arr).all():
        where_bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise InvalidParameterError(f"{where} must not contain NaN or infinite values; found "
                                    f"{arr[where_bad]} at index {where_bad}.")
    if arr.size == 0:
        raise DimensionError(f"{where} must have at least one row and one column; got shape {arr.shape}.")
    arr.flags.writeable = False
    return arr


class NormWeights(Frozen):
    """Weights used inside the 1- or inf-norm of an LP cost: each term is ``||W e_k||_p`` with any real W.

    Parameters
    ----------
    y : scalar, vector or matrix, optional
        W on the tracking error ``y_k - r_k``, k = 1..N: shape (m, ny) for any m >= 1.
    x : scalar, vector or matrix, optional
        W on ``x_k``, k = 1..N: shape (m, nx).
    u : scalar, vector or matrix, optional
        W on ``u_k - u_ref``, k = 0..N-1: shape (m, nu).
    du : scalar, vector or matrix, optional
        W on ``du_k = u_k - u_{k-1}``, k = 0..N-1: shape (m, nu).
    terminal : scalar, vector or matrix, optional
        P on ``x_N - x_ref`` (added to the stage terms at k = N): shape (m, nx).

    Notes
    -----
    Unlike :class:`Weights` (the matrices of quadratic forms ``e' Q e``, symmetric positive semidefinite),
    a NormWeights matrix acts on e inside the norm, so it may be non-square, non-symmetric or indefinite:
    ``NormWeights(y=[[1.0, -1.0]])`` weighs the difference of two outputs. A vector is a diagonal, a scalar
    ``s`` is ``s * I``, an omitted weight is zero (its term is absent). The column count is checked against
    the model when a controller resolves the weights. Only :class:`LPMPC` takes NormWeights.

    Examples
    --------
    >>> import recede as rc
    >>> w = rc.NormWeights(y=[[1.0, -1.0], [0.0, 2.0], [0.5, 0.5]], du=0.1)
    >>> w.y.shape
    (3, 2)
    """

    __slots__ = ("_y", "_x", "_u", "_du", "_terminal")
    _y: FloatArray | None
    _x: FloatArray | None
    _u: FloatArray | None
    _du: FloatArray | None
    _terminal: FloatArray | None
    _immutable = "NormWeights is immutable; use weights.replace(...) or build a new one."
    _fields = ("y", "x", "u", "du", "terminal")

    @checked_keywords
    def __init__(self, y: Any = None, x: Any = None, u: Any = None, du: Any = None, terminal: Any = None) -> None:
        for name, value in zip(self._fields, (y, x, u, du, terminal)):
            object.__setattr__(self, f"_{name}", _norm_weight(value, name))

    y: FloatArray | None = view("_y", "Output weight as given (None if omitted).")
    x: FloatArray | None = view("_x", "State weight as given (None if omitted).")
    u: FloatArray | None = view("_u", "Input weight as given (None if omitted).")
    du: FloatArray | None = view("_du", "Input-increment weight as given (None if omitted).")
    terminal: FloatArray | None = view("_terminal", "Terminal weight as given (None if omitted).")

    def resolve(self, nx: int, nu: int, ny: int) -> StageWeights:
        """The matrices at a model's sizes: ``Qy`` (m, ny), ``Qx`` (m, nx), ``Ru`` and ``Rdu`` (m, nu), ``P``
        (m, nx); a scalar is a multiple of I, a vector a diagonal, an absent weight a square zero matrix."""
        sizes = {"y": ny, "x": nx, "u": nu, "du": nu, "terminal": nx}
        out = []
        for name in self._fields:
            value, n = getattr(self, name), sizes[name]
            label, meaning = TERMS[name]
            if value is None:
                out.append(np.zeros((n, n)))
            elif value.ndim == 0:
                out.append(float(value) * np.eye(n))
            elif value.ndim == 1:
                if value.shape[0] != n:
                    raise DimensionError(f"NormWeights.{name} as a vector is a diagonal of {label}={n} entries "
                                         f"(it acts on {meaning}); got {value.shape[0]}.")
                out.append(np.diag(value))
            else:
                if value.shape[1] != n:
                    raise DimensionError(f"NormWeights.{name} must have {label}={n} columns (it acts on "
                                         f"{meaning}); got shape {value.shape}.")
                out.append(np.array(value))
        return StageWeights(*out)

    def __repr__(self) -> str:
        given = [f"{name}=<{np.shape(getattr(self, name))}>" for name in self._fields
                 if getattr(self, name) is not None]
        return f"NormWeights({', '.join(given)})"


class PWACost(Frozen):
    """A convex piecewise-affine stage cost ``l(e) = max_j (F_j e + g_j)``, the max of m affine functions.

    Parameters
    ----------
    F : matrix, shape (m, n)
        One row ``F_j`` per affine piece (m >= 1); n is the size of the term's e.
    g : vector, shape (m,), optional
        The offsets ``g_j`` (default zeros).

    Notes
    -----
    Every convex piecewise-affine function is such a max (the notes' "Extension to arbitrary convex PWA
    functions"). The norms are special cases: ``||W e||_inf`` has the 2m rows ``+-W_i``, g = 0. The cost is
    bounded below on all of R^n exactly when 0 is in the convex hull of the rows of F (e.g. ``|e|``); a cost
    that is not (a linear one, say) needs constraints that bound its e. Calling the object evaluates it:
    ``cost(e)`` for e of shape (n,) gives a float, for (T, n) one value per row.

    Examples
    --------
    >>> import recede as rc
    >>> dead_zone = rc.PWACost([[1.0], [-1.0], [0.0]], [-0.25, -0.25, 0.0])  # max(|e| - 0.25, 0)
    >>> float(dead_zone([0.1])), float(dead_zone([-0.75]))
    (0.0, 0.5)
    """

    __slots__ = ("_F", "_g")
    _F: FloatArray
    _g: FloatArray
    _immutable = "PWACost is immutable; build a new one."
    _fields = ("F", "g")

    @checked_keywords
    def __init__(self, F: Any, g: Any = None) -> None:
        F_ = as_matrix(F, "F", owner="PWACost")  # numeric and finite
        if np.ndim(F) != 2:
            raise InvalidParameterError(f"F of PWACost must be a matrix (m, n), one row F_j per affine piece; "
                                        f"got {describe(F)}.")
        if F_.size == 0:
            raise DimensionError(f"F of PWACost must have at least one row and one column; got shape {F_.shape}.")
        g_ = np.zeros(F_.shape[0]) if g is None else as_vector(g, "g", owner="PWACost", size=F_.shape[0],
                                                                 label="rows of F")
        F_, g_ = np.array(F_), np.array(g_, dtype=np.float64)
        F_.flags.writeable = g_.flags.writeable = False
        object.__setattr__(self, "_F", F_)
        object.__setattr__(self, "_g", g_)

    F: FloatArray = view("_F", "The slopes, one row per affine piece, shape (m, n).")
    g: FloatArray = view("_g", "The offsets, shape (m,).")

    @property
    def n(self) -> int:
        """Size of the vector e the cost acts on."""
        return int(self._F.shape[1])

    def __call__(self, e: Any) -> Any:
        """``max_j (F_j e + g_j)``: a float for e of shape (n,), an array (T,) for e of shape (T, n)."""
        arr = np.asarray(e, dtype=np.float64)
        if arr.shape[-1:] != (self.n,) or arr.ndim > 2:
            raise DimensionError(f"e of PWACost must have shape (n,) or (T, n) with n={self.n}; got shape "
                                 f"{arr.shape}.")
        values = (arr @ self._F.T + self._g).max(axis=-1)
        return float(values) if arr.ndim == 1 else values

    def __repr__(self) -> str:
        return f"PWACost(pieces={self._F.shape[0]}, n={self.n})"
