"""What code generation reads of a controller: its exported problem and the protocol, never its class.

A controller is generated from ``controller.export()`` (``recede._controller.Export``). What the export holds
decides the code:

- ``extra["regions"]`` (an explicit law's regions, first-move laws over theta): the region table and a search
  tree (``kind="explicit"``);
- ``extra["observer"]`` with ``extra["kalman_gain"]``, for a controller that ``measures_outputs``: a
  steady-state Kalman filter on the measurements, then the QP at the estimate (``kind="observer"``);
- otherwise the QP itself, when it is the controller's own step (``extra["controller"]`` is the controller)
  and its move is the first planned input ``z[u_index[0]]`` (``kind="qp"``); this needs what the export of a
  LinearMPC carries besides the QP (``extra["parameters"]``, the map to theta with its checks;
  ``extra["prediction"]``; ``extra["control_horizon"]``; ``extra["slack"]``, the slack's index in z or None);
- or a QP in ``theta = x`` alone (no reference, previous input or measured disturbance in theta) whose move is
  ``extra["move"]``, ``u = S z + T theta + c`` at the QP solution z (``kind="move"``: the tube, tightening,
  robust and disturbance-feedback controllers; a fallback replays the last plan as ``extra["fallback"]`` says),
  for a controller that ``measures_outputs`` with the Luenberger observer ``extra["observer"] = {"L", "x_hat0"}``
  before it, at its estimate (the output-feedback tube MPC); such a QP's Hessian may be only positive
  semidefinite (a disturbance-feedback MPC's gains and multipliers carry no cost) when the move is unique on its
  solution set, and is then solved by proximal-point iterations (``_generate.qp_data``, ``_prox_c``);
- or such a QP in ``theta = (x, z_0, tau)`` with a nominal state z_0 and error age the step carries
  (``extra["nominal"]``, ``extra["tightening"]``: the stochastic MPC; ``kind="nominal"``).

Each needs a condensed problem. Anything else is refused with the message below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._controller import Export
from .._validate import describe
from ..errors import InvalidParameterError, RecedeError

__all__ = ["Source", "read_source"]

_NEEDS = ("controller", "parameters", "prediction", "control_horizon", "slack")


@dataclass(frozen=True, eq=False)
class Source:
    """A controller as code generation reads it.

    ``kind`` is ``"qp"``, ``"observer"``, ``"move"``, ``"nominal"`` or ``"explicit"``; ``export`` the controller's
    exported problem;
    ``qp_owner`` the controller whose QP the export is (``extra["controller"]``: the given one, or the one
    inside it), whose sizes, failure policy, costs and constraints the generated step has.
    """

    kind: str
    controller: Any
    export: Export
    qp_owner: Any

    @property
    def extra(self) -> Any:
        """The export's ``extra`` mapping."""
        return self.export.extra

    @property
    def soft(self) -> bool:
        """True when the QP's last variable is the soft-constraint slack."""
        return self.export.extra.get("slack") is not None

    @property
    def predictor(self) -> Any:
        """The Luenberger observer ``{"L", "x_hat0"}`` before a move map's QP, or None."""
        return self.export.extra.get("observer") if self.kind == "move" else None

    @property
    def control_horizon(self) -> int:
        """The number of free moves Nu (the horizon when the export does not block moves)."""
        return int(self.export.extra.get("control_horizon", self.export.horizon))


#: What the refusal lists: the controllers whose exports code generation reads.
ACCEPTED = ("a LinearMPC, an OffsetFreeMPC, an ExplicitMPC, or a controller whose step is one QP in theta = x "
            "mapped to the move by its export's extra['move'] (TubeMPC, ConstraintTighteningMPC, RobustMPC, "
            "OutputFeedbackTubeMPC, DisturbanceFeedbackMPC; StochasticMPC, with its nominal state)")


def _refuse(controller: Any, owner: str) -> InvalidParameterError:
    return InvalidParameterError(
        f"The 'controller' parameter of {owner} must be {ACCEPTED}; got {describe(controller)}.")


def _exported(controller: Any) -> Export | None:
    """``controller.export()``, or None when it has none (or refuses to give one)."""
    export = getattr(controller, "export", None)
    if not callable(export):
        return None
    try:
        value = export()
    except RecedeError:
        return None
    return value if isinstance(value, Export) else None


def _moves_first_plan_row(export: Export) -> bool:
    """True when the step's move is ``z[u_index[0]]`` (no ``extra["move"]``, or one that says just that)."""
    move = export.extra.get("move")
    if move is None:
        return True
    S = move.S.toarray() if hasattr(move.S, "toarray") else np.asarray(move.S, dtype=np.float64)
    first = np.asarray(export.u_index)[0]
    pick = np.zeros((first.shape[0], export.qp.n_variables))
    pick[np.arange(first.shape[0]), first] = 1.0
    return bool(S.shape == pick.shape and np.array_equal(S, pick) and not np.any(move.T) and not np.any(move.c))


def _moves_from_state(export: Export, controller: Any) -> bool:
    """True when the step is the QP at ``theta = x`` alone with the move ``extra["move"]`` (a state-feedback
    step: no reference, previous input or measured disturbance in theta, no observer before the QP)."""
    lay, extra = export.layout, export.extra
    move = extra.get("move")
    if move is None or ("observer" in extra) != bool(getattr(controller, "measures_outputs", False)):
        return False
    if "observer" in extra and not _is_predictor(extra["observer"], export):
        return False
    nx = int(getattr(controller, "nx", -1))
    if lay.r is not None or lay.u_prev is not None or lay.v is not None or lay.size != nx \
            or (lay.x.start, lay.x.stop) != (0, nx) or export.input_delay:
        return False
    nu, nz = export.u_index.shape[1], export.qp.n_variables
    shapes = (np.shape(move.S), np.shape(move.T), np.shape(move.c))
    return shapes == ((nu, nz), (nu, nx), (nu,))


def _moves_from_nominal(export: Export, controller: Any) -> bool:
    """True when the step is the QP at ``theta = (x, z_0, tau)`` with the move ``extra["move"]``, z_0 a nominal
    state the step carries (``extra["nominal"]``: ``"indirect"``, or ``"reset"`` to try ``z_0 = x`` first) and
    tau row ``min(age, ages)`` of ``extra["tightening"]`` (a stochastic MPC's)."""
    lay, extra = export.layout, export.extra
    move, table = extra.get("move"), extra.get("tightening")
    if move is None or extra.get("nominal") not in ("indirect", "reset") or getattr(table, "ndim", 0) != 2 \
            or getattr(controller, "measures_outputs", False) or "observer" in extra:
        return False
    nx = int(getattr(controller, "nx", -1))
    nth, n_tau = export.qp.n_parameters, int(getattr(table, "shape", (0, -1))[1])
    if lay.r is not None or lay.u_prev is not None or lay.v is not None or (lay.x.start, lay.x.stop) != (0, nx) \
            or lay.size != nth or nth != 2 * nx + n_tau or export.input_delay:
        return False
    nu, nz = export.u_index.shape[1], export.qp.n_variables
    return (np.shape(move.S), np.shape(move.T), np.shape(move.c)) == ((nu, nz), (nu, nth), (nu,))


def _is_predictor(observer: Any, export: Export) -> bool:
    """True for a Luenberger observer ``{"L": (nx, ny), "x_hat0": (nx,)}`` on the export's model (an output-feedback
    tube MPC's: ``x_hat+ = A x_hat + B u + L (y - C x_hat)``, with D = 0)."""
    model = export.model
    if not isinstance(observer, dict) or set(observer) != {"L", "x_hat0"} or np.any(model.D):
        return False
    return bool(np.shape(observer["L"]) == (model.nx, model.ny) and np.shape(observer["x_hat0"]) == (model.nx,))


def read_source(controller: Any, owner: str) -> Source:
    """The controller as code generation reads it; InvalidParameterError for one it cannot generate."""
    export = _exported(controller)
    if export is None:
        raise _refuse(controller, owner)
    extra = export.extra
    if "regions" in extra:
        kind = "explicit"
    elif "observer" in extra and "kalman_gain" in extra and getattr(controller, "measures_outputs", False):
        kind = "observer"
    elif extra.get("controller") is controller:
        kind = "qp"
    else:
        raise _refuse(controller, owner)
    if not all(name in extra for name in _NEEDS) or not _moves_first_plan_row(export):
        if kind == "qp" and _moves_from_state(export, controller):
            kind = "move"
        elif kind == "qp" and _moves_from_nominal(export, controller):
            kind = "nominal"
        else:
            raise _refuse(controller, owner)
    if export.formulation != "condensed":
        raise InvalidParameterError(
            f"{owner} needs a LinearMPC with formulation='condensed'; got formulation="
            f"{export.formulation!r}. Use controller.replace(formulation='condensed').")
    return Source(kind, controller, export, extra["controller"])
