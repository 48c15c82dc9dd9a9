"""One battery over every controller (scikit-learn's estimator-checks idea)."""

import numpy as np
import pytest

import recede as rc
from controllers.examples import CONTROLLERS, FEASIBLE, INFEASIBLE, REGULATORS, state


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
