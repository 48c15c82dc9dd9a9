"""compile: build the generated C with the system compiler and wrap it as a drop-in controller (ctypes)."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
import time
import weakref
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_choice, as_vector, checked_keywords, describe
from ..errors import BackendNotInstalledError, DimensionError, InvalidParameterError, SolverError
from ..mpc import ExplicitMPC, LinearMPC, OffsetFreeMPC, Solution, Status
from ..mpc._predictive import _Predictor, reject_keywords
from ._generate import _STATUS, CodeData, _check_controller, check_prefix, write_any

FloatArray = NDArray[np.float64]

__all__ = ["compile", "CompiledMPC", "find_compiler", "build_library", "CFLAGS"]

_OWNER = "compile"
CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2")
_STATUS_MAP = {i: getattr(Status, name) for i, name in enumerate(_STATUS)}


def find_compiler(compiler: str | None = None) -> str:
    """The C compiler to use: ``compiler``, else ``$CC``, else ``cc`` or ``gcc`` on the PATH."""
    for candidate in (compiler, os.environ.get("CC"), "cc", "gcc"):
        if candidate:
            found = shutil.which(candidate)
            if found:
                return found
    raise BackendNotInstalledError(
        "No C compiler was found (tried the 'compiler' argument, $CC, cc and gcc). "
        "Install one (for example `apt-get install gcc`) or pass compiler='/path/to/cc'.")


def build_library(sources: list[Path], target: Path, *, compiler: str | None = None,
                  flags: tuple[str, ...] = ()) -> Path:
    """Compile ``sources`` into the shared object ``target`` with CFLAGS (warnings are errors)."""
    cc = find_compiler(compiler)
    command = [cc, *CFLAGS, *flags, "-shared", "-fPIC", "-o", str(target), *map(str, sources), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SolverError(f"The C compiler rejected the generated code ({' '.join(command)}):\n"
                          f"{done.stderr.strip()}")
    return target


class _Memory:
    __slots__ = ("z", "age")

    def __init__(self) -> None:
        self.z: FloatArray | None = None  # the last optimal QP solution (for the fallback plan)
        self.age = 0


class _SourceProperties:
    """What simulate and the reports read from a compiled controller: the source controller's sizes and data."""

    __slots__ = ()
    controller: Any

    @property
    def nx(self) -> int:
        """Length of the state ``solve`` expects."""
        return self.controller.nx

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return self.controller.nu

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return self.controller.ny

    @property
    def nv(self) -> int:
        """Number of measured disturbances."""
        return self.controller.nv

    @property
    def horizon(self) -> int:
        """Prediction horizon N."""
        return self.controller.horizon

    @property
    def dt(self) -> float:
        """Sample time in seconds."""
        return self.controller.dt

    @property
    def bounds(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Resolved bounds of the source controller."""
        return self.controller.bounds

    @property
    def u_ref(self) -> FloatArray:
        """Target of the input weight."""
        return self.controller.u_ref


class CompiledMPC(_SourceProperties):
    """A LinearMPC (or an OffsetFreeMPC) whose per-step work runs in generated, compiled C (see :func:`compile`).

    It takes the same ``solve(x, r=, u_prev=, v=)`` and ``__call__`` arguments as the controller it was
    built from (references and disturbances held or as previews; for an OffsetFreeMPC the first argument
    is the measurement y, and the C does the Kalman update), and returns :class:`recede.Solution` objects
    whose ``U``, ``X``, ``Y``, ``cost`` and ``active_set`` come from the C solution. ``controller`` is the
    source controller (read only); ``mpc`` the LinearMPC whose QP the C solves.
    """

    __slots__ = ("controller", "mpc", "prefix", "float_type", "max_iter", "directory", "library", "files",
                 "data_hash", "_lib", "_solve", "_statistics", "_reset", "_estimate", "_q", "_views", "_cq", "_z",
                 "_active", "_ptr", "_info", "_origin", "_u0", "_x_hat", "_measured", "_memory", "_finalizer",
                 "__weakref__")
    controller: Any
    mpc: LinearMPC
    prefix: str
    float_type: str
    max_iter: int
    directory: Path
    library: Path
    files: dict[str, Path]
    data_hash: str
    _lib: ctypes.CDLL
    _solve: Any
    _statistics: Any
    _reset: Any
    _estimate: Any  # <prefix>_estimate with an observer, else None
    _q: FloatArray  # [x or y, r rows, u_prev, v rows] in float64
    _views: tuple[FloatArray, FloatArray, FloatArray, FloatArray]
    _cq: NDArray[Any]  # the same in the C float type (the same array for double)
    _z: NDArray[Any]
    _active: NDArray[np.intc]
    _ptr: tuple[Any, ...]  # ctypes pointers (first, r, u_prev, v, z)
    _info: tuple[Any, Any, Any, Any, Any]  # ctypes pointers (iterations, objective, active set), 2 values
    _origin: list[int]
    _u0: NDArray[np.intp]
    _x_hat: NDArray[Any]  # the estimate read back from the C (observer only)
    _measured: tuple[int, ...] | None
    _memory: _Memory
    _finalizer: Any

    def __init__(self, controller: Any, prefix: str, float_type: str, directory: Path, library: Path,
                 files: dict[str, Path], data: CodeData, temporary: bool) -> None:
        ctype = ctypes.c_float if float_type == "float" else ctypes.c_double
        dtype = np.float32 if float_type == "float" else np.float64
        lib = ctypes.CDLL(str(library))
        # no argtypes: ready-made c_void_p objects are the cheapest arguments ctypes takes
        solve = getattr(lib, f"{prefix}_solve")
        solve.restype = ctypes.c_int
        statistics = getattr(lib, f"{prefix}_statistics")
        statistics.restype = ctypes.c_int
        reset = getattr(lib, f"{prefix}_reset")
        reset.restype = None
        observer = isinstance(controller, OffsetFreeMPC)
        mpc: LinearMPC = controller.mpc if observer else controller
        estimate = getattr(lib, f"{prefix}_estimate") if observer else None
        if estimate is not None:
            estimate.restype = None
        s = data.sizes
        nfirst = len(controller.measured) if observer else mpc.nx
        nx, ny, nu, nz = mpc.nx, mpc.ny, mpc.nu, mpc.qp.n_variables
        sizes = (nfirst, mpc.horizon * ny, nu, s["v_rows"] * s["nv"])
        cuts = np.cumsum((0,) + sizes)
        q = np.zeros(int(cuts[-1]) + 1)
        cq = q if dtype is np.float64 else np.zeros(q.shape, dtype)
        views = tuple(q[cuts[k]:cuts[k + 1]] for k in range(4))
        z = np.zeros(max(nz, 1), dtype)
        active = np.zeros(max(nz, 1), np.intc)
        item = cq.itemsize
        base = cq.ctypes.data
        ptr = (*(ctypes.c_void_p(base + int(cuts[k]) * item) for k in range(4)), ctypes.c_void_p(z.ctypes.data))
        iterations, objective = ctypes.c_int(0), ctype(0.0)
        info = (ctypes.byref(iterations), ctypes.byref(objective), ctypes.c_void_p(active.ctypes.data),
                iterations, objective)
        fields = dict(controller=controller, mpc=mpc, prefix=prefix, float_type=float_type,
                      max_iter=data.sizes["max_iter"], directory=directory,
                      library=library, files=files, data_hash=data.digest, _lib=lib, _solve=solve,
                      _statistics=statistics, _reset=reset, _estimate=estimate, _q=q, _views=views,
                      _cq=cq, _z=z, _active=active, _ptr=ptr, _info=info,
                      _origin=data.origin.tolist(), _u0=np.asarray(mpc._u_index[0], dtype=np.intp),
                      _x_hat=np.zeros(max(nx, 1), dtype), _measured=controller.measured if observer else None,
                      _memory=_Memory(),
                      _finalizer=weakref.finalize(self, shutil.rmtree, str(directory), True) if temporary
                      else None)
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("CompiledMPC is immutable; compile a changed controller instead.")

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the source controller: unpickling compiles it again (in a fresh directory)."""
        return _rebuild, (self.controller, self.prefix, self.float_type, self.max_iter)

    # -- what simulate and the reports read ------------------------------------------------------
    @property
    def measures_outputs(self) -> bool:
        """True for a compiled OffsetFreeMPC: ``solve`` takes measured outputs (``simulate`` reads this)."""
        return self._measured is not None

    @property
    def estimate(self) -> FloatArray | None:
        """The C filter's estimate x(t|t) after the last call (None without an observer)."""
        if self._estimate is None:
            return None
        self._estimate(ctypes.c_void_p(self._x_hat.ctypes.data))
        return self._x_hat.astype(np.float64)

    @property
    def control_horizon(self) -> int:
        """Number of free moves Nu."""
        return self.controller.control_horizon

    @property
    def model(self) -> Any:
        """The prediction model of the source controller."""
        return self.controller.model

    @property
    def Qy(self) -> FloatArray:  # noqa: N802 - textbook name
        """Output weight."""
        return self.controller.Qy

    @property
    def Qx(self) -> FloatArray:  # noqa: N802
        """State weight."""
        return self.controller.Qx

    @property
    def Ru(self) -> FloatArray:  # noqa: N802
        """Input weight."""
        return self.controller.Ru

    @property
    def Rdu(self) -> FloatArray:  # noqa: N802
        """Input-increment weight."""
        return self.controller.Rdu

    def reset(self) -> None:
        """Forget the C solver's warm start and the fallback plan."""
        self._reset()
        self._memory.z, self._memory.age = None, 0

    # -- per step ------------------------------------------------------------------------------
    def _table(self, value: Any, view: FloatArray, width: int) -> int:
        """Write a held vector or a preview into ``view`` (rows of ``width``); the number of rows written."""
        arr = value if type(value) is np.ndarray else np.asarray(value, dtype=np.float64)
        if arr.ndim <= 1:
            view[:width] = arr
            return 1
        rows = min(arr.shape[0], view.shape[0] // width)
        view[: rows * width] = arr[:rows].ravel()
        return rows

    def _first(self, x: Any) -> FloatArray:
        """The first argument as the C takes it: the state, or the measured outputs."""
        xa = x if type(x) is np.ndarray else np.asarray(x, dtype=np.float64)
        if self._measured is not None and xa.ndim == 1 and xa.shape[0] == self.mpc.ny \
                and len(self._measured) < self.mpc.ny:
            return xa[list(self._measured)]
        return xa

    def _call_c(self, x: Any, r: Any, u_prev: Any, v: Any) -> tuple[int, float]:
        """Check the arguments (the source controller's messages on bad input), fill the buffers, run the C."""
        mpc = self.mpc
        first, qr, qu, qv = self._views
        xa = self._first(x)
        if xa.shape != first.shape:
            if self._measured is not None:
                raise DimensionError(f"y of CompiledMPC.solve must have shape ({mpc.ny},) or "
                                     f"({len(self._measured)},) (the measured outputs); got {np.shape(x)}.")
            mpc._theta(x, r, u_prev, v)  # raises the LinearMPC's DimensionError
        first[:] = xa
        if self._measured is None:
            fast = (r is None or (type(r) is np.ndarray and r.shape == (mpc.ny,) and mpc.layout.r is not None)) and \
                (u_prev is None or (type(u_prev) is np.ndarray and u_prev.shape == (mpc.nu,))) and v is None
            if not fast:
                mpc._theta(x, r, u_prev, v)  # the LinearMPC's checks
        else:
            mpc._theta(np.zeros(mpc.nx), r, u_prev, v)  # the same checks on r, u_prev and v
            if not np.all(np.isfinite(xa)):
                raise InvalidParameterError(f"y of CompiledMPC.solve must be finite; got {describe(xa)}.")
        nr = nvr = 1
        p_r = p_u = p_v = None
        if r is not None and mpc.layout.r is not None:
            nr = self._table(r, qr, mpc.ny)
            p_r = self._ptr[1]
        if u_prev is not None and mpc.layout.u_prev is not None:
            qu[:] = u_prev
            p_u = self._ptr[2]
        elif u_prev is not None and self._measured is not None:  # the filter's time update uses it
            qu[:] = as_vector(u_prev, "u_prev", owner="CompiledMPC.solve", size=mpc.nu, label="nu",
                              broadcast=mpc.nu == 1)
            p_u = self._ptr[2]
        if v is not None and mpc.nv:
            nvr = self._table(v, qv, mpc.nv)
            p_v = self._ptr[3]
        if self._cq is not self._q:
            self._cq[:] = self._q
        start = time.perf_counter()
        code = self._solve(self._ptr[0], p_r, nr, p_u, p_v, nvr, self._ptr[4])
        elapsed = time.perf_counter() - start
        return int(code), elapsed

    def _theta(self, x: Any, r: Any, u_prev: Any, v: Any) -> FloatArray:
        """theta of the QP just solved (at the C's estimate with an observer)."""
        if self._estimate is None:
            return self.mpc._theta(x, r, u_prev, v)
        self._estimate(ctypes.c_void_p(self._x_hat.ctypes.data))
        return self.mpc._theta(self._x_hat.astype(np.float64), r, u_prev, v)

    def solve(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> Solution:
        """Solve the MPC problem at ``x`` in C; never raises for infeasibility (see ``status``).

        Parameters
        ----------
        x : array_like, shape (nx,)
            Measured state (for a compiled OffsetFreeMPC: the measured outputs y, as its ``solve`` takes).
        r : array_like, optional
            Output reference, (ny,) held or an (Nr, ny) preview; zeros if omitted.
        u_prev : array_like, shape (nu,), optional
            Previous applied input; zeros if omitted.
        v : array_like, optional
            Measured disturbance, (nv,) held or an (Nv, nv) preview; zeros if omitted.

        Returns
        -------
        Solution
            As the source controller's ``solve`` returns, computed from the C solution.
        """
        if unknown:
            reject_keywords("CompiledMPC.solve", unknown)
        code, elapsed = self._call_c(x, r, u_prev, v)
        mpc = self.mpc
        p_iter, p_obj, p_active, iterations, objective = self._info
        count = int(self._statistics(p_iter, p_obj, p_active))
        theta = self._theta(x, r, u_prev, v)
        status = _STATUS_MAP.get(code, Status.NUMERICAL_ERROR)
        if status is Status.OPTIMAL:
            z = self._z[: mpc.qp.n_variables].astype(np.float64)
            U = z[mpc._u_index]
            U.flags.writeable = False
            self._memory.z, self._memory.age = z, 0
            origin = self._origin
            active = tuple(sorted({origin[i] for i in self._active[:count].tolist()}))
            qp = mpc.qp
            cost = float(objective.value) + float(0.5 * qp.Y.dot(theta).dot(theta) + qp.y0.dot(theta)) + qp.c0
            slack = float(z[-1]) if mpc._resolved.soft else 0.0
            return Solution(U[0].copy(), U, cost, Status.OPTIMAL, int(iterations.value), elapsed, active, slack,
                            "optimal (generated C solver)", None, _Predictor(mpc, z, theta))
        return self._failed(theta, status, int(iterations.value), elapsed, f"generated C solver: {status.value}")

    def __call__(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> FloatArray:
        """The move to apply at ``x``, checked (raises unless OPTIMAL or FALLBACK).

        Parameters
        ----------
        x, r, u_prev, v : array_like
            As in :meth:`solve`.

        Returns
        -------
        ndarray, shape (nu,)
            The first planned move.

        Raises
        ------
        InfeasibleError, SolverError
            When the solve is neither OPTIMAL nor a FALLBACK.
        """
        if unknown:
            reject_keywords("CompiledMPC.__call__", unknown)
        code, elapsed = self._call_c(x, r, u_prev, v)
        if code == 0:
            if self.mpc.on_failure == "fallback":
                memory = self._memory
                memory.z, memory.age = self._z[: self.mpc.qp.n_variables].astype(np.float64), 0
            u: FloatArray = self._z[self._u0].astype(np.float64)
            return u
        status = _STATUS_MAP.get(code, Status.NUMERICAL_ERROR)
        p_iter, _, _, iterations, _ = self._info
        self._statistics(p_iter, None, None)
        sol = self._failed(self._theta(x, r, u_prev, v), status, int(iterations.value), elapsed,
                           f"generated C solver: {status.value}")
        if sol.status is Status.FALLBACK:
            return sol.u
        sol.raise_for_status()
        raise AssertionError("unreachable")  # pragma: no cover

    def _failed(self, theta: FloatArray, status: Status, iterations: int, solve_time: float,
                message: str) -> Solution:
        """LinearMPC's failure policy: NaN move ("raise") or the shifted last plan ("fallback")."""
        ctrl = self.mpc
        N, nu = ctrl.horizon, ctrl.nu
        if ctrl.on_failure == "raise":
            nan_plan = np.full((N, nu), np.nan)
            nan_plan.flags.writeable = False
            return Solution(np.full(nu, np.nan), nan_plan, float("nan"), status, iterations, solve_time, (),
                            float("nan"), message, None, _Predictor(ctrl, None, theta))
        memory = self._memory
        memory.age += 1
        if memory.z is not None:
            plan = memory.z[ctrl._u_index]
            shift = min(memory.age, N - 1)
            U = np.vstack([plan[shift:], np.repeat(plan[-1:], shift, axis=0)])
            note = f"{message}; applied move {memory.age} of the plan made {memory.age} step(s) ago"
        else:
            lo, hi = ctrl._resolved.bounds["u"]
            du_lo, du_hi = ctrl._resolved.bounds["du"]
            u_prev = theta[ctrl.layout.u_prev] if ctrl.layout.u_prev is not None else np.zeros(nu)
            hold = np.clip(np.clip(u_prev, u_prev + du_lo, u_prev + du_hi), lo, hi)
            U = np.repeat(hold[None, :], N, axis=0)
            note = f"{message}; no earlier plan, so held u_prev projected onto the input bounds"
        U.flags.writeable = False
        return Solution(U[0].copy(), U, float("nan"), Status.FALLBACK, iterations, solve_time, (), float("nan"),
                        note, status, _Predictor(ctrl, None, theta, U))

    def __repr__(self) -> str:
        c = self.mpc
        return (f"CompiledMPC(source={type(self.controller).__name__}, nx={c.nx}, nu={c.nu}, ny={c.ny}, horizon={c.horizon}, prefix={self.prefix!r}, "
                f"float_type={self.float_type!r}, library={str(self.library)!r})")


def _rebuild(controller: Any, prefix: str, float_type: str, max_iter: int | None) -> Any:
    return compile(controller, prefix=prefix, float_type=float_type, max_iter=max_iter)


# DESIGN.md's name: it shadows the builtin only inside recede's namespace
@checked_keywords
def compile(controller: Any, *, prefix: str = "mpc", float_type: str = "double", max_iter: int | None = None,
            out_dir: Any = None, compiler: str | None = None) -> Any:
    """Generate C for a controller, compile it and return a drop-in controller running it.

    Parameters
    ----------
    controller : LinearMPC, OffsetFreeMPC or ExplicitMPC
        As :func:`generate_c` takes.
    prefix : str, default "mpc"
        Symbol and file prefix of the generated code.
    float_type : {"double", "float"}, default "double"
        The C number type.
    max_iter : int, optional
        Iteration cap of the C QP solver (as in :func:`generate_c`).
    out_dir : str or os.PathLike, optional
        Where the sources and the shared object go; a temporary directory (removed with the
        returned object) if omitted.
    compiler : str, optional
        The C compiler (default ``$CC``, then ``cc``, then ``gcc``).

    Returns
    -------
    CompiledMPC or CompiledExplicitMPC
        ``solve`` / ``__call__`` like the source controller's, plus ``nx, nu, ny, horizon, bounds``
        (and ``measures_outputs`` for an OffsetFreeMPC), so that :func:`recede.simulate` accepts it.

    Raises
    ------
    BackendNotInstalledError
        If no C compiler is found.
    SolverError
        If the compiler rejects the code (warnings are errors).
    InvalidParameterError
        As :func:`generate_c`.
    """
    controller = _check_controller(controller, _OWNER)
    float_type = as_choice(float_type, "float_type", owner=_OWNER, choices=("double", "float"))
    check_prefix(prefix, _OWNER)
    find_compiler(compiler)
    temporary = out_dir is None
    if temporary:
        directory = Path(tempfile.mkdtemp(prefix="recede-codegen-"))
    elif isinstance(out_dir, (str, os.PathLike)):
        directory = Path(out_dir)
    else:
        raise InvalidParameterError(
            f"The 'out_dir' parameter of {_OWNER} must be a path or None. Got {describe(out_dir)} instead.")
    try:
        files, data = write_any(controller, directory, prefix, float_type, max_iter)
        target = directory / f"lib{prefix}_{time.time_ns()}.so"  # a fresh name: dlopen caches by path
        build_library([path for key, path in files.items() if path.suffix == ".c"], target, compiler=compiler)
    except BaseException:
        if temporary:
            shutil.rmtree(directory, ignore_errors=True)
        raise
    if isinstance(controller, ExplicitMPC):
        from ._compile_explicit import CompiledExplicitMPC

        return CompiledExplicitMPC(controller, prefix, float_type, directory, target, files, data, temporary)
    return CompiledMPC(controller, prefix, float_type, directory, target, files, data, temporary)
