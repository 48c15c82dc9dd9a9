"""ExplicitMPC: the explicit law equals the online QP, the partition tiles the feasible set, point location."""

import itertools
import pickle

import matplotlib
import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InfeasibleError, InvalidParameterError, UnknownParameterError
from recede.examples import double_integrator
from support.tolerances import MPQP_TOL, SAFETY, TIGHT_AGREEMENT, tight

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

matplotlib.use("Agg")

C2 = np.array([[1.0, 0.0]])
BOX = rc.Box([-10.0, -10.0], [10.0, 10.0])


def regulator(N, **constraints):
    # the notes' double integrator as a regulator: theta = x (Qx = C'C is Qy with r = 0)
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], C2, dt=1.0)
    return rc.LinearMPC(plant, N, weights=rc.Weights(x=C2.T @ C2, u=0.1, terminal=np.eye(2) - C2.T @ C2),
                        constraints=rc.Constraints(u=(-1, 1), **constraints))


# An online reference is tight(mpc): its DAQP asked for the 1e-10 the mpQP's DAQP is asked for, so that the
# explicit and the online moves can be held to TIGHT_AGREEMENT (DAQP's default 1e-6 would allow ~1e-6).
def moves(ctrl, X, **kw):
    out = np.full((X.shape[0], ctrl.nu), np.nan)
    for i, x in enumerate(X):
        try:
            out[i] = ctrl(x, **{k: v[i] for k, v in kw.items()})
        except InfeasibleError:
            pass
    return out


@pytest.mark.parametrize("N", [2, 3, 4, 5])
def test_explicit_equals_online_qp(N):
    mpc = regulator(N)
    empc = rc.ExplicitMPC(mpc, region=BOX)
    X = np.random.default_rng(N).uniform(-10, 10, (10_000, 2))
    online, explicit = moves(tight(mpc), X), moves(empc, X)
    assert not np.isnan(online).any()  # |u| <= 1 only: every state is feasible
    np.testing.assert_allclose(explicit, online, atol=TIGHT_AGREEMENT, rtol=0)


def test_region_counts_of_the_notes_double_integrator():
    # 47 regions at N = 5, the count the issue reports for PPOPT on this mpQP. A count is the partition's, not
    # the round-off's, only if no region is near the tolerance in size: every Chebyshev radius is >= 0.026 here
    laws = [rc.ExplicitMPC(regulator(N), region=BOX) for N in (2, 3, 4, 5)]
    assert [len(law.regions) for law in laws] == [9, 19, 33, 47]
    assert min(r.polytope.chebyshev_center()[1] for law in laws for r in law.regions) > 1e6 * MPQP_TOL


def test_tracking_formulation_theta_is_x_and_r():
    mpc = double_integrator().controller  # output weight: theta = (x, r_1, r_2)
    assert mpc.layout.r is not None and mpc.layout.size == 4
    lo = np.r_[-10.0, -10.0, -5.0, -5.0]
    empc = rc.ExplicitMPC(mpc, parameter_region=rc.Box(lo, -lo))
    P = np.random.default_rng(7).uniform(lo, -lo, (10_000, 4))
    X, R = P[:, :2], P[:, 2:].reshape(-1, 2, 1)
    online, explicit = moves(tight(mpc), X, r=R), moves(empc, X, r=R)
    np.testing.assert_allclose(explicit, online, atol=TIGHT_AGREEMENT, rtol=0)
    # the laws act on the full theta; a held reference is a preview with equal rows
    theta = mpc.parameters(X[0], r=[1.5])
    k = empc.locate(X[0], r=[1.5])
    np.testing.assert_allclose(empc.regions[k].gain @ theta + empc.regions[k].offset, tight(mpc)(X[0], r=[1.5]),
                               atol=TIGHT_AGREEMENT)


def test_input_increment_formulation_theta_is_x_and_u_prev():
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], C2, dt=1.0)
    mpc = rc.LinearMPC(plant, 3, weights=rc.Weights(x=C2.T @ C2, u=0.1, du=0.5),
                       constraints=rc.Constraints(u=(-1, 1), du=(-0.5, 0.5)))
    assert mpc.layout.u_prev is not None and mpc.layout.size == 3
    lo = np.r_[-5.0, -3.0, -2.0]  # |u_prev| > 1.5 cannot reach |u| <= 1 in one move
    empc = rc.ExplicitMPC(mpc, parameter_region=rc.Box(lo, -lo))
    P = np.random.default_rng(8).uniform(lo, -lo, (10_000, 3))
    online = moves(tight(mpc), P[:, :2], u_prev=P[:, 2:])
    explicit = moves(empc, P[:, :2], u_prev=P[:, 2:])
    assert np.isnan(online).any() and not np.isnan(online).all()  # the du bound makes some states infeasible
    np.testing.assert_array_equal(np.isnan(explicit), np.isnan(online))
    np.testing.assert_allclose(explicit, online, atol=TIGHT_AGREEMENT)


@pytest.fixture(scope="module")
def constrained():
    # x2 >= -1 over the horizon: the feasible set is a proper part of the box
    mpc = regulator(4, x=([-np.inf, -1.0], None))
    return mpc, rc.ExplicitMPC(mpc, region=BOX)


def test_regions_do_not_overlap(constrained):
    _, empc = constrained
    for a, b in itertools.combinations(empc.regions, 2):
        both = a.polytope & b.polytope
        if not both.is_empty():
            assert both.chebyshev_center()[1] <= 1e-7


def test_union_covers_the_feasible_set(constrained):
    mpc, empc = constrained
    feasible = rc.sets.feasible_set(mpc, BOX)
    union = sum(r.polytope.volume() for r in empc.regions)
    assert 10.0 < feasible.volume() < BOX.volume() - 10.0
    np.testing.assert_allclose(union, feasible.volume(), rtol=1e-7)


def test_outside_the_union_the_qp_is_infeasible(constrained):
    mpc, empc = constrained
    X = np.random.default_rng(3).uniform(-10, 10, (10_000, 2))
    online, explicit = moves(tight(mpc), X), moves(empc, X)
    outside = np.isnan(explicit[:, 0])
    assert 500 < outside.sum() < 9500
    np.testing.assert_array_equal(outside, np.isnan(online[:, 0]))
    np.testing.assert_allclose(explicit[~outside], online[~outside], atol=TIGHT_AGREEMENT)


def test_tree_and_sequential_search_agree(constrained):
    mpc, empc = constrained
    X = np.random.default_rng(4).uniform(-11, 11, (5000, 2))
    for x in X:
        k_tree, k_seq = empc.locate(x), empc.locate(x, method="sequential")
        assert (k_tree < 0) == (k_seq < 0)
        if k_tree >= 0 and k_tree != k_seq:  # on a shared boundary: the laws agree there
            theta = mpc.parameters(x)
            a, b = empc.regions[k_tree], empc.regions[k_seq]
            np.testing.assert_allclose(a.gain @ theta + a.offset, b.gain @ theta + b.offset, atol=1e-8)
    assert empc.tree_depth < len(empc.regions)
    sequential = rc.ExplicitMPC(mpc, region=BOX, location="sequential")
    np.testing.assert_allclose(moves(sequential, X[:500]), moves(empc, X[:500]), atol=1e-12, equal_nan=True)


def test_solve_returns_the_qps_solution(constrained):
    mpc, empc = constrained
    for x in ([3.0, 1.0], [-8.0, 2.5], [0.2, -0.4]):
        ref, sol = tight(mpc).solve(x), empc.solve(x)
        assert sol.ok and isinstance(sol, rc.Solution)
        k = empc.locate(x)
        assert sol.message == f"explicit law, region {k}" and sol.active_set == empc.regions[k].active_set
        for name in ("U", "X", "Y"):
            np.testing.assert_allclose(getattr(sol, name), getattr(ref, name), atol=TIGHT_AGREEMENT)
        np.testing.assert_allclose(sol.cost, ref.cost, atol=TIGHT_AGREEMENT, rtol=1e-10)
    x_bad = [9.0, -9.0]
    assert mpc.solve(x_bad).status is rc.Status.INFEASIBLE
    bad = empc.solve(x_bad)
    assert bad.status is rc.Status.INFEASIBLE and np.isnan(bad.u).all() and not bad.ok
    with pytest.raises(InfeasibleError):
        empc(x_bad)
    with pytest.raises(InfeasibleError):  # feasible for the QP, but outside the region the law covers
        empc([10.5, 0.0])


def test_closed_loop_matches_online(constrained):
    mpc, empc = constrained
    a = rc.simulate(mpc.model, tight(mpc), [9.0, 0.0], 25)
    b = rc.simulate(mpc.model, empc, [9.0, 0.0], 25)
    np.testing.assert_allclose(b.x, a.x, atol=TIGHT_AGREEMENT)
    ax = empc.plot(trajectory=b.x)
    assert len(ax.patches) == len(empc.regions)
    assert "regions" in repr(empc) and empc.nx == 2 and empc.horizon == 4


def test_plot_slices_higher_dimensional_partitions():
    mpc = double_integrator().controller
    lo = np.r_[-10.0, -10.0, -5.0, -5.0]
    empc = rc.ExplicitMPC(mpc, parameter_region=rc.Box(lo, -lo))
    ax = empc.plot(fixed=[1.0, 1.0])
    assert len(ax.patches) >= 5
    with pytest.raises(DimensionError, match="fixed"):
        empc.plot()


def test_bad_input():
    mpc = regulator(2)
    with pytest.raises(InvalidParameterError, match="LinearMPC"):
        rc.ExplicitMPC("mpc", region=BOX)
    with pytest.raises(DimensionError, match="nx=2"):
        rc.ExplicitMPC(mpc, region=rc.Box([-1.0] * 3, [1.0] * 3))
    with pytest.raises(InvalidParameterError, match="region"):
        rc.ExplicitMPC(mpc)
    with pytest.raises(InvalidParameterError, match="bounded"):
        rc.ExplicitMPC(mpc, region=rc.Polytope([[1.0, 0.0]], [1.0]))
    with pytest.raises(InvalidParameterError, match="parameter_region"):
        rc.ExplicitMPC(double_integrator().controller, region=BOX)
    with pytest.raises(DimensionError, match="parameter_region"):
        rc.ExplicitMPC(double_integrator().controller, parameter_region=BOX)
    with pytest.raises(InvalidParameterError, match="condensed"):
        rc.ExplicitMPC(mpc.replace(formulation="sparse"), region=BOX)
    with pytest.raises(UnknownParameterError):
        rc.ExplicitMPC(mpc, region=BOX, merged=True)
    empc = rc.ExplicitMPC(mpc, region=BOX)
    with pytest.raises(DimensionError):
        empc([1.0])
    with pytest.raises(UnknownParameterError):
        empc.solve([1.0, 0.0], w=1)
    with pytest.raises(AttributeError):
        empc.regions = ()
    with pytest.raises(InvalidParameterError, match="method"):
        empc.locate([0.0, 0.0], method="bisect")


def test_merging_keeps_the_law_and_the_tiling():
    mpc = regulator(4)
    full = rc.ExplicitMPC(mpc, region=BOX)
    merged = rc.ExplicitMPC(mpc, region=BOX, merge=True)
    assert len(merged.regions) < len(full.regions)
    # the tiles' facets are the mpQP's, to its tol: their volumes add up to 10x that
    np.testing.assert_allclose(sum(r.polytope.volume() for r in merged.regions), BOX.volume(), rtol=SAFETY * MPQP_TOL)
    for a, b in itertools.combinations(merged.regions, 2):
        both = a.polytope & b.polytope
        assert both.is_empty() or both.chebyshev_center()[1] <= 1e-7
    X = np.random.default_rng(5).uniform(-10, 10, (3000, 2))
    np.testing.assert_allclose(moves(merged, X), moves(tight(mpc), X), atol=TIGHT_AGREEMENT)
    for x in X[:20]:
        np.testing.assert_allclose(merged.solve(x).U, tight(mpc).solve(x).U, atol=TIGHT_AGREEMENT)
        assert merged.solve(x).active_set == tight(mpc).solve(x).active_set
    with pytest.raises(InvalidParameterError, match="merge"):
        rc.ExplicitMPC(mpc, region=BOX, merge="yes")


def test_progress_is_reported(capsys):
    seen = []
    rc.ExplicitMPC(regulator(2), region=BOX, progress=lambda found, queued: seen.append(found))
    assert seen[-1] == 9
    rc.ExplicitMPC(regulator(2), region=BOX, progress=True)
    assert "9 regions found, 0 to explore" in capsys.readouterr().err


def test_pickles_with_its_partition(constrained):
    mpc, empc = constrained
    copy = pickle.loads(pickle.dumps(empc))
    assert len(copy.regions) == len(empc.regions)
    X = np.random.default_rng(9).uniform(-10, 10, (200, 2))
    np.testing.assert_allclose(moves(copy, X), moves(empc, X), atol=0, equal_nan=True)


def test_evaluate_is_the_law_at_theta_and_checks_on_failure():
    mpc = regulator(5)
    empc = rc.ExplicitMPC(mpc, region=BOX)
    X = np.random.default_rng(11).uniform(-10, 10, (2000, 2))
    fast = np.array([empc.evaluate(mpc.parameters(x)) for x in X])
    np.testing.assert_allclose(fast, moves(tight(mpc), X), atol=TIGHT_AGREEMENT)
    np.testing.assert_array_equal(fast, moves(empc, X))  # __call__: the same law at the same theta, bit for bit
    with pytest.raises(InfeasibleError, match="outside every region"):
        empc.evaluate(np.array([10.5, 0.0]))  # outside the box the law was computed on
    with pytest.raises(DimensionError, match=r"shape \(2,\)"):
        empc.evaluate(np.zeros(3))
    np.testing.assert_array_equal(empc.evaluate([3.0, 1.0]), empc([3.0, 1.0]))  # a list works too
    for bad in ([np.nan, 0.0], [np.inf, 0.0]):
        with pytest.raises(InvalidParameterError, match="finite"):
            empc.evaluate(np.array(bad))
        with pytest.raises(InvalidParameterError, match="finite"):
            empc(bad)  # the fast path of __call__ hands bad input to the full check


def test_replace_builds_a_new_law_and_keeps_the_original():
    mpc = regulator(2)
    empc = rc.ExplicitMPC(mpc, region=BOX)
    longer = empc.replace(horizon=4)  # a LinearMPC argument: goes to mpc.replace
    assert longer.horizon == 4 and len(longer.regions) == 33
    assert empc.horizon == 2 and len(empc.regions) == 9
    seq = empc.replace(location="sequential")
    assert seq.location == "sequential" and len(seq.regions) == 9
    X = np.random.default_rng(12).uniform(-10, 10, (300, 2))
    np.testing.assert_allclose(moves(seq, X), moves(empc, X), atol=1e-12)
    np.testing.assert_allclose(moves(longer, X), moves(tight(regulator(4)), X), atol=TIGHT_AGREEMENT)
    with pytest.raises(UnknownParameterError):
        empc.replace(horizn=3)
    pe = rc.mpc.PartialEnumerationMPC(mpc, BOX, max_regions=5)
    pe([3.0, 1.0])
    other = pe.replace(max_regions=7, horizon=3)
    assert other.max_regions == 7 and other.horizon == 3 and other.statistics["calls"] == 0
    assert pe.statistics["calls"] == 1 and pe.horizon == 2
    copy = pickle.loads(pickle.dumps(pe))  # as its arguments: a fresh table
    assert copy.statistics["calls"] == 0 and copy.max_regions == 5


def test_three_state_partition_with_state_constraints():
    # the triple integrator with |x_i| <= 5 over the horizon: facets that border several regions and active
    # sets that the facet guess misses (the QP and the LP facet route take over)
    plant = rc.LinearSystem([[1.0, 1.0, 0.5], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]], [[1 / 6], [0.5], [1.0]],
                            np.eye(3), dt=1.0)
    mpc = rc.LinearMPC(plant, 3, weights=rc.Weights(x=np.eye(3), u=1.0),
                       constraints=rc.Constraints(u=(-1, 1), x=(-5, 5)))
    box = rc.Box(-5.0 * np.ones(3), 5.0 * np.ones(3))
    empc = rc.ExplicitMPC(mpc, region=box)
    X = np.random.default_rng(13).uniform(-5, 5, (10_000, 3))
    online, explicit = moves(tight(mpc), X), moves(empc, X)
    assert 300 < np.isnan(online[:, 0]).sum() < 9700
    np.testing.assert_array_equal(np.isnan(explicit), np.isnan(online))
    np.testing.assert_allclose(explicit, online, atol=TIGHT_AGREEMENT, equal_nan=True)


def test_protocol_and_export_are_the_qp_the_law_was_built_from(constrained):
    mpc, empc = constrained
    terms, ref = empc.cost_terms(), mpc.cost_terms()
    assert terms.kind == "quadratic" and terms.weights.keys() == ref.weights.keys()
    for name in ref.weights:
        np.testing.assert_array_equal(terms.weights[name], ref.weights[name])
    assert [(s.signal, s.kind) for s in empc.constraint_specs()] == [(s.signal, s.kind)
                                                                    for s in mpc.constraint_specs()]
    exported = empc.export()
    assert exported.qp is mpc.qp and exported.layout is mpc.layout and exported.extra["bound"] is empc.bound
    # the exported regions are the law of the exported QP: checked against the online QP, asked for the
    # mpQP's tolerance, at sampled states (theta = x here)
    X = np.random.default_rng(21).uniform(-10, 10, (300, 2))
    online = moves(tight(mpc), X)
    found = 0
    for x, u in zip(X, online):
        inside = [reg for reg in exported.extra["regions"] if reg.polytope.contains(x, tol=1e-9)]
        assert bool(inside) == bool(np.isfinite(u).all())
        if inside:
            found += 1
            np.testing.assert_allclose(inside[0].gain @ x + inside[0].offset, u, atol=TIGHT_AGREEMENT)
    assert 0 < found < X.shape[0]  # both sides of the feasible set are sampled
    with pytest.raises(InvalidParameterError, match="no parametric QP"):
        rc.mpc.ScaledMPC(mpc).export()  # a wrapper whose QP is in other units exports none


def test_unpickling_keeps_the_computed_partition(constrained):
    _, empc = constrained
    copy = pickle.loads(pickle.dumps(empc))
    assert copy.build_time == empc.build_time  # shipped, not rebuilt (a rebuild measures its own time)
    assert all(a.active_set == b.active_set for a, b in zip(copy.regions, empc.regions))
    assert copy.replace(location="sequential").location == "sequential"  # its arguments travel too
    assert copy.solve([1.0, 0.0]).ok and "region" in copy.solve([1.0, 0.0]).message
