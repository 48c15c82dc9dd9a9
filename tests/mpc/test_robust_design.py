"""Bad input to the robust controllers: each a clear error naming the set or argument."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.robust_cases import case
from support.tolerances import HIGHS_FEAS_TOL, SAFETY

import recede as rc
from recede.errors import DimensionError, InvalidParameterError

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

CONTROLLERS = [rc.TubeMPC, rc.RobustMPC, rc.ConstraintTighteningMPC, rc.DisturbanceFeedbackMPC]


def _build(cls: Any, **changes: Any) -> Any:
    c = case("notes", horizon=4)
    args: dict[str, Any] = dict(model=c.plant, disturbance=c.W, horizon=c.horizon, weights=c.weights,
                                constraints=c.constraints)
    args.update(changes)
    return cls(**args)


@pytest.mark.parametrize("cls", CONTROLLERS)
@pytest.mark.parametrize("W, match", [
    (rc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [0.1, 0.1]), "must be bounded"),
    (rc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [-0.2, 0.1]), "is empty"),
    (rc.Box([0.05, 0.05], [0.1, 0.1]), "must contain the origin"),
    (rc.Box([-0.1], [0.1]), "dimension 1"),
    ("0.1", "must be a Polytope, Box or Zonotope"),
])
def test_bad_disturbance_set(cls: Any, W: Any, match: str) -> None:
    with pytest.raises((InvalidParameterError, DimensionError), match=match) as info:
        _build(cls, disturbance=W)
    assert "disturbance" in str(info.value)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_gain_that_does_not_stabilise(cls: Any) -> None:
    with pytest.raises(InvalidParameterError, match=r"'K'.*stabilise.*spectral radius 1"):
        _build(cls, K=[[0.0, 0.0]])


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_constraints_that_tighten_to_empty(cls: Any) -> None:
    with pytest.raises(InvalidParameterError, match="empty|excludes the origin") as info:
        _build(cls, disturbance=rc.Box([-1.0, -1.0], [1.0, 1.0]),
               constraints=rc.Constraints(x=(-1.5, 1.5), u=(-1, 1)))
    assert "set" in str(info.value)


def test_tube_needs_a_full_dimensional_disturbance_set() -> None:
    flat = rc.Box([-0.1, 0.0], [0.1, 0.0])
    with pytest.raises(InvalidParameterError, match="interior"):
        _build(rc.TubeMPC, disturbance=flat)
    # the tightening methods need no interior
    assert _build(rc.ConstraintTighteningMPC, disturbance=flat).certificate().ok


@pytest.mark.parametrize("cls", CONTROLLERS)
@pytest.mark.parametrize("changes, match", [
    ({"constraints": rc.Constraints(x=(-5, 5), u=(-1, 1), y=(-5, 5), soft={"y": 10.0})}, "soft"),
    ({"constraints": rc.Constraints(x=(-5, 5), u=(-1, 1), du=(-0.1, 0.1))}, "du"),
    ({"constraints": rc.Constraints(x=(-5, 5), u=(-1, 1), terminal_set="mpi")}, "mpi"),
    ({"weights": rc.Weights(x=[1, 1])}, "Weights.u .*positive definite"),
    ({"weights": rc.Weights(x=[1, 1], u=1, du=1)}, "Weights.du"),
    ({"constraints": rc.Constraints(x=(1, 5), u=(-1, 1))}, "contain the origin"),
])
def test_unsupported_design_choices(cls: Any, changes: dict[str, Any], match: str) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        _build(cls, **changes)


def test_unknown_keyword_names_a_close_match() -> None:
    with pytest.raises(TypeError, match="disturbance"):
        _build(rc.TubeMPC, disturbances=None)


def test_inclusion_check_tolerates_round_off_and_reports_real_violations() -> None:
    """A certificate's tolerance is relative to the numbers it compares (CERTIFICATE_RTOL): a margin of
    -3e-9 on sets of size 1 (LP round-off) holds, a violation of 1e-4 does not, and both are reported."""
    from recede.mpc._robust_design import CERTIFICATE_RTOL, inclusion_check
    U = rc.Box([-1.0], [1.0])
    inner = rc.Box([-0.6], [0.6])
    part = rc.Box([-0.4 - 3e-9], [0.4 + 3e-9])  # inner + part exceeds U by 3e-9
    check = inclusion_check("round-off", [inner, part], U)
    assert check.ok and check.margin == pytest.approx(-3e-9, abs=1e-12)
    assert check.tolerance == pytest.approx(CERTIFICATE_RTOL * (1 + 1 + 0.6 + 0.4), rel=1e-6)
    bad = inclusion_check("real", [inner, rc.Box([-0.4 - 1e-4], [0.4 + 1e-4])], U)
    assert not bad.ok and bad.margin == pytest.approx(-1e-4, rel=1e-6)
    assert "tolerance" in repr(rc.mpc.RobustCertificate("test", (check, bad)))


def test_output_feedback_certificate_holds_on_a_flat_noise_image() -> None:
    from mpc.robust.test_output_feedback import _design
    cert = _design(noise=rc.Box([-0.05], [0.05])).certificate()
    assert cert.ok, cert
    assert all(c.margin >= -c.tolerance for c in cert.checks)

# -- the zonotope containment certificate of the tube's error set ---------------------------------------------
def _zonotope_case():
    """An off-centre W and the zonotope E = scale F_s of minimal_invariant_set, re-centred at the fixed point
    c* = (I - A_cl)^-1 w_c of the centres (still RPI: A_cl c* + w_c = c*)."""
    A_cl = np.array([[0.6, 0.3], [-0.2, 0.5]])
    W = rc.Box([-0.01, -0.02], [0.03, 0.1])
    F = rc.sets.minimal_invariant_set(A_cl, W, 1e-3, form="zonotope")
    centre = np.linalg.solve(np.eye(2) - A_cl, (np.asarray(W.hi) + np.asarray(W.lo)) / 2)
    return A_cl, W, rc.sets.Zonotope(centre, F.generators)


def _invariant_by_lp(E, A_cl, W) -> float:
    """Worst margin of A_cl E + W inside E over E's facets, by HiGHS LPs (not the certificate)."""
    from scipy.optimize import linprog
    P = E.to_polytope()
    Wz = rc.sets.Zonotope.from_box(W) if isinstance(W, rc.Box) else W
    worst = np.inf
    for a, b in zip(P.A, P.b):
        d = A_cl.T @ a
        h = -linprog(-d, A_ub=P.A, b_ub=P.b, bounds=[(None, None)] * len(a), method="highs").fun
        h += float(a @ Wz.center + np.abs(a @ Wz.generators).sum())
        worst = min(worst, b - h)
    return float(worst)


def _image(E, A_cl, W):
    """Z1 = A_cl E + W as (centre, generators)."""
    Wz = rc.sets.Zonotope.from_box(W) if isinstance(W, rc.Box) else W
    return (A_cl @ E.center + Wz.center,
            np.hstack([A_cl @ np.asarray(E.generators), np.asarray(Wz.generators)]))


def _homothety_by_facets(E, A_cl, W) -> float:
    """The least lam with A_cl E + W inside c_E + lam (E - c_E), over E's facets (closed-form supports).

    A certificate with largest row sum t shows the inclusion for lam = t, so lam <= t always."""
    c1, G1 = _image(E, A_cl, W)
    P = E.to_polytope()
    h1 = P.A @ c1 + np.abs(P.A @ G1).sum(axis=1)
    return float(np.max((h1 - P.A @ E.center) / (P.b - P.A @ E.center)))


def _stable(rng, n, radius=0.8):
    """A random A_cl with the given spectral radius and some non-normality."""
    A = rng.normal(size=(n, n))
    return radius * A / np.max(np.abs(np.linalg.eigvals(A)))


def test_zonotope_certificate_accepts_the_error_set_and_agrees_with_lps() -> None:
    from recede.mpc._robust_design import CERTIFICATE_RTOL, zonotope_rpi_check
    A_cl, W, E = _zonotope_case()
    assert np.abs(E.center).max() > 1e-2  # the centre part of the certificate is exercised
    assert _invariant_by_lp(E, A_cl, W) >= -1e-9
    lam = _homothety_by_facets(E, A_cl, W)
    for Wform in (W, rc.sets.Zonotope.from_box(W)):  # a Box or the same set as a Zonotope
        chk = zonotope_rpi_check("E", E, A_cl, Wform)
        assert chk.ok and chk.name == "E"
        t = 1.0 - chk.margin
        assert lam <= t + 1e-9 and t <= 1.0 + chk.tolerance  # sound (lam <= t), and E is certified
        assert chk.tolerance == pytest.approx(CERTIFICATE_RTOL * (1.0 + t), rel=1e-12)


def test_the_direct_certificate_of_an_mrpi_zonotope_is_one_the_lp_can_only_improve() -> None:
    """minimal_invariant_set's zonotope is certified without the LP, by its generator structure; the same set
    with its generators permuted (no structure to read) goes to the LP, whose optimum over all certificates is
    at most the direct one's row sum, and both accept it."""
    from recede.mpc._robust_design import zonotope_rpi_check
    A_cl, W, E = _zonotope_case()
    direct = zonotope_rpi_check("E", E, A_cl, W)
    order = np.random.default_rng(0).permutation(E.n_generators)
    same = rc.sets.Zonotope(E.center, E.generators[:, order])
    by_lp = zonotope_rpi_check("E", same, A_cl, W)
    assert direct.detail.startswith("zonotope containment by E's generator structure")
    assert by_lp.detail.startswith("zonotope containment LP")
    assert direct.ok and by_lp.ok
    assert 1.0 - by_lp.margin <= 1.0 - direct.margin + 1e-9
    assert _homothety_by_facets(E, A_cl, W) <= 1.0 - direct.margin + 1e-9  # sound: the facet LPs agree


def test_zonotope_certificate_is_exact_for_a_parallelotope() -> None:
    """With as many generators as dimensions Gamma = G_E^-1 G_1 is the only certificate: t is the closed form
    max_i sum_j |[Gamma, beta]_ij|, and it equals the least homothety factor found over E's facets; so the
    check accepts exactly the scalings of E that the facet LPs find invariant."""
    from recede.mpc._robust_design import zonotope_rpi_check
    rng = np.random.default_rng(3)
    for n in (2, 3):
        G = np.eye(n) + 0.2 * rng.normal(size=(n, n))
        A_cl = _stable(rng, n)
        A_cl *= 0.6 / np.abs(np.linalg.solve(G, A_cl @ G)).sum(axis=1).max()  # G^-1 A_cl G has row sums <= 0.6
        W = rc.Box(-rng.uniform(0.01, 0.05, n), rng.uniform(0.0, 0.08, n))
        centre = np.linalg.solve(np.eye(n) - A_cl, (np.asarray(W.lo) + np.asarray(W.hi)) / 2) + 0.01
        outcomes = set()
        for alpha in (0.05, 0.1, 0.2, 0.4, 0.8):
            E = rc.sets.Zonotope(centre, alpha * G)
            c1, G1 = _image(E, A_cl, W)
            Y = np.linalg.solve(alpha * G, np.column_stack([G1, c1 - E.center]))
            t_closed = float(np.abs(Y).sum(axis=1).max())
            chk = zonotope_rpi_check("E", E, A_cl, W)
            np.testing.assert_allclose(1.0 - chk.margin, t_closed, atol=1e-7)
            np.testing.assert_allclose(_homothety_by_facets(E, A_cl, W), t_closed, atol=1e-9)
            assert abs(t_closed - 1.0) > 1e-3  # no case at the threshold
            assert chk.ok == (t_closed < 1.0) == (_invariant_by_lp(E, A_cl, W) > 0)
            outcomes.add(chk.ok)
        assert outcomes == {True, False}


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_zonotope_certificate_agrees_with_support_functions_on_random_systems(seed: int) -> None:
    """E = minimal_invariant_set of a random stable system and off-centre W is RPI, in 600 random directions
    (h_E(A' d) + h_W(d) <= h_E(d), closed-form supports) and by the certificate; shrunk by 3 % about its
    centre or shifted by a fifth of its extent it is not, in some sampled direction, and the certificate
    rejects it too. The sampled directions bound the homothety factor from below: never above t."""
    from recede.mpc._robust_design import zonotope_rpi_check
    rng = np.random.default_rng(seed)
    n = 2 + seed % 3
    A_cl = _stable(rng, n, 0.7)
    W = rc.Box(-rng.uniform(0.01, 0.05, n), rng.uniform(0.02, 0.1, n))
    E = rc.sets.minimal_invariant_set(A_cl, W, 1e-2, form="zonotope")
    D = rng.normal(size=(600, n))

    def worst_gap(Z):  # max over D of h_{A_cl Z + W}(d) - h_Z(d), and the homothety factor seen on D
        c1, G1 = _image(Z, A_cl, W)
        h1 = D @ c1 + np.abs(D @ G1).sum(axis=1)
        hZ = D @ Z.center + np.abs(D @ np.asarray(Z.generators)).sum(axis=1)
        lam = np.max((h1 - D @ Z.center) / (hZ - D @ Z.center))
        return float(np.max(h1 - hZ)), float(lam)

    gap, lam = worst_gap(E)
    chk = zonotope_rpi_check("E", E, A_cl, W)
    assert gap <= 1e-9 and chk.ok
    assert lam <= 1.0 - chk.margin + 1e-9
    G = np.asarray(E.generators)
    radius = np.abs(G).sum(axis=1)
    shrunk = rc.sets.Zonotope(E.center, 0.97 * G)
    shifted = rc.sets.Zonotope(E.center + 0.2 * radius * rng.choice([-1.0, 1.0], n), G)
    for bad in (shrunk, shifted):
        gap, lam = worst_gap(bad)
        chk = zonotope_rpi_check("E", bad, A_cl, W)
        assert gap > 1e-6 and not chk.ok
        assert lam <= 1.0 - chk.margin + 1e-9


def test_zonotope_certificate_rejects_sets_that_are_not_invariant() -> None:
    from recede.mpc._robust_design import zonotope_rpi_check
    A_cl, W, E = _zonotope_case()
    G, c = np.asarray(E.generators), np.asarray(E.center)
    shrunk = rc.sets.Zonotope(c, 0.9 * G)  # too small: its image plus W leaves it
    moved = rc.sets.Zonotope(c + 0.5 * G[:, 0] + 0.3 * G[:, 1], G)  # right shape, wrong centre
    bent = G.copy()
    bent[:, -2:] *= 0.5  # the last block is not A_cl times the one before (and the set is too small)
    fewer = rc.sets.Zonotope(c, G[:, :-1])  # one generator dropped
    for bad in (shrunk, moved, rc.sets.Zonotope(c, bent), fewer):
        assert _invariant_by_lp(bad, A_cl, W) < -1e-6  # the LPs agree that it is not invariant
        chk = zonotope_rpi_check("E", bad, A_cl, W)
        assert not chk.ok and chk.margin < -chk.tolerance
        assert _homothety_by_facets(bad, A_cl, W) <= 1.0 - chk.margin + 1e-9
    wrong_w = zonotope_rpi_check("E", E, A_cl, rc.Polytope(np.vstack([np.eye(2), -np.eye(2)]),
                                                           [0.03, 0.1, 0.01, 0.02]))
    assert (wrong_w.ok, wrong_w.margin, wrong_w.name, wrong_w.detail) == (False, -np.inf, "E",
                                                                           "W is not a Box or Zonotope")
    point = rc.sets.Zonotope([0.0, 0.0], np.zeros((2, 0)))  # W = {0}: A_cl E inside E, E off the origin
    chk = zonotope_rpi_check("E", E, A_cl, point)
    assert chk.ok == (_invariant_by_lp(E, A_cl, point) >= 0)


def test_zonotope_certificate_reports_an_infeasible_lp() -> None:
    """A flat E (generators in a line) cannot hold the full-dimensional A_cl E + W: G_E Gamma = G_1 has no
    solution, the LP is infeasible and the check fails with margin -inf."""
    from recede.mpc._robust_design import zonotope_rpi_check
    A_cl, W, _ = _zonotope_case()
    flat = rc.sets.Zonotope([0.0, 0.0], [[1.0, 2.0], [0.0, 0.0]])
    chk = zonotope_rpi_check("E", flat, A_cl, W)
    assert (chk.ok, chk.margin, chk.name) == (False, -np.inf, "E")
    assert chk.detail == "zonotope containment LP over 2 generators: INFEASIBLE"


def test_zonotope_certificate_in_one_dimension() -> None:
    from recede.mpc._robust_design import zonotope_rpi_check
    A_cl, W = np.array([[0.5]]), rc.Box([-0.1], [0.3])
    E = rc.sets.minimal_invariant_set(A_cl, W, 1e-4, form="zonotope")
    E = rc.sets.Zonotope([0.1 / 0.5], E.generators)  # centred at w_c / (1 - a)
    chk = zonotope_rpi_check("E", E, A_cl, W)
    assert chk.ok


def test_tube_certificate_with_an_off_centre_disturbance_and_a_zonotope_error_set() -> None:
    c = case("four")
    W = rc.Box([-0.01, -0.02, -0.015, -0.01], [0.03, 0.02, 0.02, 0.03])
    ctrl = rc.TubeMPC(c.plant, W, c.horizon, **c.kwargs())
    E = ctrl.error_set
    assert isinstance(E, rc.sets.Zonotope)
    A_K = c.plant.A + c.plant.B @ ctrl.K
    G, cE = np.asarray(E.generators), np.asarray(E.center)
    lo, hi = np.asarray(W.lo), np.asarray(W.hi)

    def h_E(d):  # closed-form support of a zonotope
        return float(cE @ d + np.abs(G.T @ d).sum())

    rng = np.random.default_rng(0)
    for d in rng.normal(size=(400, 4)):  # E is RPI: h_E(A_K' d) + h_W(d) <= h_E(d) in every direction tried
        assert h_E(A_K.T @ d) + float(np.maximum(lo * d, hi * d).sum()) <= h_E(d) + 1e-9
    assert ctrl.certificate().ok


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_given_gain_is_used_and_checked(cls: Any) -> None:
    default = _build(cls)
    K = np.array(default.K)
    same = _build(cls, K=K)  # the default (LQR) gain passed explicitly: the same controller
    np.testing.assert_allclose(same.K, K, atol=0)
    c = case("notes", horizon=4)
    np.testing.assert_allclose(same(c.x0), default(c.x0), atol=1e-9)
    assert np.max(np.abs(np.linalg.eigvals(c.plant.A - c.plant.B @ K))) > 1.0  # -K does not stabilise ...
    with pytest.raises(InvalidParameterError, match=r"'K' parameter of " + cls.__name__ + r".*stabilise"):
        _build(cls, K=-K)  # ... and is refused (the convention is u = K x)
    with pytest.raises(DimensionError, match=r"^K of " + cls.__name__ + r" must have shape \(nu, nx\) = \(1, 2\)"):
        _build(cls, K=np.zeros((2, 2)))


# -- the LP checks behind every certificate ------------------------------------------------------------------
def test_inclusion_check_sums_the_supports_of_its_parts() -> None:
    from recede.mpc._robust_design import inclusion_check
    outer = rc.Box([-1.0, -1.0], [1.0, 1.0])
    half = rc.Box([-0.6, -0.6], [0.6, 0.6])
    assert inclusion_check("one", [half], outer).ok
    both = inclusion_check("two", [half, half], outer)  # each fits alone, their sum (|x| <= 1.2) does not
    assert (both.ok, both.name) == (False, "two")
    assert both.margin == pytest.approx(1.0 - 1.2, abs=1e-9)
    mapped = inclusion_check("map", [half, (half, np.array([[0.5, 0.0], [0.0, 0.5]]))], outer)
    assert mapped.ok and mapped.margin == pytest.approx(1.0 - 0.9, abs=1e-9)
    one_row = inclusion_check("row", [half, half], rc.Polytope([[1.0, 0.0]], [1.0]))  # a single row is checked
    assert not one_row.ok
    free = inclusion_check("free", [half], rc.Polytope(np.zeros((0, 2)), np.zeros(0)))
    assert (free.name, free.ok, free.margin, free.detail) == ("free", True, np.inf, "no rows to check")


def test_invariance_check_includes_the_disturbance_and_the_input_set() -> None:
    from recede.mpc._robust_design import invariance_check
    A_cl = np.array([[0.5, 0.0], [0.0, 0.5]])
    S = rc.Box([-1.0, -1.0], [1.0, 1.0])
    assert invariance_check("pi", S, A_cl).ok
    small_w, big_w = rc.Box([-0.4, -0.4], [0.4, 0.4]), rc.Box([-0.6, -0.6], [0.6, 0.6])
    assert invariance_check("rpi", S, A_cl, small_w).ok
    chk = invariance_check("rpi", S, A_cl, big_w)  # 0.5 + 0.6 > 1
    assert (chk.name, chk.ok) == ("rpi", False) and chk.margin == pytest.approx(-0.1, abs=1e-7)
    assert isinstance(chk.detail, str) and chk.detail
    K = np.array([[1.0, 0.0]])
    assert not invariance_check("u", S, A_cl, None, rc.Box([-0.5], [0.5]), K).ok  # K S = [-1, 1] leaves U


def test_an_empty_terminal_set_is_reported_by_name() -> None:
    from recede.mpc._robust_design import invariant_set
    A_cl = np.array([[2.0, 0.0], [0.0, 0.5]])  # unstable: nothing but the origin stays, and W pushes it out
    X = rc.Box([-1.0, -1.0], [1.0, 1.0])
    with pytest.raises(InvalidParameterError, match="The my terminal set of SomeMPC (is empty|excludes)"):
        invariant_set(A_cl, X, rc.Box([-0.1, -0.1], [0.1, 0.1]), "my terminal set", "SomeMPC")


# -- the argument checks of the robust designs, on their own -------------------------------------------------
def test_disturbance_check_measures_the_distance_to_each_face() -> None:
    """The origin's distance to face i is b_i / |a_i| (per row), against the tolerance 1e-9."""
    from recede.mpc._robust_design import check_disturbance
    box = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]

    def W(rows, b):
        return rc.Polytope(np.array(box + rows, dtype=float), np.array([1.0] * 4 + b))

    ok = lambda S, interior=True: check_disturbance(S, 2, "M", interior=interior) is S  # noqa: E731
    # a long normal with a small offset: b = 1e-6 is 1e-10 away, so the origin is not interior
    with pytest.raises(InvalidParameterError, match="'disturbance' set of M must contain the origin in its interior"):
        check_disturbance(W([[1e4, 0.0]], [1e-6]), 2, "M", interior=True)
    assert ok(W([[1e4, 0.0]], [1e-6]), interior=False)  # on the boundary (within 1e-9) is allowed then
    assert ok(W([[1e4, 0.0], [0.0, 1.0]], [1.0, 1e-6]))  # 1e-4 and 1e-6 away: each row by its own norm
    assert ok(W([[0.5, 0.0]], [6e-10]))  # a short normal: 1.2e-9 away
    assert ok(W([[0.0, 0.0]], [1.5e-9]))  # a zero row (0 <= b) is no face
    with pytest.raises(InvalidParameterError, match="'w' set of M must contain the origin \\(w = 0\\)"):
        check_disturbance(W([[2.0, 0.0]], [-1e-3]), 2, "M", "w", interior=False)
    Z = rc.sets.Zonotope([0.0, 0.0], [[0.1, 0.0], [0.05, 0.1]])
    assert check_disturbance(Z, 2, "M", interior=True) is Z  # a Zonotope is checked through its halfspaces


def test_tightened_sets_must_keep_the_origin() -> None:
    from recede.mpc._robust_design import nonempty
    inside = rc.Box([-1.0, -1.0], [1.0, 1.0])
    assert nonempty(inside, "thing", "M") is inside
    assert nonempty(rc.Box([0.0, -1.0], [1.0, 1.0]), "thing", "M") is not None  # the origin on its boundary
    with pytest.raises(InvalidParameterError, match=r"The thing of M excludes the origin \(by 0\.1\)"):
        nonempty(rc.Box([0.1, -1.0], [1.0, 1.0]), "thing", "M")
    with pytest.raises(InvalidParameterError, match="The thing of M is empty"):
        nonempty(rc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [-1.0, -1.0]), "thing", "M")


def test_constraint_sets_from_bounds_and_polytopes() -> None:
    from recede.mpc._robust_design import _constraint_sets
    C = np.array([[1.0, 1.0]])
    sizes = {"u": 1, "du": 1, "y": 1, "x": 2}
    square = rc.Polytope([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], [2.0, 2.0, 3.0, 3.0])
    cons = rc.Constraints(x=square, y=rc.Polytope([[1.0], [-1.0]], [1.5, 1.5]),
                          u=rc.Polytope([[1.0], [-1.0]], [0.5, 0.7])).resolve(sizes, "M")
    X, U = _constraint_sets(cons, C, "M")
    for d, want in (([1, 0], 2.0), ([0, -1], 3.0), ([1, 1], 1.5), ([-1, -1], 1.5)):  # y = x1 + x2 rows mapped
        assert float(X.support(np.array(d, float))) == pytest.approx(want, abs=1e-9)
    assert float(U.support(np.array([1.0]))) == pytest.approx(0.5)  # an LP's optimum: to HiGHS's tolerance
    assert float(U.support(np.array([-1.0]))) == pytest.approx(0.7, abs=SAFETY * HIGHS_FEAS_TOL)
    bare, Ub = _constraint_sets(rc.Constraints(u=(-0.5, 0.5)).resolve(sizes, "M"), C, "M")  # no state rows
    assert bare.n_constraints == 0 and bare.dim == 2
    assert float(Ub.support(np.array([1.0]))) == pytest.approx(0.5)
    with pytest.raises(InvalidParameterError, match=r"The input \(Constraints u=\) constraint set of M must "
                                                    r"contain the origin.*violated by 0\.2"):
        _constraint_sets(rc.Constraints(u=(0.2, 1.0)).resolve(sizes, "M"), C, "M")
    with pytest.raises(InvalidParameterError, match=r"The state/output \(Constraints x=, y=\) constraint set of M"):
        _constraint_sets(rc.Constraints(x=([0.3, -1.0], [1.0, 1.0])).resolve(sizes, "M"), C, "M")
    edge, _ = _constraint_sets(rc.Constraints(x=([0.0, -1.0], [1.0, 1.0])).resolve(sizes, "M"), C, "M")
    assert edge.n_constraints == 4  # the origin on the boundary is allowed


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_polytope_constraints_equal_the_same_bounds(cls: Any) -> None:
    c = case("notes", horizon=4)
    as_poly = rc.Constraints(x=rc.Polytope([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], [5.0] * 4),
                             u=rc.Polytope([[1.0], [-1.0]], [1.0, 1.0]))
    a, b = _build(cls), _build(cls, constraints=as_poly)
    rng = np.random.default_rng(1)
    for x in [c.x0, *(rng.uniform(-2, 2, 2) for _ in range(4))]:
        sa, sb = a.solve(x), b.solve(x)
        assert sa.status is sb.status
        if sa.ok:
            np.testing.assert_allclose(sb.u, sa.u, atol=1e-7)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_horizon_and_model_are_checked(cls: Any) -> None:
    c = case("notes", horizon=4)
    with pytest.raises(InvalidParameterError, match=f"^The 'horizon' parameter of {cls.__name__} must be an int >= 1"):
        _build(cls, horizon=0)
    assert _build(cls, horizon=1).horizon == 1
    with_d = rc.LinearSystem(c.plant.A, c.plant.B, np.eye(2), D=[[0.1], [0.0]], dt=1.0)
    with_v = rc.LinearSystem(c.plant.A, c.plant.B, dt=1.0, Bv=[[0.1], [0.0]])
    for model, got in ((with_d, "max |D| = 0.1, nv = 0"), (with_v, "max |D| = 0, nv = 1")):
        with pytest.raises(InvalidParameterError, match=f"'model' of {cls.__name__} must have no direct feedthrough.*"
                                                         + got.replace("|", r"\|")):
            _build(cls, model=model)


def test_the_interior_is_required_by_the_tube_alone() -> None:
    flat = rc.Box([-0.1, 0.0], [0.1, 0.0])
    with pytest.raises(InvalidParameterError, match="^The 'disturbance' set of TubeMPC must contain the origin in "
                                                    "its interior"):
        _build(rc.TubeMPC, disturbance=flat)


def test_a_law_is_checked_by_its_own_rule() -> None:
    """The stochastic design passes its own disturbance check to resolve_robust (a law is not a set)."""
    c = case("notes", horizon=4)
    law = rc.Gaussian([0.0, 0.0], np.diag([1e-4, 1e-4]))
    assert rc.StochasticMPC(c.plant, law, 4, constraints=c.constraints).horizon == 4
    with pytest.raises(DimensionError, match="'disturbance' distribution of StochasticMPC has dimension 1; "
                                             "the model has nx=2"):
        rc.StochasticMPC(c.plant, rc.Gaussian([0.0], [[1.0]]), 4)
    with pytest.raises(InvalidParameterError, match="Gaussian"):
        rc.StochasticMPC(c.plant, c.W, 4)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_weights_resolve_like_the_lqr_cost(cls: Any) -> None:
    """Weights(y=Qy) acts as Qx = C' Qy C; the default is Weights(x=1, u=1, terminal="lqr")."""
    c = case("notes", horizon=4)
    Cy = np.array([[1.0, 0.5]])
    plant = rc.LinearSystem(c.plant.A, c.plant.B, Cy, dt=1.0)
    by_y = _build(cls, model=plant, weights=rc.Weights(y=[2.0], x=[0.1, 0.1], u=[10.0], terminal="lqr"))
    by_x = _build(cls, model=plant, weights=rc.Weights(x=0.1 * np.eye(2) + 2.0 * Cy.T @ Cy, u=[10.0], terminal="lqr"))
    default = _build(cls, weights=None)
    explicit = _build(cls, weights=rc.Weights(x=[1.0, 1.0], u=[1.0], terminal="lqr"))
    rng = np.random.default_rng(4)
    for x in [c.x0, *(rng.uniform(-2, 2, 2) for _ in range(3))]:
        a, b = by_y.solve(x), by_x.solve(x)
        assert a.status is b.status
        if a.ok:
            np.testing.assert_allclose(a.u, b.u, atol=1e-7)
            assert a.cost == pytest.approx(b.cost, rel=1e-7, abs=1e-9)
        d, e = default.solve(x), explicit.solve(x)
        if d.ok:
            np.testing.assert_allclose(d.u, e.u, atol=1e-9)
    for weights, match in ((rc.Weights(x=[1, 1, 1], u=1), r"^Weights\.x must be nx=2x2"),
                           (rc.Weights(x=[1, 1], u=[1, 1]), r"^Weights\.u must be nu=1x1"),
                           (rc.Weights(x=[1, 1], y=[1, 1], u=1), r"^Weights\.y must be ny=1x1")):
        with pytest.raises(DimensionError, match=match):
            _build(cls, model=plant, weights=weights)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_constraint_errors_name_the_controller(cls: Any) -> None:
    name = cls.__name__
    with pytest.raises(DimensionError, match=f"Constraints.x is a Box of dimension 3 but {name} has nx=2"):
        _build(cls, constraints=rc.Constraints(x=rc.Box([-1, -1, -1], [1, 1, 1]), u=(-1, 1)))
    with pytest.raises(InvalidParameterError, match=rf"The input \(Constraints u=\) constraint set of {name} must"):
        _build(cls, constraints=rc.Constraints(x=(-5, 5), u=(0.2, 1.0)))
    free = _build(cls, constraints=None)  # no constraints at all: nothing to tighten
    assert free.solve(np.array([1.0, 0.0])).ok


def test_solution_fields_of_a_robust_controller() -> None:
    c = case("notes")
    sol = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs()).solve(c.x0)
    assert isinstance(sol.solve_time, float) and sol.solve_time > 0.0
    assert isinstance(sol.active_set, tuple) and sol.slack == 0.0
    assert isinstance(sol.message, str) and sol.message


def test_check_details_say_what_was_checked() -> None:
    from recede.mpc._robust_design import inclusion_check, zonotope_rpi_check
    half, outer = rc.Box([-0.6, -0.6], [0.6, 0.6]), rc.Box([-1.0, -1.0], [1.0, 1.0])
    assert inclusion_check("i", [half, half], outer).detail == "support of a sum of 2 set(s) against 4 rows"
    A_cl, W, E = _zonotope_case()  # minimal_invariant_set's zonotope: certified by its generator structure
    detail = zonotope_rpi_check("E", E, A_cl, W).detail
    assert detail.startswith(f"zonotope containment by E's generator structure, {E.n_generators} generators, "
                             "residual ")
    skewed = rc.sets.Zonotope(E.center, E.generators @ np.diag(np.linspace(1.0, 1.2, E.n_generators)))
    detail = zonotope_rpi_check("E", skewed, A_cl, W).detail  # no such structure: the LP
    assert detail.startswith(f"zonotope containment LP, {E.n_generators} generators, residual ")
    c = case("notes")
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    object.__setattr__(ctrl, "error_set", ctrl.error_set * 0.5)
    assert repr(ctrl.certificate()).startswith("RobustCertificate(TubeMPC: FAILED, worst margin ")


def test_terminal_matrix_adds_to_the_stage_weight_of_the_last_state() -> None:
    """With Weights(terminal=P) the tube's cost is sum x' Q x + u' R u + x_N' (Q + P) x_N on its nominal plan."""
    c = case("notes")
    P = np.array([[3.0, 0.5], [0.5, 2.0]])
    ctrl = rc.TubeMPC(c.plant, c.W, c.horizon, weights=rc.Weights(x=[1.0, 1.0], u=[10.0], terminal=P),
                      constraints=c.constraints)
    for x in (c.x0, np.array([1.0, -0.5])):
        sol = ctrl.solve(x)
        X, U = sol.X, sol.U
        J = sum(X[k] @ X[k] + 10.0 * U[k] @ U[k] for k in range(c.horizon)) + X[-1] @ (np.eye(2) + P) @ X[-1]
        assert sol.cost == pytest.approx(J, rel=1e-9)
    with pytest.raises(DimensionError, match=r"^Weights\.terminal must be nx=2x2"):
        rc.TubeMPC(c.plant, c.W, c.horizon, weights=rc.Weights(x=[1, 1], u=[1], terminal=np.eye(3)),
                   constraints=c.constraints)
    lo, hi = ctrl.bounds["u"]
    assert (lo.tolist(), hi.tolist()) == ([-1.0], [1.0])
