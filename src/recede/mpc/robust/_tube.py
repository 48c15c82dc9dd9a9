"""TubeMPC: the tube MPC of Mayne, Seron and Rakovic (2005), as in the notes' "Tube MPC"."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._controller import Controller
from ..._docstrings import shared_doc
from ..._validate import as_float
from ...errors import InvalidParameterError
from ...qp import ParametricQP
from ...sets import Box, Polytope, Zonotope, minimal_invariant_set
from ...systems import LinearSystem
from .._constraints import Constraints
from .._formulation import Expression, QPBuilder
from .._robust_core import (RobustCore, core_cost_terms, core_export, core_fallback,
                           core_feasible_set, core_step, core_summary, robust_views, tube_constraint_specs)
from .._robust_design import (RobustCertificate, RobustSetup, add_polytope, admissible, check_disturbance, inclusion_check,
                      invariance_check, invariant_set, nominal_expressions, nominal_qp, nonempty, resolve_robust,
                      tighten, zonotope_rpi_check)
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["TubeMPC", "tube_qp"]

_OWNER = "TubeMPC"


@shared_doc
class TubeMPC(Controller):
    """Tube MPC for ``x+ = A x + B u + w``, ``w in W`` (Mayne, Seron, Rakovic 2005).

    The error ``e = x - xbar`` of the loop ``u = ubar + K (x - xbar)`` stays in an RPI set E of
    ``e+ = (A + B K) e + w``: the epsilon outer approximation of the minimal RPI set
    (``recede.sets.minimal_invariant_set``) unless ``error_set`` is given. The QP, over
    ``(xbar_0, ubar_0..ubar_{N-1})``::

        min  sum_{k<N} xbar_k' Qt xbar_k + ubar_k' R ubar_k + xbar_N' (Qt + P) xbar_N
        s.t. x - xbar_0 in E,  xbar_{k+1} = A xbar_k + B ubar_k,
             xbar_k in X - E,  ubar_k in U - K E   (k < N),   xbar_N in Xf

    with Xf the maximal positively invariant set of ``A + B K`` inside ``{X - E, K x in U - K E}`` (or the
    given ``Constraints(terminal_set=)``). The applied move is ``u = ubar_0 + K (x - xbar_0)``; the state
    then stays in ``xbar + E`` and satisfies X and U for every disturbance in W, and the problem stays
    feasible (recursive feasibility), with ``x(t)`` converging to E.

    Parameters
    ----------
    .. shared:: robust_model
    disturbance : Polytope, Box or Zonotope
        W: bounded, with the origin in its interior.
    .. shared:: robust_design
    error_set : Polytope or Zonotope, optional
        An RPI set for ``e+ = (A + B K) e + w`` to use as E (checked by LP). When omitted, E is computed; with
        more than three states and a Box or Zonotope W it is kept as a Zonotope (its facets would number in
        the tens of thousands) and ``x - xbar_0 in E`` is written with generator coefficients.
    epsilon : float, default 1e-4
        Accuracy of the mRPI approximation (infinity norm).
    on_failure : {"raise", "fallback"}
        With "fallback", a failed solve applies the last plan's feedback ``ubar_k + K (x - xbar_k)``.
    solver_options : mapping, optional
        DAQP settings.
    """

    __slots__ = ("_core", "error_set", "tightened_state_set", "tightened_input_set", "terminal_set")
    _core: RobustCore
    error_set: Polytope | Zonotope
    tightened_state_set: Polytope
    tightened_input_set: Polytope
    terminal_set: Polytope
    model, horizon, K, disturbance, constraint_sets, bounds, Qx, Ru, qp, layout, solver = robust_views()
    _step, _fallback, _summary, cost_terms = core_step, core_fallback, core_summary, core_cost_terms
    feasible_set, constraint_specs, export = core_feasible_set, tube_constraint_specs, core_export

    def __init__(self, model: LinearSystem, disturbance: Any, horizon: int, *, weights: Weights | None = None,
                 constraints: Constraints | None = None, K: Any = None, error_set: Polytope | Zonotope | None = None,
                 epsilon: float = 1e-4, on_failure: str = "raise",
                 solver_options: Mapping[str, Any] | None = None) -> None:
        setup = resolve_robust(_OWNER, model, disturbance, horizon, weights, constraints, K,
                               interior=error_set is None)
        A_K = setup.A_K
        if error_set is None:
            eps = as_float(epsilon, "epsilon", owner=_OWNER, minimum=0.0, strict=True)
            # beyond three states the facets of E run to the tens of thousands: keep E as a zonotope
            form = "zonotope" if setup.model.nx > 3 and isinstance(setup.W, (Box, Zonotope)) else "polytope"
            E = minimal_invariant_set(A_K, setup.W, eps, form=form)
        else:
            E = check_disturbance(error_set, setup.model.nx, _OWNER, "error_set", interior=False)
            cert = invariance_check("error set", E if isinstance(E, Polytope) else E.to_polytope(), A_K, setup.W)
            if not cert.ok:
                raise InvalidParameterError(
                    f"The 'error_set' of {_OWNER} is not robustly invariant for e+ = (A + B K) e + w "
                    f"(worst margin {cert.margin:.3g}); pass an RPI set or leave it out.")
        Xbar = nonempty(tighten(setup.X, E), "tightened state set X - E", _OWNER)
        Ubar = nonempty(tighten(setup.U, E, setup.K), "tightened input set U - K E", _OWNER)
        if setup.terminal_set is None:
            Xf = invariant_set(A_K, admissible(Xbar, Ubar, setup.K), None, "terminal set", _OWNER)
        else:
            Xf = setup.terminal_set
        core = RobustCore(setup, tube_qp(setup, E, Xbar, Ubar, Xf), type(self).__name__,
                          keep_inaccurate=self.on_failure == "raise", solver_options=solver_options, free_initial=True)
        self._set(_core=core, error_set=E, tightened_state_set=Xbar, tightened_input_set=Ubar, terminal_set=Xf)

    @property
    def tightened(self) -> dict[str, Any]:
        """The tightened sets: ``{"x": X - E, "u": U - K E, "terminal": Xf, "error": E}``."""
        return {"x": self.tightened_state_set, "u": self.tightened_input_set, "terminal": self.terminal_set,
                "error": self.error_set}

    # -- the per-step path ----------------------------------------------------------------------
    # -- the protocol ----------------------------------------------------------------------------
    def certificate(self) -> RobustCertificate:
        """LP checks: E robustly invariant, ``X - E + E`` inside X, ``U - K E + K E`` inside U, and Xf
        invariant for ``A + B K`` inside the tightened sets."""
        s, E, K = self._core.setup, self.error_set, self.K
        A_K = s.A_K
        Xb, Ub, Xf = self.tightened_state_set, self.tightened_input_set, self.terminal_set
        rpi = "E robustly invariant: (A + B K) E + W inside E"
        checks = (
            zonotope_rpi_check(rpi, E, A_K, s.W) if isinstance(E, Zonotope) else invariance_check(rpi, E, A_K, s.W),
            inclusion_check("state tightening: (X - E) + E inside X", [Xb, E], s.X),
            inclusion_check("input tightening: (U - K E) + K E inside U", [Ub, (E, K)], s.U),
            inclusion_check("terminal set inside X - E", [Xf], Xb),
            invariance_check("terminal set invariant for A + B K with K Xf inside U - K E", Xf, A_K, None, Ub, K),
        )
        return RobustCertificate(_OWNER, checks)


def tube_qp(setup: RobustSetup, E: Any, Xbar: Polytope, Ubar: Polytope, Xf: Polytope) -> ParametricQP:
    """The tube QP over ``z = (xbar_0, ubar_0..ubar_{N-1})`` with ``theta = x`` (see :class:`TubeMPC`).

    For a Zonotope ``E = c + G [-1, 1]^ng`` the condition ``x - xbar_0 in E`` is written exactly with ng more
    variables: ``xbar_0 + G xi = x - c``, ``-1 <= xi <= 1`` (no facet enumeration, which explodes beyond
    three states). Their Hessian block is zero, so the QP is then only positive semidefinite.
    """
    nx, nu = setup.B.shape
    N = setup.horizon
    n_xi = E.n_generators if isinstance(E, Zonotope) else 0
    nz = nx + N * nu + n_xi
    S0 = np.zeros((nx, nz))
    S0[:, :nx] = np.eye(nx)
    X = nominal_expressions(setup.A, setup.B, N, nz, nx, (S0, np.zeros((nx, nx))))

    def initial(b: QPBuilder) -> None:  # x - xbar_0 in E
        if n_xi:
            S = S0.copy()
            S[:, nx + N * nu:] = E.generators
            b.equal(Expression(S, -np.eye(nx), np.asarray(E.center, dtype=np.float64)))
        else:
            add_polytope(b, E, Expression(-S0, np.eye(nx), np.zeros(nx)))

    bounds = np.full(nz, np.inf)
    bounds[nx + N * nu:] = 1.0
    return nominal_qp(setup, nz, nx, X, [Xbar] * N, [Ubar] * N, Xf, initial, bounds)

