"""House conventions over the public API: documented parameters, unknown keywords, frozen objects."""

import inspect
import re

import numpy as np
import pytest

import recede as rc
from recede.errors import UnknownParameterError

PUBLIC_CALLABLES = [
    rc.LinearSystem, rc.LinearSystem.from_continuous, rc.LinearSystem.from_transfer_function,
    rc.LinearSystem.from_control, rc.LinearSystem.with_input_delay, rc.LinearSystem.step,
    rc.LinearSystem.output, rc.LinearSystem.to_control, rc.systems.as_linear_system, rc.systems.is_control_model,
    rc.LinearMPC, rc.LinearMPC.solve, rc.LinearMPC.__call__, rc.Weights, rc.NormWeights, rc.PWACost,
    rc.Constraints, rc.Polytope, rc.Box, rc.dlqr, rc.dare, rc.simulate, rc.SimulationResult.plot,
    rc.SimulationResult.to_csv, rc.examples.double_integrator, rc.examples.tracking, rc.examples.afti16,
    rc.examples.dc_servo, rc.LPMPC, rc.LPMPC.solve, rc.LPMPC.__call__, rc.OffsetFreeMPC, rc.OffsetFreeMPC.solve,
    rc.mpc.linear_law, rc.mpc.closed_loop, rc.estimation.KalmanFilter,
    rc.estimation.SteadyStateKalmanFilter, rc.estimation.LuenbergerObserver, rc.estimation.DisturbanceModel,
    rc.estimation.augment, rc.estimation.output_disturbance_model, rc.estimation.input_disturbance_model,
    rc.TubeMPC, rc.RobustMPC, rc.ConstraintTighteningMPC, rc.DisturbanceFeedbackMPC, rc.OutputFeedbackTubeMPC,
    rc.OutputFeedbackTubeMPC.solve, rc.TubeMPC.solve, rc.IntegralMPC, rc.IntegralMPC.solve, rc.mpc.linear_controller,
    rc.mpc.closed_loop_poles, rc.mpc.sensitivity, rc.mpc.complementary_sensitivity, rc.mpc.frequency_response,
    rc.mpc.review, rc.mpc.scaled_mpc, rc.mpc.ScaledMPC, rc.control.match_controller, rc.systems.scale,
    rc.examples.pid_matching, rc.ExplicitMPC, rc.ExplicitMPC.solve, rc.generate_c, rc.compile, rc.monte_carlo,
    rc.sim.MonteCarloResult.plot, rc.estimation.RLS, rc.estimation.BayesianRLS, rc.estimation.SetMembershipEstimator,
    rc.control.MRAC, rc.control.StateFeedbackMRAC, rc.control.L1AdaptiveController, rc.mpc.PartialEnumerationMPC,
    rc.mpc.PartialEnumerationMPC.solve, rc.sim.SampledController, rc.sim.SampledController.solve, rc.examples.pwa_rotation, rc.examples.chance_constrained,
    rc.examples.bioreactor_comparison, rc.examples.windy_planar_drone,
    rc.ExplicitMPC.evaluate, rc.ExplicitMPC.locate, rc.ExplicitMPC.plot,
    rc.StochasticMPC, rc.StochasticMPC.solve, rc.ScenarioMPC, rc.Gaussian, rc.Empirical, rc.mpc.scenario_count,
    rc.HybridMPC, rc.HybridMPC.solve, rc.HybridMPC.__call__, rc.PWASystem, rc.PWASystem.step, rc.PWASystem.mode,
    rc.PWASystem.to_mld, rc.MLDSystem, rc.MLDSystem.from_rows, rc.MLDSystem.step, rc.MLDSystem.auxiliary,
    rc.qp.MIQP, rc.qp.MIQPSolver, rc.qp.MIQPSolver.solve, rc.qp.solve_miqp, rc.systems.implication,
    rc.systems.equivalence, rc.systems.exactly_one, rc.systems.product, rc.systems.domain_rows,
    rc.NonlinearSystem, rc.NonlinearSystem.from_casadi, rc.NonlinearSystem.step, rc.NonlinearSystem.output,
    rc.NonlinearSystem.jacobians, rc.NonlinearSystem.output_jacobians, rc.NonlinearSystem.linearize, rc.NonlinearMPC,
    rc.NonlinearMPC.solve, rc.NonlinearMPC.__call__, rc.examples.quadcopter, rc.examples.quadcopter_system,
    rc.AdaptiveRobustMPC, rc.AdaptiveTighteningMPC, rc.examples.planar_drone, rc.examples.planar_drone_plant,
    rc.examples.PlanarDrone.simulate, rc.examples.PlanarDrone.true_parameters,
    rc.DCTubeMPC, rc.DCTubeMPC.solve, rc.DCTubeMPC.__call__, rc.DCTubeMPC.solve_tube, rc.systems.fit_dc_polynomial,
    rc.systems.dc_split, rc.systems.fit_dc_network, rc.systems.DCDynamics, rc.examples.bioreactor,
    rc.examples.quadcopter_dc,
]


def documented_parameters(obj) -> set[str]:
    doc = inspect.getdoc(obj.__init__ if inspect.isclass(obj) and "Parameters" not in (obj.__doc__ or "") else obj)
    doc = inspect.getdoc(obj) if inspect.isclass(obj) and "Parameters" in (obj.__doc__ or "") else doc
    names: set[str] = set()
    if not doc or "Parameters" not in doc:
        return names
    section = doc.split("Parameters", 1)[1].split("Returns", 1)[0].split("Raises", 1)[0].split("Notes", 1)[0]
    for line in section.splitlines():
        match = re.match(r"^(\*{0,2}[A-Za-z_][\w, *]*?)\s*:", line)
        if match:
            names.update(n.strip(" *") for n in match.group(1).split(","))
    return names


def signature_parameters(obj) -> list[str]:
    target = obj.__init__ if inspect.isclass(obj) else obj
    params = inspect.signature(target).parameters.values()
    return [p.name for p in params if p.name not in ("self", "cls") and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


@pytest.mark.parametrize("obj", PUBLIC_CALLABLES, ids=lambda o: o.__qualname__)
def test_every_parameter_is_documented(obj):
    missing = set(signature_parameters(obj)) - documented_parameters(obj)
    assert not missing, f"{obj.__qualname__} does not document {sorted(missing)}"


def double_integrator():
    return rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0)


UNKNOWN_KEYWORD_CALLS = {
    "LinearSystem": lambda: rc.LinearSystem(np.eye(2), np.ones((2, 1)), dt=1.0, sample_time=1.0),
    "LinearSystem.from_continuous": lambda: rc.LinearSystem.from_continuous(np.eye(2), np.ones((2, 1)), dt=1.0, Ts=1),
    "LinearSystem.from_control": lambda: rc.LinearSystem.from_control(double_integrator(), Ts=1),
    "as_linear_system": lambda: rc.systems.as_linear_system(double_integrator(), "model", "X", strict=True),
    "LinearMPC": lambda: rc.LinearMPC(double_integrator(), 3, Hp=3),
    "LinearMPC.solve": lambda: rc.LinearMPC(double_integrator(), 3, weights=rc.Weights(y=1, u=1)).solve([0, 0], ref=1),
    "Weights": lambda: rc.Weights(Q=1),
    "NormWeights": lambda: rc.NormWeights(Q=1),
    "PWACost": lambda: rc.PWACost([[1.0]], h=0),
    "LPMPC": lambda: rc.LPMPC(double_integrator(), 3, cost={"u": rc.PWACost([[1.0]])}),
    "Constraints": lambda: rc.Constraints(umin=1),
    "TubeMPC": lambda: rc.TubeMPC(double_integrator(), rc.Box([-0.1, -0.1], [0.1, 0.1]), 3, W=None),
}


@pytest.mark.parametrize("name", sorted(UNKNOWN_KEYWORD_CALLS))
def test_unknown_keywords_raise(name):
    with pytest.raises(UnknownParameterError):
        UNKNOWN_KEYWORD_CALLS[name]()


FROZEN_OBJECTS = {
    "LinearSystem": (double_integrator, "A"),
    "LinearMPC": (lambda: rc.LinearMPC(double_integrator(), 3, weights=rc.Weights(y=1, u=1)), "horizon"),
    "Weights": (lambda: rc.Weights(y=1), "y"),
    "NormWeights": (lambda: rc.NormWeights(y=[[1, -1]]), "y"),
    "PWACost": (lambda: rc.PWACost([[1.0], [-1.0]]), "F"),
    "Constraints": (lambda: rc.Constraints(u=1), "u"),
    "Polytope": (lambda: rc.Polytope(np.eye(2), np.ones(2)), "b"),
    "Solution": (lambda: rc.LinearMPC(double_integrator(), 3, weights=rc.Weights(y=1, u=1)).solve([0, 0]), "u"),
}


@pytest.mark.parametrize("name", sorted(FROZEN_OBJECTS))
def test_objects_are_frozen_and_summarised(name):
    make, attribute = FROZEN_OBJECTS[name]
    obj = make()
    with pytest.raises(AttributeError):
        setattr(obj, attribute, None)
    with pytest.raises(AttributeError):
        obj.not_an_attribute = 1  # slots: no stray attributes
    assert type(obj).__name__ in repr(obj)


def test_public_names_have_docstrings_and_all():
    for name in rc.__all__:
        obj = getattr(rc, name)
        if callable(obj) or inspect.ismodule(obj):
            assert inspect.getdoc(obj), name
    for module in (rc.systems, rc.sets, rc.qp, rc.mpc, rc.control, rc.estimation):
        for name in module.__all__:
            assert not name.startswith("_") and hasattr(module, name)
