"""compile: the compiled C controller against the Python LinearMPC (DAQP) along closed loops and on random QPs."""

import pickle
import shutil

import numpy as np
import pytest

import recede as rc
from recede.codegen import CompiledMPC
from recede.errors import InfeasibleError, InvalidParameterError, SolverError, UnknownParameterError
from recede.examples import afti16, dc_servo, double_integrator, tracking
from support.tolerances import CODEGEN_PRIMAL_TOL, TIGHT_AGREEMENT, tight

pytestmark = [pytest.mark.numerics,
              pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                 reason="no C compiler found")]

CASES = {
    "double_integrator": lambda: double_integrator(),
    "afti16": lambda: afti16(),
    "afti16_soft": lambda: afti16("attack_limit"),  # soft output constraint, control horizon 3
    "tracking_slew": lambda: tracking("slew"),  # reference tracking with du bounds
    "tracking_amplitude": lambda: tracking("amplitude"),
    "dc_servo": lambda: dc_servo(),  # voltage limit and a hard torque bound on output 2
}


def closed_loops(name, float_type):
    ex = CASES[name]()
    compiled = rc.compile(ex.controller, float_type=float_type)
    py = rc.simulate(ex.plant, tight(ex.controller), ex.x0, ex.steps, r=ex.r)  # DAQP asked for the C's 1e-10
    cc = rc.simulate(ex.plant, compiled, ex.x0, ex.steps, r=ex.r)
    return ex, py, cc


@pytest.mark.parametrize("name", sorted(CASES))
def test_double_build_equals_python_along_the_closed_loop(name):
    ex, py, cc = closed_loops(name, "double")
    assert cc.status == py.status
    np.testing.assert_allclose(cc.u, py.u, rtol=0, atol=TIGHT_AGREEMENT)
    np.testing.assert_allclose(cc.x, py.x, rtol=0, atol=TIGHT_AGREEMENT * max(1.0, np.abs(py.x).max()))
    np.testing.assert_allclose(cc.cost, py.cost, rtol=TIGHT_AGREEMENT, atol=TIGHT_AGREEMENT)
    np.testing.assert_allclose(cc.slack, py.slack, rtol=0, atol=TIGHT_AGREEMENT)
    assert np.abs(py.u).max() > 0.1  # the loops do move


def test_soft_constraint_is_active_in_the_afti16_case():
    """The soft case exercises the slack: the attack limit is exceeded and paid for."""
    ex, py, cc = closed_loops("afti16_soft", "double")
    assert py.slack.max() > 1e-3
    np.testing.assert_allclose(cc.slack, py.slack, rtol=0, atol=TIGHT_AGREEMENT)


@pytest.mark.parametrize("name", ["afti16_soft", "tracking_slew", "double_integrator"])
def test_float_build_agrees_to_1e4_relative(name):
    ex, py, cc = closed_loops(name, "float")
    assert cc.status == py.status
    scale = max(1.0, float(np.abs(py.u).max()))
    assert np.abs(cc.u - py.u).max() <= 1e-4 * scale


def test_solution_matches_python_solution():
    ex = afti16("attack_limit")
    ctrl = tight(ex.controller)
    compiled = rc.compile(ctrl, prefix="afti")
    x, u_prev = np.array([1.0, 0.8, -0.3, 2.0]), np.array([3.0, -2.0])
    ref = np.array([0.0, 10.0])
    a, b = ctrl.solve(x, r=ref, u_prev=u_prev), compiled.solve(x, r=ref, u_prev=u_prev)
    assert b.status is rc.Status.OPTIMAL and b.ok
    np.testing.assert_allclose(b.U, a.U, atol=TIGHT_AGREEMENT)
    np.testing.assert_allclose(b.X, a.X, atol=10 * TIGHT_AGREEMENT)  # U rolled through AFTI-16's B (entries ~ 10)
    np.testing.assert_allclose(b.Y, a.Y, atol=10 * TIGHT_AGREEMENT)
    assert b.cost == pytest.approx(a.cost, rel=TIGHT_AGREEMENT)
    assert b.slack == pytest.approx(a.slack, abs=TIGHT_AGREEMENT)
    assert b.active_set == a.active_set and len(a.active_set) > 0
    np.testing.assert_allclose(compiled(x, r=ref, u_prev=u_prev), a.u, atol=TIGHT_AGREEMENT)
    assert b.iterations >= 1 and b.solve_time > 0
    # the drop-in attributes
    assert (compiled.nx, compiled.nu, compiled.ny, compiled.horizon) == (4, 2, 2, 10)
    assert compiled.bounds["u"][1].tolist() == [25.0, 25.0]
    with pytest.raises(AttributeError):
        compiled.prefix = "other"


def test_warm_start_changes_iterations_not_the_answer():
    ex = afti16("attack_limit")
    compiled = rc.compile(ex.controller)
    x, ref = np.array([0.5, 0.4, -0.2, 1.0]), np.array([0.0, 10.0])
    cold = compiled.solve(x, r=ref)
    warm = compiled.solve(x, r=ref)
    compiled.reset()
    again = compiled.solve(x, r=ref)
    np.testing.assert_allclose(warm.U, cold.U, atol=CODEGEN_PRIMAL_TOL)  # one C solver, one active set
    assert warm.iterations < cold.iterations == again.iterations


@pytest.mark.parametrize("float_type", ["double", "float"])
def test_infeasible_state_returns_the_infeasible_status(float_type):
    ex = double_integrator("state_constraint")
    ctrl = tight(ex.controller)
    compiled = rc.compile(ctrl, float_type=float_type)
    atol = TIGHT_AGREEMENT if float_type == "double" else 1e-5
    x_bad, x_good = np.array([0.0, -5.0]), np.array([3.0, 0.0])
    assert ctrl.solve(x_bad).status is rc.Status.INFEASIBLE
    for x, want in ((x_bad, rc.Status.INFEASIBLE), (x_good, rc.Status.OPTIMAL), (x_bad, rc.Status.INFEASIBLE),
                    (x_good, rc.Status.OPTIMAL)):  # infeasible, then feasible, with warm starts in between
        sol, ref = compiled.solve(x), ctrl.solve(x)
        assert sol.status is ref.status is want
        if want is rc.Status.OPTIMAL:
            np.testing.assert_allclose(sol.U, ref.U, atol=atol)
        else:
            assert np.isnan(sol.u).all() and not sol.usable
    with pytest.raises(InfeasibleError):
        compiled(x_bad)
    with pytest.raises(InfeasibleError, match="step 0"):
        rc.simulate(ex.plant, compiled, x_bad, 3)


def test_fallback_policy_matches_python():
    ex = double_integrator("state_constraint")
    ctrl = tight(ex.controller).replace(on_failure="fallback")
    compiled = rc.compile(ctrl)
    for x in (np.array([3.0, 0.0]), np.array([0.0, -5.0]), np.array([0.0, -6.0])):
        a, b = ctrl.solve(x, u_prev=[0.5]) if ctrl.layout.u_prev is not None else ctrl.solve(x), compiled.solve(x)
        assert a.status is b.status and a.cause is b.cause
        np.testing.assert_allclose(b.U, a.U, atol=TIGHT_AGREEMENT)
    assert b.status is rc.Status.FALLBACK and b.cause is rc.Status.INFEASIBLE


def random_controller(rng, soft):
    nx, nu, ny = int(rng.integers(2, 5)), int(rng.integers(1, 3)), int(rng.integers(1, 3))
    A = rng.standard_normal((nx, nx))
    A *= 1.05 / max(abs(np.linalg.eigvals(A)))
    plant = rc.LinearSystem(A, rng.standard_normal((nx, nu)), rng.standard_normal((ny, nx)), dt=1.0)
    horizon = int(rng.integers(3, 9))
    y_bound = float(rng.uniform(1.0, 3.0))
    constraints = rc.Constraints(u=(-1.0, 1.0), du=(-0.6, 0.6), y=(-y_bound, y_bound),
                                 soft={"y": 1e3} if soft else None)
    weights = rc.Weights(y=rng.uniform(0.5, 5.0, ny), u=rng.uniform(0.01, 0.5, nu), du=rng.uniform(0.0, 0.2, nu))
    return rc.LinearMPC(plant, horizon, control_horizon=int(rng.integers(1, horizon + 1)), weights=weights,
                        constraints=constraints)


def test_c_solver_equals_daqp_on_random_condensed_qps():
    """>= 200 random QPs: 12 random constrained designs x 18 random parameters (some infeasible)."""
    rng = np.random.default_rng(8)
    compared = infeasible = active = 0
    for k in range(12):
        ctrl = tight(random_controller(rng, soft=k % 3 == 0))
        compiled = rc.compile(ctrl, prefix=f"r{k}")
        for _ in range(18):
            x = rng.standard_normal(ctrl.nx) * rng.uniform(0.5, 4.0)
            r = rng.standard_normal(ctrl.ny)
            u_prev = rng.uniform(-1.0, 1.0, ctrl.nu)
            a, b = ctrl.solve(x, r=r, u_prev=u_prev), compiled.solve(x, r=r, u_prev=u_prev)
            assert a.status is b.status, (k, x)
            compared += 1
            if a.ok:
                scale = 1.0 + np.abs(a.U).max()
                np.testing.assert_allclose(b.U, a.U, rtol=0, atol=TIGHT_AGREEMENT * scale)
                assert b.cost == pytest.approx(a.cost, rel=TIGHT_AGREEMENT, abs=TIGHT_AGREEMENT)
                active += len(a.active_set) > 0
            else:
                infeasible += 1
    assert compared >= 200 and infeasible >= 5 and active >= 100


def test_refuses_bad_controllers_and_arguments():
    ex = tracking("slew")
    compiled = rc.compile(ex.controller)
    with pytest.raises(InvalidParameterError):
        compiled.solve(np.zeros(2), v=[1.0])  # the model has no measured disturbance
    with pytest.raises(rc.errors.DimensionError):
        compiled.solve(np.zeros(2), r=np.ones((10, 2)))
    with pytest.raises(InvalidParameterError, match="LinearMPC"):
        rc.compile("not a controller")
    with pytest.raises(InvalidParameterError, match="prefix"):
        rc.compile(ex.controller, prefix="a b")


def test_pickles_as_its_controller_and_builds_into_out_dir(tmp_path):
    ex = double_integrator()
    compiled = rc.compile(ex.controller, out_dir=tmp_path, prefix="di")
    assert isinstance(compiled, CompiledMPC) and compiled.library.parent == tmp_path
    assert (tmp_path / "di.h").exists() and compiled.data_hash in (tmp_path / "di.h").read_text()
    clone = pickle.loads(pickle.dumps(compiled))
    assert clone.library != compiled.library
    x = np.array([4.0, -1.0])
    np.testing.assert_allclose(clone(x), compiled(x), atol=1e-12)
    np.testing.assert_allclose(compiled(x), tight(ex.controller)(x), atol=TIGHT_AGREEMENT)


def test_iteration_cap_gives_the_iteration_limit_status():
    ex = afti16("attack_limit")
    x, ref = np.array([0.0, 0.8, -0.3, 2.0]), np.array([0.0, 10.0])
    needed = rc.compile(ex.controller).solve(x, r=ref).iterations
    assert needed >= 2
    capped = rc.compile(ex.controller, max_iter=1)
    sol = capped.solve(x, r=ref)
    assert sol.status is rc.Status.ITERATION_LIMIT and not sol.usable and np.isnan(sol.u).all()
    with pytest.raises(SolverError, match="ITERATION_LIMIT"):
        capped(x, r=ref)


def test_bad_input_raises_the_controllers_errors():
    ex = afti16("attack_limit")
    compiled = rc.compile(ex.controller)
    with pytest.raises(rc.errors.DimensionError):
        compiled.solve(np.zeros(3))
    with pytest.raises(InvalidParameterError, match="finite"):
        compiled(np.array([np.nan, 0.0, 0.0, 0.0]))
    with pytest.raises(InvalidParameterError, match="finite"):
        compiled.solve(np.zeros(4), r=[np.inf, 0.0])
    with pytest.raises(UnknownParameterError):
        compiled.solve(np.zeros(4), ref=[0.0, 1.0])
    with pytest.raises(UnknownParameterError):
        rc.compile(ex.controller, float_typ="float")
    with pytest.raises(InvalidParameterError, match="output weight"):
        rc.compile(double_integrator("lqr").controller.replace(weights=rc.Weights(x=1.0, u=0.1))).solve(
            np.zeros(2), r=[1.0])
    # a list or scalar works like an array
    np.testing.assert_allclose(compiled([0.1, 0.2, 0.3, 0.4], r=[0.0, 10.0], u_prev=[1.0, 2.0]),
                               tight(ex.controller)(np.array([0.1, 0.2, 0.3, 0.4]), r=np.array([0.0, 10.0]),
                                                    u_prev=np.array([1.0, 2.0])), atol=TIGHT_AGREEMENT)


def test_public_callables_document_every_parameter():
    import inspect
    import re

    for obj in (rc.generate_c, rc.compile, CompiledMPC.solve, CompiledMPC.__call__):
        doc = inspect.getdoc(obj)
        section = doc.split("Parameters", 1)[1].split("Returns", 1)[0]
        documented = set()
        for line in section.splitlines():
            match = re.match(r"^([A-Za-z_][\w, ]*?)\s*:", line)
            if match:
                documented.update(n.strip() for n in match.group(1).split(","))
        params = [p.name for p in inspect.signature(obj).parameters.values()
                  if p.name != "self" and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)]
        assert set(params) <= documented, (obj, set(params) - documented)


def test_on_the_controller_base_copies_build_their_own_and_the_protocol_is_the_qp_s(tmp_path):
    """replace(), pickling and direct construction compile a copy in a fresh temporary directory (never into
    the original's out_dir, which a copy must not share); cost_terms/constraint_specs are the QP's; reset()
    also clears the C's warm start; the failure policy is the source controller's."""
    ex = double_integrator("state_constraint")
    ctrl = ex.controller.replace(on_failure="fallback")
    compiled = rc.compile(ctrl, out_dir=tmp_path, prefix="base")
    from recede._controller import is_controller

    assert is_controller(compiled) and compiled.on_failure == "fallback"
    assert compiled.params == {"controller": ctrl, "prefix": "base", "float_type": "double", "max_iter": None}
    single = compiled.replace(float_type="float")
    assert single.float_type == "float" and single.directory != tmp_path and single.prefix == "base"
    direct = CompiledMPC(ctrl, prefix="base")
    assert direct.directory != tmp_path and direct.directory.exists()
    x = np.array([3.0, 0.0])
    np.testing.assert_allclose(direct(x), compiled(x), atol=1e-12)
    np.testing.assert_allclose(single(x), compiled(x), atol=1e-4)
    terms, mine = ctrl.cost_terms(), compiled.cost_terms()
    assert terms.kind == mine.kind and set(terms.weights) == set(mine.weights)
    for name, W in terms.weights.items():
        np.testing.assert_array_equal(mine.weights[name], W)
    specs = [(s.signal, s.kind, s.lo, s.hi) for s in compiled.constraint_specs()]
    assert [(sig, kind) for sig, kind, _, _ in specs] == [(s.signal, s.kind) for s in ctrl.constraint_specs()]
    good = compiled.solve(x)
    shifted = compiled.solve(np.array([0.0, -5.0]))  # infeasible: the plan, shifted
    assert shifted.status is rc.Status.FALLBACK and shifted.cause is rc.Status.INFEASIBLE
    np.testing.assert_allclose(shifted.U[0], good.U[1], atol=1e-12)
    compiled.reset()  # the plan goes (the C's warm start too: see test_warm_start_changes_iterations_not_the_answer)
    held = compiled.solve(np.array([0.0, -5.0]))
    assert held.status is rc.Status.FALLBACK and "no earlier plan" in held.message
    with pytest.raises(InvalidParameterError, match="ExplicitMPC"):
        CompiledMPC(rc.ExplicitMPC(ex.controller.replace(horizon=2), region=rc.Box([-5, -5], [5, 5])))
