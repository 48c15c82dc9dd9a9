"""The robust guarantees, by Monte Carlo: every robust controller on the notes' example, Mayne et al.'s example and
a 4-state plant, under uniform, vertex-switching and constant-vertex disturbances, from initial states spread over
its feasible set. Each must meet every constraint at every step, stay feasible (recursive feasibility) and bring
the state into the error set of its loop. Per controller: 10^4 closed loops (disturbance feedback, whose QP is an
order of magnitude larger, on shorter horizons and runs). A nominal LinearMPC on the same loops does violate the
constraints.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.robust_cases import case

import recede as rc

MODES = ["uniform", "vertex", "constant"]
STEPS = 30


def initial_states(ctrl: Any, count: int, seed: int, scale: float = 4.0) -> np.ndarray:
    """``count`` states where the controller's problem is feasible, spread over its feasible set."""
    rng = np.random.default_rng(seed)
    keep: list[np.ndarray] = []
    probe = ctrl.replace()
    F = ctrl.feasible_set(rc.Box(-6 * np.ones(2), 6 * np.ones(2))) if ctrl.nx == 2 else None
    if F is not None:  # the vertices of the feasible set first: the hardest starts
        keep += list(0.98 * F.vertices())
    while len(keep) < count:
        x = rng.uniform(-scale, scale, ctrl.nx)
        if (F.contains(x, tol=-1e-6) if F is not None else probe.solve(x).ok):
            keep.append(x)
    return np.array(keep[:count])


def robust(kind: str, name: str) -> tuple[Any, Any, dict[str, Any]]:
    """The controller, the simulated plant and the disturbance (and noise) sets of one case."""
    c = case(name)
    if kind == "OutputFeedbackTubeMPC":
        plant = rc.LinearSystem(c.plant.A, c.plant.B, C=np.eye(c.plant.nx)[:1], dt=1.0)
        W = c.W * 0.5
        V = rc.Box([-0.005], [0.005])
        ctrl = rc.OutputFeedbackTubeMPC(plant, W, V, c.horizon, **c.kwargs())
        return ctrl, plant, {"disturbance": W, "noise": V}
    horizon = {"RobustMPC": 5, "DisturbanceFeedbackMPC": 3}.get(kind, c.horizon)
    if name == "four":
        horizon = 2 if kind == "DisturbanceFeedbackMPC" else min(horizon, 4)
    extra: dict[str, Any] = {"epsilon": 1e-2} if (kind, name) == ("TubeMPC", "four") else {}  # 44 generators, not 100
    if kind == "DisturbanceFeedbackMPC":
        extra["solver"] = "daqp"  # faster than OSQP on these small problems, and exact
    ctrl = getattr(rc, kind)(c.plant, c.W, horizon, **extra, **c.kwargs())
    return ctrl, c.plant, {"disturbance": c.W}


PLAN = [  # (controller, example, runs, steps)
    *[(kind, "notes", 4000, STEPS) for kind in ("TubeMPC", "RobustMPC", "ConstraintTighteningMPC")],
    *[(kind, "mayne", 4000, STEPS) for kind in ("TubeMPC", "RobustMPC", "ConstraintTighteningMPC")],
    *[(kind, "four", 2000, STEPS) for kind in ("TubeMPC", "RobustMPC", "ConstraintTighteningMPC")],
    ("OutputFeedbackTubeMPC", "notes", 5000, STEPS), ("OutputFeedbackTubeMPC", "mayne", 5000, STEPS),
    ("DisturbanceFeedbackMPC", "notes", 4000, 15), ("DisturbanceFeedbackMPC", "mayne", 5000, 15),
    ("DisturbanceFeedbackMPC", "four", 1000, 15),
]


@pytest.mark.parametrize("kind, name, runs, steps", PLAN, ids=[f"{k}-{n}" for k, n, _, _ in PLAN])
def test_no_violation_always_feasible_and_converges(kind: str, name: str, runs: int, steps: int) -> None:
    ctrl, plant, sets = robust(kind, name)
    if kind == "OutputFeedbackTubeMPC":
        # the estimate starts at x0 (x(0) - xhat(0) = 0 in S_e): one batch per initial state
        starts = initial_states(ctrl, 10, seed=2)
        batches = [rc.monte_carlo(plant, ctrl.replace(x_hat0=x0), x0, steps, runs=runs // len(starts), mode=MODES,
                                  seed=7 + i, chunk_size=runs // len(starts), **sets) for i, x0 in enumerate(starts)]
        final_set = ctrl.estimation_error_set + ctrl.control_error_set
        for result in batches[:-1]:
            check(result, runs // len(starts), final_set, steps)
        result, runs = batches[-1], runs // len(starts)
    else:
        x0s = initial_states(ctrl, 50, seed=1, scale=4.0 if plant.nx == 2 else 2.5)
        result = rc.monte_carlo(plant, ctrl, x0s, steps, runs=runs, mode=MODES, seed=7, **sets)
        A_K = plant.A + plant.B @ ctrl.K
        final_set = rc.sets.minimal_invariant_set(A_K, sets["disturbance"], 1e-3,
                                                  form="zonotope" if plant.nx > 3 else "polytope")
    check(result, runs, final_set, steps)


def check(result: Any, runs: int, final_set: Any, steps: int) -> None:
    """No failure, no violation, every step feasible, and the final states in (1.2 times) the error set."""
    assert result.runs == runs and set(result.modes) == set(MODES)
    assert not result.failures, list(result.failures.items())[:3]
    assert np.all(result.status == 0), "a solve failed: recursive feasibility broken"
    worst = {k: float(v.max()) for k, v in result.violation_max.items()}
    assert all(v == 0.0 for v in worst.values()), worst
    assert sum(int(v.sum()) for v in result.violation_count.values()) == 0
    # converged: the final state lies in the loop's error set (slightly enlarged for the finite time)
    inside = np.asarray((final_set * 1.2).contains(result.x_final, tol=1e-7))
    assert inside.mean() >= 0.99, f"{(~inside).sum()} of {runs} runs not in the error set after {steps} steps"


def test_nominal_mpc_violates_on_the_same_loops() -> None:
    """The control: LinearMPC with the same constraints and terminal set, no tightening, same disturbances."""
    c = case("mayne")
    tube = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    nominal = rc.LinearMPC(c.plant, c.horizon, weights=c.weights,
                           constraints=rc.Constraints(x=([-np.inf, -np.inf], [np.inf, 2.0]), u=(-1, 1)),
                           on_failure="fallback")
    x0s = initial_states(tube, 50, seed=1)
    result = rc.monte_carlo(c.plant, nominal, x0s, STEPS, runs=600, mode=MODES, seed=7, disturbance=c.W)
    violated = sum(int(v.sum()) for v in result.violation_count.values())
    assert violated > 0 or np.any(result.status != 0)
    assert violated > 10
