"""Hybrid systems: piecewise affine (PWA) and mixed logical dynamical (MLD) models.

PWASystem   ``x+ = A_i x + B_i u + f_i`` for ``(x, u)`` in the polyhedral region ``P_i`` of mode i
MLDSystem   Bemporad & Morari (1999): ``x+ = A x + B1 u + B2 delta + B3 z``,
            ``E2 delta + E3 z <= E1 u + E4 x + E5``, ``delta`` binary, ``z`` real

``PWASystem.to_mld(bounds)`` is the big-M translation: one binary per mode (``sum delta = 1``),
``delta_i = 1 => (x, u) in P_i``, and ``z_i = delta_i (A_i x + B_i u + f_i)`` with ``x+ = sum z_i``;
every big-M constant is an LP optimum over the bounded domain ``bounds`` (HiGHS).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen
from .._validate import as_float, as_matrix, as_vector, checked_keywords, describe
from ..errors import DimensionError, InvalidParameterError
from ..qp import MIQP, MIQPSolver, Status
from ..sets import Box, Polytope
from ._logic import LogicRows, domain_rows, exactly_one, implication, product

FloatArray = NDArray[np.float64]

__all__ = ["PWASystem", "MLDSystem"]


def _frozen(arr: FloatArray) -> FloatArray:
    arr = np.array(arr, dtype=np.float64)
    arr.flags.writeable = False
    return arr


def _product_set(X: Polytope, U: Polytope) -> Polytope:
    """``X x U`` as one polytope over ``(x, u)``."""
    A = np.zeros((X.A.shape[0] + U.A.shape[0], X.dim + U.dim))
    A[: X.A.shape[0], : X.dim] = X.A
    A[X.A.shape[0]:, X.dim:] = U.A
    return Polytope(A, np.concatenate([X.b, U.b]))


def _as_region_set(value: Any, name: str, owner: str, dim: int) -> Polytope:
    if isinstance(value, Polytope):
        return value
    if isinstance(value, (tuple, list)) and len(value) == 2:
        lo = as_vector(value[0], f"{name} (lower bound)", owner=owner, size=dim, allow_inf=True)
        hi = as_vector(value[1], f"{name} (upper bound)", owner=owner, size=dim, allow_inf=True)
        return Box(lo, hi)
    if isinstance(value, (int, float, np.integer, np.floating, np.ndarray)):
        mag = as_vector(value, name, owner=owner, size=dim)
        return Box(-mag, mag)
    raise InvalidParameterError(f"{name} of {owner} must be a Polytope, a Box, a pair (lo, hi) or a magnitude c; "
                                f"got {describe(value)}.")


def _vec(value: Any, name: str, owner: str, size: int, label: str) -> FloatArray:
    return as_vector(value, name, owner=owner, size=size, label=label)


class PWASystem(Frozen):
    """A piecewise affine system ``x+ = A_i x + B_i u + f_i`` if ``(x, u)`` lies in region i.

    Parameters
    ----------
    A : sequence of array_like, each (nx, nx)
        State matrices, one per mode.
    B : sequence of array_like, each (nx, nu)
        Input matrices, one per mode.
    regions : sequence of Polytope
        The region of each mode, over ``(x, u)`` (dimension nx + nu) or over x alone (dimension nx).
        Regions are closed; where they overlap (on shared facets) :meth:`mode` picks the lowest index.
    f : sequence of array_like, each (nx,), optional
        Affine terms (default zeros).
    C : array_like, shape (ny, nx), optional
        Output matrix (default the identity): ``y = C x``.
    dt : float, default 1.0
        Sample time in seconds.

    Notes
    -----
    ``step`` and ``output`` have LinearSystem's signatures, so a PWASystem is a plant for
    :func:`recede.simulate`. The modes need not cover the whole space; a point outside every region
    raises InvalidParameterError.
    """

    __slots__ = ("A", "B", "f", "regions", "C", "dt", "_G", "_g")
    A: tuple[FloatArray, ...]
    B: tuple[FloatArray, ...]
    f: tuple[FloatArray, ...]
    regions: tuple[Polytope, ...]
    C: FloatArray
    dt: float
    _G: tuple[FloatArray, ...]
    _g: tuple[FloatArray, ...]
    _immutable = "PWASystem is immutable; build a new one."
    _fields = ("A", "B", "regions", "f", "C", "dt")

    @checked_keywords
    def __init__(self, A: Sequence[Any], B: Sequence[Any], regions: Sequence[Polytope], f: Sequence[Any] | None = None,
                 C: Any = None, dt: float = 1.0) -> None:
        owner = "PWASystem"
        for name, value in (("A", A), ("B", B), ("regions", regions)):
            if isinstance(value, (np.ndarray, Polytope)) or not isinstance(value, (list, tuple)) or not value:
                raise InvalidParameterError(f"The '{name}' parameter of {owner} must be a nonempty list with one entry "
                                            f"per mode; got {describe(value)}.")
        s = len(A)
        if len(B) != s or len(regions) != s or (f is not None and len(f) != s):
            raise DimensionError(f"A, B, regions (and f) of {owner} must have one entry per mode; got {len(A)} A, "
                                 f"{len(B)} B, {len(regions)} regions" + ("" if f is None else f", {len(f)} f") + ".")
        A0 = as_matrix(A[0], "A[0]", owner=owner)
        nx = A0.shape[0]
        As = tuple(_frozen(as_matrix(a, f"A[{i}]", owner=owner, shape=(nx, nx), labels=("nx", "nx")))
                   for i, a in enumerate(A))
        B0 = as_matrix(B[0], "B[0]", owner=owner, shape=(nx, None), labels=("nx", "nu"))
        nu = B0.shape[1]
        Bs = tuple(_frozen(as_matrix(b, f"B[{i}]", owner=owner, shape=(nx, nu), labels=("nx", "nu")))
                   for i, b in enumerate(B))
        fs = tuple(_frozen(np.zeros(nx) if f is None else _vec(fi, f"f[{i}]", owner, nx, "nx"))
                   for i, fi in enumerate(f if f is not None else [None] * s))
        regs, Gs, gs = [], [], []
        for i, region in enumerate(regions):
            if not isinstance(region, Polytope):
                raise InvalidParameterError(f"regions[{i}] of {owner} must be a Polytope; got {describe(region)}.")
            if region.dim == nx + nu:
                G = region.A
            elif region.dim == nx:
                G = np.hstack([region.A, np.zeros((region.A.shape[0], nu))])
            else:
                raise DimensionError(f"regions[{i}] of {owner} has dimension {region.dim}; expected nx + nu = "
                                     f"{nx + nu} (a region over (x, u)) or nx = {nx} (over x alone).")
            lifted = Polytope(G, region.b)
            regs.append(lifted)
            Gs.append(_frozen(G))
            gs.append(_frozen(region.b))
        Cm = np.eye(nx) if C is None else as_matrix(C, "C", owner=owner, shape=(None, nx), labels=("ny", "nx"))
        fields: dict[str, Any] = dict(A=As, B=Bs, f=fs, regions=tuple(regs), C=_frozen(Cm),
                      dt=as_float(dt, "dt", owner=owner, minimum=0.0, strict=True), _G=tuple(Gs), _g=tuple(gs))
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self.A[0].shape[0])

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return int(self.B[0].shape[1])

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return int(self.C.shape[0])

    @property
    def nv(self) -> int:
        """Measured disturbances: none."""
        return 0

    @property
    def n_modes(self) -> int:
        """Number of modes."""
        return len(self.A)

    @property
    def names(self) -> dict[str, tuple[str, ...]]:
        """Signal names ``x1.., u1.., y1..``."""
        return {k: tuple(f"{k}{i + 1}" for i in range(n)) for k, n in (("x", self.nx), ("u", self.nu),
                                                                          ("y", self.ny), ("v", 0))}

    def _point(self, x: Any, u: Any, owner: str) -> tuple[FloatArray, FloatArray]:
        return _vec(x, "x", owner, self.nx, "nx"), _vec(u, "u", owner, self.nu, "nu")

    def _mode(self, xu: FloatArray, tol: float) -> int:
        for i, (G, g) in enumerate(zip(self._G, self._g)):
            if np.all(G @ xu <= g + tol):
                return i
        return -1

    @checked_keywords
    def mode(self, x: Any, u: Any, tol: float = 1e-9) -> int:
        """The mode whose region holds ``(x, u)`` (the lowest index where regions overlap).

        Parameters
        ----------
        x : array_like, shape (nx,)
            State.
        u : array_like, shape (nu,)
            Input.
        tol : float, default 1e-9
            Slack allowed on each region row.

        Returns
        -------
        int

        Raises
        ------
        InvalidParameterError
            If no region contains the point.
        """
        xa, ua = self._point(x, u, "PWASystem.mode")
        i = self._mode(np.concatenate([xa, ua]), tol)
        if i < 0:
            raise InvalidParameterError(
                f"(x, u) = ({describe(xa)}, {describe(ua)}) of PWASystem.mode lies in no mode's region; the "
                f"{self.n_modes} regions do not cover it.")
        return i

    @checked_keywords
    def step(self, x: Any, u: Any, w: Any = None, v: Any = None) -> FloatArray:
        """The next state ``A_i x + B_i u + f_i (+ w)`` of the mode i = ``mode(x, u)``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            State.
        u : array_like, shape (nu,)
            Input.
        w : array_like, shape (nx,), optional
            Additive disturbance.
        v : None
            No measured disturbances (must be None).

        Returns
        -------
        ndarray, shape (nx,)
        """
        if v is not None and np.size(v):
            raise DimensionError("v of PWASystem.step was given but the system has no measured disturbance (nv=0).")
        xa, ua = self._point(x, u, "PWASystem.step")
        i = self._mode(np.concatenate([xa, ua]), 1e-9)
        if i < 0:
            raise InvalidParameterError(
                f"(x, u) = ({describe(xa)}, {describe(ua)}) of PWASystem.step lies in no mode's region.")
        x_next: FloatArray = self.A[i] @ xa + self.B[i] @ ua + self.f[i]
        if w is not None:
            x_next = x_next + _vec(w, "w", "PWASystem.step", self.nx, "nx")
        return x_next

    @checked_keywords
    def output(self, x: Any, u: Any = None, v: Any = None) -> FloatArray:
        """The output ``C x``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            State.
        u, v : ignored
            Accepted for LinearSystem's signature (no feedthrough, no measured disturbance).

        Returns
        -------
        ndarray, shape (ny,)
        """
        y: FloatArray = self.C @ _vec(x, "x", "PWASystem.output", self.nx, "nx")
        return y

    def to_mld(self, bounds: Any) -> MLDSystem:
        """The equivalent MLD system on a bounded domain of ``(x, u)`` (big-M constants by LP).

        Parameters
        ----------
        bounds : Polytope or (X, U)
            The domain: a bounded Polytope over ``(x, u)`` (dimension nx + nu), or a pair of sets (each a
            Polytope, a Box, a pair ``(lo, hi)`` or a magnitude) for x and u. The MLD's inequalities include
            the domain, so that its big-M constants stay valid.

        Returns
        -------
        MLDSystem
            With one binary per mode (``delta_i = 1`` means mode i; ``modes`` maps them back), ``z`` the
            ``n_modes * nx`` products ``delta_i (A_i x + B_i u + f_i)``, and ``x+ = sum_i z_i``.

        Raises
        ------
        InvalidParameterError
            If the domain is unbounded or empty.
        """
        owner = "PWASystem.to_mld"
        nx, nu, s = self.nx, self.nu, self.n_modes
        if isinstance(bounds, Polytope):
            if bounds.dim != nx + nu:
                raise DimensionError(f"bounds of {owner} has dimension {bounds.dim}; expected nx + nu = {nx + nu} "
                                     "(or pass a pair (X, U)).")
            D = bounds
        elif isinstance(bounds, (tuple, list)) and len(bounds) == 2:
            D = _product_set(_as_region_set(bounds[0], "bounds[0] (the state set)", owner, nx),
                             _as_region_set(bounds[1], "bounds[1] (the input set)", owner, nu))
        else:
            raise InvalidParameterError(f"bounds of {owner} must be a Polytope over (x, u) or a pair (X, U); "
                                        f"got {describe(bounds)}.")
        nz = s * nx
        rows = domain_rows(D, n_delta=s, n_z=nz)
        rows = rows + exactly_one(range(s), n_delta=s, nw=nx + nu, n_z=nz)
        for i in range(s):
            rows = rows + implication(i, self._G[i], self._g[i], D, n_delta=s, n_z=nz)
            rows = rows + product(i, range(i * nx, (i + 1) * nx), np.hstack([self.A[i], self.B[i]]), self.f[i], D,
                                  n_delta=s, n_z=nz)
        return MLDSystem.from_rows(np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((nx, s)),
                                   np.hstack([np.eye(nx)] * s), rows, C=self.C, dt=self.dt, modes=range(s))

    def __repr__(self) -> str:
        return f"PWASystem(nx={self.nx}, nu={self.nu}, ny={self.ny}, modes={self.n_modes}, dt={self.dt:g})"


class MLDSystem(Frozen):
    """A mixed logical dynamical system (Bemporad & Morari 1999).

    ``x+ = A x + B1 u + B2 delta + B3 z``,  ``y = C x``,  ``E2 delta + E3 z <= E1 u + E4 x + E5``,
    with ``delta`` in ``{0, 1}^n_delta`` and ``z`` in ``R^n_z``.

    Parameters
    ----------
    A, B1, B2, B3 : array_like
        Shapes (nx, nx), (nx, nu), (nx, n_delta), (nx, n_z).
    E1, E2, E3, E4 : array_like
        Shapes (m, nu), (m, n_delta), (m, n_z), (m, nx).
    E5 : array_like, shape (m,)
        Right-hand side.
    C : array_like, shape (ny, nx), optional
        Output matrix (default the identity).
    dt : float, default 1.0
        Sample time in seconds.
    modes : sequence of int, optional
        Indices of binaries that one-hot encode a mode (as from ``PWASystem.to_mld``); then the mode of a
        ``delta`` is the index of its 1 among them.

    Notes
    -----
    The system is well posed when, for every admissible ``(x, u)``, the inequalities fix ``delta`` and
    ``z`` (as the PWA translation does away from region boundaries); :meth:`step` finds them by a MILP
    (HiGHS) and raises InvalidParameterError where none exist.
    """

    __slots__ = ("A", "B1", "B2", "B3", "E1", "E2", "E3", "E4", "E5", "C", "dt", "modes", "_feasibility")
    A: FloatArray
    B1: FloatArray
    B2: FloatArray
    B3: FloatArray
    E1: FloatArray
    E2: FloatArray
    E3: FloatArray
    E4: FloatArray
    E5: FloatArray
    C: FloatArray
    dt: float
    modes: tuple[int, ...] | None
    _feasibility: Any
    _immutable = "MLDSystem is immutable; build a new one."
    _fields = ("A", "B1", "B2", "B3", "E1", "E2", "E3", "E4", "E5", "C", "dt", "modes")

    @checked_keywords
    def __init__(self, A: Any, B1: Any, B2: Any, B3: Any, E1: Any, E2: Any, E3: Any, E4: Any, E5: Any,
                 C: Any = None, dt: float = 1.0, modes: Sequence[int] | None = None) -> None:
        owner = "MLDSystem"
        A_ = as_matrix(A, "A", owner=owner)
        nx = A_.shape[0]
        if A_.shape != (nx, nx):
            raise DimensionError(f"A of {owner} must be square (nx, nx); got shape {A_.shape}.")

        def mat(value: Any, name: str, rows: int | None, row_label: str, col_label: str,
                cols: int | None = None) -> FloatArray:
            arr = np.asarray(value, dtype=np.float64) if value is not None else None
            if arr is not None and arr.size == 0 and rows is not None and cols is not None:
                return np.zeros((rows, cols))
            return as_matrix(value, name, owner=owner, shape=(rows, cols), labels=(row_label, col_label))

        B1_ = mat(B1, "B1", nx, "nx", "nu")
        nu = B1_.shape[1]
        B2_ = np.zeros((nx, 0)) if B2 is None or np.size(B2) == 0 else mat(B2, "B2", nx, "nx", "n_delta")
        B3_ = np.zeros((nx, 0)) if B3 is None or np.size(B3) == 0 else mat(B3, "B3", nx, "nx", "n_z")
        nd, nz = B2_.shape[1], B3_.shape[1]
        E5_ = as_vector(E5, "E5", owner=owner, broadcast=False)
        m = E5_.shape[0]
        E1_ = mat(E1, "E1", m, "m", "nu", nu)
        E2_ = mat(E2, "E2", m, "m", "n_delta", nd)
        E3_ = mat(E3, "E3", m, "m", "n_z", nz)
        E4_ = mat(E4, "E4", m, "m", "nx", nx)
        Cm = np.eye(nx) if C is None else as_matrix(C, "C", owner=owner, shape=(None, nx), labels=("ny", "nx"))
        mode_idx = None
        if modes is not None:
            mode_idx = tuple(int(i) for i in modes)
            if not mode_idx or len(set(mode_idx)) != len(mode_idx) or min(mode_idx) < 0 or max(mode_idx) >= nd:
                raise InvalidParameterError(f"modes of {owner} must list distinct binary indices in 0..{nd - 1}; "
                                            f"got {list(modes)}.")
        fields = dict(A=A_, B1=B1_, B2=B2_, B3=B3_, E1=E1_, E2=E2_, E3=E3_, E4=E4_, E5=E5_, C=Cm)
        for name, value in fields.items():
            object.__setattr__(self, name, _frozen(value))
        object.__setattr__(self, "dt", as_float(dt, "dt", owner=owner, minimum=0.0, strict=True))
        object.__setattr__(self, "modes", mode_idx)
        object.__setattr__(self, "_feasibility", None)

    @classmethod
    def from_rows(cls, A: Any, B1: Any, B2: Any, B3: Any, rows: LogicRows, *, C: Any = None, dt: float = 1.0,
                  modes: Sequence[int] | None = None) -> MLDSystem:
        """An MLD system whose inequalities are ``rows`` over ``w = (x, u)``, ``delta`` and ``z``.

        Parameters
        ----------
        A, B1, B2, B3 : array_like
            Dynamics, as in the constructor.
        rows : LogicRows
            Inequalities ``W (x, u) + D delta + Z z <= rhs`` (from the logic helpers, stacked with ``+``).
        C, dt, modes : optional
            As in the constructor.

        Returns
        -------
        MLDSystem
        """
        if not isinstance(rows, LogicRows):
            raise InvalidParameterError(f"The 'rows' parameter of MLDSystem.from_rows must be LogicRows; got "
                                        f"{describe(rows)}.")
        nx = np.shape(A)[0]
        nw = rows.sizes[0]
        W = rows.w
        if nw < nx:
            raise DimensionError(f"rows of MLDSystem.from_rows have nw={nw} columns for (x, u); nx={nx} alone is more.")
        return cls(A, B1, B2, B3, -W[:, nx:], rows.delta, rows.z, -W[:, :nx], rows.rhs, C=C, dt=dt, modes=modes)

    nx = property(lambda self: int(self.A.shape[0]), doc="Number of states.")
    nu = property(lambda self: int(self.B1.shape[1]), doc="Number of inputs.")
    ny = property(lambda self: int(self.C.shape[0]), doc="Number of outputs.")
    nv = property(lambda self: 0, doc="Measured disturbances: none.")
    n_delta = property(lambda self: int(self.B2.shape[1]), doc="Number of binaries.")
    n_z = property(lambda self: int(self.B3.shape[1]), doc="Number of auxiliary reals.")
    n_rows = property(lambda self: int(self.E5.shape[0]), doc="Number of mixed-integer inequalities.")

    @property
    def names(self) -> dict[str, tuple[str, ...]]:
        """Signal names ``x1.., u1.., y1..``."""
        return {k: tuple(f"{k}{i + 1}" for i in range(n)) for k, n in (("x", self.nx), ("u", self.nu),
                                                                          ("y", self.ny), ("v", 0))}

    def mode_of(self, delta: Any) -> int:
        """The mode a binary vector stands for: with ``modes``, the position of its 1 among them; otherwise
        the integer ``sum_j delta_j 2^j``."""
        d = np.round(np.asarray(delta, dtype=np.float64).reshape(-1)).astype(int)
        if self.modes is not None:
            return int(np.argmax(d[list(self.modes)]))
        return int(np.sum(d * (1 << np.arange(d.shape[0]))))

    def auxiliary(self, x: Any, u: Any) -> tuple[FloatArray, FloatArray]:
        """``(delta, z)`` satisfying the inequalities at ``(x, u)`` (a MILP feasibility problem on HiGHS).

        Parameters
        ----------
        x : array_like, shape (nx,)
            State.
        u : array_like, shape (nu,)
            Input.

        Returns
        -------
        delta : ndarray, shape (n_delta,)
        z : ndarray, shape (n_z,)

        Raises
        ------
        InvalidParameterError
            If no ``(delta, z)`` satisfies them: ``(x, u)`` is outside the system's domain.
        """
        owner = "MLDSystem.auxiliary"
        xa = as_vector(x, "x", owner=owner, size=self.nx, label="nx")
        ua = as_vector(u, "u", owner=owner, size=self.nu, label="nu")
        nd, nz = self.n_delta, self.n_z
        if self._feasibility is None:
            G = np.hstack([self.E2, self.E3])
            if G.shape[1] == 0:
                G = np.zeros((self.n_rows, 1))
            problem = MIQP(None, np.zeros(G.shape[1]), G, None, self.E5, binary=range(nd))
            object.__setattr__(self, "_feasibility", MIQPSolver(problem, "highs"))
        rhs = self.E1 @ ua + self.E4 @ xa + self.E5
        res = self._feasibility.solve(upper=rhs)
        if res.status is not Status.OPTIMAL:
            raise InvalidParameterError(
                f"(x, u) = ({describe(xa)}, {describe(ua)}) of {owner} admits no (delta, z) satisfying "
                "E2 delta + E3 z <= E1 u + E4 x + E5: it lies outside the MLD system's domain.")
        return res.z[:nd].copy(), res.z[nd: nd + nz].copy()

    @checked_keywords
    def step(self, x: Any, u: Any, w: Any = None, v: Any = None) -> FloatArray:
        """The next state ``A x + B1 u + B2 delta + B3 z (+ w)``, with ``(delta, z)`` from :meth:`auxiliary`.

        Parameters
        ----------
        x, u, w, v : see PWASystem.step
            State, input, additive disturbance (optional) and no measured disturbance, as in
            :meth:`PWASystem.step`.

        Returns
        -------
        ndarray, shape (nx,)
        """
        if v is not None and np.size(v):
            raise DimensionError("v of MLDSystem.step was given but the system has no measured disturbance (nv=0).")
        delta, z = self.auxiliary(x, u)
        xa, ua = np.asarray(x, dtype=np.float64).reshape(-1), np.asarray(u, dtype=np.float64).reshape(-1)
        x_next: FloatArray = self.A @ xa + self.B1 @ ua + self.B2 @ delta + self.B3 @ z
        if w is not None:
            x_next = x_next + _vec(w, "w", "MLDSystem.step", self.nx, "nx")
        return x_next

    @checked_keywords
    def output(self, x: Any, u: Any = None, v: Any = None) -> FloatArray:
        """The output ``C x`` (as :meth:`PWASystem.output`).

        Parameters
        ----------
        x, u, v : see PWASystem.output
            The state (nx,); u and v are accepted for LinearSystem's signature and ignored.
        """
        y: FloatArray = self.C @ _vec(x, "x", "MLDSystem.output", self.nx, "nx")
        return y

    def __repr__(self) -> str:
        return (f"MLDSystem(nx={self.nx}, nu={self.nu}, n_delta={self.n_delta}, n_z={self.n_z}, "
                f"rows={self.n_rows}, dt={self.dt:g})")
