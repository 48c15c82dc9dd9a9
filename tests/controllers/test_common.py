"""One battery over every controller (scikit-learn's estimator-checks idea)."""

import numpy as np
import pytest

import recede as rc


def double_integrator():
    return rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0)


def linear_mpc(**kw):
    return rc.LinearMPC(double_integrator(), 5, weights=rc.Weights(y=1.0, du=0.1),
                        constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0)), **kw)


def robust(cls, **kw):
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], [[1.0, 0.0]], dt=1.0)
    return cls(plant, rc.Box([-0.02, -0.02], [0.02, 0.02]), kw.pop("horizon", 5),
               weights=rc.Weights(x=[1.0, 1.0], u=1.0, terminal="lqr"),
               constraints=rc.Constraints(u=(-0.5, 0.5), x=(-1.0, 1.0)), **kw)


def regulator_mpc():
    return rc.LinearMPC(double_integrator(), 5, weights=rc.Weights(x=[1.0, 1.0], u=1.0),
                        constraints=rc.Constraints(u=(-0.5, 0.5), x=(-1.0, 1.0)))


CONTROLLERS = {
    "LinearMPC": lambda: linear_mpc(),
    "LinearMPC-sparse-osqp": lambda: linear_mpc(formulation="sparse", solver="osqp"),
    "LinearMPC-blocked": lambda: linear_mpc(control_horizon=2),
    "LinearMPC-delay": lambda: linear_mpc(input_delay=1),
    "LPMPC-inf": lambda: rc.LPMPC(double_integrator(), 5, norm="inf", weights=rc.Weights(y=1.0, du=0.1),
                                  constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0))),
    "LPMPC-1": lambda: rc.LPMPC(double_integrator(), 5, norm=1, weights=rc.Weights(y=1.0, du=0.1),
                                constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0))),
    "TubeMPC": lambda **kw: robust(rc.TubeMPC, **kw),
    "RobustMPC": lambda **kw: robust(rc.RobustMPC, **kw),
    "ConstraintTighteningMPC": lambda **kw: robust(rc.ConstraintTighteningMPC, **kw),
    "DisturbanceFeedbackMPC": lambda **kw: robust(rc.DisturbanceFeedbackMPC, **kw),
    "NonlinearMPC": lambda: rc.NonlinearMPC(
        rc.NonlinearSystem(lambda x, u: np.array([x[0] + x[1], x[1] + u[0]]), 2, 1, dt=1.0, time="discrete",
                           output=lambda x: x[:1]), 5, weights=rc.Weights(y=1.0, du=0.1),
        constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0))),
    # explicit and partial enumeration of a regulator (theta = x), |x_i| <= 4 explored
    "ExplicitMPC": lambda: rc.ExplicitMPC(regulator_mpc(), region=rc.Box([-4.0, -4.0], [4.0, 4.0])),
    "PartialEnumerationMPC": lambda: rc.mpc.PartialEnumerationMPC(regulator_mpc(),
                                                                  region=rc.Box([-4.0, -4.0], [4.0, 4.0])),
    # stochastic: the robust case with Gaussian w (std 0.01) in place of the box
    "StochasticMPC": lambda **kw: robust(lambda p, _, n, **k: rc.StochasticMPC(p, GAUSS, n, **k), **kw),
    "ScenarioMPC": lambda **kw: robust(lambda p, _, n, **k: rc.ScenarioMPC(p, GAUSS, n, **k), **kw),
    # hybrid: the double integrator as a two-mode PWA system (identical modes split at x1 = 0), a MIQP
    "HybridMPC": lambda: rc.HybridMPC(rc.PWASystem([[[1.0, 1.0], [0.0, 1.0]]] * 2, [[[0.0], [1.0]]] * 2,
                                                   [rc.Polytope([[-1.0, 0.0]], [0.0]), rc.Polytope([[1.0, 0.0]], [0.0])],
                                                   C=[[1.0, 0.0]]), 5, weights=rc.Weights(y=1.0, u=0.1),
                                      constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0), x=(-5.0, 5.0))),
    # DC tube MPC on the double integrator as an affine DC model (h = 0)
    "DCTubeMPC": lambda: rc.DCTubeMPC(rc.systems.DCDynamics([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]]), 5, nu=1,
                                      weights=rc.Weights(x=[1.0, 1.0], u=0.1),
                                      constraints=rc.Constraints(u=(-0.5, 0.5), x=(-1.0, 1.0))),
}
GAUSS = rc.Gaussian([0.0, 0.0], 1e-4 * np.eye(2))
REGULATORS = {"TubeMPC", "RobustMPC", "ConstraintTighteningMPC", "DisturbanceFeedbackMPC", "ExplicitMPC",
              "PartialEnumerationMPC", "StochasticMPC", "ScenarioMPC", "DCTubeMPC"}  # no reference
FEASIBLE = np.array([0.5, 0.0])
INFEASIBLE = np.array([0.0, 3.0])


def state(ctrl, x):
    return np.concatenate([x, np.zeros(ctrl.nx - x.size)])


@pytest.fixture(params=sorted(CONTROLLERS))
def make(request):
    return CONTROLLERS[request.param]


@pytest.fixture
def ref(request):
    """The reference keyword the controller takes (regulators take none)."""
    name = request.node.callspec.params["make"]
    return {} if name in REGULATORS else {"r": [0.0]}


def test_callable_and_solve_agree(make, ref):
    ctrl = make()
    sol = ctrl.solve(state(ctrl, FEASIBLE), **ref)
    assert isinstance(sol, rc.Solution) and sol.ok
    np.testing.assert_allclose(ctrl(state(ctrl, FEASIBLE), **ref), sol.u, atol=1e-8)
    assert sol.u.shape == (ctrl.nu,) and sol.U.shape == (ctrl.horizon, ctrl.nu)
    assert isinstance(sol.status, rc.Status) and sol.solve_time > 0


def test_deterministic(make, ref):
    a, b = make(), make()
    ua = [a(state(a, FEASIBLE * s), **ref) for s in (1.0, -0.5, 0.2)]
    ub = [b(state(b, FEASIBLE * s), **ref) for s in (1.0, -0.5, 0.2)]
    np.testing.assert_allclose(ua, ub, atol=1e-9)


def test_infeasibility_is_reported(make, ref):
    ctrl = make()
    sol = ctrl.solve(state(ctrl, INFEASIBLE), **ref)
    assert sol.status is rc.Status.INFEASIBLE and not sol.usable
    with pytest.raises(rc.errors.InfeasibleError):
        ctrl(state(ctrl, INFEASIBLE), **ref)


def test_replace_keeps_original(make, ref):
    ctrl = make()
    other = ctrl.replace(horizon=7)
    assert other.horizon == 7 and ctrl.horizon == 5
    assert ctrl.solve(state(ctrl, FEASIBLE), **ref).ok
