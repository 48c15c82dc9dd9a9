"""compile / generate_c of the controllers whose step is one QP in theta = x mapped to the move (tube, tightening,
robust, output-feedback tube, stochastic): the compiled C against the Python controller along closed loops, its
fallback, its C under sanitizers, and the controllers still refused (the disturbance-feedback MPC, whose Hessian is
only semidefinite, is in test_prox_c.py).

Tolerance: the Python robust controllers ask DAQP for primal_tol 1e-10 (``RobustCore``), the generated C for
``CODEGEN_PRIMAL_TOL`` (1e-10, relative to 1 + |b_i|). Where both end at the same active set they solve the same
equality-constrained QP and agree to rounding: 1e-9 is asked (measured today 2e-14 along the Mayne, tightening,
robust and stochastic loops). The output-feedback tube's QP (300 rows, many nearly parallel facets) has degenerate
steps where the two solvers stop at different active sets, each within its tolerance (one row violated by 1.5e-10 in
the C): there the plans differ by up to 7e-9 and the move by 8.5e-10 (measured), so its loop is held to
``TIGHT_AGREEMENT`` (1e-8, the generated C's agreement with a Python route at the same tolerance,
tests/support/tolerances.py).
"""

import pickle
import shutil
import subprocess

import numpy as np
import pytest
from support.robust_cases import case
from support.tolerances import TIGHT_AGREEMENT

import recede as rc
from recede.codegen import CFLAGS, CompiledMPC, CompiledRobustMPC, find_compiler
from recede.errors import InfeasibleError, InvalidParameterError

pytestmark = [pytest.mark.numerics,
              pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                 reason="no C compiler found")]

AGREE = 1e-9  # what the brief asks of states, moves and plans along the loops (see the module docstring)
STRICT = ("-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Wstrict-prototypes", "-Wmissing-prototypes",
          "-Wcast-qual", "-Wundef")
# (family, example): Mayne's double integrator for the tube and the tightening (RobustMPC's open-loop tightening
# has an empty terminal set there: A is unstable), the notes' stabilised one for RobustMPC
LOOPS = {"tube": (rc.TubeMPC, "mayne"), "tightening": (rc.ConstraintTighteningMPC, "mayne"),
         "robust": (rc.RobustMPC, "notes")}
START = {"robust": np.array([-3.0, 3.0])}  # the notes' x0 leaves RobustMPC's constraints inactive; this one does not


def controller(name, **kw):
    cls, example = LOOPS[name]
    c = case(example)
    return cls(c.plant, c.W, c.horizon, **c.kwargs(), **kw), c


def vertex_disturbances(c, steps, seed=0):
    V = c.W.vertices()
    return V[np.random.default_rng(seed).integers(len(V), size=steps)]


@pytest.fixture(scope="module", params=sorted(LOOPS))
def loop(request):
    ctrl, c = controller(request.param)
    return request.param, ctrl, rc.compile(ctrl, prefix=request.param), c, START.get(request.param, c.x0)


def test_closed_loop_equals_python_step_by_step(loop):
    """States, moves and statuses along the loop under vertex disturbances, and at each state the plan, the
    predictions, the cost and the active set of solve()."""
    name, ctrl, compiled, c, x0 = loop
    steps = 40
    w = vertex_disturbances(c, steps)
    py = rc.simulate(c.plant, ctrl, x0, steps, w=w)
    cc = rc.simulate(c.plant, compiled, x0, steps, w=w)
    assert list(cc.status) == list(py.status) and all(s is rc.Status.OPTIMAL for s in py.status)
    scale = max(1.0, float(np.abs(py.x).max()))
    np.testing.assert_allclose(cc.u, py.u, rtol=0, atol=AGREE)
    np.testing.assert_allclose(cc.x, py.x, rtol=0, atol=AGREE * scale)
    assert np.abs(py.u).max() > 0.3  # the loops do move (Mayne's reaches |u| = 1)
    compiled.reset()
    constrained = 0
    for x in py.x[:steps]:
        a, b = ctrl.solve(x), compiled.solve(x)
        assert b.status is a.status is rc.Status.OPTIMAL
        np.testing.assert_allclose(b.u, a.u, rtol=0, atol=AGREE)
        np.testing.assert_allclose(b.U, a.U, rtol=0, atol=AGREE)
        np.testing.assert_allclose(b.X, a.X, rtol=0, atol=AGREE * scale)
        np.testing.assert_allclose(b.Y, a.Y, rtol=0, atol=AGREE * scale)
        assert b.cost == pytest.approx(a.cost, rel=AGREE, abs=AGREE)
        assert b.active_set == a.active_set
        constrained += len(a.active_set) > 0
        np.testing.assert_allclose(compiled(x), a.u, rtol=0, atol=AGREE)
    assert constrained >= 3  # the constraints bite along the loop, so the active-set path is exercised


def test_tube_move_is_nominal_input_plus_feedback_and_keeps_the_tube():
    """Mayne's law from the C: u = ubar_0 + K (x - xbar_0), x in xbar_0 + E, |u| <= 1 and x2 <= 2 throughout."""
    ctrl, c = controller("tube")
    compiled = rc.compile(ctrl, prefix="mayne")
    x = c.x0.copy()
    for w in vertex_disturbances(c, 40, seed=3):
        sol = compiled.solve(x)
        assert sol.ok
        np.testing.assert_allclose(sol.u, sol.U[0] + ctrl.K @ (x - sol.X[0]), rtol=0, atol=1e-12)
        assert ctrl.error_set.contains(x - sol.X[0], tol=1e-7)
        assert abs(sol.u[0]) <= 1 + 1e-9
        x = c.plant.A @ x + c.plant.B @ sol.u + w
        assert x[1] <= 2 + 1e-9
    assert ctrl.error_set.contains(x, tol=1e-7)  # converged into E


@pytest.mark.parametrize("name", sorted(LOOPS))
def test_float_build_agrees_to_1e4_relative(name):
    ctrl, c = controller(name)
    compiled = rc.compile(ctrl, float_type="float")
    w = vertex_disturbances(c, 30)
    x0 = START.get(name, c.x0)
    py = rc.simulate(c.plant, ctrl, x0, 30, w=w)
    cc = rc.simulate(c.plant, compiled, x0, 30, w=w)
    assert list(cc.status) == list(py.status)
    assert np.abs(cc.u - py.u).max() <= 1e-4 * max(1.0, float(np.abs(py.u).max()))


@pytest.mark.parametrize("name", ["tube", "tightening", "robust"])
def test_fallback_replays_the_plan_as_python_does(name):
    """An infeasible state after an optimal one: the same FALLBACK move and shifted plan as the Python controller
    (with the plan's feedback for the tube and the tightening, open loop for RobustMPC), K x beyond the horizon;
    reset() forgets the plan (and the C's warm start)."""
    ctrl, c = controller(name, on_failure="fallback")
    compiled = rc.compile(ctrl)
    far = np.array([40.0, 40.0])  # outside X: infeasible
    ctrl.solve(c.x0), compiled.solve(c.x0)
    for age in range(1, c.horizon + 2):
        x = far * (1 + 0.01 * age)
        a, b = ctrl.solve(x), compiled.solve(x)
        assert b.status is a.status is rc.Status.FALLBACK and b.cause is rc.Status.INFEASIBLE
        np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-9 * np.abs(a.u).max())
        np.testing.assert_allclose(b.U, a.U, rtol=0, atol=AGREE)
        np.testing.assert_allclose(b.X, a.X, rtol=0, atol=AGREE * 10)
        np.testing.assert_allclose(compiled(x * 1.001), ctrl(x * 1.001), rtol=0, atol=1e-9 * np.abs(a.u).max())
    compiled.reset()
    held = compiled.solve(far)
    assert held.status is rc.Status.INFEASIBLE and "no earlier plan" in held.message


def test_raise_policy_and_argument_checks():
    ctrl, c = controller("tube")
    compiled = rc.compile(ctrl)
    far = np.array([40.0, 40.0])
    assert compiled.solve(far).status is rc.Status.INFEASIBLE is ctrl.solve(far).status
    with pytest.raises(InfeasibleError):
        compiled(far)
    with pytest.raises(InvalidParameterError, match="r and v must be None"):
        compiled.solve(c.x0, r=[0.0, 0.0])
    with pytest.raises(rc.errors.DimensionError, match=r"x of CompiledRobustMPC.solve must have shape \(2,\)"):
        compiled.solve([1.0, 2.0, 3.0])
    with pytest.raises(InvalidParameterError, match="must be finite"):
        compiled.solve([np.nan, 0.0])
    with pytest.raises(rc.errors.DimensionError, match="u_prev"):
        compiled.solve(c.x0, u_prev=[0.0, 0.0])


def test_copies_compile_their_own_and_agree():
    ctrl, c = controller("tube")
    compiled = rc.compile(ctrl, prefix="tcopy")
    clone = pickle.loads(pickle.dumps(compiled))
    assert isinstance(clone, CompiledRobustMPC) and clone.library != compiled.library
    x = np.array([-3.0, 0.5])
    np.testing.assert_allclose(clone(x), compiled(x), rtol=0, atol=1e-15)
    assert compiled.replace(float_type="float").float_type == "float"
    assert (compiled.nx, compiled.nu, compiled.ny, compiled.horizon) == (2, 1, 2, 9)
    np.testing.assert_array_equal(compiled.K, ctrl.K)
    assert compiled.export().qp is ctrl.qp and compiled.cost_terms().weights.keys() == ctrl.cost_terms().weights.keys()
    with pytest.raises(InvalidParameterError, match="CompiledRobustMPC"):
        CompiledMPC(ctrl)
    with pytest.raises(InvalidParameterError, match="CompiledMPC"):
        CompiledRobustMPC(rc.LinearMPC(c.plant, 5, weights=rc.Weights(x=[1.0, 1.0], u=1.0)))


def test_generated_c_is_strict_clean_and_carries_the_move_map(tmp_path):
    ctrl, _ = controller("tube")
    files = rc.generate_c(ctrl, tmp_path, prefix="tube")
    assert set(files) == {"header", "data_header", "data", "solver"}
    header = files["header"].read_text()
    assert "from TubeMPC" in header and "u = S z + T x + c" in header and "tube_solve_move(" in header
    data = files["data"].read_text()
    assert "tube_data_move_S[11]" in data and "tube_data_move_T[2]" in data
    command = [find_compiler(), *CFLAGS, *STRICT, "-c", str(files["solver"]), str(files["data"]), f"-I{tmp_path}"]
    done = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr


DRIVER = r"""
#include <stdio.h>
#include "san.h"

static const san_float xs[][%(width)s] = {%(states)s};

int main(void)
{
    san_float u[SAN_NU], z[SAN_NZ];
    int i, k;
    for (k = 0; k < (int)(sizeof xs / sizeof xs[0]); ++k) {
        /* one call per sample (an observer advances at each): the step and the plan-and-move API in turn */
        int status = k %% 2 == 0 ? san_step(xs[k], NULL, NULL, u) : san_solve_move(xs[k], NULL, 1, NULL, NULL, 1, z, u);
        printf("%%d", status);
        for (i = 0; i < SAN_NU; ++i) {
            printf(" %%.17g", status == SAN_OPTIMAL ? (double)u[i] : 0.0);
        }
        printf(" %%s\n", san_status_message(status));
    }
    san_reset();
    return 0;
}
"""


@pytest.mark.parametrize("name", ["tube", "output_feedback"])
def test_runs_clean_under_sanitizers(tmp_path, name):
    """The C along the Python closed loop under ASan/UBSan (as test_generate.py runs the LinearMPC's): the tube's at
    its states, plus an infeasible one; the output-feedback tube's at its measurements, its observer in the C."""
    if name == "tube":
        ctrl, c = controller("tube")
        sim = rc.simulate(c.plant, ctrl, c.x0, 25, w=vertex_disturbances(c, 25))
        rows_in, expected, width, tol = [*sim.x[:25], np.array([40.0, 40.0])], sim.u[:25, 0], "SAN_NX", AGREE
    else:
        ctrl = output_feedback()
        loop = measured_loop(ctrl, ctrl, 25, give_u_prev=False)  # the C's observer uses its own last move too
        rows_in, expected, width, tol = [s[5] for s in loop], np.array([s[1][0] for s in loop]), "SAN_NYM", \
            TIGHT_AGREEMENT
    files = rc.generate_c(ctrl, tmp_path, prefix="san")
    rows = ", ".join("{" + ", ".join(f"{v:.17e}" for v in x) + "}" for x in rows_in)
    (tmp_path / "main.c").write_text(DRIVER % {"states": rows, "width": width})
    exe = tmp_path / "driver"
    sources = [str(f) for f in files.values() if f.suffix == ".c"]
    command = [find_compiler(), *CFLAGS, "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
               "-o", str(exe), str(tmp_path / "main.c"), *sources, "-lm", f"-I{tmp_path}"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0 and "sanitize" in done.stderr:
        pytest.skip(f"the compiler has no sanitizer runtime: {done.stderr[:200]}")
    assert done.returncode == 0, done.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "runtime error" not in out.stderr and "ERROR" not in out.stderr, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == len(rows_in)
    n = len(expected)
    assert all(line.split()[0] == "0" and line.endswith("optimal") for line in lines[:n])
    if name == "tube":
        assert lines[-1].split()[0] == "1" and "infeasible" in lines[-1]
    moves = np.array([float(line.split()[1]) for line in lines[:n]])
    np.testing.assert_allclose(moves, expected, rtol=0, atol=tol)


def test_the_families_not_generated_are_refused_with_what_is_accepted():
    """ScenarioMPC's theta holds a tightening drawn from samples at each step."""
    from controllers.examples import EXAMPLES

    ctrl = next(ex.make for ex in EXAMPLES if ex.name == "ScenarioMPC")()
    with pytest.raises(InvalidParameterError, match=r"TubeMPC, ConstraintTighteningMPC, RobustMPC"):
        rc.compile(ctrl)


def output_feedback(**kw):
    """The notes' output-feedback example (tests/mpc/robust/test_output_feedback.py): y = x1 + noise."""
    plant = rc.LinearSystem([[1, 1], [0, 1]], [[1], [0.5]], C=[[1, 0]], dt=1.0)
    return rc.OutputFeedbackTubeMPC(plant, rc.Box([-0.01, -0.01], [0.01, 0.01]), rc.Box([-0.01], [0.01]), 10,
                                    weights=rc.Weights(x=[1, 1], u=[10], terminal="lqr"),
                                    constraints=rc.Constraints(u=(-1, 1), x=(-5, 5)), **kw)


def measured_loop(ctrl, design, steps, give_u_prev, seed=1):
    """The closed loop of ctrl under the vertex disturbances and noise of design: per step (status, u, estimate, X,
    cost, y)."""
    plant = design.model
    rng = np.random.default_rng(seed)
    VW, VV = design.disturbance.vertices(), design.noise.vertices()
    x, u, out = np.array([-3.0, 1.0]), None, []
    for _ in range(steps):
        y = plant.C @ x + VV[rng.integers(len(VV))]
        sol = ctrl.solve(y, u_prev=u if give_u_prev else None)
        out.append((sol.status, sol.u, ctrl.estimate, sol.X, sol.cost, y))
        u = sol.u
        x = plant.A @ x + plant.B @ u + VW[rng.integers(len(VW))]
    return out


@pytest.mark.parametrize("give_u_prev", [True, False], ids=["u_prev", "own_last_move"])
def test_output_feedback_tube_observer_runs_in_c(give_u_prev):
    """The Luenberger observer in the C (x_hat0 first, then A x_hat + B u + L (y_last - C x_hat)), the QP at its
    estimate and the move u = ubar_0 + K (x_hat - xbar_0): statuses, moves, estimates, plans and costs as Python's,
    with u_prev given or the observer's own last move; reset() starts over from x_hat0."""
    ctrl = output_feedback()
    compiled = rc.compile(ctrl, prefix="oft")
    assert compiled.measures_outputs
    py, cc = measured_loop(ctrl, ctrl, 30, give_u_prev), measured_loop(compiled, ctrl, 30, give_u_prev)
    assert [s[0] for s in cc] == [s[0] for s in py] and all(s[0] is rc.Status.OPTIMAL for s in py)
    for a, b in zip(py, cc):
        np.testing.assert_allclose(b[1], a[1], rtol=0, atol=TIGHT_AGREEMENT)
        np.testing.assert_allclose(b[2], a[2], rtol=0, atol=TIGHT_AGREEMENT)
        np.testing.assert_allclose(b[3], a[3], rtol=0, atol=TIGHT_AGREEMENT * 5)  # |X| <= 5
        assert b[4] == pytest.approx(a[4], rel=TIGHT_AGREEMENT, abs=TIGHT_AGREEMENT)
    assert max(abs(s[1][0]) for s in py) > 0.9  # the input bound is reached
    np.testing.assert_array_equal(py[0][2], ctrl.x_hat0)
    compiled.reset()
    compiled.solve(cc[5][5])
    np.testing.assert_array_equal(compiled.estimate, ctrl.x_hat0)  # reset: the first call plans at x_hat0 again
    with pytest.raises(rc.errors.DimensionError, match="y"):
        compiled.solve([1.0, 2.0])


def test_output_feedback_tube_c_is_strict_clean_with_its_observer(tmp_path):
    files = rc.generate_c(output_feedback(), tmp_path, prefix="oft")
    assert set(files) == {"header", "data_header", "data", "solver", "observer"}
    header = files["header"].read_text()
    assert "#define OFT_OBSERVER 1 " in header and "oft_estimate(" in header and "x_hat0" in header
    assert "oft_data_obs_L[2]" in files["data"].read_text()
    command = [find_compiler(), *CFLAGS, *STRICT, "-c", *(str(f) for k, f in files.items() if f.suffix == ".c"),
               f"-I{tmp_path}"]
    done = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr


def stochastic(**kw):
    """tests/mpc/stochastic/test_stochastic.py's example: the speed chance constraint P[x2 <= 0.5] >= 0.9."""
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], dt=1.0)
    return rc.StochasticMPC(plant, rc.Gaussian([0.0, 0.0], np.diag([0.02**2, 0.05**2])), 8, risk=0.1,
                            constraints=rc.Constraints(u=(-1.0, 1.0), x=([-10.0, -10.0], [10.0, 0.5])),
                            weights=rc.Weights(x=[1.0, 1.0], u=1.0, terminal="lqr"), **kw)


@pytest.mark.parametrize("initialization", ["indirect", "reset"])
def test_stochastic_nominal_state_runs_in_c(initialization):
    """The C carries the nominal state z_0 and the error age (theta = (x, z_0, tau(age))), tries z_0 = x first
    without one (or always, with "reset") and else the carried one, as StochasticMPC does: statuses, moves, states,
    predicted means, costs and active sets along a loop under sampled disturbances, with a kick at step 12 that
    leaves z_0 = x infeasible (the carried nominal state plans instead); reset() starts over at z_0 = x."""
    ctrl = stochastic(initialization=initialization)
    compiled = rc.compile(ctrl)
    plant = ctrl.model
    w = np.random.default_rng(0).multivariate_normal([0.0, 0.0], np.diag([0.02**2, 0.05**2]), size=30)
    w[12] += [0.0, 1.5]  # x2 jumps above the speed limit: no plan from z_0 = x
    loops = []
    for c in (ctrl, compiled):
        x, rows = np.array([-3.0, 0.0]), []
        for t in range(30):
            sol = c.solve(x)
            rows.append((sol.status, x, sol.u, sol.U, sol.X, sol.cost, sol.active_set))
            x = plant.A @ x + plant.B @ sol.u + w[t]
        loops.append(rows)
    constrained = 0
    for a, b in zip(*loops):
        assert b[0] is a[0] is rc.Status.OPTIMAL
        for k in (1, 2, 3, 4):
            np.testing.assert_allclose(b[k], a[k], rtol=0, atol=AGREE * 10)  # |x| <= 3
        assert b[5] == pytest.approx(a[5], rel=AGREE, abs=AGREE) and b[6] == a[6]
        constrained += len(a[6]) > 0
    assert constrained >= 3
    x_kick = loops[0][13][1]  # solved from the carried nominal state: from z_0 = x it is infeasible ...
    assert x_kick[1] > 0.5 and ctrl.replace().solve(x_kick).status is rc.Status.INFEASIBLE
    ctrl.reset()
    compiled.reset()
    assert compiled.solve(x_kick).status is ctrl.solve(x_kick).status is rc.Status.INFEASIBLE  # ... as after reset()
    ctrl.reset()
    compiled.reset()
    a, b = ctrl.solve(loops[0][5][1]), compiled.solve(loops[0][5][1])
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=AGREE)
    fresh = ctrl.replace().solve(loops[0][5][1])  # planned from z_0 = x, as a new controller does
    np.testing.assert_allclose(b.U, fresh.U, rtol=0, atol=AGREE)


def test_stochastic_with_fallback_is_refused_with_a_fix():
    with pytest.raises(InvalidParameterError, match="on_failure='raise'"):
        rc.compile(stochastic(on_failure="fallback"))
