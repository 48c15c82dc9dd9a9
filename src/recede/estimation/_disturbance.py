"""Unmeasured-disturbance and measurement-noise models for offset-free estimation (the notes' augmented model)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen, slot_values, view
from .._validate import as_matrix, check_measured, checked_keywords, describe, format_mode
from ..errors import DimensionError, InvalidParameterError
from ..systems import LinearSystem
from ._observer import _frozen, check_system, undetectable_mode

__all__ = ["DisturbanceModel", "augment", "output_disturbance_model", "input_disturbance_model"]

FloatArray = NDArray[np.float64]


def _names(names: Any, size: int, owner: str) -> tuple[str, ...]:
    if names is None:
        return tuple(f"d{i + 1}" for i in range(size))
    if isinstance(names, str) or not isinstance(names, Sequence):
        raise InvalidParameterError(f"names of {owner} must be a sequence of str; got {describe(names)}.")
    labels = tuple(names)
    if not all(isinstance(label, str) for label in labels) or len(labels) != size:
        raise InvalidParameterError(
            f"names of {owner} must hold {size} str (one per disturbance state); got {describe(names)}."
        )
    return labels


class DisturbanceModel(Frozen):
    """Unmeasured disturbances (and optional measurement noise) added to a plant for estimation.

    With the plant ``x+ = A x + B u + Bv v``, ``y = C x + D u + Dv v``, the model of the notes is

    .. math::

        x_d^+ = \\bar A x_d, \\quad d = \\bar C x_d, \\quad
        x^+ = A x + B u + B_v v + B_d d, \\quad y = C x + D u + D_v v + D_d d + \\tilde C x_m,
        \\quad x_m^+ = \\tilde A x_m

    (noise inputs omitted: they shape the Kalman filter's Q, not the model). The default
    ``Abar = I``, ``Cbar = I`` makes every disturbance an integrator, the usual choice for
    offset-free tracking.

    Parameters
    ----------
    Bd : array_like, shape (nx, nd)
        How the disturbance ``d`` enters the plant state.
    Dd : array_like, shape (ny, nd)
        How ``d`` enters the outputs (rows for every output; the observer keeps the measured ones).
    Abar : array_like, shape (nxd, nxd), optional
        Disturbance dynamics; the identity (nxd = nd, integrators) when omitted.
    Cbar : array_like, shape (nd, nxd), optional
        Disturbance output map ``d = Cbar x_d``; the identity when omitted (then nxd must equal nd).
    Atilde : array_like, shape (nxm, nxm), optional
        Measurement-noise dynamics; no noise states when omitted.
    Ctilde : array_like, shape (ny, nxm), optional
        How the noise states enter the outputs; required with ``Atilde``.
    names : sequence of str, optional
        Names of the nxd disturbance states; ``d1, d2, ...`` when omitted. Noise states are
        named ``m1, m2, ...``.

    Raises
    ------
    DimensionError
        A matrix has the wrong shape.
    InvalidParameterError
        A non-finite entry, nd = 0, ``Atilde`` without ``Ctilde`` (or the reverse), or bad ``names``.
    UnknownParameterError
        An unknown keyword argument.
    """

    __slots__ = ("Bd", "Dd", "Abar", "Cbar", "Atilde", "Ctilde", "names", "_channels")

    Bd: FloatArray
    Dd: FloatArray
    Abar: FloatArray
    Cbar: FloatArray
    Atilde: FloatArray
    Ctilde: FloatArray
    names: tuple[str, ...]
    _channels: tuple[str, ...]
    _immutable = "DisturbanceModel is immutable; cannot set {name!r}. Build a new one instead."
    _immutable_delete = "DisturbanceModel is immutable; cannot delete {name!r}."

    def __init__(
        self, Bd: Any, Dd: Any, *, Abar: Any = None, Cbar: Any = None, Atilde: Any = None, Ctilde: Any = None,
        names: Sequence[str] | None = None,
    ) -> None:
        owner = "DisturbanceModel"
        Bd = as_matrix(Bd, "Bd", owner=owner)
        nd = Bd.shape[1]
        if nd == 0 or Bd.shape[0] == 0:
            raise InvalidParameterError(f"Bd of {owner} must have nx >= 1 rows and nd >= 1 columns; got {Bd.shape}.")
        Dd = as_matrix(Dd, "Dd", owner=owner, shape=(None, nd), labels=("ny", "nd"))
        if Abar is None:
            Abar = np.eye(nd)
        Abar = as_matrix(Abar, "Abar", owner=owner)
        nxd = Abar.shape[0]
        Abar = as_matrix(Abar, "Abar", owner=owner, shape=(nxd, nxd), labels=("nxd", "nxd"))
        if Cbar is None:
            if nxd != nd:
                raise DimensionError(
                    f"Cbar of {owner} is needed when Abar is not nd x nd (Abar is {nxd}x{nxd}, nd={nd})."
                )
            Cbar = np.eye(nd)
        Cbar = as_matrix(Cbar, "Cbar", owner=owner, shape=(nd, nxd), labels=("nd", "nxd"))
        if (Atilde is None) != (Ctilde is None):
            raise InvalidParameterError(f"{owner} takes Atilde and Ctilde together (a noise model needs both).")
        if Atilde is None:
            Atilde, Ctilde = np.zeros((0, 0)), np.zeros((Dd.shape[0], 0))
        else:
            Atilde = as_matrix(Atilde, "Atilde", owner=owner)
            nxm = Atilde.shape[0]
            Atilde = as_matrix(Atilde, "Atilde", owner=owner, shape=(nxm, nxm), labels=("nxm", "nxm"))
            Ctilde = as_matrix(Ctilde, "Ctilde", owner=owner, shape=(Dd.shape[0], nxm), labels=("ny", "nxm"))
        labels = _names(names, nxd, owner)
        channels = tuple(f"disturbance state {label}" for label in labels)
        self._fill(Bd, Dd, Abar, Cbar, Atilde, Ctilde, labels, channels)

    def _fill(self, Bd: FloatArray, Dd: FloatArray, Abar: FloatArray, Cbar: FloatArray, Atilde: FloatArray,
              Ctilde: FloatArray, names: tuple[str, ...], channels: tuple[str, ...]) -> None:
        put = object.__setattr__
        for key, arr in (("Bd", Bd), ("Dd", Dd), ("Abar", Abar), ("Cbar", Cbar), ("Atilde", Atilde),
                         ("Ctilde", Ctilde)):
            put(self, key, _frozen(arr))
        put(self, "names", names)
        put(self, "_channels", channels)

    @classmethod
    def _integrators(cls, Bd: FloatArray, Dd: FloatArray, names: tuple[str, ...],
                     channels: tuple[str, ...]) -> DisturbanceModel:
        new = cls.__new__(cls)
        nd = Bd.shape[1]
        new._fill(Bd, Dd, np.eye(nd), np.eye(nd), np.zeros((0, 0)), np.zeros((Dd.shape[0], 0)), names, channels)
        return new

    @property
    def nd(self) -> int:
        """Number of disturbance signals ``d``."""
        return int(self.Bd.shape[1])

    @property
    def nxd(self) -> int:
        """Number of disturbance states ``x_d``."""
        return int(self.Abar.shape[0])

    @property
    def nxm(self) -> int:
        """Number of measurement-noise states ``x_m``."""
        return int(self.Atilde.shape[0])

    channels: tuple[str, ...] = view(
        "_channels", 'What each disturbance state models, as used in error messages (e.g. "output integrator on '
        'y2").')

    def __repr__(self) -> str:
        noise = f", nxm={self.nxm}" if self.nxm else ""
        return f"DisturbanceModel(nx={self.Bd.shape[0]}, ny={self.Dd.shape[0]}, nd={self.nd}, nxd={self.nxd}{noise})"

    def _portable_fields(self) -> dict[str, Any]:  # (the integrator models carry their own channel words)
        return slot_values(self)


def _augmented_matrices(system: LinearSystem, model: DisturbanceModel) -> tuple[FloatArray, FloatArray]:
    nx, nxd, nxm = system.nx, model.nxd, model.nxm
    n = nx + nxd + nxm
    A = np.zeros((n, n))
    A[:nx, :nx] = system.A
    A[:nx, nx : nx + nxd] = model.Bd @ model.Cbar
    A[nx : nx + nxd, nx : nx + nxd] = model.Abar
    A[nx + nxd :, nx + nxd :] = model.Atilde
    C = np.hstack([system.C, model.Dd @ model.Cbar, model.Ctilde])
    return A, C


def _integrator_count(model: DisturbanceModel) -> int:
    """Geometric multiplicity of z = 1 in blockdiag(Abar, Atilde): the number of independent integrators."""
    n = model.nxd + model.nxm
    block = np.zeros((n, n))
    block[: model.nxd, : model.nxd] = model.Abar
    block[model.nxd :, model.nxd :] = model.Atilde
    return int(n - np.linalg.matrix_rank(block - np.eye(n), tol=1e-9 * max(1.0, float(np.abs(block).max()))))


def _first_failure(A: FloatArray, Cm: FloatArray, nx: int) -> tuple[int, complex] | None:
    """Add the extra states one at a time (where the leading block is autonomous); the first whose
    addition makes ``(A, C_m)`` undetectable, with the mode, or None if the full model is detectable."""
    n = A.shape[0]
    for k in range(nx + 1, n + 1):
        if k < n and np.any(A[:k, k:]):
            continue
        mode = undetectable_mode(A[:k, :k], Cm[:, :k])
        if mode is not None:
            return k - nx - 1, mode
    return None


def _check_detectable(system: LinearSystem, model: DisturbanceModel, measured: tuple[int, ...], owner: str) -> None:
    rows = list(measured)
    mode = undetectable_mode(system.A, system.C[rows])
    if mode is not None:
        raise InvalidParameterError(
            f"The plant given to {owner} is not detectable from the measured outputs {measured} (mode at "
            f"z = {format_mode(mode)}); no disturbance model can fix that. Measure more outputs."
        )
    count, nm = _integrator_count(model), len(measured)
    if count > nm:
        raise InvalidParameterError(
            f"The disturbance model given to {owner} has {count} integrators but only {nm} measured outputs; "
            "the number of integrators cannot exceed the number of measured outputs (otherwise "
            "rank [I - A_aug; C_aug] < nx_aug and the augmented model is undetectable). Remove integrators."
        )
    A, C = _augmented_matrices(system, model)
    failure = _first_failure(A, C[rows], system.nx)
    if failure is not None:
        index, mode = failure
        channels = model.channels + tuple(f"measurement-noise state m{i + 1}" for i in range(model.nxm))
        raise InvalidParameterError(
            f"The {channels[index]} makes the augmented model undetectable (mode at z = {format_mode(mode)}) "
            f"in {owner}: the observer could not tell it apart from the plant's states. Move that disturbance "
            "(e.g. to an input) or drop it."
        )


def _check_model(system: LinearSystem, model: Any, owner: str) -> DisturbanceModel:
    if not isinstance(model, DisturbanceModel):
        raise InvalidParameterError(
            f"The 'model' parameter of {owner} must be a DisturbanceModel. Got {type(model).__name__} instead."
        )
    if model.Bd.shape[0] != system.nx:
        raise DimensionError(
            f"Bd of the DisturbanceModel has {model.Bd.shape[0]} rows but the system has nx={system.nx} states."
        )
    if model.Dd.shape[0] != system.ny:
        raise DimensionError(
            f"Dd of the DisturbanceModel has {model.Dd.shape[0]} rows but the system has ny={system.ny} outputs."
        )
    return model


@checked_keywords
def augment(system: LinearSystem, model: DisturbanceModel, *, measured: Any = None) -> LinearSystem:
    """The plant with its disturbance (and noise) states appended: the observer-design model of the notes.

    Parameters
    ----------
    system : LinearSystem
        The plant ``(A, B, C, D, Bv, Dv)``.
    model : DisturbanceModel
        The disturbance and measurement-noise model.
    measured : sequence of int, optional
        Indices of the measured outputs, for the detectability check; all outputs when omitted.

    Returns
    -------
    LinearSystem
        State ``[x; x_d; x_m]`` with ``A_aug = [[A, Bd Cbar, 0], [0, Abar, 0], [0, 0, Atilde]]``,
        ``B_aug = [B; 0; 0]``, ``Bv_aug = [Bv; 0; 0]``, ``C_aug = [C, Dd Cbar, Ctilde]``, D and
        Dv unchanged; the new states are named from ``model.names`` and ``m1, m2, ...``.

    Raises
    ------
    DimensionError
        ``model`` does not match the system's nx or ny.
    InvalidParameterError
        The augmented model is not detectable from the measured outputs (the message names the
        disturbance state that breaks it and the mode), there are more integrators than measured
        outputs, or ``measured`` is bad.

    Notes
    -----
    Detectability is checked with the PBH test ``rank [z I - A_aug; C_aug,m] = nx_aug`` for every
    eigenvalue ``|z| >= 1``. A detectable augmented model needs no more integrators (eigenvalues
    of ``Abar`` at 1, counted by geometric multiplicity) than measured outputs.
    """
    owner = "augment"
    system = check_system(system, owner)
    model = _check_model(system, model, owner)
    indices = check_measured(measured, system.ny, owner)
    _check_detectable(system, model, indices, owner)
    A, C = _augmented_matrices(system, model)
    extra = A.shape[0] - system.nx
    B = np.vstack([system.B, np.zeros((extra, system.nu))])
    names = system.names
    names["x"] = names["x"] + model.names + tuple(f"m{i + 1}" for i in range(model.nxm))
    Bv = np.vstack([system.Bv, np.zeros((extra, system.nv))]) if system.nv else None
    Dv = system.Dv if system.nv else None
    return LinearSystem(A, B, C, system.D, dt=system.dt, Bv=Bv, Dv=Dv, names=names)


def _detectable(system: LinearSystem, Bd: FloatArray, Dd: FloatArray, measured: tuple[int, ...]) -> complex | None:
    """The undetectable mode of the plant with integrating disturbances (Bd, Dd), or None."""
    model = DisturbanceModel._integrators(Bd, Dd, tuple(f"d{i}" for i in range(Bd.shape[1])),
                                          tuple("" for _ in range(Bd.shape[1])))
    A, C = _augmented_matrices(system, model)
    return undetectable_mode(A, C[list(measured)])


@checked_keywords
def output_disturbance_model(system: LinearSystem, measured: Any = None, *, fallback: bool = True) -> DisturbanceModel:
    """The industrial default: an integrated white-noise disturbance on each measured output.

    For each measured output ``y_i`` in turn an output integrator (``Bd`` column 0, ``Dd``
    column ``e_i``) is added. If it would make the augmented model undetectable — typically
    because ``y_i`` already sees an integrating plant mode — an integrator on an input not yet
    used (``Bd`` column ``B[:, j]``, ``Dd`` column ``D[:, j]``) replaces it, the first input that
    keeps the model detectable. There is one integrator per measured output, so the number of
    integrators never exceeds the number of measured outputs.

    Parameters
    ----------
    system : LinearSystem
        The plant.
    measured : sequence of int, optional
        Indices of the measured outputs; all outputs when omitted.
    fallback : bool, default True
        Replace an undetectable output integrator by an input integrator; with False, raise instead.

    Returns
    -------
    DisturbanceModel
        Integrators (``Abar = I``, ``Cbar = I``) named ``d_y1, ...`` (outputs) or ``d_u1, ...``
        (inputs); ``model.channels`` says which is which.

    Raises
    ------
    InvalidParameterError
        The plant is not detectable from the measured outputs; or an output integrator makes the
        augmented model undetectable and no input integrator can replace it (or ``fallback`` is
        False): "the output integrator on y2 makes the augmented model undetectable (mode at z = 1)".
    """
    owner = "output_disturbance_model"
    system = check_system(system, owner)
    indices = check_measured(measured, system.ny, owner)
    if not isinstance(fallback, (bool, np.bool_)):
        raise InvalidParameterError(f"The 'fallback' parameter of {owner} must be a bool. Got {describe(fallback)} instead.")
    mode = undetectable_mode(system.A, system.C[list(indices)])
    if mode is not None:
        raise InvalidParameterError(
            f"The plant given to {owner} is not detectable from the measured outputs {indices} (mode at "
            f"z = {format_mode(mode)}); no disturbance model can fix that. Measure more outputs."
        )
    y_names, u_names = system.names["y"], system.names["u"]
    Bd_cols: list[FloatArray] = []
    Dd_cols: list[FloatArray] = []
    names: list[str] = []
    channels: list[str] = []
    used_inputs: set[int] = set()

    def fits(b: FloatArray, d: FloatArray) -> complex | None:
        return _detectable(system, np.column_stack([*Bd_cols, b]), np.column_stack([*Dd_cols, d]), indices)

    for i in indices:
        b, d = np.zeros(system.nx), np.eye(system.ny)[i]
        mode = fits(b, d)
        if mode is None:
            Bd_cols.append(b)
            Dd_cols.append(d)
            names.append(f"d_{y_names[i]}")
            channels.append(f"output integrator on {y_names[i]}")
            continue
        message = (f"The output integrator on {y_names[i]} makes the augmented model undetectable "
                   f"(mode at z = {format_mode(mode)})")
        if not fallback:
            raise InvalidParameterError(f"{message} in {owner}. Use fallback=True to put an input integrator instead.")
        for j in range(system.nu):
            if j in used_inputs:
                continue
            b, d = system.B[:, j].copy(), system.D[:, j].copy()
            if fits(b, d) is None:
                used_inputs.add(j)
                Bd_cols.append(b)
                Dd_cols.append(d)
                names.append(f"d_{u_names[j]}")
                channels.append(f"input integrator on {u_names[j]}")
                break
        else:
            raise InvalidParameterError(
                f"{message} in {owner}, and no unused input integrator keeps it detectable. Build a "
                "DisturbanceModel by hand or measure fewer outputs."
            )
    return DisturbanceModel._integrators(np.column_stack(Bd_cols), np.column_stack(Dd_cols), tuple(names),
                                         tuple(channels))


@checked_keywords
def input_disturbance_model(system: LinearSystem, measured: Any = None) -> DisturbanceModel:
    """An integrated disturbance on every input: ``x+ = A x + B (u + d)``, ``y = C x + D (u + d)``.

    Parameters
    ----------
    system : LinearSystem
        The plant.
    measured : sequence of int, optional
        Indices of the measured outputs, for the detectability check; all outputs when omitted.

    Returns
    -------
    DisturbanceModel
        ``Bd = B``, ``Dd = D``, ``Abar = I``, ``Cbar = I``; states named ``d_u1, ...``.

    Raises
    ------
    InvalidParameterError
        nu exceeds the number of measured outputs (more integrators than measured outputs), or
        an input integrator makes the augmented model undetectable (the message names it).
    """
    owner = "input_disturbance_model"
    system = check_system(system, owner)
    indices = check_measured(measured, system.ny, owner)
    u_names = system.names["u"]
    model = DisturbanceModel._integrators(
        system.B.copy(), system.D.copy(), tuple(f"d_{u}" for u in u_names),
        tuple(f"input integrator on {u}" for u in u_names),
    )
    _check_detectable(system, model, indices, owner)
    return model

