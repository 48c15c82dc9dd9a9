"""The point-location tree of a polytopic partition, against a brute-force search of every region."""

import pickle

import numpy as np
import pytest

import recede as rc
from recede.sets import SearchTree, search_tree

TOL = 1e-9


def grid(n, dim=2):
    """The box [0, n]^2 cut into n^2 unit boxes, the last one cut again along its diagonal (a partition whose
    facets do not all line up)."""
    cells = [rc.Box([i, j], [i + 1, j + 1]) for i in range(n) for j in range(n)][:-1]
    lo = n - 1.0
    cells.append(rc.Polytope([[1.0, -1.0], [-1.0, 0.0], [0.0, 1.0]], [0.0, -lo, n]))  # x2 >= x1, x1 >= lo, x2 <= n
    cells.append(rc.Polytope([[-1.0, 1.0], [1.0, 0.0], [0.0, -1.0]], [0.0, n, -lo]))  # x2 <= x1, x1 <= n, x2 >= lo
    return cells


def brute(theta, polytopes):
    return [k for k, P in enumerate(polytopes) if np.all(P.A @ theta - P.b <= TOL)]


def test_every_point_is_located_in_a_region_holding_it():
    cells = grid(5)
    tree = search_tree(cells, 2)
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.5, 5.5, size=(3000, 2))
    points[:200] = np.round(points[:200] * 2) / 2  # on facets and corners too
    for theta in points:
        k, holding = tree.locate(theta, cells, TOL), brute(theta, cells)
        assert (k >= 0) == bool(holding), theta
        if k >= 0:
            assert k in holding
    # balanced: about log2(26) levels, far from one region per level
    assert tree.depth <= 2 * int(np.ceil(np.log2(len(cells)))) + 2
    assert tree.max_leaf <= 2 and tree.n_nodes >= 2 * len(cells) - 1


def test_leaves_list_ascending_candidates_and_inner_nodes_none():
    cells = grid(3)
    tree = search_tree(cells, 2)
    for node in range(tree.n_nodes):
        found = tree.candidates(node)
        if tree.left[node] >= 0:
            assert found.size == 0 and tree.right[node] >= 0
            assert abs(np.linalg.norm(tree.normal[node]) - 1.0) < 1e-12
        else:
            assert found.size >= 1 and np.all(np.diff(found) > 0)
    theta = np.array([1.5, 2.5])
    assert tree.leaf(theta) >= 0 and tree.left[tree.leaf(theta)] < 0


def test_given_vertices_give_the_same_tree():
    cells = grid(4)
    plain = search_tree(cells, 2)
    given = search_tree(cells, 2, vertices=lambda k: cells[k].vertices())
    unknown = search_tree(cells, 2, vertices=lambda k: None)
    for other in (given, unknown):
        for name in ("normal", "offset", "left", "right", "start", "count", "regions"):
            np.testing.assert_array_equal(getattr(other, name), getattr(plain, name))
        assert other.depth == plain.depth


def test_above_eight_dimensions_support_lps_give_the_extents():
    """Slabs of a 9-dimensional box along its first coordinate: the extents come from support LPs."""
    dim, n = 9, 6
    slabs = [rc.Box(np.r_[i, np.zeros(dim - 1)], np.r_[i + 1, np.ones(dim - 1)]) for i in range(n)]
    tree = search_tree(slabs, dim)
    rng = np.random.default_rng(1)
    for theta in rng.uniform(-0.2, 1.2, size=(500, dim)) * np.r_[n, np.ones(dim - 1)]:
        k, holding = tree.locate(theta, slabs, TOL), brute(theta, slabs)
        assert (k >= 0) == bool(holding) and (k < 0 or k in holding)
    assert tree.depth <= 3 and tree.max_leaf == 1


def test_empty_partition_and_pickling():
    empty = search_tree([], 3)
    assert empty.n_nodes == 1 and empty.depth == 0 and empty.locate(np.zeros(3), [], TOL) == -1
    tree = search_tree(grid(3), 2)
    back = pickle.loads(pickle.dumps(tree))
    assert isinstance(back, SearchTree) and back.depth == tree.depth
    np.testing.assert_array_equal(back.regions, tree.regions)
    with pytest.raises(AttributeError):
        tree.depth = 0  # frozen
