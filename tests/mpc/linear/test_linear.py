"""LinearMPC: the notes' numbers, the theory's guarantees, previews, delays, failures, bad input."""

import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InfeasibleError, InvalidParameterError, RecedeError, UnknownParameterError

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

A2 = np.array([[1.0, 1.0], [0.0, 1.0]])
B2 = np.array([[0.0], [1.0]])
C2 = np.array([[1.0, 0.0]])


def double_integrator():
    return rc.LinearSystem(A2, B2, C2, dt=1.0)


def notes_mpc(**constraints):
    # the notes sum y_k^2 for k = 0..N-1 and add x_N' P x_N (P = I): Qy = 1 with terminal P - C'C
    return rc.LinearMPC(double_integrator(), 2,
                        weights=rc.Weights(y=1.0, u=0.1, terminal=np.eye(2) - C2.T @ C2),
                        constraints=rc.Constraints(u=(-1, 1), **constraints))


def test_notes_double_integrator_matrices():
    mpc = notes_mpc()
    qp = mpc.qp
    np.testing.assert_allclose(qp.H, [[4.2, 2.0], [2.0, 2.2]], atol=1e-12)
    np.testing.assert_allclose(qp.F[mpc.layout.x], [[2.0, 0.0], [6.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(qp.Y[mpc.layout.x, mpc.layout.x], [[4.0, 6.0], [6.0, 12.0]], atol=1e-12)
    G, W, S = qp.one_sided()
    np.testing.assert_allclose(G, [[1, 0], [0, 1], [-1, 0], [0, -1]])
    np.testing.assert_allclose(W, np.ones(4))
    np.testing.assert_allclose(S, 0.0)


def test_notes_double_integrator_state_constraint():
    # the notes add x2 >= -1 at k = 1: row -u0 <= 1 + x2(t); our constraint holds for k = 1..N, so the
    # k = 2 row (-u0 - u1 <= 1 + x2(t)) is there as well
    mpc = notes_mpc(x=((-np.inf, -1.0), None))
    G, W, S = mpc.qp.one_sided()
    Sx = S[:, mpc.layout.x]
    rows = {tuple(np.round(np.concatenate([g, [w], s]), 12)) for g, w, s in zip(G, W, Sx)}
    assert (-1.0, 0.0, 1.0, 0.0, 1.0) in rows
    assert (-1.0, -1.0, 1.0, 0.0, 1.0) in rows
    assert len(rows) == 6


def test_notes_double_integrator_lqr_terminal_weight():
    # the notes' slide (MPC = LQR): P from the DARE and H, F normalised by max svd(H); its printed
    # numbers are those of R = 0.1 (the slide's text says 1/100); its F is our F transposed
    A, C = A2, C2
    P = rc.dare(A, B2, C.T @ C, np.array([[0.1]]))
    np.testing.assert_allclose(P, [[2.1429, 1.2246], [1.2246, 1.3998]], atol=3e-4)
    mpc = rc.LinearMPC(double_integrator(), 2, weights=rc.Weights(y=1.0, u=0.1, terminal="lqr"),
                       constraints=rc.Constraints(u=(-1, 1)))
    np.testing.assert_allclose(mpc.P, P - C.T @ C, atol=1e-12)
    scale = np.linalg.svd(mpc.qp.H, compute_uv=False).max()
    np.testing.assert_allclose(mpc.qp.H / scale, [[0.8365, 0.3603], [0.3603, 0.2059]], atol=1e-4)
    np.testing.assert_allclose(mpc.qp.F[mpc.layout.x].T / scale, [[0.4624, 1.2852], [0.1682, 0.5285]], atol=1e-4)


def test_unconstrained_solution_is_batch_least_squares():
    mpc = rc.LinearMPC(double_integrator(), 2, weights=rc.Weights(y=1.0, u=0.1, terminal=np.eye(2) - C2.T @ C2))
    H, F = np.array([[4.2, 2.0], [2.0, 2.2]]), np.array([[2.0, 0.0], [6.0, 2.0]])
    for x in ([1.0, 0.0], [-0.3, 0.7]):
        sol = mpc.solve(x)
        np.testing.assert_allclose(sol.U[:, 0], -np.linalg.solve(H, F.T @ np.array(x)), atol=1e-10)
        # cost check against the notes' sum (y_k^2 for k=1, 0.1 u_k^2, x_2'x_2) plus nothing at k = 0
        x1 = A2 @ x + B2[:, 0] * sol.U[0, 0]
        x2 = A2 @ x1 + B2[:, 0] * sol.U[1, 0]
        assert sol.cost == pytest.approx(x1[0] ** 2 + 0.1 * (sol.U ** 2).sum() + x2 @ x2, abs=1e-10)
        np.testing.assert_allclose(sol.X, [x, x1, x2], atol=1e-12)
        np.testing.assert_allclose(sol.Y[:, 0], [x[0], x1[0], x2[0]], atol=1e-12)


@pytest.mark.parametrize("horizon", [1, 4, 15])
@pytest.mark.parametrize("formulation", ["condensed", "sparse"])
def test_terminal_lqr_makes_unconstrained_mpc_equal_lqr(horizon, formulation):
    rng = np.random.default_rng(horizon)
    A = rng.normal(size=(3, 3)) * 0.6
    B = rng.normal(size=(3, 2))
    C = rng.normal(size=(1, 3))
    plant = rc.LinearSystem(A, B, C, dt=0.1)
    Qy, Qx, Ru = np.array([[2.0]]), np.diag([1.0, 0.5, 0.1]), np.diag([0.3, 0.2])
    mpc = rc.LinearMPC(plant, horizon, weights=rc.Weights(y=Qy, x=Qx, u=Ru, terminal="lqr"), formulation=formulation)
    K, _ = rc.dlqr(A, B, Qx + C.T @ Qy @ C, Ru)
    for x in rng.normal(size=(4, 3)):
        np.testing.assert_allclose(mpc(x), K @ x, atol=1e-8)


def test_terminal_lqr_needs_definite_input_weight():
    with pytest.raises(InvalidParameterError, match="terminal='lqr' needs Weights.u"):
        rc.LinearMPC(double_integrator(), 3, weights=rc.Weights(y=1.0, du=1.0, terminal="lqr"))


def test_control_horizon_blocks_moves():
    mpc = rc.LinearMPC(double_integrator(), 6, control_horizon=2, weights=rc.Weights(y=1.0, du=0.1),
                       constraints=rc.Constraints(u=(-1, 1)))
    sol = mpc.solve([3.0, 0.0], r=[0.0])
    assert mpc.qp.n_variables == 2
    np.testing.assert_allclose(sol.U[2:], np.repeat(sol.U[1:2], 4, axis=0))


def test_reference_preview_is_anticipated_and_held():
    mpc = rc.LinearMPC(double_integrator(), 5, weights=rc.Weights(y=1.0, du=0.5))
    step_later = np.array([[0.0], [0.0], [1.0]])
    sol_preview = mpc.solve([0.0, 0.0], r=step_later)
    sol_held = mpc.solve([0.0, 0.0], r=[1.0])
    sol_padded = mpc.solve([0.0, 0.0], r=np.array([[0.0], [0.0], [1.0], [1.0], [1.0]]))
    np.testing.assert_allclose(sol_preview.U, sol_padded.U, atol=1e-10)
    assert 0.0 < sol_preview.u[0] < sol_held.u[0]  # it moves early, but less than for a step now


def test_measured_disturbance_is_compensated():
    plant = rc.LinearSystem(np.array([[0.9]]), np.array([[1.0]]), dt=1.0, Bv=np.array([[1.0]]))
    mpc = rc.LinearMPC(plant, 5, weights=rc.Weights(y=1.0, u=1e-6))
    # to keep y at 0 against v = 0.5 the input must cancel it: u = -v
    np.testing.assert_allclose(mpc([0.0], r=[0.0], v=[0.5]), [-0.5], atol=1e-4)
    preview = np.array([[0.0], [0.5]])
    assert mpc([0.0], r=[0.0], v=preview)[0] == pytest.approx(0.0, abs=1e-4)  # v(t) = 0 now


@pytest.mark.parametrize("delay", [1, 3])
def test_input_delay_compensation_matches_delay_free_loop(delay):
    plant = double_integrator()
    delayed = plant.with_input_delay(delay)
    weights = rc.Weights(y=1.0, u=0.05, terminal="lqr")
    base = rc.LinearMPC(plant, 8, weights=weights, constraints=rc.Constraints(u=(-0.5, 0.5)))
    comp = rc.LinearMPC(plant, 8, weights=weights, constraints=rc.Constraints(u=(-0.5, 0.5)), input_delay=delay)
    assert comp.nx == plant.nx + delay
    # with a perfect model, the compensated loop is the delay-free loop shifted by `delay` steps
    x_free, x_del = np.array([2.0, 0.0]), np.concatenate([[2.0, 0.0], np.zeros(delay)])
    for _ in range(delay):  # the queue holds zeros first: the delay-free loop starts at x(t+d)
        x_free = plant.step(x_free, [0.0])
    for _ in range(20):
        u_free, u_del = base(x_free), comp(x_del)
        np.testing.assert_allclose(u_del, u_free, atol=1e-8)
        x_free, x_del = plant.step(x_free, u_free), delayed.step(x_del, u_del)


def test_delay_without_compensation_is_worse():
    plant = double_integrator()
    delayed = plant.with_input_delay(2)
    weights = rc.Weights(y=1.0, u=0.05, terminal="lqr")
    naive = rc.LinearMPC(plant, 8, weights=weights)
    comp = rc.LinearMPC(plant, 8, weights=weights, input_delay=2)
    def cost(ctrl, use_queue):
        x = np.array([2.0, 0.0, 0.0, 0.0])
        total = 0.0
        for _ in range(30):
            u = ctrl(x if use_queue else x[:2])
            x = delayed.step(x, u)
            total += x[0] ** 2
        return total
    assert cost(comp, True) < 0.8 * cost(naive, False)


def test_soft_output_constraint_reports_slack():
    plant = double_integrator()
    hard = rc.LinearMPC(plant, 5, weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(u=(-0.2, 0.2), x=((-np.inf, -1.0), None)))
    assert hard.solve([0.0, -3.0], r=[0.0]).status is rc.Status.INFEASIBLE
    soft = rc.LinearMPC(plant, 5, weights=rc.Weights(y=1.0, u=0.1),
                        constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0), soft={"y": 1e4}))
    sol = soft.solve([1.5, 0.0], r=[0.0])
    assert sol.ok and sol.slack > 0.1
    assert np.max(np.abs(sol.Y[1:, 0])) <= 1.0 + sol.slack + 1e-8


def test_infeasible_raise_and_fallback():
    plant = double_integrator()
    kwargs = dict(weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0)))
    strict = rc.LinearMPC(plant, 5, **kwargs)
    bad = [0.0, 3.0]  # moving at 3/step with |u| <= 0.2: y leaves the band
    sol = strict.solve(bad, r=[0.0])
    assert sol.status is rc.Status.INFEASIBLE and not sol.usable and np.isnan(sol.u).all()
    with pytest.raises(InfeasibleError, match="INFEASIBLE"):
        strict(bad, r=[0.0])
    with pytest.raises(InfeasibleError):
        sol.raise_for_status()
    lenient = rc.LinearMPC(plant, 5, on_failure="fallback", **kwargs)
    first = lenient.solve([0.5, 0.0], r=[0.0])
    assert first.ok
    second = lenient.solve(bad, r=[0.0])
    assert second.status is rc.Status.FALLBACK and second.cause is rc.Status.INFEASIBLE
    np.testing.assert_allclose(second.u, first.U[1])
    assert "plan" in second.message and -0.2 <= second.u[0] <= 0.2
    np.testing.assert_allclose(lenient(bad, r=[0.0]), first.U[2])
    assert second.X.shape == (6, 2) and np.isfinite(second.X).all()
    fresh = lenient.replace()
    no_plan = fresh.solve(bad, r=[0.0], u_prev=[0.7])
    assert no_plan.status is rc.Status.FALLBACK and no_plan.u[0] == pytest.approx(0.2)


def test_replace_returns_new_controller_and_keeps_original():
    mpc = notes_mpc()
    longer = mpc.replace(horizon=5)
    assert longer.horizon == 5 and mpc.horizon == 2
    with pytest.raises(UnknownParameterError, match="Did you mean 'horizon'"):
        mpc.replace(horizn=3)
    with pytest.raises(AttributeError):
        mpc.horizon = 3
    with pytest.raises(ValueError):
        mpc.qp.H[0, 0] = 1.0


def test_results_are_deterministic_and_solution_frozen():
    mpc = notes_mpc()
    a, b = mpc.solve([0.7, -0.2]), mpc.solve([0.7, -0.2])
    np.testing.assert_array_equal(a.U, b.U)
    with pytest.raises(AttributeError):
        a.u = np.zeros(1)
    assert "OPTIMAL" in repr(a) and "horizon=2" in repr(mpc)


BAD_CASES = [
    ("model", lambda: rc.LinearMPC("plant", 3), InvalidParameterError, "'model' parameter of LinearMPC"),
    ("horizon 0", lambda: rc.LinearMPC(double_integrator(), 0), InvalidParameterError, "'horizon' parameter"),
    ("horizon float", lambda: rc.LinearMPC(double_integrator(), 2.5), InvalidParameterError, "must be an int"),
    ("control_horizon > horizon", lambda: rc.LinearMPC(double_integrator(), 3, control_horizon=4),
     InvalidParameterError, "'control_horizon' parameter of LinearMPC must be an int >= 1 and <= 3"),
    ("unknown keyword", lambda: rc.LinearMPC(double_integrator(), 3, horizn=3), UnknownParameterError, "horizn"),
    ("formulation", lambda: rc.LinearMPC(double_integrator(), 3, formulation="dense"), InvalidParameterError, "'formulation'"),
    ("solver", lambda: rc.LinearMPC(double_integrator(), 3, solver="qpoases"), InvalidParameterError, "'solver'"),
    ("on_failure", lambda: rc.LinearMPC(double_integrator(), 3, on_failure="ignore"), InvalidParameterError, "'on_failure'"),
    ("weight shape", lambda: rc.LinearMPC(double_integrator(), 3, weights=rc.Weights(y=[1, 2])), Exception, "Weights.y"),
    ("weight non-PSD", lambda: rc.Weights(x=[[1, 0], [0, -0.3]]), InvalidParameterError, "min eigenvalue -0.3"),
    ("weight negative diagonal", lambda: rc.Weights(u=[-1.0]), InvalidParameterError, "Weights.u"),
    ("weight NaN", lambda: rc.Weights(y=np.nan), InvalidParameterError, "Weights.y must be finite"),
    ("weight unknown keyword", lambda: rc.Weights(dy=1), UnknownParameterError, "dy"),
    ("terminal string", lambda: rc.Weights(terminal="dare"), InvalidParameterError, "'lqr'"),
    ("bounds lo > hi", lambda: rc.Constraints(u=(1, -1)), InvalidParameterError, "lo > hi"),
    ("bounds NaN", lambda: rc.Constraints(y=(np.nan, 1)), InvalidParameterError, "NaN"),
    ("bounds size", lambda: rc.LinearMPC(double_integrator(), 3, constraints=rc.Constraints(u=([-1, -1], [1, 1]))),
     DimensionError, "Constraints.u"),
    ("bounds form", lambda: rc.Constraints(u=(1, 2, 3)), InvalidParameterError, "pair"),
    ("polytope dim", lambda: rc.LinearMPC(double_integrator(), 3, constraints=rc.Constraints(x=rc.Polytope(np.eye(3), np.ones(3)))),
     DimensionError, "Polytope of dimension 3"),
    ("soft key", lambda: rc.Constraints(u=(-1, 1), soft={"u": 1.0}), InvalidParameterError, "soft keys"),
    ("soft rho", lambda: rc.Constraints(y=(-1, 1), soft={"y": -1.0}), InvalidParameterError, "rho"),
    ("soft without bound", lambda: rc.Constraints(soft={"y": 1.0}), InvalidParameterError, "no 'y' constraint"),
    ("du excludes zero", lambda: rc.LinearMPC(double_integrator(), 3, constraints=rc.Constraints(du=(0.1, 1))),
     InvalidParameterError, "du = 0"),
    ("terminal set", lambda: rc.Constraints(terminal_set="box"), InvalidParameterError, "terminal_set"),
    ("constraints unknown keyword", lambda: rc.Constraints(z=1), UnknownParameterError, "'z'"),
    ("D nonzero", lambda: rc.LinearMPC(rc.LinearSystem(A2, B2, C2, [[1.0]], dt=1.0), 3), InvalidParameterError, "D = 0"),
    ("u_ref size", lambda: rc.LinearMPC(double_integrator(), 3, u_ref=[1, 2]), DimensionError, "u_ref"),
]


@pytest.mark.parametrize(("case", "make", "error", "match"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_input_raises_clear_recede_error(case, make, error, match):
    with pytest.raises(error, match=match) as info:
        make()
    assert isinstance(info.value, RecedeError)


SOLVE_CASES = [
    ("x shape", dict(x=[1.0, 2.0, 3.0]), DimensionError, r"x of LinearMPC.solve must have shape \(2,\)"),
    ("x NaN", dict(x=[np.nan, 0.0]), InvalidParameterError, "x of LinearMPC.solve must be finite"),
    ("r shape", dict(x=[0.0, 0.0], r=[1.0, 2.0]), DimensionError, "r of LinearMPC.solve"),
    ("r NaN", dict(x=[0.0, 0.0], r=[np.nan]), InvalidParameterError, "r of LinearMPC.solve must be finite"),
    ("u_prev shape", dict(x=[0.0, 0.0], u_prev=[0.0, 0.0]), DimensionError, "u_prev"),
    ("v without disturbance", dict(x=[0.0, 0.0], v=[1.0]), InvalidParameterError, "nv = 0"),
    ("unknown keyword", dict(x=[0.0, 0.0], ref=[1.0]), UnknownParameterError, "ref"),
]


@pytest.mark.parametrize(("case", "kwargs", "error", "match"), SOLVE_CASES, ids=[c[0] for c in SOLVE_CASES])
def test_bad_solve_arguments(case, kwargs, error, match):
    mpc = rc.LinearMPC(double_integrator(), 3, weights=rc.Weights(y=1.0, du=0.1))
    with pytest.raises(error, match=match):
        mpc.solve(**kwargs)


def test_reference_without_output_weight_is_rejected():
    mpc = rc.LinearMPC(double_integrator(), 3, weights=rc.Weights(x=1.0, u=0.1))
    with pytest.raises(InvalidParameterError, match="no output weight"):
        mpc.solve([0.0, 0.0], r=[1.0])


def test_singular_hessian_warns():
    with pytest.warns(rc.errors.RecedeWarning, match="singular"):
        rc.LinearMPC(double_integrator(), 3, weights=rc.Weights(x=[1.0, 0.0]), constraints=rc.Constraints(u=(-1, 1)))


def test_bounds_view_is_resolved_and_independent():
    mpc = rc.LinearMPC(double_integrator(), 3, weights=rc.Weights(y=1.0, du=0.1),
                       constraints=rc.Constraints(u=0.5, y=(None, 2.0)))
    b = mpc.bounds
    np.testing.assert_array_equal(b["u"][0], [-0.5])
    assert b["y"][0][0] == -np.inf and b["y"][1][0] == 2.0 and b["x"][0].shape == (2,)
    b["u"][0][0] = 9.0
    assert mpc.bounds["u"][0][0] == -0.5


# -- long horizons on an unstable plant (AFTI-16, the README's design) -------------------------------------
DAQP_TOL = 1e-6  # DAQP's default primal tolerance: moves are compared at 10x it


def afti16_mpc(horizon, **kw):
    plant = rc.examples.afti16_plant()
    return rc.LinearMPC(plant, horizon, control_horizon=3, weights=rc.Weights(y=[100, 100], du=[1e-4, 1e-4]),
                        constraints=rc.Constraints(u=(-25, 25), y=([-0.5, -np.inf], [0.5, np.inf]), soft={"y": 1e5}),
                        **kw)


@pytest.mark.parametrize("horizon", [100, 200])
def test_long_horizon_on_an_unstable_plant_solves_every_step_by_default(horizon):
    """Condensing AFTI-16 (spectral radius 1.31 per step) over 100 or 200 steps loses the input weights to
    round-off; the default formulation keeps the states instead, silently, and every step is OPTIMAL."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mpc = afti16_mpc(horizon)
    assert mpc.formulation == "sparse"
    sparse = afti16_mpc(horizon, formulation="sparse")
    plant = mpc.model
    x, u, r = np.zeros(4), np.zeros(2), np.array([0.0, 10.0])
    for _ in range(80):
        sol = mpc.solve(x, r=r, u_prev=u)
        assert sol.ok, sol.message
        np.testing.assert_allclose(sol.u, sparse.solve(x, r=r, u_prev=u).u, atol=1e-6)
        assert np.all(np.abs(sol.u) <= 25 + 1e-9)
        u = sol.u
        x = plant.step(x, u)
    np.testing.assert_allclose(plant.output(x), r, atol=0.05)  # pitch reached 10 deg, attack back near 0


def test_condensing_a_long_unstable_horizon_warns_with_the_cause():
    with pytest.warns(rc.errors.RecedeWarning, match=r"spectral radius 1\.31.*formulation='sparse'"):
        mpc = afti16_mpc(100, formulation="condensed")
    assert mpc.formulation == "condensed"
    assert afti16_mpc(10).formulation == "condensed"  # the README's horizon condenses, as before


def test_sparse_daqp_agrees_with_an_independent_route():
    """The sparse form's Hessian is singular (unweighted states); DAQP solves it exactly once the equalities'
    penalty makes it definite. At N = 30 (auto picks sparse) the moves match cvxpy + Clarabel."""
    from mpc.reference_cvxpy import ReferenceMPC
    mpc = afti16_mpc(30)
    assert mpc.formulation == "sparse"
    ref = ReferenceMPC(mpc.model, 30, 3, Qy=np.diag([100.0, 100.0]), Rdu=np.diag([1e-4, 1e-4]),
                       bounds={"u": (-25, 25), "y": ([-0.5, -np.inf], [0.5, np.inf])}, soft=1e5)
    condensed = afti16_mpc(10, formulation="condensed")
    sparse10 = afti16_mpc(10, formulation="sparse")
    x, u, r = np.zeros(4), np.zeros(2), np.array([0.0, 10.0])
    for _ in range(40):
        want = ref.solve(x, r, u, None)
        sol = mpc.solve(x, r=r, u_prev=u)
        assert sol.ok
        np.testing.assert_allclose(sol.u, want.u0, atol=10 * DAQP_TOL)
        np.testing.assert_allclose(sparse10.solve(x, r=r, u_prev=u).u, condensed.solve(x, r=r, u_prev=u).u,
                                   atol=10 * DAQP_TOL)
        u = want.u0
        x = mpc.model.step(x, u)


def test_an_inaccurate_solve_keeps_its_point_and_follows_the_policy(monkeypatch):
    from recede.qp import QPResult
    mpc = afti16_mpc(10)
    good = mpc.solve(np.zeros(4), r=[0, 10], u_prev=[0, 0])

    def inexact(theta, active=True):
        return QPResult(np.asarray(good.U[:3].ravel().tolist() + [0.0]), 0.0, rc.Status.INACCURATE, 3, 1e-5, (),
                        "DAQP exit flag 4: optimal but inexact")

    for on_failure in ("raise", "fallback"):
        ctrl = mpc.replace(on_failure=on_failure)
        ctrl.solve(np.zeros(4), r=[0, 10], u_prev=[0, 0])  # an optimal plan for the fallback to shift
        object.__setattr__(ctrl, "_backend", type("B", (), {"solve": staticmethod(inexact)})())
        sol = ctrl.solve(np.zeros(4), r=[0, 10], u_prev=[0, 0])
        assert np.isfinite(sol.u).all() and not sol.ok
        if on_failure == "raise":
            assert sol.status is rc.Status.INACCURATE and np.isfinite(sol.cost)
            np.testing.assert_allclose(sol.u, good.u)
            with pytest.raises(rc.errors.SolverError, match="INACCURATE"):
                ctrl(np.zeros(4), r=[0, 10], u_prev=[0, 0])
        else:
            assert sol.status is rc.Status.FALLBACK and sol.cause is rc.Status.INACCURATE


def test_wrong_size_u_prev_is_rejected_even_when_unused():
    mpc = rc.LinearMPC(double_integrator(), 3, weights=rc.Weights(y=1.0, u=0.1))  # no du term: u_prev unused
    assert mpc.layout.u_prev is None
    with pytest.raises(DimensionError, match=r"u_prev of LinearMPC.solve must have shape \(1,\)"):
        mpc.solve([0.0, 0.0], u_prev=[0.0, 0.0])
    mpc.solve([0.0, 0.0], u_prev=[0.0])
    tube = rc.TubeMPC(double_integrator(), disturbance=rc.Box([-0.1, -0.1], [0.1, 0.1]), horizon=5,
                      weights=rc.Weights(x=[1.0, 1.0], u=1.0),
                      constraints=rc.Constraints(x=([-5, -5], [5, 5]), u=(-1, 1)))
    with pytest.raises(DimensionError, match="u_prev"):
        tube.solve([0.0, 0.0], u_prev=[0.0, 0.0])


def test_missing_required_argument_is_a_recede_error():
    with pytest.raises(rc.errors.MissingParameterError, match=r"LinearSystem needs .*'dt' \(the sample time"):
        rc.LinearSystem(A2, B2)
    with pytest.raises(TypeError):  # also a TypeError, as Python's own
        rc.LinearMPC(double_integrator())

@pytest.mark.parametrize("delay", [2, 3])
def test_input_delay_default_u_prev_is_the_newest_queued_input(delay):
    """The queue in the state is oldest first; the default u_prev of the du terms is u(t-1), its last entry."""
    plant = double_integrator()
    weights = rc.Weights(y=1.0, u=0.05, du=2.0)
    mpc = rc.LinearMPC(plant, 8, weights=weights, constraints=rc.Constraints(u=(-0.5, 0.5)), input_delay=delay)
    queue = np.linspace(-0.2, 0.15, delay)  # u(t-d), ..., u(t-1): all different
    x = np.concatenate([[0.3, -0.1], queue])
    newest, oldest = queue[-1:], queue[:1]
    np.testing.assert_allclose(mpc(x), mpc(x, u_prev=newest), atol=1e-9)
    assert np.all(np.abs(mpc(x)) < 0.5 - 1e-3)  # unsaturated, so the du term shapes the move
    assert abs(mpc(x)[0] - mpc(x, u_prev=oldest)[0]) > 1e-3
    # and in closed loop: the compensated loop equals the delay-free loop fed its own last input
    base = rc.LinearMPC(plant, 8, weights=weights, constraints=rc.Constraints(u=(-0.5, 0.5)))
    delayed = plant.with_input_delay(delay)
    x_del = x.copy()
    x_free = x[:2].copy()
    for j in range(delay):  # the delay-free loop starts at x(t+d), after the queued inputs act
        x_free = plant.step(x_free, queue[j:j + 1])
    u_last = newest
    for _ in range(15):
        u_free, u_del = base(x_free, u_prev=u_last), mpc(x_del)
        np.testing.assert_allclose(u_del, u_free, atol=1e-8)
        x_free, x_del, u_last = plant.step(x_free, u_free), delayed.step(x_del, u_del), u_free


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_active_set_is_tight_when_some_rows_hold_no_input(solver):
    """y_1 = x1 + x2 does not depend on u_0 (C B = 0): its rows are conditions on theta alone."""
    from support.qp_cases import assert_active_set_is_tight
    mpc = rc.LinearMPC(double_integrator(), 6, weights=rc.Weights(y=1.0, u=0.1),
                       constraints=rc.Constraints(u=(-0.5, 0.5), y=(-1.0, 1.0)), solver=solver)
    A = mpc.qp.A.toarray() if hasattr(mpc.qp.A, "toarray") else np.asarray(mpc.qp.A)
    theta_only = np.flatnonzero(~np.any(A != 0.0, axis=1))
    assert theta_only.size  # the problem has theta-only rows
    nz = mpc.qp.n_variables
    after = 0
    for x in ([0.0, 0.0], [0.5, 0.2], [-0.5, 0.0]):
        sol = mpc.solve(np.array(x), r=[2.0])  # a reference beyond the bound: the output rows are active
        assert sol.ok
        theta = mpc.parameters(np.array(x), r=[2.0])
        z = np.asarray(sol.U)[:mpc.control_horizon].ravel()
        assert z.size == nz
        assert_active_set_is_tight(mpc.qp, theta, z, sol.active_set, 1e-6)
        after += sum(i - nz > theta_only.min() for i in sol.active_set)
    assert after > 0  # rows numbered after a theta-only row are among the active ones
