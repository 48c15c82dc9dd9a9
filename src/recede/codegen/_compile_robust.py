"""CompiledRobustMPC: a controller whose step is one QP in theta = x, mapped to the move, run in compiled C.

What it runs is read off ``controller.export()`` (``_source``'s kind ``"move"`` or ``"nominal"``): the QP, its move map
``extra["move"]`` (``u = S z + T x + c``: for Mayne's tube MPC ``u = ubar_0 + K (x - xbar_0)``), the nominal
predictions ``"X"``, ``"Y"``, ``"U"``, and for ``on_failure="fallback"`` how the last optimal plan is replayed
(``extra["fallback"]``: ``"feedback"``, ``ubar_k + K (x - xbar_k)`` with ``K = extra["K"]``, ``"open_loop"``,
``ubar_k``, or ``"disturbance_feedback"``, ``v_k + sum_{j<k} M_{k,j} w_j`` with the gains located by
``extra["m_index"]`` and the disturbances recovered from the states and moves since the plan; ``K x`` beyond the
horizon), as the Python controller does. The C keeps no state between steps but
the QP's warm start (the QP is in theta = x); ``reset()`` clears it with the fallback plan. With a Luenberger
observer before the QP (``extra["observer"]``, an OutputFeedbackTubeMPC) the step takes the measurement y, and the
C also keeps the observer's estimate, the last y and the last move (reset to ``x_hat0``). With a nominal state
(``_source``'s kind ``"nominal"``, a StochasticMPC) the QP is in ``theta = (x, z_0, tau)``, and the C keeps z_0 and
the error age (reset: the next step starts at ``z_0 = x``).
"""

from __future__ import annotations

import ctypes
import shutil
import time
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np
from numpy.typing import NDArray

from .._controller import ConstraintSpec, Controller, CostTerms, Export, FailurePolicy, Memory, Step
from .._docstrings import shared_doc
from .._validate import as_vector, describe
from ..errors import DimensionError, InvalidParameterError
from ..qp import Status
from ._compile import STATUS_MAP, CMemory, source_views, take_build

FloatArray = NDArray[np.float64]

__all__ = ["CompiledRobustMPC"]

_NAN = float("nan")
_OWNER = "CompiledRobustMPC"
# the fallbacks of extra["fallback"] the compiled controller replays ("disturbance_feedback" with extra["m_index"])
_REPLAYS = ("feedback", "open_loop", "disturbance_feedback")


class _Call(NamedTuple):
    """The context of one solve: the state (= theta) and whether it is ``solve`` (True) or ``__call__``."""

    x: FloatArray
    detail: bool


class _Plan:
    """The last optimal solve as the fallback replays it: its QP solution z at state x, the states seen and the
    moves given since (its own first), and its nominal ``(X (N+1, nx), U (N, nu))`` once computed."""

    __slots__ = ("z", "states", "moves", "nominal")

    def __init__(self, z: FloatArray, x: FloatArray, u: FloatArray) -> None:
        self.z = z
        self.states = [x]
        self.moves = [u]
        self.nominal: tuple[FloatArray, FloatArray] | None = None


def _prediction(X: FloatArray, Y: FloatArray) -> Callable[[str], FloatArray]:
    """``what -> X`` or ``Y`` (read-only copies, as a Solution holds them)."""
    def predict(what: str) -> FloatArray:
        value = (X if what == "X" else Y).copy()
        value.flags.writeable = False
        return value

    return predict


@shared_doc
class CompiledRobustMPC(Controller):
    """A controller whose step is one QP in ``theta = x`` with a move map, run by its generated C.

    Built by :func:`recede.compile` from a TubeMPC, ConstraintTighteningMPC, RobustMPC or DisturbanceFeedbackMPC
    (any controller whose ``export()`` is a condensed QP in theta = x with ``extra["move"]``; a semidefinite QP
    runs proximal-point iterations in the C), or an OutputFeedbackTubeMPC (the same after
    a Luenberger observer, ``extra["observer"]``, which runs in the C too), or a StochasticMPC (a QP in ``theta =
    (x, z_0, tau)`` whose nominal state z_0 and error age the C carries; ``on_failure="raise"`` only). ``solve(x)``
    and ``__call__`` take the state only (the measurement y after an observer; ``r`` and ``v`` must be None;
    ``u_prev``, unused without an observer, must have nu entries), as the source controller does; the move comes
    from the C (``<prefix>_solve_move``), and the nominal plan ``U``, the predictions ``X`` (``xbar_0..xbar_N``) and
    ``Y``, the cost and the active set from the C's QP solution z through the export. The failure policy is the
    source's ``on_failure``; a fallback replays the last optimal plan as the source does (``extra["fallback"]``).
    ``controller`` is the source controller (read only).

    Parameters
    ----------
    controller : a tube, tightening, robust, output-feedback tube, disturbance-feedback or stochastic MPC
        The controller to run in C.
    .. shared:: c_build

    Notes
    -----
    Constructed directly, unpickled or ``replace()``-d, it generates and compiles its own copy in a temporary
    directory.
    """

    __slots__ = ("controller", "prefix", "float_type", "max_iter", "directory", "library", "files", "data_hash",
                 "_lib", "_c_solve", "_statistics", "_reset", "_buffers", "_ptr", "_info", "_origin", "_export",
                 "_move_dims", "_lines", "_C", "_K", "_replay", "_estimate", "_observed", "_n_theta", "_prox",
                 "_finalizer", "__weakref__")
    controller: Any
    prefix: str
    float_type: str
    max_iter: int
    directory: Path
    library: Path
    files: dict[str, Path]
    data_hash: str
    _lib: ctypes.CDLL
    _c_solve: Any  # <prefix>_solve_move
    _statistics: Any
    _reset: Any
    _buffers: tuple[NDArray[Any], ...]  # x (or y), z, u, u_prev, x_hat in the C type; the active set (int)
    _ptr: tuple[Any, ...]  # the addresses of the first five
    _info: tuple[Any, Any, Any, Any, Any]  # pointers to (iterations, objective, active set), and the 2 values
    _origin: list[int]
    _export: Export
    _move_dims: tuple[int, int, int, int]  # nx, nu, nz, N
    _lines: tuple[FloatArray, ...]  # S, T, c of the export's "X", "Y" and "U"
    _C: FloatArray  # the output map of the predictions (Y = X C')
    _K: FloatArray | None  # the feedback gain of a replayed plan (extra["K"])
    _replay: str | None  # extra["fallback"] when on_failure="fallback", else None
    _estimate: Any  # <prefix>_estimate (the observer's estimate, or theta with a nominal state), else None
    _observed: bool  # an observer before the QP: the step takes y
    _n_theta: int  # length of the QP's parameter theta (x, x_hat, or (x, z_0, tau))
    _prox: Any  # <prefix>_prox_iterations for a semidefinite QP (proximal-point iterations), else None
    _finalizer: Any

    def __init__(self, controller: Any, *, prefix: str = "mpc", float_type: str = "double",
                 max_iter: int | None = None) -> None:
        build = take_build(controller, prefix, float_type, max_iter, _OWNER, kinds=("move", "nominal"))
        export = build.source.export
        extra = export.extra
        on_failure = getattr(controller, "on_failure", "raise")
        replay = None
        if on_failure == "fallback":
            replay = extra.get("fallback")
            if replay not in _REPLAYS or "K" not in extra or (replay == "disturbance_feedback"
                                                               and not isinstance(extra.get("m_index"), dict)):
                if build.temporary:
                    shutil.rmtree(build.directory, ignore_errors=True)
                raise InvalidParameterError(
                    f"The 'controller' parameter of {_OWNER} with on_failure='fallback' must export how its "
                    f"fallback replays the last plan (extra['fallback'] one of {list(_REPLAYS)}, with extra['K'], "
                    f"and extra['m_index'] for 'disturbance_feedback'); got "
                    f"{describe(controller)} with extra['fallback']={replay!r}. Compile it with "
                    f"on_failure='raise' (controller.replace(on_failure='raise')).")
        lib = ctypes.CDLL(str(build.library))
        c_solve = getattr(lib, f"{prefix}_solve_move")
        c_solve.restype = ctypes.c_int
        statistics = getattr(lib, f"{prefix}_statistics")
        statistics.restype = ctypes.c_int
        reset = getattr(lib, f"{prefix}_reset")
        reset.restype = None
        dtype = np.float32 if float_type == "float" else np.float64
        ctype = ctypes.c_float if float_type == "float" else ctypes.c_double
        nx, nu, n_theta = export.layout.x.stop, export.u_index.shape[1], export.layout.size
        nz, N = export.qp.n_variables, export.horizon
        observed = build.source.predictor is not None
        estimate = getattr(lib, f"{prefix}_estimate") if observed or build.source.kind == "nominal" else None
        if estimate is not None:
            estimate.restype = None
        prox = getattr(lib, f"{prefix}_prox_iterations") if build.data.prox_eps else None
        if prox is not None:
            prox.restype = ctypes.c_int
        nfirst = export.model.ny if observed else nx
        buffers = (np.zeros(max(nfirst, 1), dtype), np.zeros(max(nz, 1), dtype), np.zeros(max(nu, 1), dtype),
                   np.zeros(max(nu, 1), dtype), np.zeros(max(n_theta, 1), dtype), np.zeros(max(nz, 1), np.intc))
        ptr = tuple(ctypes.c_void_p(b.ctypes.data) for b in buffers[:5])
        iterations, objective = ctypes.c_int(0), ctype(0.0)
        info = (ctypes.byref(iterations), ctypes.byref(objective), ctypes.c_void_p(buffers[5].ctypes.data),
                iterations, objective)
        X, Y, U = export.expressions["X"], export.expressions["Y"], export.expressions["U"]
        lines = tuple(np.asarray(a.toarray() if hasattr(a, "toarray") else a, dtype=np.float64)
                      for a in (X.S, X.T, X.c, Y.S, Y.T, Y.c, U.S, U.T, U.c))
        # the buffers are the C's working memory: written on every call, so left writeable (object.__setattr__)
        object.__setattr__(self, "_buffers", buffers)
        self._set(controller=controller, prefix=prefix, float_type=float_type, max_iter=build.data.sizes["max_iter"],
                  directory=build.directory, library=build.library, files=build.files, data_hash=build.data.digest,
                  _lib=lib, _c_solve=c_solve, _statistics=statistics, _reset=reset, _ptr=ptr, _info=info,
                  _origin=build.data.origin.tolist(), _export=export, _move_dims=(nx, nu, nz, N), _lines=lines,
                  _C=np.asarray(export.model.C, dtype=np.float64),
                  _K=np.asarray(extra["K"], dtype=np.float64) if "K" in extra else None, _replay=replay,
                  _estimate=estimate, _observed=observed, _n_theta=n_theta, _prox=prox,
                  _policy=FailurePolicy(on_failure, _OWNER),
                  _finalizer=weakref.finalize(self, shutil.rmtree, str(build.directory), True) if build.temporary
                  else None)

    def _new_memory(self) -> Memory:
        return CMemory(self._reset)

    # -- what simulate and the reports read ------------------------------------------------------
    nx, nu, ny, nv, horizon, dt, bounds, model, K = source_views(
        "nx", "nu", "ny", "nv", "horizon", "dt", "bounds", "model", "K")

    @property
    def measures_outputs(self) -> bool:  # type: ignore[override]  # per instance: the source's
        """True with an observer before the QP: ``solve`` takes the measurement y (``simulate`` reads this)."""
        return self._observed

    @property
    def estimate(self) -> FloatArray | None:
        """The C observer's estimate the last step planned at (None without an observer)."""
        if not self._observed:
            return None
        x_hat = self._buffers[4]
        self._estimate(self._ptr[4])
        return x_hat[: self._move_dims[0]].astype(np.float64)

    def cost_terms(self) -> CostTerms | None:
        """The cost of the QP the C solves (the source controller's)."""
        return self.controller.cost_terms()

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """The constraints of the source controller."""
        return self.controller.constraint_specs()

    def export(self) -> Export:
        """The parametric QP the C solves (the source controller's export)."""
        return self._export

    # -- per step ------------------------------------------------------------------------------
    def _state(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> FloatArray:
        """x (or, with an observer, y) as a finite array; r and v must be None and u_prev of nu entries (the
        source's checks)."""
        owner = f"{_OWNER}.solve" if detail else f"{_OWNER}.__call__"
        nx, nu = self._move_dims[:2]
        if r is not None or v is not None:
            raise InvalidParameterError(
                f"{owner} runs a QP in theta = x (it regulates to the origin without measured disturbances); "
                "r and v must be None.")
        if u_prev is not None and np.shape(u_prev) != (nu,):
            raise DimensionError(f"u_prev of {owner} must have shape ({nu},); got {np.shape(u_prev)}.")
        if self._observed:
            ny = self._buffers[0].shape[0]
            ya = np.array(x, dtype=np.float64)
            if ya.shape != (ny,) or not np.isfinite(ya).all():
                ya = as_vector(x, "y", owner=owner, size=ny, label="ny")
            return ya
        xa = np.array(x, dtype=np.float64)
        if xa.shape != (nx,):
            raise DimensionError(f"x of {owner} must have shape ({nx},); got {np.shape(x)}.")
        if not np.isfinite(xa).all():
            raise InvalidParameterError(f"x of {owner} must be finite; got {describe(xa)}.")
        return xa

    def _nominal(self, z: FloatArray, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The plan of a QP solution z at theta: the export's ``X (N+1, nx)``, ``Y (N+1, ny)``, ``U (N, nu)``."""
        SX, TX, cX, SY, TY, cY, SU, TU, cU = self._lines
        N = self._move_dims[3]
        X = (SX @ z + TX @ theta + cX).reshape(N + 1, -1)
        Y = (SY @ z + TY @ theta + cY).reshape(N + 1, -1)
        return X, Y, (SU @ z + TU @ theta + cU).reshape(N, -1)

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """One call of the generated C: the QP at x and the move of the export's map."""
        xa = self._state(x, r, u_prev, v, detail)
        bx, bz, bu, bp, bh, active = self._buffers
        bx[: xa.shape[0]] = xa
        p_x, p_z, p_u, p_p, p_h = self._ptr
        p_prev = None
        if u_prev is not None and self._observed:  # the observer's update uses it
            bp[: self._move_dims[1]] = as_vector(u_prev, "u_prev", owner=f"{_OWNER}.solve", size=self._move_dims[1],
                                                 label="nu")
            p_prev = p_p
        start = time.perf_counter()
        code = int(self._c_solve(p_x, None, 1, p_prev, None, 1, p_z, p_u))
        elapsed = time.perf_counter() - start
        theta = xa
        if self._estimate is not None:  # plan at the C observer's estimate, or the theta the C built
            self._estimate(p_h)
            theta = bh[: self._n_theta].astype(np.float64)
            if self._observed:
                xa = theta
        call = _Call(xa, detail)
        nz = self._move_dims[2]
        p_iter, p_obj, p_active, iterations, objective = self._info
        if code == 0:
            u: FloatArray = bu[: self._move_dims[1]].astype(np.float64)
            z: FloatArray = bz[:nz].astype(np.float64)
            plan = _Plan(z, xa, u) if self._replay is not None else None
            if not detail:
                return Step.brief(Status.OPTIMAL, u, None, plan, call, "optimal (generated C solver)")
            count = int(self._statistics(p_iter, p_obj, p_active))
            X, Y, U = self._nominal(z, theta)
            U.flags.writeable = False
            origin = self._origin
            active_set = tuple(sorted({origin[i] for i in active[:count].tolist()}))
            qp = self._export.qp
            cost = float(objective.value) + float(0.5 * theta @ qp.Y @ theta + qp.y0 @ theta) + qp.c0
            message = "optimal (generated C solver)" if self._prox is None else \
                f"optimal (generated C solver, {int(self._prox())} proximal iterations)"
            return Step(Status.OPTIMAL, u, U, plan, call, message, int(iterations.value), elapsed, cost, active_set,
                        0.0, _prediction(X, Y))
        self._statistics(p_iter, None, None)
        status = STATUS_MAP.get(code, Status.NUMERICAL_ERROR)
        message = f"generated C solver: {status.value}" if self._prox is None else \
            f"generated C solver: {status.value} after {int(self._prox())} proximal iterations"
        return Step(status, None, None, None, call, message, int(iterations.value), elapsed)

    def _fallback(self, failed: Step, u_prev: Any) -> Step:
        """The last optimal plan's move at the current state (as the source replays it), its shifted plan as
        the prediction; without a plan, the failure itself."""
        call: _Call = failed.context
        plan: _Plan | None = self._memory.plan
        if plan is None:
            note = f"{failed.message}; no earlier plan to fall back on" if call.detail else failed.message
            return failed._replace(message=note)
        x = call.x
        plan.states.append(x.copy())
        age = len(plan.states) - 1
        N = self._move_dims[3]
        if plan.nominal is None:
            Xp, _, Up = self._nominal(plan.z, plan.states[0])
            plan.nominal = (Xp, Up)
        Xbar, Ubar = plan.nominal
        K = cast(FloatArray, self._K)  # given with a replayed plan (checked at construction)
        if age >= N:
            u = np.asarray(K @ x)
        elif self._replay == "feedback":
            u = np.asarray(Ubar[age] + K @ (x - Xbar[age]))
        elif self._replay == "disturbance_feedback":
            u = self._disturbance_feedback(plan, age, Ubar[age])
        else:
            u = Ubar[age].copy()
        plan.moves.append(u.copy())
        note = f"{failed.message}; applied the plan made {age} step(s) ago with its feedback"
        if not call.detail:
            return Step(Status.FALLBACK, u, None, None, call, note, cause=failed.status)
        shift = min(age, N)
        Xs = np.vstack([Xbar[shift:], np.repeat(Xbar[-1:], shift, axis=0)])
        Us = np.vstack([Ubar[min(age, N - 1):], np.repeat(Ubar[-1:], min(age, N - 1), axis=0)])
        return Step(Status.FALLBACK, u, Us, None, call, note, failed.iterations, failed.solve_time, _NAN, (), 0.0,
                    _prediction(Xs, Xs @ self._C.T), failed.status)

    def _disturbance_feedback(self, plan: _Plan, age: int, v: FloatArray) -> FloatArray:
        """``v_age + sum_{j<age} M_{age,j} w_j`` of the plan (``M_{i,j}`` row-major (nu, nx) in z from
        ``extra["m_index"][(i, j)]``), with the disturbances ``w_j = x_{j+1} - A x_j - B u_j`` recovered from the
        states seen and the moves given since the plan was made."""
        model, m_index = self._export.model, self._export.extra["m_index"]
        nx, nu = self._move_dims[:2]
        u = v.copy()
        for j in range(age):
            w = plan.states[j + 1] - model.A @ plan.states[j] - model.B @ plan.moves[j]
            start = m_index[(age, j)]
            u += plan.z[start:start + nu * nx].reshape(nu, nx) @ w
        return u

    def _summary(self) -> str:
        nx, nu, nz, N = self._move_dims
        return (f"source={type(self.controller).__name__}, nx={nx}, nu={nu}, horizon={N}, nz={nz}, "
                f"prefix={self.prefix!r}, float_type={self.float_type!r}, library={str(self.library)!r}")
