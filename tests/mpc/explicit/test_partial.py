"""PartialEnumerationMPC: the table's moves equal the QP's; hits grow along a loop; eviction keeps it exact."""

import numpy as np
import pytest

import recede as rc


def regulator(N=5):
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0)
    return plant, rc.LinearMPC(plant, N, weights=rc.Weights(x=[1.0, 0.0], u=1.0),
                               constraints=rc.Constraints(u=(-1, 1), x=(-10, 10)))


@pytest.mark.parametrize("size", [100, 3])
def test_moves_equal_the_qp_along_closed_loops(size):
    plant, mpc = regulator()
    pe = rc.mpc.PartialEnumerationMPC(mpc, rc.Box(-10 * np.ones(2), 10 * np.ones(2)), max_regions=size)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(30):
        x = rng.uniform(-6, 6, 2)
        for _ in range(15):
            reference = mpc.solve(x)
            sol = pe.solve(x)
            assert sol.status is reference.status
            if not reference.ok:
                break
            worst = max(worst, float(np.abs(sol.u - reference.u).max()))
            x = plant.A @ x + plant.B @ sol.u
    assert worst < 1e-8
    stats = pe.statistics
    assert stats["calls"] == stats["hits"] + stats["misses"] and stats["hits"] > stats["misses"]
    assert stats["regions"] <= size
    if size == 3:
        assert stats["evictions"] > 0


def test_infeasible_states_come_back_as_the_qp_says():
    _, mpc = regulator()
    pe = rc.mpc.PartialEnumerationMPC(mpc, rc.Box(-10 * np.ones(2), 10 * np.ones(2)))
    far = np.array([9.5, 9.5])
    assert pe.solve(far).status is rc.Status.INFEASIBLE
    with pytest.raises(rc.errors.InfeasibleError):
        pe(far)
    assert pe.statistics["infeasible"] == 2


def test_simulate_drives_it_and_bad_input_is_named():
    plant, mpc = regulator()
    pe = rc.mpc.PartialEnumerationMPC(mpc, rc.Box(-10 * np.ones(2), 10 * np.ones(2)))
    sim = rc.simulate(plant, pe, [4.0, 0.0], steps=20)
    ref = rc.simulate(plant, mpc, [4.0, 0.0], steps=20)
    np.testing.assert_allclose(sim.u, ref.u, atol=1e-8)
    with pytest.raises(rc.errors.InvalidParameterError, match="max_regions"):
        rc.mpc.PartialEnumerationMPC(mpc, rc.Box(-np.ones(2), np.ones(2)), max_regions=0)
    with pytest.raises(rc.errors.InvalidParameterError, match="region"):
        rc.mpc.PartialEnumerationMPC(mpc)


def test_reset_empties_the_table_and_the_protocol_is_the_mpcs():
    _, mpc = regulator()
    box = rc.Box(-10 * np.ones(2), 10 * np.ones(2))
    pe = rc.mpc.PartialEnumerationMPC(mpc, box)
    for x in ([3.0, 1.0], [3.0, 1.0], [-2.0, 0.5]):
        pe(np.array(x))
    assert pe.statistics["hits"] == 1 and pe.statistics["regions"] >= 1
    pe.reset()
    assert pe.statistics == {"calls": 0, "hits": 0, "misses": 0, "infeasible": 0, "evictions": 0, "regions": 0}
    pe(np.array([3.0, 1.0]))
    assert pe.statistics["misses"] == 1  # a state met before the reset is a miss again
    exported = pe.export()
    assert exported.qp is mpc.qp and exported.extra["bound"] is pe.bound
    assert pe.cost_terms().weights.keys() == mpc.cost_terms().weights.keys()


def test_the_inner_failure_policy_decides_where_the_qp_is_solved():
    _, mpc = regulator()
    pe = rc.mpc.PartialEnumerationMPC(mpc.replace(on_failure="fallback"), rc.Box(-10 * np.ones(2), 10 * np.ones(2)))
    reference = mpc.replace(on_failure="fallback")
    assert pe.on_failure == "fallback"
    outside = np.array([10.5, -2.0])  # beyond the table's bound but feasible (x_0 is not constrained): the QP's step
    far = np.array([9.5, 9.5])  # infeasible: the QP's own step, its fallback applied
    for x in (outside, far, far):
        got, expected = pe.solve(x), reference.solve(x)
        assert got.status is expected.status
        np.testing.assert_allclose(got.u, expected.u, atol=1e-8)
    assert got.status is rc.Status.FALLBACK and "applied move 2 of the plan made 2 step(s) ago" in got.message
    assert pe.statistics["infeasible"] == 2
