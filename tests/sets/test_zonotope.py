"""Zonotope: support laws, exact H-representation and vertices against brute force, membership,
volume, order reduction, validation and immutability."""

import itertools
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection

import recede as rc
from recede.errors import DimensionError, InvalidParameterError
from recede.sets._zonotope import Zonotope

PROPERTY = settings(derandomize=True, max_examples=40, deadline=None)


def random_zonotope(rng, dim, ng, scale=1.0):
    return Zonotope(rng.normal(size=dim), scale * rng.normal(size=(dim, ng)))


def unit_directions(rng, k, dim):
    D = rng.normal(size=(k, dim))
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def sign_points(Z):
    """All c + G s over sign vectors s (brute force; ng <= 10)."""
    S = np.array(list(itertools.product([-1.0, 1.0], repeat=Z.n_generators)))
    return Z.center + S @ Z.generators.T


def brute_extreme_points(Z):
    """Extreme points of the sign points, by Qhull in the coordinates of their affine hull."""
    pts = sign_points(Z)
    centred = pts - pts.mean(axis=0)
    _, s, Vt = np.linalg.svd(centred, full_matrices=False)
    rank = int(np.sum(s > 1e-9 * max(s.max(initial=0), 1)))
    if rank == 0:
        return pts[:1]
    coords = centred @ Vt[:rank].T
    if rank == 1:
        return pts[[np.argmin(coords[:, 0]), np.argmax(coords[:, 0])]]
    return pts[ConvexHull(coords).vertices]


def polytope_vertices(P, interior):
    hs = HalfspaceIntersection(np.hstack([P.A, -P.b[:, None]]), interior)
    return hs.intersections


def same_point_sets(X, Y, tol=1e-9):
    if X.shape != Y.shape:
        return False
    dist = np.max(np.abs(X[:, None, :] - Y[None, :, :]), axis=2)
    return bool(np.all(dist.min(axis=1) < tol) and np.all(dist.min(axis=0) < tol))


# --------------------------------------------------------------------------- support and algebra
def test_support_is_the_max_over_sign_points():
    rng = np.random.default_rng(1)
    Z = random_zonotope(rng, 3, 7)
    D = unit_directions(rng, 200, 3)
    brute = (sign_points(Z) @ D.T).max(axis=0)
    np.testing.assert_allclose(Z.support(D), brute, atol=1e-12)
    assert isinstance(Z.support(D[0]), float)
    assert Z.support(D[0]) == pytest.approx(brute[0], abs=1e-12)


def test_support_of_sum_is_sum_of_supports():
    rng = np.random.default_rng(2)
    Z1, Z2 = random_zonotope(rng, 3, 4), random_zonotope(rng, 3, 5)
    box = rc.Box([-1, -2, 0], [1, 0.5, 3])
    v = np.array([0.3, -1.0, 2.0])
    D = unit_directions(rng, 100, 3)
    box_support = D @ (0.5 * (box.lo + box.hi)) + np.abs(D) @ (0.5 * (box.hi - box.lo))
    np.testing.assert_allclose((Z1 + Z2).support(D), Z1.support(D) + Z2.support(D), atol=1e-12)
    np.testing.assert_allclose((Z1 + box).support(D), Z1.support(D) + box_support, atol=1e-12)
    np.testing.assert_allclose((Zonotope.from_box(box) + Z1).support(D), Z1.support(D) + box_support, atol=1e-12)
    np.testing.assert_allclose((Z1 + v).support(D), Z1.support(D) + D @ v, atol=1e-12)
    np.testing.assert_allclose((v + Z1).support(D), Z1.support(D) + D @ v, atol=1e-12)
    np.testing.assert_allclose((Z1 - v).support(D), Z1.support(D) - D @ v, atol=1e-12)
    np.testing.assert_allclose((v - Z1).support(D), (-Z1).support(D) + D @ v, atol=1e-12)
    assert (Z1 + Z2).n_generators == 9


def test_linear_map_laws():
    rng = np.random.default_rng(3)
    Z = random_zonotope(rng, 3, 5)
    M1, M2 = rng.normal(size=(2, 3)), rng.normal(size=(4, 2))
    D = unit_directions(rng, 50, 2)
    image = M1 @ Z
    assert isinstance(image, Zonotope) and image.dim == 2
    np.testing.assert_allclose(image.support(D), Z.support(D @ M1), atol=1e-12)
    E4 = unit_directions(rng, 50, 4)
    np.testing.assert_allclose((M2 @ (M1 @ Z)).support(E4), ((M2 @ M1) @ Z).support(E4), atol=1e-10)
    D3 = unit_directions(rng, 50, 3)
    np.testing.assert_allclose((2.5 * Z).support(D3), 2.5 * Z.support(D3), atol=1e-12)
    np.testing.assert_allclose((-1.5 * Z).support(D3), 1.5 * Z.support(-D3), atol=1e-12)
    np.testing.assert_allclose((Z * 2).support(D3), (2 * Z).support(D3))
    np.testing.assert_allclose((2 @ Z).support(D3), (2 * Z).support(D3))
    t = np.array([1.0, -2.0])
    np.testing.assert_allclose(Z.affine_map(M1, t).support(D), Z.support(D @ M1) + D @ t, atol=1e-12)
    np.testing.assert_allclose(M1.tolist() @ Z.generators, (M1 @ Z).generators)  # list @ ndarray
    np.testing.assert_allclose((M1.tolist() @ Z).support(D), image.support(D), atol=1e-12)


def test_interval_hull_and_from_box():
    rng = np.random.default_rng(4)
    Z = random_zonotope(rng, 3, 6)
    pts = sign_points(Z)
    hull = Z.interval_hull()
    assert isinstance(hull, rc.Box)
    np.testing.assert_allclose(hull.lo, pts.min(axis=0), atol=1e-12)
    np.testing.assert_allclose(hull.hi, pts.max(axis=0), atol=1e-12)
    box = rc.Box([-1, 0, 2], [3, 0, 5])  # one flat axis gets no generator
    Zb = Zonotope.from_box(box)
    assert Zb.n_generators == 2
    corners = np.array(list(itertools.product(*zip(box.lo, box.hi))))
    D = unit_directions(rng, 50, 3)
    np.testing.assert_allclose(Zb.support(D), (corners @ D.T).max(axis=0), atol=1e-12)
    assert same_point_sets(Zonotope.from_box(rc.Box([-1, 2], [1, 3])).vertices(),
                           np.array([[-1, 2], [1, 2], [1, 3], [-1, 3.0]]))


# --------------------------------------------------------------------------- H-rep and vertices
@pytest.mark.parametrize("dim, ng, seed", [(2, 1, 0), (2, 5, 1), (2, 10, 2), (3, 3, 3), (3, 7, 4),
                                           (3, 10, 5), (4, 6, 6), (4, 9, 7), (1, 3, 8)])
def test_to_polytope_and_vertices_match_brute_force(dim, ng, seed):
    rng = np.random.default_rng(seed)
    Z = random_zonotope(rng, dim, ng)
    P = Z.to_polytope()
    assert isinstance(P, rc.Polytope) and P.dim == dim
    brute = brute_extreme_points(Z)
    # Z inside P: every sign point satisfies the halfspaces
    assert np.all(P.A @ sign_points(Z).T <= P.b[:, None] + 1e-9)
    D = unit_directions(rng, 300, dim)
    if ng >= dim:  # full-dimensional: P's own vertices (Qhull) are Z's extreme points
        PV = polytope_vertices(P, Z.center) if dim > 1 else None
        if PV is not None:
            PV = np.unique(np.round(PV, 9), axis=0)
            assert same_point_sets(PV, brute, tol=1e-7)
            np.testing.assert_allclose((PV @ D.T).max(axis=0), Z.support(D), atol=1e-9)
    V = Z.vertices()
    assert same_point_sets(V, brute)
    np.testing.assert_allclose((V @ D.T).max(axis=0), Z.support(D), atol=1e-9)
    # support of P by an independent LP route
    for d in D[:10]:
        res = linprog(-d, A_ub=P.A, b_ub=P.b, bounds=[(None, None)] * dim, method="highs")
        assert -res.fun == pytest.approx(Z.support(d), abs=1e-7)


@pytest.mark.parametrize("G", [
    [[1, 0, 0, 1, 0, 1], [0, 1, 0, 1, 1, 1], [0, 0, 1, 0, 1, 1]],
    [[1, 0, 0, 0, 1, 1, 1], [0, 1, 0, 0, 1, -1, 0], [0, 0, 1, 0, 1, 0, 1], [0, 0, 0, 1, 0, 1, 1]],
], ids=["3d", "4d"])
def test_degenerate_arrangements_with_non_simple_vertices(G):
    Z = Zonotope(np.zeros(len(G)), np.array(G, dtype=float))
    brute = np.unique(np.round(brute_extreme_points(Z), 9), axis=0)
    assert same_point_sets(Z.vertices(), brute)
    assert Z.volume() == pytest.approx(ConvexHull(brute).volume, rel=1e-12)
    P = Z.to_polytope()
    assert same_point_sets(np.unique(np.round(polytope_vertices(P, Z.center), 9), axis=0), brute, tol=1e-7)


def test_to_polytope_removes_duplicates_and_merges_parallel_generators():
    G = np.array([[1.0, 2.0, 0.0, -1.0], [0.0, 0.0, 1.0, 1.0]])  # columns 0 and 1 parallel
    Z = Zonotope([0.5, -0.5], G)
    P = Z.to_polytope()
    assert P.A.shape == (6, 2)  # three distinct directions -> a hexagon
    rows = np.round(P.A / np.linalg.norm(P.A, axis=1, keepdims=True), 9)
    assert np.unique(rows, axis=0).shape[0] == P.A.shape[0]
    assert Z.vertices().shape == (6, 2)
    assert same_point_sets(Z.vertices(), brute_extreme_points(Z))


def test_vertices_2d_are_counter_clockwise():
    rng = np.random.default_rng(5)
    V = random_zonotope(rng, 2, 6).vertices()
    edges = np.roll(V, -1, axis=0) - V
    cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    assert np.all(cross > 0)


def test_lower_dimensional_zonotopes():
    # a planar zonotope in R^3 and a segment in R^3
    rng = np.random.default_rng(6)
    basis = np.linalg.qr(rng.normal(size=(3, 2)))[0]
    Z = Zonotope([1.0, 0.0, -1.0], basis @ rng.normal(size=(2, 5)))
    P = Z.to_polytope()
    inside = Z.center[:, None] + Z.generators @ rng.uniform(-1, 1, size=(5, 100))
    assert np.all(P.A @ inside <= P.b[:, None] + 1e-9)
    normal = np.cross(basis[:, 0], basis[:, 1])
    assert not P.contains(Z.center + 1e-3 * normal)
    assert not Z.contains(Z.center + 1e-3 * normal)
    assert same_point_sets(Z.vertices(), Z.center + (brute_extreme_points(
        Zonotope(np.zeros(2), basis.T @ Z.generators)) @ basis.T))
    assert Z.volume() == 0.0
    seg = Zonotope([0, 0, 0], [[1, 2], [1, 2], [0, 0]])
    assert same_point_sets(seg.vertices(), np.array([[-3, -3, 0], [3, 3, 0.0]]))
    np.testing.assert_allclose(seg.to_polytope().b.max(), 3 * np.sqrt(2))
    point = Zonotope([1, 2])
    assert point.n_generators == 0 and point.vertices().tolist() == [[1, 2]]
    assert point.contains([1, 2]) and not point.contains([1, 2.1])
    assert point.to_polytope().contains([1, 2]) and not point.to_polytope().contains([1.01, 2])
    assert Zonotope([0, 0], np.zeros((2, 0))).n_generators == 0


# --------------------------------------------------------------------------- membership
def _gauge_lp(Z, x):
    """Independent route: min t with G xi = x - c, |xi| <= t (inf if x - c is outside range(G))."""
    dim, ng = Z.generators.shape
    A_ub = np.block([[np.eye(ng), -np.ones((ng, 1))], [-np.eye(ng), -np.ones((ng, 1))]])
    res = linprog(np.r_[np.zeros(ng), 1.0], A_ub=A_ub, b_ub=np.zeros(2 * ng),
                  A_eq=np.hstack([Z.generators, np.zeros((dim, 1))]), b_eq=x - Z.center,
                  bounds=[(None, None)] * (ng + 1), method="highs")
    return res.fun if res.status == 0 else np.inf


def test_contains_matches_an_independent_lp_and_the_h_representation():
    rng = np.random.default_rng(7)
    Z = random_zonotope(rng, 3, 6)
    P = Z.to_polytope()
    X = Z.center + rng.uniform(-1, 1, size=(150, 3)) * (Z.interval_hull().hi - Z.center)
    gauges = np.array([_gauge_lp(Z, x) for x in X])
    keep = np.abs(gauges - 1) > 1e-6
    got = Z.contains(X[keep])
    np.testing.assert_array_equal(got, gauges[keep] < 1)
    np.testing.assert_array_equal(got, [P.contains(x) for x in X[keep]])
    assert 10 < got.sum() < got.size - 10  # both outcomes exercised
    # boundary points are in, points pushed out along the maximising direction are out: by 1e-5 here, 14x
    # the default relative tolerance (1e-7 of Z's size, about 7); a push of 1e-6 is within it now
    for d in unit_directions(rng, 20, 3):
        s = np.where(Z.generators.T @ d >= 0, 1.0, -1.0)
        x = Z.center + Z.generators @ s
        assert x in Z
        assert not Z.contains(x + 1e-5 * d)
        assert Z.contains(x + 1e-5 * d, tol=1e-5)


# --------------------------------------------------------------------------- volume
def test_volume_2d_closed_form_and_shoelace():
    rng = np.random.default_rng(8)
    Z = random_zonotope(rng, 2, 6)
    G = Z.generators
    closed = 4 * sum(abs(np.linalg.det(G[:, [i, j]])) for i, j in itertools.combinations(range(6), 2))
    V = Z.vertices()
    shoelace = 0.5 * abs(np.dot(V[:, 0], np.roll(V[:, 1], -1)) - np.dot(V[:, 1], np.roll(V[:, 0], -1)))
    assert Z.volume() == pytest.approx(closed, rel=1e-12)
    assert Z.volume() == pytest.approx(shoelace, rel=1e-10)
    assert Zonotope.from_box(rc.Box([0, 0], [2, 3])).volume() == pytest.approx(6.0)


@pytest.mark.parametrize("dim, ng", [(3, 5), (4, 6)])
def test_volume_matches_qhull_and_monte_carlo(dim, ng):
    rng = np.random.default_rng(9 + dim)
    Z = random_zonotope(rng, dim, ng)
    assert Z.volume() == pytest.approx(ConvexHull(sign_points(Z)).volume, rel=1e-9)
    hull = Z.interval_hull()
    samples = rng.uniform(hull.lo, hull.hi, size=(200_000, dim))
    P = Z.to_polytope()
    frac = np.mean(np.all(samples @ P.A.T <= P.b, axis=1))
    box_volume = np.prod(hull.hi - hull.lo)
    sigma = box_volume * np.sqrt(frac * (1 - frac) / samples.shape[0])
    assert abs(frac * box_volume - Z.volume()) < 5 * sigma


# --------------------------------------------------------------------------- order reduction
@pytest.mark.parametrize("dim, ng, order", [(2, 12, 2), (3, 15, 2), (3, 15, 1), (4, 20, 2.5)])
def test_reduce_is_an_outer_approximation(dim, ng, order):
    rng = np.random.default_rng(10 + ng)
    Z = random_zonotope(rng, dim, ng)
    R = Z.reduce(order)
    assert R.n_generators <= int(order * dim)
    D = unit_directions(rng, 2000, dim)
    assert np.all(R.support(D) >= Z.support(D) - 1e-12)
    hull = Z.interval_hull()
    hull_support = D @ (0.5 * (hull.lo + hull.hi)) + np.abs(D) @ (0.5 * (hull.hi - hull.lo))
    assert np.all(R.support(D) <= hull_support + 1e-12)
    np.testing.assert_allclose(R.center, Z.center)
    assert Z.reduce(ng / dim) is Z


# --------------------------------------------------------------------------- property tests
@st.composite
def zonotopes(draw, max_dim=3, max_ng=7):
    seed = draw(st.integers(0, 2**32 - 1))
    dim = draw(st.integers(1, max_dim))
    ng = draw(st.integers(0, max_ng))
    rng = np.random.default_rng(seed)
    return Zonotope(rng.normal(size=dim), rng.normal(size=(dim, ng))), rng


@PROPERTY
@given(zonotopes(), zonotopes())
def test_property_sum_and_map_laws(first, second):
    (Z1, rng), (Z2, _) = first, second
    if Z2.dim != Z1.dim:
        Z2 = Zonotope(np.zeros(Z1.dim), rng.normal(size=(Z1.dim, Z2.n_generators)))
    D = rng.normal(size=(20, Z1.dim))
    np.testing.assert_allclose((Z1 + Z2).support(D), Z1.support(D) + Z2.support(D), atol=1e-10)
    M = rng.normal(size=(2, Z1.dim))
    D2 = rng.normal(size=(20, 2))
    np.testing.assert_allclose((M @ Z1).support(D2), Z1.support(D2 @ M), atol=1e-10)
    R = Z1.reduce(1.0)
    assert np.all(R.support(D) >= Z1.support(D) - 1e-10)


@PROPERTY
@given(zonotopes(max_ng=6))
def test_property_h_representation_is_exact(arg):
    Z, rng = arg
    P = Z.to_polytope()
    pts = sign_points(Z)
    assert np.all(P.A @ pts.T <= P.b[:, None] + 1e-9)
    V = Z.vertices()
    D = rng.normal(size=(30, Z.dim))
    np.testing.assert_allclose((V @ D.T).max(axis=0), Z.support(D), atol=1e-9)
    # every vertex of Z is tight for some row of P (P is not loose)
    slack = P.b[:, None] - P.A @ V.T
    assert np.all(slack.min(axis=0) < 1e-9)
    xi = rng.uniform(-1, 1, size=Z.n_generators)
    assert Z.contains(Z.center + Z.generators @ xi)


# --------------------------------------------------------------------------- objects and errors
def test_immutable_repr_pickle_and_operator_protocol():
    Z = Zonotope([0, 1], [[1, 0, 1], [0, 1, 1]])
    assert repr(Z) == "Zonotope(dim=2, generators=3)"
    assert Z.dim == 2 and Z.n_generators == 3 and Z.order == 1.5
    with pytest.raises(AttributeError):
        Z.center = np.zeros(2)
    with pytest.raises(AttributeError):
        Z.anything = 1
    with pytest.raises(AttributeError):
        del Z._center
    with pytest.raises(ValueError):
        Z.generators[0, 0] = 3.0
    with pytest.raises(ValueError):
        Z.center[0] = 3.0
    assert not hasattr(Z, "__dict__")
    assert Zonotope.__array_ufunc__ is None
    copy = pickle.loads(pickle.dumps(Z))
    np.testing.assert_array_equal(copy.generators, Z.generators)
    assert isinstance(np.eye(2) @ Z, Zonotope) and isinstance(np.ones(2) + Z, Zonotope)
    assert isinstance(np.float64(2.0) * Z, Zonotope) and isinstance(-Z, Zonotope)


def test_plot_2d():
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    Z = Zonotope([0, 0], [[1, 0, 1], [0, 1, -1]])
    assert Z.plot(ax, color="C1") is ax and len(ax.patches) == 1
    assert len(Zonotope([1, 1]).plot().lines) == 1
    with pytest.raises(DimensionError, match="2-D"):
        Zonotope([0, 0, 0], np.eye(3)).plot()


BAD_INPUTS = {
    "nan center": (lambda: Zonotope([np.nan, 0], np.eye(2)), InvalidParameterError, "center of Zonotope"),
    "inf generator": (lambda: Zonotope([0, 0], [[np.inf, 0], [0, 1]]), InvalidParameterError, "generators"),
    "string center": (lambda: Zonotope("ab", np.eye(2)), InvalidParameterError, "center"),
    "empty center": (lambda: Zonotope([], np.eye(2)), DimensionError, "center"),
    "matrix center": (lambda: Zonotope(np.eye(2), np.eye(2)), DimensionError, "center"),
    "wrong rows": (lambda: Zonotope([0, 0], np.eye(3)), DimensionError, r"generators of Zonotope must have shape \(dim, ng\)"),
    "3-D generators": (lambda: Zonotope([0, 0], np.zeros((2, 2, 2))), DimensionError, "generators"),
    "map columns": (lambda: np.ones((2, 3)) @ Zonotope([0, 0], np.eye(2)), DimensionError, "M of the linear map"),
    "add dims": (lambda: Zonotope([0, 0], np.eye(2)) + Zonotope([0], [[1]]), DimensionError, "dimension"),
    "add box dims": (lambda: Zonotope([0, 0], np.eye(2)) + rc.Box([0], [1]), DimensionError, "Box"),
    "translation size": (lambda: Zonotope([0, 0], np.eye(2)) + [1, 2, 3], DimensionError, "translation"),
    "unbounded box": (lambda: Zonotope.from_box(rc.Box([0, -np.inf], [1, 1])), InvalidParameterError, "bounded"),
    "not a box": (lambda: Zonotope.from_box(rc.Polytope(np.eye(2), [1, 1])), InvalidParameterError, "Box"),
    "support dim": (lambda: Zonotope([0, 0], np.eye(2)).support([1, 2, 3]), DimensionError, "d of Zonotope.support"),
    "support batch dim": (lambda: Zonotope([0, 0], np.eye(2)).support(np.ones((4, 3))), DimensionError, "d of"),
    "contains dim": (lambda: Zonotope([0, 0], np.eye(2)).contains([1]), DimensionError, "x of Zonotope.contains"),
    "contains nan": (lambda: Zonotope([0, 0], np.eye(2)).contains([np.nan, 0]), InvalidParameterError, "x of"),
    "negative tol": (lambda: Zonotope([0, 0], np.eye(2)).contains([0, 0], tol=-1), InvalidParameterError, "tol"),
    "order < 1": (lambda: Zonotope([0, 0], np.eye(2)).reduce(0.5), InvalidParameterError, "'order'"),
    "order bool": (lambda: Zonotope([0, 0], np.eye(2)).reduce(True), InvalidParameterError, "'order'"),
    "scalar inf": (lambda: np.inf * Zonotope([0, 0], np.eye(2)), InvalidParameterError, "scalar"),
    "too many facets": (lambda: Zonotope(np.zeros(4), np.random.default_rng(0).normal(size=(4, 200))).to_polytope(),
                        InvalidParameterError, "reduce"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_inputs_raise_clear_errors(case):
    make, error, message = BAD_INPUTS[case]
    with pytest.raises(error, match=message):
        make()


def test_unsupported_operands_raise_type_error():
    Z = Zonotope([0, 0], np.eye(2))
    with pytest.raises(TypeError):
        Z + "a"
    with pytest.raises(TypeError):
        Z * Z


def test_unknown_keywords_raise():
    from recede.errors import UnknownParameterError

    with pytest.raises(UnknownParameterError, match="generators"):
        Zonotope([0, 0], generator=np.eye(2))
    with pytest.raises(UnknownParameterError, match="order"):
        Zonotope([0, 0], np.eye(2)).reduce(ordr=2)
    with pytest.raises(UnknownParameterError):
        Zonotope.from_box(rc.Box([0], [1]), lazy=True)
