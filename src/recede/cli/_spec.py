"""Read a TOML simulation spec into a plant, controllers and simulation settings.

Every problem raises :class:`recede.errors.SpecError` whose message starts with the key path
(``controller.weights.y``), then says what was expected and what was given.
"""

from __future__ import annotations

import difflib
import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import describe
from ..errors import RecedeError, SpecError
from ..examples import EXAMPLES
from ..estimation import input_disturbance_model, output_disturbance_model
from ..control import MRAC, L1AdaptiveController, StateFeedbackMRAC, match_controller
from ..mpc import (LPMPC, Constraints, ConstraintTighteningMPC, DisturbanceFeedbackMPC, IntegralMPC, LinearMPC,
                   NormWeights, OffsetFreeMPC, OutputFeedbackTubeMPC, PWACost, RobustMPC, TubeMPC, Weights,
                   scaled_mpc)
from ..sets import Box, Polytope
from ..sim import SampledController, SetSampler
from ..systems import LinearSystem

__all__ = ["Spec", "ControllerSpec", "build_spec"]

FloatArray = NDArray[np.float64]

_TOP = ("title", "description", "plant", "controller", "controllers", "simulation")
_PLANT = ("example", "options", "A", "B", "C", "D", "dt", "continuous", "num", "den", "names", "units")
_CONTROLLER = ("name", "type", "horizon", "control_horizon", "weights", "constraints", "soft",
               "formulation", "solver", "norm", "on_failure", "actuator_limits", "u_ref", "disturbance",
               "measured", "integral_weight", "observer", "K", "epsilon", "noise", "match_gain", "scaling", "costs")
_ROBUST = ("TubeMPC", "RobustMPC", "ConstraintTighteningMPC", "DisturbanceFeedbackMPC", "OutputFeedbackTubeMPC")
# Continuous-time adaptive designs, run by SampledController at the plant's dt; their keys are the
# constructor's keyword arguments (plus the sampler's substeps and theta0).
_SAMPLED: dict[str, Any] = {"MRAC": MRAC, "StateFeedbackMRAC": StateFeedbackMRAC,
                            "L1AdaptiveController": L1AdaptiveController}
_TYPES = ("LinearMPC", "LPMPC", "OffsetFreeMPC", "IntegralMPC", *_ROBUST, *_SAMPLED)
_ONLY_FOR: dict[str, tuple[str, ...]] = {
    "formulation": ("LinearMPC",), "solver": ("LinearMPC", "DisturbanceFeedbackMPC"), "norm": ("LPMPC",),
    "disturbance": ("OffsetFreeMPC", *_ROBUST), "measured": ("OffsetFreeMPC", "IntegralMPC"),
    "integral_weight": ("IntegralMPC",), "observer": ("IntegralMPC",), "K": _ROBUST,
    "epsilon": ("TubeMPC", "OutputFeedbackTubeMPC"), "noise": ("OutputFeedbackTubeMPC",),
    "control_horizon": ("LinearMPC", "LPMPC", "OffsetFreeMPC", "IntegralMPC"),
    "u_ref": ("LinearMPC", "LPMPC", "OffsetFreeMPC", "IntegralMPC"), "match_gain": ("LinearMPC",),
    "scaling": ("LinearMPC",), "costs": ("LPMPC",)}
_SET = ("box", "lo", "hi", "A", "b")
_WEIGHTS = ("y", "x", "u", "du", "terminal")
_BOUNDED = ("u", "du", "y", "x")
_SOFT = ("y", "x")
_SIMULATION = ("steps", "x0", "u0", "r", "preview", "disturbance", "mismatch")
_DISTURBANCE = ("input", "state", "time", "set", "mode", "seed")
_MISMATCH = ("input_gain",)
_SINE = ("kind", "amplitude", "omega", "phase", "offset")
_STEP = ("kind", "before", "after", "time")
_CHANNELS = ("x", "u", "y")
_INF = {"inf": math.inf, "+inf": math.inf, "infinity": math.inf, "-inf": -math.inf,
        "-infinity": -math.inf}


@dataclass(frozen=True, slots=True)
class ControllerSpec:
    """One controller of a spec: the built controller and its actuator saturation."""

    controller: Any  # LinearMPC, LPMPC, OffsetFreeMPC or IntegralMPC (the last two take y, not x, in solve)
    actuator_limits: tuple[FloatArray, FloatArray] | None = None


@dataclass(frozen=True, slots=True)
class Spec:
    """A validated spec, ready to simulate."""

    title: str
    description: str
    plant: LinearSystem
    controllers: dict[str, ControllerSpec]
    steps: int
    x0: FloatArray
    u0: FloatArray | None
    r: Any
    preview: bool
    units: dict[str, tuple[str | None, ...]] = field(default_factory=dict)
    w: Any = None  # unmeasured process disturbance for simulate's w: (steps, nx), or a function (t, x)
    model: LinearSystem | None = None  # the controllers' model when the simulated plant differs from it


def _fail(path: str, expected: str, value: Any) -> SpecError:
    return SpecError(f"{path}: expected {expected}; got {describe(value)}.")


def _table(value: Any, path: str, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(path, "a table", value)
    for key in value:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            where = f"{path}.{key}" if path else key
            raise SpecError(f"{where}: unknown key {key!r}.{hint} Allowed keys: "
                            f"{', '.join(allowed)}.")
    return dict(value)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _required(table: Mapping[str, Any], key: str, path: str, expected: str) -> Any:
    if key not in table:
        raise SpecError(f"{_join(path, key)}: missing required key; expected {expected}.")
    return table[key]


def _number(value: Any, path: str, *, allow_inf: bool = False) -> float:
    if isinstance(value, str) and allow_inf and value.strip().lower() in _INF:
        return _INF[value.strip().lower()]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(path, "a number" + (" (or 'inf' / '-inf')" if allow_inf else ""), value)
    number = float(value)
    if math.isnan(number) or (math.isinf(number) and not allow_inf):
        raise _fail(path, "a finite number", value)
    return number


def _int(value: Any, path: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise _fail(path, f"an integer >= {minimum}", value)
    return value


def _text(value: Any, path: str, choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(value, str):
        raise _fail(path, "a string", value)
    if choices is not None and value not in choices:
        close = difflib.get_close_matches(value, choices, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise SpecError(f"{path}: expected one of {', '.join(map(repr, choices))}; "
                        f"got {value!r}.{hint}")
    return value


def _vector(value: Any, path: str, size: int | None, *, allow_inf: bool = False,
            what: str = "entries") -> FloatArray:
    if not isinstance(value, list):
        raise _fail(path, f"a list of {size if size is not None else 'n'} numbers", value)
    if size is not None and len(value) != size:
        raise _fail(path, f"a list of {size} numbers ({what})", value)
    return np.array([_number(item, f"{path}[{i}]", allow_inf=allow_inf)
                     for i, item in enumerate(value)], dtype=np.float64)


def _matrix(value: Any, path: str, rows: int | None = None, cols: int | None = None) -> FloatArray:
    shape = f"{rows if rows is not None else 'n'}x{cols if cols is not None else 'm'}"
    if not isinstance(value, list) or not value or not all(isinstance(row, list) for row in value):
        raise _fail(path, f"a {shape} matrix (a list of rows)", value)
    width = len(value[0])
    if any(len(row) != width for row in value):
        raise _fail(path, "a matrix with rows of equal length", value)
    if (rows is not None and len(value) != rows) or (cols is not None and width != cols):
        raise SpecError(f"{path}: expected a {shape} matrix; got {len(value)}x{width}.")
    return np.array([[_number(item, f"{path}[{i}][{j}]") for j, item in enumerate(row)]
                     for i, row in enumerate(value)], dtype=np.float64)


def _weight(value: Any, path: str, size: int, label: str) -> Any:
    if isinstance(value, list) and value and isinstance(value[0], list):
        return _matrix(value, path, size, size)
    if isinstance(value, list):
        if len(value) != size:
            raise _fail(path, f"a number, a list of {label}={size} numbers (the diagonal) or a "
                        f"{size}x{size} matrix", value)
        return _vector(value, path, size)
    return _number(value, path)


def _pwa_costs(value: Any, path: str, sizes: Mapping[str, int]) -> dict[str, PWACost]:
    """``{term = { F = [[...]], g = [...] }}``: LPMPC's convex PWA costs ``max_j (F_j e + g_j)`` per term."""
    costs = {}
    for key, item in _table(value, path, _WEIGHTS).items():
        where = f"{path}.{key}"
        entry = _table(item, where, ("F", "g"))
        F = _matrix(_required(entry, "F", where, f"a matrix with {sizes[key]} columns (one row per affine piece)"),
                    f"{where}.F", None, sizes[key])
        g = _vector(entry["g"], f"{where}.g", F.shape[0], what="one per row of F") if "g" in entry else None
        costs[key] = PWACost(F, g)
    return costs


def _bounds(value: Any, path: str, size: int, label: str) -> tuple[Any, Any]:
    if not isinstance(value, list):
        magnitude = _number(value, path, allow_inf=True)
        if magnitude < 0:
            raise _fail(path, "a magnitude c >= 0 (meaning -c..c) or a pair [lo, hi]", value)
        return (-magnitude, magnitude)
    if len(value) != 2:
        raise _fail(path, f"a pair [lo, hi], each a number or a list of {label}={size} numbers",
                    value)
    sides = []
    for side, item in zip(("lo", "hi"), value, strict=True):
        where = f"{path}[{0 if side == 'lo' else 1}]"
        sides.append(_vector(item, where, size, allow_inf=True, what=f"{label}={size}")
                     if isinstance(item, list) else _number(item, where, allow_inf=True))
    lo, hi = (np.broadcast_to(np.asarray(s, dtype=np.float64), (size,)) for s in sides)
    if np.any(lo > hi):
        raise SpecError(f"{path}: expected lo <= hi; got lo={lo.tolist()} and hi={hi.tolist()}.")
    return (sides[0], sides[1])


def _names(value: Any, path: str, sizes: Mapping[str, int]) -> dict[str, tuple[str | None, ...]]:
    table = _table(value, path, _CHANNELS)
    result: dict[str, tuple[str | None, ...]] = {}
    for key, items in table.items():
        where = f"{path}.{key}"
        if not isinstance(items, list) or len(items) != sizes[key] or not all(
                isinstance(item, str) for item in items):
            raise _fail(where, f"a list of n{key}={sizes[key]} strings", items)
        result[key] = tuple(items)
    return result


def _plant(value: Any) -> tuple[LinearSystem, dict[str, tuple[str | None, ...]], Any]:
    table = _table(value, "plant", _PLANT)
    forms = [form for form, keys in (("example", ("example",)), ("matrices", ("A", "B")),
                                     ("transfer function", ("num", "den"))) if any(k in table for k in keys)]
    if len(forms) != 1:
        raise SpecError("plant: expected exactly one of 'example = \"<name>\"', matrices 'A', 'B' "
                        f"(+ 'C', 'D', 'dt'), or 'num', 'den' (+ 'dt'); got {forms or 'none'}.")
    units: dict[str, tuple[str | None, ...]] = {}
    try:
        if forms[0] == "example":
            extra = set(table) - {"example", "options"}
            if extra:
                raise SpecError(f"plant.{sorted(extra)[0]}: not allowed with plant.example (the "
                                "example fixes the plant).")
            build_example = EXAMPLES[_text(table["example"], "plant.example", tuple(EXAMPLES))]
            options = _table(table.get("options", {}), "plant.options", tuple(
                name for name in inspect.signature(build_example).parameters))
            example = build_example(**{key: _keyword_value(item, f"plant.options.{key}")
                                       for key, item in options.items()})
            return example.plant, dict(example.units), example
        dt = _number(_required(table, "dt", "plant", "the sample time in seconds (> 0)"), "plant.dt")
        if "options" in table:
            raise SpecError("plant.options: only with plant.example (keyword arguments of the example).")
        if forms[0] == "matrices":
            A = _matrix(table["A"], "plant.A")
            nx = A.shape[0]
            A = _matrix(table["A"], "plant.A", nx, nx)
            B = _matrix(_required(table, "B", "plant", "an nx x nu matrix"), "plant.B", nx)
            C = _matrix(table["C"], "plant.C", None, nx) if "C" in table else None
            ny = nx if C is None else C.shape[0]
            D = _matrix(table["D"], "plant.D", ny, B.shape[1]) if "D" in table else None
            continuous = table.get("continuous", False)
            if not isinstance(continuous, bool):
                raise _fail("plant.continuous", "true or false", continuous)
            sizes = {"x": nx, "u": B.shape[1], "y": ny}
            names = _names(table.get("names", {}), "plant.names", sizes)
            build = LinearSystem.from_continuous if continuous else LinearSystem
            plant = build(A, B, C, D, dt=dt, names=names)
        else:
            extra = {"A", "B", "C", "D", "continuous"} & set(table)
            if extra:
                raise SpecError(f"plant.{sorted(extra)[0]}: not allowed with plant.num/den.")
            num = _vector(_required(table, "num", "plant", "a list of numbers"), "plant.num", None)
            den = _vector(_required(table, "den", "plant", "a list of numbers"), "plant.den", None)
            names = _names(table.get("names", {}), "plant.names", {"x": len(den) - 1, "u": 1, "y": 1})
            plant = LinearSystem.from_transfer_function(num, den, dt, names=names)
        if "units" in table:
            units = _names(table["units"], "plant.units", {"x": plant.nx, "u": plant.nu, "y": plant.ny})
    except SpecError:
        raise
    except RecedeError as exc:
        raise SpecError(f"plant: {exc}") from exc
    return plant, units, None


def _saturation(lo: Any, hi: Any, nu: int) -> tuple[FloatArray, FloatArray]:
    """Actuator limits as two length-nu arrays (scalars broadcast)."""
    return (np.broadcast_to(np.asarray(lo, dtype=np.float64), (nu,)).copy(),
            np.broadcast_to(np.asarray(hi, dtype=np.float64), (nu,)).copy())


def _keyword_value(value: Any, path: str) -> Any:
    """A TOML value as a constructor argument: floats (or "inf") and lists of numbers become floats and arrays."""
    if isinstance(value, (bool, int)) or (isinstance(value, str) and value.lower() not in _INF):
        return value  # TOML integers stay integers (steps, seeds, horizons)
    if isinstance(value, list):
        try:
            return np.array([_keyword_value(item, f"{path}[{i}]") for i, item in enumerate(value)],
                            dtype=np.float64)
        except (TypeError, ValueError):
            raise _fail(path, "a number or a (nested) list of numbers", value) from None
    return _number(value, path, allow_inf=True)


def _sampled_controller(table: Mapping[str, Any], path: str, plant: LinearSystem, kind: str) -> ControllerSpec:
    """A continuous-time adaptive design sampled at the plant's dt (SampledController)."""
    design = _SAMPLED[kind]
    names = [p.name for p in inspect.signature(design.__init__).parameters.values() if p.name != "self"]
    allowed = ("name", "type", "substeps", "theta0", "actuator_limits", *names)
    _table(table, path, allowed)
    sampler = {key: _keyword_value(table[key], f"{path}.{key}") for key in ("substeps", "theta0") if key in table}
    if "substeps" in sampler:
        sampler["substeps"] = _int(table["substeps"], f"{path}.substeps", 1)
    arguments = {key: _keyword_value(item, f"{path}.{key}") for key, item in table.items()
                 if key in names}
    missing = [p.name for p in inspect.signature(design.__init__).parameters.values()
               if p.name != "self" and p.default is inspect.Parameter.empty and p.name not in arguments]
    if missing:
        raise SpecError(f"{path}.{missing[0]}: missing; a {kind} needs {', '.join(missing)}.")
    saturation = None
    if "actuator_limits" in table:
        lo, hi = _bounds(table["actuator_limits"], f"{path}.actuator_limits", plant.nu, "nu")
        saturation = _saturation(lo, hi, plant.nu)
    try:
        controller = SampledController(design(**arguments), plant.dt, **sampler)
    except RecedeError as exc:
        raise SpecError(f"{path}: {exc}") from exc
    if controller.nx != plant.nx or plant.nu != 1 or plant.ny != 1:
        raise SpecError(f"{path}: a {kind} drives one input from the full state and follows one output; the "
                        f"plant has nx={plant.nx} (the design {controller.nx}), nu={plant.nu}, ny={plant.ny}.")
    return ControllerSpec(controller, saturation)


def _controller(value: Any, path: str, plant: LinearSystem) -> ControllerSpec:
    if isinstance(value, Mapping) and value.get("type") in _SAMPLED:
        return _sampled_controller(value, path, plant, str(value["type"]))
    table = _table(value, path, _CONTROLLER)
    kind = _text(table.get("type", "LinearMPC"), f"{path}.type", _TYPES)
    for key, owners in _ONLY_FOR.items():
        if key in table and kind not in owners:
            raise SpecError(f"{path}.{key}: only a {' or '.join(owners)} takes '{key}'; this controller is a "
                            f"{kind}.")
    horizon = _int(_required(table, "horizon", path, "an integer >= 1"), f"{path}.horizon", 1)
    options: dict[str, Any] = {}
    if "control_horizon" in table:
        options["control_horizon"] = _int(table["control_horizon"], f"{path}.control_horizon", 1)
    for key, choices in (("formulation", ("auto", "condensed", "sparse")), ("solver", ("daqp", "osqp")),
                         ("on_failure", ("raise", "fallback"))):
        if key in table:
            options[key] = _text(table[key], f"{path}.{key}", choices)
    sizes = {"y": plant.ny, "x": plant.nx, "u": plant.nu, "du": plant.nu}
    weights = _table(table.get("weights", {}), f"{path}.weights", _WEIGHTS)
    parsed: dict[str, Any] = {}
    inside_norm = kind == "LPMPC"  # an LP's weights act inside the norm: any (m, n) matrix (NormWeights)
    for key, item in weights.items():
        where = f"{path}.weights.{key}"
        if inside_norm:
            n, label = (plant.nx, "nx") if key == "terminal" else (sizes[key], "ny" if key == "y" else (
                "nx" if key == "x" else "nu"))
            if item == "lqr":
                raise SpecError(f"{where}: an LPMPC has no \"lqr\" terminal weight (a quadratic construction); "
                                f"give a matrix with {label}={n} columns, used inside the norm.")
            parsed[key] = (_matrix(item, where, None, n) if isinstance(item, list) and item
                           and isinstance(item[0], list) else _weight(item, where, n, label))
        elif key == "terminal" and item == "lqr":
            parsed[key] = "lqr"
        elif key == "terminal":
            if not isinstance(item, list):
                raise _fail(where, f"\"lqr\" or an {plant.nx}x{plant.nx} matrix", item)
            parsed[key] = _matrix(item, where, plant.nx, plant.nx)
        else:
            label = "ny" if key == "y" else ("nx" if key == "x" else "nu")
            parsed[key] = _weight(item, where, sizes[key], label)
    bounds = _table(table.get("constraints", {}), f"{path}.constraints", _BOUNDED)
    limits = {key: _bounds(item, f"{path}.constraints.{key}", sizes[key],
                           "ny" if key == "y" else ("nx" if key == "x" else "nu"))
              for key, item in bounds.items()}
    soft_table = _table(table.get("soft", {}), f"{path}.soft", _SOFT)
    soft: dict[str, Any] = {}
    for key, item in soft_table.items():
        if key not in limits:
            raise SpecError(f"{path}.soft.{key}: softens {key!r} but {path}.constraints.{key} is "
                            "not given.")
        if isinstance(item, Mapping):
            sub = _table(item, f"{path}.soft.{key}", ("rho", "v_min", "v_max"))
            soft[key] = {"rho": _number(_required(sub, "rho", f"{path}.soft.{key}", "a number > 0"),
                                        f"{path}.soft.{key}.rho"),
                         **{k: _vector(v, f"{path}.soft.{key}.{k}", sizes[key]) if isinstance(v, list)
                            else _number(v, f"{path}.soft.{key}.{k}") for k, v in sub.items() if k != "rho"}}
        else:
            soft[key] = _number(item, f"{path}.soft.{key}")
    if "norm" in table:
        norm = table["norm"]
        if norm not in ("inf", 1) or isinstance(norm, bool):
            raise _fail(f"{path}.norm", "\"inf\" or 1", norm)
        options["norm"] = norm
    if "u_ref" in table:
        options["u_ref"] = _vector(table["u_ref"], f"{path}.u_ref", plant.nu)
    if "costs" in table:
        options["costs"] = _pwa_costs(table["costs"], f"{path}.costs", {**sizes, "terminal": plant.nx})
    if kind in _ROBUST:
        options.update(_robust_options(table, path, plant, kind))
    else:
        options.update(_offset_free_options(table, path, plant))
    saturation = None
    if "actuator_limits" in table:
        lo, hi = _bounds(table["actuator_limits"], f"{path}.actuator_limits", plant.nu, "nu")
        saturation = _saturation(lo, hi, plant.nu)
    try:
        constraints = Constraints(**limits, soft=soft or None)
        classes: dict[str, Any] = {"LinearMPC": LinearMPC, "LPMPC": LPMPC, "OffsetFreeMPC": OffsetFreeMPC,
                                   "IntegralMPC": IntegralMPC, "TubeMPC": TubeMPC, "RobustMPC": RobustMPC,
                                   "ConstraintTighteningMPC": ConstraintTighteningMPC,
                                   "DisturbanceFeedbackMPC": DisturbanceFeedbackMPC,
                                   "OutputFeedbackTubeMPC": OutputFeedbackTubeMPC}
        controller: Any
        if kind in _ROBUST:
            W = options.pop("disturbance")
            if kind == "OutputFeedbackTubeMPC":
                V = options.pop("noise")
                controller = OutputFeedbackTubeMPC(plant, W, V, horizon, weights=Weights(**parsed),
                                                   constraints=constraints, **options)
            else:
                controller = classes[kind](plant, W, horizon, weights=Weights(**parsed), constraints=constraints,
                                           **options)
        else:
            if "disturbance" in options:
                build = input_disturbance_model if options["disturbance"] == "input" else output_disturbance_model
                options["disturbance"] = build(plant, options.get("measured"))
            if "match_gain" in table:  # the weights whose unconstrained MPC is this gain (inverse LQR)
                if {"x", "u", "y", "terminal"} & set(parsed):
                    raise SpecError(f"{path}.match_gain: the matched weights replace weights.x, u, y and terminal; "
                                    f"drop {sorted({'x', 'u', 'y', 'terminal'} & set(parsed))}.")
                gain = _matrix(table["match_gain"], f"{path}.match_gain", plant.nu, plant.nx)
                match = match_controller(plant.A, plant.B, gain)
                if not match.exact:
                    raise SpecError(f"{path}.match_gain: no Q, R, P reproduce this gain (residual "
                                    f"{match.residual:.3g}); it is not an LQR gain of the plant.")
                parsed.update(x=match.Q, u=match.R, terminal=match.terminal)
            controller = classes[kind](plant, horizon, weights=NormWeights(**parsed) if inside_norm
                                       else Weights(**parsed), constraints=constraints, **options)
            if "scaling" in table:
                _text(table["scaling"], f"{path}.scaling", ("auto",))
                controller = scaled_mpc(controller)
    except RecedeError as exc:
        raise SpecError(f"{path}: {exc}") from exc
    return ControllerSpec(controller, saturation)


def _set(value: Any, path: str, dim: int) -> Polytope:
    """A set table: ``box = c`` (the box -c..c), ``box = [lo, hi]``, ``lo``/``hi``, or ``A``/``b`` (A x <= b)."""
    table = _table(value, path, _SET)
    if "box" in table:
        if set(table) != {"box"}:
            raise SpecError(f"{path}: 'box' stands alone; got also {sorted(set(table) - {'box'})}.")
        lo, hi = _bounds(table["box"], f"{path}.box", dim, f"dim={dim}")
        return Box(np.broadcast_to(np.asarray(lo, dtype=np.float64), (dim,)),
                   np.broadcast_to(np.asarray(hi, dtype=np.float64), (dim,)))
    if {"lo", "hi"} <= set(table) and not ({"A", "b"} & set(table)):
        return Box(_vector(table["lo"], f"{path}.lo", dim), _vector(table["hi"], f"{path}.hi", dim))
    if set(table) == {"A", "b"}:
        A = _matrix(table["A"], f"{path}.A", None, dim)
        return Polytope(A, _vector(table["b"], f"{path}.b", A.shape[0], what="rows of A"))
    raise SpecError(f"{path}: expected 'box = c', 'box = [lo, hi]', 'lo' and 'hi', or 'A' and 'b'; got keys "
                    f"{sorted(table)}.")


def _robust_options(table: Mapping[str, Any], path: str, plant: LinearSystem, kind: str) -> dict[str, Any]:
    """The keys of the robust controllers: disturbance (a set), noise, K, epsilon, solver."""
    options: dict[str, Any] = {"disturbance": _set(_required(table, "disturbance", path, "a set table such as "
                                                             "{ box = 0.1 }"), f"{path}.disturbance", plant.nx)}
    if kind == "OutputFeedbackTubeMPC":
        options["noise"] = _set(_required(table, "noise", path, "a set table such as { box = 0.01 }"),
                                f"{path}.noise", plant.ny)
    if "K" in table:
        options["K"] = _matrix(table["K"], f"{path}.K", plant.nu, plant.nx)
    if "epsilon" in table:
        options["epsilon"] = _number(table["epsilon"], f"{path}.epsilon")
    return options


def _offset_free_options(table: Mapping[str, Any], path: str, plant: LinearSystem) -> dict[str, Any]:
    """The keys of OffsetFreeMPC and IntegralMPC: disturbance, measured, integral_weight, observer."""
    options: dict[str, Any] = {}
    if "disturbance" in table:
        options["disturbance"] = _text(table["disturbance"], f"{path}.disturbance", ("output", "input"))
    if "measured" in table:
        items = table["measured"]
        if not isinstance(items, list) or not items or not all(
                isinstance(i, int) and not isinstance(i, bool) and 0 <= i < plant.ny for i in items) \
                or len(set(items)) != len(items):
            raise _fail(f"{path}.measured", f"a list of distinct output indices in 0..{plant.ny - 1}", items)
        options["measured"] = list(items)
    if "integral_weight" in table:
        size = len(options.get("measured", range(plant.ny)))
        options["integral_weight"] = _weight(table["integral_weight"], f"{path}.integral_weight", size,
                                             "len(measured)")
    if "observer" in table:
        choice = _text(table["observer"], f"{path}.observer", ("kalman", "none"))
        options["observer"] = None if choice == "none" else "kalman"
    return options


def _disturbance_table(value: Any, plant: LinearSystem, steps: int) -> FloatArray:
    """simulation.disturbance: a constant unmeasured disturbance from ``time`` on, or random draws from a
    set (``set``, ``mode`` = "uniform" | "vertex" | "constant", ``seed``), as rows of w."""
    table = _table(value, "simulation.disturbance", _DISTURBANCE)
    if "set" in table:
        extra = set(table) - {"set", "mode", "seed"}
        if extra:
            raise SpecError(f"simulation.disturbance.{sorted(extra)[0]}: not allowed with a random disturbance "
                            "'set' (which takes 'mode' and 'seed').")
        sampler = SetSampler(_set(table["set"], "simulation.disturbance.set", plant.nx), "simulation.disturbance.set",
                             "recede run", plant.nx)
        mode = _text(table.get("mode", "uniform"), "simulation.disturbance.mode", ("uniform", "vertex", "constant"))
        seed = _int(table.get("seed", 0), "simulation.disturbance.seed", 0)
        return sampler.draw(mode, np.random.default_rng(seed), steps)
    if not ({"input", "state"} & set(table)):
        raise SpecError("simulation.disturbance: expected 'input' (nu numbers, added to the plant's inputs) "
                        "and/or 'state' (nx numbers, added to the state update), or a random 'set'; got neither.")
    w = np.zeros(plant.nx)
    if "input" in table:
        bias = _vector(table["input"], "simulation.disturbance.input", plant.nu, what=f"nu={plant.nu}")
        w = w + plant.B @ bias
    if "state" in table:
        w = w + _vector(table["state"], "simulation.disturbance.state", plant.nx, what=f"nx={plant.nx}")
    start = _number(table.get("time", 0.0), "simulation.disturbance.time")
    on = np.arange(steps) * plant.dt >= start - 1e-12
    return np.where(on[:, None], w[None, :], 0.0)


def _mismatched(value: Any, plant: LinearSystem) -> LinearSystem:
    """simulation.mismatch: the simulated plant, the model with its input gains scaled."""
    table = _table(value, "simulation.mismatch", _MISMATCH)
    gain = _required(table, "input_gain", "simulation.mismatch",
                     f"a number or a list of nu={plant.nu} numbers scaling the columns of B")
    scale = _vector(gain, "simulation.mismatch.input_gain", plant.nu, what=f"nu={plant.nu}") \
        if isinstance(gain, list) else np.full(plant.nu, _number(gain, "simulation.mismatch.input_gain"))
    return LinearSystem(plant.A, plant.B * scale[None, :], plant.C, plant.D, dt=plant.dt, names=plant.names)


def _reference(value: Any, ny: int) -> Any:
    if isinstance(value, Mapping):
        kind = _text(_required(value, "kind", "simulation.r", "'sine' or 'step'"),
                     "simulation.r.kind", ("sine", "step"))
        table = _table(value, "simulation.r", _SINE if kind == "sine" else _STEP)

        def vec(key: str, default: float) -> FloatArray:
            item = table.get(key, default)
            where = f"simulation.r.{key}"
            return _vector(item, where, ny, what=f"ny={ny}") if isinstance(item, list) else \
                np.full(ny, _number(item, where))

        if kind == "sine":
            amplitude, offset = vec("amplitude", 1.0), vec("offset", 0.0)
            omega = _number(_required(table, "omega", "simulation.r", "a frequency in rad/s"),
                            "simulation.r.omega")
            phase = _number(table.get("phase", 0.0), "simulation.r.phase")

            def sine(t: float) -> FloatArray:
                return offset + amplitude * np.sin(omega * t + phase)

            return sine
        before, after = vec("before", 0.0), vec("after", 1.0)
        at = _number(table.get("time", 0.0), "simulation.r.time")

        def step(t: float) -> FloatArray:
            return after if t >= at - 1e-12 else before

        return step
    if isinstance(value, list) and value and isinstance(value[0], list):
        return _matrix(value, "simulation.r", None, ny)
    if isinstance(value, list):
        return _vector(value, "simulation.r", ny, what=f"ny={ny}")
    return np.full(ny, _number(value, "simulation.r"))


def build_spec(data: Mapping[str, Any]) -> Spec:
    """Validate a parsed TOML document and build its plant and controllers.

    Parameters
    ----------
    data : mapping
        The document from :func:`tomllib.load`.

    Returns
    -------
    Spec
        The plant, the controllers by name (``[controller]`` first, named by its ``name`` key,
        default ``"mpc"``; then each ``[controllers.NAME]``) and the simulation settings.
        Controllers are built on ``[plant]``. With ``plant.example = "<name>"`` and no controller
        table, the example's own controllers run, and ``[simulation]`` (optional then) overrides the
        example's ``steps``, ``x0``, ``r`` and ``preview``. ``[simulation.mismatch] input_gain`` (a number or
        nu numbers) makes the simulated plant ``(A, B diag(gain), C, D)`` (``Spec.plant``; the
        model is kept in ``Spec.model``); ``[simulation.disturbance]`` adds an unmeasured constant
        disturbance from ``time`` seconds on: ``input`` (nu numbers, a bias on the simulated
        plant's inputs, entering as ``B d``) and/or ``state`` (nx numbers), as ``Spec.w``.
        ``type = "OffsetFreeMPC"`` takes ``disturbance = "output" | "input"`` and ``measured``;
        ``type = "IntegralMPC"`` takes ``integral_weight``, ``measured`` and
        ``observer = "kalman" | "none"`` (state feedback). The robust types (``TubeMPC``, ``RobustMPC``,
        ``ConstraintTighteningMPC``, ``DisturbanceFeedbackMPC``, ``OutputFeedbackTubeMPC``) take
        ``disturbance`` as a set table (``{ box = 0.1 }``, ``{ box = [lo, hi] }``, ``{ lo, hi }`` or
        ``{ A, b }``), optional ``K`` and ``epsilon``, and ``noise`` (a set of dimension ny) for the output
        feedback one; ``[simulation.disturbance] set = {...}, mode, seed`` draws the plant's w from a set.
        A LinearMPC takes ``match_gain`` (an nu x nx gain K, ``u = K x``: its weights become the matched
        Q, R, P of :func:`recede.control.match_controller`) and ``scaling = "auto"`` (solved in units
        scaled by the bounds, :func:`recede.mpc.scaled_mpc`). An LPMPC takes ``norm`` (``"inf"`` or 1),
        weights used inside the norm (:class:`recede.mpc.NormWeights`: a matrix may have any number of
        rows, e.g. ``y = [[1, -1]]``) and ``costs``, convex PWA stage costs per term
        (``costs = { u = { F = [[1], [-1]], g = [0, -0.5] } }`` is ``max(u, -u - 0.5)``,
        :class:`recede.mpc.PWACost`). ``type = "MRAC" | "StateFeedbackMRAC" |
        "L1AdaptiveController"`` takes that design's constructor arguments as keys (``a_m``, ``gamma``,
        ``A_m``, ...) and optional ``substeps`` and ``theta0``; it runs as a
        :class:`recede.sim.SampledController` at the plant's ``dt``, on a plant with one input and one output.

    Raises
    ------
    SpecError
        On a missing, unknown or ill-typed key, naming its path.
    """
    top = _table(data, "", _TOP)
    title = _text(top.get("title", "recede simulation"), "title")
    description = _text(top.get("description", ""), "description")
    plant, units, example = _plant(_required(top, "plant", "", "a [plant] table"))
    controllers: dict[str, ControllerSpec] = {}
    if "controller" in top:
        first = top["controller"]
        name = _text(first.get("name", "mpc") if isinstance(first, Mapping) else "mpc",
                     "controller.name")
        controllers[name] = _controller(first, "controller", plant)
    others = top.get("controllers", {})
    if not isinstance(others, Mapping):
        raise _fail("controllers", "a table of [controllers.NAME] tables", others)
    for name, table in others.items():
        if name in controllers:
            raise SpecError(f"controllers.{name}: the name {name!r} is already used by [controller].")
        if isinstance(table, Mapping) and "name" in table:
            raise SpecError(f"controllers.{name}.name: not allowed; the table key names it.")
        controllers[name] = _controller(table, f"controllers.{name}", plant)
    own = not controllers and example is not None
    if own:  # the example's own controllers and settings
        for name, ctrl in example.controllers.items():
            limits = example.actuator_limits.get(name)
            saturation = None if limits is None else _saturation(limits[0], limits[1], plant.nu)
            controllers[name] = ControllerSpec(ctrl, saturation)
    if not controllers:
        raise SpecError("controller: missing; expected a [controller] table or [controllers.NAME] "
                        "tables.")
    if own and "simulation" not in top:
        sim: dict[str, Any] = {}
    else:
        sim = _table(_required(top, "simulation", "", "a [simulation] table"), "simulation", _SIMULATION)
    defaults = example if own else None
    if "steps" in sim or defaults is None:
        steps = _int(_required(sim, "steps", "simulation", "an integer >= 1"), "simulation.steps", 1)
    else:
        steps = int(defaults.steps)
    if "x0" in sim:
        x0 = _vector(sim["x0"], "simulation.x0", plant.nx, what=f"nx={plant.nx}")
    else:
        x0 = np.zeros(plant.nx) if defaults is None else np.array(defaults.x0, dtype=np.float64)
    u0 = _vector(sim["u0"], "simulation.u0", plant.nu, what=f"nu={plant.nu}") if "u0" in sim else None
    preview = sim.get("preview", False if defaults is None else bool(defaults.preview))
    if not isinstance(preview, bool):
        raise _fail("simulation.preview", "true or false", preview)
    r = _reference(sim["r"], plant.ny) if "r" in sim else (None if defaults is None else defaults.r)
    # the controllers keep the model; the simulated plant may differ from it, and be disturbed
    simulated = _mismatched(sim["mismatch"], plant) if "mismatch" in sim else plant
    w = _disturbance_table(sim["disturbance"], simulated, steps) if "disturbance" in sim else None
    if w is None and defaults is not None and defaults.w is not None:
        w = defaults.w
    return Spec(title, description, simulated, controllers, steps, x0, u0, r, preview, units, w,
                plant if "mismatch" in sim else None)
