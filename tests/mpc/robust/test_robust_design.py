"""Bad input to the robust controllers: each a clear error naming the set or argument."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.robust_cases import case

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
    from recede.mpc.robust._design import CERTIFICATE_RTOL, inclusion_check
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
