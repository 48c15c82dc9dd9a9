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
from contextvars import ContextVar
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._controller import ConstraintSpec, Controller, CostTerms, Export, FailurePolicy, Memory, Step
from .._docstrings import shared_doc
from .._validate import as_choice, as_vector, checked_keywords, describe
from ..errors import BackendNotInstalledError, DimensionError, InvalidParameterError, SolverError
from ..qp import Status
from ._c_text import STATUS
from ._generate import check_prefix, write_any
from ._source import Source, read_source

FloatArray = NDArray[np.float64]

__all__ = ["compile", "CompiledMPC", "find_compiler", "build_library", "CFLAGS", "Build", "build_controller",
           "prebuilt", "take_build", "is_explicit", "source_views", "write_rows", "CMemory", "STATUS_MAP"]

_OWNER = "compile"
CFLAGS = ("-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2")
#: The generated step's return codes as statuses.
STATUS_MAP = {i: getattr(Status, name) for i, name in enumerate(STATUS)}
_NAN = float("nan")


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


class Build(NamedTuple):
    """What building a controller's C gave: where its files are, the shared object, the data written, and the
    controller as code generation read it."""

    directory: Path
    library: Path
    files: dict[str, Path]
    data: Any
    temporary: bool
    source: Source


# The build that ``compile`` made for the compiled controller it is constructing (its out_dir and compiler);
# a compiled controller constructed otherwise (unpickled, replace()d, or directly) builds its own in a
# temporary directory. A copy must not share the directory: workers unpickling at once would race on it.
_PREBUILT: ContextVar[Build | None] = ContextVar("recede_codegen_prebuilt", default=None)


def build_controller(controller: Any, prefix: str, float_type: str, max_iter: int | None, out_dir: Any = None,
                     compiler: str | None = None, owner: str = _OWNER) -> Build:
    """Check the arguments, write the controller's C and compile it (into ``out_dir``, else a temporary
    directory that goes with the compiled controller)."""
    source = read_source(controller, owner)
    float_type = as_choice(float_type, "float_type", owner=owner, choices=("double", "float"))
    check_prefix(prefix, owner)
    find_compiler(compiler)
    temporary = out_dir is None
    if temporary:
        directory = Path(tempfile.mkdtemp(prefix="recede-codegen-"))
    elif isinstance(out_dir, (str, os.PathLike)):
        directory = Path(out_dir)
    else:
        raise InvalidParameterError(
            f"The 'out_dir' parameter of {owner} must be a path or None. Got {describe(out_dir)} instead.")
    try:
        files, data = write_any(source, directory, prefix, float_type, max_iter)
        target = directory / f"lib{prefix}_{time.time_ns()}.so"  # a fresh name: dlopen caches by path
        build_library([path for key, path in files.items() if path.suffix == ".c"], target, compiler=compiler)
    except BaseException:
        if temporary:
            shutil.rmtree(directory, ignore_errors=True)
        raise
    return Build(directory, target, files, data, temporary, source)


def prebuilt(cls: type, build: Build, controller: Any, prefix: str, float_type: str, max_iter: int | None) -> Any:
    """``cls(controller, ...)`` on a build made by ``compile`` (its arguments recorded as a copy would need)."""
    token = _PREBUILT.set(build)
    try:
        return cls(controller, prefix=prefix, float_type=float_type, max_iter=max_iter)
    finally:
        _PREBUILT.reset(token)


#: The compiled controller that runs each kind of source (``Source.kind``), and what it takes.
_RUNS = {"qp": ("CompiledMPC", "a LinearMPC or an OffsetFreeMPC"),
         "observer": ("CompiledMPC", "a LinearMPC or an OffsetFreeMPC"),
         "move": ("CompiledRobustMPC", "a controller whose move is its export's map of a QP in theta = x"),
         "nominal": ("CompiledRobustMPC", "a controller whose move is its export's map of a QP in theta = x"),
         "explicit": ("CompiledExplicitMPC", "an ExplicitMPC")}


def take_build(controller: Any, prefix: str, float_type: str, max_iter: int | None, owner: str,
               explicit: bool | None = None, *, kinds: tuple[str, ...] | None = None) -> Build:
    """The build ``compile`` made for this construction, else a fresh one in a temporary directory; its source
    must be of one of ``kinds`` (``explicit``: ``("explicit",)``, else ``("qp", "observer")``), as the class being
    built runs."""
    if kinds is None:
        kinds = ("explicit",) if explicit else ("qp", "observer")
    build = _PREBUILT.get()
    if build is None:
        build = build_controller(controller, prefix, float_type, max_iter, owner=owner)
    kind = build.source.kind
    if kind not in kinds:
        if build.temporary:
            shutil.rmtree(build.directory, ignore_errors=True)
        if kinds == ("explicit",):
            raise InvalidParameterError(
                f"The 'controller' parameter of {owner} must be an ExplicitMPC; got a QP controller: "
                f"recede.compile gives its {_RUNS[kind][0]}.")
        if kind == "explicit":
            raise InvalidParameterError(
                f"The 'controller' parameter of {owner} must be {_RUNS[kinds[0]][1]}; got an explicit law: "
                "recede.compile gives its CompiledExplicitMPC.")
        raise InvalidParameterError(
            f"The 'controller' parameter of {owner} must be {_RUNS[kinds[0]][1]}; got "
            f"{type(controller).__name__}: recede.compile gives its {_RUNS[kind][0]}.")
    return build


def is_explicit(build: Build) -> bool:
    """True when the build is of an explicit law (its data is the region table, not a QP)."""
    return build.source.kind == "explicit"


_VIEWS = {"nx": "Length of the state ``solve`` expects.", "nu": "Number of inputs.", "ny": "Number of outputs.",
          "nv": "Number of measured disturbances.", "horizon": "Prediction horizon N.",
          "dt": "Sample time in seconds.", "bounds": "Resolved bounds of the source controller.",
          "u_ref": "Target of the input weight.", "control_horizon": "Number of free moves Nu.",
          "model": "The prediction model of the source controller.", "Qy": "Output weight.",
          "Qx": "State weight.", "Ru": "Input weight.", "Rdu": "Input-increment weight.",
          "regions": "The source controller's regions (the generated table's rows, in order).",
          "K": "The source controller's feedback gain (``u = K x``)."}


def source_views(*names: str) -> tuple[Any, ...]:
    """Read-only views of the source controller's attributes ``names`` (as a compiled controller shows them)."""
    def view(name: str) -> Any:
        return property(lambda self: getattr(self.controller, name), doc=_VIEWS[name])

    return tuple(view(name) for name in names)


def write_rows(value: Any, view: NDArray[Any], width: int) -> int:
    """Write a held vector or a preview (already checked) into the C buffer ``view`` (rows of ``width``, as many
    as it holds); the number of rows written."""
    arr = value if type(value) is np.ndarray else np.asarray(value, dtype=np.float64)
    if arr.ndim <= 1:
        view[:width] = arr
        return 1
    rows = min(arr.shape[0], view.shape[0] // width)
    view[: rows * width] = arr[:rows].ravel()
    return rows


class CMemory(Memory):
    """The fallback plan, and the C side's own per-loop state (the QP warm start, the filter's estimate)."""

    __slots__ = ("c_reset",)

    def __init__(self, c_reset: Any) -> None:
        self.c_reset = c_reset
        super().__init__()

    def reset(self) -> None:
        super().reset()
        self.c_reset()


@shared_doc
class CompiledMPC(Controller):
    """A LinearMPC (or an OffsetFreeMPC) whose per-step work runs in generated, compiled C (see :func:`compile`).

    It takes the same ``solve(x, r=, u_prev=, v=)`` and ``__call__`` arguments as the controller it was
    built from (references and disturbances held or as previews; for an OffsetFreeMPC the first argument
    is the measurement y, and the C does the Kalman update), and returns :class:`recede.Solution` objects
    whose ``U``, ``X``, ``Y``, ``cost`` and ``active_set`` come from the C solution. ``controller`` is the
    source controller (read only); ``mpc`` the LinearMPC whose QP the C solves. The failure policy is the
    source's ``on_failure``.

    Parameters
    ----------
    controller : LinearMPC or OffsetFreeMPC
        The controller to run in C.
    .. shared:: c_build

    Notes
    -----
    Built by :func:`compile` (which also takes ``out_dir`` and ``compiler``); constructed directly, unpickled
    or ``replace()``-d, it generates and compiles its own copy in a temporary directory.
    """

    __slots__ = ("controller", "mpc", "prefix", "float_type", "max_iter", "directory", "library", "files",
                 "data_hash", "_lib", "_solve", "_statistics", "_reset", "_estimate", "_q", "_views", "_cq", "_z",
                 "_active", "_ptr", "_info", "_origin", "_u0", "_x_hat", "_measured", "_finalizer", "_export",
                 "_parameters", "_prediction", "_soft", "_layout", "_dims", "_keeps_plan", "__weakref__")
    controller: Any
    mpc: Any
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
    _finalizer: Any
    _export: Export  # the QP controller's exported problem (qp, layout, u_index, parameters, prediction)
    _parameters: Any  # theta with the QP controller's checks and messages
    _prediction: Any  # the lazy X/Y of a QP point or an input plan
    _soft: bool  # the QP's last variable is the soft-constraint slack
    _layout: Any  # where x, r, u_prev, v sit in theta
    _dims: tuple[int, int, int]  # (ny, nu, nv) of the QP controller, read once for the per-step path
    _keeps_plan: bool  # on_failure="fallback": ctrl(x) keeps the plan for the fallback

    def __init__(self, controller: Any, *, prefix: str = "mpc", float_type: str = "double",
                 max_iter: int | None = None) -> None:
        build = take_build(controller, prefix, float_type, max_iter, "CompiledMPC", explicit=False)
        directory, library, files, data = build.directory, build.library, build.files, build.data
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
        source = build.source
        observer = source.kind == "observer"  # the C filters the measurements
        mpc = source.qp_owner
        export = mpc.export()
        measured = tuple(source.extra["measured"]) if observer else None
        estimate = getattr(lib, f"{prefix}_estimate") if observer else None
        if estimate is not None:
            estimate.restype = None
        s = data.sizes
        nfirst = len(measured) if measured is not None else mpc.nx
        nx, ny, nu, nz = mpc.nx, mpc.ny, mpc.nu, export.qp.n_variables
        sizes = (nfirst, export.horizon * ny, nu, s["v_rows"] * s["nv"])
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
        # the buffers are the C's working memory: written on every call, so left writeable (object.__setattr__)
        for name, value in dict(_q=q, _views=views, _cq=cq, _z=z, _active=active, _x_hat=np.zeros(max(nx, 1), dtype)
                                ).items():
            object.__setattr__(self, name, value)
        self._set(controller=controller, mpc=mpc, prefix=prefix, float_type=float_type,
                  max_iter=data.sizes["max_iter"], directory=directory, library=library, files=files,
                  data_hash=data.digest, _lib=lib, _solve=solve, _statistics=statistics, _reset=reset,
                  _estimate=estimate, _ptr=ptr, _info=info, _origin=data.origin.tolist(),
                  _u0=np.asarray(export.u_index[0], dtype=np.intp),
                  _measured=measured, _export=export,
                  _parameters=export.extra["parameters"], _prediction=export.extra["prediction"],
                  _soft=source.soft, _policy=FailurePolicy(mpc.on_failure, "CompiledMPC"),
                  _layout=export.layout, _dims=(int(ny), int(nu), int(mpc.nv)),
                  _keeps_plan=mpc.on_failure == "fallback",
                  _finalizer=weakref.finalize(self, shutil.rmtree, str(directory), True) if build.temporary
                  else None)

    def _new_memory(self) -> Memory:
        return CMemory(self._reset)

    # -- what simulate and the reports read ------------------------------------------------------
    nx, nu, ny, nv, horizon, dt, bounds, u_ref, control_horizon, model, Qy, Qx, Ru, Rdu = source_views(
        "nx", "nu", "ny", "nv", "horizon", "dt", "bounds", "u_ref", "control_horizon", "model", "Qy", "Qx", "Ru",
        "Rdu")

    @property
    def measures_outputs(self) -> bool:  # type: ignore[override]  # per instance: the source's
        """True for a compiled OffsetFreeMPC: ``solve`` takes measured outputs (``simulate`` reads this)."""
        return self._measured is not None

    @property
    def estimate(self) -> FloatArray | None:
        """The C filter's estimate x(t|t) after the last call (None without an observer)."""
        if self._estimate is None:
            return None
        self._estimate(ctypes.c_void_p(self._x_hat.ctypes.data))
        return self._x_hat.astype(np.float64)

    def cost_terms(self) -> CostTerms | None:
        """The cost of the QP the C solves (its LinearMPC's)."""
        return self.mpc.cost_terms()

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """The constraints of the QP the C solves (its LinearMPC's)."""
        return self.mpc.constraint_specs()

    def export(self) -> Export:
        """The parametric QP the C solves (its LinearMPC's)."""
        return self._export

    # -- per step ------------------------------------------------------------------------------
    def _first(self, x: Any) -> FloatArray:
        """The first argument as the C takes it: the state, or the measured outputs."""
        xa = x if type(x) is np.ndarray else np.asarray(x, dtype=np.float64)
        if self._measured is not None and xa.ndim == 1 and xa.shape[0] == self.mpc.ny \
                and len(self._measured) < self.mpc.ny:
            return xa[list(self._measured)]
        return xa

    def _check(self, x: Any, r: Any, u_prev: Any, v: Any) -> None:
        """The QP controller's checks on the arguments (its messages)."""
        self._parameters(x, r=r, u_prev=u_prev, v=v)

    def _call_c(self, x: Any, r: Any, u_prev: Any, v: Any) -> tuple[int, float]:
        """Check the arguments (the source controller's messages on bad input), fill the buffers, run the C."""
        mpc, layout = self.mpc, self._layout
        ny, nu, nv = self._dims
        first, qr, qu, qv = self._views
        xa = self._first(x)
        if xa.shape != first.shape:
            if self._measured is not None:
                raise DimensionError(f"y of CompiledMPC.solve must have shape ({ny},) or "
                                     f"({len(self._measured)},) (the measured outputs); got {np.shape(x)}.")
            self._check(x, r, u_prev, v)  # raises the LinearMPC's DimensionError
        first[:] = xa
        if self._measured is None:
            fast = (r is None or (type(r) is np.ndarray and r.shape == (ny,) and layout.r is not None)) and \
                (u_prev is None or (type(u_prev) is np.ndarray and u_prev.shape == (nu,))) and v is None
            if not fast:
                self._check(x, r, u_prev, v)  # the LinearMPC's checks
        else:
            self._check(np.zeros(mpc.nx), r, u_prev, v)  # the same checks on r, u_prev and v
            if not np.all(np.isfinite(xa)):
                raise InvalidParameterError(f"y of CompiledMPC.solve must be finite; got {describe(xa)}.")
        nr = nvr = 1
        p_r = p_u = p_v = None
        if r is not None and layout.r is not None:
            nr = write_rows(r, qr, ny)
            p_r = self._ptr[1]
        if u_prev is not None and layout.u_prev is not None:
            qu[:] = u_prev
            p_u = self._ptr[2]
        elif u_prev is not None and self._measured is not None:  # the filter's time update uses it
            qu[:] = as_vector(u_prev, "u_prev", owner="CompiledMPC.solve", size=nu, label="nu",
                              broadcast=nu == 1)
            p_u = self._ptr[2]
        if v is not None and nv:
            nvr = write_rows(v, qv, nv)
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
            return self._parameters(x, r=r, u_prev=u_prev, v=v)
        self._estimate(ctypes.c_void_p(self._x_hat.ctypes.data))
        return self._parameters(self._x_hat.astype(np.float64), r=r, u_prev=u_prev, v=v)

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """One call of the generated C solver; the plan, cost and active set (``detail``) from its solution."""
        code, elapsed = self._call_c(x, r, u_prev, v)
        if code == 0 and not detail:  # the ctrl(x) path: the move, and the plan only for the fallback
            u: FloatArray = self._z[self._u0].astype(np.float64)
            if not self._keeps_plan:
                return Step.brief(Status.OPTIMAL, u, None, None, None, "")
            z = self._z[: self._export.qp.n_variables].astype(np.float64)
            U = z[self._export.u_index]
            U.flags.writeable = False
            return Step.brief(Status.OPTIMAL, u, U, U, None, "")
        p_iter, p_obj, p_active, iterations, objective = self._info
        if code != 0 and not detail:
            self._statistics(p_iter, None, None)
        else:
            count = int(self._statistics(p_iter, p_obj, p_active))
        theta = self._theta(x, r, u_prev, v)
        status = STATUS_MAP.get(code, Status.NUMERICAL_ERROR)
        if status is Status.OPTIMAL:
            qp = self._export.qp
            z = self._z[: qp.n_variables].astype(np.float64)
            U = z[self._export.u_index]
            U.flags.writeable = False
            origin = self._origin
            active = tuple(sorted({origin[i] for i in self._active[:count].tolist()}))
            cost = float(objective.value) + float(0.5 * qp.Y.dot(theta).dot(theta) + qp.y0.dot(theta)) + qp.c0
            slack = float(z[-1]) if self._soft else 0.0
            return Step(Status.OPTIMAL, U[0].copy(), U, U, theta, "optimal (generated C solver)",
                        int(iterations.value), elapsed, cost, active, slack, self._prediction.of(z, theta))
        return Step(status, None, None, None, theta, f"generated C solver: {status.value}", int(iterations.value),
                    elapsed, _NAN, (), _NAN, self._prediction.of(None, theta))

    def _hold(self, u_prev: Any, failed: Step) -> FloatArray:
        """The previous input the QP used (zeros when it uses none), within the increment and input bounds."""
        layout = self._layout
        previous = failed.context[layout.u_prev] if layout.u_prev is not None else None
        return super()._hold(previous, failed)

    def _fallback_predict(self, context: Any, U: FloatArray) -> Any:
        return self._prediction.of(None, context, U)

    def _summary(self) -> str:
        c = self.mpc
        return (f"source={type(self.controller).__name__}, nx={c.nx}, nu={c.nu}, ny={c.ny}, "
                f"horizon={self._export.horizon}, "
                f"prefix={self.prefix!r}, float_type={self.float_type!r}, library={str(self.library)!r}")


# DESIGN.md's name: it shadows the builtin only inside recede's namespace
@shared_doc
@checked_keywords
def compile(controller: Any, *, prefix: str = "mpc", float_type: str = "double", max_iter: int | None = None,
            out_dir: Any = None, compiler: str | None = None) -> Any:
    """Generate C for a controller, compile it and return a drop-in controller running it.

    Parameters
    ----------
    controller : LinearMPC, OffsetFreeMPC, ExplicitMPC or a tube or tightening MPC
        As :func:`generate_c` takes.
    .. shared:: c_build
    out_dir : str or os.PathLike, optional
        Where the sources and the shared object go; a temporary directory (removed with the
        returned object) if omitted.
    compiler : str, optional
        The C compiler (default ``$CC``, then ``cc``, then ``gcc``).

    Returns
    -------
    CompiledMPC, CompiledExplicitMPC or CompiledRobustMPC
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
    build = build_controller(controller, prefix, float_type, max_iter, out_dir, compiler)
    if is_explicit(build):
        from ._compile_explicit import CompiledExplicitMPC

        return prebuilt(CompiledExplicitMPC, build, controller, prefix, float_type, max_iter)
    if build.source.kind in ("move", "nominal"):
        from ._compile_robust import CompiledRobustMPC

        return prebuilt(CompiledRobustMPC, build, controller, prefix, float_type, max_iter)
    return prebuilt(CompiledMPC, build, controller, prefix, float_type, max_iter)
