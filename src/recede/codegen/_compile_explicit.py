"""CompiledExplicitMPC: an ExplicitMPC whose point location and law run in generated, compiled C.

The C returns the first move and the region index. ``solve`` adds the plan, predictions and cost from the
region's whole-plan law ``z = F theta + g``, computed once here from the QP (``empc.mpc.qp``) and the
region's active set (the equality-constrained QP's KKT system; the side of each active constraint is read
off the QP solution at the region's Chebyshev centre), and checked against the region's public first-move
law. Where they disagree (a merged region whose constituents have other active sets), ``solve`` takes the
plan from a QP solve at theta instead.
"""

from __future__ import annotations

import ctypes
import shutil
import time
import weakref
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..mpc import ExplicitMPC, Solution, Status
from ..mpc._predictive import _Predictor, reject_keywords
from ..qp import QPBackend, make_backend
from ._generate import _STATUS
from ._generate_explicit import ExplicitData
from ._compile import _rebuild, _SourceProperties

FloatArray = NDArray[np.float64]

__all__ = ["CompiledExplicitMPC", "plan_laws"]

_STATUS_MAP = {i: getattr(Status, name) for i, name in enumerate(_STATUS)}


def plan_laws(empc: ExplicitMPC, backend: QPBackend) -> list[tuple[FloatArray, FloatArray] | None]:
    """Per region, the whole-plan law ``(F, g)`` with ``z = F theta + g``, or None where it cannot be trusted."""
    mpc = empc.mpc
    qp = mpc.qp
    nz = qp.n_variables
    H = np.asarray(qp.H, dtype=np.float64)
    A = np.asarray(qp.A, dtype=np.float64).reshape(qp.n_constraints, nz)
    Hinv = np.linalg.inv(0.5 * (H + H.T))
    first = mpc._u_index[0]
    laws: list[tuple[FloatArray, FloatArray] | None] = []
    for reg in empc.regions:
        center, _ = reg.polytope.chebyshev_center()
        res = backend.solve(center)
        if res.status is not Status.OPTIMAL:
            laws.append(None)
            continue
        z = res.z
        rows_a, rows_c, rows_s = [], [], []
        for j in reg.active_set:
            if j < nz:
                a = np.eye(nz)[j]
                lo, hi = float(qp.lb[j]), float(qp.ub[j])
                upper = not np.isfinite(lo) or (np.isfinite(hi) and abs(z[j] - hi) <= abs(z[j] - lo))
                rows_a.append(a)
                rows_c.append(hi if upper else lo)
                rows_s.append(np.zeros(qp.n_parameters))
            else:
                k = j - nz
                value = A[k] @ z
                hi = float(qp.wu[k] + qp.Su[k] @ center)
                lo = float(qp.wl[k] + qp.Sl[k] @ center)
                upper = not np.isfinite(lo) or (np.isfinite(hi) and abs(value - hi) <= abs(value - lo))
                rows_a.append(A[k])
                rows_c.append(float(qp.wu[k] if upper else qp.wl[k]))
                rows_s.append(np.asarray(qp.Su[k] if upper else qp.Sl[k]))
        # z = -Hinv f + Hinv A_W' (A_W Hinv A_W')^+ (c + S theta + A_W Hinv f),  f = f0 + F' theta
        Ft = qp.F.T
        F = -Hinv @ Ft
        g = -Hinv @ qp.f0
        if rows_a:
            AW = np.array(rows_a)
            K = Hinv @ AW.T @ np.linalg.pinv(AW @ Hinv @ AW.T)
            F = F + K @ (np.array(rows_s) + AW @ Hinv @ Ft)
            g = g + K @ (np.array(rows_c) + AW @ Hinv @ qp.f0)
        scale = 1.0 + float(np.abs(reg.gain).max(initial=0.0)) + float(np.abs(reg.offset).max(initial=0.0))
        agrees = (np.abs(F[first] - reg.gain).max(initial=0.0) <= 1e-6 * scale
                  and np.abs(g[first] - reg.offset).max(initial=0.0) <= 1e-6 * scale)
        laws.append((F, g) if agrees else None)
    return laws


class CompiledExplicitMPC(_SourceProperties):
    """An ExplicitMPC run by its generated C (see :func:`recede.compile`); a drop-in for ``simulate``.

    ``solve(x, r=, u_prev=, v=)`` and ``__call__`` take what the ExplicitMPC takes (references and
    disturbances held or as previews); the move and the status come from the C, the region index from
    ``<prefix>_region()``. ``controller`` is the source ExplicitMPC (read only).
    """

    __slots__ = ("controller", "prefix", "float_type", "directory", "library", "files", "data_hash", "tree_depth",
                 "_lib", "_step", "_region", "_buffers", "_ptr", "_one", "_laws", "_backend", "_finalizer",
                 "__weakref__")
    controller: ExplicitMPC
    prefix: str
    float_type: str
    directory: Path
    library: Path
    files: dict[str, Path]
    data_hash: str
    tree_depth: int
    _lib: ctypes.CDLL
    _step: Any
    _region: Any
    _buffers: tuple[NDArray[Any], ...]  # x, r (N rows), u_prev, v (rows), u in the C float type
    _ptr: tuple[Any, ...]  # their addresses as c_void_p
    _one: Any  # ctypes.c_int(1), the row count of a held vector
    _laws: list[tuple[FloatArray, FloatArray] | None]
    _backend: QPBackend
    _finalizer: Any

    def __init__(self, controller: ExplicitMPC, prefix: str, float_type: str, directory: Path, library: Path,
                 files: dict[str, Path], data: ExplicitData, temporary: bool) -> None:
        dtype = np.float32 if float_type == "float" else np.float64
        lib = ctypes.CDLL(str(library))
        step = getattr(lib, f"{prefix}_step_preview")
        step.restype = ctypes.c_int
        region = getattr(lib, f"{prefix}_region")
        region.restype = ctypes.c_int
        mpc = controller.mpc
        s = data.sizes
        buffers = (np.zeros(max(s["nx"], 1), dtype), np.zeros(max(s["horizon"] * s["ny"], 1), dtype),
                   np.zeros(max(s["nu"], 1), dtype), np.zeros(max(s["v_rows"] * s["nv"], 1), dtype),
                   np.zeros(max(s["nu"], 1), dtype))
        ptr = tuple(ctypes.c_void_p(b.ctypes.data) for b in buffers)
        backend = make_backend(mpc.qp, "daqp", None, owner="compile")
        fields = dict(controller=controller, prefix=prefix, float_type=float_type, directory=directory,
                      library=library, files=files, data_hash=data.digest, tree_depth=data.tree.depth, _lib=lib,
                      _step=step, _region=region, _buffers=buffers, _ptr=ptr, _one=ctypes.c_int(1),
                      _laws=plan_laws(controller, backend),
                      _backend=backend,
                      _finalizer=weakref.finalize(self, shutil.rmtree, str(directory), True) if temporary
                      else None)
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("CompiledExplicitMPC is immutable; compile a changed controller instead.")

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the source controller: unpickling compiles it again (in a fresh directory)."""
        return _rebuild, (self.controller, self.prefix, self.float_type, None)

    # -- what simulate and the reports read ------------------------------------------------------
    @property
    def regions(self) -> Any:
        """The source controller's regions (the generated table's rows, in order)."""
        return self.controller.regions

    def reset(self) -> None:
        """Nothing to forget (the C keeps only the last region index, cleared here)."""
        getattr(self._lib, f"{self.prefix}_reset")()

    # -- per step ------------------------------------------------------------------------------
    def _call_c(self, x: Any, r: Any, u_prev: Any, v: Any) -> tuple[int, int, float, FloatArray]:
        """Check the arguments (the ExplicitMPC's own messages), fill the C buffers, run the C step."""
        mpc = self.controller.mpc
        theta = mpc._theta(x, r, u_prev, v)  # validation, and theta for the plan
        bx, br, bu, bv, _ = self._buffers
        bx[: mpc.nx] = np.asarray(x, dtype=np.float64)
        nr = nvr = 1
        p_r: Any = None
        p_u: Any = None
        p_v: Any = None
        if r is not None and mpc.layout.r is not None:
            ra = np.asarray(r, dtype=np.float64)
            table = ra.reshape(-1, mpc.ny) if ra.ndim == 2 else ra.reshape(1, mpc.ny)
            nr = min(table.shape[0], mpc.horizon)
            br[: nr * mpc.ny] = table[:nr].ravel()
            p_r = self._ptr[1]
        if u_prev is not None and mpc.layout.u_prev is not None:
            bu[: mpc.nu] = np.asarray(u_prev, dtype=np.float64).reshape(mpc.nu)
            p_u = self._ptr[2]
        if v is not None and mpc.layout.v is not None:
            va = np.asarray(v, dtype=np.float64)
            table = va.reshape(-1, mpc.nv) if va.ndim == 2 else va.reshape(1, mpc.nv)
            rows = (mpc.layout.v.stop - mpc.layout.v.start) // mpc.nv
            nvr = min(table.shape[0], rows)
            bv[: nvr * mpc.nv] = table[:nvr].ravel()
            p_v = self._ptr[3]
        start = time.perf_counter()
        code = int(self._step(self._ptr[0], p_r, ctypes.c_int(nr), p_u, p_v, ctypes.c_int(nvr), self._ptr[4]))
        elapsed = time.perf_counter() - start
        return code, int(self._region()), elapsed, theta

    def solve(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> Solution:
        """Evaluate the explicit law at ``x`` in C; never raises for infeasibility (see ``status``).

        Parameters
        ----------
        x : array_like, shape (nx,)
            Measured state.
        r : array_like, optional
            Output reference, (ny,) held or an (Nr, ny) preview; zeros if omitted.
        u_prev : array_like, optional
            Previous applied input (nu,); zeros if omitted.
        v : array_like, optional
            Measured disturbance, (nv,) held or a preview; zeros if omitted.

        Returns
        -------
        Solution
            OPTIMAL with the move from the C and the region's plan, or INFEASIBLE (NaN move) outside
            every region.
        """
        if unknown:
            reject_keywords("CompiledExplicitMPC.solve", unknown)
        code, k, elapsed, theta = self._call_c(x, r, u_prev, v)
        mpc = self.controller.mpc
        status = _STATUS_MAP.get(code, Status.NUMERICAL_ERROR)
        if status is not Status.OPTIMAL:
            N, nu = mpc.horizon, mpc.nu
            nan_plan = np.full((N, nu), np.nan)
            nan_plan.flags.writeable = False
            return Solution(np.full(nu, np.nan), nan_plan, float("nan"), status, 0, elapsed, (), float("nan"),
                            f"generated C explicit law: {status.value} (outside every region)", None,
                            _Predictor(mpc, None, theta))
        u = self._buffers[4][: mpc.nu].astype(np.float64)
        law = self._laws[k]
        if law is not None:
            z = law[0] @ theta + law[1]
        else:
            z = self._backend.solve(theta).z
        U = z[mpc._u_index]
        U[0] = u  # the move is the C's
        U.flags.writeable = False
        qp = mpc.qp
        cost = qp.objective(z, theta)
        slack = float(z[-1]) if mpc._resolved.soft else 0.0
        return Solution(u, U, cost, Status.OPTIMAL, 0, elapsed, tuple(self.controller.regions[k].active_set), slack,
                        f"explicit law (generated C), region {k}", None, _Predictor(mpc, z, theta))

    def __call__(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> FloatArray:
        """The move at ``x`` from the C (raises outside every region).

        Parameters
        ----------
        x, r, u_prev, v : array_like
            As in :meth:`solve`.

        Returns
        -------
        ndarray, shape (nu,)

        Raises
        ------
        InfeasibleError
            Outside every region.
        """
        if unknown:
            reject_keywords("CompiledExplicitMPC.__call__", unknown)
        bx = self._buffers[0]
        if r is None and u_prev is None and v is None and type(x) is np.ndarray and x.shape == bx.shape:
            bx[:] = x  # the fast path: a state alone (non-finite input gives NUMERICAL_ERROR, then the checks)
            ptr = self._ptr
            code = self._step(ptr[0], None, self._one, None, None, self._one, ptr[4])
        else:
            code = self._call_c(x, r, u_prev, v)[0]
        if code == 0:
            return self._buffers[4][: self.nu].astype(np.float64)
        return self.solve(x, r=r, u_prev=u_prev, v=v).raise_for_status().u  # raises

    def __repr__(self) -> str:
        c = self.controller
        return (f"CompiledExplicitMPC(nx={c.nx}, nu={c.nu}, regions={len(c.regions)}, tree_depth={self.tree_depth}, "
                f"prefix={self.prefix!r}, float_type={self.float_type!r}, library={str(self.library)!r})")

