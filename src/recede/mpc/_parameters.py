"""The parameter vector theta of a linear MPC problem, built and checked from the per-step arguments.

``theta = [x, r_1..r_N, u_prev, v_0..v_{d+N}]`` with each block present only when the problem uses it
(``ParameterLayout``). ``ParameterBuilder.build`` checks the arguments (shapes, finiteness, blocks the
problem does not use) and fills a fresh vector; the messages name the controller's ``solve``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import describe
from ..errors import DimensionError, InvalidParameterError
from ._formulation import ParameterLayout

FloatArray = NDArray[np.float64]

__all__ = ["ParameterBuilder", "fill_preview"]


class ParameterBuilder:
    """Builds theta for one controller (its layout, sizes, horizon and input delay).

    ``build(..., fresh=False)`` fills a scratch vector owned by the builder (through views made once), for the
    ``ctrl(x)`` path where nothing keeps theta past the call; ``fresh=True`` returns a new vector.
    """

    __slots__ = ("layout", "n_x", "nu", "ny", "nv", "horizon", "input_delay", "owner", "_scratch")

    def __init__(self, layout: ParameterLayout, *, nu: int, ny: int, nv: int, horizon: int, input_delay: int,
                 owner: str) -> None:
        self.layout = layout
        self.n_x = layout.x.stop
        self.nu, self.ny, self.nv = nu, ny, nv
        self.horizon, self.input_delay = horizon, input_delay
        self.owner = owner
        self._scratch = self._views(np.empty(layout.size))

    def _views(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None,
                                                 FloatArray | None]:
        lay = self.layout
        return (theta, theta[: self.n_x], None if lay.r is None else theta[lay.r].reshape(self.horizon, self.ny),
                None if lay.u_prev is None else theta[lay.u_prev],
                None if lay.v is None else theta[lay.v].reshape(-1, self.nv))

    def build(self, x: Any, r: Any, u_prev: Any, v: Any, fresh: bool = True) -> FloatArray:
        """Theta for these arguments; raises a RecedeError for bad ones. ``fresh=False`` reuses the scratch
        vector (valid until the next such call); a Solution keeps a fresh one for its lazy X and Y."""
        owner = self.owner
        theta, x_part, r_part, u_part, v_part = self._views(np.empty(self.layout.size)) if fresh else self._scratch
        xa = x if type(x) is np.ndarray and x.dtype == np.float64 else np.asarray(x, dtype=np.float64)
        if xa.shape != x_part.shape:
            raise DimensionError(f"x of {owner}.solve must have shape ({self.n_x},); got {np.shape(x)}"
                                 + (" (the state of model.with_input_delay(d))." if self.input_delay else "."))
        x_part[...] = xa
        if r_part is not None:
            if type(r) is np.ndarray and r.shape == (self.ny,):
                r_part[...] = r  # held over the horizon (the common case, without the preview's checks)
            else:
                fill_preview(r_part, r, "r", self.ny, "ny", owner)
        elif r is not None:
            raise InvalidParameterError(
                f"r was given to {owner}.solve, but the controller has no output weight (Weights(y=...)), so a "
                "reference would have no effect.")
        if u_prev is not None:  # checked even when no term uses it: a wrong size is a caller's mistake
            up = np.asarray(u_prev, dtype=np.float64)
            if up.shape != (self.nu,):
                raise DimensionError(f"u_prev of {owner}.solve must have shape ({self.nu},); got {up.shape}.")
            if u_part is not None:
                u_part[...] = up
        elif u_part is not None:  # the newest queued input with a delay, else zeros
            u_part[...] = xa[-self.nu:] if self.input_delay else 0.0
        if v_part is not None:
            fill_preview(v_part, v, "v", self.nv, "nv", owner)
        elif v is not None:
            raise InvalidParameterError(f"v was given to {owner}.solve, but the model has no measured disturbance "
                                        "(nv = 0).")
        # one cheap check for NaN/inf anywhere (theta . theta is finite unless an entry is not, or overflows);
        # the search for the culprit runs only then, and raises only for a non-finite argument
        if not math.isfinite(theta.dot(theta)):
            for name, value in (("x", x), ("r", r), ("u_prev", u_prev), ("v", v)):
                if value is not None and not np.isfinite(np.asarray(value, dtype=np.float64)).all():
                    raise InvalidParameterError(f"{name} of {owner}.solve must be finite; got "
                                                f"{describe(np.asarray(value))}.")
        return theta

    def u_prev_of(self, theta: FloatArray, u_prev: Any) -> FloatArray:
        """The previous input the problem used at theta (or the given/zero one when it uses none)."""
        if self.layout.u_prev is not None:
            return np.array(theta[self.layout.u_prev])
        return np.zeros(self.nu) if u_prev is None else np.asarray(u_prev, dtype=np.float64).reshape(self.nu)


def fill_preview(block: FloatArray, value: Any, name: str, size: int, label: str, owner: str) -> None:
    """Write a held vector or an (rows, size) preview into ``block`` (last row held)."""
    if value is None:
        block[:] = 0.0
        return
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == (size,) or (arr.ndim == 0 and size == 1):
        block[:] = arr  # broadcast over the rows
    elif arr.ndim == 2 and arr.shape[1] == size and arr.shape[0] >= 1:
        rows = min(arr.shape[0], block.shape[0])
        block[:rows] = arr[:rows]
        block[rows:] = arr[rows - 1]
    else:
        raise DimensionError(
            f"{name} of {owner}.solve must have shape ({size},) or (rows, {size}) with {label}={size}; "
            f"got shape {arr.shape}."
        )
