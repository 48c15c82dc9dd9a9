"""Nonlinear systems ``x+ = F(x, u)``, ``y = h(x, u)``: discretisation, Jacobians and linearisation by CasADi."""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen, view
from .._validate import as_choice, as_float, as_int, as_matrix, as_vector, checked_keywords, describe
from ..errors import DimensionError, InvalidParameterError, RecedeWarning
from ._linear import LinearSystem, _check_names

__all__ = ["NonlinearSystem", "casadi_function"]

FloatArray = NDArray[np.float64]
_OWNER = "NonlinearSystem"
_TIMES = ("continuous", "discrete")
_INTEGRATORS = ("rk4", "collocation")


# -- turning user functions into CasADi Functions ------------------------------------------------------
def _as_column(value: Any) -> Any:
    """A traced result (SX, DM, float, list or object array of them) as one SX column."""
    if isinstance(value, (ca.SX, ca.DM)):
        return ca.reshape(ca.SX(value), -1, 1)
    if isinstance(value, ca.MX):
        raise TypeError("an MX result cannot be traced with SX symbols")
    if isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.dtype == object):
        items = [_as_column(item) for item in np.asarray(value, dtype=object).reshape(-1)]
        return ca.vertcat(*items) if items else ca.SX(0, 1)
    arr = np.asarray(value, dtype=np.float64)
    return ca.SX(ca.DM(arr.reshape(-1, 1)))


def _numeric(fn: Callable[..., Any], args: list[FloatArray]) -> FloatArray:
    return np.asarray(fn(*args), dtype=np.float64).reshape(-1)


class _NumericFunction(ca.Callback):
    """A Python function of NumPy vectors as a CasADi Function; derivatives by central differences."""

    def __init__(self, name: str, fn: Callable[..., Any], sizes: tuple[int, ...], out: int) -> None:
        ca.Callback.__init__(self)
        self._fn, self._sizes, self._out = fn, sizes, out
        self.construct(name, {"enable_fd": True, "fd_method": "central"})

    def get_n_in(self) -> int:
        return len(self._sizes)

    def get_n_out(self) -> int:
        return 1

    def get_sparsity_in(self, i: int) -> Any:
        return ca.Sparsity.dense(self._sizes[i], 1)

    def get_sparsity_out(self, i: int) -> Any:
        return ca.Sparsity.dense(self._out, 1)

    def eval(self, args: Sequence[Any]) -> list[Any]:
        values = [np.asarray(a, dtype=np.float64).reshape(-1) for a in args]
        return [ca.DM(_numeric(self._fn, values))]


def _probes(sizes: tuple[int, ...]) -> list[list[FloatArray]]:
    """Two deterministic, generic test points (no symmetry, no zeros) for checking a traced function."""
    points = []
    for seed in (1, 2):
        points.append([0.1 * seed * np.sin(np.arange(1, n + 1) * (0.7 + 0.3 * seed) + i) for i, n in enumerate(sizes)])
    return points


def casadi_function(fn: Any, sizes: tuple[int, ...], name: str, owner: str,
                    out: int | None = None, label: str = "") -> tuple[Any, list[Any], str | None]:
    """``fn`` (a Python callable of NumPy vectors, or a CasADi Function) as a CasADi Function.

    A callable is first traced with CasADi SX symbols; the trace is accepted only if it agrees with
    the callable at two test points. Otherwise the callable is wrapped as a numeric function whose
    derivatives come from central finite differences.

    Returns
    -------
    (function, keep, note)
        The Function, the Python objects it needs kept alive, and None if the derivatives are exact
        (CasADi) or a note saying why finite differences are used.
    """
    if isinstance(fn, ca.Function):
        if fn.n_in() != len(sizes) or fn.n_out() != 1:
            raise DimensionError(f"{name} of {owner} as a casadi.Function must have {len(sizes)} inputs and 1 "
                                 f"output; got {fn.n_in()} inputs and {fn.n_out()} outputs.")
        for i, n in enumerate(sizes):
            if fn.size_in(i) != (n, 1):
                raise DimensionError(f"input {i} of {name} of {owner} must be a column of {n} entries; "
                                     f"got shape {fn.size_in(i)}.")
        rows, cols = fn.size_out(0)
        if cols != 1 or (out is not None and rows != out):
            want = f"({out}, 1)" if out is not None else "a column"
            raise DimensionError(f"the output of {name} of {owner} must have shape {want}; got {fn.size_out(0)}.")
        return fn, [], None
    if not callable(fn):
        raise InvalidParameterError(f"{name} of {owner} must be a callable or a casadi.Function; got {describe(fn)}.")
    symbols = [ca.SX.sym(f"a{i}", n) for i, n in enumerate(sizes)]
    note: str | None = None
    traced = None
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            expr = _as_column(fn(*symbols))
        traced = ca.Function(name, symbols, [expr])
    except Exception as exc:  # any failure of the trace sends us to finite differences
        note = f"tracing with CasADi symbols failed ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})"
    probes = _probes(sizes)
    try:
        with np.errstate(all="ignore"):
            values = [_numeric(fn, point) for point in probes]
    except Exception as exc:
        raise InvalidParameterError(f"{name} of {owner} failed on NumPy arrays of sizes {sizes}: "
                                    f"{type(exc).__name__}: {exc}") from exc
    size = values[0].size
    if out is not None and size != out:
        what = f"{label}={out}" if label else str(out)
        raise DimensionError(f"{name} of {owner} must return {what} values; got {size}.")
    if traced is not None:
        if traced.size_out(0) != (size, 1):
            note = f"its CasADi trace has shape {traced.size_out(0)} but it returns {size} values"
        else:
            for point, value in zip(probes, values):
                trace = np.asarray(traced(*point), dtype=np.float64).reshape(-1)
                if not np.allclose(trace, value, rtol=1e-9, atol=1e-12, equal_nan=True):
                    note = "its CasADi trace differs from its NumPy values (data-dependent branches?)"
                    break
        if note is None:
            return traced, [], None
    callback = _NumericFunction(name, fn, sizes, size)
    return callback, [callback], note


def _positional_count(fn: Any) -> int:
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return 2
    if any(p.kind is p.VAR_POSITIONAL for p in params):
        return 2
    return sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) for p in params)


# -- discretisation ---------------------------------------------------------------------------------
def _rk4(f: Any, sym: Any, nx: int, nu: int, dt: float, substeps: int) -> Any:
    x, u = sym.sym("x", nx), sym.sym("u", nu)
    h = dt / substeps
    xk = x
    for _ in range(substeps):
        k1 = f(xk, u)
        k2 = f(xk + 0.5 * h * k1, u)
        k3 = f(xk + 0.5 * h * k2, u)
        k4 = f(xk + h * k3, u)
        xk = xk + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return ca.Function("F", [x, u], [xk])


def _collocation(f: Any, nx: int, nu: int, dt: float, substeps: int, degree: int) -> Any:
    x: Any = ca.MX.sym("x", nx)
    u: Any = ca.MX.sym("u", nu)
    opts: dict[str, Any] = {"number_of_finite_elements": substeps, "interpolation_order": degree,
                            "collocation_scheme": "radau", "rootfinder": "newton"}
    integrator = ca.integrator("collocation", "collocation", {"x": x, "p": u, "ode": f(x, u)}, 0.0, dt, opts)
    return ca.Function("F", [x, u], [integrator(x0=x, p=u)["xf"]])


class NonlinearSystem(Frozen):
    """A nonlinear system ``x+ = F(x, u) + w``, ``y = h(x, u)``, with CasADi derivatives.

    ``F`` is ``f`` itself (``time="discrete"``) or the discretisation of ``dx/dt = f(x, u)`` over
    one sample ``dt`` with ``u`` held (``time="continuous"``): classical Runge-Kutta 4 with
    ``substeps`` equal steps, or Radau collocation (``collocation_degree`` points per element,
    ``substeps`` elements, solved by Newton's method inside CasADi). Instances are immutable.

    Parameters
    ----------
    f : callable or casadi.Function
        ``f(x, u)`` returning ``dx/dt`` (continuous) or ``x+`` (discrete) as nx values, for NumPy
        vectors ``x`` (nx,) and ``u`` (nu,). A callable is traced with CasADi symbols (use NumPy
        or CasADi functions such as ``np.sin``; no ``if`` on the values) and then differentiated
        exactly; if the trace fails or disagrees with the NumPy values, its derivatives come
        from central finite differences (a RecedeWarning says so, ``derivatives`` records it).
    nx, nu : int, optional
        Numbers of states and inputs; required for a callable, read from a casadi.Function.
    dt : float
        Sample time in seconds, > 0.
    output : callable or casadi.Function, optional
        ``h(x, u)`` (or ``h(x)``) returning the ny outputs; the identity ``y = x`` when omitted.
    time : {"continuous", "discrete"}, default "continuous"
        Whether ``f`` is a vector field or the sampled map.
    integrator : {"rk4", "collocation"}, default "rk4"
        Discretisation of a continuous ``f``.
    substeps : int, optional
        RK4 steps or collocation elements per sample (default 1); only with ``time="continuous"``.
    collocation_degree : int, default 3
        Radau points per collocation element (1..9).
    names : mapping, optional
        Signal names as in :class:`LinearSystem` (keys ``"x"``, ``"u"``, ``"y"``).

    Raises
    ------
    InvalidParameterError
        A bad option, a non-callable ``f``, missing ``nx``/``nu``, or a function that fails on arrays.
    DimensionError
        ``f`` or ``output`` returns the wrong number of values, or a Function's sizes disagree.
    UnknownParameterError
        An unknown keyword argument.
    """

    __slots__ = ("nx", "nu", "ny", "nv", "dt", "time", "integrator", "substeps", "derivatives",
                 "output_is_identity", "_F", "_h", "_sym", "_jac", "_out_jac", "_keep", "_names")
    nx: int
    nu: int
    ny: int
    nv: int
    dt: float
    time: str
    integrator: str
    substeps: int
    derivatives: str
    output_is_identity: bool
    _F: Any
    _h: Any
    _sym: Any
    _jac: Any
    _out_jac: Any
    _keep: list[Any]
    _names: dict[str, tuple[str, ...]]
    _immutable = "NonlinearSystem is immutable; cannot set {name!r}. Build a new one instead."
    _immutable_delete = "NonlinearSystem is immutable; cannot delete {name!r}."

    def __init__(
        self, f: Any, nx: int | None = None, nu: int | None = None, *, dt: float, output: Any = None,
        time: str = "continuous", integrator: str = "rk4", substeps: int | None = None,
        collocation_degree: int = 3, names: Mapping[str, Any] | None = None,
    ) -> None:
        dt = as_float(dt, "dt", owner=_OWNER, minimum=0.0, strict=True)
        time = as_choice(time, "time", owner=_OWNER, choices=_TIMES)
        integrator = as_choice(integrator, "integrator", owner=_OWNER, choices=_INTEGRATORS)
        degree = as_int(collocation_degree, "collocation_degree", owner=_OWNER, minimum=1, maximum=9)
        if time == "discrete" and (substeps is not None or integrator != "rk4"):
            raise InvalidParameterError(
                f"substeps and integrator of {_OWNER} apply only to time='continuous'; a discrete f is the "
                "sampled map itself. Omit them.")
        steps = 1 if substeps is None else as_int(substeps, "substeps", owner=_OWNER, minimum=1)
        if isinstance(f, ca.Function):
            if f.n_in() != 2:
                raise DimensionError(f"f of {_OWNER} as a casadi.Function must take (x, u); got {f.n_in()} inputs.")
            fn_nx, fn_nu = f.size1_in(0), f.size1_in(1)
            for label, given, found in (("nx", nx, fn_nx), ("nu", nu, fn_nu)):
                if given is not None and as_int(given, label, owner=_OWNER, minimum=1) != found:
                    raise DimensionError(f"{label}={given} was given to {_OWNER} but f takes {label}={found}.")
            nx, nu = fn_nx, fn_nu
        elif not callable(f):
            raise InvalidParameterError(f"f of {_OWNER} must be a callable f(x, u) or a casadi.Function; "
                                        f"got {describe(f)}.")
        elif nx is None or nu is None:
            raise InvalidParameterError(f"{_OWNER} needs nx= and nu= for a Python callable f (they cannot be "
                                        "read from it); pass both.")
        nx = as_int(nx, "nx", owner=_OWNER, minimum=1)
        nu = as_int(nu, "nu", owner=_OWNER, minimum=1)
        f_fun, keep, note = casadi_function(f, (nx, nu), "f", _OWNER, out=nx, label="nx")
        notes = [] if note is None else [f"f: {note}"]
        sym: Any = ca.SX if f_fun.is_a("SXFunction") else ca.MX
        if time == "discrete":
            F = f_fun
        elif integrator == "rk4":
            F = _rk4(f_fun, sym, nx, nu, dt, steps)
        else:
            F = _collocation(f_fun, nx, nu, dt, steps, degree)
            sym = ca.MX
        identity = output is None
        if identity:
            x_id: Any = ca.SX.sym("x", nx)
            h = ca.Function("h", [x_id, ca.SX.sym("u", nu)], [x_id])
        else:
            out_fn = output
            if not isinstance(output, ca.Function) and callable(output) and _positional_count(output) == 1:
                def out_fn(x: Any, u: Any, _h: Any = output) -> Any:
                    return _h(x)
            elif isinstance(output, ca.Function) and output.n_in() == 1:
                kind: Any = ca.SX if output.is_a("SXFunction") else ca.MX
                x1: Any = kind.sym("x", nx)
                out_fn = ca.Function("h", [x1, kind.sym("u", nu)], [output(x1)])
            h, keep_h, note_h = casadi_function(out_fn, (nx, nu), "output", _OWNER)
            keep += keep_h
            if note_h is not None:
                notes.append(f"output: {note_h}")
            if not h.is_a("SXFunction"):
                sym = ca.MX
        if notes:
            warnings.warn(f"{_OWNER}: derivatives by finite differences, because for " + "; ".join(notes)
                          + ". Write f with NumPy/CasADi operations (no branches on values) for exact ones.",
                          RecedeWarning, stacklevel=3)
        ny = int(h.size1_out(0))
        xs: Any = sym.sym("x", nx)
        us: Any = sym.sym("u", nu)
        x_next, y = F(xs, us), h(xs, us)
        jac = ca.Function("jacobians", [xs, us], [ca.jacobian(x_next, xs), ca.jacobian(x_next, us)])
        out_jac = ca.Function("output_jacobians", [xs, us], [ca.jacobian(y, xs), ca.jacobian(y, us)])
        labels = _check_names(names, {"x": nx, "u": nu, "y": ny, "v": 0}, _OWNER)
        fields = dict(nx=nx, nu=nu, ny=ny, nv=0, dt=dt, time=time, integrator=integrator,
                      substeps=steps, derivatives="finite differences" if notes else "casadi",
                      output_is_identity=identity, _F=F, _h=h, _sym=sym, _jac=jac, _out_jac=out_jac, _keep=keep,
                      _names=labels)
        for key, value in fields.items():
            object.__setattr__(self, key, value)

    @classmethod
    @checked_keywords
    def from_casadi(
        cls, x: Any, u: Any, rhs: Any, *, dt: float, output: Any = None, time: str = "continuous",
        integrator: str = "rk4", substeps: int | None = None, collocation_degree: int = 3,
        names: Mapping[str, Any] | None = None,
    ) -> NonlinearSystem:
        """A system from CasADi expressions: ``rhs`` and ``output`` in the symbols ``x`` and ``u``.

        Parameters
        ----------
        x, u : casadi.SX or casadi.MX
            Column vectors of purely symbolic state and input variables.
        rhs : casadi expression
            ``dx/dt`` (continuous) or ``x+`` (discrete), nx entries.
        output : casadi expression, optional
            ``y = h(x, u)``; the identity when omitted.
        dt, time, integrator, substeps, collocation_degree, names : see NonlinearSystem
            As in :class:`NonlinearSystem`.

        Returns
        -------
        NonlinearSystem

        Raises
        ------
        InvalidParameterError
            ``x`` or ``u`` is not a symbolic column, or an option is bad (as the constructor).
        """
        owner = f"{_OWNER}.from_casadi"
        for label, sym in (("x", x), ("u", u)):
            if not isinstance(sym, (ca.SX, ca.MX)) or not sym.is_valid_input() or sym.size2() != 1:
                raise InvalidParameterError(f"{label} of {owner} must be a casadi SX or MX column of symbols "
                                            f"(casadi.SX.sym('{label}', n)); got {describe(sym)}.")
        f = ca.Function("f", [x, u], [rhs])
        h = None if output is None else ca.Function("h", [x, u], [output])
        return cls(f, dt=dt, output=h, time=time, integrator=integrator, substeps=substeps,
                   collocation_degree=collocation_degree, names=names)

    # -- evaluation ---------------------------------------------------------------------------------
    def _point(self, x: Any, u: Any, owner: str) -> tuple[FloatArray, FloatArray]:
        return (as_vector(x, "x", owner=owner, size=self.nx, label="nx", broadcast=self.nx == 1),
                as_vector(u, "u", owner=owner, size=self.nu, label="nu", broadcast=self.nu == 1))

    @checked_keywords
    def step(self, x: Any, u: Any, w: Any = None, v: Any = None) -> FloatArray:
        """The next state ``F(x, u) + w``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            Current state.
        u : array_like, shape (nu,)
            Input, held over the sample.
        w : array_like, shape (nx,), optional
            Additive process disturbance; zero when omitted.
        v : None
            Measured disturbance: the system has none (nv = 0), so it must be None.

        Returns
        -------
        ndarray, shape (nx,)

        Raises
        ------
        DimensionError, InvalidParameterError
            An argument has the wrong size or is not finite, or ``v`` is given.
        """
        owner = f"{_OWNER}.step"
        xa, ua = self._point(x, u, owner)
        if v is not None:
            raise InvalidParameterError(f"v of {owner} must be None: a NonlinearSystem has no measured disturbance.")
        x_next = np.asarray(self._F(xa, ua), dtype=np.float64).reshape(self.nx)
        if w is not None:
            x_next = x_next + as_vector(w, "w", owner=owner, size=self.nx, label="nx")
        return x_next

    @checked_keywords
    def output(self, x: Any, u: Any = None, v: Any = None) -> FloatArray:
        """The output ``h(x, u)``.

        Parameters
        ----------
        x : array_like, shape (nx,)
            State.
        u : array_like, shape (nu,), optional
            Input; zero when omitted.
        v : None
            Must be None (no measured disturbance).

        Returns
        -------
        ndarray, shape (ny,)

        Raises
        ------
        DimensionError, InvalidParameterError
            An argument has the wrong size or is not finite.
        """
        owner = f"{_OWNER}.output"
        xa, ua = self._point(x, np.zeros(self.nu) if u is None else u, owner)
        if v is not None:
            raise InvalidParameterError(f"v of {owner} must be None: a NonlinearSystem has no measured disturbance.")
        if self.output_is_identity:
            return xa.copy()
        return np.asarray(self._h(xa, ua), dtype=np.float64).reshape(self.ny)

    def _trajectory(self, x: Any, u: Any, owner: str) -> tuple[FloatArray, FloatArray] | None:
        """(T, nx) and (T, nu) arrays if x is a trajectory (2-D), None for a point; T+1 states allowed."""
        if np.ndim(x) != 2:
            return None
        X = as_matrix(x, "x", owner=owner, shape=(None, self.nx), labels=("T", "nx"))
        U = as_matrix(np.reshape(u, (-1, self.nu)) if np.ndim(u) == 1 and self.nu == 1 else u, "u", owner=owner,
                      shape=(None, self.nu), labels=("T", "nu"))
        if X.shape[0] == U.shape[0] + 1:
            X = X[:-1]
        if X.shape[0] != U.shape[0] or U.shape[0] == 0:
            raise DimensionError(f"x and u of {owner} must be trajectories (T, nx) (or (T+1, nx)) and (T, nu) with "
                                 f"T >= 1; got shapes {X.shape} and {U.shape}.")
        return X, U

    def jacobians(self, x: Any, u: Any) -> tuple[FloatArray, FloatArray]:
        """The Jacobians ``A = dF/dx``, ``B = dF/du`` of the sampled map, at a point or along a trajectory.

        Parameters
        ----------
        x : array_like, shape (nx,) or (T, nx) or (T+1, nx)
            A state, or a state trajectory (a final state x_T is ignored).
        u : array_like, shape (nu,) or (T, nu)
            An input, or the input trajectory.

        Returns
        -------
        (A, B)
            ``A`` (nx, nx) and ``B`` (nx, nu), or stacks (T, nx, nx) and (T, nx, nu).

        Raises
        ------
        DimensionError, InvalidParameterError
            Shapes disagree or values are not finite.
        """
        owner = f"{_OWNER}.jacobians"
        traj = self._trajectory(x, u, owner)
        if traj is None:
            xa, ua = self._point(x, u, owner)
            A, B = self._jac(xa, ua)
            return np.array(A, dtype=np.float64), np.array(B, dtype=np.float64)
        X, U = traj
        T = X.shape[0]
        A_all, B_all = self._jac.map(T)(X.T, U.T)
        A_stack = np.array(A_all, dtype=np.float64).reshape(self.nx, T, self.nx).transpose(1, 0, 2)
        B_stack = np.array(B_all, dtype=np.float64).reshape(self.nx, T, self.nu).transpose(1, 0, 2)
        return np.ascontiguousarray(A_stack), np.ascontiguousarray(B_stack)

    def output_jacobians(self, x: Any, u: Any = None) -> tuple[FloatArray, FloatArray]:
        """``C = dh/dx`` (ny, nx) and ``D = dh/du`` (ny, nu) at a point (``u`` zero when omitted).

        Parameters
        ----------
        x : array_like, shape (nx,)
            State.
        u : array_like, shape (nu,), optional
            Input.

        Returns
        -------
        (C, D)
        """
        xa, ua = self._point(x, np.zeros(self.nu) if u is None else u, f"{_OWNER}.output_jacobians")
        C, D = self._out_jac(xa, ua)
        return np.array(C, dtype=np.float64), np.array(D, dtype=np.float64)

    def linearize(self, x: Any, u: Any) -> LinearSystem | list[LinearSystem]:
        """The linearisation about a point, or the list of linearisations along a trajectory.

        In deviation variables ``dx = x - x0``, ``du = u - u0``: ``dx+ = A dx + B du + c``,
        ``dy = C dx + D du``, with ``A, B, C, D`` the Jacobians at ``(x0, u0)``. The returned
        :class:`LinearSystem` holds ``A, B, C, D``; the offset ``c = F(x0, u0) - x0`` (zero at an
        equilibrium) is ``step(x0, u0) - x0``.

        Parameters
        ----------
        x : array_like, shape (nx,) or (T, nx) or (T+1, nx)
            The point x0, or a state trajectory.
        u : array_like, shape (nu,) or (T, nu)
            The input u0, or an input trajectory.

        Returns
        -------
        LinearSystem or list of LinearSystem
            One per point (T of them for a trajectory), with this system's ``dt`` and names.

        Raises
        ------
        DimensionError, InvalidParameterError
            Shapes disagree or values are not finite.
        """
        owner = f"{_OWNER}.linearize"
        traj = self._trajectory(x, u, owner)
        points = [self._point(x, u, owner)] if traj is None else list(zip(*traj))
        A, B = self.jacobians(np.array([p[0] for p in points]), np.array([p[1] for p in points]))
        systems = []
        for k, (xk, uk) in enumerate(points):
            C, D = self.output_jacobians(xk, uk)
            systems.append(LinearSystem._trusted((A[k], B[k], C, D, np.zeros((self.nx, 0)), np.zeros((self.ny, 0))),
                                                 self.dt, self._names, owner))
        return systems[0] if traj is None else systems

    # -- views --------------------------------------------------------------------------------------
    dynamics: Any = view("_F", "The sampled map as a casadi.Function ``(x, u) -> x+``.")
    output_map: Any = view("_h", "The output map as a casadi.Function ``(x, u) -> y``.")

    @property
    def names(self) -> dict[str, tuple[str, ...]]:
        """Signal names: a fresh dict mapping ``"x"``, ``"u"``, ``"y"``, ``"v"`` to tuples of str."""
        return dict(self._names)

    def __repr__(self) -> str:
        how = "discrete" if self.time == "discrete" else f"continuous, {self.integrator} x{self.substeps}"
        return (f"NonlinearSystem(nx={self.nx}, nu={self.nu}, ny={self.ny}, dt={self.dt:g}, {how}, "
                f"derivatives by {self.derivatives})")
