"""The estimator state, the shared update/predict machinery of linear observers, and LuenbergerObserver."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen, view
from .._validate import as_matrix, as_vector, check_measured, checked_keywords, describe
from ..errors import DimensionError, InvalidParameterError
from ..systems import LinearSystem, as_linear_system

__all__ = ["EstimatorState", "LuenbergerObserver"]

FloatArray = NDArray[np.float64]

_PBH_TOL = 1e-8  # relative smallest singular value of [lambda I - A; C] below which a mode is unobservable
_MARGINAL = 1.0 - 1e-9  # |lambda| at or above this counts as not asymptotically stable


def _frozen(arr: FloatArray) -> FloatArray:
    out = np.array(arr, dtype=np.float64)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, slots=True)
class EstimatorState:
    """The state of a linear observer between two calls: an estimate and its covariance.

    Observers are immutable; what changes from sample to sample lives here. After
    ``initial_state()`` or ``predict`` the fields are the *prior* (predicted) quantities
    ``x(k|k-1)``, ``P(k|k-1)``; after ``update`` they are the *filtered* ones ``x(k|k)``,
    ``P(k|k)``.

    Parameters
    ----------
    x : ndarray, shape (nx,)
        State estimate.
    P : ndarray, shape (nx, nx) or None
        Covariance of the estimation error ``x - x_hat`` (None for observers without one,
        such as :class:`LuenbergerObserver`).
    """

    x: FloatArray
    P: FloatArray | None = None

    def __post_init__(self) -> None:
        x = as_vector(self.x, "x", owner="EstimatorState", broadcast=False)
        object.__setattr__(self, "x", _frozen(x))
        if self.P is not None:
            P = as_matrix(self.P, "P", owner="EstimatorState", shape=(x.size, x.size), labels=("nx", "nx"))
            object.__setattr__(self, "P", _frozen(P))

    def __repr__(self) -> str:
        cov = "None" if self.P is None else f"<{self.P.shape}>"
        return f"EstimatorState(nx={self.x.size}, x={np.array2string(self.x, precision=4)}, P={cov})"


def _candidate_modes(A: FloatArray) -> list[complex]:
    """Eigenvalues of A with |lambda| >= 1 to put to the PBH test: each computed value, and +-1 as well for a value
    within 1e-6 of it (a repeated eigenvalue at 1 comes out of ``eigvals`` split by up to the square root of the
    round-off); values closer than 1e-12 are tested once."""
    modes: list[complex] = []
    for lam in np.linalg.eigvals(A):
        lam = complex(lam)
        if abs(lam) < _MARGINAL:
            continue
        near = [complex(target) for target in (1.0, -1.0) if abs(lam - target) < 1e-6]
        for value in [lam, *near]:
            if not any(abs(value - m) < 1e-12 for m in modes):
                modes.append(value)
    return modes


def undetectable_mode(A: FloatArray, C: FloatArray) -> complex | None:
    """An eigenvalue of A with |lambda| >= 1 failing the PBH test ``rank [lambda I - A; C] = nx``, or None."""
    nx = A.shape[0]
    scale = max(1.0, float(np.linalg.norm(np.vstack([A, C]), 2)))
    for lam in _candidate_modes(A):
        stacked = np.vstack([lam * np.eye(nx) - A, C.astype(complex)])
        sigma = np.linalg.svd(stacked, compute_uv=False)
        if sigma[nx - 1] < _PBH_TOL * scale:
            return lam
    return None


def check_system(system: Any, owner: str) -> LinearSystem:
    return as_linear_system(system, "system", owner)


class _LinearObserver(Frozen):
    """Shared machinery: the measurement update ``x(k|k) = x(k|k-1) + M (y_m - yhat_m)`` and the
    time update ``x(k+1|k) = A x(k|k) + B u + Bv v``. Subclasses say how M and P evolve."""

    __slots__ = ("system", "measured", "_Cm", "_Dm", "_Dvm", "_x0", "_owner")

    system: LinearSystem
    measured: tuple[int, ...]
    _Cm: FloatArray
    _Dm: FloatArray | None
    _Dvm: FloatArray | None
    _x0: FloatArray
    _owner: str
    _immutable = "{cls} is immutable; cannot set {name!r}. Build a new one instead."
    _immutable_delete = "{cls} is immutable; cannot delete {name!r}."

    def _setup(self, system: Any, x0: Any, measured: Any, owner: str) -> None:
        system = check_system(system, owner)
        self._record(system=system)
        indices = check_measured(measured, system.ny, owner)
        put = object.__setattr__
        put(self, "_owner", owner)
        put(self, "system", system)
        put(self, "measured", indices)
        rows = list(indices)
        put(self, "_Cm", _frozen(system.C[rows]))
        Dm, Dvm = system.D[rows], system.Dv[rows]
        put(self, "_Dm", _frozen(Dm) if np.any(Dm) else None)
        put(self, "_Dvm", _frozen(Dvm) if np.any(Dvm) else None)
        x0 = np.zeros(system.nx) if x0 is None else as_vector(x0, "x0", owner=owner, size=system.nx, label="nx")
        put(self, "_x0", _frozen(x0))

    # ----------------------------------------------------------------------------- subclass hooks
    def _initial_covariance(self) -> FloatArray | None:
        raise NotImplementedError

    def _correct(self, x: FloatArray, P: FloatArray | None, innovation: FloatArray) -> EstimatorState:
        raise NotImplementedError

    def _propagate(self, P: FloatArray | None) -> FloatArray | None:
        raise NotImplementedError

    # ----------------------------------------------------------------------------- public API
    nx: int = view("system.nx", "Number of states of the model.")
    nu: int = view("system.nu", "Number of inputs of the model.")
    C_m: FloatArray = view("_Cm", "Rows of C for the measured outputs, shape (len(measured), nx).")

    def initial_state(self) -> EstimatorState:
        """The prior ``x(0|-1) = x0`` (and ``P(0|-1)`` where the observer has a covariance).

        Returns
        -------
        EstimatorState
        """
        return EstimatorState(self._x0, self._initial_covariance())

    def _state(self, state: Any, method: str) -> tuple[FloatArray, FloatArray | None]:
        if not isinstance(state, EstimatorState):
            raise InvalidParameterError(
                f"The 'state' parameter of {self._owner}.{method} must be an EstimatorState (from "
                f"initial_state(), update or predict). Got {type(state).__name__} instead."
            )
        if state.x.shape != (self.nx,):
            raise DimensionError(
                f"state.x given to {self._owner}.{method} must have nx={self.nx} entries; got {state.x.size}."
            )
        return state.x, state.P

    def _signal(self, value: Any, name: str, method: str, size: int, label: str) -> FloatArray:
        return as_vector(value, name, owner=f"{self._owner}.{method}", size=size, label=label, broadcast=size == 1)

    def _measurement(self, y: Any, method: str) -> FloatArray:
        try:  # the shape alone decides whether y holds every output; _signal checks the values
            shape = None if isinstance(y, (str, bytes)) else np.shape(y)
        except ValueError:  # a ragged nesting: _signal names it
            shape = None
        nm, ny = len(self.measured), self.system.ny
        if shape == (ny,) and nm < ny:
            return self._signal(y, "y", method, ny, "ny")[list(self.measured)]
        return self._signal(y, "y", method, nm, "len(measured)")

    @checked_keywords
    def update(self, state: EstimatorState, y: Any, u: Any = None, v: Any = None) -> EstimatorState:
        """The measurement update ``x(k|k) = x(k|k-1) + M (y_m(k) - yhat_m(k))``.

        ``yhat_m(k) = C_m x(k|k-1) + D_m u(k) + Dv_m v(k)``, where ``_m`` takes the rows of
        the measured outputs.

        Parameters
        ----------
        state : EstimatorState
            The prior ``x(k|k-1)`` (from ``initial_state()`` or ``predict``).
        y : array_like, shape (ny,) or (len(measured),)
            The measurement at time k: every output (unmeasured entries are ignored) or only
            the measured ones, in the order of ``measured``.
        u : array_like, shape (nu,), optional
            The input applied at time k; required when the measured rows of D are nonzero
            (feedthrough), ignored otherwise.
        v : array_like, shape (nv,), optional
            The measured disturbance at time k; required when the measured rows of Dv are
            nonzero, ignored otherwise.

        Returns
        -------
        EstimatorState
            The filtered ``x(k|k)`` (and ``P(k|k)``).

        Raises
        ------
        DimensionError, InvalidParameterError
            A wrong size, a non-finite value, or ``u`` / ``v`` missing where the model needs it.
        """
        x, P = self._state(state, "update")
        y_hat = self._Cm @ x
        if self._Dm is not None:
            if u is None:
                raise InvalidParameterError(
                    f"{self._owner}.update needs u (the input at time k): the model has D != 0 on the measured "
                    "outputs, so the predicted measurement depends on it."
                )
            y_hat = y_hat + self._Dm @ self._signal(u, "u", "update", self.nu, "nu")
        if self._Dvm is not None:
            if v is None:
                raise InvalidParameterError(
                    f"{self._owner}.update needs v (the measured disturbance at time k): the model has Dv != 0 "
                    "on the measured outputs."
                )
            y_hat = y_hat + self._Dvm @ self._signal(v, "v", "update", self.system.nv, "nv")
        return self._correct(x, P, self._measurement(y, "update") - y_hat)

    @checked_keywords
    def predict(self, state: EstimatorState, u: Any, v: Any = None) -> EstimatorState:
        """The time update ``x(k+1|k) = A x(k|k) + B u(k) + Bv v(k)``.

        Parameters
        ----------
        state : EstimatorState
            The filtered ``x(k|k)`` (from ``update``).
        u : array_like, shape (nu,)
            The input applied at time k.
        v : array_like, shape (nv,), optional
            The measured disturbance at time k; required when Bv is nonzero.

        Returns
        -------
        EstimatorState
            The prior ``x(k+1|k)`` (and ``P(k+1|k)``).

        Raises
        ------
        DimensionError, InvalidParameterError
            A wrong size, a non-finite value, or ``v`` missing where the model needs it.
        """
        x, P = self._state(state, "predict")
        sys = self.system
        x_next = sys.A @ x + sys.B @ self._signal(u, "u", "predict", sys.nu, "nu")
        if sys.nv and np.any(sys.Bv):
            if v is None:
                raise InvalidParameterError(
                    f"{self._owner}.predict needs v (the measured disturbance at time k): the model has Bv != 0."
                )
            x_next = x_next + sys.Bv @ self._signal(v, "v", "predict", sys.nv, "nv")
        return EstimatorState(x_next, self._propagate(P))

    @checked_keywords
    def step(
        self, state: EstimatorState, y: Any, u: Any, v: Any = None
    ) -> tuple[FloatArray, EstimatorState]:
        """One sample: ``update`` with the measurement, then ``predict`` with the input.

        Use it when ``u(k)`` is known before the measurement is processed (simulation, logged
        data). In a feedback loop, call ``update``, compute ``u`` from the filtered estimate,
        then call ``predict``.

        Parameters
        ----------
        state : EstimatorState
            The prior ``x(k|k-1)``.
        y : array_like, shape (ny,) or (len(measured),)
            The measurement at time k, as in :meth:`update`.
        u : array_like, shape (nu,)
            The input applied at time k.
        v : array_like, shape (nv,), optional
            The measured disturbance at time k.

        Returns
        -------
        x_filtered : ndarray, shape (nx,)
            ``x(k|k)``.
        next_state : EstimatorState
            The prior for the next sample, ``x(k+1|k)``.

        Raises
        ------
        DimensionError, InvalidParameterError
            As :meth:`update` and :meth:`predict`.
        """
        filtered = self.update(state, y, u=u, v=v)
        return filtered.x, self.predict(filtered, u, v=v)

    def _describe(self) -> str:
        return f"nx={self.nx}, nu={self.nu}, measured={self.measured}"

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._describe()})"



class LuenbergerObserver(_LinearObserver):
    """A fixed-gain observer ``x(k|k) = x(k|k-1) + M (y_m - yhat_m)``, ``x(k+1|k) = A x(k|k) + B u + Bv v``.

    The prediction error ``e(k) = x(k) - x(k|k-1)`` obeys ``e(k+1) = (A - L C_m) e(k)`` with
    the predictor-form gain ``L = A M``; pole placement puts the eigenvalues of ``A - L C_m``
    at ``poles`` (they are also the eigenvalues of the filtered-error map ``(I - M C_m) A``).

    Parameters
    ----------
    system : LinearSystem
        The model (A, B, C, D, Bv, Dv).
    poles : sequence of complex, length nx, optional
        Desired eigenvalues of ``A - L C_m``, strictly inside the unit disc, complex ones in
        conjugate pairs, each repeated at most ``len(measured)`` times. Placed with
        :func:`scipy.signal.place_poles` on ``(A', C_m')``. Give exactly one of ``poles`` and ``gain``.
    gain : array_like, shape (nx, len(measured)), optional
        The innovation gain M (measurement-update form); ``A - A M C_m`` must be stable.
    x0 : array_like, shape (nx,), optional
        Initial prior ``x(0|-1)``; zeros when omitted.
    measured : sequence of int, optional
        Indices of the measured outputs (rows of C); all outputs when omitted.

    Attributes
    ----------
    M : ndarray, shape (nx, len(measured))
        Innovation gain (measurement-update form).
    L : ndarray, shape (nx, len(measured))
        Predictor-form gain ``A M``.

    Raises
    ------
    InvalidParameterError
        Neither or both of ``poles`` and ``gain``, a pole on or outside the unit circle,
        a placement scipy cannot achieve (e.g. (A, C_m) not observable), an unstable ``gain``,
        or a bad ``measured``.
    DimensionError
        ``gain`` or ``x0`` has the wrong shape.
    """

    __slots__ = ("M", "L")

    M: FloatArray
    L: FloatArray

    def __init__(
        self, system: LinearSystem, *, poles: Any = None, gain: Any = None, x0: Any = None, measured: Any = None
    ) -> None:
        owner = "LuenbergerObserver"
        self._setup(system, x0, measured, owner)
        A, Cm = self.system.A, self._Cm
        nx, nm = A.shape[0], Cm.shape[0]
        if (poles is None) == (gain is None):
            raise InvalidParameterError(f"{owner} takes exactly one of 'poles' and 'gain'; got "
                                        f"{'neither' if poles is None else 'both'}.")
        if gain is not None:
            M = as_matrix(gain, "gain", owner=owner, shape=(nx, nm), labels=("nx", "len(measured)"))
            L = A @ M
            radius = float(np.max(np.abs(np.linalg.eigvals(A - L @ Cm))))
            if radius >= 1.0:
                raise InvalidParameterError(
                    f"The 'gain' parameter of {owner} gives an unstable error dynamics: max|eig(A - A M C_m)| is "
                    f"{radius:.4g} >= 1. Choose M so that the estimation error decays."
                )
        else:
            M, L = self._place(A, Cm, poles, owner)
        object.__setattr__(self, "M", _frozen(M))
        object.__setattr__(self, "L", _frozen(L))

    @staticmethod
    def _place(A: FloatArray, Cm: FloatArray, poles: Any, owner: str) -> tuple[FloatArray, FloatArray]:
        nx = A.shape[0]
        try:
            wanted = np.asarray(poles, dtype=complex).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(
                f"The 'poles' parameter of {owner} must be a sequence of nx={nx} numbers. Got {describe(poles)} instead."
            ) from exc
        if wanted.size != nx or not np.all(np.isfinite(wanted)):
            raise InvalidParameterError(
                f"The 'poles' parameter of {owner} must hold nx={nx} finite numbers; got {describe(poles)}."
            )
        if np.any(np.abs(wanted) >= 1.0):
            raise InvalidParameterError(
                f"The 'poles' parameter of {owner} must lie strictly inside the unit circle (a stable estimation "
                f"error); got {describe(poles)}."
            )
        target = wanted.real if np.all(wanted.imag == 0) else wanted

        import scipy.signal  # on first use: it takes about 1 s to import

        def placed(pair_b: FloatArray) -> FloatArray:
            try:
                result = scipy.signal.place_poles(A.T, pair_b.T, target)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise InvalidParameterError(f"{owner} could not place the poles {describe(poles)}: {exc}") from exc
            gain: FloatArray = np.asarray(result.gain_matrix, dtype=np.float64).T
            return gain

        L = placed(Cm)
        M = np.asarray(np.linalg.lstsq(A, L, rcond=None)[0], dtype=np.float64)
        if not np.allclose(A @ M, L, rtol=1e-8, atol=1e-10 * max(1.0, float(np.abs(L).max()))):
            raise InvalidParameterError(
                f"{owner} cannot realise the poles {describe(poles)} in the measurement-update form: A is singular "
                "and the placing predictor gain L is not A M for any M (A - A M C_m keeps nx - rank(A) eigenvalues "
                "at 0). Include poles at 0, or give gain=."
            )
        achieved = np.linalg.eigvals(A - L @ Cm)
        if np.max(np.abs(achieved)) >= 1.0:
            raise InvalidParameterError(
                f"{owner} could not place the poles {describe(poles)} (achieved {describe(achieved)}); "
                "check that (A, C_m) is observable."
            )
        return M, L

    def _initial_covariance(self) -> FloatArray | None:
        return None

    def _correct(self, x: FloatArray, P: FloatArray | None, innovation: FloatArray) -> EstimatorState:
        return EstimatorState(x + self.M @ innovation, P)

    def _propagate(self, P: FloatArray | None) -> FloatArray | None:
        return P

    @property
    def poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of ``A - L C_m`` (the estimation-error dynamics)."""
        return np.asarray(np.linalg.eigvals(self.system.A - self.L @ self._Cm), dtype=np.complex128)
