"""Cost weights of DESIGN.md's linear MPC problem."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen, view
from .._validate import as_matrix, as_weight, check_psd, checked_keywords
from ..control import dare
from ..errors import DimensionError, InvalidParameterError

FloatArray = NDArray[np.float64]

__all__ = ["Weights", "StageWeights", "lqr_terminal_weight"]

_FIELDS = ("y", "x", "u", "du")


def _normalise(value: Any, name: str) -> FloatArray | None:
    """Validate a weight whose size is not known yet: scalar, vector (diagonal), square matrix, or (not for the
    terminal weight) one square matrix per stage, shape (N, n, n)."""
    if value is None:
        return None
    arr = np.array(value, dtype=np.float64) if not isinstance(value, str) else None
    stages = name != "terminal"
    if arr is None or arr.ndim > (3 if stages else 2):
        raise InvalidParameterError(
            f"Weights.{name} must be a scalar, a vector (diagonal) or a square matrix"
            + (" (or one square matrix per stage, shape (N, n, n))" if stages else "") + f"; got {value!r}."
        )
    if arr.ndim == 3:
        if arr.shape[0] < 1 or arr.shape[1] != arr.shape[2]:
            raise InvalidParameterError(
                f"Weights.{name} per stage must have shape (N, n, n) with N >= 1 (one square matrix per stage); "
                f"got shape {arr.shape}.")
        if not np.isfinite(arr).all():
            raise InvalidParameterError(f"Weights.{name} must be finite; got an array of shape {arr.shape} with "
                                        "NaN or infinite entries.")
        for k, mat in enumerate(arr):
            check_psd(mat, f"Weights.{name}[{k}] (the weight of stage row {k})")
    elif arr.ndim == 2:
        mat = as_matrix(arr, name, owner="Weights")
        if mat.shape[0] != mat.shape[1]:
            raise InvalidParameterError(
                f"Weights.{name} must be a square matrix; got shape {mat.shape}."
            )
        check_psd(mat, f"Weights.{name}")
    else:
        flat = arr.reshape(-1)
        if not np.isfinite(flat).all():
            raise InvalidParameterError(f"Weights.{name} must be finite; got {value!r}.")
        if (flat < 0).any():
            raise InvalidParameterError(
                f"Weights.{name} must be symmetric positive semidefinite (a negative diagonal entry "
                f"{float(flat.min()):g})."
            )
    arr.flags.writeable = False
    return arr


class Weights(Frozen):
    """Weights of the quadratic cost (the matrices of ``e' W e``).

    Parameters
    ----------
    y : scalar, vector, matrix or (N, ny, ny) array, optional
        ``Qy`` on the tracking error ``y_k - r_k``, k = 1..N.
    x : scalar, vector, matrix or (N, nx, nx) array, optional
        ``Qx`` on ``x_k``, k = 1..N.
    u : scalar, vector, matrix or (N, nu, nu) array, optional
        ``Ru`` on ``u_k - u_ref``, k = 0..N-1.
    du : scalar, vector, matrix or (N, nu, nu) array, optional
        ``Rdu`` on ``du_k = u_k - u_{k-1}``, k = 0..N-1.
    terminal : matrix or "lqr", optional
        ``P`` on ``x_N - x_ref`` (added to the stage terms at k = N). ``"lqr"`` sets
        ``P = P_dare - (Qx + C' Qy C)`` so that the total weight on ``x_N`` solves the DARE.

    Notes
    -----
    A vector is a diagonal, a scalar is that multiple of the identity, an omitted weight is zero.
    A toolbox-style weight ``w`` entering as ``(w e)^2`` is passed as ``w**2``.

    Per-stage weights (LinearMPC only): a 3-D array (or a list of N matrices) of shape (N, n, n) holds one
    matrix per stage, row i for stage k = i + 1 (``y``, ``x``) or k = i (``u``, ``du``), the convention of
    per-stage constraints. A 2-D array is always one matrix (an (N, n) array would be ambiguous with a matrix
    when N = n), so a diagonal per stage is passed as ``np.array([np.diag(d) for d in D])``. With
    ``terminal="lqr"`` (and ``tail="lqr"``, ``terminal_set="mpi"``) the LQR uses the last stage's weights
    (``Qy``, ``Qx`` of k = N and ``Ru`` of k = N-1), which the LQR then holds beyond the horizon. Other
    controllers refuse per-stage weights.
    """

    __slots__ = ("_y", "_x", "_u", "_du", "_terminal")
    _y: FloatArray | None
    _x: FloatArray | None
    _u: FloatArray | None
    _du: FloatArray | None
    _terminal: FloatArray | str | None
    _immutable = "Weights is immutable; use weights.replace(...) or build a new one."
    _fields = (*_FIELDS, "terminal")  # rebuilt (and re-checked) from the fields

    @checked_keywords
    def __init__(
        self,
        y: Any = None,
        x: Any = None,
        u: Any = None,
        du: Any = None,
        terminal: Any = None,
    ) -> None:
        for name, value in zip(_FIELDS, (y, x, u, du)):
            object.__setattr__(self, f"_{name}", _normalise(value, name))
        if isinstance(terminal, str):
            if terminal != "lqr":
                raise InvalidParameterError(
                    f"Weights.terminal must be a matrix or 'lqr'; got {terminal!r}."
                )
            term: FloatArray | str | None = terminal
        else:
            term = _normalise(terminal, "terminal")
        object.__setattr__(self, "_terminal", term)

    y: FloatArray | None = view("_y", "Output tracking weight as given (None if omitted).")
    x: FloatArray | None = view("_x", "State weight as given (None if omitted).")
    u: FloatArray | None = view("_u", "Input weight as given (None if omitted).")
    du: FloatArray | None = view("_du", "Input-increment weight as given (None if omitted).")
    terminal: FloatArray | str | None = view("_terminal", "Terminal weight as given: a matrix, \"lqr\" or None.")

    @property
    def staged(self) -> tuple[str, ...]:
        """The terms given per stage (as an (N, n, n) array)."""
        return tuple(name for name in _FIELDS if np.ndim(getattr(self, f"_{name}")) == 3)

    def resolve(self, nx: int, nu: int, ny: int, horizon: int | None = None, owner: str | None = None
                ) -> StageWeights:
        """The weights at a model's sizes ``nx``, ``nu``, ``ny`` (a scalar is a multiple of I, a vector a
        diagonal; zeros where absent): the one place a design turns Weights into matrices.

        ``horizon`` (N) is given by the owners that take per-stage weights: a weight given per stage is then
        returned as an (N, n, n) array (each matrix symmetrised); without it such a weight is refused, naming
        ``owner``.
        """

        def weight(value: Any, name: str, size: int, label: str) -> FloatArray:
            if value is None:
                return np.zeros((size, size))
            if np.ndim(value) == 3:
                if horizon is None:
                    raise InvalidParameterError(
                        f"Weights.{name} is given per stage (shape {np.shape(value)}), but {owner or 'this owner'} "
                        "takes one matrix per term; per-stage weights are taken by LinearMPC only.")
                if np.shape(value) != (horizon, size, size):
                    raise DimensionError(
                        f"Weights.{name} per stage must have shape (N, {label}, {label}) = ({horizon}, {size}, "
                        f"{size}) for the horizon N={horizon}; got shape {np.shape(value)}.")
                return np.array([as_weight(m, f"Weights.{name}[{k}]", size=size, label=label)
                                 for k, m in enumerate(value)])
            return as_weight(value, f"Weights.{name}", size=size, label=label)

        terminal = self.terminal
        return StageWeights(weight(self.y, "y", ny, "ny"), weight(self.x, "x", nx, "nx"),
                            weight(self.u, "u", nu, "nu"), weight(self.du, "du", nu, "nu"),
                            "lqr" if isinstance(terminal, str) else weight(terminal, "terminal", nx, "nx"))

    def __repr__(self) -> str:
        given = [f"{name}={getattr(self, name)!r}" if name == "terminal" and isinstance(self.terminal, str)
                 else f"{name}=<{np.shape(getattr(self, name))}>"
                 for name in (*_FIELDS, "terminal") if getattr(self, name) is not None]
        return f"Weights({', '.join(given)})"


class StageWeights(NamedTuple):
    """Weights resolved at a model's sizes: ``Qy`` (ny, ny), ``Qx`` (nx, nx), ``Ru`` and ``Rdu`` (nu, nu), zeros
    where absent; ``P`` the terminal matrix (nx, nx), zeros when absent, or the string ``"lqr"``."""

    Qy: FloatArray
    Qx: FloatArray
    Ru: FloatArray
    Rdu: FloatArray
    P: FloatArray | str


def lqr_terminal_weight(A: Any, B: Any, Qt: FloatArray, Ru: FloatArray) -> FloatArray:
    """``P = P_dare - Qt`` (symmetrised): with it the weight on ``x_N`` is the LQR cost-to-go of ``(A, B, Qt, Ru)``.

    Raises
    ------
    InvalidParameterError
        When ``Ru`` is not positive definite (the DARE needs it).
    """
    low = float(np.linalg.eigvalsh(Ru).min())
    if low <= 1e-12 * max(1.0, float(np.abs(Ru).max())):
        raise InvalidParameterError("Weights.terminal='lqr' needs Weights.u (Ru) symmetric positive definite; "
                                    f"got min eigenvalue {low:.3g}.")
    P = dare(A, B, Qt, Ru) - Qt
    return np.asarray(0.5 * (P + P.T))
