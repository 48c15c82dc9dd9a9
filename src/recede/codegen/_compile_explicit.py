"""CompiledExplicitMPC: an ExplicitMPC whose point location and law run in generated, compiled C.

The C returns the first move and the region index. ``solve`` adds the plan, predictions and cost from the
region's whole-plan law ``z = F theta + g``, computed once here from the exported QP and the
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

from .._controller import ConstraintSpec, Controller, CostTerms, Export, Memory, Step
from .._docstrings import shared_doc
from ..qp import QPBackend, Status, make_backend
from ._compile import STATUS_MAP, CMemory, source_views, take_build, write_rows
from ._generate_explicit import ExplicitData

FloatArray = NDArray[np.float64]

__all__ = ["CompiledExplicitMPC", "plan_laws"]

_NAN = float("nan")


def plan_laws(export: Export, backend: QPBackend) -> list[tuple[FloatArray, FloatArray] | None]:
    """Per region of the exported law (``extra["regions"]``), the whole-plan law ``(F, g)`` with
    ``z = F theta + g``, or None where it cannot be trusted."""
    qp = export.qp
    nz = qp.n_variables
    H = np.asarray(qp.H, dtype=np.float64)
    A = np.asarray(qp.A, dtype=np.float64).reshape(qp.n_constraints, nz)
    Hinv = np.linalg.inv(0.5 * (H + H.T))
    first = export.u_index[0]
    laws: list[tuple[FloatArray, FloatArray] | None] = []
    for reg in export.extra["regions"]:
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


@shared_doc
class CompiledExplicitMPC(Controller):
    """An ExplicitMPC run by its generated C (see :func:`recede.compile`); a drop-in for ``simulate``.

    ``solve(x, r=, u_prev=, v=)`` and ``__call__`` take what the ExplicitMPC takes (references and
    disturbances held or as previews); the move and the status come from the C, the region index from
    ``<prefix>_region()``. ``controller`` is the source ExplicitMPC (read only).

    Parameters
    ----------
    controller : ExplicitMPC
        The explicit law to run in C.
    .. shared:: c_build

    Notes
    -----
    Built by :func:`recede.compile` (which also takes ``out_dir`` and ``compiler``); constructed directly,
    unpickled or ``replace()``-d, it generates and compiles its own copy in a temporary directory.
    """

    __slots__ = ("controller", "prefix", "float_type", "directory", "library", "files", "data_hash", "tree_depth",
                 "_lib", "_c_step", "_region", "_buffers", "_ptr", "_one", "_laws", "_backend", "_finalizer",
                 "_export", "_parameters", "_prediction", "_soft", "_c_reset", "__weakref__")
    controller: Any  # the source ExplicitMPC
    prefix: str
    float_type: str
    directory: Path
    library: Path
    files: dict[str, Path]
    data_hash: str
    tree_depth: int
    _lib: ctypes.CDLL
    _c_step: Any  # <prefix>_step_preview
    _region: Any
    _buffers: tuple[NDArray[Any], ...]  # x, r (N rows), u_prev, v (rows), u in the C float type
    _ptr: tuple[Any, ...]  # their addresses as c_void_p
    _one: Any  # ctypes.c_int(1), the row count of a held vector
    _laws: list[tuple[FloatArray, FloatArray] | None]
    _backend: QPBackend
    _finalizer: Any
    _export: Export  # the exported problem of the law's LinearMPC
    _parameters: Any  # theta with the LinearMPC's checks and messages
    _prediction: Any  # the lazy X/Y of a QP point
    _soft: bool  # the QP's last variable is the soft-constraint slack
    _c_reset: Any  # <prefix>_reset

    def __init__(self, controller: Any, *, prefix: str = "mpc", float_type: str = "double",
                 max_iter: int | None = None) -> None:
        build = take_build(controller, prefix, float_type, max_iter, "CompiledExplicitMPC", explicit=True)
        data: ExplicitData = build.data
        dtype = np.float32 if float_type == "float" else np.float64
        lib = ctypes.CDLL(str(build.library))
        step = getattr(lib, f"{prefix}_step_preview")
        step.restype = ctypes.c_int
        region = getattr(lib, f"{prefix}_region")
        region.restype = ctypes.c_int
        export = build.source.export
        s = data.sizes
        buffers = (np.zeros(max(s["nx"], 1), dtype), np.zeros(max(s["horizon"] * s["ny"], 1), dtype),
                   np.zeros(max(s["nu"], 1), dtype), np.zeros(max(s["v_rows"] * s["nv"], 1), dtype),
                   np.zeros(max(s["nu"], 1), dtype))
        ptr = tuple(ctypes.c_void_p(b.ctypes.data) for b in buffers)
        backend = make_backend(export.qp, "daqp", None, owner="compile")
        directory = build.directory
        self._set(controller=controller, prefix=prefix, float_type=float_type, directory=directory,
                  library=build.library, files=build.files, data_hash=data.digest, tree_depth=data.tree.depth,
                  _lib=lib, _c_step=step, _region=region, _ptr=ptr, _one=ctypes.c_int(1),
                  _laws=plan_laws(export, backend), _backend=backend, _export=export,
                  _parameters=export.extra["parameters"], _prediction=export.extra["prediction"],
                  _soft=build.source.soft, _c_reset=getattr(lib, f"{prefix}_reset"),
                  _finalizer=weakref.finalize(self, shutil.rmtree, str(directory), True) if build.temporary
                  else None)
        object.__setattr__(self, "_buffers", buffers)  # the C's working memory: left writeable

    def _new_memory(self) -> Memory:
        return CMemory(self._c_reset)  # the C keeps the last region index

    # -- what simulate and the reports read ------------------------------------------------------
    nx, nu, ny, nv, horizon, dt, bounds, u_ref, regions = source_views(
        "nx", "nu", "ny", "nv", "horizon", "dt", "bounds", "u_ref", "regions")

    def cost_terms(self) -> CostTerms | None:
        """The cost of the law's QP (the source's)."""
        return self.controller.cost_terms()

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """The constraints of the law's QP (the source's)."""
        return self.controller.constraint_specs()

    # -- per step ------------------------------------------------------------------------------
    def _call_c(self, x: Any, r: Any, u_prev: Any, v: Any) -> tuple[int, int, float, FloatArray]:
        """Check the arguments (the ExplicitMPC's own messages), fill the C buffers, run the C step."""
        law, layout = self.controller, self._export.layout
        theta = self._parameters(x, r=r, u_prev=u_prev, v=v)  # validation, and theta for the plan
        bx, br, bu, bv, _ = self._buffers
        bx[: law.nx] = np.asarray(x, dtype=np.float64)
        nr = nvr = 1
        p_r: Any = None
        p_u: Any = None
        p_v: Any = None
        if r is not None and layout.r is not None:
            nr = write_rows(r, br, law.ny)  # (br holds N rows)
            p_r = self._ptr[1]
        if u_prev is not None and layout.u_prev is not None:
            bu[: law.nu] = np.asarray(u_prev, dtype=np.float64).reshape(law.nu)
            p_u = self._ptr[2]
        if v is not None and layout.v is not None:
            nvr = write_rows(v, bv, law.nv)  # (bv holds the V_ROWS rows of theta's block)
            p_v = self._ptr[3]
        start = time.perf_counter()
        code = int(self._c_step(self._ptr[0], p_r, ctypes.c_int(nr), p_u, p_v, ctypes.c_int(nvr), self._ptr[4]))
        elapsed = time.perf_counter() - start
        return code, int(self._region()), elapsed, theta

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """The C law at theta: OPTIMAL with the C's move (and, with ``detail``, the region's plan and cost),
        or INFEASIBLE outside every region."""
        if not detail:
            bx = self._buffers[0]
            if r is None and u_prev is None and v is None and type(x) is np.ndarray and x.shape == bx.shape:
                bx[:] = x  # the fast path: a state alone (non-finite input gives NUMERICAL_ERROR, then the checks)
                ptr = self._ptr
                code = self._c_step(ptr[0], None, self._one, None, None, self._one, ptr[4])
            else:
                code = self._call_c(x, r, u_prev, v)[0]
            if code == 0:
                return Step.brief(Status.OPTIMAL, self._buffers[4][: self.nu].astype(np.float64), None, None, None,
                                  "")
        code, k, elapsed, theta = self._call_c(x, r, u_prev, v)
        status = STATUS_MAP.get(code, Status.NUMERICAL_ERROR)
        if status is not Status.OPTIMAL:
            return Step(status, None, None, None, theta,
                        f"generated C explicit law: {status.value} (outside every region)", 0, elapsed, _NAN, (),
                        _NAN, self._prediction.of(None, theta))
        u = self._buffers[4][: self.nu].astype(np.float64)
        law = self._laws[k]
        if law is not None:
            z = law[0] @ theta + law[1]
        else:
            z = self._backend.solve(theta).z
        U = z[self._export.u_index]
        U[0] = u  # the move is the C's
        U.flags.writeable = False
        cost = self._export.qp.objective(z, theta)
        slack = float(z[-1]) if self._soft else 0.0
        return Step(Status.OPTIMAL, u, U, U, theta, f"explicit law (generated C), region {k}", 0, elapsed, cost,
                    tuple(self._export.extra["regions"][k].active_set), slack, self._prediction.of(z, theta))

    def _summary(self) -> str:
        c = self.controller
        return (f"nx={c.nx}, nu={c.nu}, regions={len(self._export.extra['regions'])}, tree_depth={self.tree_depth}, "
                f"prefix={self.prefix!r}, float_type={self.float_type!r}, library={str(self.library)!r}")
