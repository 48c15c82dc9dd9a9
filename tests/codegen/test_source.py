"""What code generation reads of a controller: the kind of code follows what export() holds, not the class."""

import dataclasses

import numpy as np
import pytest

import recede as rc
from recede.codegen._source import read_source
from recede.errors import InvalidParameterError

from controllers.examples import explicit_mpc, linear_mpc, offset_free_mpc, partial_enumeration_mpc, robust

REFUSED = "must be a LinearMPC, an OffsetFreeMPC, an ExplicitMPC, or a controller whose step is one QP in theta = x"


class Foreign:
    """Not a recede controller: an object offering the protocol's export() of a QP step of its own."""

    def __init__(self, inner, **extra):
        self.inner, self._extra = inner, extra
        self.nx, self.nu, self.ny, self.nv = inner.nx, inner.nu, inner.ny, inner.nv

    def export(self):
        exported = self.inner.export()
        return dataclasses.replace(exported, extra={**exported.extra, "controller": self, **self._extra})


def test_each_kind_from_the_export():
    mpc = linear_mpc()
    qp = read_source(mpc, "generate_c")
    assert qp.kind == "qp" and qp.qp_owner is mpc and qp.control_horizon == mpc.control_horizon
    assert qp.soft is False and qp.export.qp is mpc.qp
    soft = read_source(rc.LinearMPC(mpc.model, 4, weights=rc.Weights(y=1.0, u=0.1),
                                    constraints=rc.Constraints(y=(-1, 1), soft={"y": 1e3})), "generate_c")
    assert soft.soft and soft.extra["slack"] == soft.export.qp.n_variables - 1
    observed = offset_free_mpc()
    src = read_source(observed, "generate_c")
    assert src.kind == "observer" and src.qp_owner is observed.mpc and src.extra["kalman_gain"] is observed.observer.M
    law = explicit_mpc()
    src = read_source(law, "generate_c")
    assert src.kind == "explicit" and src.extra["regions"] is law.regions
    # the same export on a foreign object is read the same way: no class is tested
    assert read_source(Foreign(mpc), "generate_c").kind == "qp"


@pytest.mark.parametrize("make", [
    lambda: object(),
    lambda: "not a controller",
    partial_enumeration_mpc,  # exports the QP of the LinearMPC inside it, whose step it is not
    lambda: _no_export(),
], ids=["object", "str", "PartialEnumerationMPC", "export raises"])
def test_refused_with_todays_message(make):
    with pytest.raises(InvalidParameterError, match=REFUSED):
        read_source(make(), "generate_c")


def _no_export():
    class NoQP(rc.LinearMPC):
        __slots__ = ()

        def export(self):
            raise InvalidParameterError("NoQP has no parametric QP to export.")

    return NoQP(linear_mpc().model, 3, weights=rc.Weights(y=1.0, u=0.1))


def test_a_move_law_other_than_the_first_planned_input_is_refused():
    mpc = linear_mpc()
    exported = mpc.export()
    nu, nz = mpc.nu, exported.qp.n_variables
    S = np.zeros((nu, nz))
    S[np.arange(nu), exported.u_index[0]] = 1.0
    first = type("Move", (), {"S": S, "T": np.zeros((nu, exported.qp.n_parameters)), "c": np.zeros(nu)})()
    assert read_source(Foreign(mpc, move=first), "generate_c").kind == "qp"
    shifted = type("Move", (), {"S": S, "T": first.T, "c": np.ones(nu)})()
    with pytest.raises(InvalidParameterError, match=REFUSED):
        read_source(Foreign(mpc, move=shifted), "generate_c")


def test_a_sparse_qp_gets_the_condensed_message():
    with pytest.raises(InvalidParameterError, match="formulation='condensed'; got formulation='sparse'"):
        read_source(linear_mpc(formulation="sparse"), "compile")
