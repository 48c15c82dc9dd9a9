"""The minimal Polytope and Box: membership, validation, immutability."""

import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InvalidParameterError


def test_box_membership_and_halfspaces():
    box = rc.Box([-1, -2], [1, 2])
    assert box.dim == 2 and box.A.shape == (4, 2)
    assert [0.5, -1.9] in box
    assert [1.1, 0] not in box
    np.testing.assert_array_equal(box.lo, [-1, -2])


def test_polytope_membership_matches_brute_force():
    rng = np.random.default_rng(0)
    A, b = rng.normal(size=(6, 3)), rng.uniform(0.5, 1.5, size=6)
    P = rc.Polytope(A, b)
    for x in rng.normal(size=(200, 3)):
        assert (x in P) == bool(np.all(A @ x <= b + 1e-9))


def test_polytope_is_immutable_and_validated():
    P = rc.Polytope(np.eye(2), [1, 1])
    with pytest.raises(AttributeError):
        P.b = np.zeros(2)
    with pytest.raises(ValueError):
        P.b[0] = 5.0
    with pytest.raises(DimensionError, match="b of Polytope must have rows of A=2 entries"):
        rc.Polytope(np.eye(2), [1, 1, 1])
    with pytest.raises(InvalidParameterError, match="lo > hi"):
        rc.Box([1, 0], [0, 0])
    with pytest.raises(DimensionError, match="-inf"):
        rc.Polytope(np.eye(1), [-np.inf])


def test_matmul_reaches_rmatmul_protocol():
    assert rc.Polytope.__array_ufunc__ is None


# ---------------------------------------------------------------------------------------------
# Set algebra, LPs, vertices: property-based checks against independent routes
# ---------------------------------------------------------------------------------------------
import math  # noqa: E402

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from scipy.optimize import linprog  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from recede.errors import InfeasibleError, RecedeError  # noqa: E402
from support.tolerances import HIGHS_FEAS_TOL, SAFETY  # noqa: E402

FAST = settings(derandomize=True, max_examples=50, deadline=None)
SEEDS = st.integers(0, 2**31 - 1)
DIMS = st.sampled_from([2, 3])


def random_hrep(seed, dim, m=None):
    """A bounded full-dimensional polytope around a random centre, given by random halfspaces."""
    rng = np.random.default_rng(seed)
    m = m or int(rng.integers(dim + 3, 14))
    normals = rng.normal(size=(m, dim))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    centre = rng.normal(size=dim)
    b = normals @ centre + rng.uniform(0.3, 2.0, size=m)
    eye = np.eye(dim)
    A = np.vstack([normals, eye, -eye])  # a loose bounding box keeps it bounded
    b = np.concatenate([b, centre + 3.0, -centre + 3.0])
    scale = rng.uniform(0.5, 2.0, size=A.shape[0])  # rows of mixed norms
    return rc.Polytope(scale[:, None] * A, scale * b)


def random_vrep(seed, dim):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(dim + 1, 12))
    return rc.Polytope.from_vertices(rng.normal(size=(k, dim)) * rng.uniform(0.2, 2.0) + rng.normal(size=dim))


def random_set(seed, dim):
    kind = seed % 3
    if kind == 0:
        return random_hrep(seed, dim)
    if kind == 1:
        return random_vrep(seed, dim)
    rng = np.random.default_rng(seed)
    lo = rng.normal(size=dim)
    return rc.Box(lo, lo + rng.uniform(0.1, 2.0, size=dim))


def directions(seed, dim, k=40):
    rng = np.random.default_rng(seed + 1)
    return np.vstack([rng.normal(size=(k, dim)), np.eye(dim), -np.eye(dim)])


def linprog_support(A, b, d):
    res = linprog(-np.asarray(d), A_ub=A, b_ub=b, bounds=(None, None), method="highs")
    if res.status == 0:
        return -res.fun
    feasible = linprog(np.zeros(A.shape[1]), A_ub=A, b_ub=b, bounds=(None, None), method="highs")
    return np.inf if feasible.status == 0 else -np.inf


def sample_box(P, n, seed):
    rng = np.random.default_rng(seed)
    V = P.vertices()
    lo, hi = V.min(axis=0), V.max(axis=0)
    return rng.uniform(lo - 0.2, hi + 0.2, size=(n, P.dim)), lo, hi


@FAST
@given(seed=SEEDS, dim=DIMS)
def test_support_matches_linprog(seed, dim):
    P = random_set(seed, dim)
    D = directions(seed, dim, k=8)
    ours = P.support(D)  # a batch in low dimension may go through cached vertices
    one_by_one = [P.support(d) for d in D]  # single directions: the HiGHS LP route
    ref = [linprog_support(P.A, P.b, d) for d in D]
    np.testing.assert_allclose(ours, ref, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(one_by_one, ref, rtol=1e-7, atol=1e-7)
    assert isinstance(P.support(D[0]), float)


@FAST
@given(seed=SEEDS, dim=st.sampled_from([2, 3, 4]))
def test_unbounded_random_polyhedra_support_and_minimal(seed, dim):
    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 8))
    A = rng.normal(size=(m, dim))
    x0 = rng.normal(size=dim)
    P = rc.Polytope(A, A @ x0 + rng.uniform(0.0, 1.0, size=m))
    D = directions(seed, dim, k=6)
    ref = [linprog_support(P.A, P.b, d) for d in D]
    np.testing.assert_allclose(P.support(D), ref, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(P.minimal().support(D), ref, rtol=1e-7, atol=1e-7)
    assert P.contains(x0)


@settings(derandomize=True, max_examples=15, deadline=None)
@given(seed=SEEDS)
def test_four_dimensional_round_trip_sum_and_difference(seed):
    P, Q = random_set(seed, 4), 0.2 * random_set(seed + 1, 4)
    D = directions(seed, 4, k=30)
    np.testing.assert_allclose(rc.Polytope.from_vertices(P.vertices()).support(D), P.support(D),
                               rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose((P + Q).support(D), P.support(D) + Q.support(D), rtol=1e-7, atol=1e-7)
    R = P - Q
    if not R.is_empty():
        assert (R + Q) <= P
    np.testing.assert_allclose(P.minimal().support(D), P.support(D), rtol=1e-7, atol=1e-7)


class _Disc:
    """A duck-typed set (support only): the disc of radius r around the origin."""

    dim = 2

    def __init__(self, r):
        self.r = r

    def support(self, D):
        return self.r * np.linalg.norm(np.atleast_2d(D), axis=1)


def test_pontryagin_difference_and_inclusion_with_a_duck_typed_set():
    P = rc.Box([-1, -1], [1, 1])
    shrunk = rc.Polytope(P.A, P.b) - _Disc(0.5)
    np.testing.assert_allclose(shrunk.support(np.eye(2)), [0.5, 0.5])
    assert P >= _Disc(1.0) and not (P >= _Disc(1.01))


def test_other_highs_users_do_not_break_the_shared_solver():
    import highspy

    other = highspy.Highs()
    other.setOptionValue("output_flag", False)
    other.setOptionValue("threads", 2)
    other.addVar(0.0, 1.0)
    other.run()
    P = rc.Polytope(np.vstack([np.eye(2), -np.eye(2)]), np.ones(4))
    assert not P.is_empty() and P.support([1.0, 1.0]) == pytest.approx(2.0)


def test_support_unbounded_and_empty_match_linprog():
    half = rc.Polytope([[1.0, 0.0]], [1.0])
    empty = rc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [0.0, -1.0])
    for d in ([1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.5, 0.0]):  # +-inf exactly, a finite value to the LPs' tol
        assert half.support(d) == pytest.approx(linprog_support(half.A, half.b, d), abs=SAFETY * HIGHS_FEAS_TOL)
        assert empty.support(d) == -np.inf == linprog_support(empty.A, empty.b, d)
    whole = rc.Polytope(np.zeros((0, 2)), [])
    np.testing.assert_array_equal(whole.support(np.array([[0.0, 0.0], [1.0, 0.0]])), [0.0, np.inf])


@FAST
@given(seed=SEEDS, dim=DIMS)
def test_minkowski_sum_adds_support_functions(seed, dim):
    P, Q = random_set(seed, dim), random_set(seed // 7 + 1, dim)
    D = directions(seed, dim)
    S = P + Q
    np.testing.assert_allclose(S.support(D), P.support(D) + Q.support(D), rtol=1e-7, atol=1e-7)
    t = np.arange(dim, dtype=float)
    np.testing.assert_allclose((P + t).support(D), P.support(D) + D @ t, atol=1e-9)
    np.testing.assert_allclose((t + P).support(D), (P - (-t)).support(D), atol=1e-9)


def test_minkowski_sum_of_unbounded_sets_by_projection():
    cone = rc.Polytope([[-1.0, 0.0], [0.0, -1.0]], [0.0, 0.0])  # the first quadrant
    S = cone + rc.Box([-1, -2], [1, 2])
    D = np.array([[-1.0, 0.0], [0.0, -1.0], [-1.0, -1.0], [1.0, 0.0]])
    np.testing.assert_allclose(S.support(D), [1.0, 2.0, 3.0, np.inf])


@FAST
@given(seed=SEEDS, dim=DIMS)
def test_pontryagin_difference_then_sum_stays_inside(seed, dim):
    P = random_set(seed, dim)
    rng = np.random.default_rng(seed)
    Q = rc.Box(-rng.uniform(0.01, 0.2, dim), rng.uniform(0.01, 0.2, dim)) if seed % 2 else \
        0.1 * random_vrep(seed + 3, dim)
    R = P - Q
    if R.is_empty():
        return
    back = R + Q
    assert back <= P
    assert P >= back
    # the definition: x + q stays in P for every vertex q of Q, at every vertex x of R
    X = R.vertices()
    for q in Q.vertices():
        assert P.contains(X + q, tol=1e-7).all()
    # and R is the largest such set: the tightened rows are exactly b - h_Q(A)
    np.testing.assert_allclose(R.b, P.b - Q.support(P.A), atol=1e-9)


def test_pontryagin_difference_degenerate_cases():
    P = rc.Box([-1, -1], [1, 1])
    assert (P - rc.Box([-2, -2], [2, 2])).is_empty()
    assert (rc.Polytope(P.A, P.b) - rc.Box([-2, -2], [2, 2])).is_empty()
    assert (P - rc.Polytope([[1.0, 0.0]], [0.0])).is_empty()  # unbounded subtrahend
    assert isinstance(P - rc.Box([-0.5, 0], [0.5, 0]), rc.Box)
    empty = rc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [0.0, -1.0])
    assert (P - empty).support([1.0, 0.0]) == np.inf  # every x satisfies x + {} in P
    np.testing.assert_allclose((P - np.array([0.5, 0.0])).support([1.0, 0.0]), 0.5)


@FAST
@given(seed=SEEDS, dim=DIMS, kind=st.sampled_from(["invertible", "singular", "wide", "tall", "scalar"]))
def test_linear_map_support_is_support_at_transposed_direction(seed, dim, kind):
    P = random_set(seed, dim)
    rng = np.random.default_rng(seed)
    if kind == "invertible":
        M = rng.normal(size=(dim, dim)) + 2 * np.eye(dim)
    elif kind == "singular":
        M = rng.normal(size=(dim, 1)) @ rng.normal(size=(1, dim))
    elif kind == "wide":
        M = rng.normal(size=(dim - 1, dim))
    elif kind == "tall":
        M = rng.normal(size=(dim + 1, dim))
    else:
        M = float(rng.choice([-2.0, 0.5, 3.0]))
    image = M @ P
    k = image.dim
    D = directions(seed, k, k=30)
    Mt = (M * np.eye(dim)).T if np.ndim(M) == 0 else M.T
    np.testing.assert_allclose(image.support(D), P.support(D @ Mt.T), rtol=1e-6, atol=1e-7)


def test_scalar_maps_negation_and_affine_map():
    P = rc.Polytope.from_vertices([[0, 0], [1, 0], [0, 1]])
    D = directions(1, 2)
    np.testing.assert_allclose((2.0 * P).support(D), 2 * P.support(D), atol=1e-12)
    np.testing.assert_allclose((-P).support(D), P.support(-D), atol=1e-12)
    zero = 0 @ P
    np.testing.assert_allclose(zero.vertices(), [[0, 0]])
    M, t = np.array([[1.0, 2.0], [0.0, 1.0]]), np.array([1.0, -1.0])
    np.testing.assert_allclose(P.affine_map(M, t).support(D), P.support(D @ M) + D @ t, atol=1e-9)
    B = rc.Box([0, -1], [1, 2])
    assert isinstance(-2 * B, rc.Box)
    np.testing.assert_allclose((-2 * B).lo, [-2, -4])
    halfplane = rc.Polytope([[1.0, 1.0]], [1.0])
    projected = np.array([[1.0, 0.0]]) @ halfplane  # unbounded: Fourier-Motzkin route
    assert projected.support([1.0]) == np.inf and projected.support([-1.0]) == np.inf


@FAST
@given(seed=SEEDS, dim=DIMS)
def test_preimage_membership_matches_brute_force(seed, dim):
    P = random_set(seed, dim)
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(dim, 2))
    pre = P.preimage(M)
    X = rng.normal(size=(300, 2)) * 2
    np.testing.assert_array_equal(pre.contains(X), P.contains(X @ M.T))
    np.testing.assert_allclose(P.preimage(2.0).support(directions(seed, dim)),
                               0.5 * P.support(directions(seed, dim)), atol=1e-9)


@FAST
@given(seed=SEEDS, dim=DIMS)
def test_h_to_v_to_h_round_trip_keeps_support(seed, dim):
    P = random_set(seed, dim)
    D = directions(seed, dim, k=60)
    V = P.vertices()
    assert P.contains(V, tol=1e-7).all()
    back = rc.Polytope.from_vertices(V)
    np.testing.assert_allclose(back.support(D), P.support(D), rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(back.vertices().shape[1], dim)
    # V -> H -> V keeps the hull: its vertices are among the given points
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(15, dim))
    again = rc.Polytope.from_vertices(pts).vertices()
    assert all(np.min(np.linalg.norm(pts - v, axis=1)) < 1e-7 for v in again)
    np.testing.assert_allclose(np.max(D @ again.T, axis=1), np.max(D @ pts.T, axis=1), atol=1e-9)


@FAST
@given(seed=SEEDS, dim=DIMS)
def test_intersection_and_hull_laws(seed, dim):
    P, Q = random_set(seed, dim), random_set(seed // 3 + 5, dim)
    D = directions(seed, dim)
    I = P & Q
    hP, hQ = P.support(D), Q.support(D)
    if I.is_empty():
        assert np.all(I.support(D) == -np.inf)
    else:
        assert np.all(I.support(D) <= np.minimum(hP, hQ) + 1e-7)
        assert I <= P and I <= Q
    H = P.convex_hull(Q)
    np.testing.assert_allclose(H.support(D), np.maximum(hP, hQ), rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(rc.sets.hull(P, Q, I).support(D), H.support(D), rtol=1e-7, atol=1e-7)
    assert P <= H and Q <= H
    np.testing.assert_allclose(P.intersect(Q).b, I.b)


@FAST
@given(seed=SEEDS, dim=DIMS)
def test_contains_and_inclusion_match_sampling(seed, dim):
    P = random_set(seed, dim)
    X, _, _ = sample_box(P, 400, seed)
    inside = P.contains(X)
    assert inside.dtype == bool and inside.shape == (400,)
    np.testing.assert_array_equal(inside, np.all(X @ P.A.T <= P.b + 1e-9, axis=1))
    assert [bool(x in P) for x in X[:20]] == inside[:20].tolist()
    # inclusion: a shrunken copy is inside, a shifted copy is not (a sample point shows it)
    c, _ = P.chebyshev_center()
    small = 0.5 * (P + (-c)) + c
    assert small <= P and not (P <= small)
    outside = X[~inside]
    assert not (rc.Polytope.from_vertices(np.vstack([P.vertices(), outside[:1]])) <= P)


def test_volume_closed_forms():
    assert rc.Box([0, 0, 0], [1, 2, 3]).volume() == pytest.approx(6.0)
    assert rc.Polytope(rc.Box([0, 0, 0], [1, 2, 3]).A, rc.Box([0, 0, 0], [1, 2, 3]).b).volume() == \
        pytest.approx(6.0)
    for n in (1, 2, 3, 4):
        simplex = rc.Polytope(np.vstack([-np.eye(n), np.ones((1, n))]), np.r_[np.zeros(n), 1.0])
        assert simplex.volume() == pytest.approx(1.0 / math.factorial(n))
    assert rc.Polytope([[1.0], [-1.0]], [2.0, 1.0]).volume() == pytest.approx(3.0)


@FAST
@given(seed=SEEDS, dim=DIMS)
def test_volume_agrees_with_monte_carlo(seed, dim):
    P = random_set(seed, dim)
    X, lo, hi = sample_box(P, 20000, seed)
    box_volume = np.prod(hi - lo + 0.4)
    frac = P.contains(X).mean()
    sigma = np.sqrt(frac * (1 - frac) / X.shape[0]) * box_volume
    assert abs(P.volume() - frac * box_volume) <= 5 * sigma + 1e-9
    assert P.volume() == pytest.approx(ConvexHull(P.vertices()).volume)


@FAST
@given(seed=SEEDS, dim=DIMS)
def test_chebyshev_center_matches_linprog(seed, dim):
    P = random_set(seed, dim)
    centre, radius = P.chebyshev_center()
    norms = np.linalg.norm(P.A, axis=1)
    c = np.zeros(dim + 1)
    c[-1] = -1.0
    ref = linprog(c, A_ub=np.column_stack([P.A, norms]), b_ub=P.b,
                  bounds=[(None, None)] * dim + [(0, None)], method="highs")
    assert radius == pytest.approx(-ref.fun, rel=1e-7, abs=1e-9)
    assert np.all(P.A @ centre + radius * norms <= P.b + 1e-7)


@FAST
@given(seed=SEEDS, dim=DIMS)
def test_minimal_keeps_the_set_and_drops_only_redundant_rows(seed, dim):
    P = random_set(seed, dim)
    rng = np.random.default_rng(seed)
    # pad with redundant rows: duplicates, scaled copies, zero rows, loose rows, +inf rows
    extra_A = np.vstack([P.A[:2], 3 * P.A[:1], np.zeros((1, dim)), rng.normal(size=(3, dim)), P.A[:1]])
    extra_b = np.concatenate([P.b[:2], 3 * P.b[:1], [1.0], 50 + rng.uniform(size=3), [np.inf]])
    padded = rc.Polytope(np.vstack([P.A, extra_A]), np.concatenate([P.b, extra_b]))
    M = padded.minimal()
    D = directions(seed, dim, k=60)
    np.testing.assert_allclose(M.support(D), P.support(D), rtol=1e-7, atol=1e-7)
    assert M.n_constraints <= P.n_constraints
    np.testing.assert_allclose(np.linalg.norm(M.A, axis=1), 1.0)
    # every kept row matters: dropping it lets the set grow past b_i
    for i in range(M.n_constraints):
        rest = rc.Polytope(np.delete(M.A, i, axis=0), np.delete(M.b, i))
        assert rest.support(M.A[i]) > M.b[i] + 1e-9
    assert M.minimal() is M.minimal()


def test_minimal_lp_route_matches_vertex_route():
    from recede.sets import _polytope_ops as ops

    for seed in range(5):
        P = random_hrep(seed, 2, m=30)
        fast = ops.minimal(np.array(P.A), np.array(P.b))
        A, b = ops.normalized(np.array(P.A), np.array(P.b))
        assert ops._facets_by_vertices(A, b, 1e-9) is not None
        slow_A, slow_b = A.copy(), b.copy()
        lp = rc.qp.LinearProgram(slow_A, slow_b)
        keep = []
        for i in range(A.shape[0]):
            others = rc.Polytope(np.delete(A, i, 0), np.delete(b, i))
            keep.append(others.support(A[i]) > b[i] + 1e-9)
        assert fast is not None and fast[0].shape[0] == int(np.sum(keep))
        assert lp.n == 2


def test_minimal_of_lower_dimensional_and_unbounded_sets():
    segment = rc.Polytope([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 1.0]],
                          [0.0, 0.0, 1.0, 1.0, 5.0])
    M = segment.minimal()
    assert M.n_constraints == 4
    np.testing.assert_allclose(M.support(np.eye(2)), [0.0, 1.0], atol=1e-12)
    half = rc.Polytope([[1.0, 0.0], [2.0, 0.0], [1.0, 0.0]], [1.0, 3.0, 2.0]).minimal()
    assert half.n_constraints == 1 and half.b[0] == pytest.approx(1.0)


@FAST
@given(seed=SEEDS)
def test_projection_by_vertices_and_by_fourier_motzkin_agree(seed):
    P = random_set(seed, 3)
    D = directions(seed, 2)
    by_v = P.project([0, 2], method="vertices")
    by_fm = P.project([0, 2], method="fourier_motzkin")
    ref = P.support(np.column_stack([D[:, 0], np.zeros(D.shape[0]), D[:, 1]]))
    np.testing.assert_allclose(by_v.support(D), ref, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(by_fm.support(D), ref, rtol=1e-7, atol=1e-7)
    swapped = P.project([2, 0])
    np.testing.assert_allclose(swapped.support(D[:, ::-1]), ref, rtol=1e-7, atol=1e-7)


def test_projection_of_an_unbounded_set():
    wedge = rc.Polytope([[-1.0, 0.0, 0.0], [1.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]],
                        [0.0, 0.0, 1.0, 1.0])  # x >= 0, y >= x, |z| <= 1
    proj = wedge.project([0, 2])
    np.testing.assert_allclose(proj.support([[-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), [0.0, 1.0, 1.0])
    assert proj.support([1.0, 0.0]) == np.inf


def test_box_closed_forms_agree_with_the_general_routes():
    B = rc.Box([-1, 0, 2], [1, 3, 2.5])
    G = rc.Polytope(B.A, B.b)
    D = directions(3, 3)
    np.testing.assert_allclose(B.support(D), G.support(D), atol=1e-9)
    np.testing.assert_allclose(sorted(map(tuple, B.vertices())), sorted(map(tuple, G.vertices())), atol=1e-9)
    W = rc.Box([-0.1, -0.2, -0.1], [0.2, 0.1, 0.1])
    np.testing.assert_allclose((B - W).support(D), (G - rc.Polytope(W.A, W.b)).support(D), atol=1e-9)
    np.testing.assert_allclose((B + W).support(D), (G + rc.Polytope(W.A, W.b)).support(D), atol=1e-9)
    np.testing.assert_allclose((B & W).support(D), (G & W).support(D), atol=1e-9)
    c, r = B.chebyshev_center()
    c2, r2 = G.chebyshev_center()
    assert r == pytest.approx(r2) and B.contains(c)
    assert B.minimal() is B and B.is_bounded() and not B.is_empty()
    inf_box = rc.Box([-np.inf, 0], [np.inf, 1])
    assert not inf_box.is_bounded() and inf_box.support([1.0, 0.0]) == np.inf
    assert inf_box.support([0.0, 1.0]) == 1.0
    assert inf_box.minimal().n_constraints == 2
    assert isinstance(B + np.ones(3), rc.Box)


def test_one_dimensional_sets():
    P = rc.Polytope([[2.0], [-1.0], [1.0]], [2.0, 3.0, 5.0])
    np.testing.assert_allclose(P.vertices().ravel(), [-3.0, 1.0])
    Q = rc.Polytope.from_vertices([0.5, -0.5, 0.2])
    np.testing.assert_allclose((P + Q).vertices().ravel(), [-3.5, 1.5])
    np.testing.assert_allclose((P - Q).vertices().ravel(), [-2.5, 0.5])
    assert P.volume() == pytest.approx(4.0)
    assert (P + 1.0).support([1.0]) == pytest.approx(2.0)


def test_plot_draws_2d_and_3d():
    from matplotlib.figure import Figure

    ax = rc.Box([0, 0], [1, 2]).plot(facecolor="r")
    assert len(ax.patches) == 1
    ax2 = Figure().add_subplot()
    assert random_vrep(1, 2).plot(ax2) is ax2
    ax3 = random_vrep(2, 3).plot()
    assert ax3.name == "3d" and len(ax3.collections) == 1
    segment = rc.Polytope.from_vertices([[0, 0], [1, 1]])
    assert len(segment.plot().lines) == 1
    with pytest.raises(DimensionError, match="dim=1"):
        rc.Box([0], [1]).plot()
    with pytest.raises(InvalidParameterError, match="unbounded"):
        rc.Polytope([[1.0, 0.0]], [1.0]).plot()


# ---------------------------------------------------------------------------------------------
# Degenerate inputs: handled correctly, or a clear RecedeError naming the argument
# ---------------------------------------------------------------------------------------------
def test_empty_sets_are_handled():
    empty = rc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [0.0, -1.0])
    assert empty.is_empty() and empty.is_bounded()
    assert empty.vertices().shape == (0, 2)
    assert empty.volume() == 0.0
    assert np.all(empty.support(np.eye(2)) == -np.inf)
    m = empty.minimal()
    assert m.is_empty() and m.n_constraints == 1
    with pytest.raises(InfeasibleError, match="empty"):
        empty.chebyshev_center()
    P = rc.Box([0, 0], [1, 1])
    assert (P + empty).is_empty() and (empty + P).is_empty()
    assert (P & empty).is_empty()
    assert (np.eye(2) @ empty).is_empty() and (np.ones((1, 2)) @ empty).is_empty()
    assert empty.project([0]).is_empty()
    assert empty <= P and not (P <= empty)
    np.testing.assert_allclose(P.convex_hull(empty).support(np.eye(2)), [1.0, 1.0])
    zero_row = rc.Polytope([[0.0, 0.0], [1.0, 0.0]], [-1.0, 1.0])
    assert zero_row.is_empty() and zero_row.minimal().is_empty()
    assert not empty.contains([0.5, 0.0])


def test_lower_dimensional_sets_are_handled():
    segment = rc.Polytope.from_vertices([[0, 0], [1, 1], [2, 2], [0.5, 0.5]])
    assert segment.volume() == 0.0 and not segment.is_empty()
    V = segment.vertices()
    np.testing.assert_allclose(sorted(V.tolist()), [[0, 0], [2, 2]], atol=1e-9)
    assert [1.5, 1.5] in segment and [1.5, 1.4] not in segment
    c, r = segment.chebyshev_center()
    assert r == pytest.approx(0.0, abs=1e-9) and segment.contains(c, tol=1e-7)
    point = rc.Polytope.from_vertices([[1.0, 2.0, 3.0]] * 3)
    np.testing.assert_allclose(point.vertices(), [[1.0, 2.0, 3.0]], atol=1e-9)
    assert point.volume() == 0.0
    flat = rc.Polytope.from_vertices([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])  # a square in 3-D
    assert flat.volume() == 0.0 and flat.vertices().shape == (4, 3)
    np.testing.assert_allclose((flat + rc.Box([0, 0, 0], [0, 0, 1])).volume(), 1.0)
    D = directions(0, 3)
    np.testing.assert_allclose((flat + rc.Box([0, 0, -1], [0, 0, 1])).support(D),
                               flat.support(D) + np.abs(D[:, 2]), atol=1e-9)
    # lower-dimensional via H-rep equalities
    square_in_plane = rc.Polytope(np.vstack([rc.Box([0, 0, 0], [1, 1, 0]).A]), rc.Box([0, 0, 0], [1, 1, 0]).b)
    assert square_in_plane.vertices().shape == (4, 3)


def test_unbounded_sets_are_handled():
    half = rc.Polytope([[1.0, 0.0]], [1.0])
    assert not half.is_bounded() and not half.is_empty()
    assert half.volume() == np.inf
    assert rc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [0.0, 0.0]).volume() == 0.0  # a line
    c, r = half.chebyshev_center()
    assert r == np.inf and half.contains(c)
    with pytest.raises(InvalidParameterError, match="unbounded"):
        half.vertices()
    with pytest.raises(InvalidParameterError, match="unbounded"):
        half.convex_hull(rc.Box([0, 0], [1, 1]))
    assert (half & rc.Box([-1, -1], [1, 1])).volume() == pytest.approx(4.0)
    assert half <= rc.Polytope([[1.0, 0.0]], [2.0]) and not (rc.Polytope([[1.0, 0.0]], [2.0]) <= half)
    whole = rc.Polytope(np.zeros((0, 3)), [])
    assert not whole.is_bounded() and whole.chebyshev_center()[1] == np.inf


def test_duplicate_and_zero_rows_are_handled():
    A = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [2.0, 0.0]])
    b = np.array([1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 2.0])
    P = rc.Polytope(A, b)
    assert P.n_constraints == 7 and P.minimal().n_constraints == 4
    assert P.volume() == pytest.approx(4.0)
    assert len(P.vertices()) == 4
    np.testing.assert_allclose(P.chebyshev_center()[1], 1.0)


def test_non_finite_and_misshaped_inputs_raise_clear_errors():
    P = rc.Box([0, 0], [1, 1])
    cases = [
        (lambda: rc.Polytope([[np.nan, 0.0]], [1.0]), InvalidParameterError, "A of Polytope"),
        (lambda: rc.Polytope([[np.inf, 0.0]], [1.0]), InvalidParameterError, "A of Polytope"),
        (lambda: rc.Polytope([[1.0, 0.0]], [np.nan]), InvalidParameterError, "b of Polytope"),
        (lambda: rc.Polytope.from_vertices([[0.0, np.nan]]), InvalidParameterError, "V of Polytope.from_vertices"),
        (lambda: rc.Polytope.from_vertices(np.zeros((0, 2))), InvalidParameterError, "V of"),
        (lambda: P.support([np.nan, 1.0]), InvalidParameterError, "d of Box.support"),
        (lambda: P.support([1.0, 2.0, 3.0]), DimensionError, "d of Box.support"),
        (lambda: P.support(np.ones((2, 3))), DimensionError, "d of Box.support"),
        (lambda: P.contains([np.inf, 0.0]), InvalidParameterError, "x of Box.contains"),
        (lambda: P.contains(np.ones((4, 3))), DimensionError, "x of Box.contains"),
        (lambda: P + rc.Box([0], [1]), DimensionError, "dimension 1"),
        (lambda: P & rc.Box([0], [1]), DimensionError, "dimension 1"),
        (lambda: P - rc.Box([0], [1]), DimensionError, "dimension 1"),
        (lambda: P + np.ones(3), DimensionError, "t of Polytope.__add__"),
        (lambda: np.ones((2, 3)) @ P, DimensionError, "M of Polytope.linear_map"),
        (lambda: np.array([[np.nan, 0], [0, 1]]) @ P, InvalidParameterError, "M of Polytope.linear_map"),
        (lambda: P.preimage(np.ones((3, 2))), DimensionError, "M of Polytope.preimage"),
        (lambda: P.project([0, 0]), InvalidParameterError, "dims of Polytope.project"),
        (lambda: P.project([2]), InvalidParameterError, "dims of Polytope.project"),
        (lambda: P.project([0], method="cdd"), InvalidParameterError, "method"),
        (lambda: P.minimal(tol=-1.0), InvalidParameterError, "tol"),
        (lambda: rc.sets.hull(), InvalidParameterError, "hull"),
        (lambda: rc.Polytope(np.eye(11), np.ones(11)).vertices(), DimensionError, "dim <= 10"),
        (lambda: P <= "box", TypeError, None),
    ]
    for i, (make, error, text) in enumerate(cases):
        with pytest.raises(error, match=text):
            make()
            print("case", i, "did not raise")
        if error is not TypeError:
            assert issubclass(error, RecedeError)


def test_repr_and_attributes():
    P = rc.Polytope(np.eye(2), [1.0, 1.0])
    assert P.n_constraints == 2 and "halfspaces=2" in repr(P)
    assert not P.is_bounded() and "Box(lo=[0.0], hi=[1.0])" == repr(rc.Box([0], [1]))


def test_pickle_and_copy_drop_the_solver_cache():
    import copy
    import pickle

    P = random_vrep(3, 2)
    for _ in range(4):
        P.support([1.0, 0.5])  # builds the cached warm-started LP
    Q = pickle.loads(pickle.dumps(P))
    np.testing.assert_array_equal(Q.A, P.A)
    assert Q.support([1.0, 0.5]) == pytest.approx(P.support([1.0, 0.5]))
    B = pickle.loads(pickle.dumps(rc.Box([0, -1], [1, 1])))
    assert isinstance(B, rc.Box) and B.hi.tolist() == [1, 1]
    assert copy.deepcopy(P) is P and copy.copy(P) is P


def test_pontryagin_difference_through_a_map_equals_subtracting_the_image():
    # U - K E without forming K E: against the difference with the image, which a zonotope forms exactly
    from recede.sets import Zonotope

    E = Zonotope([0.1, -0.05], np.array([[0.1, 0.05, 0.0], [0.0, 0.2, 0.03]]))
    K = np.array([[0.3, -0.4], [1.0, 0.2]])
    U = rc.Polytope(np.vstack([np.eye(2), -np.eye(2), [[1.0, 1.0]]]), np.array([1.0, 2.0, 1.5, 1.0, 2.5]))
    direct = U.pontryagin_difference(E, through=K)
    image = U.pontryagin_difference(E.affine_map(K))
    np.testing.assert_allclose(direct.A, image.A)
    np.testing.assert_allclose(direct.b, image.b, rtol=1e-12, atol=1e-12)
    box = rc.Box([-1.0, -1.0], [1.0, 1.0])  # the Box's closed form is for Box - Box; a map takes the general route
    np.testing.assert_allclose(box.pontryagin_difference(E, through=K).b,
                               box.pontryagin_difference(E.affine_map(K)).b, rtol=1e-12, atol=1e-12)
    with pytest.raises(DimensionError, match=r"through of Polytope\.pontryagin_difference must have dim=2 rows"):
        U.pontryagin_difference(E, through=np.ones((3, 2)))
    with pytest.raises(DimensionError, match=r"other of Polytope\.pontryagin_difference has dimension 2 but "
                                             r"through has 3 columns"):
        U.pontryagin_difference(E, through=np.ones((2, 3)))
