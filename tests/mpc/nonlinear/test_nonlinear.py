"""NonlinearMPC against IPOPT (an independent transcription), against LinearMPC, in closed loop, and its errors."""

import pickle
import warnings

import casadi as ca
import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InfeasibleError, InvalidParameterError, RecedeWarning
from recede.examples import quadcopter_system
from recede.systems import NonlinearSystem
from support.tolerances import DAQP_PRIMAL_TOL, SAFETY

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

G = 9.81
QUAD_WEIGHTS = rc.Weights(x=[0.0, 0.0, 10.0, 1.0, 1.0, 0.1], u=[0.1, 0.1])
QUAD_LIMITS = np.array([np.inf, np.inf, 3.0, 30.0, 10.0, 1.0])
QUAD_CONSTRAINTS = rc.Constraints(u=(-10.0, 10.0), x=(-QUAD_LIMITS, QUAD_LIMITS))
X0 = np.array([0.0, 0.0, 0.3, 12.0, -4.0, 0.0])


def pendulum(x, u):
    return np.array([x[1], -G * np.sin(x[0]) - 0.2 * x[1] + u[0]])


def ipopt_reference(field, nx, nu, dt, N, x0, Qx, Ru, u_bounds, x_bounds=None, path=None, rho=None,
                    soft_x=None):
    """The same optimal control problem written from scratch with casadi.Opti and solved by IPOPT.

    One RK4 step per sample; cost sum_{k=1..N} x_k' Qx x_k + sum_{k=0..N-1} u_k' Ru u_k (+ rho eps^2).
    """
    opti = ca.Opti()
    X, U = opti.variable(nx, N + 1), opti.variable(nu, N)
    eps = opti.variable() if rho is not None else 0.0
    opti.subject_to(X[:, 0] == x0)
    cost = 0
    for k in range(N):
        xk, uk = X[:, k], U[:, k]
        f = lambda x, u=uk: ca.vertcat(*field(x, u))  # noqa: E731
        k1 = f(xk)
        k2 = f(xk + dt / 2 * k1)
        k3 = f(xk + dt / 2 * k2)
        k4 = f(xk + dt * k3)
        opti.subject_to(X[:, k + 1] == xk + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
        opti.subject_to(opti.bounded(u_bounds[0], uk, u_bounds[1]))
        cost += ca.mtimes([uk.T, Ru, uk]) + ca.mtimes([X[:, k + 1].T, Qx, X[:, k + 1]])
        if path is not None:
            opti.subject_to(ca.vertcat(*path(xk, uk)) <= (eps if rho is not None else 0.0))
        if x_bounds is not None:
            for i in np.flatnonzero(np.isfinite(x_bounds)):
                relax = eps if soft_x is not None else 0.0
                opti.subject_to(opti.bounded(-x_bounds[i] - relax, X[i, k + 1], x_bounds[i] + relax))
    if rho is not None:
        opti.subject_to(eps >= 0)
        cost += rho * eps ** 2
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "tol": 1e-10, "acceptable_tol": 1e-10,
                                                  "bound_relax_factor": 0.0,
                                                  "sb": "yes"})
    sol = opti.solve()
    return np.atleast_2d(sol.value(U)).T.reshape(N, nu), float(sol.value(cost))


def quad_field(x, u):
    thrust = u[0] + G
    return [x[3], x[4], x[5], thrust * ca.sin(x[2]), thrust * ca.cos(x[2]) - G, u[1]]


def quad_mpc(N=10, **kw):
    kw = {"weights": QUAD_WEIGHTS, "constraints": QUAD_CONSTRAINTS, **kw}
    return rc.NonlinearMPC(quadcopter_system(), N, **kw)


@pytest.mark.parametrize("options", [dict(solver="daqp"), dict(solver="osqp"), dict(hessian="exact")],
                         ids=["daqp", "osqp", "exact-hessian"])
def test_sqp_optimum_matches_ipopt_on_the_quadcopter(options):
    mpc = quad_mpc(tol=1e-9, **options)
    sol = mpc.solve(X0)
    assert sol.ok and sol.kkt_residual <= 1e-7
    U_ref, cost_ref = ipopt_reference(quad_field, 6, 2, 0.1, 10, X0, np.diag([0, 0, 10, 1, 1, 0.1]),
                                      np.diag([0.1, 0.1]), (-10, 10), QUAD_LIMITS)
    np.testing.assert_allclose(sol.U, U_ref, atol=1e-5)
    assert sol.cost == pytest.approx(cost_ref, rel=1e-8)
    assert np.abs(sol.X[1:, 5]).max() == pytest.approx(1.0, abs=1e-9)  # |pitch rate| <= 1 is active
    # the plan obeys the model: X is the rollout of U
    system = quadcopter_system()
    x = X0.copy()
    for k in range(10):
        x = system.step(x, sol.U[k])
        np.testing.assert_allclose(sol.X[k + 1], x, atol=1e-8)


def test_sqp_matches_ipopt_on_a_pendulum_with_a_nonlinear_path_constraint():
    system = NonlinearSystem(pendulum, 2, 1, dt=0.1)

    def path(x, u):  # limit the overshoot: sin(angle) >= -0.2; bound the power rate * torque by 1
        return [-np.sin(x[0]) - 0.2, x[1] * u[0] - 1.0]

    def path_ca(x, u):
        return [-ca.sin(x[0]) - 0.2, x[1] * u[0] - 1.0]

    mpc = rc.NonlinearMPC(system, 15, weights=rc.Weights(x=[10.0, 1.0], u=1.0), constraints=rc.Constraints(u=(-5, 5)),
                          nonlinear_constraints=path, tol=1e-9)
    x0 = np.array([1.0, 0.0])  # released at 1 rad, the optimum without g overshoots to -0.59 rad
    sol = mpc.solve(x0)
    U_ref, cost_ref = ipopt_reference(lambda x, u: [x[1], -G * ca.sin(x[0]) - 0.2 * x[1] + u[0]], 2, 1, 0.1, 15, x0,
                                      np.diag([10.0, 1.0]), np.array([[1.0]]), (-5, 5), path=path_ca)
    assert sol.ok
    np.testing.assert_allclose(sol.U, U_ref, atol=1e-5)
    assert sol.cost == pytest.approx(cost_ref, rel=1e-8)
    assert np.sin(sol.X[:-1, 0]).min() == pytest.approx(-0.2, abs=1e-8)  # the path constraint is active


def test_soft_state_bounds_match_ipopt_and_relax_only_when_needed():
    system = NonlinearSystem(pendulum, 2, 1, dt=0.1)
    soft = rc.Constraints(u=(-1.0, 1.0), x=([-np.inf, -0.5], [np.inf, 0.5]), soft={"x": 100.0})
    mpc = rc.NonlinearMPC(system, 10, weights=rc.Weights(x=[10.0, 1.0], u=0.1), constraints=soft, tol=1e-9)
    x0 = np.array([0.8, 0.0])  # the pendulum falls faster than 0.5 rad/s: the rate bound must give
    sol = mpc.solve(x0)
    U_ref, cost_ref = ipopt_reference(lambda x, u: [x[1], -G * ca.sin(x[0]) - 0.2 * x[1] + u[0]], 2, 1, 0.1, 10, x0,
                                      np.diag([10.0, 1.0]), np.array([[0.1]]), (-1, 1),
                                      x_bounds=np.array([np.inf, 0.5]), rho=100.0, soft_x=True)
    assert sol.ok and sol.slack > 0.1
    np.testing.assert_allclose(sol.U, U_ref, atol=1e-5)
    assert sol.cost == pytest.approx(cost_ref, rel=1e-8)
    assert np.abs(sol.X[1:, 1]).max() == pytest.approx(0.5 + sol.slack, abs=1e-7)
    calm = mpc.replace().solve(np.array([0.05, 0.0]))
    assert calm.ok and calm.slack < 1e-8


def branching_pendulum(x, u):  # not traceable by CasADi: derivatives by finite differences
    if x[0] > 100.0:
        return np.zeros(2)
    return pendulum(x, u)


def test_finite_difference_and_collocation_models_reach_the_same_optimum():
    kw = dict(weights=rc.Weights(x=[10.0, 1.0], u=1.0), constraints=rc.Constraints(u=(-5, 5)), tol=1e-9)
    exact = rc.NonlinearMPC(NonlinearSystem(pendulum, 2, 1, dt=0.1), 15, **kw).solve(np.array([1.0, 0.0]))
    with pytest.warns(RecedeWarning, match="finite differences"):
        numeric = NonlinearSystem(branching_pendulum, 2, 1, dt=0.1)
    # central differences carry errors of about 1e-9 here, so the KKT residual they give floors near 1e-8:
    # asked for 1e-9, the SQP must say it stalled (with its best iterate), not claim the optimum
    strict = rc.NonlinearMPC(numeric, 15, **kw).solve(np.array([1.0, 0.0]))
    assert strict.status is rc.Status.INACCURATE and not strict.ok and strict.kkt_residual > 1e-9
    np.testing.assert_allclose(strict.U, exact.U, atol=1e-6)
    fd = rc.NonlinearMPC(numeric, 15, **{**kw, "tol": 1e-7}).solve(np.array([1.0, 0.0]))
    colloc = rc.NonlinearMPC(NonlinearSystem(pendulum, 2, 1, dt=0.1, integrator="collocation", substeps=2), 15,
                             **kw).solve(np.array([1.0, 0.0]))
    assert exact.ok and fd.ok and colloc.ok and fd.kkt_residual <= 1e-7
    np.testing.assert_allclose(fd.U, exact.U, atol=1e-6)  # same model, derivatives by central differences
    np.testing.assert_allclose(colloc.U, exact.U, atol=1e-3)  # another discretisation of the same ODE
    assert colloc.cost == pytest.approx(exact.cost, rel=1e-4)
    with pytest.raises(InvalidParameterError, match="exact derivatives"):
        rc.NonlinearMPC(numeric, 5, hessian="exact")


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
@pytest.mark.parametrize("mode", ["sqp", "rti", "ltv"])
def test_linear_model_matches_linear_mpc(mode, solver):
    A, B, C = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.5], [1.0]]), np.array([[1.0, 0.0]])
    linear = rc.LinearSystem(A, B, C, dt=1.0)
    model = NonlinearSystem(lambda x, u: A @ x + B @ u, 2, 1, dt=1.0, time="discrete", output=lambda x: C @ x)
    weights = rc.Weights(y=2.0, x=[0.1, 0.2], u=0.3, du=0.5, terminal="lqr")
    for constraints in (None, rc.Constraints(u=(-0.4, 0.4), du=(-0.3, 0.3), y=(-2.0, 2.0))):
        reference = rc.LinearMPC(linear, 6, weights=weights, constraints=constraints)
        mpc = rc.NonlinearMPC(model, 6, weights=weights, constraints=constraints, mode=mode, solver=solver,
                              regularization=0.0)
        for x, r, u_prev in (([1.0, -0.5], [0.3], [0.1]), ([-2.0, 0.4], [-1.0], [0.0])):
            expected = reference.solve(np.array(x), r=r, u_prev=u_prev)
            got = mpc.solve(np.array(x), r=r, u_prev=u_prev)
            assert got.ok and got.iterations == 1
            # the reference's DAQP runs at its default primal tolerance: 10x that
            np.testing.assert_allclose(got.U, expected.U, atol=SAFETY * DAQP_PRIMAL_TOL)
            assert got.cost == pytest.approx(expected.cost, rel=SAFETY * DAQP_PRIMAL_TOL, abs=1e-9)


def test_rti_converges_on_the_quadcopter():
    """Closed loop from X0: the velocities and pitch reach zero, the per-step KKT residual falls to ~0."""
    mpc = quad_mpc(20, mode="rti")
    system = quadcopter_system()
    x, u_prev, kkt = X0.copy(), np.zeros(2), []
    for _ in range(60):
        sol = mpc.solve(x, u_prev=u_prev)
        assert sol.ok and sol.iterations == 1
        assert np.all(np.abs(sol.u) <= 10 + 1e-7)
        kkt.append(sol.kkt_residual)
        x, u_prev = system.step(x, sol.u), sol.u
        assert abs(x[5]) <= 1 + 1e-6 and abs(x[2]) <= 3 and abs(x[3]) <= 30 and abs(x[4]) <= 10
    assert np.abs(x[2:]).max() < 1e-3
    windows = np.array(kkt).reshape(6, 10).max(axis=1)
    assert np.all(np.diff(windows) < 0), windows  # decreasing, window by window
    assert kkt[-1] < 1e-8 and kkt[0] > 1.0


def test_sqp_rti_and_ltv_closed_loops_all_regulate_the_quadcopter():
    system = quadcopter_system()
    Q, R = np.diag([0, 0, 10, 1, 1, 0.1]), np.diag([0.1, 0.1])
    costs = {}
    for mode in ("sqp", "rti", "ltv"):
        result = rc.simulate(system, quad_mpc(20, mode=mode), X0, 40)
        costs[mode] = sum(x @ Q @ x for x in result.x[1:]) + sum(u @ R @ u for u in result.u)
        assert np.abs(result.x[-1, 2:]).max() < 0.02
        assert np.all(result.iterations >= 1) and (mode == "sqp" or np.all(result.iterations == 1))
    # SQP's converged plans give the lowest closed-loop cost here; the one-QP schemes stay within 3%
    # (measured: +1.67%, most of it from the first steps, where one QP from the hover guess is a poor plan)
    assert costs["sqp"] < costs["rti"] < costs["sqp"] * 1.03 and costs["sqp"] < costs["ltv"] < costs["sqp"] * 1.03


def test_failures_are_reported_and_fallback_replays_the_plan():
    model = NonlinearSystem(lambda x, u: np.array([x[0] + x[1], x[1] + u[0]]), 2, 1, dt=1.0, time="discrete")
    constraints = rc.Constraints(u=(-0.2, 0.2), x=(-1.0, 1.0))
    mpc = rc.NonlinearMPC(model, 5, weights=rc.Weights(x=[1.0, 1.0], u=0.1), constraints=constraints)
    bad = mpc.solve(np.array([0.0, 3.0]))
    assert bad.status is rc.Status.INFEASIBLE and np.isnan(bad.u).all()
    with pytest.raises(InfeasibleError):
        mpc(np.array([0.0, 3.0]))
    fallback = mpc.replace(on_failure="fallback")
    good = fallback.solve(np.array([0.5, 0.0]))
    held = fallback.solve(np.array([0.0, 3.0]))
    assert held.status is rc.Status.FALLBACK and held.cause is rc.Status.INFEASIBLE
    np.testing.assert_allclose(held.u, good.U[1])


def test_protocol_replace_pickle_and_determinism():
    mpc = quad_mpc(8, mode="rti")
    assert (mpc.nx, mpc.nu, mpc.ny, mpc.horizon, mpc.nv) == (6, 2, 6, 8, 0) and callable(mpc.reset)
    assert mpc.bounds["x"][1][5] == 1.0 and "NonlinearMPC(nx=6" in repr(mpc)
    copy = pickle.loads(pickle.dumps(mpc))
    first = [mpc(X0), mpc(X0 * 0.5)]
    second = [copy(X0), copy(X0 * 0.5)]
    np.testing.assert_allclose(first, second, atol=1e-12)
    longer = mpc.replace(horizon=12)
    assert longer.horizon == 12 and mpc.horizon == 8
    with pytest.raises(AttributeError):
        mpc.horizon = 3
    sol = mpc.replace().solve(X0)
    assert isinstance(sol, rc.Solution) and sol.X.shape == (9, 6) and sol.Y.shape == (9, 6) and sol.U.shape == (8, 2)
    # the warm start is per-loop state: reset() (what monte_carlo calls between runs) repeats a loop exactly
    fresh = mpc.replace()
    loop = [fresh(X0), fresh(X0 * 0.9)]
    fresh.reset()
    np.testing.assert_array_equal([fresh(X0), fresh(X0 * 0.9)], loop)


def branching_constraint(x, u):
    return np.array([x[0] - 1.0 if x[0] > 0 else x[0] - 1.0])


@pytest.mark.parametrize("call, error, text", [
    (lambda: rc.NonlinearMPC(rc.LinearSystem(np.eye(2), np.ones((2, 1)), dt=1.0), 5), InvalidParameterError,
     "NonlinearSystem"),
    (lambda: quad_mpc(0), InvalidParameterError, "horizon"),
    (lambda: quad_mpc(mode="newton"), InvalidParameterError, "mode"),
    (lambda: quad_mpc(solver="cvxpy"), InvalidParameterError, "solver"),
    (lambda: quad_mpc(tol=0.0), InvalidParameterError, "tol"),
    (lambda: quad_mpc(weights=rc.Weights(x=[1.0, 1.0])), DimensionError, "nx=6"),
    (lambda: rc.NonlinearMPC(quadcopter_system(), 5, constraints=rc.Constraints(terminal_set="mpi")),
     InvalidParameterError, "mpi"),
    (lambda: quad_mpc(nonlinear_soft=10.0), InvalidParameterError, "without nonlinear_constraints"),
    (lambda: quad_mpc(nonlinear_constraints=lambda x, u: [x[0]], nonlinear_soft=10.0,
                      constraints=QUAD_CONSTRAINTS.replace(soft={"x": 5.0})), InvalidParameterError, "one slack"),
    (lambda: quad_mpc(hessian="exact", nonlinear_constraints=branching_constraint), InvalidParameterError,
     "exact derivatives"),
    (lambda: rc.NonlinearMPC(NonlinearSystem(pendulum, 2, 1, dt=0.1, output=lambda x, u: x[0] + u[0]), 5),
     InvalidParameterError, "depends on u"),
    (lambda: quad_mpc().solve(X0, r=np.zeros(6)), InvalidParameterError, "no output weight"),
    (lambda: quad_mpc().solve(X0[:3]), DimensionError, "shape \\(6,\\)"),
    (lambda: quad_mpc().solve(X0, v=[1.0]), InvalidParameterError, "measured disturbance"),
    (lambda: quad_mpc().solve(X0, u_prev=[0.0]), DimensionError, "u_prev"),
    (lambda: quad_mpc().solve(X0 * np.nan), InvalidParameterError, "finite"),
    (lambda: quad_mpc().solve(X0, ref=1.0), rc.errors.UnknownParameterError, "ref"),
    (lambda: quad_mpc(horizn=5), rc.errors.UnknownParameterError, "horizon"),
    (lambda: quad_mpc(solver_options={"eps": 1.0}), InvalidParameterError, "DAQP"),
    (lambda: quad_mpc(solver="osqp", solver_options={"eps": 1.0}), InvalidParameterError, "OSQP"),
])
def test_bad_inputs_raise_clear_errors(call, error, text):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecedeWarning)
        with pytest.raises(error, match=text):
            call()


def test_line_search_at_round_off_does_not_fail_the_unicycle():
    """Near the optimum the merit's decrease is below floating-point resolution: a step whose merit change is
    within round-off is accepted, and the solve ends OPTIMAL (or, if it stalls, INACCURATE with finite u)."""
    uni = NonlinearSystem(lambda x, u: np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]]), 3, 2, dt=0.2)
    mpc = rc.NonlinearMPC(uni, 15, weights=rc.Weights(x=[1, 1, 0.1], u=[0.1, 0.05], terminal=[5, 5, 0.5]),
                          constraints=rc.Constraints(u=([-1, -2], [1, 2])), x_ref=[1, 0.5, 0], tol=1e-9,
                          max_iter=100)
    sol = mpc.solve([0.19793212456458736, 0.09459132652394592, 0.10967934471621016])
    assert sol.status in (rc.Status.OPTIMAL, rc.Status.INACCURATE), sol.message
    assert np.all(np.isfinite(sol.u)) and np.all(np.isfinite(sol.U))
    if sol.ok:
        assert sol.kkt_residual <= 1e-9


def test_a_stalled_solve_follows_the_failure_policy():
    kw = dict(weights=rc.Weights(x=[10.0, 1.0], u=1.0), constraints=rc.Constraints(u=(-5, 5)), tol=1e-9)
    with pytest.warns(RecedeWarning, match="finite differences"):
        numeric = NonlinearSystem(branching_pendulum, 2, 1, dt=0.1)
    strict = rc.NonlinearMPC(numeric, 15, **kw)
    sol = strict.solve(np.array([1.0, 0.0]))
    assert sol.status is rc.Status.INACCURATE and "stalled" in sol.message and np.isfinite(sol.u).all()
    with pytest.raises(rc.errors.SolverError, match="INACCURATE"):
        strict.replace()(np.array([1.0, 0.0]))
    fallback = strict.replace(on_failure="fallback")
    sol = fallback.solve(np.array([1.0, 0.0]))
    assert sol.status is rc.Status.FALLBACK and sol.cause is rc.Status.INACCURATE and np.isfinite(sol.u).all()


def test_cost_terms_give_the_solve_s_cost_and_reset_repeats_a_loop():
    """cost_terms() is the objective the SQP minimises (Qx and P on x - x_ref, Ru on u - u_ref, Rdu on
    u_k - u_{k-1} from u_prev, Qy on h(x) - r): evaluated on the converged plan it gives the reported cost
    (both are sums of the same squares: 1e-9 relative). reset() forgets the warm start and the plan: the
    closed loop after it repeats a fresh controller's exactly."""
    def f(x, u):
        return np.array([x[0] + 0.1 * x[1], x[1] + 0.1 * (np.sin(x[0]) + u[0])])

    plant = NonlinearSystem(f, 2, 1, dt=0.1, time="discrete", output=lambda x: x[:1])
    P = np.array([[2.0, 0.3], [0.3, 1.0]])
    mpc = rc.NonlinearMPC(plant, 6, weights=rc.Weights(x=[1.0, 0.1], y=[2.0], u=0.1, du=0.5, terminal=P),
                          constraints=rc.Constraints(u=(-2.0, 2.0), y=(-1.0, 1.0), du=(-0.5, 0.5)),
                          u_ref=[0.1], x_ref=[0.05, 0.0], tol=1e-10, mode="sqp")
    terms = mpc.cost_terms()
    assert terms.kind == "quadratic" and set(terms.weights) == {"Qy", "Qx", "Ru", "Rdu", "P"}
    np.testing.assert_array_equal(terms.weights["P"], P)
    np.testing.assert_array_equal(terms.u_ref, [0.1])
    np.testing.assert_array_equal(terms.x_ref, [0.05, 0.0])
    x, r, u_prev = np.array([0.6, -0.2]), np.array([0.3]), np.array([0.4])
    sol = mpc.solve(x, r=r, u_prev=u_prev)
    assert sol.ok
    W, X, U, Y = terms.weights, sol.X, sol.U, sol.Y

    def quad(e, M):
        return float(np.einsum("ti,ij,tj->", e, M, e))

    dU = np.diff(np.vstack([u_prev, U]), axis=0)
    J = (quad(Y[1:] - r, W["Qy"]) + quad(X[1:] - terms.x_ref, W["Qx"]) + quad(U - terms.u_ref, W["Ru"])
         + quad(dU, W["Rdu"]) + quad(X[-1:] - terms.x_ref, W["P"]))
    assert sol.cost == pytest.approx(J, rel=1e-9)
    specs = {(s.signal, s.kind): s for s in mpc.constraint_specs()}
    assert set(specs) == {("u", "hard"), ("du", "hard"), ("y", "hard")}
    np.testing.assert_array_equal(specs["du", "hard"].hi, [0.5])
    soft = mpc.replace(constraints=rc.Constraints(u=(-2.0, 2.0), y=(-1.0, 1.0), soft={"y": 1e3}))
    assert {(s.signal, s.kind) for s in soft.constraint_specs()} == {("u", "hard"), ("y", "soft")}

    rti = mpc.replace(mode="rti", tol=1e-6, on_failure="fallback")
    fresh = rti.replace()

    def loop(ctrl):
        xs, us = np.array([0.6, -0.2]), []
        for _ in range(4):
            us.append(ctrl(xs, r=r))
            xs = f(xs, us[-1])
        return np.array(us), ctrl.solve(np.array([0.0, 3.0]), r=r)  # infeasible: the fallback replays the plan

    first, failed = loop(rti)
    assert failed.status is rc.Status.FALLBACK
    rti.reset()
    again, failed_again = loop(rti)
    reference, failed_fresh = loop(fresh)
    np.testing.assert_array_equal(again, first)
    np.testing.assert_array_equal(again, reference)
    np.testing.assert_array_equal(failed_again.U, failed_fresh.U)
