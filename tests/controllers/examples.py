"""Small, fast examples of every public controller, shared by the controller batteries.

``CONTROLLERS`` (the factories ``test_common.py`` runs its checks over) and ``EXAMPLES`` (one
:class:`Example` per public controller class, and per variant worth checking, that ``test_battery.py``
runs its checks over). A new public controller class needs an entry in ``EXAMPLES``:
``test_battery.py`` finds the classes by itself and fails for any class without one.

All examples are built on the double integrator x+ = [[1, 1], [0, 1]] x + B u (B = (0, 1) or (0.5, 1)),
y = x_1, dt = 1 s, with short horizons, so that each builds in well under a second.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import recede as rc
from recede.control import MRAC, L1AdaptiveController
from recede.estimation import RLS, SetMembershipEstimator
from recede.sim import SampledController


# -- the factories of test_common.py ---------------------------------------------------------------------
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


def regulator_mpc(**kw):
    return rc.LinearMPC(double_integrator(), 5, weights=rc.Weights(x=[1.0, 1.0], u=1.0),
                        constraints=rc.Constraints(u=(-0.5, 0.5), x=(-1.0, 1.0)), **kw)


GAUSS = rc.Gaussian([0.0, 0.0], 1e-4 * np.eye(2))


def stochastic(p, _, n, **k):
    return rc.StochasticMPC(p, GAUSS, n, **k)


def scenario(p, _, n, **k):
    return rc.ScenarioMPC(p, GAUSS, n, **k)


def integrator_step(x, u):
    """The double integrator as a discrete-time NonlinearSystem (module-level: it pickles)."""
    return np.array([x[0] + x[1], x[1] + u[0]])


def first_state(x):
    return x[:1]


def nonlinear_mpc(**kw):
    return rc.NonlinearMPC(
        rc.NonlinearSystem(integrator_step, 2, 1, dt=1.0, time="discrete", output=first_state), 5,
        weights=rc.Weights(y=1.0, du=0.1),
        constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0)), **kw)


def hybrid_mpc(**kw):
    # the double integrator as a two-mode PWA system (identical modes split at x1 = 0), a MIQP
    return rc.HybridMPC(rc.PWASystem([[[1.0, 1.0], [0.0, 1.0]]] * 2, [[[0.0], [1.0]]] * 2,
                                     [rc.Polytope([[-1.0, 0.0]], [0.0]), rc.Polytope([[1.0, 0.0]], [0.0])],
                                     C=[[1.0, 0.0]]), 5, weights=rc.Weights(y=1.0, u=0.1),
                        constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0), x=(-5.0, 5.0)), **kw)


def dc_tube_mpc(**kw):
    # DC tube MPC on the double integrator as an affine DC model (h = 0)
    return rc.DCTubeMPC(rc.systems.DCDynamics([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]]), 5, nu=1,
                        weights=rc.Weights(x=[1.0, 1.0], u=0.1),
                        constraints=rc.Constraints(u=(-0.5, 0.5), x=(-1.0, 1.0)), **kw)


CONTROLLERS = {
    "LinearMPC": lambda: linear_mpc(),
    "LinearMPC-sparse-osqp": lambda: linear_mpc(formulation="sparse", solver="osqp"),
    "LinearMPC-blocked": lambda: linear_mpc(control_horizon=2),
    "LinearMPC-delay": lambda: linear_mpc(input_delay=1),
    "LPMPC-inf": lambda: rc.LPMPC(double_integrator(), 5, norm="inf", weights=rc.Weights(y=1.0, du=0.1),
                                  constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0))),
    "LPMPC-1": lambda: rc.LPMPC(double_integrator(), 5, norm=1, weights=rc.Weights(y=1.0, du=0.1),
                                constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0))),
    # weights inside the norm that are no quadratic form's ((2, 1) on y), a dead zone on u as a PWA cost
    "LPMPC-pwa": lambda: rc.LPMPC(double_integrator(), 5, norm="inf", weights=rc.NormWeights(y=[[1.0], [0.5]], du=0.1),
                                  costs={"u": rc.PWACost([[1.0], [-1.0], [0.0]], [-0.05, -0.05, 0.0])},
                                  constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0))),
    "TubeMPC": lambda **kw: robust(rc.TubeMPC, **kw),
    "RobustMPC": lambda **kw: robust(rc.RobustMPC, **kw),
    "ConstraintTighteningMPC": lambda **kw: robust(rc.ConstraintTighteningMPC, **kw),
    "DisturbanceFeedbackMPC": lambda **kw: robust(rc.DisturbanceFeedbackMPC, **kw),
    "NonlinearMPC": lambda: nonlinear_mpc(),
    # explicit and partial enumeration of a regulator (theta = x), |x_i| <= 4 explored
    "ExplicitMPC": lambda: rc.ExplicitMPC(regulator_mpc(), region=rc.Box([-4.0, -4.0], [4.0, 4.0])),
    "PartialEnumerationMPC": lambda: rc.mpc.PartialEnumerationMPC(regulator_mpc(),
                                                                  region=rc.Box([-4.0, -4.0], [4.0, 4.0])),
    # stochastic: the robust case with Gaussian w (std 0.01) in place of the box
    "StochasticMPC": lambda **kw: robust(stochastic, **kw),
    "ScenarioMPC": lambda **kw: robust(scenario, **kw),
    "HybridMPC": lambda: hybrid_mpc(),
    "DCTubeMPC": lambda: dc_tube_mpc(),
}
REGULATORS = {"TubeMPC", "RobustMPC", "ConstraintTighteningMPC", "DisturbanceFeedbackMPC", "ExplicitMPC",
              "PartialEnumerationMPC", "StochasticMPC", "ScenarioMPC", "DCTubeMPC"}  # no reference
FEASIBLE = np.array([0.5, 0.0])
INFEASIBLE = np.array([0.0, 3.0])


def state(ctrl, x):
    return np.concatenate([x, np.zeros(ctrl.nx - x.size)])


# -- the battery's examples: one per public controller class ----------------------------------------------
@dataclass(frozen=True)
class Example:
    """A controller to run the battery on, and what the battery needs to know about it.

    ``make(**kw)`` builds a fresh controller (``kw`` is ``on_failure=...`` when ``policy``). ``plant`` is
    the plant to close the loop with and ``x0`` a state of it where the problem is feasible along a few
    closed-loop steps; the controller's first argument is ``x0`` itself, or the plant's output at ``x0``
    when ``measures_outputs`` (it then takes y, shape (ny,)). ``ref`` is the reference keyword (empty
    for a regulator). ``infeasible`` is a first argument at which the problem has no solution, reached
    after solving ``lead_in`` (first arguments, for controllers whose measurement enters one step late);
    None when none exists. ``fallback``: the documented fallback move, ``"plan"`` (the base's: move
    ``age`` of the last optimal plan, ``U[age]``) or ``"feedback"`` (the robust family's: the plan with
    its feedback, ``U[age] + K (x - X[age])``, x the state or the estimate) or ``"policy"`` (a plan whose
    feedback gains are not public, such as a disturbance-feedback policy: the move is checked finite and
    the same along ``solve`` and ``__call__``, not against a value); ``fallback_holds``: without an
    earlier plan the fallback holds ``u_prev`` within the input bounds (the base's), or, when False, there
    is none and the failure stands (the robust family's). ``tolerance``: how closely two runs of the same
    problems by the same solver agree. ``disturbance``: the set ``monte_carlo`` draws w from (None: w = 0).
    ``not_applicable`` maps a check of ``test_battery.py`` to one of the reasons below that it cannot
    apply; the battery then checks that the reason holds.
    """

    name: str
    cls: type
    make: Callable[..., Any]
    plant: Any
    x0: np.ndarray
    ref: Mapping[str, Any] = field(default_factory=dict)
    infeasible: np.ndarray | None = None
    lead_in: tuple[np.ndarray, ...] = ()
    measures_outputs: bool = False
    disturbance: Any = None
    policy: bool = True
    fallback: str = "plan"
    fallback_holds: bool = True
    tolerance: float = 1e-9
    not_applicable: Mapping[str, str] = field(default_factory=dict)

    def __repr__(self) -> str:
        return self.name

    def first(self) -> np.ndarray:
        """The controller's first argument at ``x0``."""
        return self.plant.output(self.x0) if self.measures_outputs else np.array(self.x0, dtype=np.float64)


# why a check cannot apply (test_battery.py checks each of these claims where it is declared)
NO_POLICY = "takes no on_failure: a failed solve is reported as it is"
UNCONSTRAINED = "an unconstrained adaptive law: nothing is optimised, so no state is infeasible"
FIRST_SOLVE_AT_ESTIMATE = ("the first solve plans at x_hat0 (the measurement enters the estimate one step "
                           "later), so a fresh controller cannot fail")
RECURSIVELY_FEASIBLE = ("after the first solve the nominal state is the shifted plan's (indirect feedback), "
                        "so the QP is feasible whatever the measured state")
CONSISTENT_SUCCESSORS_FEASIBLE = ("robust recursive feasibility: every successor the parameter set explains "
                                  "is feasible, and one it does not explain raises InfeasibleError by design")


# the adaptive robust examples (tests/mpc/robust/test_adaptive.py): x+ = A x + B u + Phi(x) a + v
_B2 = np.array([[0.5], [1.0]])
_ADAPTIVE_PLANT = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], _B2, dt=1.0)
_V = rc.Box([-0.01, -0.01], [0.01, 0.01])
_THETA0 = rc.Box([-0.15, -1.0], [0.15, 1.0])
_FEATURE_BOUND = np.array([[0.7, 0.05 * 3.0], [1.0, 0.0]])
_ADAPTIVE_DESIGN = dict(weights=rc.Weights(x=[1.0, 1.0], u=1.0, terminal="lqr"),
                        constraints=rc.Constraints(u=(-1.0, 1.0), x=(-3.0, 3.0)))


def features(x):
    """Phi(x) = [[0.7, 0.05 x_2], [1, 0]] (module-level: the controller pickles)."""
    return np.array([[0.7, 0.05 * x[1]], [1.0, 0.0]])


def tightening_features(x, u):
    return np.array([[0.7, 0.05 * x[1]], [1.0, 0.0]])


def adaptive_robust_mpc(**kw):
    return rc.AdaptiveRobustMPC(_ADAPTIVE_PLANT, 5, features=features,
                                estimator=SetMembershipEstimator(_THETA0, _V), feature_bound=_FEATURE_BOUND,
                                **_ADAPTIVE_DESIGN, **kw)


def adaptive_tightening_mpc(**kw):
    g = _FEATURE_BOUND @ np.array([0.15, 1.0])
    W = rc.Box(-g - 0.01, g + 0.01)
    return rc.AdaptiveTighteningMPC(_ADAPTIVE_PLANT, W, 5, features=tightening_features, estimator=RLS(2),
                                    **_ADAPTIVE_DESIGN, **kw)


# the robust and stochastic examples on the scalar integrator x+ = x + u + w, |x| <= 1, |u| <= 0.5, |w| <= 0.02
# (their set computations are intervals: 4-7x faster to build than on the double integrator)
_SCALAR = rc.LinearSystem([[1.0]], [[1.0]], dt=1.0)
_W1 = rc.Box([-0.02], [0.02])
_GAUSS1 = rc.Gaussian([0.0], 1e-4 * np.eye(1))
_SCALAR_DESIGN = dict(weights=rc.Weights(x=[1.0], u=1.0, terminal="lqr"),
                      constraints=rc.Constraints(u=(-0.5, 0.5), x=(-1.0, 1.0)))


def scalar_robust(cls, **kw):
    disturbance = _GAUSS1 if cls in (rc.StochasticMPC, rc.ScenarioMPC) else _W1
    return cls(_SCALAR, disturbance, 5, **_SCALAR_DESIGN, **kw)


def offset_free_mpc(**kw):
    return rc.OffsetFreeMPC(double_integrator(), 5, weights=rc.Weights(y=1.0, du=0.1),
                            constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0)), **kw)


def integral_mpc(**kw):
    return rc.mpc.IntegralMPC(double_integrator(), 5, weights=rc.Weights(y=1.0, du=0.1), integral_weight=0.1,
                              constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0)), **kw)


def output_feedback_tube_mpc(**kw):
    # the scalar integrator measured with noise |v| <= 0.01
    return rc.OutputFeedbackTubeMPC(_SCALAR, _W1, rc.Box([-0.01], [0.01]), 5, **_SCALAR_DESIGN, **kw)


def explicit_mpc(**kw):
    return rc.ExplicitMPC(regulator_mpc(**kw), region=rc.Box([-4.0, -4.0], [4.0, 4.0]))


def partial_enumeration_mpc(**kw):
    return rc.mpc.PartialEnumerationMPC(regulator_mpc(**kw), region=rc.Box([-4.0, -4.0], [4.0, 4.0]))


def scaled(**kw):
    return rc.mpc.scaled_mpc(linear_mpc(**kw))


# sampled-data MRAC and L1 (tests/sim/test_sampled.py): dy/dt = -y + 0.5 u, and a 2-state L1 loop
MRAC_DT, L1_DT = 0.01, 1e-3
_AM2, _B2C, _THETA = np.array([[0.0, 1.0], [-1.0, -1.4]]), np.array([0.0, 1.0]), np.array([2.0, -1.0])


def sampled_mrac():
    return SampledController(MRAC(2.0, 2.0, gamma=2.0), MRAC_DT)


def sampled_l1():
    design = L1AdaptiveController(_AM2, _B2C, adaptation_rate=1e3, bandwidth=20.0, theta_bound=5.0)
    return SampledController(design, L1_DT, substeps=1)


def compiled_mpc(**kw):
    return rc.compile(linear_mpc(**kw))


def compiled_explicit_mpc():
    return rc.compile(explicit_mpc())


def compiled_tube_mpc(**kw):
    return rc.compile(scalar_robust(rc.TubeMPC, **kw))


_DI = double_integrator()
_R0 = {"r": [0.0]}
_X0 = np.array([0.5, 0.0])
_X1, _BAD1 = np.array([0.5]), np.array([3.0])
_POLICY_NA = {"fallback_first": NO_POLICY, "fallback_plan": NO_POLICY}
_TUBE = dict(fallback="feedback", fallback_holds=False)  # robust/_base.py: the plan with its feedback, if any
_SAMPLED_NA = {"raise_policy": UNCONSTRAINED, "fallback_first": UNCONSTRAINED, "fallback_plan": UNCONSTRAINED}


def _example(name, cls, make, plant=_DI, x0=_X0, ref=_R0, infeasible=INFEASIBLE, **kw):
    return Example(name, cls, make, plant, x0, ref, infeasible, **kw)


EXAMPLES = [
    _example("LinearMPC", rc.LinearMPC, linear_mpc),
    # the sparse formulation on OSQP: an iterative solver with a warm start that reset() keeps
    _example("LinearMPC-sparse-osqp", rc.LinearMPC,
             lambda **kw: linear_mpc(formulation="sparse", solver="osqp", **kw)),
    _example("LPMPC", rc.LPMPC, lambda **kw: rc.LPMPC(_DI, 5, norm="inf", weights=rc.Weights(y=1.0, du=0.1),
                                                      constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0)),
                                                      **kw)),
    _example("LPMPC-pwa", rc.LPMPC, lambda **kw: rc.LPMPC(
        _DI, 5, norm=1, weights=rc.NormWeights(y=[[1.0], [-0.5]], du=0.1),
        costs={"u": rc.PWACost([[1.0], [-1.0], [0.0]], [-0.05, -0.05, 0.0])},
        constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0)), **kw)),
    # measured outputs: |y| = 0.2 is feasible at the first estimate, 5 is not
    _example("OffsetFreeMPC", rc.OffsetFreeMPC, offset_free_mpc, x0=np.array([0.2, 0.0]), infeasible=np.array([5.0]),
             measures_outputs=True),
    _example("IntegralMPC", rc.IntegralMPC, integral_mpc, x0=np.array([0.2, 0.0]), infeasible=np.array([5.0]),
             measures_outputs=True),
    _example("ExplicitMPC", rc.ExplicitMPC, explicit_mpc, ref={}, policy=False, not_applicable=_POLICY_NA),
    _example("PartialEnumerationMPC", rc.mpc.PartialEnumerationMPC, partial_enumeration_mpc, ref={}, policy=False,
             not_applicable=_POLICY_NA),
    _example("TubeMPC", rc.TubeMPC, lambda **kw: scalar_robust(rc.TubeMPC, **kw), _SCALAR, _X1, {}, _BAD1,
             disturbance=_W1, **_TUBE),
    _example("RobustMPC", rc.RobustMPC, lambda **kw: scalar_robust(rc.RobustMPC, **kw), _SCALAR, _X1, {}, _BAD1,
             disturbance=_W1, fallback_holds=False),  # an open-loop plan: its fallback is the plan's move
    _example("ConstraintTighteningMPC", rc.ConstraintTighteningMPC,
             lambda **kw: scalar_robust(rc.ConstraintTighteningMPC, **kw), _SCALAR, _X1, {}, _BAD1, disturbance=_W1,
             **_TUBE),
    _example("DisturbanceFeedbackMPC", rc.DisturbanceFeedbackMPC,
             lambda **kw: scalar_robust(rc.DisturbanceFeedbackMPC, **kw), _SCALAR, _X1, {}, _BAD1, disturbance=_W1,
             fallback="policy", fallback_holds=False),
    # y = 40 enters the estimate at the second solve, which is then infeasible
    _example("OutputFeedbackTubeMPC", rc.OutputFeedbackTubeMPC, output_feedback_tube_mpc, _SCALAR, _X1, {},
             np.array([40.0]), lead_in=(np.array([40.0]),), measures_outputs=True, disturbance=_W1, **_TUBE,
             not_applicable={"fallback_first": FIRST_SOLVE_AT_ESTIMATE}),
    _example("AdaptiveRobustMPC", rc.AdaptiveRobustMPC, adaptive_robust_mpc, _ADAPTIVE_PLANT, np.array([1.0, 0.2]),
             {}, np.array([0.0, 2.9]), disturbance=_V, **_TUBE,
             not_applicable={"fallback_plan": CONSISTENT_SUCCESSORS_FEASIBLE}),
    _example("AdaptiveTighteningMPC", rc.AdaptiveTighteningMPC, adaptive_tightening_mpc, _ADAPTIVE_PLANT,
             np.array([1.0, 0.2]), {}, np.array([0.0, 2.9]), disturbance=_V, **_TUBE),
    _example("StochasticMPC", rc.StochasticMPC, lambda **kw: scalar_robust(rc.StochasticMPC, **kw), _SCALAR, _X1,
             {}, _BAD1, disturbance=_W1, **_TUBE, not_applicable={"fallback_plan": RECURSIVELY_FEASIBLE}),
    _example("ScenarioMPC", rc.ScenarioMPC, lambda **kw: scalar_robust(rc.ScenarioMPC, **kw), _SCALAR, _X1, {},
             _BAD1, disturbance=_W1, **_TUBE),
    _example("NonlinearMPC", rc.NonlinearMPC, nonlinear_mpc),
    # the DC model's outputs are its states; its fallback is the plan with its feedback, if there is one
    _example("DCTubeMPC", rc.DCTubeMPC, dc_tube_mpc, rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], dt=1.0),
             ref={}, fallback="feedback", fallback_holds=False),
    _example("HybridMPC", rc.HybridMPC, hybrid_mpc),
    _example("ScaledMPC", rc.mpc.ScaledMPC, scaled),
    _example("SampledController-MRAC", SampledController, sampled_mrac,
             rc.LinearSystem.from_continuous([[-1.0]], [[0.5]], [[1.0]], dt=MRAC_DT), np.array([0.5]), {"r": 1.0},
             None, policy=False, not_applicable=_SAMPLED_NA),
    _example("SampledController-L1", SampledController, sampled_l1,
             rc.LinearSystem.from_continuous(_AM2 + np.outer(_B2C, _THETA), _B2C[:, None], [[1.0, 0.0]], dt=L1_DT),
             np.array([0.1, 0.0]), {"r": 1.0}, None, policy=False, not_applicable=_SAMPLED_NA),
    _example("CompiledMPC", rc.codegen.CompiledMPC, compiled_mpc),
    _example("CompiledExplicitMPC", rc.codegen.CompiledExplicitMPC, compiled_explicit_mpc, ref={}, policy=False,
             not_applicable=_POLICY_NA),
    _example("CompiledRobustMPC", rc.codegen.CompiledRobustMPC, compiled_tube_mpc, _SCALAR, _X1, {}, _BAD1,
             disturbance=_W1, **_TUBE),
]
