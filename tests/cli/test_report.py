"""The report's design analysis decides where to break the loop from the controller's export, not its class."""

import numpy as np
import pytest

import recede as rc
from recede.cli._report import _analysis, _loop_break


def _plant():
    return rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], [[1.0, 0.0]], dt=1.0)


def _controllers():
    p = _plant()
    w = rc.Weights(y=1.0, u=0.1, du=0.1)
    box = rc.Constraints(u=(-1.0, 1.0))
    return {
        "linear": (rc.LinearMPC(p, 5, weights=w, constraints=box), "input"),
        "offset_free": (rc.OffsetFreeMPC(p, 5, weights=w, constraints=box), "output"),
        "integral": (rc.IntegralMPC(p, 5, weights=rc.Weights(y=1.0, u=0.1), integral_weight=1.0), "output"),
        "lp": (rc.LPMPC(p, 5, weights=rc.Weights(y=1.0, u=0.1), constraints=box), None),  # no quadratic cost
        "tube": (rc.TubeMPC(p, rc.Box([-0.05, -0.05], [0.05, 0.05]), 5, weights=rc.Weights(x=1.0, u=1.0),
                            constraints=rc.Constraints(u=(-1.0, 1.0), x=([-10, -5], [10, 5]))), None),
    }


@pytest.mark.parametrize("name", ["linear", "offset_free", "integral", "lp", "tube"])
def test_the_loop_breaks_where_the_export_says(name):
    ctrl, expected = _controllers()[name]
    assert _loop_break(ctrl) == expected


def test_an_offset_free_controller_is_analysed_at_the_output_and_an_lp_one_not_at_all():
    ctrls, plant = _controllers(), _plant()
    html = _analysis(ctrls["offset_free"][0], plant)
    assert "peak |S| at the output" in html and "largest |closed-loop pole|" in html
    poles = rc.mpc.closed_loop_poles(ctrls["offset_free"][0], plant)
    assert f"{float(np.abs(poles).max()):.6g}" in html
    assert _analysis(ctrls["lp"][0], plant) == ""  # no quadratic cost, no certificate: no section
    assert "robust certificate (LP checks)" in _analysis(ctrls["tube"][0], plant)
