"""TubeMPC: the QP against cvxpy, the error set against the exact support series, the tube guarantees."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from scipy.optimize import linprog
from support.robust_cases import case, tube_reference

import recede as rc
from recede.errors import InfeasibleError, InvalidParameterError

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


@pytest.fixture(scope="module", params=["notes", "mayne", "four"])
def tube(request: pytest.FixtureRequest) -> tuple[rc.TubeMPC, object]:
    c = case(request.param)
    return rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs()), c


def test_matches_cvxpy_at_feasible_states(tube: tuple[rc.TubeMPC, object]) -> None:
    ctrl, c = tube
    rng = np.random.default_rng(3)
    F = ctrl.feasible_set(region=rc.Box(-6 * np.ones(ctrl.nx), 6 * np.ones(ctrl.nx))) if ctrl.nx <= 2 else None
    checked = 0
    for x in [c.x0, *(rng.uniform(-3, 3, ctrl.nx) for _ in range(20))]:
        sol = ctrl.replace().solve(x)
        if not sol.ok:
            if F is not None:
                assert not F.contains(x, tol=-1e-6)  # infeasible for the QP: outside the projected set
            continue
        u_ref, cost_ref = tube_reference(ctrl, x)
        np.testing.assert_allclose(sol.u, u_ref, atol=1e-5)
        assert sol.cost == pytest.approx(cost_ref, rel=1e-6, abs=1e-7)
        if F is not None:
            assert F.contains(x, tol=1e-7)
        checked += 1
    assert checked >= 5


def test_error_set_brackets_the_support_series() -> None:
    c = case("notes")
    eps = 1e-4
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, epsilon=eps, **c.kwargs())
    A_K = ctrl.model.A + ctrl.model.B @ ctrl.K
    half = np.array([0.01, 0.1])
    for angle in np.linspace(0, 2 * np.pi, 24, endpoint=False):
        d = np.array([np.cos(angle), np.sin(angle)])
        series, power = 0.0, np.eye(2)
        for _ in range(400):  # h_F(d) = sum_i h_W((A_K^i)' d), closed form for the box
            series += float(np.abs(power.T @ d) @ half)
            power = A_K @ power
        h = float(ctrl.error_set.support(d))
        assert series - 1e-9 <= h <= series + eps * np.abs(d).sum() + 1e-9


def test_certificate_holds_on_every_example(tube: tuple[rc.TubeMPC, object]) -> None:
    ctrl, _ = tube
    cert = ctrl.certificate()
    assert cert.ok, cert
    assert len(cert.checks) == 5


def test_certificate_reports_a_terminal_set_that_is_not_invariant() -> None:
    c = case("notes")
    bad = rc.Box([-2.0, -2.0], [2.0, 2.0])  # A_K maps parts of this box outside it
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, weights=c.weights,
                      constraints=rc.Constraints(x=c.X, u=c.U, terminal_set=bad))
    cert = ctrl.certificate()
    assert not cert.ok
    failed = [chk.name for chk in cert.checks if not chk.ok]
    assert any("terminal" in name for name in failed)


def test_mayne_example_keeps_the_tube_under_vertex_disturbances() -> None:
    c = case("mayne")
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    A, B = c.plant.A, c.plant.B
    V = c.W.vertices()
    rng = np.random.default_rng(0)
    x = c.x0.copy()
    for t in range(40):
        sol = ctrl.solve(x)
        assert sol.ok, t
        assert ctrl.error_set.contains(x - sol.X[0], tol=1e-7)         # x in xbar_0 + E
        assert abs(sol.u[0]) <= 1 + 1e-9
        x = A @ x + B @ sol.u + V[rng.integers(len(V))]
        assert x[1] <= 2 + 1e-9
    # converged: the nominal state is at the origin and x is in E
    assert np.allclose(ctrl.solve(x).X[0], 0, atol=1e-6)
    assert ctrl.error_set.contains(x, tol=1e-7)


def test_applied_law_is_nominal_input_plus_feedback() -> None:
    c = case("notes")
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    sol = ctrl.solve(c.x0)
    np.testing.assert_allclose(sol.u, sol.U[0] + ctrl.K @ (c.x0 - sol.X[0]), atol=1e-12)
    np.testing.assert_allclose(sol.X[1:], (c.plant.A @ sol.X[:-1].T + c.plant.B @ sol.U.T).T, atol=1e-12)


def test_fallback_replays_the_planned_feedback() -> None:
    c = case("notes")
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, on_failure="fallback", **c.kwargs())
    first = ctrl.solve(c.x0)
    far = np.array([40.0, 40.0])  # outside X: infeasible
    sol = ctrl.solve(far)
    assert sol.status is rc.Status.FALLBACK and sol.cause is rc.Status.INFEASIBLE
    np.testing.assert_allclose(sol.u, first.U[1] + ctrl.K @ (far - first.X[1]), atol=1e-12)
    strict = ctrl.replace(on_failure="raise")
    assert strict.solve(far).status is rc.Status.INFEASIBLE
    with pytest.raises(InfeasibleError):
        strict(far)


def test_pickles_as_its_arguments() -> None:
    c = case("notes")
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    copy = pickle.loads(pickle.dumps(ctrl))
    np.testing.assert_allclose(copy(c.x0), ctrl(c.x0), atol=1e-12)


def test_given_error_set_is_checked() -> None:
    c = case("notes")
    with pytest.raises(InvalidParameterError, match="error_set"):
        rc.TubeMPC(c.plant, c.W, c.horizon, error_set=rc.Box([-0.01, -0.01], [0.01, 0.01]), **c.kwargs())
    good = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs()).error_set * 1.5
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, error_set=good, **c.kwargs())
    assert ctrl.certificate().ok


def test_rejects_reference_and_measured_disturbance() -> None:
    c = case("notes")
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    with pytest.raises(InvalidParameterError, match="r and v"):
        ctrl.solve(c.x0, r=[1.0])


SKEWED_W = rc.Box([-0.01, -0.02], [0.03, 0.1])  # not symmetric: h_W(d) != h_W(-d), so the sign of K E matters


def _support_by_lp(E: rc.Polytope, d: np.ndarray) -> float:
    """max d' e over {E.A e <= E.b}, by HiGHS through SciPy (not recede's own support function)."""
    res = linprog(-d, A_ub=E.A, b_ub=E.b, bounds=[(None, None)] * d.size, method="highs")
    assert res.status == 0, res.message
    return float(-res.fun)


@pytest.mark.parametrize("name", ["notes", "mayne"])
def test_tightened_sets_row_by_row_under_a_skewed_disturbance(name: str) -> None:
    c = case(name)
    ctrl = rc.TubeMPC(c.plant, SKEWED_W, c.horizon, **c.kwargs())
    E, K = ctrl.error_set, ctrl.K
    assert isinstance(E, rc.Polytope)
    # U = {|u| <= 1}: rows f = +1, -1; U - K E has rows f u <= 1 - max_{e in E} f K e
    Ubar = ctrl.tightened_input_set
    for f in (np.array([1.0]), np.array([-1.0])):
        want = 1.0 - _support_by_lp(E, K.T @ f)
        assert float(Ubar.support(f)) == pytest.approx(want, abs=1e-7)
    h_plus, h_minus = _support_by_lp(E, K[0]), _support_by_lp(E, -K[0])
    assert abs(h_plus - h_minus) > 0.05  # the skew is large enough that a sign slip shows
    # X - E, row by row
    Xbar = ctrl.tightened_state_set
    P = c.X if isinstance(c.X, rc.Polytope) else c.X.to_polytope()
    for a, b in zip(P.A, P.b):
        assert float(Xbar.support(a)) == pytest.approx(b - _support_by_lp(E, a), abs=1e-7)
    assert ctrl.certificate().ok


def test_skewed_disturbance_keeps_the_constraints_at_its_vertices() -> None:
    c = case("mayne")  # reaches |u| = 1 from x0 = (-5, -2)
    ctrl = rc.TubeMPC(c.plant, SKEWED_W, c.horizon, **c.kwargs())
    A, B = c.plant.A, c.plant.B
    V = SKEWED_W.vertices()
    largest = 0.0
    for seed in range(4):
        rng = np.random.default_rng(seed)
        x = c.x0.copy()
        for t in range(30):
            sol = ctrl.solve(x)
            assert sol.ok, (seed, t)
            assert ctrl.error_set.contains(x - sol.X[0], tol=1e-7)
            assert abs(sol.u[0]) <= 1 + 1e-7, (seed, t, sol.u)
            largest = max(largest, abs(float(sol.u[0])))
            x = A @ x + B @ sol.u + V[rng.integers(len(V))]
            assert x[1] <= 2 + 1e-7, (seed, t, x)
    assert largest > 0.99  # the input constraint is reached, so the tightening is what keeps it


TUBE_CHECKS = ["E robustly invariant: (A + B K) E + W inside E",
               "state tightening: (X - E) + E inside X",
               "input tightening: (U - K E) + K E inside U",
               "terminal set inside X - E",
               "terminal set invariant for A + B K with K Xf inside U - K E"]


@pytest.mark.parametrize("name", ["notes", "four"])  # E as a polytope, and as a zonotope (nx > 3)
def test_certificate_names_its_checks_and_reports_them(name: str) -> None:
    c = case(name)
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    cert = ctrl.certificate()
    assert cert.controller == "TubeMPC"
    assert [chk.name for chk in cert.checks] == TUBE_CHECKS
    text = repr(cert)
    assert text.splitlines()[0] == f"RobustCertificate(TubeMPC: ok, worst margin {cert.worst:.3g})"
    for chk, line in zip(cert.checks, text.splitlines()[1:]):
        assert line == f"  [ok] {chk.name}: margin {chk.margin:.3g} (tolerance {chk.tolerance:.1e}; {chk.detail})"
    assert cert.worst == min(chk.margin for chk in cert.checks)


def test_certificate_catches_an_error_set_that_is_not_robustly_invariant() -> None:
    """E shrunk to half is still invariant without W, but not with it: the RPI check must include W."""
    c = case("notes")
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    object.__setattr__(ctrl, "error_set", ctrl.error_set * 0.5)  # simulate a wrong E behind the certificate
    cert = ctrl.certificate()
    failed = [chk.name for chk in cert.checks if not chk.ok]
    assert TUBE_CHECKS[0] in failed
    assert not cert.ok and "FAILED" in repr(cert) and "[FAIL] " + TUBE_CHECKS[0] in repr(cert)


def test_solution_is_frozen_and_predicts_states_and_outputs() -> None:
    c = case("notes")
    plant = rc.LinearSystem(c.plant.A, c.plant.B, [[1.0, 0.5]], dt=1.0)  # one output: Y = C X differs from X
    ctrl = rc.TubeMPC(plant, c.W, c.horizon, weights=c.weights, constraints=c.constraints)
    sol = ctrl.solve(c.x0)
    assert sol.ok and isinstance(sol.iterations, int) and sol.iterations >= 1
    assert sol.X.shape == (c.horizon + 1, 2) and sol.Y.shape == (c.horizon + 1, 1)
    np.testing.assert_allclose(sol.Y, sol.X @ np.array([[1.0], [0.5]]), atol=1e-12)
    for array in (sol.U, sol.X, sol.Y):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0.0
