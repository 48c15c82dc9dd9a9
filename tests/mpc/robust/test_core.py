"""RobustCore, the part every robust controller holds: its fallback replay, its export, its views and specs.

The fallback is checked age by age against the plan it replays (the shifted nominal plan, the planned feedback,
``K x`` beyond the horizon), on a feedback plan (TubeMPC) and an open-loop one (RobustMPC).
"""

from __future__ import annotations

import numpy as np
import pytest
from support.robust_cases import case

import recede as rc
from recede.errors import DimensionError, InfeasibleError, InvalidParameterError
from recede.mpc._robust_core import VIEW_NAMES, robust_views

FAR = np.array([40.0, 40.0])  # outside X of the notes' case: every solve there is infeasible
EXACT = 1e-12  # the replay slices and copies the stored plan: only the feedback term is arithmetic


def _notes(cls: type, **kw: object) -> tuple[rc.Controller, object]:
    c = case("notes")
    return cls(c.plant, c.W, c.horizon, on_failure="fallback", **c.kwargs(), **kw), c


@pytest.mark.parametrize("cls", [rc.TubeMPC, rc.RobustMPC])
def test_fallback_replays_the_plan_age_by_age(cls: type) -> None:
    ctrl, c = _notes(cls)
    first = ctrl.solve(c.x0)
    assert first.ok
    N, K = ctrl.horizon, ctrl.K
    Xbar, Ubar = first.X, first.U
    feedback = cls is rc.TubeMPC
    failed = ctrl.replace(on_failure="raise").solve(FAR)
    for age in range(1, N + 3):
        sol = ctrl.solve(FAR)
        assert sol.status is rc.Status.FALLBACK and sol.cause is rc.Status.INFEASIBLE
        assert sol.message == f"{failed.message}; applied the plan made {age} step(s) ago with its feedback"
        if age >= N:
            u_ref = K @ FAR  # beyond the plan's horizon: the terminal feedback
        elif feedback:
            u_ref = Ubar[age] + K @ (FAR - Xbar[age])
        else:
            u_ref = Ubar[age]
        np.testing.assert_allclose(sol.u, u_ref, rtol=0, atol=EXACT)
        shift = min(age, N)
        X_ref = np.vstack([Xbar[shift:], np.repeat(Xbar[-1:], shift, axis=0)])
        shift_u = min(age, N - 1)
        U_ref = np.vstack([Ubar[shift_u:], np.repeat(Ubar[-1:], shift_u, axis=0)])
        assert sol.X.shape == (N + 1, ctrl.nx) and sol.U.shape == (N, ctrl.nu)
        np.testing.assert_allclose(sol.X, X_ref, rtol=0, atol=EXACT)
        np.testing.assert_allclose(sol.U, U_ref, rtol=0, atol=EXACT)
        np.testing.assert_allclose(sol.Y, X_ref @ c.plant.C.T, rtol=0, atol=EXACT)
        assert np.isnan(sol.cost) and sol.active_set == () and sol.slack == 0.0
        assert isinstance(sol.iterations, int) and isinstance(sol.solve_time, float) and sol.solve_time >= 0.0


def test_call_and_solve_fall_back_alike() -> None:
    ctrl, c = _notes(rc.TubeMPC)
    twin, _ = _notes(rc.TubeMPC)
    ctrl.solve(c.x0)
    twin(c.x0)
    for _ in range(ctrl.horizon + 2):
        np.testing.assert_allclose(twin(FAR), ctrl.solve(FAR).u, rtol=0, atol=EXACT)


def test_fallback_without_a_plan_reports_the_failure() -> None:
    ctrl, _ = _notes(rc.TubeMPC)
    sol = ctrl.solve(FAR)
    assert sol.status is rc.Status.INFEASIBLE and sol.cause is None
    assert sol.message.endswith("; no earlier plan to fall back on")
    assert np.isnan(sol.u).all()
    fresh, _ = _notes(rc.TubeMPC)
    with pytest.raises(InfeasibleError) as raised:
        fresh(FAR)
    assert "no earlier plan" not in str(raised.value)  # ctrl(x) keeps the solver's own message
    assert sol.message.removesuffix("; no earlier plan to fall back on") in str(raised.value)


def test_export_names_the_fallback_of_its_plan() -> None:
    tube, _ = _notes(rc.TubeMPC)
    tight, _ = _notes(rc.RobustMPC)
    assert tube.export().extra["fallback"] == "feedback"
    assert tight.export().extra["fallback"] == "open_loop"


def test_predicted_outputs_of_a_plant_with_fewer_outputs_than_states() -> None:
    c = case("notes")
    plant = rc.LinearSystem(c.plant.A, c.plant.B, [[1.0, 0.0]], dt=1.0)
    ctrl = rc.TubeMPC(plant, c.W, c.horizon, weights=rc.Weights(x=[1, 1], u=[10], terminal="lqr"),
                      constraints=rc.Constraints(x=c.X, u=c.U))
    sol = ctrl.solve(c.x0)
    np.testing.assert_allclose(sol.Y, sol.X[:, :1], rtol=0, atol=EXACT)
    export = ctrl.export()
    z = np.concatenate([sol.X[0], sol.U.ravel()])
    z = np.concatenate([z, np.zeros(export.qp.n_variables - z.size)])
    Y = export.expressions["Y"].evaluate(z, c.x0).reshape(ctrl.horizon + 1, 1)
    np.testing.assert_allclose(Y, sol.X[:, :1], rtol=0, atol=1e-9)


def test_views_are_the_controllers_properties() -> None:
    views = robust_views()
    assert len(views) == len(VIEW_NAMES)
    for name, view in zip(VIEW_NAMES, views):
        assert isinstance(view, property) and getattr(rc.TubeMPC, name) is view


def test_tube_specs_name_every_set() -> None:
    ctrl, _ = _notes(rc.TubeMPC)
    specs = ctrl.constraint_specs()
    tightened = [s for s in specs if s.kind == "tightened"]
    assert [s.signal for s in tightened] == ["x", "u"]
    assert tightened[0].set is ctrl.tightened_state_set and tightened[1].set is ctrl.tightened_input_set
    terminal = [s for s in specs if s.signal == "x_N"]
    assert len(terminal) == 1 and terminal[0].kind == "hard" and terminal[0].set is ctrl.terminal_set


def test_feasible_set_within_a_region_and_repr() -> None:
    ctrl, _ = _notes(rc.TubeMPC)
    region = rc.Box([-1.0, -1.0], [1.0, 1.0])
    inside = ctrl.feasible_set(region=region)
    assert inside <= region
    assert not inside.contains(np.array([-4.0, 1.0]))  # feasible, but outside the region
    assert "on_failure='fallback'" in repr(ctrl)


def test_call_checks_name_the_method() -> None:
    ctrl, c = _notes(rc.TubeMPC)
    with pytest.raises(InvalidParameterError, match=r"TubeMPC\.solve regulates"):
        ctrl.solve(c.x0, r=[1.0])
    with pytest.raises(InvalidParameterError, match=r"TubeMPC\.__call__ regulates"):
        ctrl(c.x0, v=[1.0])
    with pytest.raises(InvalidParameterError, match=r"TubeMPC\.solve regulates"):
        ctrl.solve(c.x0, v=[1.0])
    with pytest.raises(DimensionError, match=r"u_prev of TubeMPC\.solve must have shape \(1,\)"):
        ctrl.solve(c.x0, u_prev=[1.0, 2.0])
    assert ctrl.solve(c.x0, u_prev=[0.5]).ok  # u_prev of the right size is accepted (and unused)
    with pytest.raises(DimensionError, match=r"x of TubeMPC\.solve must have shape \(2,\)"):
        ctrl.solve([1.0, 2.0, 3.0])
    with pytest.raises(InvalidParameterError, match=r"x of TubeMPC\.__call__ must be finite"):
        ctrl([np.nan, 0.0])


def test_export_layout_and_read_only_plan_index() -> None:
    ctrl, _ = _notes(rc.TubeMPC)
    export = ctrl.export()
    assert export.input_delay == 0 and export.formulation == "condensed"
    assert not export.u_index.flags.writeable
    assert export.u_index.shape == (ctrl.horizon, ctrl.nu)


def test_cost_terms_are_the_nominal_weights() -> None:
    ctrl, _ = _notes(rc.TubeMPC)
    s = ctrl._core.setup
    terms = ctrl.cost_terms()
    assert terms.kind == "quadratic" and set(terms.weights) == {"Qx", "Ru", "P"}
    np.testing.assert_allclose(terms.weights["Qx"], s.Qt, rtol=0, atol=0)  # the stored matrices, passed through
    np.testing.assert_allclose(terms.weights["Ru"], s.R, rtol=0, atol=0)
    np.testing.assert_allclose(terms.weights["P"], s.P_total - s.Qt, rtol=0, atol=EXACT)
    assert terms.u_ref.shape == (ctrl.nu,) and not terms.u_ref.any()
    assert terms.x_ref.shape == (ctrl.nx,) and not terms.x_ref.any()
    assert not any(W.flags.writeable for W in terms.weights.values())


def test_design_matrices_are_read_only() -> None:
    ctrl, _ = _notes(rc.TubeMPC)
    s = ctrl._core.setup
    for M in (ctrl.K, ctrl.Qx, ctrl.Ru, s.P_total):
        assert not M.flags.writeable


def test_one_sided_bounds_are_listed_as_given() -> None:
    c = case("mayne")  # x2 <= 2 only
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    hard = [s for s in ctrl.constraint_specs() if s.kind == "hard" and s.signal == "x" and s.set is None]
    assert len(hard) == 1
    np.testing.assert_array_equal(hard[0].lo, [-np.inf, -np.inf])  # the bounds as given, passed through
    np.testing.assert_array_equal(hard[0].hi, [np.inf, 2.0])


def test_a_failed_solve_reports_the_solvers_effort() -> None:
    c = case("notes")
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    sol = ctrl.solve(FAR)
    assert sol.status is rc.Status.INFEASIBLE and sol.message.startswith("DAQP exit flag -1")
    assert sol.iterations > 0 and sol.solve_time > 0.0
    assert np.isnan(sol.u).all() and np.isnan(sol.U).all() and np.isnan(sol.X).all()  # no point of a failed solve
    ok = ctrl.solve(c.x0)
    assert isinstance(ok.solve_time, float) and ok.solve_time > 0.0
    assert isinstance(ok.active_set, tuple) and len(ok.active_set) > 0  # |u| <= 1 is active at x0


def test_polytopic_constraints_are_listed_as_given() -> None:
    c = case("notes")
    X = rc.Polytope([[1.0, 1.0], [-1.0, -1.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]],
                    [6.0, 6.0, 5.0, 5.0, 5.0, 5.0])
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, weights=c.weights, constraints=rc.Constraints(x=X, u=c.U))
    given = [s for s in ctrl.constraint_specs() if s.kind == "hard" and s.signal == "x" and s.set is not None]
    assert len(given) == 1 and given[0].set == X and given[0].risk is None


def _inaccurate(ctrl: rc.Controller, x: np.ndarray) -> tuple[object, object]:
    """Make the core's backend return its optimal point at x with status INACCURATE (a solver that stopped early)."""
    backend = ctrl._core.backend
    res = backend.solve(x, True)
    assert res.status is rc.Status.OPTIMAL
    return backend, res._replace(status=rc.Status.INACCURATE, message="stopped early", active=(0,))


@pytest.mark.parametrize("cls", [rc.TubeMPC, rc.RobustMPC])
def test_an_inaccurate_point_is_reported_as_it_is_or_falls_back(monkeypatch: pytest.MonkeyPatch, cls: type) -> None:
    c = case("notes")
    strict = cls(c.plant, c.W, c.horizon, **c.kwargs())
    exact = strict.solve(c.x0)
    assert exact.slack == 0.0 and exact.ok
    backend, res = _inaccurate(strict, c.x0)
    monkeypatch.setattr(backend, "solve", lambda theta, active=True: res)
    sol = strict.solve(c.x0)  # on_failure="raise": the point as it is, uncertified
    assert sol.status is rc.Status.INACCURATE and sol.message == "stopped early"
    np.testing.assert_allclose(sol.u, exact.u, rtol=0, atol=EXACT)
    np.testing.assert_allclose(sol.U, exact.U, rtol=0, atol=EXACT)
    np.testing.assert_allclose(sol.X, exact.X, rtol=0, atol=EXACT)
    assert sol.active_set == () and sol.slack == 0.0 and np.isfinite(sol.cost)
    with pytest.raises(rc.errors.SolverError):
        strict(c.x0)  # ctrl(x) treats it as a failure
    loose, _ = _notes(cls)
    first = loose.solve(c.x0)
    backend, res = _inaccurate(loose, c.x0)
    monkeypatch.setattr(backend, "solve", lambda theta, active=True: res)
    sol = loose.solve(c.x0)  # on_failure="fallback": INACCURATE is a failure, the plan is replayed
    assert sol.status is rc.Status.FALLBACK and sol.cause is rc.Status.INACCURATE
    feedback = loose.K @ (c.x0 - first.X[1]) if cls is rc.TubeMPC else 0.0
    np.testing.assert_allclose(sol.u, first.U[1] + feedback, rtol=0, atol=EXACT)


def test_chance_specs_carry_their_risk() -> None:
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], dt=1.0)
    noise = rc.Gaussian([0.0, 0.0], np.diag([0.02**2, 0.05**2]))
    X = rc.Polytope([[1.0, 1.0], [-1.0, -1.0]], [3.0, 3.0])
    ctrl = rc.StochasticMPC(plant, noise, 6, risk={"x": 0.1, "u": 0.2}, weights=rc.Weights(x=[1, 1], u=[1]),
                            constraints=rc.Constraints(x=X, u=(-1.0, 1.0)))
    chance = {(s.signal, s.set is not None): s for s in ctrl.constraint_specs() if s.kind == "chance"}
    assert chance[("x", True)].set == X and chance[("x", True)].risk == 0.1
    assert chance[("u", False)].risk == 0.2
