"""HybridMPC: MPC of an MLD (or PWA) system as one MIQP (quadratic cost) or MILP (1/inf-norm cost).

The decision vector stacks ``v_k = (u_k, delta_k, z_k)`` for k = 0..N-1 (then, for the norm costs, the
epigraph slacks). States are eliminated (condensed): ``x_k = A^k x_0 + sum_j A^(k-1-j) [B1 B2 B3] v_j``.
Everything but three vectors (the cost's linear term and the two row-bound vectors, affine in
``theta = (x_0, r_1..r_N)``) is built once; a solve updates them and calls the persistent solver, with
the previous plan's binaries shifted one step (the last one repeated) as the incumbent.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, Controller, CostTerms, Solution, Step
from ..._validate import as_int, as_weight, describe
from ...errors import DimensionError, InvalidParameterError
from ...qp import MIQP, MIQPSolver, Status
from ...systems import MLDSystem, PWASystem
from .._constraints import Constraints, ResolvedConstraints
from .._design import checked_design
from .._epigraph import EpigraphBuilder
from .._parameters import fill_preview
from .._weights import Weights
from ._constraint_specs import resolved_specs

FloatArray = NDArray[np.float64]

__all__ = ["HybridMPC", "HybridSolution"]

_OWNER = "HybridMPC"
_NAN = float("nan")


@dataclass(frozen=True, eq=False)
class HybridSolution(Solution):
    """A :class:`Solution` of :class:`HybridMPC`, with the planned discrete decisions.

    Attributes
    ----------
    delta : ndarray (N, n_delta)
        Planned binaries delta_0..delta_{N-1} (NaN unless usable).
    modes : tuple of int
        The mode of each stage (``MLDSystem.mode_of``: the PWA mode index for a translated PWA system); -1
        where unknown.
    nodes : int
        Branch-and-bound nodes of the solve.
    """

    __slots__ = ("delta", "modes", "nodes")
    delta: FloatArray
    modes: tuple[int, ...]
    nodes: int


class _Rows:
    """Collects rows ``wl + Sl theta <= G v <= wu + Su theta``."""

    def __init__(self, nv: int, nth: int) -> None:
        self.nv, self.nth = nv, nth
        self.G: list[FloatArray] = []
        self.lo: list[tuple[FloatArray, FloatArray]] = []
        self.hi: list[tuple[FloatArray, FloatArray]] = []

    def add(self, G: FloatArray, lo: FloatArray, Slo: FloatArray, hi: FloatArray, Shi: FloatArray) -> None:
        keep = np.isfinite(lo) | np.isfinite(hi)
        if keep.any():
            self.G.append(G[keep])
            self.lo.append((lo[keep], Slo[keep]))
            self.hi.append((hi[keep], Shi[keep]))

    def upper(self, G: FloatArray, hi: FloatArray, Shi: FloatArray) -> None:
        m = G.shape[0]
        self.add(G, np.full(m, -np.inf), np.zeros((m, self.nth)), hi, Shi)

    def finish(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        if not self.G:
            z = np.zeros((0, self.nth))
            return np.zeros((0, self.nv)), np.zeros(0), z, np.zeros(0), z
        G = np.vstack(self.G)
        return (G, np.concatenate([a for a, _ in self.lo]), np.vstack([b for _, b in self.lo]),
                np.concatenate([a for a, _ in self.hi]), np.vstack([b for _, b in self.hi]))


def _merge_pairs(G: FloatArray, lo: FloatArray, Slo: FloatArray, hi: FloatArray, Shi: FloatArray) -> tuple[Any, ...]:
    """Merge one-sided rows that are exact negatives of each other (``a v <= b`` and ``-a v <= -b``, the way
    inequalities carry an equality) into one two-sided row, so the solvers see an equality."""
    one_sided = ~np.isfinite(lo)
    seen: dict[bytes, int] = {}
    drop = np.zeros(G.shape[0], dtype=bool)
    for i in np.flatnonzero(one_sided):
        key = np.concatenate([G[i], Shi[i], [hi[i]]])
        twin = seen.get((-key + 0.0).tobytes())
        if twin is not None and not drop[twin]:
            lo[twin], Slo[twin] = -hi[i], -Shi[i]
            drop[i] = True
        else:
            seen[(key + 0.0).tobytes()] = int(i)
    keep = ~drop
    return G[keep], lo[keep], Slo[keep], hi[keep], Shi[keep]


class HybridMPC(Controller):
    """MPC of a hybrid system (MLD, or PWA translated by big-M) as a MIQP or a MILP.

    Parameters
    ----------
    model : MLDSystem or PWASystem
        Prediction model. A PWASystem is translated by ``model.to_mld(domain)``.
    horizon : int
        Prediction horizon N >= 1.
    weights : Weights, optional
        ``x`` (Qx on x_k, k = 1..N), ``y`` (Qy on y_k - r_k, k = 1..N), ``u`` (Ru on u_k, k = 0..N-1) and
        ``terminal`` (a matrix P on x_N). With ``norm=2`` they are the matrices of the quadratic forms; with
        ``norm=1`` or ``"inf"`` they act inside the norm, ``||W e||_p``, as in :class:`LPMPC`.
        ``du`` and ``terminal="lqr"`` are not supported.
    constraints : Constraints, optional
        Bounds or polytopes on ``u`` (k = 0..N-1), ``x`` and ``y`` (k = 1..N), and a Polytope ``terminal_set``
        for x_N. ``du`` and ``soft`` are not supported.
    norm : {2, 1, "inf"}, default 2
        2: quadratic cost, a MIQP; 1 or "inf": a MILP (HiGHS).
    domain : Polytope or (X, U), optional
        For a PWASystem, the bounded domain of ``(x, u)`` of the big-M translation; default the box
        of the ``x`` and ``u`` constraints (which must then be bounded).
    solver : {"daqp", "bnb", "highs"}, optional
        MIQP: "daqp" (DAQP's branch-and-bound, the default) or "bnb" (ours, which uses the warm start);
        MILP: "highs" (the default and only choice).
    on_failure : {"raise", "fallback"}
        What ``ctrl(x)`` does when a solve fails: raise, or apply the next move of the last optimal plan.
    warm_start : bool, default True
        Pass the previous plan's binaries, shifted one step, as the incumbent ("bnb" and "highs").
    solver_options : mapping, optional
        Options of the solver (see :class:`recede.qp.MIQPSolver`).

    Notes
    -----
    .. math::

        \\min \\sum_{k=1}^{N} \\|x_k\\|_{Q_x} + \\|y_k - r_k\\|_{Q_y} + \\sum_{k=0}^{N-1} \\|u_k\\|_{R_u}
        + \\|x_N\\|_P

    subject to the MLD dynamics and inequalities at k = 0..N-1 (they include a PWA model's domain, so
    ``(x_0, u_0)`` must lie in it), binary ``delta_k``, and the constraints above. ``solve`` returns a
    :class:`HybridSolution` (a Solution with ``delta``, ``modes`` and ``nodes``).
    """

    __slots__ = ("model", "mld", "horizon", "norm", "solver", "warm_start", "problem", "_solver", "_f0", "_F", "_wl",
                 "_Sl", "_wu", "_Su", "_Sx", "_Tx", "_Yq", "_n_stage", "_nth", "_ny_r", "_resolved", "_weights",
                 "_n_dec", "_binary")
    solution_type: ClassVar[type[Solution]] = HybridSolution
    model: Any
    mld: MLDSystem
    horizon: int
    norm: int | str
    solver: str
    warm_start: bool
    problem: MIQP
    _solver: MIQPSolver
    _f0: FloatArray
    _F: FloatArray
    _wl: FloatArray
    _Sl: FloatArray
    _wu: FloatArray
    _Su: FloatArray
    _Sx: FloatArray
    _Tx: FloatArray
    _Yq: FloatArray
    _n_stage: int
    _nth: int
    _ny_r: int
    _resolved: ResolvedConstraints
    _weights: dict[str, FloatArray]
    _n_dec: int
    _binary: NDArray[np.intp]

    def __init__(self, model: Any, horizon: int, *, weights: Weights | None = None,
                 constraints: Constraints | None = None, norm: int | str = 2, domain: Any = None,
                 solver: str | None = None, on_failure: str = "raise", warm_start: bool = True,
                 solver_options: Mapping[str, Any] | None = None) -> None:
        N = as_int(horizon, "horizon", owner=_OWNER, minimum=1)
        if isinstance(norm, bool) or norm not in (2, 1, "inf", np.inf):
            raise InvalidParameterError(f"The 'norm' parameter of {_OWNER} must be 2, 1 or 'inf'; got {describe(norm)}.")
        p: int | str = "inf" if norm in ("inf", np.inf) else int(norm)
        if not isinstance(warm_start, (bool, np.bool_)):
            raise InvalidParameterError(f"The 'warm_start' parameter of {_OWNER} must be a bool; got {describe(warm_start)}.")
        weights, constraints = checked_design(weights, constraints, _OWNER)
        if weights.du is not None:
            raise InvalidParameterError(f"Weights.du is not supported by {_OWNER} (no input-increment terms); "
                                        "weight u instead.")
        if isinstance(weights.terminal, str):
            raise InvalidParameterError(f"Weights.terminal='lqr' has no meaning for a hybrid model in {_OWNER}; "
                                        "pass a matrix P.")
        if constraints.du is not None or constraints.soft:
            raise InvalidParameterError(f"Constraints.du and Constraints.soft are not supported by {_OWNER}.")
        if isinstance(constraints.terminal_set, str):
            raise InvalidParameterError(f"Constraints.terminal_set='mpi' is a linear-MPC construction; {_OWNER} "
                                        "takes a Polytope.")
        if isinstance(model, PWASystem):
            resolved0 = constraints.resolve({"u": model.nu, "du": model.nu, "y": model.ny, "x": model.nx}, _OWNER)
            if domain is None:
                (xl, xh), (ul, uh) = resolved0.bounds["x"], resolved0.bounds["u"]
                if not (np.isfinite([xl, xh]).all() and np.isfinite([ul, uh]).all()):
                    raise InvalidParameterError(
                        f"The 'constraints' of {_OWNER} must bound every state and input (Constraints(x=(lo, hi), "
                        "u=(lo, hi)), finite) to translate a PWASystem, or pass domain=(X, U); got x in "
                        f"[{xl.tolist()}, {xh.tolist()}], u in [{ul.tolist()}, {uh.tolist()}].")
                domain_ = ((xl, xh), (ul, uh))
            else:
                domain_ = domain
            mld = model.to_mld(domain_)
        elif isinstance(model, MLDSystem):
            if domain is not None:
                raise InvalidParameterError(f"The 'domain' parameter of {_OWNER} is for a PWASystem; an MLDSystem "
                                            "carries its domain in its inequalities.")
            mld = model
        else:
            raise InvalidParameterError(
                f"The 'model' parameter of {_OWNER} must be an MLDSystem or a PWASystem; got {describe(model)}.")
        nx, nu, ny = mld.nx, mld.nu, mld.ny
        res = constraints.resolve({"u": nu, "du": nu, "y": ny, "x": nx}, _OWNER)

        def weight(value: Any, name: str, size: int, label: str) -> FloatArray | None:
            return None if value is None else as_weight(value, f"Weights.{name}", size=size, label=label)

        Qx, Qy = weight(weights.x, "x", nx, "nx"), weight(weights.y, "y", ny, "ny")
        Ru, P = weight(weights.u, "u", nu, "nu"), weight(weights.terminal, "terminal", nx, "nx")
        nd, nzv = mld.n_delta, mld.n_z
        ns = nu + nd + nzv
        nV = N * ns
        ny_r = ny if Qy is not None else 0
        nth = nx + N * ny_r
        # prediction x_k = Sx[k] V + Tx[k] theta, k = 0..N
        Bv = np.hstack([mld.B1, mld.B2, mld.B3])
        Sx = np.zeros((N + 1, nx, nV))
        Tx = np.zeros((N + 1, nx, nth))
        Tx[0, :, :nx] = np.eye(nx)
        for k in range(N):
            Sx[k + 1] = mld.A @ Sx[k]
            Sx[k + 1][:, k * ns:(k + 1) * ns] += Bv
            Tx[k + 1] = mld.A @ Tx[k]

        def sel(k: int, start: int, size: int) -> FloatArray:
            S = np.zeros((size, nV))
            S[:, k * ns + start: k * ns + start + size] = np.eye(size)
            return S

        rows = _Rows(nV, nth)
        zero_th = np.zeros((mld.n_rows, nth))
        for k in range(N):
            # E2 d + E3 z - E1 u - E4 x_k <= E5
            G = (mld.E2 @ sel(k, nu, nd) + mld.E3 @ sel(k, nu + nd, nzv) - mld.E1 @ sel(k, 0, nu)
                 - mld.E4 @ Sx[k])
            rows.upper(G, mld.E5.copy(), zero_th + mld.E4 @ Tx[k])
        lb, ub = np.full(nV, -np.inf), np.full(nV, np.inf)
        ulo, uhi = res.bounds["u"]
        for k in range(N):
            lb[k * ns: k * ns + nu], ub[k * ns: k * ns + nu] = ulo, uhi
            if "u" in res.polytopes:
                Pu = res.polytopes["u"]
                rows.upper(Pu.A @ sel(k, 0, nu), Pu.b.copy(), np.zeros((Pu.A.shape[0], nth)))
        for k in range(1, N + 1):
            for key, Cm in (("x", np.eye(nx)), ("y", mld.C)):
                lo, hi = res.bounds[key]
                rows.add(Cm @ Sx[k], lo.copy(), -Cm @ Tx[k], hi.copy(), -Cm @ Tx[k])
                if key in res.polytopes:
                    Pk = res.polytopes[key]
                    rows.upper(Pk.A @ Cm @ Sx[k], Pk.b.copy(), -Pk.A @ Cm @ Tx[k])
        if res.terminal_set is not None:
            Xf = res.terminal_set
            rows.upper(Xf.A @ Sx[N], Xf.b.copy(), -Xf.A @ Tx[N])
        G, wl, Sl, wu, Su = _merge_pairs(*rows.finish())
        binary = np.array([k * ns + nu + j for k in range(N) for j in range(nd)], dtype=np.intp)

        # cost terms ||W (S V + T theta)||: (S, T, W) per stage
        terms: list[tuple[FloatArray, FloatArray, FloatArray]] = []
        for k in range(1, N + 1):
            if Qx is not None:
                terms.append((Sx[k], Tx[k], Qx))
            if Qy is not None:
                Tr = mld.C @ Tx[k]
                Tr[:, nx + (k - 1) * ny: nx + k * ny] -= np.eye(ny)
                terms.append((mld.C @ Sx[k], Tr, Qy))
        if Ru is not None:
            for k in range(N):
                terms.append((sel(k, 0, nu), np.zeros((nu, nth)), Ru))
        if P is not None:
            terms.append((Sx[N], Tx[N], P))
        if p == 2:
            H = np.zeros((nV, nV))
            F = np.zeros((nth, nV))
            Yq = np.zeros((nth, nth))
            for S, T, W in terms:
                H += 2.0 * S.T @ W @ S
                F += 2.0 * T.T @ W @ S
                Yq += T.T @ W @ T
            n_dec = nV
            f0 = np.zeros(nV)
            if np.any(H) or solver not in (None, "highs"):
                problem = MIQP(0.5 * (H + H.T), f0, G, wl, wu, lb, ub, binary=binary)
                solver_ = solver if solver is not None else "daqp"
            else:  # no cost term depends on the decisions: a feasibility MILP
                problem = MIQP(None, f0, G, wl, wu, lb, ub, binary=binary)
                solver_ = "highs"
        else:
            eb = EpigraphBuilder(nV, nth)
            for S, T, W in terms:
                eb.norm(S, T, np.zeros(S.shape[0]), W, p)
            Ge, b0, Bth = eb.finish()
            n_dec = Ge.shape[1]
            pad = n_dec - nV
            G = np.vstack([np.hstack([G, np.zeros((G.shape[0], pad))]), Ge])
            wl = np.concatenate([wl, np.full(Ge.shape[0], -np.inf)])
            Sl = np.vstack([Sl, np.zeros((Ge.shape[0], nth))])
            wu, Su = np.concatenate([wu, b0]), np.vstack([Su, Bth])
            lb = np.concatenate([lb, np.zeros(pad)])
            ub = np.concatenate([ub, np.full(pad, np.inf)])
            f0 = np.concatenate([np.zeros(nV), np.ones(pad)])
            F = np.zeros((nth, n_dec))
            Yq = np.zeros((nth, nth))
            problem = MIQP(None, f0, G, wl, wu, lb, ub, binary=binary)
            solver_ = solver if solver is not None else "highs"
        mi_solver = MIQPSolver(problem, solver_, solver_options)
        weights_ = {name: W for name, W in (("Qy", Qy), ("Qx", Qx), ("Ru", Ru), ("P", P)) if W is not None}
        self._set(model=model, mld=mld, horizon=N, norm=p, solver=solver_, warm_start=bool(warm_start),
                  problem=problem, _solver=mi_solver, _f0=f0, _F=F, _wl=wl, _Sl=Sl, _wu=wu, _Su=Su, _Sx=Sx, _Tx=Tx,
                  _Yq=Yq, _n_stage=ns, _nth=nth, _ny_r=ny_r, _resolved=res, _weights=weights_, _n_dec=n_dec,
                  _binary=binary)
        for W in weights_.values():
            W.flags.writeable = False

    nx = property(lambda self: int(self.mld.nx), doc="Number of states.")
    nu = property(lambda self: int(self.mld.nu), doc="Number of inputs.")
    ny = property(lambda self: int(self.mld.ny), doc="Number of outputs.")
    nv = property(lambda self: 0, doc="Measured disturbances: none.")
    dt = property(lambda self: float(self.mld.dt), doc="Sample time in seconds.")

    @property
    def bounds(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Resolved bounds ``{"u", "du", "y", "x"} -> (lo, hi)`` (infinite where absent)."""
        return {k: (lo.copy(), hi.copy()) for k, (lo, hi) in self._resolved.bounds.items()}

    def _theta(self, x: Any, r: Any, owner: str) -> FloatArray:
        nx, N = self.nx, self.horizon
        xa = np.asarray(x, dtype=np.float64)
        if xa.shape != (nx,):
            raise DimensionError(f"x of {owner} must have shape ({nx},); got {np.shape(x)}.")
        if not np.isfinite(xa).all():
            raise InvalidParameterError(f"x of {owner} must be finite; got {describe(xa)}.")
        theta = np.zeros(self._nth)
        theta[:nx] = xa
        if self._ny_r:
            fill_preview(theta[nx:].reshape(N, self._ny_r), r, "r", self._ny_r, "ny", _OWNER)
            if not np.isfinite(theta).all():
                raise InvalidParameterError(f"r of {owner} must be finite; got {describe(np.asarray(r))}.")
        elif r is not None:
            raise InvalidParameterError(f"r was given to {owner}, but the controller has no output weight "
                                        "(Weights(y=...)), so a reference would have no effect.")
        return theta

    def _incumbent(self) -> FloatArray | None:
        plan = self._memory.plan  # the decision vector of the last optimal solve
        if not self.warm_start or plan is None or self.solver == "daqp":
            return None
        d = plan[self._binary].reshape(self.horizon, -1)
        return np.vstack([d[1:], d[-1:]]).reshape(-1)

    def _run(self, theta: FloatArray) -> Any:
        f = self._f0 + theta @ self._F
        lower, upper = self._wl + self._Sl @ theta, self._wu + self._Su @ theta
        return self._solver.solve(f, lower, upper, incumbent=self._incumbent())

    def _plan(self, v: FloatArray, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        N, ns, nu, nd = self.horizon, self._n_stage, self.nu, self.mld.n_delta
        V = v[: N * ns]
        stages = V.reshape(N, ns)
        X = (self._Sx @ V + self._Tx @ theta).reshape(N + 1, self.nx)
        return stages[:, :nu].copy(), stages[:, nu: nu + nd].copy(), X

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """One MIQP/MILP solve; only an OPTIMAL one gives a point (the others report NaN, as the solver's
        incumbent is not certified)."""
        owner = f"{_OWNER}.solve"
        if v is not None:
            raise InvalidParameterError(f"v was given to {owner}, but the model has no measured disturbance.")
        theta = self._theta(x, r, owner)
        res = self._run(theta)
        iterations, solve_time, nodes = int(res.iterations), float(res.solve_time), int(res.nodes)
        if res.status is not Status.OPTIMAL:
            extra = self._decisions(np.full((self.horizon, self.mld.n_delta), np.nan), nodes)
            return Step(res.status, None, None, None, theta, res.message, iterations, solve_time, extra=extra)
        z = res.z.copy()
        U, delta, X = self._plan(z, theta)
        U.flags.writeable = False
        if not detail:
            return Step.brief(Status.OPTIMAL, U[0].copy(), U, z, theta, res.message)
        cost = float(res.objective + theta @ self._Yq @ theta)
        return Step(Status.OPTIMAL, U[0].copy(), U, z, theta, res.message, iterations, solve_time, cost, (), 0.0,
                    self._predictions(X), extra=self._decisions(delta, nodes))

    def _fallback(self, failed: Step, u_prev: Any) -> Step:
        """The next move of the last optimal plan (its binaries shifted with it), or u_prev held within the
        input bounds; X is the model's own rollout of the plan."""
        N, nu = self.horizon, self.nu
        memory = self._memory
        theta = failed.context
        if memory.plan is not None:
            U, delta, _ = self._plan(memory.plan, theta)
            shift = min(memory.age, N - 1)
            U = np.vstack([U[shift:], np.repeat(U[-1:], shift, axis=0)])
            delta = np.vstack([delta[shift:], np.repeat(delta[-1:], shift, axis=0)])
            note = f"{failed.message}; applied move {memory.age} of the plan made {memory.age} step(s) ago"
        else:
            lo, hi = self._resolved.bounds["u"]
            hold = np.zeros(nu) if u_prev is None else np.asarray(u_prev, dtype=np.float64).reshape(nu)
            U = np.repeat(np.clip(hold, lo, hi)[None, :], N, axis=0)
            delta = np.full((N, self.mld.n_delta), np.nan)
            note = f"{failed.message}; no earlier plan, so held u_prev projected onto the input bounds"
        U.flags.writeable = False
        X = self._rollout(theta[: self.nx], U)
        nodes = (failed.extra or {}).get("nodes", 0)
        return Step(Status.FALLBACK, U[0].copy(), U, None, theta, note, failed.iterations, failed.solve_time, _NAN,
                    (), 0.0, self._predictions(X), failed.status, self._decisions(delta, nodes))

    def _predictions(self, X: FloatArray) -> Any:
        """``what -> array``: the states X (N+1, nx) and the outputs C x_k."""
        Y = X @ self.mld.C.T
        for arr in (X, Y):
            arr.flags.writeable = False
        return lambda what: X if what == "X" else Y

    def _decisions(self, delta: FloatArray, nodes: int) -> dict[str, Any]:
        """The extra fields of a HybridSolution: the planned binaries, the modes they select, the B&B nodes."""
        modes = tuple(self.mld.mode_of(d) if np.isfinite(d).all() else -1 for d in delta)
        return {"delta": _frozen(delta), "modes": modes, "nodes": int(nodes)}

    def _rollout(self, x0: FloatArray, U: FloatArray) -> FloatArray:
        """States under U from the model itself (NaN from the first point outside its domain)."""
        X = np.full((self.horizon + 1, self.nx), np.nan)
        X[0] = x0
        for k in range(self.horizon):
            try:
                X[k + 1] = self.model.step(X[k], U[k])
            except (InvalidParameterError, DimensionError):
                break
        return X

    # -- the protocol ------------------------------------------------------------------------------
    def cost_terms(self) -> CostTerms:
        """The cost it optimises, which is DESIGN.md's form over the model's own x, u and y = C x (the binaries
        and auxiliaries carry no cost): Qx, Qy, Ru and the terminal P that are present, u_ref = x_ref = 0, no du
        term; "quadratic" for ``norm=2``, else the weights used inside the 1- or inf-norms (as LPMPC's)."""
        kind = "quadratic" if self.norm == 2 else "inf-norm" if self.norm == "inf" else "1-norm"
        weights = {name: W for name, W in self._weights.items() if np.any(W)}
        return CostTerms(kind, weights, _frozen(np.zeros(self.nu)), _frozen(np.zeros(self.nx)))

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """Bounds and polytopes on u, x, y and the terminal set (all hard); the MLD inequalities (a PWA
        model's domain among them) are the model's, not listed."""
        return resolved_specs(self._resolved)

    def _summary(self) -> str:
        p = self.problem
        kind = "MILP" if p.is_linear else "MIQP"
        return (f"nx={self.nx}, nu={self.nu}, ny={self.ny}, horizon={self.horizon}, norm={self.norm!r}, "
                f"solver={self.solver!r}, on_failure={self.on_failure!r}; {kind}: {p.n_variables} variables "
                f"({p.n_binary} binary), {p.n_constraints} rows")


def _frozen(value: FloatArray) -> FloatArray:
    value.flags.writeable = False
    return value
