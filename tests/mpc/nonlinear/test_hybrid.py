"""HybridMPC against enumeration of mode sequences: for each sequence a convex QP/LP (Clarabel), the best wins."""

import itertools
import pickle

import cvxpy as cp
import numpy as np
import pytest

import recede as rc
from recede.errors import InfeasibleError, InvalidParameterError, UnknownParameterError
from recede.mpc import HybridMPC, HybridSolution
from recede.systems import PWASystem

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


def rotation(a):
    return 0.8 * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def bemporad_morari():
    B = np.array([[0.0], [1.0]])
    regions = [rc.Polytope([[-1.0, 0.0]], [0.0]), rc.Polytope([[1.0, 0.0]], [0.0])]
    return PWASystem([rotation(np.pi / 3), rotation(-np.pi / 3)], [B, B], regions)


Q, R, P = np.diag([1.0, 0.5]), np.array([[0.1]]), 2.0 * np.eye(2)
CONS = rc.Constraints(u=(-1, 1), x=(-10, 10))
N = 3


_CACHE = {}


def enumerate_modes(pwa, x0, norm):
    """Optimum over every mode sequence: the PWA with a fixed sequence is an affine time-varying system."""
    key = (tuple(x0), norm)
    if key not in _CACHE:
        _CACHE[key] = _enumerate_modes(pwa, x0, norm)
    return _CACHE[key]


def _enumerate_modes(pwa, x0, norm):
    best, best_seq = np.inf, None
    for seq in itertools.product(range(pwa.n_modes), repeat=N):
        x, u = cp.Variable((N + 1, 2)), cp.Variable((N, 1))
        cons = [x[0] == x0, cp.abs(x[N]) <= 10]
        cost = 0
        for k, i in enumerate(seq):
            G = pwa.regions[i].A
            cons += [x[k + 1] == pwa.A[i] @ x[k] + pwa.B[i] @ u[k] + pwa.f[i],
                     G[:, :2] @ x[k] + G[:, 2:] @ u[k] <= pwa.regions[i].b, cp.abs(u[k]) <= 1, cp.abs(x[k]) <= 10]
            if norm == 2:
                cost += cp.quad_form(x[k + 1], Q) + cp.quad_form(u[k], R)
            else:
                p = np.inf if norm == "inf" else 1
                cost += cp.norm(Q @ x[k + 1], p) + cp.norm(R @ u[k], p)
        cost += cp.quad_form(x[N], P) if norm == 2 else cp.norm(P @ x[N], np.inf if norm == "inf" else 1)
        prob = cp.Problem(cp.Minimize(cost), cons)
        prob.solve(solver="CLARABEL", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        if prob.status == "optimal" and prob.value < best:
            best, best_seq = prob.value, seq
    return best, best_seq


STATES = [np.array([1.0, 1.0]), np.array([-3.0, 2.0]), np.array([5.0, -4.0])]


@pytest.mark.parametrize("norm, solver", [(2, "daqp"), (2, "bnb"), ("inf", "highs"), (1, "highs")])
def test_optimum_equals_enumeration_of_mode_sequences(norm, solver):
    pwa = bemporad_morari()
    ctrl = HybridMPC(pwa, N, weights=rc.Weights(x=Q, u=R, terminal=P), constraints=CONS, norm=norm, solver=solver)
    for x0 in STATES:
        sol = ctrl.solve(x0)
        best, seq = enumerate_modes(pwa, x0, norm)
        assert sol.ok
        assert sol.cost == pytest.approx(best, abs=1e-6 * max(1.0, abs(best)))
        # the plan is the PWA's own trajectory, in the modes it reports
        x = x0
        for k in range(N):
            assert sol.modes[k] == pwa.mode(x, sol.U[k]) or abs(x[0]) < 1e-7
            x = pwa.step(x, sol.U[k])
            np.testing.assert_allclose(sol.X[k + 1], x, atol=1e-6)
        if norm == 2:
            assert tuple(sol.modes) == seq


def test_output_tracking_with_a_reference():
    pwa = PWASystem([np.array([[1.0, 1.0], [0.0, 1.0]])] * 2, [np.array([[0.0], [1.0]])] * 2,
                    [rc.Polytope([[-1.0, 0.0]], [0.0]), rc.Polytope([[1.0, 0.0]], [0.0])], C=[[1.0, 0.0]])
    lin = rc.LinearMPC(rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0), 4,
                       weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(u=(-0.5, 0.5), x=(-5, 5)))
    hyb = HybridMPC(pwa, 4, weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(u=(-0.5, 0.5), x=(-5, 5)))
    for x0, r in (([0.5, 0.0], [1.0]), ([-1.0, 0.3], [0.5])):
        a, b = lin.solve(x0, r=r), hyb.solve(x0, r=r)
        assert b.cost == pytest.approx(a.cost, abs=1e-6)
        np.testing.assert_allclose(b.U, a.U, atol=1e-4)  # DAQP's proximal iterations (singular H) stop at ~1e-5


def test_closed_loop_with_warm_start_and_simulate():
    pwa = bemporad_morari()
    kw = dict(weights=rc.Weights(x=Q, u=R, terminal=P), constraints=CONS)
    cold = HybridMPC(pwa, 5, solver="bnb", warm_start=False, **kw)
    warm = HybridMPC(pwa, 5, solver="bnb", **kw)
    daqp = HybridMPC(pwa, 5, **kw)
    sim = rc.simulate(pwa, warm, [-1.0, 3.0], 12)
    x = np.array([-1.0, 3.0])
    nodes_cold = nodes_warm = 0
    for t in range(12):
        a, b, c = cold.solve(x), warm.solve(x), daqp.solve(x)
        assert a.cost == pytest.approx(b.cost, abs=1e-7) and a.cost == pytest.approx(c.cost, abs=1e-6)
        np.testing.assert_allclose(b.u, sim.u[t], atol=1e-7)
        nodes_cold, nodes_warm = nodes_cold + a.nodes, nodes_warm + b.nodes
        x = pwa.step(x, b.u)
    assert np.linalg.norm(sim.x[-1]) < 0.1 * np.linalg.norm(sim.x[0])


def test_protocol_failure_policy_replace_and_pickling():
    pwa = bemporad_morari()
    ctrl = HybridMPC(pwa, 4, weights=rc.Weights(x=Q, u=R), constraints=CONS)
    sol = ctrl.solve([1.0, 1.0])
    assert isinstance(sol, HybridSolution) and isinstance(sol, rc.Solution)
    assert sol.delta.shape == (4, 2) and np.all(sol.delta.sum(axis=1) == 1.0) and len(sol.modes) == 4
    np.testing.assert_allclose(ctrl([1.0, 1.0]), sol.u, atol=1e-9)
    outside = np.array([12.0, 0.0])  # outside the domain |x| <= 10
    bad = ctrl.solve(outside)
    assert bad.status is rc.Status.INFEASIBLE and np.isnan(bad.u).all()
    with pytest.raises(InfeasibleError):
        ctrl(outside)
    fb = ctrl.replace(on_failure="fallback")
    fb.solve([1.0, 1.0])
    moved = fb.solve(outside)
    assert moved.status is rc.Status.FALLBACK and moved.cause is rc.Status.INFEASIBLE
    np.testing.assert_allclose(moved.u, sol.U[1], atol=1e-9)
    other = ctrl.replace(horizon=6)
    assert other.horizon == 6 and ctrl.horizon == 4
    again = pickle.loads(pickle.dumps(ctrl))
    np.testing.assert_allclose(again.solve([1.0, 1.0]).u, sol.u, atol=1e-9)
    with pytest.raises(AttributeError):
        ctrl.horizon = 3
    assert "MIQP" in repr(ctrl) and "binary" in repr(ctrl)


def test_bad_inputs_name_the_argument():
    pwa = bemporad_morari()
    with pytest.raises(InvalidParameterError, match="'constraints'"):
        HybridMPC(pwa, 3, weights=rc.Weights(x=1.0), constraints=rc.Constraints(u=(-1, 1)))
    with pytest.raises(InvalidParameterError, match="'norm'"):
        HybridMPC(pwa, 3, constraints=CONS, norm=3)
    with pytest.raises(InvalidParameterError, match="Weights.du"):
        HybridMPC(pwa, 3, weights=rc.Weights(du=1.0), constraints=CONS)
    with pytest.raises(InvalidParameterError, match="'model'"):
        HybridMPC(rc.LinearSystem(np.eye(2), np.ones((2, 1)), dt=1.0), 3)
    with pytest.raises(InvalidParameterError, match="'horizon'"):
        HybridMPC(pwa, 0, constraints=CONS)
    with pytest.raises(InvalidParameterError, match="'solver'"):
        HybridMPC(pwa, 3, weights=rc.Weights(x=1.0), constraints=CONS, norm="inf", solver="daqp")
    ctrl = HybridMPC(pwa, 3, weights=rc.Weights(x=1.0), constraints=CONS)
    with pytest.raises(InvalidParameterError, match="r was given"):
        ctrl.solve([0.0, 0.0], r=[1.0, 0.0])
    with pytest.raises(UnknownParameterError):
        ctrl.solve([0.0, 0.0], ref=1.0)
    with pytest.raises(rc.errors.DimensionError, match="x of HybridMPC.solve"):
        ctrl.solve([0.0, 0.0, 0.0])


def test_branch_and_bound_near_the_origin_regression():
    """Near x = 0 the relaxation leans on binaries within 1e-7 of integral whose rounding is infeasible; the
    search must branch there, not drop the node (it once reported INFEASIBLE at x ~ 1e-6 here)."""
    pwa = bemporad_morari()
    kw = dict(weights=rc.Weights(x=np.eye(2), u=0.1, terminal=np.eye(2)), constraints=CONS)
    ours = HybridMPC(pwa, 8, solver="bnb", warm_start=False, **kw)
    daqp = HybridMPC(pwa, 8, solver="daqp", **kw)
    x = np.array([1.0, 1.0])
    for _ in range(9):  # the states DAQP's closed loop visits; step 7 was the one
        ref = daqp.solve(x)
        sol = ours.solve(x)
        assert sol.ok, sol.message
        assert sol.cost == pytest.approx(ref.cost, abs=1e-9)
        x = pwa.step(x, ref.u)
    assert np.linalg.norm(x) < 1e-4


def test_example_script_runs(tmp_path, monkeypatch):
    import json
    import runpy
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[3] / "examples" / "hybrid_mpc.py"
    monkeypatch.setattr(sys, "argv", [str(script), "--out", str(tmp_path), "--steps", "3"])
    runpy.run_path(str(script), run_name="__main__")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (tmp_path / "trajectories.png").exists() and (tmp_path / "inputs.png").exists()
    assert summary["miqp_daqp"]["first_cost"] == pytest.approx(summary["miqp_bnb_cold"]["first_cost"], abs=1e-6)


def test_an_mld_model_directly_and_its_checks():
    pwa = bemporad_morari()
    mld = pwa.to_mld((rc.Box([-10, -10], [10, 10]), (-1.0, 1.0)))
    kw = dict(weights=rc.Weights(x=Q, u=R, terminal=P), constraints=rc.Constraints(u=(-1, 1)))
    direct = HybridMPC(mld, N, **kw)
    via_pwa = HybridMPC(pwa, N, weights=kw["weights"], constraints=CONS)
    for x0 in STATES:
        a, b = direct.solve(x0), via_pwa.solve(x0)
        assert a.cost == pytest.approx(b.cost, abs=1e-6)
        assert a.modes == b.modes
    with pytest.raises(InvalidParameterError, match="'domain'"):
        HybridMPC(mld, N, domain=(rc.Box([-1, -1], [1, 1]), (-1, 1)))


def _cost_from_terms(terms, sol, r=None):
    """DESIGN.md's objective of the plan, evaluated with the controller's own cost_terms()."""
    W, X, U, Y = terms.weights, sol.X, sol.U, sol.Y
    if terms.kind == "quadratic":
        def term(e, M):
            return float(np.einsum("ti,ij,tj->", e, M, e))
    else:
        p = 1 if terms.kind == "1-norm" else np.inf
        def term(e, M):
            return float(sum(np.linalg.norm(M @ row, p) for row in e))
    J = 0.0
    if "Qx" in W:
        J += term(X[1:] - terms.x_ref, W["Qx"])
    if "Qy" in W:
        J += term(Y[1:] - r, W["Qy"])
    if "Ru" in W:
        J += term(U - terms.u_ref, W["Ru"])
    if "P" in W:
        J += term(X[-1:] - terms.x_ref, W["P"])
    return J


@pytest.mark.parametrize("norm, solver", [(2, "daqp"), ("inf", "highs"), (1, "highs")])
def test_cost_terms_give_the_solve_s_cost(norm, solver):
    """The protocol's cost terms are the objective the MIQP/MILP minimises (not "no cost"): evaluated on the
    plan they give the reported cost, to the solver's tolerance (1e-6 relative, margin 100x over HiGHS's)."""
    pwa = bemporad_morari()
    ctrl = HybridMPC(pwa, N, weights=rc.Weights(x=Q, u=R, terminal=P), constraints=CONS, norm=norm, solver=solver)
    terms = ctrl.cost_terms()
    assert terms.kind == {2: "quadratic", "inf": "inf-norm", 1: "1-norm"}[norm]
    assert set(terms.weights) == {"Qx", "Ru", "P"}
    np.testing.assert_array_equal(terms.weights["Qx"], Q)
    np.testing.assert_array_equal(terms.u_ref, [0.0])
    np.testing.assert_array_equal(terms.x_ref, [0.0, 0.0])
    for x0 in STATES:
        sol = ctrl.solve(x0)
        assert sol.cost > 0 and sol.cost == pytest.approx(_cost_from_terms(terms, sol), rel=1e-6)
    tracking = HybridMPC(bemporad_morari(), N, weights=rc.Weights(y=[1.0, 2.0], u=R), constraints=CONS, norm=norm,
                         solver=solver)
    terms = tracking.cost_terms()
    assert set(terms.weights) == {"Qy", "Ru"}
    r = np.array([0.5, -0.2])
    sol = tracking.solve(STATES[0], r=r)
    assert sol.cost == pytest.approx(_cost_from_terms(terms, sol, r), rel=1e-6)


def test_constraint_specs_and_reset():
    pwa = bemporad_morari()
    Xf = rc.Box([-2.0, -2.0], [2.0, 2.0])
    ctrl = HybridMPC(pwa, 4, weights=rc.Weights(x=Q, u=R), on_failure="fallback",
                     constraints=rc.Constraints(u=(-1, 1), x=(-10, 10), terminal_set=Xf))
    specs = {(s.signal, s.kind): s for s in ctrl.constraint_specs()}
    assert set(specs) == {("u", "hard"), ("x", "hard"), ("x_N", "hard")}
    np.testing.assert_array_equal(specs["u", "hard"].lo, [-1.0])
    np.testing.assert_array_equal(specs["u", "hard"].hi, [1.0])
    np.testing.assert_array_equal(specs["x", "hard"].hi, [10.0, 10.0])
    assert specs["x_N", "hard"].set is Xf
    assert not specs["u", "hard"].lo.flags.writeable
    good = ctrl.solve([1.0, 1.0])
    outside = np.array([12.0, 0.0])
    np.testing.assert_allclose(ctrl.solve(outside).u, good.U[1], atol=1e-12)  # the shifted plan
    ctrl.reset()  # forgets the plan: the fallback now holds u_prev within the input bounds
    held = ctrl.solve(outside, u_prev=[3.0])
    assert held.status is rc.Status.FALLBACK and held.cause is rc.Status.INFEASIBLE
    np.testing.assert_array_equal(held.U, np.ones((4, 1)))
    assert np.isnan(held.delta).all()
    assert "no earlier plan" in held.message
