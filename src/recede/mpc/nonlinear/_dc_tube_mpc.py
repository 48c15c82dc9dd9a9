"""DCTubeMPC: difference-of-convex tube MPC by successive convexification (the notes' DC-TMPC).

The plant is ``x+ = f(x, u) (+ F(x, u) theta) + w`` with ``f = g - h`` componentwise DC, ``theta`` in a
polytope (learnt online by set-membership estimation) and ``w`` in a polytope W. The tube starts at the
measured state, ``X_0 = {x_t}``; with ``u = K x + v_k`` on ``X_k``, each convexified problem
(``_dc_tube``) linearises only the concave parts at a seed trajectory, so its tube contains every
reachable state, and imposes the bounds, the terminal set and the cost at the tube's vertices.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..._frozen import view
from ..._controller import ConstraintSpec, Controller, Memory, Solution, Step
from ..._validate import (as_choice, as_float, as_int, as_matrix, as_vector, as_weight, describe,
                          reject_unknown_keywords)
from ...errors import DimensionError, InfeasibleError, InvalidParameterError, RecedeWarning
from ...qp import Status
from ...sets import Polytope
from ...systems import ParametricDC
from ...systems import check_dc_model
from .._design import checked_design
from ._constraint_specs import frozen_copy
from ._dc_subproblem import (TubeData, make_geometry, minimal_tube, model_parts, solve_convexified, tube_cost,
                             tube_violation)

FloatArray = NDArray[np.float64]

__all__ = ["DCTubeMPC", "DCTubeResult"]

_OWNER = "DCTubeMPC"
_NAN = float("nan")
_ARGUMENTS = ("x", "r", "u_prev", "v")


@dataclass(frozen=True, eq=False)
class DCTubeResult:
    """Everything one DC-TMPC solve produced.

    Attributes
    ----------
    solution : Solution
        What ``solve`` returns (``X`` the nominal rollout of the final plan, ``U`` its inputs).
    lower, upper : ndarray (N+1, nx)
        Interval hull of each tube cross-section ``X_0..X_N`` (row 0 is the measured state).
    vertices : tuple of ndarray
        Vertices of each cross-section (in x), ``(n_vertices_k, nx)``.
    parameters : ndarray (N+1, p)
        Cross-section parameters (box: ``lo, hi`` of ``T x``; simplex: ``lo`` and ``alpha``).
    costs : tuple of float
        ``J^(i)``: the exact tube cost after each successive-convexification iteration.
    statuses : tuple of Status
        Status of every convexified problem solved.
    cuts, rounds : int
        Cutting planes and Clarabel solves in total.
    violation : float
        Largest constraint excess over the final tube's vertices (<= 0 when all hold).
    parameter_set : Polytope or None
        The parameter set the tube covers (adaptive and robust-parameter designs).
    phase_one : bool
        True when the initial seed gave an infeasible problem and a feasible one was first found by
        successive linearisation (only on a first solve, without a previous plan); ``statuses`` then
        lists the problems solved after it.
    """

    __slots__ = ("solution", "lower", "upper", "vertices", "parameters", "costs", "statuses", "cuts", "rounds",
                 "violation", "parameter_set", "phase_one", "_T")
    solution: Solution
    lower: FloatArray
    upper: FloatArray
    vertices: tuple[FloatArray, ...]
    parameters: FloatArray
    costs: tuple[float, ...]
    statuses: tuple[Status, ...]
    cuts: int
    rounds: int
    violation: float
    parameter_set: Polytope | None
    phase_one: bool
    _T: Any

    def contains(self, k: int, x: Any, tol: float = 1e-7) -> bool:
        """Whether state x lies in cross-section k (to ``tol`` relative)."""
        T, geo = self._T
        zeta = T @ np.asarray(x, dtype=np.float64)
        rhs = geo.rhs(self.parameters[k])
        return bool(np.all(geo.E @ zeta <= rhs + tol * (1.0 + np.abs(rhs))))


class _Memory(Memory):
    """Per-loop state besides the final moves of the last solve (``plan``, (N, nu), for the shifted seed and the
    fallback): their nominal rollout, the estimator's set and the last applied transition."""

    __slots__ = ("X", "sme", "last")

    def reset(self) -> None:
        self.X: FloatArray | None = None     # (N+1, nx) nominal rollout of the plan
        self.sme: Any = None                 # SetMembershipState
        self.last: tuple[FloatArray, FloatArray] | None = None  # (x_t, u_t) applied, for the estimator
        super().reset()


class _Tube(NamedTuple):
    """What a solve gives besides its Solution (the fields of DCTubeResult), and the state it was at."""

    x: FloatArray
    lower: FloatArray
    upper: FloatArray
    vertices: tuple[FloatArray, ...]
    parameters: FloatArray
    costs: tuple[float, ...]
    statuses: tuple[Status, ...]
    cuts: int
    rounds: int
    violation: float
    parameter_set: Polytope | None
    phase_one: bool


def _cholesky_factor(W: FloatArray) -> FloatArray:
    """L with W = L L' for a PSD W (eigen-factor; zero columns where W is singular)."""
    w, V = np.linalg.eigh(0.5 * (W + W.T))
    return np.asarray(V * np.sqrt(np.clip(w, 0.0, None)))


def _polytope_rows(value: Any, lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rows G x <= g of finite bounds and a polytope."""
    n = lo.size
    rows, rhs = [], []
    for i in range(n):
        if np.isfinite(hi[i]):
            rows.append(np.eye(n)[i])
            rhs.append(hi[i])
        if np.isfinite(lo[i]):
            rows.append(-np.eye(n)[i])
            rhs.append(-lo[i])
    G = np.asarray(rows).reshape(-1, n)
    g = np.asarray(rhs, dtype=np.float64)
    if value is not None:
        G, g = np.vstack([G, value.A]), np.concatenate([g, value.b])
    return G, g


class DCTubeMPC(Controller):
    """Tube MPC for difference-of-convex dynamics by successive convexification (DC-TMPC).

    Solves, at each step, a sequence of convex problems (the notes' ``P_hat``)

    .. math::

        \\min_{v, X} \\; \\max_{x \\in X_N} l_T(x) + \\sum_{k=0}^{N-1} \\max_{x \\in X_k} l(x, K x + v_k)
        \\quad \\text{s.t.} \\quad X_0 = \\{x_t\\},\\; X_N \\subseteq X_T,\\; X_k \\subseteq X,\\;
        K X_k + v_k \\subseteq U,\\; \\hat f(x, K x + v_k) + W \\subseteq X_{k+1} \\;\\forall x \\in V(X_k)

    where ``f_hat`` keeps the convex parts and linearises the concave ones at the seed trajectory.
    The seed is the previous solution shifted (``v -> (v_1..v_{N-1}, 0)``, ``x -> (x_1..x_N, f(x_N, K x_N))``),
    which keeps the problem feasible and the cost non-increasing in the nominal case. Each convex
    problem is solved by cutting planes (first-order cuts of the convex parts, exact and always valid),
    each round an SOCP on Clarabel (or an LP on HiGHS); a forward pass then recomputes the smallest tube
    the convexified model allows, so the returned tube is exact.

    Parameters
    ----------
    model : DCModel or ParametricDC
        ``x+ = f([x; u])``: a DC model with ``n_inputs = nx + nu`` and ``n_outputs = nx`` (for instance
        :class:`recede.systems.DCDynamics`), or a :class:`recede.systems.ParametricDC` ``f + F theta``.
    horizon : int
        N >= 1.
    nu : int
        Number of inputs (``model.n_inputs - model.n_outputs``; checked).
    weights : Weights, optional
        ``x`` (Q), ``u`` (R) and ``terminal`` (P) matrices of ``l = (x - x_ref)'Q(x - x_ref) +
        (u - u_ref)'R(u - u_ref)`` and ``l_T = (x - x_ref)'P(x - x_ref)``.
    constraints : Constraints, optional
        ``x`` and ``u`` as bounds or polytopes, ``terminal_set`` a Polytope.
    gain : array_like (nu, nx), optional
        The tube feedback K (``u = K x + v``); zero by default.
    tube : {"box", "simplex"}, default "box"
        Cross-section shape, in the coordinates ``zeta = T x``.
    transform : array_like (nx, nx), optional
        The invertible T; the identity by default.
    disturbance : Polytope, optional
        W (bounded); the tube then covers every disturbance in W.
    parameter_set : Polytope, optional
        Theta_0 for a ParametricDC model (required with it).
    estimator : SetMembershipEstimator, optional
        Learns Theta_t online from the measured states (noise set = W); needs a ParametricDC model. Each
        solve feeds it the transition from the previous solve's state and move to the current state, so call
        ``solve`` once per sample with that move applied (as ``rc.simulate`` does).
    linear_cost : mapping, optional
        Linear cost terms ``{"x": q, "u": r, "terminal": q_N}`` added to l and l_T (economic objectives).
    x_ref, u_ref : array_like, optional
        The equilibrium the quadratic terms regulate to (zeros by default).
    initial_inputs : array_like (N, nu) or (nu,), optional
        Seed inputs for the first solve (``u_ref`` held by default); the seed should be feasible.
    max_iterations : int, default 8
        Successive convexifications per step.
    tolerance : float, default 1e-5
        Stop when the cost decreases by less than ``tolerance * (1 + |J|)``.
    max_rounds : int, default 40
        Cutting-plane rounds per convex problem.
    cut_tolerance : float, default 1e-8
        Relative excess of a DC row that triggers a cut.
    on_failure : {"raise", "fallback"}, default "raise"
        After an infeasible first problem: report it, or apply the shifted previous plan with feedback.
    solver : {"clarabel", "highs"}, default "clarabel"
        ``"clarabel"``: each cutting-plane round is an SOCP (the quadratic costs at the vertices as
        second-order cones) on Clarabel; ``"highs"``: an LP on HiGHS with the costs cut too (robust, but
        Kelley's method on the cost epigraphs needs many rounds: about 40x slower on the tests' example).
    dt : float, default 1.0
        Sample time in seconds (for simulate).

    Notes
    -----
    ``solve(x)`` and ``ctrl(x)`` take the measured state (``r`` and ``v`` must be None; ``u_prev`` is ignored:
    the controller remembers its own moves for the estimator). The Solution's ``U``/``X`` are the final plan
    and its nominal rollout, ``cost`` the tube cost, ``iterations`` the number of convexified problems;
    ``solve_tube`` returns it with the tube (:class:`DCTubeResult`).
    """

    __slots__ = ("model", "horizon", "K", "tube", "T", "disturbance", "parameter_set", "estimator", "x_ref", "u_ref",
                 "max_iterations", "tolerance", "max_rounds", "cut_tolerance", "solver", "_dt", "Qx", "Ru", "P",
                 "_data", "_bounds", "_polytopes", "_terminal", "_seed_inputs")
    model: Any
    horizon: int
    K: FloatArray
    tube: str
    T: FloatArray
    disturbance: Polytope | None
    parameter_set: Polytope | None
    estimator: Any
    x_ref: FloatArray
    u_ref: FloatArray
    max_iterations: int
    tolerance: float
    max_rounds: int
    cut_tolerance: float
    solver: str
    _dt: float
    Qx: FloatArray
    Ru: FloatArray
    P: FloatArray
    _data: TubeData
    _bounds: dict[str, tuple[FloatArray, FloatArray]]
    _polytopes: dict[str, Polytope]
    _terminal: Polytope | None
    _seed_inputs: FloatArray
    _memory: _Memory

    def __init__(self, model: Any, horizon: int, *, nu: int, weights: Any = None, constraints: Any = None,
                 gain: Any = None, tube: str = "box", transform: Any = None, disturbance: Any = None,
                 parameter_set: Any = None, estimator: Any = None, linear_cost: Any = None, x_ref: Any = None,
                 u_ref: Any = None, initial_inputs: Any = None, max_iterations: int = 8, tolerance: float = 1e-5,
                 max_rounds: int = 40, cut_tolerance: float = 1e-8, on_failure: str = "raise",
                 solver: str = "clarabel", dt: float = 1.0) -> None:
        parametric = isinstance(model, ParametricDC)
        if not parametric:
            check_dc_model(model, "model", _OWNER)
        nu_ = as_int(nu, "nu", owner=_OWNER, minimum=1)
        nx = int(model.n_outputs)
        if int(model.n_inputs) != nx + nu_:
            raise DimensionError(f"The 'model' of {_OWNER} must take [x; u] (n_inputs = nx + nu = {nx + nu_}); "
                                 f"got n_inputs={model.n_inputs} with n_outputs={nx}.")
        N = as_int(horizon, "horizon", owner=_OWNER, minimum=1)
        weights, constraints = checked_design(weights, constraints, _OWNER)
        if weights.y is not None or weights.du is not None:
            raise InvalidParameterError(f"{_OWNER} takes Weights(x=, u=, terminal=) only (full state, no du).")
        if isinstance(weights.terminal, str):
            raise InvalidParameterError(f"Weights.terminal of {_OWNER} must be a matrix (got {weights.terminal!r}).")

        def weight(value: Any, name: str, size: int) -> FloatArray:
            return np.zeros((size, size)) if value is None else as_weight(value, f"Weights.{name}", size=size)

        Q, R, P = weight(weights.x, "x", nx), weight(weights.u, "u", nu_), weight(weights.terminal, "terminal", nx)
        resolved = constraints.resolve({"u": nu_, "du": nu_, "y": nx, "x": nx}, _OWNER)
        if np.isfinite(np.concatenate(resolved.bounds["du"])).any() or np.isfinite(
                np.concatenate(resolved.bounds["y"])).any() or resolved.soft:
            raise InvalidParameterError(f"{_OWNER} takes Constraints(x=, u=, terminal_set=) only.")
        if isinstance(constraints.terminal_set, str):
            raise InvalidParameterError(f"Constraints.terminal_set of {_OWNER} must be a Polytope.")
        Gx, gx = _polytope_rows(resolved.polytopes.get("x"), *resolved.bounds["x"])
        Gu, gu = _polytope_rows(resolved.polytopes.get("u"), *resolved.bounds["u"])
        Xt = resolved.terminal_set
        Gt, gt = (np.zeros((0, nx)), np.zeros(0)) if Xt is None else (Xt.A, Xt.b)
        K = np.zeros((nu_, nx)) if gain is None else as_matrix(gain, "gain", owner=_OWNER, shape=(nu_, nx),
                                                               labels=("nu", "nx"))
        shape = as_choice(tube, "tube", owner=_OWNER, choices=("box", "simplex"))
        T = np.eye(nx) if transform is None else as_matrix(transform, "transform", owner=_OWNER, shape=(nx, nx),
                                                           labels=("nx", "nx"))
        if abs(np.linalg.det(T)) < 1e-12:
            raise InvalidParameterError(f"The 'transform' of {_OWNER} must be invertible.")
        geo = make_geometry(shape, nx)
        C = geo.E @ T  # facet directions in x
        if disturbance is not None:
            if not isinstance(disturbance, Polytope) or disturbance.dim != nx or not disturbance.is_bounded():
                raise InvalidParameterError(f"The 'disturbance' of {_OWNER} must be a bounded Polytope in R^{nx}; "
                                            f"got {describe(disturbance)}.")
            w_bar = np.asarray(disturbance.support(C), dtype=np.float64).reshape(-1)
        else:
            w_bar = np.zeros(C.shape[0])
        if parametric:
            if not isinstance(parameter_set, Polytope) or parameter_set.dim != model.n_params:
                raise InvalidParameterError(f"A ParametricDC model needs parameter_set, a Polytope in "
                                            f"R^{model.n_params}; got {describe(parameter_set)}.")
        elif parameter_set is not None or estimator is not None:
            raise InvalidParameterError(f"parameter_set and estimator of {_OWNER} need a ParametricDC model.")
        if estimator is not None:
            if getattr(estimator, "n_params", None) != model.n_params or getattr(estimator, "ny", None) != nx:
                raise InvalidParameterError(f"The 'estimator' of {_OWNER} must be a SetMembershipEstimator with "
                                            f"n_params={model.n_params} and ny={nx}; got {describe(estimator)}.")
        lin = {} if linear_cost is None else dict(linear_cost)
        unknown = set(lin) - {"x", "u", "terminal"}
        if unknown:
            raise InvalidParameterError(f"linear_cost of {_OWNER} takes keys 'x', 'u', 'terminal'; got {sorted(unknown)}.")
        q = as_vector(lin.get("x", 0.0), "linear_cost['x']", owner=_OWNER, size=nx)
        r = as_vector(lin.get("u", 0.0), "linear_cost['u']", owner=_OWNER, size=nu_)
        qN = as_vector(lin.get("terminal", 0.0), "linear_cost['terminal']", owner=_OWNER, size=nx)
        xr = np.zeros(nx) if x_ref is None else as_vector(x_ref, "x_ref", owner=_OWNER, size=nx)
        ur = np.zeros(nu_) if u_ref is None else as_vector(u_ref, "u_ref", owner=_OWNER, size=nu_)
        if initial_inputs is None:
            seed = np.tile(ur, (N, 1))
        else:
            arr = np.asarray(initial_inputs, dtype=np.float64)
            seed = (np.tile(as_vector(arr, "initial_inputs", owner=_OWNER, size=nu_), (N, 1)) if arr.ndim <= 1 else
                    as_matrix(arr, "initial_inputs", owner=_OWNER, shape=(N, nu_), labels=("N", "nu")))
        data = TubeData(geo, np.asarray(np.linalg.inv(T), dtype=np.float64), C, K, nx, nu_, N, Gx, gx, Gu, gu, Gt, gt, _cholesky_factor(Q),
                        _cholesky_factor(R), _cholesky_factor(P), q, r, qN, xr, ur, w_bar)
        self._set(
            model=model, horizon=N, K=K, tube=shape, T=T, disturbance=disturbance, parameter_set=parameter_set,
            estimator=estimator, x_ref=xr, u_ref=ur,
            max_iterations=as_int(max_iterations, "max_iterations", owner=_OWNER, minimum=1),
            tolerance=as_float(tolerance, "tolerance", owner=_OWNER, minimum=0.0),
            max_rounds=as_int(max_rounds, "max_rounds", owner=_OWNER, minimum=1),
            cut_tolerance=as_float(cut_tolerance, "cut_tolerance", owner=_OWNER, minimum=0.0),
            solver=as_choice(solver, "solver", owner=_OWNER, choices=("highs", "clarabel")),
            _dt=as_float(dt, "dt", owner=_OWNER, minimum=0.0, strict=True), Qx=Q, Ru=R, P=P, _data=data,
            _bounds={"x": resolved.bounds["x"], "u": resolved.bounds["u"]},
            _polytopes={k: P_ for k, P_ in resolved.polytopes.items() if k in ("x", "u")}, _terminal=Xt,
            _seed_inputs=seed)

    # -- views and the protocol ----------------------------------------------------------------------
    nx = property(lambda self: int(self._data.nx), doc="Number of states (the model's n_outputs).")
    nu = property(lambda self: int(self._data.nu), doc="Number of inputs.")
    ny = property(lambda self: int(self._data.nx), doc="Number of outputs: the state is measured (ny = nx).")
    nv = property(lambda self: 0, doc="Measured disturbances: none.")
    dt = property(lambda self: self._dt, doc="Sample time (for simulate).")

    @property
    def bounds(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Box bounds as given, ``{"x", "u"} -> (lo, hi)``."""
        return {k: (lo.copy(), hi.copy()) for k, (lo, hi) in self._bounds.items()}

    terminal_set: Polytope | None = view("_terminal", "X_T, or None.")

    def cost_terms(self) -> None:
        """None: the tube cost (the worst stage cost over each cross-section's vertices, plus linear terms) is
        not of DESIGN.md's forms, so no closed-loop cost is computed with its weights."""
        return None

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """X and U as given ("hard": the closed loop is judged against them), and the constraints the tube
        satisfies ("tightened"): every state of each cross-section in X, every input ``K x + v_k`` in U, the
        last cross-section in X_T. The sets are those given (``nominal`` too): the tube, computed online, is
        what tightens the nominal plan."""
        data, specs = self._data, []
        for signal, G, g in (("x", data.Gx, data.gx), ("u", data.Gu, data.gu)):
            lo, hi = self._bounds[signal]
            lo, hi = frozen_copy(lo), frozen_copy(hi)
            if np.isfinite(lo).any() or np.isfinite(hi).any():
                specs.append(ConstraintSpec(signal, "hard", lo, hi))
            if signal in self._polytopes:
                specs.append(ConstraintSpec(signal, "hard", set=self._polytopes[signal]))
            if G.shape[0]:
                whole = Polytope(G, g)
                specs.append(ConstraintSpec(signal, "tightened", lo, hi, set=whole, nominal=whole))
        if self._terminal is not None:
            specs.append(ConstraintSpec("x_N", "tightened", set=self._terminal, nominal=self._terminal))
        return tuple(specs)

    def _summary(self) -> str:
        geo = self._data.geometry
        return (f"nx={self.nx}, nu={self.nu}, horizon={self.horizon}, tube={self.tube!r} "
                f"({geo.V.shape[0]} vertices), robust={self.disturbance is not None}, "
                f"adaptive={self.estimator is not None}")

    def _new_memory(self) -> _Memory:
        return _Memory()

    # -- model helpers ------------------------------------------------------------------------------------
    def _branches(self, Theta: Polytope | None) -> tuple[list[Any], Any]:
        """The DC models the tube must cover and the nominal one (parameter-set vertices and its centre)."""
        if Theta is None:
            return [self.model], self.model
        verts = Theta.vertices()
        centre, _ = Theta.chebyshev_center()
        return [self.model.at(t) for t in verts], self.model.at(centre)

    def _rollout(self, nominal: Any, x0: FloatArray, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        N, K = self.horizon, self.K
        X = np.empty((N + 1, self.nx))
        U = np.empty((N, self.nu))
        X[0] = x0
        for k in range(N):
            U[k] = K @ X[k] + v[k]
            g, h, _, _ = model_parts(nominal, np.concatenate([X[k], U[k]])[None, :])
            X[k + 1] = (g - h)[0]
        return X, U

    def _parameter_set(self, x: FloatArray) -> Polytope | None:
        """Theta_t: update the estimator with the last transition (x_{t-1}, u_{t-1}) -> x_t."""
        if self.parameter_set is None:
            return None
        mem = self._memory
        if self.estimator is None:
            return self.parameter_set
        if mem.sme is None:
            mem.sme = self.estimator.initial_state()
        if mem.last is not None:
            z = np.concatenate(mem.last)
            phi = self.model.regressor(z)
            g, h, _, _ = model_parts(self.model.nominal, z[None, :])
            try:
                mem.sme = self.estimator.update(mem.sme, phi, x - (g - h)[0])
            except InfeasibleError as exc:  # the data contradict the model: keep the set, say so
                warnings.warn(f"{_OWNER}: the set-membership update was skipped ({exc}); was the previous move "
                              "applied, and does W bound the model error?", RecedeWarning, stacklevel=4)
        return mem.sme.parameter_set & self.parameter_set

    # -- per-step path --------------------------------------------------------------------------------------
    def _check(self, x: Any, owner: str, r: Any, v: Any) -> FloatArray:
        if r is not None or v is not None:
            raise InvalidParameterError(f"{owner} takes no reference or measured disturbance; r and v must be None.")
        xa = np.asarray(x, dtype=np.float64)
        if xa.shape != (self.nx,):
            raise DimensionError(f"x of {owner} must have shape ({self.nx},); got {np.shape(x)}.")
        if not np.isfinite(xa).all():
            raise InvalidParameterError(f"x of {owner} must be finite; got {describe(xa)}.")
        return xa

    def solve_tube(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> DCTubeResult:
        """Solve at state x and return the tube, the per-iteration costs and statuses with the Solution.

        Parameters
        ----------
        x : array_like (nx,)
            The measured state.
        r, v : None
            Not used; must be None.
        u_prev : array_like, optional
            Accepted and ignored.

        Returns
        -------
        DCTubeResult
            The Solution ``solve`` would return (the failure policy applied), with the tube.
        """
        owner = f"{_OWNER}.solve_tube"
        if unknown:
            reject_unknown_keywords(owner, unknown, _ARGUMENTS)
        step = self._policy.settle(self, self._solve(self._check(x, owner, r, v)), u_prev)
        tube: _Tube = step.context
        return DCTubeResult(self._solution(step), tube.lower, tube.upper, tube.vertices, tube.parameters, tube.costs,
                            tube.statuses, tube.cuts, tube.rounds, tube.violation, tube.parameter_set,
                            tube.phase_one, (self.T, self._data.geometry))

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        return self._solve(self._check(x, f"{_OWNER}.solve" if detail else f"{_OWNER}.__call__", r, v))

    def _seed(self, nominal: Any, x0: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Seed moves v (N, nu) and linearisation points (N, nx + nu): the shifted last plan or the initial."""
        mem, K, N = self._memory, self.K, self.horizon
        if mem.plan is not None and mem.X is not None:
            Xs = np.vstack([mem.X[1:], np.zeros((1, self.nx))])
            vs = np.vstack([mem.plan[1:], np.zeros((1, self.nu))])
            u_last = K @ Xs[N - 1]
            g, h, _, _ = model_parts(nominal, np.concatenate([Xs[N - 1], u_last])[None, :])
            Xs[N] = (g - h)[0]
            Us = Xs[:N] @ K.T + vs
            return vs, np.hstack([Xs[:N], Us]), Xs
        vs = self._seed_inputs - x0 @ K.T  # u_0 = seed; later moves hold v with feedback
        X, U = self._rollout(nominal, x0, vs)
        return vs, np.hstack([X[:N], U]), X

    def _phase_one(self, xt: FloatArray, branches: list[Any], nominal: Any, v_seed: FloatArray,
                   P_seed: FloatArray) -> tuple[FloatArray, FloatArray]:
        """A seed for the first solve: successive linearisation of the nominal problem (one cutting-plane
        round is the linearised, LTV problem) until the convexified problem at the seed is feasible."""
        N = self.horizon
        for _ in range(self.max_iterations):
            lin, _ = solve_convexified(self._data, branches, xt, P_seed, cut_tolerance=self.cut_tolerance,
                                       max_rounds=1, solver=self.solver)
            if lin.status is not Status.OPTIMAL and lin.status is not Status.INACCURATE:
                break  # (one cutting-plane round is INACCURATE when it adds cuts: that is the LTV step)
            X, U = self._rollout(nominal, xt, lin.v)
            change = float(np.abs(lin.v - v_seed).max())
            v_seed, P_seed = lin.v, np.hstack([X[:N], U])
            if change < 1e-6 * (1.0 + float(np.abs(v_seed).max())):
                break
        return v_seed, P_seed

    def _solve(self, xt: FloatArray) -> Step:
        """Successive convexification at xt; the plan and the estimator's transition are remembered when a
        feasible tube was found (OPTIMAL, or INACCURATE when the cost did not settle)."""
        start = time.perf_counter()
        data, N = self._data, self.horizon
        Theta = self._parameter_set(xt)
        branches, nominal = self._branches(Theta)
        v_seed, P_seed, X_seed = self._seed(nominal, xt)
        costs: list[float] = []
        statuses: list[Status] = []
        cuts = rounds = 0
        best: tuple[FloatArray, Any, list[FloatArray], list[FloatArray], FloatArray] | None = None
        nominal_case = len(branches) == 1 and not np.any(data.w_bar)
        message = ""
        tried_phase_one = self._memory.plan is not None
        phase_one = False
        converged = False  # the cost settled to `tolerance` (otherwise the best tube so far is INACCURATE)
        it = -1
        while it + 1 < self.max_iterations:
            it += 1
            res, lin = solve_convexified(data, branches, xt, P_seed, cut_tolerance=self.cut_tolerance,
                                         max_rounds=self.max_rounds, solver=self.solver)
            statuses.append(res.status)
            cuts += res.cuts
            rounds += res.rounds
            usable = res.status is Status.OPTIMAL or res.status is Status.INACCURATE  # the tube is checked below
            if not usable and not tried_phase_one:
                # the initial seed was not feasible: find one by successive linearisation, start again
                tried_phase_one, phase_one, it = True, True, -1
                statuses.clear()
                v_seed, P_seed = self._phase_one(xt, branches, nominal, v_seed, P_seed)
                continue
            if not usable:
                message = res.message
                break
            candidates = [res.v]
            if nominal_case and it == 0 and np.allclose(P_seed[0, :self.nx], xt, atol=1e-12, rtol=0.0):
                candidates.append(v_seed)  # the degenerate tube along the seed is feasible here
            elif best is not None:
                candidates.append(best[0])
            scored = []
            for vv in candidates:
                theta, verts, inputs = minimal_tube(data, branches, lin, xt, vv)
                viol = tube_violation(data, verts, inputs)
                scored.append((tube_cost(data, verts, inputs) + (np.inf if viol > 1e-6 else 0.0), vv, theta,
                               verts, inputs, viol))
            scored.sort(key=lambda s: s[0])
            J, vv, theta, verts, inputs, viol = scored[0]
            if not np.isfinite(J):
                statuses[-1] = Status.INFEASIBLE
                message = f"the convexified tube violates the constraints by {min(s[5] for s in scored):.3g}"
                break
            prev = costs[-1] if costs else np.inf
            costs.append(J)
            best = (vv, theta, verts, inputs, np.array([viol]))
            X_new, U_new = self._rollout(nominal, xt, vv)
            v_seed, P_seed = vv, np.hstack([X_new[:N], U_new])
            if prev - J < self.tolerance * (1.0 + abs(J)):
                converged = True
                break
        elapsed = time.perf_counter() - start
        mem = self._memory
        if best is None:
            return self._failure(xt, Theta, statuses, cuts, rounds, elapsed, message, phase_one)
        vv, theta, verts, inputs, viol_arr = best
        X, U = self._rollout(nominal, xt, vv)
        mem.plan, mem.X, mem.age = vv.copy(), X.copy(), 0
        mem.last = (xt.copy(), U[0].copy())
        note = f"{len(costs)} convexification(s), {cuts} cuts"
        if converged:
            status = Status.OPTIMAL
        else:
            status = Status.INACCURATE
            note += (f"; the cost did not settle to tolerance {self.tolerance:g} in {self.max_iterations} "
                     f"convexification(s)" if not message else f"; stopped early ({message})")
            note += "; the tube is feasible (checked by its forward pass)"
        lower = np.array([v_.min(axis=0) for v_ in verts])
        upper = np.array([v_.max(axis=0) for v_ in verts])
        tube = _Tube(xt, lower, upper, tuple(verts), theta, tuple(costs), tuple(statuses), cuts, rounds,
                     float(viol_arr[0]), Theta, phase_one)
        for arr in (U, X):
            arr.flags.writeable = False
        return Step(status, U[0].copy(), U, mem.plan, tube, note, len(statuses), elapsed, costs[-1], (), 0.0,
                    _states(X))

    def _failure(self, xt: FloatArray, Theta: Any, statuses: list[Status], cuts: int, rounds: int, elapsed: float,
                 message: str, phase_one: bool) -> Step:
        N = self.horizon
        nan_rows = np.full((N + 1, self.nx), np.nan)
        tube = _Tube(xt, nan_rows, nan_rows, (), np.full((N + 1, self._data.geometry.p), np.nan), (),
                     tuple(statuses), cuts, rounds, _NAN, Theta, phase_one)
        status = statuses[-1] if statuses else Status.NUMERICAL_ERROR
        return Step(status, None, None, None, tube, message, len(statuses), elapsed)

    def _fallback(self, failed: Step, u_prev: Any) -> Step:
        """An INACCURATE tube is feasible: it is reported as it is (``ctrl(x)`` raises). After a failed solve, the
        next move of the last plan with its feedback, ``u = K x + v_age``; without a plan, the failure."""
        mem = self._memory
        if failed.status is Status.INACCURATE:
            mem.age = 0  # its plan is the one to shift from
            return failed
        if mem.plan is None or mem.X is None:
            return failed
        N, nu, nx = self.horizon, self.nu, self.nx
        shift = min(mem.age, N - 1)
        vs = np.vstack([mem.plan[shift:], np.zeros((shift, nu))])
        xt = failed.context.x
        X = np.full((N + 1, nx), np.nan)
        X[0] = xt
        u = self.K @ xt + vs[0]
        U = np.repeat(u[None, :], N, axis=0)
        mem.last = (xt.copy(), u.copy())
        for arr in (U, X):
            arr.flags.writeable = False
        return Step(Status.FALLBACK, u, U, None, failed.context,
                    f"{failed.message}; applied move {mem.age} of the last plan with its feedback", failed.iterations,
                    failed.solve_time, _NAN, (), 0.0, _states(X), failed.status)


def _states(X: FloatArray) -> Any:
    """The predictions of a plan: the states X, which are also the outputs (ny = nx)."""
    return lambda what: X
