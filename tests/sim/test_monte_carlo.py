"""monte_carlo: sampling, reproducibility across executors, violation accounting, failures, inputs."""

import json
import math
import pickle

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import recede as rc
from recede.errors import DimensionError, InvalidParameterError
from recede.sim import MonteCarloResult, monte_carlo, simulate
from recede.sim._mc_runner import FAILED, FALLBACK, NOT_RUN, OK, dumps
from recede.sim._metrics import closed_loop_cost
from recede.sim._sampling import SetSampler
from support.tolerances import DAQP_PRIMAL_TOL, SAFETY


def plant():
    return rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0)


def nominal_mpc(**kw):
    """LinearMPC on the double integrator with |u| <= 1 and |x_i| <= (5, 1): knows nothing of W."""
    return rc.LinearMPC(plant(), 8, weights=rc.Weights(x=[1.0, 1.0], u=0.1, terminal="lqr"),
                        constraints=rc.Constraints(u=(-1.0, 1.0), x=([-5.0, -1.0], [5.0, 1.0])), **kw)


HEXAGON = rc.Polytope.from_vertices(0.2 * np.array([[1, 0], [0.5, 0.8], [-0.5, 0.8], [-1, 0], [-0.5, -0.8],
                                                    [0.5, -0.8]], dtype=float))
X0S = np.array([[2.0, 0.0], [-1.5, 0.5], [0.5, -0.5]])


def inside(S, points, tol=1e-12):
    """Row-wise membership of points in a polytope (the H-representation, with an absolute tol)."""
    P = S.to_polytope() if isinstance(S, rc.sets.Zonotope) else S
    return np.all(points @ P.A.T <= P.b + tol, axis=1)


def assert_same(a: MonteCarloResult, b: MonteCarloResult):
    """Bit-for-bit equality of everything computed (not the timings): the executors' contract. The same
    chunks (they depend only on runs and chunk_size), hence the same warm starts, run by the same code on one
    machine give the same bits wherever they run; another chunking does not (see :func:`assert_agree`)."""
    for name in ("status", "completed", "x_final", "cost", "x", "u", "y", "w"):
        left, right = getattr(a, name), getattr(b, name)
        if left is None:
            assert right is None
        else:
            assert_array_equal(left, right, strict=True)
    for kind in a.violation_count:
        assert_array_equal(a.violation_count[kind], b.violation_count[kind])
        assert_array_equal(a.violation_max[kind], b.violation_max[kind])
    assert a.failures == b.failures


#: Runs whose DAQP warm start differs (another chunk_size, a controller rebuilt per run, a replay by simulate)
#: agree to what DAQP was asked for, not bit for bit (monte_carlo's chunk_size docs): each move to
#: SAFETY * DAQP_PRIMAL_TOL, the states and costs of these stable loops to that relative to their size.
WARM_START_TOL = SAFETY * DAQP_PRIMAL_TOL


def assert_agree(a: MonteCarloResult, b: MonteCarloResult):
    """The same draws, statuses, failed runs and violation counts; trajectories, costs and violation sizes
    to :data:`WARM_START_TOL` (NaN where a run stopped, in both)."""
    for name in ("status", "completed", "w", "noise"):
        left, right = getattr(a, name), getattr(b, name)
        if left is None:
            assert right is None
        else:
            assert_array_equal(left, right, strict=True)
    for name in ("x_final", "cost", "x", "u", "y"):
        left, right = getattr(a, name), getattr(b, name)
        if left is None:
            assert right is None
        else:
            scale = max(1.0, float(np.nanmax(np.abs(left))))
            assert_allclose(right, left, rtol=0, atol=WARM_START_TOL * scale, equal_nan=True, err_msg=name)
    for kind in a.violation_count:
        assert_array_equal(a.violation_count[kind], b.violation_count[kind])
        assert_allclose(b.violation_max[kind], a.violation_max[kind], rtol=0, atol=WARM_START_TOL)
    assert a.failures.keys() == b.failures.keys()


# -- sampling -----------------------------------------------------------------------------------------
def test_triangulation_covers_the_set_and_samples_are_uniform():
    sampler = SetSampler(HEXAGON, "disturbance", "test", 2)
    assert sampler.hull_volume == pytest.approx(HEXAGON.volume(), rel=1e-12)
    points = sampler.uniform(np.random.default_rng(3), 40_000)
    assert np.all(inside(HEXAGON, points))
    # the share of points in a sub-region matches its area share (binomial, within 4 sigma)
    corner = HEXAGON & rc.Polytope([[1.0, 1.0]], [0.05])
    p = corner.volume() / HEXAGON.volume()
    share = np.mean(inside(corner, points, tol=0.0))
    assert abs(share - p) < 4 * math.sqrt(p * (1 - p) / points.shape[0])
    # and so does the mean (the centroid, 0 by symmetry)
    assert np.all(np.abs(points.mean(axis=0)) < 4 * points.std(axis=0) / math.sqrt(points.shape[0]))


def test_lower_dimensional_sets_are_sampled_in_their_affine_hull():
    segment = rc.Polytope.from_vertices([[0.0, -0.1], [0.0, 0.3]])
    points = SetSampler(segment, "disturbance", "test", 2).uniform(np.random.default_rng(0), 5000)
    # on the line x1 = 0 to round-off: the hull's basis is an SVD's (LAPACK), e2 to a few eps but not bit for
    # bit on every build, times |local coordinates| <= 0.2
    assert np.abs(points[:, 0]).max() <= 100 * np.finfo(float).eps * 0.2
    assert points[:, 1].min() >= -0.1 and points[:, 1].max() <= 0.3
    assert points[:, 1].mean() == pytest.approx(0.1, abs=0.01)
    flat = rc.Box([0.0, -0.1], [0.0, 0.1])
    vertices = SetSampler(flat, "disturbance", "test", 2).vertex(np.random.default_rng(0), 200)
    assert set(map(tuple, vertices)) == {(0.0, -0.1), (0.0, 0.1)}
    zono = rc.sets.Zonotope([0.0, 0.0], [[0.1, 0.05, 0.0], [0.0, 0.05, 0.1]])
    zs = SetSampler(zono, "disturbance", "test", 2)
    assert zs.hull_volume == pytest.approx(zono.volume(), rel=1e-9)
    assert np.all(inside(zono, zs.uniform(np.random.default_rng(1), 500)))


@pytest.mark.parametrize("W", [rc.Box([-0.1, -0.2], [0.1, 0.2]), HEXAGON], ids=["box", "hexagon"])
def test_modes_draw_inside_W_and_vertex_modes_exactly_at_vertices(W):
    res = monte_carlo(plant(), nominal_mpc(), X0S, 20, disturbance=W, runs=18,
                      mode=["uniform", "vertex", "constant"], keep="all")
    sampler = SetSampler(W, "disturbance", "test", 2)
    V = W.vertices()
    for i in range(res.runs):
        w = res.w[i]
        name = res.modes[res.mode[i]]
        assert np.all(inside(W, w)), name
        if name == "uniform":
            assert not np.any(sampler.is_vertex(w))  # a continuous draw never lands on a vertex
        else:
            # exactly (bit for bit) one of the vertices
            assert all(any(np.array_equal(row, v) for v in V) for row in w), name
        if name == "constant":
            assert np.all(w == w[0])
        if name == "vertex":
            assert len({tuple(row) for row in w}) > 1
    assert list(np.bincount(res.mode)) == [6, 6, 6]
    assert_array_equal(res.mode, (np.arange(18) // 3) % 3)


def test_run_i_uses_child_i_of_the_seed_sequence():
    W = rc.Box([-0.1, -0.2], [0.1, 0.2])
    res = monte_carlo(plant(), nominal_mpc(), X0S, 15, disturbance=W, runs=7, seed=42, keep="all")
    children = np.random.SeedSequence(42).spawn(7)
    for i in (0, 3, 6):
        u = np.random.default_rng(children[i]).random((15, 2))
        assert_array_equal(res.w[i], W.lo + (W.hi - W.lo) * u)
    # the same run gets the same stream whatever the batch size (and runs 0..6 share one chunk in both
    # batches, chunk_size 10: the same warm starts, so the same states bit for bit)
    more = monte_carlo(plant(), nominal_mpc(), X0S, 15, disturbance=W, runs=10, seed=42, keep="all")
    assert_array_equal(more.w[:7], res.w)
    assert_array_equal(more.x[:7], res.x)


# -- reproducibility -----------------------------------------------------------------------------------
def test_same_seed_same_result_other_seed_other_result_and_chunking_does_not_matter():
    W = rc.Box([-0.1, -0.1], [0.1, 0.1])
    kw = dict(disturbance=W, runs=24, mode=["uniform", "vertex"], keep="all")
    a = monte_carlo(plant(), nominal_mpc(), X0S, 30, seed=1, **kw)
    b = monte_carlo(plant(), nominal_mpc(), X0S, 30, seed=1, **kw)
    assert_same(a, b)
    c = monte_carlo(plant(), nominal_mpc(), X0S, 30, seed=2, **kw)
    assert not np.array_equal(a.w, c.w)
    # DAQP warm-starts across the runs of a chunk: another chunking or a controller rebuilt per run changes
    # the warm start, and with it the result within DAQP's tolerance (not bit for bit on every machine)
    assert_agree(a, monte_carlo(plant(), nominal_mpc(), X0S, 30, seed=1, chunk_size=5, **kw))
    assert_agree(a, monte_carlo(plant(), nominal_mpc(), X0S, 30, seed=1, reset="replace", **kw))
    assert a.reset == "state" and a.chunk_size == 10


def test_the_callers_controller_is_not_touched():
    mpc = nominal_mpc()
    before = mpc._memory.plan
    monte_carlo(plant(), mpc, X0S, 5, disturbance=rc.Box([-0.1, -0.1], [0.1, 0.1]))
    assert mpc._memory.plan is before


def test_serial_equals_processes():
    W = HEXAGON
    kw = dict(disturbance=W, runs=40, mode=["uniform", "vertex", "constant"], keep="all", seed=7)
    serial = monte_carlo(plant(), nominal_mpc(), X0S, 25, **kw)
    pooled = monte_carlo(plant(), nominal_mpc(), X0S, 25, executor="processes", workers=2, **kw)
    assert pooled.executor.startswith("processes (2 workers")
    assert_same(serial, pooled)


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    import dask

    # forked worker processes inherit the imported recede (a spawned one takes seconds to import it);
    # the code path inside the workers is the same
    with dask.config.set({"distributed.worker.multiprocessing-method": "fork"}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                     silence_logs=40) as cluster, distributed.Client(cluster) as client:
        yield client


def test_serial_equals_dask_and_progress_is_reported(dask_client):
    kw = dict(disturbance=rc.Box([-0.2, -0.4], [0.2, 0.4]), runs=60, mode=["uniform", "vertex"],
              keep="all", seed=11, chunk_size=7)
    x0s = [[4.9, 0.9], [-1.5, 0.5]]
    serial = monte_carlo(plant(), nominal_mpc(on_failure="fallback"), x0s, 25, **kw)
    seen = []
    remote = monte_carlo(plant(), nominal_mpc(on_failure="fallback"), x0s, 25, executor=dask_client,
                         progress=lambda done, total: seen.append((done, total)), **kw)
    assert remote.executor == "dask (2 workers)"
    assert_same(serial, remote)
    assert len(seen) == math.ceil(60 / 7) and seen[-1] == (60, 60)
    assert sorted(d for d, _ in seen) == [d for d, _ in seen]
    assert serial.status_counts()["fallback"] > 0  # the comparison covers the fallback path too


# -- violation accounting --------------------------------------------------------------------------------
def test_nominal_mpc_violates_with_a_large_W_and_not_with_W_zero():
    kw = dict(runs=30, mode=["uniform", "vertex", "constant"], keep="all")
    big = monte_carlo(plant(), nominal_mpc(on_failure="fallback"), X0S, 40,
                      disturbance=rc.Box([-0.2, -0.4], [0.2, 0.4]), **kw)
    assert big.total_violations > 0
    assert big.violation_count["x"][:, [2, 3]].sum() > 0  # the velocity rows
    assert big.violating_runs.size > 0
    zero = monte_carlo(plant(), nominal_mpc(on_failure="fallback"), X0S, 40,
                       disturbance=rc.Box([0.0, 0.0], [0.0, 0.0]), **kw)
    assert zero.total_violations == 0 and zero.violating_runs.size == 0
    assert zero.status_counts() == {"ok": 30 * 40, "fallback": 0, "failed": 0, "not_run": 0}
    assert_array_equal(zero.feasible_fraction, 1.0)
    assert [e["label"] for e in zero.violations()["x"]] == ["x1 <= 5", "x1 >= -5", "x2 <= 1", "x2 >= -1"]


def test_counts_and_magnitudes_match_a_hand_recount_and_costs_match_closed_loop_cost():
    mpc = nominal_mpc()
    res = monte_carlo(plant(), mpc, [[4.9, 0.9], [-1.5, 0.5], [0.5, -0.5]], 30,
                      disturbance=rc.Box([-0.2, -0.4], [0.2, 0.4]), runs=30,
                      mode=["uniform", "vertex"], keep="all", seed=5)
    bounds = mpc.bounds
    weights = {"Qx": mpc.Qx, "Ru": mpc.Ru, "Rdu": mpc.Rdu, "Qy": mpc.Qy}
    for i in range(res.runs):
        k = int(res.completed[i])
        X, U = res.x[i, : k + 1], res.u[i, :k]
        for kind, Z in (("x", X[1:]), ("u", U)):
            lo, hi = bounds[kind]
            entries = res.constraints[kind]
            for j, label in enumerate(entries.labels):
                channel, upper = j // 2, j % 2 == 0
                excess = (Z[:, channel] - hi[channel]) if upper else (lo[channel] - Z[:, channel])
                bad = excess > 1e-9 * max(1.0, abs(hi[channel] if upper else lo[channel]))
                assert res.violation_count[kind][i, j] == np.count_nonzero(bad), (i, label)
                assert res.violation_max[kind][i, j] == pytest.approx(excess[bad].max() if bad.any() else 0.0,
                                                                      rel=1e-12, abs=1e-15)
        Y = X @ plant().C.T
        hand = closed_loop_cost(X, U, Y, np.zeros_like(Y), np.zeros(1), weights)["total"]
        assert res.cost[i] == pytest.approx(hand, rel=1e-12)
    assert res.failed_runs.size > 0  # infeasible states occurred, so the stop path was counted too
    stats = res.cost_statistics()
    done = res.cost[res.completed == res.steps]
    assert stats["n"] == done.size and stats["mean"] == pytest.approx(done.mean())
    assert stats["p95"] == pytest.approx(np.percentile(done, 95))


def test_a_failed_solve_stops_only_that_run():
    res = monte_carlo(plant(), nominal_mpc(), [[4.9, 0.9], [0.0, 0.0]], 30,
                      disturbance=rc.Box([-0.2, -0.4], [0.2, 0.4]), runs=20, mode="vertex", keep="all")
    failed = res.failed_runs
    assert failed.size > 0 and failed.size < res.runs
    for i in failed:
        k = res.completed[i]
        assert res.status[i, k] == FAILED
        assert np.all(res.status[i, :k] == OK) and np.all(res.status[i, k + 1:] == NOT_RUN)
        assert np.all(np.isnan(res.x[i, k + 1:])) and np.all(np.isfinite(res.x[i, : k + 1]))
        assert res.failures[i].startswith(f"step {k}: InfeasibleError")
        assert_array_equal(res.x_final[i], res.x[i, k])
    assert_array_equal(res.infeasible_count, np.count_nonzero(res.status == FAILED, axis=0))
    assert_allclose(res.feasible_fraction, np.mean(res.status == OK, axis=0))
    assert res.cost_statistics()["n"] == res.runs - failed.size


def test_fallback_steps_are_counted_and_the_run_continues():
    res = monte_carlo(plant(), nominal_mpc(on_failure="fallback"), [[4.9, 0.9]], 30,
                      disturbance=rc.Box([-0.2, -0.4], [0.2, 0.4]), runs=10, mode="vertex", keep="all")
    assert res.failed_runs.size == 0
    assert np.any(res.status == FALLBACK)
    assert_array_equal(res.infeasible_count, np.count_nonzero(res.status == FALLBACK, axis=0))
    assert res.feasible_fraction.min() < 1.0


def test_a_run_replays_exactly_through_simulate_with_noise():
    """The whole loop, cross-checked: simulate() with the run's own w and noise gives its trajectory."""
    mpc = nominal_mpc(on_failure="fallback")
    res = monte_carlo(plant(), mpc, X0S, 25, disturbance=HEXAGON, noise=rc.Box([-0.01, -0.02], [0.01, 0.02]),
                      runs=6, mode=["uniform", "vertex"], keep="all", seed=9)
    assert np.all(np.abs(res.noise) <= [0.01, 0.02])
    for i in range(res.runs):
        noise = np.vstack([res.noise[i], np.zeros((1, 2))])
        sim = simulate(plant(), mpc.replace(), res.x[i, 0], 25, w=res.w[i], noise=noise)
        # a fresh controller: run i > 0 of the chunk started from the warm start run i - 1 left
        assert_allclose(sim.x, res.x[i], rtol=0, atol=WARM_START_TOL * max(1.0, np.abs(res.x[i]).max()))
        assert_allclose(sim.u, res.u[i], rtol=0, atol=WARM_START_TOL)


def test_output_feedback_controller_gets_noisy_outputs():
    model = plant()
    ctrl = rc.OffsetFreeMPC(model, 10, weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(u=(-1, 1)))
    V = rc.Box([-0.01], [0.01])
    kw = dict(disturbance=rc.Box([-0.02, -0.02], [0.02, 0.02]), noise=V, runs=8, keep="all", seed=3)
    a = monte_carlo(model, ctrl, X0S, 20, **kw)
    assert a.reset == "state" and a.noise.shape == (8, 20, 1)
    assert np.all(np.abs(a.noise) <= 0.01)
    assert_agree(a, monte_carlo(model, ctrl, X0S, 20, reset="replace", **kw))  # a cold DAQP per run
    sim = simulate(model, ctrl.replace(), a.x[2, 0], 20, w=a.w[2], noise=np.vstack([a.noise[2], [[0.0]]]))
    assert_allclose(sim.x, a.x[2], rtol=0, atol=WARM_START_TOL * max(1.0, np.abs(a.x[2]).max()))
    assert_allclose(a.y, a.x @ model.C.T)  # recorded outputs are the true ones


class WithConstraintSets:
    """A LinearMPC that reports original constraint sets (as the robust controllers do)."""

    def __init__(self, inner, sets):
        self.inner, self.constraint_sets = inner, sets
        self.nx, self.nu, self.ny = inner.nx, inner.nu, inner.ny

    def __call__(self, x, **kw):
        return self.inner(x, **kw)

    def replace(self):
        return WithConstraintSets(self.inner.replace(), self.constraint_sets)


def test_constraint_sets_are_preferred_to_bounds_and_rows_are_normalised():
    diamond = rc.Polytope([[1, 1], [1, -1], [-1, 1], [-1, -1]], [2.0, 2.0, 2.0, 2.0])
    ctrl = WithConstraintSets(nominal_mpc(), {"x": diamond, "u": rc.Box([-1.0], [1.0])})
    res = monte_carlo(plant(), ctrl, X0S, 20, disturbance=rc.Box([-0.2, -0.4], [0.2, 0.4]), runs=9,
                      keep="all", mode="vertex")
    rows = res.constraints["x"]
    assert rows.source == "constraint_sets" and rows.labels[0] == "0.7071 x1 + 0.7071 x2 <= 1.414"
    assert res.reset == "replace"  # an unknown controller is rebuilt for every run
    X = res.x[:, 1:, :]
    excess = (X @ np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]).T - 2.0) / math.sqrt(2)
    valid = np.isfinite(excess)
    counted = np.count_nonzero(np.where(valid, excess, -1) > 1e-9 * math.sqrt(2), axis=1)
    assert_array_equal(res.violation_count["x"], counted)
    assert counted.sum() > 0


# -- results -----------------------------------------------------------------------------------------------
def test_summary_dict_plot_and_summary_mode():
    kw = dict(disturbance=rc.Box([-0.2, -0.4], [0.2, 0.4]), runs=12, mode=["uniform", "constant"], seed=4)
    res = monte_carlo(plant(), nominal_mpc(on_failure="fallback"), X0S, 20, **kw)
    assert res.kept
    text = res.summary()
    assert "x2 >= -1" in text and "mode 'constant'" in text and "cost over" in text
    data = json.loads(json.dumps(res.to_dict(trajectories=True)))
    assert data["runs"] == 12 and len(data["feasible_fraction"]) == 20 and len(data["x"]) == 12
    assert data["violations"]["x"][3]["samples"] == int(res.violation_count["x"][:, 3].sum())
    fig = res.plot()
    assert len(fig.axes) == 1 and fig.axes[0].get_xlabel() == "x1"
    assert len(res.plot(phase=False).axes) == 2
    with pytest.raises(InvalidParameterError, match="dims"):
        res.plot(dims=(0, 0))
    small = monte_carlo(plant(), nominal_mpc(on_failure="fallback"), X0S, 20, keep="summary", **kw)
    assert small.x is None and small.w is None and not small.kept
    assert_array_equal(small.cost, res.cost)
    assert_array_equal(small.violation_count["x"], res.violation_count["x"])
    assert_array_equal(small.x_final, res.x_final)
    with pytest.raises(InvalidParameterError, match="keep='all'"):
        small.plot()
    assert "MonteCarloResult(runs=12" in repr(small)
    again = pickle.loads(pickle.dumps(small))
    assert_array_equal(again.cost, small.cost)


def test_controllers_ship_as_their_constructor_arguments():
    mpc = nominal_mpc()
    mpc(np.array([1.0, 0.0]))
    rebuilt = pickle.loads(dumps(mpc))
    assert type(rebuilt) is rc.LinearMPC and rebuilt._memory.plan is None
    assert_array_equal(rebuilt(np.array([1.0, 0.2])), mpc.replace()(np.array([1.0, 0.2])))
    assert mpc.__reduce__()[1][0] is rc.LinearMPC
    plain = pickle.loads(pickle.dumps(mpc))  # PredictiveController.__reduce__: a fresh controller
    assert type(plain) is rc.LinearMPC and plain._memory.plan is None
    assert_array_equal(plain(np.array([1.0, 0.2])), mpc.replace()(np.array([1.0, 0.2])))


# -- bad input -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, error, match", [
    (dict(disturbance=rc.Polytope([[1.0, 0.0]], [1.0])), InvalidParameterError, "'disturbance'.*unbounded"),
    (dict(disturbance=rc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [-1.0, -1.0])), InvalidParameterError,
     "'disturbance'.*empty"),
    (dict(disturbance=rc.Box([-1.0], [1.0])), DimensionError, "disturbance.*dimension 1.*dimension 2"),
    (dict(disturbance=np.ones(2)), InvalidParameterError, "'disturbance'.*Box, Polytope or Zonotope"),
    (dict(noise=rc.Box([-1.0], [1.0])), DimensionError, "noise.*dimension 2"),
    (dict(mode="vertices"), InvalidParameterError, "'mode'.*Did you mean 'vertex'"),
    (dict(mode=[]), InvalidParameterError, "'mode'"),
    (dict(runs=0), InvalidParameterError, "'runs'.*>= 1"),
    (dict(runs=2.5), InvalidParameterError, "'runs'"),
    (dict(chunk_size=0), InvalidParameterError, "'chunk_size'"),
    (dict(keep="some"), InvalidParameterError, "'keep'"),
    (dict(executor="threads"), InvalidParameterError, "'executor'"),
    (dict(executor=object()), InvalidParameterError, "'executor'"),
    (dict(seed=-1), InvalidParameterError, "'seed'"),
    (dict(workers=2), InvalidParameterError, "'workers'.*executor='processes' only"),
    (dict(workers=0, executor="processes"), InvalidParameterError, "'workers'"),
    (dict(progress="yes"), InvalidParameterError, "'progress'"),
])
def test_bad_input_names_the_argument(kwargs, error, match):
    with pytest.raises(error, match=match):
        monte_carlo(plant(), nominal_mpc(), X0S, 5, **kwargs)


@pytest.mark.parametrize("x0s", [[1.0, 2.0, 3.0], np.zeros((3, 3)), np.zeros((0, 2)), [[np.nan, 0.0]]])
def test_wrong_initial_states_name_x0s(x0s):
    with pytest.raises((DimensionError, InvalidParameterError), match="x0s"):
        monte_carlo(plant(), nominal_mpc(), x0s, 5)


def test_wrong_plant_steps_and_controller():
    with pytest.raises(InvalidParameterError, match="'plant'"):
        monte_carlo("plant", nominal_mpc(), X0S, 5)
    with pytest.raises(InvalidParameterError, match="'steps'"):
        monte_carlo(plant(), nominal_mpc(), X0S, 0)
    with pytest.raises(InvalidParameterError, match="'controller'"):
        monte_carlo(plant(), object(), X0S, 5)
    other = rc.LinearSystem(np.eye(3), np.ones((3, 1)), dt=1.0)
    with pytest.raises(DimensionError, match="nx=3"):
        monte_carlo(other, nominal_mpc(), np.zeros(3), 5)


# -- house conventions (as tests/test_conventions.py checks them) ----------------------------------------------
@pytest.mark.parametrize("obj", [monte_carlo, MonteCarloResult.plot, MonteCarloResult.to_dict, simulate],
                         ids=lambda o: o.__qualname__)
def test_every_parameter_is_documented(obj):
    from test_conventions import documented_parameters, signature_parameters

    assert not set(signature_parameters(obj)) - documented_parameters(obj)


def test_unknown_keyword_raises_and_the_result_is_frozen():
    from recede.errors import UnknownParameterError

    with pytest.raises(UnknownParameterError):
        monte_carlo(plant(), nominal_mpc(), X0S, 5, W=rc.Box([-0.1, -0.1], [0.1, 0.1]))
    res = monte_carlo(plant(), nominal_mpc(), X0S, 5)
    with pytest.raises(AttributeError):
        res.runs = 3
    with pytest.raises(AttributeError):
        res.not_an_attribute = 1
    assert rc.monte_carlo is monte_carlo and "monte_carlo" in rc.__all__


def test_reference_reaches_the_controller_and_the_cost():
    mpc = rc.LinearMPC(plant(), 6, weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(u=(-1.0, 1.0)))
    r = np.array([[0.0]] * 5 + [[1.0]] * 20)
    res = monte_carlo(plant(), mpc, [[0.0, 0.0]], 20, disturbance=rc.Box([-0.01, -0.01], [0.01, 0.01]), runs=3,
                      r=r, keep="all")
    sim = simulate(plant(), mpc.replace(), [0.0, 0.0], 20, r=r, w=res.w[1])  # cold, where run 1 was warm
    assert_allclose(sim.x, res.x[1], rtol=0, atol=WARM_START_TOL * max(1.0, np.abs(res.x[1]).max()))
    assert res.cost[1] == pytest.approx(sim.metrics()["cost"]["total"], rel=WARM_START_TOL)
    assert res.y[1, -1, 0] == pytest.approx(1.0, abs=0.1)
    with pytest.raises(DimensionError, match="r of monte_carlo"):
        monte_carlo(plant(), mpc, [[0.0, 0.0]], 20, r=np.zeros((4, 2)))


def test_any_concurrent_futures_executor_gives_the_same_result():
    from concurrent.futures import ThreadPoolExecutor

    kw = dict(disturbance=HEXAGON, runs=20, mode="vertex", keep="all", seed=2, chunk_size=6)
    serial = monte_carlo(plant(), nominal_mpc(), X0S, 15, **kw)
    with ThreadPoolExecutor(2) as pool:
        threaded = monte_carlo(plant(), nominal_mpc(), X0S, 15, executor=pool, **kw)
    assert threaded.executor == "ThreadPoolExecutor"
    assert_same(serial, threaded)


def test_nonlinear_and_hybrid_plants_run_through_their_own_step():
    """A PWA plant under HybridMPC and a nonlinear plant under NonlinearMPC: each run equals simulate's."""
    pwa = rc.PWASystem([[[1.0, 1.0], [0.0, 1.0]], [[1.0, 1.0], [0.0, 0.8]]], [[[0.0], [1.0]]] * 2,
                       [rc.Polytope([[-1.0, 0.0]], [0.0]), rc.Polytope([[1.0, 0.0]], [0.0])])
    hybrid = rc.HybridMPC(pwa, 4, weights=rc.Weights(x=[1.0, 1.0], u=0.1),
                          constraints=rc.Constraints(u=(-1.0, 1.0), x=(-5.0, 5.0)))
    box = rc.Box([-0.02, -0.02], [0.02, 0.02])
    mc = rc.monte_carlo(pwa, hybrid, [[2.0, 0.0], [-1.5, 0.5]], steps=8, disturbance=box, runs=4, seed=3,
                        keep="all")
    assert mc.status.max() == 0 and mc.y.shape == (4, 9, 2)
    again = rc.simulate(pwa, hybrid.replace(), mc.x0s[1], 8, w=mc.w[1])
    np.testing.assert_allclose(mc.x[1], again.x, atol=1e-9)
    pooled = rc.monte_carlo(pwa, hybrid, [[2.0, 0.0], [-1.5, 0.5]], steps=8, disturbance=box, runs=4, seed=3,
                            executor="processes", workers=2)
    np.testing.assert_array_equal(pooled.x_final, mc.x_final)  # the plant travels to the workers too

    def f(x, u):
        return np.array([x[0] + 0.1 * x[1], x[1] + 0.1 * (np.sin(x[0]) + u[0])])

    plant = rc.NonlinearSystem(f, 2, 1, dt=0.1, time="discrete", output=lambda x: x[:1])
    nmpc = rc.NonlinearMPC(plant, 5, mode="rti", weights=rc.Weights(x=[1.0, 0.1], u=0.1),
                           constraints=rc.Constraints(u=(-2.0, 2.0), y=(-1.0, 1.0)))
    mc = rc.monte_carlo(plant, nmpc, [[0.5, 0.0]], steps=6, runs=2, keep="all")
    np.testing.assert_allclose(mc.y[..., 0], mc.x[..., 0])  # the plant's own output map
    alone = rc.simulate(plant, nmpc.replace(), [0.5, 0.0], 6)
    np.testing.assert_allclose(mc.x[0], alone.x, atol=1e-9)
    with pytest.raises(rc.errors.InvalidParameterError, match="without 'step'"):
        rc.monte_carlo(object(), nmpc, [[0.5, 0.0]], steps=2)
