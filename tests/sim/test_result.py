"""SimulationResult: metrics on a hand-computable loop, CSV export and the figure."""

import csv
import dataclasses
import json

import numpy as np
import pytest
from matplotlib.figure import Figure
from numpy.testing import assert_allclose

import recede as rc
from recede.sim import simulate

HALVES = np.array([1.0, 0.5, 0.25, 0.125, 0.0625])  # x_t = 2^-t under u = -x/2 on x+ = x + u


def make_solution(**fields):
    if "_predict" in {f.name for f in dataclasses.fields(rc.Solution)}:
        fields.setdefault("_predict", None)
    return rc.Solution(**fields)


class HalvingController:
    """u = -x/2 with fixed weights and bounds; step 2 reports FALLBACK; solve times 1..4 ms."""

    horizon = 2
    nu = ny = 1
    Qy, Qx, Ru, Rdu = np.array([[2.0]]), np.array([[0.0]]), np.array([[4.0]]), np.array([[1.0]])
    bounds = {"u": (np.array([-0.3]), np.array([1.0])), "du": (np.array([-0.4]), np.array([0.4])),
              "y": (np.array([0.1]), np.array([2.0])), "x": (np.array([-np.inf]), np.array([np.inf]))}

    def __init__(self):
        self.t = 0

    def solve(self, x, *, r=None, u_prev=None, v=None):
        self.t += 1
        u = -0.5 * np.asarray(x, dtype=float)
        status = rc.Status.FALLBACK if self.t == 3 else rc.Status.OPTIMAL
        return make_solution(u=u, U=np.tile(u, (2, 1)), cost=1.0, status=status, iterations=self.t,
                             solve_time=1e-3 * self.t, active_set=(), slack=0.0, message="",
                             cause=rc.Status.INFEASIBLE if status is rc.Status.FALLBACK else None)


@pytest.fixture
def result():
    plant = rc.LinearSystem([[1.0]], [[1.0]], [[1.0]], dt=0.5, names={"x": ["h"], "u": ["q"], "y": ["level"]})
    return simulate(plant, HalvingController(), [1.0], 4, r=[0.0])


def test_trajectory_is_the_hand_one(result):
    assert_allclose(result.x[:, 0], HALVES)
    assert_allclose(result.u[:, 0], -0.5 * HALVES[:4])


def test_tracking_metrics(result):
    tracking = result.metrics()["tracking"]["level"]
    assert tracking["rms"] == pytest.approx(np.sqrt(np.sum(HALVES**2) / 5))
    assert tracking["max_abs"] == pytest.approx(1.0)
    # last 20 % of 5 samples = the last sample
    assert tracking["steady_state_rms"] == pytest.approx(0.0625)
    assert tracking["steady_state_max_abs"] == pytest.approx(0.0625)
    assert tracking["final"] == pytest.approx(0.0625)
    assert tracking["weighted"] is True


def test_closed_loop_cost_uses_the_controllers_weights(result):
    cost = result.metrics()["cost"]
    squares = np.sum(HALVES[1:] ** 2)  # 0.33203125
    assert cost["y"] == pytest.approx(2.0 * squares)       # Qy sum over y_1..y_T
    assert cost["u"] == pytest.approx(4.0 * np.sum((0.5 * HALVES[:4]) ** 2))  # Ru over u_0..u_{T-1}
    du = np.diff(np.r_[0.0, -0.5 * HALVES[:4]])            # u_{-1} = 0
    assert cost["du"] == pytest.approx(np.sum(du**2))
    assert cost["x"] == 0.0
    assert cost["total"] == pytest.approx(cost["y"] + cost["u"] + cost["du"])
    assert cost["total"] == pytest.approx(2.32421875)


def test_worst_violations(result):
    violation = result.metrics()["violation"]
    assert violation["u"] == pytest.approx(0.2)      # u_0 = -0.5 < -0.3
    assert violation["du"] == pytest.approx(0.1)     # du_0 = -0.5 < -0.4
    assert violation["y"] == pytest.approx(0.0375)   # y_4 = 0.0625 < 0.1 (y_0 is not checked)
    assert violation["x"] == 0.0                     # unbounded
    by_channel = result.metrics()["violation_by_channel"]
    assert by_channel["du"] == {"q": pytest.approx(0.1)}
    assert by_channel["y"] == {"level": pytest.approx(0.0375)}


def test_status_timing_and_json(result):
    metrics = result.metrics()
    assert metrics["status"]["OPTIMAL"] == 3 and metrics["status"]["FALLBACK"] == 1
    assert set(metrics["status"]) == {s.name for s in rc.Status}
    times = metrics["solve_time"]
    assert times["p50"] == pytest.approx(2.5e-3) and times["max"] == pytest.approx(4e-3)
    assert times["p90"] == pytest.approx(np.percentile([1, 2, 3, 4], 90) * 1e-3)
    assert metrics["iterations"] == {"mean": 2.5, "max": 4}
    assert metrics["peak"]["u"]["q"] == pytest.approx(0.5)
    assert metrics["steps"] == 4 and metrics["duration"] == 2.0
    json.dumps(metrics, allow_nan=False)


def test_round_off_is_not_a_violation():
    plant = rc.LinearSystem([[1.0]], [[1.0]], [[1.0]], dt=1.0)
    mpc = rc.LinearMPC(plant, 3, weights=rc.Weights(y=1.0, du=0.01),
                       constraints=rc.Constraints(u=(-0.2, 0.2)))
    res = simulate(plant, mpc, [0.0], 10, r=[5.0])
    assert np.max(np.abs(res.u)) == pytest.approx(0.2)
    assert res.metrics()["violation"] == {"u": 0.0, "du": 0.0, "y": 0.0, "x": 0.0}


def test_to_csv(result, tmp_path):
    path = tmp_path / "run.csv"
    result.to_csv(path)
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == ["t", "h", "level", "r_level", "q", "status", "solve_time"]
    assert len(rows) == 1 + 5
    assert rows[1][:5] == ["0.0", "1.0", "1.0", "0.0", "-0.5"]
    assert rows[3][5] == "FALLBACK" and float(rows[3][6]) == pytest.approx(3e-3)
    assert rows[-1][4:] == ["", "", ""]  # no input at the final sample


def test_to_csv_qualifies_clashing_names_and_adds_commanded(tmp_path):
    plant = rc.LinearSystem([[0.5, 0.0], [0.0, 0.5]], [[1.0], [0.0]], [[0.0, 1.0]], dt=1.0,
                            names={"x": ["a", "b"], "y": ["b"], "u": ["f"]})
    res = simulate(plant, HalvingController2(), [1.0, 1.0], 2, actuator_limits=0.1)
    res.to_csv(tmp_path / "c.csv")
    header = (tmp_path / "c.csv").read_text().splitlines()[0].split(",")
    assert header == ["t", "x.a", "x.b", "y.b", "r_b", "f", "f_commanded", "status", "solve_time"]


class HalvingController2(HalvingController):
    def solve(self, x, *, r=None, u_prev=None, v=None):
        u = np.array([-0.5 * x[0]])
        return make_solution(u=u, U=np.tile(u, (2, 1)), cost=0.0, status=rc.Status.OPTIMAL, iterations=1,
                             solve_time=0.0, active_set=(), slack=0.0, message="", cause=None)


def test_plot(result):
    fig = result.plot(title="halving")
    assert isinstance(fig, Figure)
    axes = fig.get_axes()
    assert len(axes) == 4  # output, input, bounded increment, status strip (one FALLBACK step)
    assert [a.get_ylabel() for a in axes] == ["level", "q", "Δq", "status"]
    assert axes[-1].get_xlabel() == "time [s]"
    legend = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert "reference" in legend and "constraint" in legend
    fig = result.plot(states=True, units={"y": ["m"], "u": ["m3/s"], "x": ["m"]})
    assert [a.get_ylabel() for a in fig.get_axes()[:4]] == ["level [m]", "q [m3/s]", "Δq [m3/s]", "h [m]"]


def test_plot_without_fallback_has_no_strip():
    plant = rc.LinearSystem([[1.0]], [[1.0]], [[1.0]], dt=1.0)
    mpc = rc.LinearMPC(plant, 3, weights=rc.Weights(y=1.0, du=0.1))
    fig = simulate(plant, mpc, [0.0], 5, r=[1.0]).plot()
    assert len(fig.get_axes()) == 2


def test_result_pickles_and_copies_and_stays_read_only():
    import copy
    import pickle

    import recede as rc
    plant = rc.LinearSystem(np.eye(1), np.eye(1), dt=1.0)
    sim = rc.simulate(plant, rc.LinearMPC(plant, 3, weights=rc.Weights(x=1.0, u=1.0),
                                          constraints=rc.Constraints(u=(-0.5, 0.5))), [1.0], steps=4)
    for twin in (pickle.loads(pickle.dumps(sim)), copy.copy(sim), copy.deepcopy(sim)):
        np.testing.assert_array_equal(twin.x, sim.x)
        assert twin.metrics() == sim.metrics() and twin.status == sim.status
        assert not twin.x.flags.writeable and not twin.bounds["u"][0].flags.writeable
