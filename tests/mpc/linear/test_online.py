"""Per-call weights and bounds of LinearMPC (``solve(weights=, bounds=)``), per-stage weights, the contraction.

Independent routes: a LinearMPC rebuilt with the changed design (a per-call change must give its moves), and
cvxpy with explicit states and stage-indexed weights and rows, written here from DESIGN.md's statement (it
imports nothing of recede's formulation).

Tolerances: against a rebuilt controller, both asked for DAQP's primal_tol 1e-10 (``TIGHT``), the moves must
agree to 1e-9 (the brief's figure): the two QPs hold the same data (the per-call one is weighed and bounded by
the code that transcribes the rebuilt one), so DAQP finds the same active set and the moves agree to
round-off (2e-14 measured, a margin of 1e4 under 1e-9); with OSQP (eps 1e-8, polished) to 1e-6, a margin of
100 over its tolerance for these well-conditioned problems. Against cvxpy (Clarabel at 1e-10) at DAQP's
default tolerance: 1e-6, as tests/mpc/linear/test_stages.py.
"""

from __future__ import annotations

import shutil
from typing import Any

import cvxpy as cp
import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, UnknownParameterError

pytestmark = pytest.mark.numerics

TIGHT = {"primal_tol": 1e-10}
AGREE = {"daqp": 1e-9, "osqp": 1e-6}
CVXPY_TOL = 1e-6
FORMS = ("condensed", "sparse")
SOLVERS = ("daqp", "osqp")
N = 6


def plant() -> rc.LinearSystem:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3)) * 0.5
    return rc.LinearSystem(A, rng.normal(size=(3, 2)), rng.normal(size=(2, 3)), dt=0.1,
                           Bv=rng.normal(size=(3, 1)), Dv=rng.normal(size=(2, 1)))


WEIGHTS = rc.Weights(y=[1.0, 2.0], u=0.05, du=0.2, terminal="lqr")
BOUNDS = dict(u=(-1.0, 1.0), du=(-0.5, 0.5), y=(-2.0, 2.0), x=(-3.0, 3.0))


def constraints(**changes: Any) -> rc.Constraints:
    fields = {**BOUNDS, **changes}
    return rc.Constraints(**fields, soft={"y": 1e3})


def make(solver: str = "daqp", weights: rc.Weights = WEIGHTS, cons: rc.Constraints | None = None,
         **kw: Any) -> rc.LinearMPC:
    return rc.LinearMPC(plant(), N, weights=weights, constraints=constraints() if cons is None else cons,
                        solver=solver, solver_options=TIGHT if solver == "daqp" else None, **kw)


def calls(seed: int, delay: int = 0, count: int = 4) -> list[tuple[np.ndarray, dict[str, Any]]]:
    """States and arguments where the problems are feasible and some bounds bind."""
    rng = np.random.default_rng(seed)
    return [(rng.normal(size=3 + 2 * delay) * 0.5,
             dict(r=rng.normal(size=2), u_prev=rng.normal(size=2) * 0.3, v=rng.normal(size=1)))
            for _ in range(count)]


def merged(change: rc.Weights, base: rc.Weights = WEIGHTS) -> rc.Weights:
    return base.replace(**{k: getattr(change, k) for k in ("y", "x", "u", "du", "terminal")
                           if getattr(change, k) is not None})


def assert_same(a: rc.Solution, b: rc.Solution, tol: float) -> None:
    """The same outcome; for solved ones the same plan, cost and predictions to ``tol``. (OSQP may end one of
    two equal problems OPTIMAL and the other INACCURATE at its iteration limit, warm-started differently:
    both have a point then, compared at OSQP's loose tolerance; an infeasible QP may end with OSQP's certificate or
    its iteration limit.)"""
    solved = (rc.Status.OPTIMAL, rc.Status.INACCURATE)
    if tol > AGREE["daqp"] and a.status != b.status:  # OSQP
        if a.status in solved and b.status in solved:
            np.testing.assert_allclose(a.U, b.U, atol=1e-4, rtol=0)
        else:  # an infeasible QP: OSQP's certificate or its iteration limit, depending on its warm start
            assert a.status not in solved and b.status not in solved
        return
    assert a.status == b.status
    if not b.ok:
        return
    np.testing.assert_allclose(a.U, b.U, atol=tol, rtol=0)
    assert a.cost == pytest.approx(b.cost, rel=tol, abs=tol)
    np.testing.assert_allclose(a.X, b.X, atol=10 * tol)


# ------------------------------------------------------------------------------------------ per-call weights
CASES = {"full": dict(), "blocked": dict(control_horizon=3), "delay": dict(input_delay=1),
         "lqr_tail": dict(control_horizon=3, tail="lqr")}
CHANGES = [rc.Weights(y=[5.0, 0.5], du=1.0),  # y and du changed; terminal "lqr" follows the new y
           rc.Weights(u=0.0, x=0.3, terminal=np.eye(3)),  # u dropped, x added (absent at design), a matrix P
           rc.Weights(y=np.stack([np.diag([1.0 + k, 2.0]) for k in range(N)]))]  # per stage


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("formulation", FORMS)
@pytest.mark.parametrize("case", sorted(CASES))
def test_per_call_weights_give_the_moves_of_a_rebuilt_controller(case, formulation, solver):
    kw = dict(CASES[case], formulation=formulation)
    mpc = make(solver, **kw)
    design = make(solver, **kw)
    tol = AGREE[solver]
    changes = CHANGES if case != "lqr_tail" else [rc.Weights(du=1.0), rc.Weights(terminal=np.eye(3))]
    solved = 0
    for i, change in enumerate(changes):
        rebuilt = make(solver, weights=merged(change), **kw)
        for x, args in calls(i, kw.get("input_delay", 0)):
            sol, want = mpc.solve(x, weights=change, **args), rebuilt.solve(x, **args)
            assert_same(sol, want, tol)
            if want.ok and sol.ok:
                solved += 1
                assert_same(sol, want, tol)
                np.testing.assert_allclose(mpc(x, weights=change, **args), sol.u, atol=tol, rtol=0)
            assert_same(mpc.solve(x, **args), design.solve(x, **args), tol)  # the next call is the design's
    assert solved >= 2 * len(changes)


def test_per_call_weights_change_the_plan():
    """Not a no-op: a heavier output weight moves the plan, and the reported cost is that of those weights."""
    mpc = make()
    x, args = calls(7)[0]
    base, heavy = mpc.solve(x, **args), mpc.solve(x, weights=rc.Weights(y=[50.0, 50.0]), **args)
    assert np.abs(base.U - heavy.U).max() > 1e-2
    assert heavy.cost > base.cost


def test_repeated_weights_reuse_the_refactored_backend(monkeypatch):
    mpc = make()
    x, args = calls(1)[0]
    A, B = rc.Weights(y=[4.0, 1.0]), rc.Weights(du=0.7)
    mpc.solve(x, weights=A, **args)
    online = mpc._online._backend
    assert online is not mpc._backend

    def no_refactor(*_: Any) -> None:
        raise AssertionError("refactored although the weights did not change")

    monkeypatch.setattr(online, "set_cost", no_refactor)
    first = mpc.solve(x, weights=A, **args)  # the same object
    again = mpc.solve(x, weights=rc.Weights(y=[4.0, 1.0]), **args)  # an equal one
    plain = mpc.solve(x, **args)  # the design's backend, untouched
    monkeypatch.undo()
    assert_same(first, again, 0.0)
    assert_same(plain, make().solve(x, **args), AGREE["daqp"])
    for W in (B, A, B):  # alternating weights refactor the one online backend and stay exact
        assert_same(mpc.solve(x, weights=W, **args), make(weights=merged(W)).solve(x, **args), AGREE["daqp"])
        assert mpc._online._backend is online


def test_weights_as_a_mapping_and_back_to_the_design_values():
    mpc = make()
    x, args = calls(2)[0]
    got = mpc.solve(x, weights={"y": [3.0, 3.0]}, **args)
    assert_same(got, make(weights=WEIGHTS.replace(y=[3.0, 3.0])).solve(x, **args), AGREE["daqp"])
    # the design's own weights per call use the design's backend
    assert_same(mpc.solve(x, weights=WEIGHTS, **args), make().solve(x, **args), AGREE["daqp"])


# ------------------------------------------------------------------------------------------- per-call bounds
def stage_array(values: Any, n: int) -> np.ndarray:
    return np.asarray(values, float)[:, None] * np.ones(n)


BOUND_CHANGES = {
    "u held": {"u": (-0.4, 0.7)},
    "u per stage": {"u": (-stage_array(np.linspace(0.9, 0.2, N), 2), 1.0)},  # the held move takes the tightest
    "du": {"du": (-0.1, np.array([0.2, np.inf]))},  # one side removed on entry 1
    "y per stage": {"y": (stage_array(np.linspace(-1.8, -0.2, N), 2), None)},  # soft, upper side removed
    "x": {"x": (np.array([-1.0, -np.inf, -2.0]), 1.2)},
    "magnitude": {"x": 1.5},
    "two fields": {"u": (-0.6, 0.6), "y": (-1.0, 1.0)},
}


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("formulation", FORMS)
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("change", sorted(BOUND_CHANGES))
def test_per_call_bounds_give_the_moves_of_a_rebuilt_controller(change, case, formulation, solver):
    kw = dict(CASES[case], formulation=formulation)
    bounds = BOUND_CHANGES[change]
    mpc, design = make(solver, **kw), make(solver, **kw)
    rebuilt = make(solver, cons=constraints(**bounds), **kw)
    tol = AGREE[solver]
    solved = 0
    for x, args in calls(11, kw.get("input_delay", 0), count=5):
        sol, want = mpc.solve(x, bounds=bounds, **args), rebuilt.solve(x, **args)
        assert_same(sol, want, tol)
        if want.ok and sol.ok:
            solved += 1
            assert_same(sol, want, tol)
            np.testing.assert_allclose(mpc(x, bounds=bounds, **args), sol.u, atol=tol, rtol=0)
        assert_same(mpc.solve(x, **args), design.solve(x, **args), tol)
    assert solved >= 3


def test_per_call_bounds_bind():
    """Not a no-op: a tighter input bound is met by the plan and changes it."""
    mpc = make()
    x, args = np.array([1.5, -1.0, 0.5]), dict(r=[1.0, -1.0], u_prev=[0.0, 0.0], v=[0.0])
    free, tight = mpc.solve(x, **args), mpc.solve(x, bounds={"u": (-0.2, 0.2)}, **args)
    assert np.abs(free.U).max() > 0.3 and np.abs(tight.U).max() <= 0.2 + 1e-9


@pytest.mark.parametrize("formulation", FORMS)
def test_tracking_error_bounds_per_call(formulation):
    cons = rc.Constraints(**BOUNDS, e=(-1.5, 1.5))
    mpc = make(cons=cons, formulation=formulation)
    e = (stage_array(np.linspace(-1.0, -0.3, N), 2), np.array([0.4, np.inf]))
    rebuilt = make(cons=rc.Constraints(**BOUNDS, e=e), formulation=formulation)
    for x, args in calls(5):
        want = rebuilt.solve(x, **args)
        got = mpc.solve(x, bounds={"e": e}, **args)
        assert got.status == want.status
        if want.ok:
            assert_same(got, want, AGREE["daqp"])


@pytest.mark.parametrize("solver", SOLVERS)
def test_terminal_rows_switch_off(solver):
    Xf = rc.Box(-0.05 * np.ones(3), 0.05 * np.ones(3))
    mpc = make(solver, cons=rc.Constraints(**BOUNDS, soft={"y": 1e3}, terminal_set=Xf))
    free = make(solver)
    changed = 0
    for x, args in calls(3):
        got, want = mpc.solve(x, bounds={"terminal": False}, **args), free.solve(x, **args)
        assert_same(got, want, AGREE[solver])
        changed += not np.allclose(mpc.solve(x, **args).U, want.U, atol=1e-4)
    assert changed >= 1  # the terminal set binds in the design


def test_weights_and_bounds_together_with_a_measured_disturbance_preview():
    mpc = make()
    W, bounds = rc.Weights(y=[3.0, 0.5]), {"u": (-0.5, 0.5), "y": (-1.0, None)}
    rebuilt = make(weights=merged(W), cons=constraints(**bounds))
    v = np.array([[0.3], [-0.2], [0.1]])
    for x, args in calls(4):
        args["v"] = v
        assert_same(mpc.solve(x, weights=W, bounds=bounds, **args), rebuilt.solve(x, **args), AGREE["daqp"])


# --------------------------------------------------------------------------------------------- refusals
def test_bounds_where_the_design_has_no_row_are_refused():
    mpc = make()
    x, args = calls(0)[0]
    with pytest.raises(InvalidParameterError, match=r"bounds\['e'\].*no tracking-error rows"):
        mpc.solve(x, bounds={"e": (-1.0, 1.0)}, **args)
    mpc.solve(x, bounds={"e": (None, None)}, **args)  # nothing asked: fine
    bare = rc.LinearMPC(plant(), N, weights=WEIGHTS, constraints=rc.Constraints(u=(-1, 1), y=(None, 2.0),
                                                                                 soft={"y": 1e3}))
    with pytest.raises(InvalidParameterError, match=r"bounds\['x'\].*finite lower bound \(-1\) at stage k=1, "
                                                    r"entry 0.*replace"):
        bare.solve(x, bounds={"x": (-1.0, 1.0)}, **args)
    with pytest.raises(InvalidParameterError, match=r"bounds\['y'\].*lower bound.*k=1"):  # soft: one row per side
        bare.solve(x, bounds={"y": (-1.0, 2.0)}, **args)
    with pytest.raises(InvalidParameterError, match=r"bounds\['du'\].*k=0"):
        bare.solve(x, bounds={"du": (-1.0, 1.0)}, **args)
    staged = rc.LinearMPC(plant(), N, weights=WEIGHTS,
                          constraints=rc.Constraints(x=(-3.0, 3.0), stages={"x": [1, 2]}))
    staged.solve(x, bounds={"x": (np.full((N, 3), -np.inf), stage_array([1, 2] + [np.inf] * 4, 3))}, **args)
    with pytest.raises(InvalidParameterError, match=r"lower bound \(-3\) at stage k=3, entry 0"):
        staged.solve(x, bounds={"x": (-3.0, 3.0)}, **args)


@pytest.mark.parametrize("bounds, error, match", [
    ({"u": (np.zeros(3), 1.0)}, DimensionError, r"bounds\['u'\] lower bound.*\(nu,\) = \(2,\) or \(N, nu\) = \(6, 2\)"),
    ({"u": (-1.0, np.full((N, 2), np.nan))}, InvalidParameterError, "upper bound.*NaN; found one at stage row 0"),
    ({"u": (float("nan"), 1.0)}, InvalidParameterError, "lower bound.*NaN"),
    ({"u": (np.inf, np.inf)}, InvalidParameterError, r"lower bound of \+inf"),
    ({"u": (1.0, -1.0)}, InvalidParameterError, r"lo > hi at stage row 0, entry 0 \(lo=1, hi=-1\)"),
    ({"u": (np.ones(2), -np.ones(2))}, InvalidParameterError, "lo > hi at stage row 0, entry 0"),
    ({"du": (0.1, 0.5)}, InvalidParameterError, "must allow du = 0"),
    ({"uu": (-1, 1)}, InvalidParameterError, "Did you mean 'u'"),
    ({"u": (-1, 0, 1)}, InvalidParameterError, "pair"),
    ({"u": -1.0}, InvalidParameterError, "magnitude"),
    ({"u": ("a", 1)}, InvalidParameterError, "numeric"),
    ({"terminal": "no"}, InvalidParameterError, "True or False"),
    ({"terminal": False}, InvalidParameterError, "no terminal set"),
    ([("u", (-1, 1))], InvalidParameterError, "mapping"),
])
def test_bad_bounds_are_refused_naming_the_argument(bounds, error, match):
    mpc = make()
    x, args = calls(0)[0]
    with pytest.raises(error, match=match):
        mpc.solve(x, bounds=bounds, **args)
    with pytest.raises(error, match=match):
        mpc(x, bounds=bounds, **args)


def test_weights_that_change_the_structure_are_refused():
    x, args = calls(0)[0]
    no_r = rc.LinearMPC(plant(), N, weights=rc.Weights(x=1.0, u=0.1), constraints=rc.Constraints(u=(-1, 1)))
    with pytest.raises(InvalidParameterError, match=r"Weights\.y was absent.*parameter layout.*replace"):
        no_r.solve(x[:3], weights=rc.Weights(y=1.0))
    with pytest.raises(InvalidParameterError, match=r"Weights\.du was absent.*u_prev"):
        no_r.solve(x[:3], weights=rc.Weights(du=1.0))
    no_r.solve(x[:3], weights=rc.Weights(x=[1.0, 2.0, 3.0], terminal=np.eye(3)))  # same layout: fine
    tail = make(control_horizon=3, tail="lqr")
    with pytest.raises(InvalidParameterError, match=r"Weights\.y.*tail='lqr'"):
        tail.solve(x, weights=rc.Weights(y=3.0), **args)
    mpi = rc.LinearMPC(plant(), N, weights=rc.Weights(x=1.0, u=0.1), constraints=rc.Constraints(
        u=(-1, 1), x=(-3, 3), terminal_set="mpi"))
    with pytest.raises(InvalidParameterError, match=r"Weights\.u.*terminal_set='mpi'"):
        mpi.solve(x[:3], weights=rc.Weights(u=1.0))
    mpc = make()
    with pytest.raises(InvalidParameterError, match="must be a Weights"):
        mpc.solve(x, weights=[1.0, 2.0], **args)
    with pytest.raises(UnknownParameterError, match="Did you mean 'du'"):
        mpc.solve(x, weights={"duu": 1.0}, **args)
    with pytest.raises(DimensionError, match=r"per stage must have shape \(N, ny, ny\) = \(6, 2, 2\)"):
        mpc.solve(x, weights=rc.Weights(y=np.stack([np.eye(2)] * 5)), **args)


def test_a_failed_refactorisation_is_refused_and_forgotten(monkeypatch):
    from recede.errors import SolverError
    from recede.qp import DaqpBackend

    def fail(self: Any, *_: Any) -> None:
        raise SolverError("DAQP could not refactor the new Hessian (exit flag -5)")

    mpc = make()
    x, args = calls(0)[0]
    mpc.solve(x, weights=rc.Weights(y=3.0), **args)  # the online backend exists
    monkeypatch.setattr(DaqpBackend, "set_cost", fail)
    with pytest.raises(InvalidParameterError, match=r"weights of LinearMPC.solve.*cannot be solved.*exit flag -5"):
        mpc.solve(x, weights=rc.Weights(y=4.0), **args)
    monkeypatch.undo()
    assert mpc._online._backend is None  # dropped: the next weights set one up afresh
    assert_same(mpc.solve(x, weights=rc.Weights(y=4.0), **args),
                make(weights=WEIGHTS.replace(y=4.0)).solve(x, **args), AGREE["daqp"])


def test_other_controllers_keep_refusing_per_call_keywords():
    model = rc.LinearSystem(np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.5], [1.0]]), dt=1.0)
    lp = rc.LPMPC(model, 4, weights=rc.Weights(x=1.0, u=0.1), constraints=rc.Constraints(u=(-1, 1)))
    with pytest.raises(UnknownParameterError):
        lp.solve([1.0, 0.0], weights=rc.Weights(x=2.0))
    with pytest.raises(UnknownParameterError):
        lp([1.0, 0.0], bounds={"u": (-1, 1)})
    with pytest.raises(UnknownParameterError, match="Did you mean 'bounds'"):
        make().solve(np.zeros(3), bound={"u": (-1, 1)})


# ---------------------------------------------------------------------------------------- per-stage weights
def staged_weights(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)

    def psd(n: int) -> np.ndarray:
        M = rng.normal(size=(n, n))
        return M @ M.T / n + 0.05 * np.eye(n)

    return {"y": np.stack([psd(2) for _ in range(N)]), "x": np.stack([psd(3) * 0.1 for _ in range(N)]),
            "u": np.stack([psd(2) * 0.1 for _ in range(N)]), "du": np.stack([psd(2) * 0.2 for _ in range(N)])}


def reference_staged(model: rc.LinearSystem, x0: np.ndarray, W: dict[str, np.ndarray], P: np.ndarray,
                     r: np.ndarray, u_prev: np.ndarray, v: np.ndarray, u_max: float, Nu: int,
                     contraction: tuple[float, np.ndarray] | None = None) -> np.ndarray | None:
    """DESIGN.md's problem in cvxpy with stage weights W[name][k] (k = 1..N for y, x as row k-1; k = 0..N-1 for
    u, du), |u_k| <= u_max, held moves after Nu, and optionally ||M x_1||_inf <= alpha ||M x_0||_inf."""
    A, B, C, Bv, Dv = model.A, model.B, model.C, model.Bv, model.Dv
    X, U = cp.Variable((N + 1, model.nx)), cp.Variable((N, model.nu))
    cons = [X[0] == x0] + [X[k + 1] == A @ X[k] + B @ U[k] + Bv @ v for k in range(N)]
    cons += [U[k] == U[Nu - 1] for k in range(Nu, N)] + [cp.abs(U) <= u_max]
    cost = 0
    for k in range(N):
        du = U[k] - (u_prev if k == 0 else U[k - 1])
        cost += cp.quad_form(C @ X[k + 1] + Dv @ v - r, W["y"][k]) + cp.quad_form(X[k + 1], W["x"][k])
        cost += cp.quad_form(U[k], W["u"][k]) + cp.quad_form(du, W["du"][k])
    cost += cp.quad_form(X[N], P)
    if contraction is not None:
        alpha, M = contraction
        cons.append(cp.norm(M @ X[1], "inf") <= alpha * np.abs(M @ x0).max())
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    return None if prob.status != "optimal" else np.array(U.value)


@pytest.mark.parametrize("formulation", FORMS)
@pytest.mark.parametrize("Nu", [N, 3])
def test_per_stage_weights_match_cvxpy(formulation, Nu):
    model = plant()
    W = staged_weights(1)
    P = np.eye(3) * 0.5
    mpc = rc.LinearMPC(model, N, control_horizon=Nu, weights=rc.Weights(**W, terminal=P),
                       constraints=rc.Constraints(u=(-0.6, 0.6)), formulation=formulation)
    binding = 0
    for x, args in calls(9, count=4):
        want = reference_staged(model, x, W, P, args["r"], args["u_prev"], args["v"], 0.6, Nu)
        sol = mpc.solve(x, **args)
        assert want is not None and sol.ok
        np.testing.assert_allclose(sol.U, want, atol=CVXPY_TOL)
        binding += np.abs(sol.U).max() > 0.6 - 1e-6
    assert binding >= 1


def test_per_stage_weights_equal_to_one_matrix_give_the_same_qp_and_a_list_is_accepted():
    one = make()
    staged = make(weights=WEIGHTS.replace(y=np.stack([np.diag([1.0, 2.0])] * N),
                                          du=[0.2 * np.eye(2) for _ in range(N)]))
    assert staged.weights.staged == ("y", "du")
    np.testing.assert_allclose(staged.qp.H, one.qp.H, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(staged.qp.F, one.qp.F, rtol=1e-13, atol=1e-13)
    for x, args in calls(2):
        assert_same(staged.solve(x, **args), one.solve(x, **args), AGREE["daqp"])
    assert one.cost_terms() is not None and staged.cost_terms() is None  # no closed-loop counterpart
    assert staged.Qy.shape == (N, 2, 2)


@pytest.mark.parametrize("formulation", FORMS)
def test_per_call_per_stage_weights_on_a_per_stage_design(formulation):
    W = staged_weights(2)
    mpc = make(weights=rc.Weights(**W), formulation=formulation)
    change = rc.Weights(u=staged_weights(3)["u"], y=2.0)  # per stage to per stage, per stage to one matrix
    rebuilt = make(weights=rc.Weights(**{**W, "u": change.u, "y": 2.0}), formulation=formulation)
    for x, args in calls(6):
        assert_same(mpc.solve(x, weights=change, **args), rebuilt.solve(x, **args), AGREE["daqp"])


def test_per_stage_weights_are_refused_where_they_cannot_be_read():
    model = rc.LinearSystem(np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.5], [1.0]]), dt=1.0)
    staged = rc.Weights(x=np.stack([np.eye(2)] * 4), u=0.1)
    with pytest.raises(InvalidParameterError, match=r"Weights\.x is given per stage.*LPMPC.*LinearMPC only"):
        rc.LPMPC(model, 4, weights=staged)
    with pytest.raises(InvalidParameterError, match=r"per stage.*OffsetFreeMPC"):
        rc.OffsetFreeMPC(model, 4, weights=rc.Weights(y=np.stack([np.eye(1)] * 4), u=0.1))
    with pytest.raises(InvalidParameterError, match=r"per stage.*TubeMPC"):
        rc.TubeMPC(model, rc.Box([-0.1, -0.1], [0.1, 0.1]), 4, weights=staged,
                   constraints=rc.Constraints(x=(-5, 5), u=(-1, 1)))
    mpc = rc.LinearMPC(model, 4, weights=staged)
    with pytest.raises(InvalidParameterError, match="weighted per stage"):
        rc.mpc.ScaledMPC(mpc)
    from recede._validate import as_weight  # what the controllers that read Weights' fields directly use

    with pytest.raises(DimensionError, match="per-stage weights are taken by LinearMPC only"):
        as_weight(np.ones((4, 2, 2)), "Weights.x", size=2)


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_explicit_law_and_generated_c_of_per_stage_weights_equal_the_online_one():
    """Both work from the exported QP, which holds the per-stage weights; the closed-loop cost does not exist."""
    model = double_integrator()
    mpc = rc.LinearMPC(model, 5, weights=rc.Weights(x=np.stack([np.eye(2) * (1 + k) for k in range(5)]), u=0.1),
                       constraints=rc.Constraints(u=(-1, 1)))
    empc, compiled = rc.ExplicitMPC(mpc, region=rc.Box([-5, -5], [5, 5])), rc.compile(mpc)
    assert empc.cost_terms() is None
    rng = np.random.default_rng(1)
    for x in rng.uniform(-4, 4, size=(20, 2)):
        online = mpc.solve(x)
        np.testing.assert_allclose(empc.solve(x).u, online.u, atol=CVXPY_TOL)
        np.testing.assert_allclose(compiled.solve(x).U, online.U, atol=CVXPY_TOL)
    with pytest.raises(InvalidParameterError, match="weights per stage has no closed-loop cost"):
        rc.mpc.review(mpc)


def test_lqr_terminal_and_tail_use_the_last_stage_weights():
    model = plant()
    Qy = np.stack([np.eye(2) * (1 + k) for k in range(N)])
    staged = rc.LinearMPC(model, N, control_horizon=3, tail="lqr", weights=rc.Weights(y=Qy, u=0.1, terminal="lqr"))
    last = rc.LinearMPC(model, N, control_horizon=3, tail="lqr", weights=rc.Weights(y=Qy[-1], u=0.1,
                                                                                     terminal="lqr"))
    np.testing.assert_array_equal(staged.tail_gain, last.tail_gain)
    np.testing.assert_array_equal(staged.P, last.P)


# ------------------------------------------------------------------------------------- contraction constraint
def double_integrator() -> rc.LinearSystem:
    return rc.LinearSystem(np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.5], [1.0]]), dt=1.0)


def unstable() -> rc.LinearSystem:
    """Two inputs on two states (every contraction is reachable within |u| <= 5 from |x| <= 3), unstable."""
    return rc.LinearSystem(np.array([[1.1, 0.5], [0.0, 0.9]]), np.eye(2), dt=1.0)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("M", [None, np.array([[1.0, 0.0], [0.0, 0.3]])])
def test_contraction_holds_at_every_step_of_the_closed_loop(solver, M):
    alpha = 0.8
    # a weak regulator (a heavy input weight): without the constraint its first steps do not contract
    kw = dict(weights=rc.Weights(x=1.0, u=20.0), constraints=rc.Constraints(u=(-5, 5)), solver=solver)
    mpc = rc.LinearMPC(unstable(), 8, contraction=alpha, contraction_weight=M, **kw)
    free = rc.LinearMPC(unstable(), 8, **kw)
    Mx = np.eye(2) if M is None else M
    norm = lambda x: float(np.abs(Mx @ x).max())  # noqa: E731
    tol = AGREE[solver]  # OSQP's eps 1e-8 on the rows, with a margin of 100
    model = unstable()
    x = xf = np.array([3.0, -1.0])
    grew = False
    for _ in range(30):
        x_next = model.step(x, mpc(x))
        assert norm(x_next) <= alpha * norm(x) + tol
        x = x_next
        xf_next = model.step(xf, free(xf))
        grew |= norm(xf_next) > alpha * norm(xf) + 1e-6
        xf = xf_next
    assert grew  # the constraint is what contracts (the unconstrained plan does not, at some step)
    assert norm(x) <= alpha ** 30 * norm(np.array([3.0, -1.0])) + 30 * tol


def test_contraction_solve_matches_cvxpy_and_binds():
    model = plant()
    W = {"y": np.stack([np.eye(2)] * N), "x": np.zeros((N, 3, 3)), "u": np.stack([0.05 * np.eye(2)] * N),
         "du": np.stack([0.2 * np.eye(2)] * N)}
    M = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, -1.0]])
    alpha = 0.7
    mpc = rc.LinearMPC(model, N, weights=rc.Weights(y=1.0, u=0.05, du=0.2, terminal=np.eye(3)),
                       constraints=rc.Constraints(u=(-1.0, 1.0)), contraction=alpha, contraction_weight=M)
    free = mpc.replace(contraction=None, contraction_weight=None)
    bound = 0
    for x, args in calls(12, count=6):
        want = reference_staged(model, x, W, np.eye(3), args["r"], args["u_prev"], args["v"], 1.0, N,
                                (alpha, M))
        sol = mpc.solve(x, **args)
        assert (want is None) == (sol.status is rc.Status.INFEASIBLE)
        if want is None:
            continue
        np.testing.assert_allclose(sol.U, want, atol=CVXPY_TOL)
        assert np.abs(M @ sol.X[1]).max() <= alpha * np.abs(M @ x).max() + 1e-7
        bound += np.abs(free.solve(x, **args).U - sol.U).max() > 1e-4
    assert bound >= 1


def test_contraction_with_per_call_bounds_and_its_refusals():
    mpc = rc.LinearMPC(unstable(), 5, weights=rc.Weights(x=1.0, u=0.1), constraints=rc.Constraints(u=(-5, 5)),
                       contraction=0.9)
    x = np.array([1.0, 0.5])
    sol = mpc.solve(x, bounds={"u": (-0.5, 0.5)})
    assert sol.ok and np.abs(sol.U).max() <= 0.5 + 1e-9
    assert np.abs(sol.X[1]).max() <= 0.9 * 1.0 + 1e-9
    assert mpc.solve(x, bounds={"u": (-0.01, 0.01)}).status is rc.Status.INFEASIBLE  # cannot contract
    assert "contraction=0.9" in repr(mpc)
    with pytest.raises(InvalidParameterError, match="contraction constraint.*not affine"):
        mpc.export()
    with pytest.raises(InvalidParameterError, match="contraction constraint.*not affine"):
        rc.sets.feasible_set(mpc)
    with pytest.raises(InvalidParameterError, match="compile"):
        rc.compile(mpc)
    model = double_integrator()
    for bad, match in [(dict(contraction=1.0), "0 <= alpha < 1"), (dict(contraction=-0.1), ">= 0"),
                       (dict(contraction="a"), "finite number"),
                       (dict(contraction_weight=np.eye(2)), "needs contraction=alpha"),
                       (dict(contraction=0.5, contraction_weight=np.ones((2, 3))), r"\(m, nx\) = \(any, 2\)")]:
        with pytest.raises((InvalidParameterError, DimensionError), match=match):
            rc.LinearMPC(model, 5, weights=rc.Weights(x=1.0, u=0.1), **bad)


def test_contraction_with_an_input_delay_contracts_the_predicted_state():
    """x_0 of the prediction is x(t+d): the constraint acts on x(t+d+1) against x(t+d)."""
    plant_ = unstable()
    mpc = rc.LinearMPC(plant_, 5, weights=rc.Weights(x=1.0, u=1.0), constraints=rc.Constraints(u=(-5, 5)),
                       contraction=0.5, input_delay=1)
    x, queued = np.array([2.0, -1.0]), np.array([0.3, -0.2])
    sol = mpc.solve(np.concatenate([x, queued]))
    assert sol.ok
    x_d = plant_.step(x, queued)
    np.testing.assert_allclose(sol.X[0], x_d, atol=1e-12)
    assert np.abs(sol.X[1]).max() <= 0.5 * np.abs(x_d).max() + 1e-9


def test_scaled_contraction_is_the_same_constraint():
    """ScaledMPC carries M into scaled units (M diag(sx)), so the scaled controller contracts ||M x|| too."""
    mpc = rc.LinearMPC(unstable(), 5, weights=rc.Weights(x=1.0, u=1.0), constraints=rc.Constraints(u=(-5, 5)),
                       contraction=0.6, contraction_weight=np.array([[1.0, 2.0]]))
    scaled = rc.mpc.scaled_mpc(mpc, x=[10.0, 0.1], u=[2.0, 3.0])
    for x in ([2.0, -1.0], [0.5, 0.7], [-3.0, 1.0]):
        np.testing.assert_allclose(scaled.solve(x).U, mpc.solve(x).U, atol=1e-6)
