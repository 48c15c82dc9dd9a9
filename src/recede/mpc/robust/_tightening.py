"""Robust MPC by stage-wise constraint tightening with disturbance reachable sets (the notes' sections 3-4).

RobustMPC                 "open-loop" robust MPC: nominal predictions, X tightened by the DRS E_k of A
ConstraintTighteningMPC   Chisci, Rossiter and Zappa (2001): X and U tightened by the DRS of A + B K
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, Controller
from ..._docstrings import shared_doc
from ..._validate import as_choice
from ...errors import RecedeWarning
from ...sets import (Polytope, control_invariant_set, disturbance_reachable_sets, maximal_invariant_set,
                     pre_set)
from ...systems import LinearSystem
from .._constraints import Constraints
from .._robust_core import (RobustCore, core_cost_terms, core_export, core_fallback,
                           core_feasible_set, core_step, core_summary, robust_views, tightened_spec)
from .._robust_design import (Check, RobustCertificate, RobustSetup, admissible, inclusion_check, invariance_check,
                      invariant_set, linear_image, nominal_expressions, nominal_qp, nonempty, resolve_robust, tighten)
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["RobustMPC", "ConstraintTighteningMPC"]


def _terminal_law(law: str, setup: RobustSetup, X_last: Polytope) -> str:
    """Resolve ``terminal_law="auto"``: control invariant in 2-D with a bounded X, feedback otherwise."""
    if law == "auto":
        return "control_invariant" if setup.model.nx <= 2 and X_last.is_bounded() else "feedback"
    return law


def _open_loop_terminal(setup: RobustSetup, X_last: Polytope, D: Any, law: str) -> Polytope:
    """RobustMPC's terminal set T (see its docstring): ``S - D`` with S the maximal robust control invariant set
    in X_last under D (law "control_invariant"), or the maximal RPI set of the K loop that the shifted plan
    needs (law "feedback")."""
    if law == "control_invariant":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RecedeWarning)  # an empty set is reported by the caller
            S = control_invariant_set(setup.model, X_last, setup.U, D)
        return tighten(S, D)
    K, A_K = setup.K, setup.A_K
    XN = tighten(X_last, D)  # X - E_N = (X - E_{N-1}) - A^{N-1} W
    KU = tighten(Polytope(setup.U.A @ K, setup.U.b), D)
    admissible = Polytope(np.vstack([XN.A, KU.A]), np.concatenate([XN.b, KU.b]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecedeWarning)
        return maximal_invariant_set(A_K, admissible, linear_image(D, A_K))


def _build(setup: RobustSetup, state_sets: list[Polytope], input_sets: list[Polytope], terminal: Polytope) -> Any:
    nx, nu = setup.B.shape
    N = setup.horizon
    nz = N * nu
    X = nominal_expressions(setup.A, setup.B, N, nz, 0, (np.zeros((nx, nz)), np.eye(nx)))
    # xbar_0 = x is measured: its row is a condition on x alone (kept: it is the k = 0 constraint)
    return nominal_qp(setup, nz, 0, X, state_sets, input_sets, terminal)


@shared_doc
class RobustMPC(Controller):
    """Robust "open-loop" MPC (the notes' section 3): nominal predictions with tightened constraints.

    With ``E_0 = {0}``, ``E_{k+1} = A E_k + W`` the disturbance reachable sets of the open-loop model, the QP
    over ``ubar_0..ubar_{N-1}`` (``xbar_0 = x``) is::

        min  sum_{k<N} xbar_k' Qt xbar_k + ubar_k' R ubar_k + xbar_N' (Qt + P) xbar_N
        s.t. xbar_k in X - E_k,  ubar_k in U  (k < N),   xbar_N in T

    and the move is ``u = ubar_0``. The notes' terminal constraint ``Xf - E_N`` does not by itself make the
    shifted plan feasible; T here is the set that does. With ``D = A^{N-1} W`` (what a disturbance now adds to
    the shifted ``xbar_{N-1}``) and S the maximal robust control invariant set of ``x+ = A x + B u + d``,
    ``d in D``, inside ``X - E_{N-1}`` with ``u in U``, ``T = S - D``: every shifted ``xbar_{N-1}`` lies in S,
    so some admissible move brings the new ``xbar_N`` back into T, and the problem is recursively feasible
    for every disturbance in W. S is computed by exact projections; with ``terminal_law="feedback"`` (the
    default beyond two states or for an unbounded X), T is the smaller set that works with the move
    ``K xbar_{N-1}``: the maximal RPI set of
    ``x+ = (A + B K) x + d``, ``d in (A + B K) D``, inside ``X - E_N`` and ``{x : K x in U - K D}``.
    For an unstable A the sets E_k grow with k and the feasible set shrinks quickly (it is empty for long
    horizons): that is the method's known weakness.

    Parameters
    ----------
    .. shared:: robust_common
    terminal_law : {"auto", "control_invariant", "feedback"}
        How the terminal set T is built (see above): any admissible move (exact projections: bounded X,
        at most 4 states, practical in 2-D), or the move ``K x``; "auto" takes the first in 2-D with a
        bounded X and the second otherwise.
    solver_options : mapping, optional
        DAQP settings.
    """

    __slots__ = ("_core", "reachable_sets", "tightened_state_sets", "terminal_set", "terminal_law")
    _core: RobustCore
    reachable_sets: tuple[Any, ...]
    tightened_state_sets: tuple[Polytope, ...]
    terminal_set: Polytope
    terminal_law: str

    model, horizon, K, disturbance, constraint_sets, bounds, Qx, Ru, qp, layout, solver = robust_views()
    _step, _fallback, _summary = core_step, core_fallback, core_summary
    cost_terms, feasible_set, export = core_cost_terms, core_feasible_set, core_export

    def __init__(self, model: LinearSystem, disturbance: Any, horizon: int, *, weights: Weights | None = None,
                 constraints: Constraints | None = None, K: Any = None, on_failure: str = "raise",
                 terminal_law: str = "auto", solver_options: Mapping[str, Any] | None = None) -> None:
        owner = "RobustMPC"
        setup = resolve_robust(owner, model, disturbance, horizon, weights, constraints, K, interior=False)
        N, A = setup.horizon, setup.A
        E = disturbance_reachable_sets(A, setup.W, N)
        Xk = [nonempty(tighten(setup.X, E[k]), f"tightened state set X - E_{k}", owner) for k in range(N)]
        D = linear_image(setup.W, np.linalg.matrix_power(A, N - 1))
        law = _terminal_law(as_choice(terminal_law, "terminal_law", owner=owner,
                                      choices=("auto", "control_invariant", "feedback")), setup, Xk[N - 1])
        if setup.terminal_set is None:
            T = nonempty(_open_loop_terminal(setup, Xk[N - 1], D, law),
                         "terminal set (the shifted plans' invariant set)", owner)
        else:
            T = setup.terminal_set
        # the plan is open loop: a fallback replays ubar_k as planned
        core = RobustCore(setup, _build(setup, Xk, [setup.U] * N, T), owner,
                          keep_inaccurate=self.on_failure == "raise", solver_options=solver_options, feedback=False)
        self._set(_core=core, reachable_sets=tuple(E), tightened_state_sets=tuple(Xk), terminal_set=T,
                  terminal_law=law)

    @property
    def tightened(self) -> dict[str, Any]:
        """``{"x": [X - E_k, k < N], "u": [U]*N, "terminal": T, "reachable": [E_0..E_N]}``."""
        N = self.horizon
        return {"x": list(self.tightened_state_sets), "u": [self._core.setup.U] * N, "terminal": self.terminal_set,
                "reachable": list(self.reachable_sets)}

    # -- the per-step path (a fallback beyond the horizon plays K x: a heuristic tail, the plan is open loop) ----
    # -- the protocol ----------------------------------------------------------------------------
    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """X and U as given ("hard"), the most tightened state set ``X - E_{N-1}`` ("tightened"; stage k imposes
        ``X - E_k``) and the terminal set T on xbar_N."""
        s = self._core.setup
        return self._core.nominal_specs() + (tightened_spec("x", self.tightened_state_sets[-1], s.X),
                                             ConstraintSpec("x_N", "hard", set=self.terminal_set))

    def certificate(self) -> RobustCertificate:
        """LP checks: each stage tightening, and the terminal conditions recursive feasibility needs."""
        s, N, T = self._core.setup, self.horizon, self.terminal_set
        E = self.reachable_sets
        D = linear_image(s.W, np.linalg.matrix_power(s.A, N - 1))
        checks: list[Check] = [
            inclusion_check(f"stage {k}: (X - E_{k}) + E_{k} inside X", [self.tightened_state_sets[k], E[k]], s.X)
            for k in range(N)]
        checks.append(inclusion_check("terminal: T + E_N inside X", [T, E[N]], s.X))
        last = self.tightened_state_sets[N - 1]
        if self.terminal_law == "control_invariant":
            step = pre_set(s.A, T, s.B, s.U) & last
            checks.append(inclusion_check(
                "terminal: T + A^(N-1) W inside X - E_(N-1) and inside pre(T; U) (some u in U returns to T)", [T, D],
                step))
        else:
            K = s.K
            checks.append(inclusion_check("terminal: T + A^(N-1) W inside X - E_(N-1)", [T, D], last))
            checks.append(inclusion_check("terminal: K (T + A^(N-1) W) inside U", [(T, K), (D, K)], s.U))
            checks.append(invariance_check("terminal: (A + B K)(T + A^(N-1) W) inside T", T, s.A_K,
                                           linear_image(D, s.A_K)))
        return RobustCertificate("RobustMPC", tuple(checks))


@shared_doc
class ConstraintTighteningMPC(Controller):
    """Constraint-tightening MPC (Chisci, Rossiter and Zappa 2001; the notes' "Constraint-tightening MPC").

    With ``E_0 = {0}``, ``E_{k+1} = (A + B K) E_k + W`` (stored, exact: zonotopes for box W), the QP over
    ``ubar_0..ubar_{N-1}`` (``xbar_0 = x``) is::

        min  sum_{k<N} xbar_k' Qt xbar_k + ubar_k' R ubar_k + xbar_N' (Qt + P) xbar_N
        s.t. xbar_k in X - E_k,  ubar_k in U - K E_k  (k < N),   xbar_N in Xf - E_N

    with Xf the maximal RPI set of ``x+ = (A + B K) x + w`` inside ``{X, K x in U}`` (or the given terminal
    set). The move is ``u = ubar_0``; the plan is the policy ``ubar_k + K (x_k - xbar_k)``, so the problem
    stays feasible for every disturbance in W.

    Parameters
    ----------
    .. shared:: robust_common
    solver_options : mapping, optional
        DAQP settings.
    """

    __slots__ = ("_core", "reachable_sets", "tightened_state_sets", "tightened_input_sets", "terminal_set",
                 "tightened_terminal_set")
    _core: RobustCore
    reachable_sets: tuple[Any, ...]
    tightened_state_sets: tuple[Polytope, ...]
    tightened_input_sets: tuple[Polytope, ...]
    terminal_set: Polytope
    tightened_terminal_set: Polytope
    model, horizon, K, disturbance, constraint_sets, bounds, Qx, Ru, qp, layout, solver = robust_views()
    _step, _fallback, _summary = core_step, core_fallback, core_summary
    cost_terms, feasible_set, export = core_cost_terms, core_feasible_set, core_export

    def __init__(self, model: LinearSystem, disturbance: Any, horizon: int, *, weights: Weights | None = None,
                 constraints: Constraints | None = None, K: Any = None, on_failure: str = "raise",
                 solver_options: Mapping[str, Any] | None = None) -> None:
        owner = "ConstraintTighteningMPC"
        setup = resolve_robust(owner, model, disturbance, horizon, weights, constraints, K, interior=False)
        N, A_K, K_ = setup.horizon, setup.A_K, setup.K
        E = disturbance_reachable_sets(A_K, setup.W, N)
        Xk = [nonempty(tighten(setup.X, E[k]), f"tightened state set X - E_{k}", owner) for k in range(N)]
        Uk = [nonempty(tighten(setup.U, E[k], K_), f"tightened input set U - K E_{k}", owner) for k in range(N)]
        if setup.terminal_set is None:
            Xf = invariant_set(A_K, admissible(setup.X, setup.U, K_), setup.W, "terminal set (MRPI)", owner)
        else:
            Xf = setup.terminal_set
        XfN = nonempty(tighten(Xf, E[N]), "tightened terminal set Xf - E_N", owner)
        core = RobustCore(setup, _build(setup, Xk, Uk, XfN), owner, keep_inaccurate=self.on_failure == "raise",
                          solver_options=solver_options)
        self._set(_core=core, reachable_sets=tuple(E), tightened_state_sets=tuple(Xk), tightened_input_sets=tuple(Uk),
                  terminal_set=Xf, tightened_terminal_set=XfN)

    @property
    def tightened(self) -> dict[str, Any]:
        """``{"x": [X - E_k], "u": [U - K E_k], "terminal": Xf - E_N, "reachable": [E_0..E_N]}``."""
        return {"x": list(self.tightened_state_sets), "u": list(self.tightened_input_sets),
                "terminal": self.tightened_terminal_set, "reachable": list(self.reachable_sets)}

    # -- the per-step path (a fallback plays the plan's policy ubar_k + K (x - xbar_k)) -----------------------
    # -- the protocol ----------------------------------------------------------------------------
    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """X and U as given ("hard"); the most tightened ``X - E_{N-1}``, ``U - K E_{N-1}`` ("tightened"; stage k
        imposes ``X - E_k``, ``U - K E_k``) and ``Xf - E_N`` on xbar_N (tightened from Xf)."""
        s = self._core.setup
        return self._core.nominal_specs() + (
            tightened_spec("x", self.tightened_state_sets[-1], s.X),
            tightened_spec("u", self.tightened_input_sets[-1], s.U),
            tightened_spec("x_N", self.tightened_terminal_set, self.terminal_set))

    def certificate(self) -> RobustCertificate:
        """LP checks: Xf robustly invariant with K Xf inside U and Xf inside X, and each stage tightening."""
        s, N, K = self._core.setup, self.horizon, self.K
        E, Xf = self.reachable_sets, self.terminal_set
        checks: list[Check] = [
            invariance_check("Xf robustly invariant for A + B K with K Xf inside U", Xf, s.A_K, s.W, s.U, K),
            inclusion_check("Xf inside X", [Xf], s.X),
        ]
        for k in range(N):
            checks.append(inclusion_check(f"stage {k}: (X - E_{k}) + E_{k} inside X",
                                          [self.tightened_state_sets[k], E[k]], s.X))
            checks.append(inclusion_check(f"stage {k}: (U - K E_{k}) + K E_{k} inside U",
                                          [self.tightened_input_sets[k], (E[k], K)], s.U))
        checks.append(inclusion_check("terminal: (Xf - E_N) + E_N inside Xf", [self.tightened_terminal_set, E[N]], Xf))
        return RobustCertificate("ConstraintTighteningMPC", tuple(checks))
