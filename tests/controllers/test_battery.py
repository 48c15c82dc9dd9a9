"""The controller battery: every public controller, found by itself, through the same checks.

scikit-learn's ``parametrize_with_checks`` idea: ``discover()`` walks the public namespaces and collects
every controller class; ``test_every_controller_has_an_example`` fails for a class without an entry in
``controllers/examples.py``'s ``EXAMPLES``, so a new controller gets these checks without anyone listing
it in this module. Each check runs on every example; a check that cannot apply to an example is declared
there with a reason (``Example.not_applicable``), and ``test_not_applicable_reason_holds`` checks that
the reason is true.

Tolerances: the same QP solved twice by the same deterministic solver agrees to ~1e-9 (an active-set
solver, DAQP or HiGHS, ends at the same active set and solves the same linear system, so its answers agree
to rounding, ~1e-15; an iterative one, OSQP, SQP or Clarabel, given the same sequence of problems and warm
starts, repeats its iterates to rounding as well). ``Example.tolerance`` (1e-9 for every example today)
is where an example would widen this, saying why. A fallback move is computed from a stored plan, not
solved for: it is checked to 1e-12.
"""

from __future__ import annotations

import importlib
import inspect
import pickle
import re

import numpy as np
import pytest
from controllers.examples import (CONSISTENT_SUCCESSORS_FEASIBLE, EXAMPLES, FIRST_SOLVE_AT_ESTIMATE, NO_POLICY,
                                  RECURSIVELY_FEASIBLE, UNCONSTRAINED)

import recede as rc
from recede._controller import Controller
from recede.errors import DimensionError, InfeasibleError, InvalidParameterError, SolverError, UnknownParameterError

_REPR_PATH = "the repr names the compiled library's temporary path, which a recompiled clone does not share"

# -- expected failures: (example, check) -> reason; strict, so an entry whose check starts passing fails
# the run and the table cannot go stale. The checks compare reprs: these reprs carry run-dependent facts.
XFAIL: dict[tuple[str, str], str] = {
    ("CompiledMPC", "pickle"): _REPR_PATH,
    ("CompiledExplicitMPC", "pickle"): _REPR_PATH,
    ("CompiledMPC", "replace"): _REPR_PATH,
    ("CompiledExplicitMPC", "replace"): _REPR_PATH,
    ("CompiledRobustMPC", "pickle"): _REPR_PATH,
    ("CompiledRobustMPC", "replace"): _REPR_PATH,
}

CHECKS = ("pickle", "replace", "repr", "guards", "solve_call", "bad_state", "raise_policy", "fallback_first",
          "fallback_plan", "reset", "simulate", "monte_carlo")
NAMESPACES = ("recede", "recede.mpc", "recede.sim", "recede.codegen", "recede.control", "recede.examples")


# -- discovery ----------------------------------------------------------------------------------------------
def _public_names(module):
    names = getattr(module, "__all__", None)
    return list(names) if names is not None else [n for n in dir(module) if not n.startswith("_")]


def _is_controller_class(obj):
    """A subclass of the Controller base, or any class with a callable ``solve`` and its own ``__call__``."""
    if not inspect.isclass(obj):
        return False
    if issubclass(obj, Controller):
        return True
    has_call = any("__call__" in vars(k) for k in obj.__mro__ if k is not object)
    return callable(getattr(obj, "solve", None)) and has_call


def discover():
    """Every controller class reachable from the public namespaces: {class: [public names]}."""
    found: dict[type, list[str]] = {}
    for name in NAMESPACES:
        module = importlib.import_module(name)
        for attr in _public_names(module):
            obj = getattr(module, attr)
            if _is_controller_class(obj):
                found.setdefault(obj, []).append(f"{name}.{attr}")
    return found


DISCOVERED = discover()


def _qualname(cls):
    return f"{cls.__module__}.{cls.__qualname__}"


def test_discovery_finds_the_known_families():
    """Discovery is not vacuous: it reaches each namespace's controllers (a renamed namespace fails here)."""
    names = {cls.__name__ for cls in DISCOVERED}
    assert {"LinearMPC", "TubeMPC", "PartialEnumerationMPC", "ScaledMPC", "SampledController", "CompiledMPC",
            "CompiledExplicitMPC"} <= names
    # and only controllers: public classes of the same namespaces that are not
    assert not {"MRAC", "L1AdaptiveController", "LinearSystem", "Polytope", "Weights", "SimulationResult",
                "MonteCarloResult", "PIDMatching", "Example"} & names


@pytest.mark.parametrize("cls", sorted(DISCOVERED, key=_qualname), ids=lambda c: c.__name__)
def test_every_controller_has_an_example(cls):
    examples = [ex.name for ex in EXAMPLES if ex.cls is cls]
    assert examples, (
        f"{_qualname(cls)} (public as {', '.join(DISCOVERED[cls])}) is a controller without an example: add an "
        f"Example(name={cls.__name__!r}, cls=..., make=..., plant=..., x0=...) to EXAMPLES in "
        f"tests/controllers/examples.py (a small, fast design; declare in not_applicable, with a reason, "
        f"any check that cannot apply).")


def test_every_example_is_of_a_discovered_class():
    assert {ex.cls for ex in EXAMPLES} <= set(DISCOVERED)
    assert len({ex.name for ex in EXAMPLES}) == len(EXAMPLES)


# -- parametrization ----------------------------------------------------------------------------------------
def _cases(check):
    params = []
    for ex in EXAMPLES:
        marks = []
        if check in ex.not_applicable:
            marks.append(pytest.mark.skip(reason=f"not applicable: {ex.not_applicable[check]} "
                                                 "(checked by test_not_applicable_reason_holds)"))
        elif (ex.name, check) in XFAIL:
            marks.append(pytest.mark.xfail(strict=True, reason=XFAIL[ex.name, check]))
        params.append(pytest.param(ex, id=ex.name, marks=marks))
    return params


def _run(ex, act, steps=3):
    """The moves, shape (steps, nu), of a closed loop from ``ex.x0`` with ``u = act(first, u_prev)``, ``first``
    the state or the measured outputs (as ``simulate`` passes them, with ``u_{-1} = 0``)."""
    plant = ex.plant
    x, u_prev = np.array(ex.x0, dtype=np.float64), np.zeros(plant.nu)
    moves = []
    for _ in range(steps):
        first = plant.output(x) if ex.measures_outputs else x
        u = np.asarray(act(first, u_prev), dtype=np.float64)
        moves.append(u)
        x, u_prev = plant.step(x, u), u
    return np.array(moves)


def _solves(ex, ctrl):
    """The loop of ``ctrl.solve`` (each step OPTIMAL)."""
    return _run(ex, lambda first, u_prev: _ok(ctrl.solve(first, u_prev=u_prev, **ex.ref)).u)


_REFERENCE: dict[str, np.ndarray] = {}


def _reference(ex):
    """The moves of a new controller's loop (computed once per example, on a controller built for it)."""
    if ex.name not in _REFERENCE:
        _REFERENCE[ex.name] = _solves(ex, ex.make())
    return _REFERENCE[ex.name]


def _calls(ex, ctrl):
    """The loop of ``ctrl(...)``."""
    return _run(ex, lambda first, u_prev: ctrl(first, u_prev=u_prev, **ex.ref))


def _ok(sol):
    assert sol.status is rc.Status.OPTIMAL, sol
    return sol


def _failed(status):
    return status not in (rc.Status.OPTIMAL, rc.Status.FALLBACK)


# -- the checks ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("ex", _cases("pickle"))
def test_pickle_round_trip(ex):
    ctrl = ex.make()
    clone = pickle.loads(pickle.dumps(ctrl))
    assert type(clone) is type(ctrl)
    texts = repr(clone), repr(ctrl)  # both before any solve
    np.testing.assert_allclose(_solves(ex, clone), _reference(ex), rtol=0, atol=ex.tolerance)
    np.testing.assert_allclose(_solves(ex, ctrl), _reference(ex), rtol=0, atol=ex.tolerance)  # still works
    assert texts[0] == texts[1]


@pytest.mark.parametrize("ex", _cases("replace"))
def test_replace_without_changes(ex):
    ctrl = ex.make()
    fresh_text = repr(ctrl)
    replaced = []

    def act(first, u_prev):  # the loop of ctrl, replace() called on it after its first step
        u = _ok(ctrl.solve(first, u_prev=u_prev, **ex.ref)).u
        if not replaced:
            other = ctrl.replace()
            replaced.append((other, repr(other)))
        return u

    moves = _run(ex, act)
    other, other_text = replaced[0]
    assert type(other) is type(ctrl) and other is not ctrl
    # the original went on as if replace had not been called, and the replaced one is an equal design with
    # fresh per-loop state: both ran the loop of a new controller
    np.testing.assert_allclose(moves, _reference(ex), rtol=0, atol=ex.tolerance)
    np.testing.assert_allclose(_solves(ex, other), _reference(ex), rtol=0, atol=ex.tolerance)
    assert _design_text(other_text) == _design_text(fresh_text)


def _design_text(text):
    """A repr without the time a build took (ExplicitMPC reports ``build_time=...``): what two builds of
    one design must share."""
    return re.sub(r"build_time=[^,;)]*", "build_time=<t>", text)


@pytest.mark.parametrize("ex", _cases("repr"))
def test_repr(ex):
    ctrl = ex.make()
    assert type(ctrl) is ex.cls  # the example builds what it stands for
    assert bool(getattr(ctrl, "measures_outputs", False)) is ex.measures_outputs
    text = repr(ctrl)
    assert text.startswith(f"{ex.cls.__name__}(") and text.endswith(")"), text
    assert " object at 0x" not in text, text


@pytest.mark.parametrize("ex", _cases("solve_call"))
def test_solve_equals_call(ex):
    moves = _calls(ex, ex.make())
    np.testing.assert_allclose(moves, _reference(ex), rtol=0, atol=ex.tolerance)  # a new controller's solves
    assert np.abs(moves).max() > 0  # the loop moves: the agreement is not of zeros


@pytest.mark.parametrize("ex", _cases("guards"))
def test_immutable_and_strict_keywords(ex):
    """The base's guards: no attribute can be set or deleted, and an unknown keyword of solve or __call__ is an
    UnknownParameterError that suggests the right name."""
    ctrl = ex.make()
    for name in ("horizon", "nx", "brand_new_attribute"):
        with pytest.raises(AttributeError):
            setattr(ctrl, name, 3)
    for name in ("horizon", "nu", "_memory"):
        with pytest.raises(AttributeError):
            delattr(ctrl, name)
    for method in (ctrl.solve, ctrl):
        with pytest.raises(UnknownParameterError, match="'rr'"):
            method(ex.first(), rr=[0.0], **ex.ref)
    np.testing.assert_allclose(_solves(ex, ctrl), _reference(ex), rtol=0, atol=ex.tolerance)  # still as new


def _argument(ex):
    return "y" if ex.measures_outputs else "x"


@pytest.mark.parametrize("ex", _cases("bad_state"))
def test_bad_state_raises(ex):
    """A wrong-length state is a DimensionError, a NaN or infinite one an InvalidParameterError, each naming
    the argument, along solve and __call__; the controller then works as a new one."""
    ctrl = ex.make()
    name = rf"\b{_argument(ex)}\b"
    first = ex.first()
    for bad in (np.zeros(first.size + 1), np.zeros(max(first.size - 1, 0)), np.zeros((first.size, 2))):
        with pytest.raises(DimensionError, match=name):
            ctrl.solve(bad, **ex.ref)
        with pytest.raises(DimensionError, match=name):
            ctrl(bad, **ex.ref)
    for value in (np.nan, np.inf, -np.inf):
        bad = first.copy()
        bad[-1] = value
        with pytest.raises(InvalidParameterError, match=name):
            ctrl.solve(bad, **ex.ref)
        with pytest.raises(InvalidParameterError, match=name):
            ctrl(bad, **ex.ref)
    np.testing.assert_allclose(_solves(ex, ctrl), _reference(ex), rtol=0, atol=ex.tolerance)


def _raising(ex):
    return ex.make(on_failure="raise") if ex.policy else ex.make()


@pytest.mark.parametrize("ex", _cases("raise_policy"))
def test_raise_policy(ex):
    ctrl = _raising(ex)
    for first in ex.lead_in:
        _ok(ctrl.solve(first, **ex.ref))
    sol = ctrl.solve(ex.infeasible, **ex.ref)
    assert _failed(sol.status) and not sol.usable, sol
    assert sol.cause is None
    if sol.status is not rc.Status.INACCURATE:
        assert np.all(np.isnan(sol.u)), sol  # no move is offered
    with pytest.raises((InfeasibleError, SolverError)):  # and the call, at the same (still infeasible) state
        ctrl(ex.infeasible, **ex.ref)


@pytest.mark.parametrize("ex", _cases("fallback_first"))
def test_fallback_without_an_earlier_plan(ex):
    """No earlier plan: the base's fallback holds u_prev within the input bounds; the robust family has none."""
    u_prev = np.full(ex.plant.nu, 0.1)  # inside every example's input bounds
    ctrl = ex.make(on_failure="fallback")
    sol = ctrl.solve(ex.infeasible, u_prev=u_prev, **ex.ref)
    if ex.fallback_holds:
        assert sol.status is rc.Status.FALLBACK and sol.usable, sol
        assert _failed(sol.cause), sol
        np.testing.assert_allclose(sol.u, u_prev, rtol=0, atol=1e-12)
        # the call, at the same state and still without a plan, holds u_prev too
        np.testing.assert_allclose(ctrl(ex.infeasible, u_prev=u_prev, **ex.ref), sol.u, rtol=0, atol=1e-12)
    else:  # the failure stands, as with "raise"
        assert _failed(sol.status) and not sol.usable and np.all(np.isnan(sol.u)), sol
        with pytest.raises((InfeasibleError, SolverError)):
            ctrl(ex.infeasible, u_prev=u_prev, **ex.ref)
    assert ctrl.on_failure == "fallback"  # the protocol's policy attribute


def _expected_fallback(ex, ctrl, last, age, first):
    if ex.fallback == "policy":  # the plan's own gains are not public: the move is checked along __call__
        return None
    if ex.fallback == "plan":
        return last.U[age]
    assert ex.fallback == "feedback"
    x = ctrl.estimate if ex.measures_outputs else first
    return last.U[age] + ctrl.K @ (x - last.X[age])


@pytest.mark.parametrize("ex", _cases("fallback_plan"))
def test_fallback_after_a_successful_solve(ex):
    """After an optimal solve, failures give FALLBACK with the documented move of the last plan."""
    ctrl, other = ex.make(on_failure="fallback"), ex.make(on_failure="fallback")
    last = None
    for first in (ex.first(), *ex.lead_in):
        last = _ok(ctrl.solve(first, **ex.ref))
        other(first, **ex.ref)
    for age in (1, 2):  # two failures in a row: moves 1 and 2 of the plan
        sol = ctrl.solve(ex.infeasible, **ex.ref)
        assert sol.status is rc.Status.FALLBACK and sol.usable, sol
        assert _failed(sol.cause), sol
        assert sol.u.shape == (ex.plant.nu,) and np.all(np.isfinite(sol.u))
        expected = _expected_fallback(ex, ctrl, last, age, ex.infeasible)
        if expected is not None:  # the move is computed from the plan, not solved for: it agrees to rounding
            np.testing.assert_allclose(sol.u, expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(other(ex.infeasible, **ex.ref), sol.u, rtol=0, atol=1e-12)
    assert ctrl.on_failure == "fallback"


@pytest.mark.parametrize("ex", _cases("reset"))
def test_reset_forgets_the_loop(ex):
    """After reset() the controller runs as a new one: the same loop, and a failure finds no earlier plan."""
    plan_shows = ex.policy and "fallback_first" not in ex.not_applicable  # the memory shows in a failure
    ctrl = ex.make(on_failure="fallback") if plan_shows else ex.make()
    moves = _solves(ex, ctrl)  # leaves a plan, estimates, learned parameters, warm starts
    np.testing.assert_allclose(moves, _reference(ex), rtol=0, atol=ex.tolerance)
    if plan_shows:
        ctrl.reset()
        u_prev = np.full(ex.plant.nu, 0.1)
        sol = ctrl.solve(ex.infeasible, u_prev=u_prev, **ex.ref)  # as in test_fallback_without_an_earlier_plan
        if ex.fallback_holds:
            assert sol.status is rc.Status.FALLBACK, sol
            np.testing.assert_allclose(sol.u, u_prev, rtol=0, atol=1e-12)
        else:
            assert _failed(sol.status), sol
    ctrl.reset()
    # the loop again, as a new controller runs it (warm starts kept by reset() only speed the solver up)
    np.testing.assert_allclose(_solves(ex, ctrl), moves, rtol=0, atol=ex.tolerance)


@pytest.mark.parametrize("ex", _cases("simulate"))
def test_simulate(ex):
    ctrl = ex.make()
    res = rc.simulate(ex.plant, ctrl, ex.x0, steps=5, **ex.ref)
    plant = ex.plant
    assert res.x.shape == (6, plant.nx) and res.u.shape == (5, plant.nu) and res.y.shape == (6, plant.ny)
    assert all(np.all(np.isfinite(a)) for a in (res.x, res.u, res.y))
    assert all(s is rc.Status.OPTIMAL for s in res.status), res.status
    # the simulated loop is the loop of solve calls
    np.testing.assert_allclose(res.u[:3], _reference(ex), rtol=0, atol=ex.tolerance)


@pytest.mark.parametrize("ex", _cases("monte_carlo"))
def test_monte_carlo(ex):
    ctrl = ex.make()
    mc = rc.monte_carlo(ex.plant, ctrl, ex.x0, steps=3, runs=2, disturbance=ex.disturbance, keep="all", **ex.ref)
    assert not mc.failures, mc.failures
    assert np.all(mc.completed == 3) and np.all(mc.status == 0)
    assert all(np.all(np.isfinite(a)) for a in (mc.x, mc.u, mc.x_final))
    # a closed-loop cost exists exactly when the controller's cost is one of DESIGN.md's forms
    has_cost = ctrl.cost_terms() is not None
    assert np.all(np.isfinite(mc.cost)) if has_cost else np.all(np.isnan(mc.cost))
    # monte_carlo never mutates the controller it is given: its loop is a new controller's
    reference = _reference(ex)
    np.testing.assert_allclose(_solves(ex, ctrl), reference, rtol=0, atol=ex.tolerance)
    if ex.disturbance is None:  # both runs start from x0 with fresh controller state and w = 0: that loop
        np.testing.assert_allclose(mc.u[0], reference, rtol=0, atol=ex.tolerance)
        np.testing.assert_allclose(mc.u[1], reference, rtol=0, atol=ex.tolerance)
    else:  # the runs see different disturbances
        assert np.abs(mc.x[1] - mc.x[0]).max() > 0


# -- the declared exceptions hold ---------------------------------------------------------------------------
def _claim_no_policy(ex, check):
    assert not ex.policy
    assert "on_failure" not in inspect.signature(ex.cls).parameters
    assert getattr(ex.make(), "on_failure", "raise") == "raise"


def _claim_unconstrained(ex, check):
    assert ex.infeasible is None and not ex.policy
    ctrl = ex.make()
    first = ex.first()
    for scale in (1.0, -1.0, 5.0):  # states far apart: each is OPTIMAL
        _ok(ctrl.solve(scale * first + 0.1, **ex.ref))


def _claim_first_solve_at_estimate(ex, check):
    sol = _ok(ex.make().solve(ex.infeasible, **ex.ref))
    np.testing.assert_allclose(sol.u, _ok(ex.make().solve(np.zeros_like(ex.infeasible), **ex.ref)).u,
                               rtol=0, atol=ex.tolerance)  # the first measurement does not enter


def _claim_recursively_feasible(ex, check):
    ctrl = ex.make()
    _ok(ctrl.solve(ex.first(), **ex.ref))
    _ok(ctrl.solve(ex.infeasible, **ex.ref))  # infeasible for a fresh controller, not after a first solve
    assert _failed(ex.make().solve(ex.infeasible, **ex.ref).status)


def _claim_consistent_successors(ex, check):
    ctrl = ex.make()
    _ok(ctrl.solve(ex.first(), **ex.ref))
    with pytest.raises(InfeasibleError, match="explained by no parameter"):
        ctrl.solve(ex.infeasible, **ex.ref)


CLAIMS = {NO_POLICY: _claim_no_policy, UNCONSTRAINED: _claim_unconstrained,
          FIRST_SOLVE_AT_ESTIMATE: _claim_first_solve_at_estimate, RECURSIVELY_FEASIBLE: _claim_recursively_feasible,
          CONSISTENT_SUCCESSORS_FEASIBLE: _claim_consistent_successors}


@pytest.mark.parametrize(("ex", "check"), [pytest.param(ex, check, id=f"{ex.name}-{check}")
                                           for ex in EXAMPLES for check in ex.not_applicable])
def test_not_applicable_reason_holds(ex, check):
    assert check in CHECKS
    assert ex.not_applicable[check] in CLAIMS, "a new reason needs a claim function that checks it"
    CLAIMS[ex.not_applicable[check]](ex, check)


@pytest.mark.parametrize("ex", [pytest.param(ex, id=ex.name) for ex in EXAMPLES])
def test_example_declarations_are_complete(ex):
    """Every check applies, or is declared not applicable; the XFAIL table names real examples and checks."""
    if ex.infeasible is None:
        assert {"raise_policy", "fallback_first", "fallback_plan"} <= set(ex.not_applicable)
    if not ex.policy:
        assert {"fallback_first", "fallback_plan"} <= set(ex.not_applicable)
    if ex.lead_in:
        assert "fallback_first" in ex.not_applicable
    names = {e.name for e in EXAMPLES}
    assert all(name in names and check in CHECKS for name, check in XFAIL)
