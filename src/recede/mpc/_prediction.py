"""Predicted states and outputs of a linear MPC plan, computed when a Solution's ``X`` or ``Y`` is read."""

from __future__ import annotations

from collections.abc import Mapping
import numpy as np
from numpy.typing import NDArray

from ..systems import LinearSystem
from ._formulation import Expression, ParameterLayout

FloatArray = NDArray[np.float64]

__all__ = ["Prediction"]


class Prediction:
    """How a controller's plans map to predicted X (N+1, nx) and Y (N+1, ny).

    From a QP solution ``z`` the predictions are the transcription's expressions ``S z + T theta + c``; from a
    plan of inputs alone (a fallback) the model is rolled out from the prediction's x_0 (x, or x(t+d)).
    """

    __slots__ = ("expressions", "model", "horizon", "layout", "input_delay")

    def __init__(self, expressions: Mapping[str, Expression], model: LinearSystem, horizon: int,
                 layout: ParameterLayout, input_delay: int) -> None:
        self.expressions, self.model, self.horizon = expressions, model, horizon
        self.layout, self.input_delay = layout, input_delay

    def of(self, z: FloatArray | None, theta: FloatArray, U: FloatArray | None = None) -> _Lazy:
        """The lazy X/Y of the QP point ``z`` (or, with ``z=None``, of the input plan ``U``)."""
        return _Lazy(self, z, theta, U)

    def compute(self, what: str, z: FloatArray | None, theta: FloatArray, U: FloatArray | None) -> FloatArray:
        model, N = self.model, self.horizon
        size = model.nx if what == "X" else model.ny
        if z is not None:
            return self.expressions[what].evaluate(z, theta).reshape(N + 1, size)
        if U is None:
            return np.full((N + 1, size), np.nan)
        x = self.expressions["X"].T[: model.nx] @ theta  # x_0 of the prediction
        v_rows = theta[self.layout.v].reshape(-1, model.nv) if self.layout.v is not None else None
        d = self.input_delay
        X, Y = [x], []
        for k in range(N + 1):
            vk = v_rows[d + k] if v_rows is not None else None
            Y.append(model.output(X[k], v=vk))
            if k < N:
                X.append(model.step(X[k], U[k], v=vk))
        return np.asarray(X if what == "X" else Y)


class _Lazy:
    """Computes a Solution's predicted X and Y on first access (read-only, cached)."""

    __slots__ = ("prediction", "z", "theta", "U", "cache")

    def __init__(self, prediction: Prediction, z: FloatArray | None, theta: FloatArray,
                 U: FloatArray | None) -> None:
        self.prediction, self.z, self.theta, self.U = prediction, z, theta, U
        self.cache: dict[str, FloatArray] = {}

    def __call__(self, what: str) -> FloatArray:
        if what not in self.cache:
            value = self.prediction.compute(what, self.z, self.theta, self.U)
            value.flags.writeable = False
            self.cache[what] = value
        return self.cache[what]
