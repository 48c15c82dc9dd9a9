"""Set-membership parameter estimation with a fixed-complexity outer polytope."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen
from .._validate import as_matrix, as_vector, checked_keywords, describe
from ..errors import DimensionError, InfeasibleError, InvalidParameterError, SolverError
from ..qp import LinearProgram, Status
from ..sets import Box, Polytope
from ._observer import _frozen
from ._rls import regressor

__all__ = ["SetMembershipEstimator", "SetMembershipState"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SetMembershipState:
    """The parameter set after some samples: ``Theta_t = Theta_0 ∩ {theta : H theta <= h}``.

    Parameters
    ----------
    h : ndarray, shape (n_directions,)
        Support values of the set in the estimator's directions ``H`` (rows).
    parameter_set : Polytope
        ``Theta_t`` itself (the rows of ``Theta_0`` and of ``H``).
    estimate : ndarray, shape (n_params,)
        The Chebyshev centre of ``Theta_t`` (the point estimate).
    radius : float
        The Chebyshev radius (largest ball inside ``Theta_t``; 0 when the set is flat).
    steps : int
        Number of samples taken in.
    """

    h: FloatArray
    parameter_set: Polytope
    estimate: FloatArray
    radius: float
    steps: int

    def error_set(self) -> Polytope:
        """The estimation-error set ``Theta_t - estimate`` (contains ``theta_true - estimate``)."""
        P = self.parameter_set
        return Polytope(P.A, P.b - P.A @ self.estimate)

    def interval_hull(self) -> Box:
        """The smallest box holding ``Theta_t`` (2 n_params support LPs)."""
        n = self.estimate.size
        E = np.eye(n)
        hi = np.asarray(self.parameter_set.support(E), dtype=np.float64)
        lo = -np.asarray(self.parameter_set.support(-E), dtype=np.float64)
        return Box(lo, np.maximum(hi, lo))

    def width(self) -> FloatArray:
        """Per-parameter widths ``hi - lo`` of :meth:`interval_hull`."""
        box = self.interval_hull()
        return np.asarray(box.hi - box.lo, dtype=np.float64)

    def __repr__(self) -> str:
        return (f"SetMembershipState(steps={self.steps}, estimate={np.array2string(self.estimate, precision=4)}, "
                f"radius={self.radius:.4g})")


class SetMembershipEstimator(Frozen):
    """Set-membership estimation of ``theta`` in ``y = Phi theta + v``, ``v`` in a polytope ``V``.

    Each sample gives the data-consistent set ``Delta = {theta : y - Phi theta in V}``; the new set
    is the smallest fixed-direction polytope containing ``Theta_t ∩ Delta``:
    ``h_{t+1,i} = max { H_i theta : theta in Theta_0, H theta <= h_t, y - Phi theta in V }`` (one LP
    per direction, HiGHS through :class:`recede.qp.LinearProgram`). The complexity is therefore
    fixed (the rows of ``Theta_0`` plus those of ``H``), the set never grows, and it always holds
    every parameter consistent with all data so far, the true one included.

    For the notes' model ``x+ = f(x, u) + F(x, u) theta + w``, ``w in W``, pass ``y = x+ - f`` and
    ``Phi = F`` and ``noise_set=W``.

    Parameters
    ----------
    initial_set : Polytope
        ``Theta_0``, bounded and non-empty (a :class:`recede.sets.Box` is typical).
    noise_set : Polytope
        ``V`` (or ``W``), in ``R^ny``; a Box for component-wise bounds.
    directions : array_like, shape (k, n_params), optional
        The rows ``H``; default ``[I; -I]`` (an outer box, the interval hull).

    Raises
    ------
    InvalidParameterError
        A set that is not a Polytope, an empty or unbounded ``initial_set``, zero directions.
    DimensionError
        ``directions`` with the wrong number of columns.
    """

    __slots__ = ("initial_set", "noise_set", "directions", "n_params", "ny", "_h0")

    initial_set: Polytope
    noise_set: Polytope
    directions: FloatArray
    n_params: int
    ny: int
    _h0: FloatArray
    _immutable = "{cls} is immutable; build a new one instead."
    _fields = ("initial_set", "noise_set", "directions")

    @checked_keywords
    def __init__(self, initial_set: Any, noise_set: Any, *, directions: Any = None) -> None:
        owner = "SetMembershipEstimator"
        for name, value in (("initial_set", initial_set), ("noise_set", noise_set)):
            if not isinstance(value, Polytope):
                raise InvalidParameterError(
                    f"The '{name}' parameter of {owner} must be a recede Polytope (or Box). "
                    f"Got {describe(value)} instead.")
        if initial_set.is_empty() or not initial_set.is_bounded():
            raise InvalidParameterError(
                f"The 'initial_set' parameter of {owner} must be a bounded, non-empty Polytope; got {initial_set!r}.")
        if noise_set.is_empty():
            raise InvalidParameterError(f"The 'noise_set' parameter of {owner} is empty: {noise_set!r}.")
        n = initial_set.dim
        if directions is None:
            H = np.vstack([np.eye(n), -np.eye(n)])
        else:
            H = as_matrix(directions, "directions", owner=owner, shape=(None, n), labels=("k", "n_params"))
            norms = np.linalg.norm(H, axis=1)
            if H.shape[0] == 0 or np.any(norms == 0.0):
                raise InvalidParameterError(
                    f"The 'directions' parameter of {owner} must have at least one row and no zero rows; "
                    f"got {describe(H)}.")
            H = H / norms[:, None]
        h0 = np.asarray(initial_set.support(H), dtype=np.float64).reshape(-1)
        set_ = object.__setattr__
        set_(self, "initial_set", initial_set)
        set_(self, "noise_set", noise_set)
        set_(self, "directions", _frozen(H))
        set_(self, "n_params", n)
        set_(self, "ny", noise_set.dim)
        set_(self, "_h0", _frozen(h0))

    def _state(self, h: FloatArray, steps: int) -> SetMembershipState:
        Theta = self.initial_set
        P = Polytope(np.vstack([Theta.A, self.directions]), np.concatenate([Theta.b, h]))
        centre, radius = P.chebyshev_center()
        return SetMembershipState(_frozen(h), P, _frozen(centre), radius, steps)

    def initial_state(self) -> SetMembershipState:
        """``Theta_0`` with its support values in the directions ``H``."""
        return self._state(np.array(self._h0), 0)

    def consistent_set(self, phi: Any, y: Any) -> Polytope:
        """``Delta = {theta : y - Phi theta in V}`` for one sample (unbounded in general)."""
        return self._consistent(phi, y, "SetMembershipEstimator.consistent_set")

    def _consistent(self, phi: Any, y: Any, owner: str) -> Polytope:
        Phi, yv = self._data(phi, y, owner)  # a bad phi or y is reported as an argument of owner
        V = self.noise_set
        return Polytope(-V.A @ Phi, V.b - V.A @ yv)

    def _data(self, phi: Any, y: Any, owner: str) -> tuple[FloatArray, FloatArray]:
        Phi = regressor(phi, self.n_params, owner)
        if Phi.shape[0] != self.ny:
            raise DimensionError(
                f"phi of {owner} must have ny={self.ny} rows (the dimension of noise_set); got shape {Phi.shape}.")
        yv = as_vector([y] if np.ndim(y) == 0 else y, "y", owner=owner, size=self.ny, label="ny", broadcast=False)
        return Phi, yv

    def update(self, state: SetMembershipState, phi: Any, y: Any) -> SetMembershipState:
        """Intersect with the data-consistent set of one sample and re-bound in the directions ``H``.

        Parameters
        ----------
        state : SetMembershipState
            The current set.
        phi : array_like, shape (ny, n_params) or (n_params,)
            The regressor (``F(x, u)``).
        y : array_like, shape (ny,)
            The measurement (``x+ - f(x, u)``).

        Returns
        -------
        SetMembershipState

        Raises
        ------
        InfeasibleError
            No parameter in the current set explains the sample: the noise bound or the model
            structure is wrong.
        """
        owner = "SetMembershipEstimator.update"
        if not isinstance(state, SetMembershipState) or state.h.shape != (self.directions.shape[0],):
            raise InvalidParameterError(
                f"The 'state' argument of {owner} must be a SetMembershipState of this estimator "
                f"(start from initial_state()); got {describe(state)}.")
        D = self._consistent(phi, y, owner)
        P = state.parameter_set
        lp = LinearProgram(np.vstack([P.A, D.A]), np.concatenate([P.b, D.b]), tolerance=1e-10)
        values, statuses = lp.minimize_many(-self.directions)
        if any(s is Status.INFEASIBLE for s in statuses):
            raise InfeasibleError(
                f"{owner}: no parameter in the current set is consistent with y={describe(np.asarray(y))} "
                f"(sample {state.steps + 1}); the noise bound or the model is wrong.")
        if any(s is not Status.OPTIMAL for s in statuses):
            raise SolverError(f"{owner}: a support LP failed with statuses {set(statuses)}.")
        h = np.minimum(-values, state.h)  # LP round-off never lets the set grow
        return self._state(h, state.steps + 1)

    def __repr__(self) -> str:
        return (f"SetMembershipEstimator(n_params={self.n_params}, ny={self.ny}, "
                f"directions={self.directions.shape[0]})")

