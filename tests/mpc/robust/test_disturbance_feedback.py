"""DisturbanceFeedbackMPC: the dualised QP against vertex enumeration in cvxpy, and feasible-set inclusions."""

from __future__ import annotations

import numpy as np
import pytest
from support.robust_cases import case, disturbance_feedback_reference
from support.tolerances import HIGHS_FEAS_TOL, SAFETY

import recede as rc

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


@pytest.mark.parametrize("name", ["notes", "mayne"])
def test_dual_form_equals_vertex_enumeration(name: str) -> None:
    c = case(name, horizon=3)  # 4^3 = 64 vertex sequences for the reference
    ctrl = rc.DisturbanceFeedbackMPC(c.plant, c.W, c.horizon, **c.kwargs())
    rng = np.random.default_rng(7)
    checked = 0
    for x in [np.array([-1.0, 0.5]), *(rng.uniform(-3, 3, 2) for _ in range(10))]:
        sol = ctrl.replace().solve(x)
        if not sol.ok:
            continue
        u_ref, cost_ref = disturbance_feedback_reference(ctrl, x)
        np.testing.assert_allclose(sol.u, u_ref, atol=2e-5)
        assert sol.cost == pytest.approx(cost_ref, rel=1e-5, abs=1e-6)
        checked += 1
    assert checked >= 3


def test_daqp_and_osqp_agree() -> None:
    c = case("notes", horizon=4)
    a = rc.DisturbanceFeedbackMPC(c.plant, c.W, c.horizon, **c.kwargs())
    b = rc.DisturbanceFeedbackMPC(c.plant, c.W, c.horizon, solver="daqp", **c.kwargs())
    for x in (c.x0, np.array([2.0, -1.0])):
        np.testing.assert_allclose(a.solve(x).u, b.solve(x).u, atol=1e-6)


def test_feasible_sets_nest_as_theory_says() -> None:
    """Tube and constraint-tightening policies are disturbance-feedback policies, and every robust plan is a
    nominal plan: X_tube, X_CT inside X_DF inside X_nominal(Xf), checked by LP."""
    c = case("notes", horizon=5)
    region = rc.Box(-6 * np.ones(2), 6 * np.ones(2))
    tube = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    ct = rc.ConstraintTighteningMPC(c.plant, c.W, c.horizon, **c.kwargs())
    df = rc.DisturbanceFeedbackMPC(c.plant, c.W, c.horizon, **c.kwargs())
    nominal = rc.LinearMPC(c.plant, c.horizon, weights=c.weights,
                           constraints=rc.Constraints(x=c.X, u=c.U, terminal_set=df.terminal_set))
    F_tube, F_ct, F_df = tube.feasible_set(region), ct.feasible_set(region), df.feasible_set(region)
    F_nom = rc.sets.feasible_set(nominal, region)
    # DF backs its robust rows off by 1e-7 (relative) against OSQP's tolerance: compare to 1e-6
    assert F_tube.is_subset(F_df, tol=1e-6)
    assert F_ct.is_subset(F_df, tol=1e-6)
    assert F_df.is_subset(F_nom, tol=SAFETY * HIGHS_FEAS_TOL)  # shared facets: support LPs at HiGHS' tolerance
    assert F_df.volume() > F_ct.volume() + 1e-3  # DF is strictly larger (so the checks above can fail)


def test_fallback_uses_the_disturbances_seen() -> None:
    """After a failed solve the plan's own policy applies: v_1 + M_10 w_0, w_0 recovered from the states."""
    c = case("notes", horizon=4)
    ctrl = rc.DisturbanceFeedbackMPC(c.plant, c.W, c.horizon, on_failure="fallback", **c.kwargs())
    first = ctrl.solve(c.x0)
    M = ctrl.feedback(ctrl._memory.plan.z)
    x1 = np.array([100.0, 0.0])  # outside X: the solve fails and the plan made at x0 is used
    moved = ctrl.solve(x1)
    assert moved.status is rc.Status.FALLBACK and moved.cause is rc.Status.INFEASIBLE
    w_seen = x1 - c.plant.A @ c.x0 - c.plant.B @ first.u
    np.testing.assert_allclose(moved.u, first.U[1] + M[1, 0] @ w_seen, atol=1e-9)
    assert np.abs(M[1, 0]).sum() > 0  # the policy does feed back (so the check above can fail)
