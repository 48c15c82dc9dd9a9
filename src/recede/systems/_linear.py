"""Discrete-time linear time-invariant systems: construction, ZOH discretisation, augmentations."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .._frozen import Frozen
from .._validate import as_choice, as_float, as_int, as_matrix, as_vector, checked_keywords, describe
from ..errors import InvalidParameterError

__all__ = ["LinearSystem"]

FloatArray = NDArray[np.float64]
Matrices = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
_NAME_KEYS = ("x", "u", "y", "v")
_MATRICES = ("A", "B", "C", "D", "Bv", "Dv")


def _check_matrices(A: Any, B: Any, C: Any, D: Any, Bv: Any, Dv: Any, owner: str) -> Matrices:
    """Validate the matrices of ``x+ = A x + B u + Bv v, y = C x + D u + Dv v``; fill defaults."""
    A = as_matrix(A, "A", owner=owner)
    nx = A.shape[0]
    A = as_matrix(A, "A", owner=owner, shape=(nx, nx), labels=("nx", "nx"))
    B = as_matrix(B, "B", owner=owner, shape=(nx, None), labels=("nx", "nu"))
    C = np.eye(nx) if C is None else as_matrix(C, "C", owner=owner, shape=(None, nx), labels=("ny", "nx"))
    for name, arr, dim in (("A", A, "nx"), ("B", B, "nu"), ("C", C, "ny")):
        if arr.size == 0:
            raise InvalidParameterError(f"{name} of {owner} must not be empty ({dim} >= 1); got shape {arr.shape}.")
    nu, ny = B.shape[1], C.shape[0]
    D = np.zeros((ny, nu)) if D is None else as_matrix(D, "D", owner=owner, shape=(ny, nu), labels=("ny", "nu"))
    if Bv is not None:
        Bv = as_matrix(Bv, "Bv", owner=owner, shape=(nx, None), labels=("nx", "nv"))
    if Dv is not None:
        nv = None if Bv is None else Bv.shape[1]
        Dv = as_matrix(Dv, "Dv", owner=owner, shape=(ny, nv), labels=("ny", "nv"))
    nv = Bv.shape[1] if Bv is not None else (Dv.shape[1] if Dv is not None else 0)
    Bv = np.zeros((nx, nv)) if Bv is None else Bv
    Dv = np.zeros((ny, nv)) if Dv is None else Dv
    return A, B, C, D, Bv, Dv


def _check_names(names: Any, sizes: Mapping[str, int], owner: str) -> dict[str, tuple[str, ...]]:
    """Default names x1.., u1.., y1.., v1.., overridden by a mapping of sequences of str."""
    result = {key: tuple(f"{key}{i + 1}" for i in range(sizes[key])) for key in _NAME_KEYS}
    if names is None:
        return result
    if not isinstance(names, Mapping):
        raise InvalidParameterError(
            f"names of {owner} must be a mapping with keys among 'x', 'u', 'y', 'v'; got {describe(names)}."
        )
    for key, value in names.items():
        if key not in _NAME_KEYS:
            raise InvalidParameterError(f"names of {owner} has unknown key {key!r}; the keys are 'x', 'u', 'y', 'v'.")
        if isinstance(value, str) or not hasattr(value, "__iter__"):
            raise InvalidParameterError(f"names[{key!r}] of {owner} must be a sequence of str; got {describe(value)}.")
        labels = tuple(value)
        if not all(isinstance(label, str) for label in labels):
            raise InvalidParameterError(f"names[{key!r}] of {owner} must contain only str; got {describe(value)}.")
        if len(labels) != sizes[key]:
            raise InvalidParameterError(
                f"names[{key!r}] of {owner} must have n{key}={sizes[key]} entries; got {len(labels)}."
            )
        result[key] = labels
    return result


def _zoh(A: FloatArray, B: FloatArray, Bv: FloatArray, dt: float, owner: str) -> tuple[FloatArray, ...]:
    """Zero-order hold: the exponential of ``[[A, B, Bv], [0, 0, 0]] * dt``."""
    nx, nu = B.shape
    block = np.zeros((nx + nu + Bv.shape[1],) * 2)
    block[:nx] = np.hstack([A, B, Bv])
    with np.errstate(over="ignore", invalid="ignore"):
        expm = scipy.linalg.expm(block * dt)
    if not np.all(np.isfinite(expm)):
        raise InvalidParameterError(
            f"The ZOH discretisation in {owner} overflowed (expm(A dt) is not finite) at dt={dt:g}; "
            "use a smaller dt or check A."
        )
    return expm[:nx, :nx], expm[:nx, nx : nx + nu], expm[:nx, nx + nu :]


def _discretised(A: Any, B: Any, C: Any, D: Any, Bv: Any, Dv: Any, dt: float, owner: str) -> Matrices:
    A, B, C, D, Bv, Dv = _check_matrices(A, B, C, D, Bv, Dv, owner)
    Ad, Bd, Bvd = _zoh(A, B, Bv, dt, owner)
    return Ad, Bd, C, D, Bvd, Dv


def _vector(value: Any, name: str, owner: str, size: int, label: str) -> FloatArray:
    """as_vector, with a shortcut for a finite float64 array that already has shape (size,)."""
    if type(value) is np.ndarray and value.shape == (size,) and value.dtype == np.float64:
        if np.isfinite(value).all():
            return value
    return as_vector(value, name, owner=owner, size=size, label=label, broadcast=size == 1)


def _coefficients(value: Any, name: str, owner: str) -> FloatArray:
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        value = [value]
    return np.trim_zeros(as_vector(value, name, owner=owner, broadcast=False), "f")


class LinearSystem(Frozen):
    """A discrete-time LTI system ``x+ = A x + B u + Bv v + w``, ``y = C x + D u + Dv v``.

    ``x`` (nx,) is the state, ``u`` (nu,) the manipulated input, ``v`` (nv,) a measured
    disturbance, ``w`` (nx,) an additive process disturbance, ``y`` (ny,) the output.
    Instances are immutable and their arrays read-only.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
        State matrix.
    B : array_like, shape (nx, nu)
        Input matrix.
    C : array_like, shape (ny, nx), optional
        Output matrix; the identity (ny = nx) when omitted.
    D : array_like, shape (ny, nu), optional
        Feedthrough; zeros when omitted.
    dt : float
        Sample time in seconds, > 0.
    Bv : array_like, shape (nx, nv), optional
        Measured-disturbance input matrix; zeros (or empty, nv = 0) when omitted.
    Dv : array_like, shape (ny, nv), optional
        Measured-disturbance feedthrough; zeros when omitted.
    names : mapping, optional
        Keys among ``"x"``, ``"u"``, ``"y"``, ``"v"``, each a sequence of str of the matching
        length; defaults ``x1..``, ``u1..``, ``y1..``, ``v1..``. Read back as ``sys.names``.

    Raises
    ------
    DimensionError
        A matrix has the wrong shape.
    InvalidParameterError
        A matrix is not finite, ``dt <= 0``, or ``names`` is malformed.
    UnknownParameterError
        An unknown keyword argument.
    """

    __slots__ = ("A", "B", "C", "D", "Bv", "Dv", "dt", "nx", "nu", "ny", "nv", "_names", "_has_D")

    A: FloatArray
    B: FloatArray
    C: FloatArray
    D: FloatArray
    Bv: FloatArray
    Dv: FloatArray
    dt: float
    nx: int
    nu: int
    ny: int
    nv: int
    _names: dict[str, tuple[str, ...]]
    _has_D: bool
    _immutable = "LinearSystem is immutable; cannot set {name!r}. Build a new LinearSystem instead."
    _immutable_delete = "LinearSystem is immutable; cannot delete {name!r}."
    _fields = ("A", "B", "C", "D", "dt", "Bv", "Dv", "names")  # (also for the systems built by _trusted)

    @checked_keywords
    def __init__(
        self, A: Any, B: Any, C: Any = None, D: Any = None, *,
        dt: float, Bv: Any = None, Dv: Any = None, names: Mapping[str, Any] | None = None,
    ) -> None:
        matrices = _check_matrices(A, B, C, D, Bv, Dv, "LinearSystem")
        dt = as_float(dt, "dt", owner="LinearSystem", minimum=0.0, strict=True)
        self._fill(matrices, dt, names, "LinearSystem")

    def _fill(self, matrices: Matrices, dt: float, names: Any, owner: str) -> None:
        A, B, C, _, Bv, _ = matrices
        sizes = {"x": A.shape[0], "u": B.shape[1], "y": C.shape[0], "v": Bv.shape[1]}
        labels = _check_names(names, sizes, owner)
        put = object.__setattr__
        for key, arr in zip(_MATRICES, matrices):
            arr = np.array(arr, dtype=np.float64)
            arr.flags.writeable = False
            put(self, key, arr)
        for key, value in (("dt", dt), ("_names", labels), ("_has_D", bool(np.any(matrices[3])))):
            put(self, key, value)
        for key in _NAME_KEYS:
            put(self, f"n{key}", sizes[key])

    @classmethod
    def _trusted(cls, matrices: Matrices, dt: float, names: Any, owner: str) -> LinearSystem:
        """Build from already validated matrices (no shape or finiteness checks)."""
        new = cls.__new__(cls)
        new._fill(matrices, dt, names, owner)
        return new

    @classmethod
    @checked_keywords
    def from_continuous(
        cls, A: Any, B: Any, C: Any = None, D: Any = None, *,
        dt: float, Bv: Any = None, Dv: Any = None, names: Mapping[str, Any] | None = None,
        input_delay: Any = None, output_delay: Any = None,
    ) -> LinearSystem:
        """Discretise ``dx/dt = A x + B u + Bv v``, ``y = C x + D u + Dv v`` with a zero-order hold.

        Parameters
        ----------
        A, B, C, D, Bv, Dv : array_like
            Continuous-time matrices, shaped as in :class:`LinearSystem`.
        dt : float
            Sample time in seconds, > 0; ``u`` and ``v`` are held constant over each sample.
        names : mapping, optional
            As in :class:`LinearSystem`, for the plant's own signals (the delay states are appended).
        input_delay : float or array_like, shape (nu,), optional
            Dead time of the inputs in seconds, >= 0, any length (not only whole samples): the plant sees
            ``u(t - input_delay)``. ``v`` is not delayed.
        output_delay : float or array_like, shape (ny,), optional
            Dead time of the outputs in seconds, >= 0: ``y(t) = (C x + D u + Dv v)(t - output_delay)``.

        Returns
        -------
        LinearSystem
            ``Ad = expm(A dt)``, ``[Bd, Bvd] = (int_0^dt expm(A s) ds) [B, Bv]``; C, D, Dv as given. With
            delays, the exact sampled model (no approximation: its samples equal the delayed continuous
            plant's at every ``k dt``): the state is ``x``, then the queued inputs ``u1(t-3)``, ... (oldest
            first, as :meth:`with_input_delay`; an input delay of ``d dt + f`` with ``0 < f < dt`` splits the
            sample into ``u(t-d-1)`` acting for ``f`` and ``u(t-d)`` for ``dt - f``), then the queued outputs
            ``y1(t-1.6)`` (the undelayed output 1.6 samples ago; the oldest entry is the measured ``y1``). Whole-sample input
            delays give exactly ``from_continuous(...).with_input_delay(d)``.

        Raises
        ------
        DimensionError, InvalidParameterError
            As the constructor, if a delay is negative or has the wrong length, or if the discretisation
            overflows.
        """
        owner = "LinearSystem.from_continuous"
        dt = as_float(dt, "dt", owner=owner, minimum=0.0, strict=True)
        if input_delay is None and output_delay is None:
            return cls._trusted(_discretised(A, B, C, D, Bv, Dv, dt, owner), dt, names, owner)
        return cls._delayed(_check_matrices(A, B, C, D, Bv, Dv, owner), dt, names, input_delay, output_delay, owner)

    @classmethod
    def _delayed(cls, matrices: Matrices, dt: float, names: Any, input_delay: Any, output_delay: Any,
                 owner: str) -> LinearSystem:
        """The exact ZOH model of continuous ``matrices`` with delays in seconds (see ``_delays``)."""
        from ._delays import delayed_zoh, split_delays

        A, B, C, D, Bv, Dv = matrices
        nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
        labels = _check_names(names, {"x": nx, "u": nu, "y": ny, "v": Bv.shape[1]}, owner)
        delays_u = split_delays(0.0 if input_delay is None else input_delay, "input_delay", nu, "nu", dt, owner)
        delays_y = split_delays(0.0 if output_delay is None else output_delay, "output_delay", ny, "ny", dt, owner)
        sampled, labels = delayed_zoh(A, B, C, D, Bv, Dv, dt, delays_u, delays_y, labels, owner)
        return cls._trusted(sampled, dt, labels, owner)  # type: ignore[arg-type]

    @classmethod
    @checked_keywords
    def from_transfer_function(
        cls, num: Any, den: Any, dt: float, *, domain: str = "s", names: Mapping[str, Any] | None = None
    ) -> LinearSystem:
        """A SISO system from the transfer function ``num / den`` (coefficients, highest power first).

        Parameters
        ----------
        num, den : array_like
            Numerator and denominator coefficients in descending powers of ``s`` (or ``z``).
        dt : float
            Sample time in seconds, > 0.
        domain : {"s", "z"}, default "s"
            ``"s"``: continuous, discretised with a zero-order hold at ``dt``; ``"z"``: discrete
            with sample time ``dt``.
        names : mapping, optional
            As in :class:`LinearSystem`.

        Returns
        -------
        LinearSystem
            The realisation of :func:`scipy.signal.tf2ss` (discretised when ``domain="s"``).

        Raises
        ------
        InvalidParameterError
            The transfer function is improper, a static gain, or ``den`` is zero.
        """
        owner = "LinearSystem.from_transfer_function"
        domain = as_choice(domain, "domain", owner=owner, choices=("s", "z"))
        dt = as_float(dt, "dt", owner=owner, minimum=0.0, strict=True)
        num_c, den_c = _coefficients(num, "num", owner), _coefficients(den, "den", owner)
        if den_c.size == 0:
            raise InvalidParameterError(f"den of {owner} must have a nonzero coefficient; got {describe(den)}.")
        if num_c.size > den_c.size:
            raise InvalidParameterError(
                f"The transfer function given to {owner} is improper: numerator degree {num_c.size - 1} > "
                f"denominator degree {den_c.size - 1}. A state-space model needs deg(num) <= deg(den)."
            )
        if den_c.size == 1:
            raise InvalidParameterError(
                f"The transfer function given to {owner} is a static gain (den has degree 0); "
                "LinearSystem needs at least one state."
            )
        import scipy.signal  # on first use: it takes about 1 s to import

        A, B, C, D = scipy.signal.tf2ss(num_c if num_c.size else [1.0], den_c)
        if num_c.size == 0:  # the zero transfer function: realise 1/den and zero the output
            C, D = np.zeros_like(C), np.zeros_like(D)
        if domain == "s":
            matrices = _discretised(A, B, C, D, None, None, dt, owner)
        else:
            matrices = _check_matrices(A, B, C, D, None, None, owner)
        return cls._trusted(matrices, dt, names, owner)

    @classmethod
    @checked_keywords
    def from_control(
        cls, sys: Any, *, dt: float | None = None, names: Mapping[str, Any] | None = None,
        input_delay: Any = None, output_delay: Any = None,
    ) -> LinearSystem:
        """A system from a python-control ``StateSpace`` or ``TransferFunction`` (SISO or MIMO).

        Read by duck typing (``.A .B .C .D .dt``, or ``.num .den .dt``, and the labels), so python-control
        is not imported. A transfer function is realised entry by entry (:func:`scipy.signal.tf2ss`) and
        reduced to a minimal realisation (orthogonal staircase, SVD ranks at 1e-9 relative): its order is
        the McMillan degree. A state-space model is kept as given.

        Parameters
        ----------
        sys : control.StateSpace or control.TransferFunction
            Continuous (``sys.dt == 0``) or discrete (``sys.dt > 0``, or ``True`` if unspecified).
        dt : float, optional
            Sample time in seconds. Required if ``sys`` is continuous (then ZOH-discretised) or
            ``sys.dt is True``; otherwise omit it or pass ``sys.dt``.
        names : mapping, optional
            As in :class:`LinearSystem`; overrides, per key, the names read from ``sys.input_labels``,
            ``output_labels`` and ``state_labels``. python-control's generated names ``u[0]``, ``y[1]``,
            ``x[3]`` become recede's ``u1``, ``y2``, ``x4``; other names are kept.
        input_delay, output_delay : float or array_like, optional
            Dead times in seconds of a continuous ``sys``, sampled exactly as in :meth:`from_continuous`.

        Returns
        -------
        LinearSystem
            With ``nv = 0`` (every input of ``sys`` is an input ``u``).

        Raises
        ------
        InvalidParameterError
            ``sys`` is neither a state-space system nor a transfer function, its timebase is unspecified
            (``None``), ``dt`` is missing or conflicts with ``sys.dt``, a transfer function is improper or
            static, or a delay is given for a discrete ``sys``.
        """
        from ._control_interop import read_control

        return read_control(cls, sys, dt, names, input_delay, output_delay)

    def to_control(self) -> Any:
        """This system as a python-control ``StateSpace`` (python-control is imported here).

        Returns
        -------
        control.StateSpace
            ``x+ = A x + [B, Bv] [u; v]``, ``y = C x + [D, Dv] [u; v]`` with sample time ``dt``: the inputs are
            the ``u`` names, then the ``v`` names (python-control has no measured-disturbance input); the
            outputs and states keep their names. ``LinearSystem.from_control`` reads it back (with nv = 0).

        Raises
        ------
        BackendNotInstalledError
            python-control is not installed.
        """
        from ._control_interop import to_control

        return to_control(self)

    @checked_keywords
    def with_input_delay(self, steps: int) -> LinearSystem:
        """The system with every input delayed by ``steps`` samples, the queued inputs as states.

        Parameters
        ----------
        steps : int
            Delay in samples, >= 0 (0 returns an equal copy).

        Returns
        -------
        LinearSystem
            State ``[x; u(t-steps); ...; u(t-1)]`` (oldest queued input first; nx + steps*nu
            entries), input ``u(t)``, output ``y = C x + D u(t-steps) + Dv v``. ``v`` is not delayed.
            New states are named like ``u1(t-2)``.

        Raises
        ------
        InvalidParameterError
            ``steps`` is not an int >= 0 (a delay in seconds goes to :meth:`from_continuous`'s
            ``input_delay``, exact for any length).
        """
        owner = "LinearSystem.with_input_delay"
        if isinstance(steps, (float, np.floating)) and np.isfinite(steps) and steps >= 0:
            raise InvalidParameterError(
                f"The 'steps' parameter of {owner} must be an int >= 0 (a delay in whole samples); got {steps!r}. "
                "For a dead time in seconds that need not be a whole number of samples, sample the continuous "
                "plant exactly with LinearSystem.from_continuous(..., dt=dt, input_delay=seconds) (or "
                "LinearSystem.from_control(sys, dt=dt, input_delay=seconds)).")
        steps = as_int(steps, "steps", owner=owner, minimum=0)
        names = dict(self._names)
        if steps == 0:
            return self._trusted((self.A, self.B, self.C, self.D, self.Bv, self.Dv), self.dt, names, owner)
        nx, nu, n = self.nx, self.nu, self.nx + steps * self.nu
        A = np.zeros((n, n))
        A[:nx, :nx] = self.A
        A[:nx, nx : nx + nu] = self.B
        A[nx : n - nu, nx + nu :] = np.eye((steps - 1) * nu)
        B = np.zeros((n, nu))
        B[n - nu :] = np.eye(nu)
        C = np.hstack([self.C, self.D, np.zeros((self.ny, (steps - 1) * nu))])
        Bv = np.vstack([self.Bv, np.zeros((n - nx, self.nv))])
        names["x"] += tuple(f"{label}(t-{lag})" for lag in range(steps, 0, -1) for label in self._names["u"])
        return self._trusted((A, B, C, np.zeros((self.ny, nu)), Bv, self.Dv), self.dt, names, owner)

    def with_input_increments(self) -> LinearSystem:
        """The system driven by input increments ``du(t) = u(t) - u(t-1)``.

        Returns
        -------
        LinearSystem
            State ``[x; u(t-1)]``, input ``du(t)``: ``A' = [[A, B], [0, I]]``, ``B' = [[B], [I]]``,
            ``C' = [C, D]``, ``D' = D``, ``Bv' = [Bv; 0]``. Inputs are renamed ``du1``, ...
            (a ``d`` prefix); the new states are named ``u1(t-1)``, ...
        """
        nx, nu = self.nx, self.nu
        A = np.block([[self.A, self.B], [np.zeros((nu, nx)), np.eye(nu)]])
        B = np.vstack([self.B, np.eye(nu)])
        C = np.hstack([self.C, self.D])
        Bv = np.vstack([self.Bv, np.zeros((nu, self.nv))])
        names = dict(self._names)
        names["x"] += tuple(f"{label}(t-1)" for label in self._names["u"])
        names["u"] = tuple(f"d{label}" for label in self._names["u"])
        return self._trusted((A, B, C, self.D, Bv, self.Dv), self.dt, names, "LinearSystem.with_input_increments")

    @checked_keywords
    def step(self, x: Any, u: Any, w: Any = None, v: Any = None) -> FloatArray:
        """The next state ``A x + B u + Bv v + w``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            Current state.
        u : array_like, shape (nu,)
            Input (a scalar when nu = 1).
        w : array_like, shape (nx,), optional
            Additive process disturbance; zero when omitted.
        v : array_like, shape (nv,), optional
            Measured disturbance; zero when omitted.

        Returns
        -------
        ndarray, shape (nx,)

        Raises
        ------
        DimensionError, InvalidParameterError
            An argument has the wrong size or is not finite.
        """
        x = _vector(x, "x", "LinearSystem.step", self.nx, "nx")
        u = _vector(u, "u", "LinearSystem.step", self.nu, "nu")
        x_next: FloatArray = self.A @ x + self.B @ u
        if v is not None:
            v = _vector(v, "v", "LinearSystem.step", self.nv, "nv")
            x_next += self.Bv @ v
        if w is not None:
            x_next += _vector(w, "w", "LinearSystem.step", self.nx, "nx")
        return x_next

    @checked_keywords
    def output(self, x: Any, u: Any = None, v: Any = None) -> FloatArray:
        """The output ``C x + D u + Dv v``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            State.
        u : array_like, shape (nu,), optional
            Input; zero when omitted (it matters only when D is nonzero).
        v : array_like, shape (nv,), optional
            Measured disturbance; zero when omitted.

        Returns
        -------
        ndarray, shape (ny,)

        Raises
        ------
        DimensionError, InvalidParameterError
            An argument has the wrong size or is not finite.
        """
        x = _vector(x, "x", "LinearSystem.output", self.nx, "nx")
        y: FloatArray = self.C @ x
        if u is not None:
            u = _vector(u, "u", "LinearSystem.output", self.nu, "nu")
            if self._has_D:
                y += self.D @ u
        if v is not None:
            v = _vector(v, "v", "LinearSystem.output", self.nv, "nv")
            y += self.Dv @ v
        return y

    def is_stable(self) -> bool:
        """Whether every eigenvalue of A lies strictly inside the unit circle."""
        return bool(np.max(np.abs(np.linalg.eigvals(self.A))) < 1.0)

    @property
    def names(self) -> dict[str, tuple[str, ...]]:
        """Signal names: a fresh dict mapping ``"x"``, ``"u"``, ``"y"``, ``"v"`` to tuples of str."""
        return dict(self._names)

    def __repr__(self) -> str:
        extra = (f", nv={self.nv}" if self.nv else "") + (", D != 0" if self._has_D else "")
        return f"LinearSystem(nx={self.nx}, nu={self.nu}, ny={self.ny}{extra}, dt={self.dt:g})"

