"""compile / generate_c of a QP whose Hessian is only positive semidefinite: proximal-point iterations in the C
(``recede.codegen._prox_c``) for DisturbanceFeedbackMPC (its feedback gains and LP-duality multipliers carry no cost)
and for a TubeMPC with a zonotopic error set (its generator coefficients carry none).

References and tolerances. The move is unique (DisturbanceFeedbackMPC's u = v_0: the nominal cost is strictly convex
in v), the rest of the QP solution is not, so a move is compared with an exact solve of the exported QP by an
independent solver: Clarabel (interior point, through cvxpy) at tolerance 1e-13, whose move agrees with its own
1e-14 solve to about 1e-12 on these QPs (at 1e-12 it was off by up to 2.2e-10). The brief's 1e-9 (``AGREE``) is asked
of the generated C against it (measured 3e-12 along the loops). Python's DisturbanceFeedbackMPC with solver="daqp"
(DAQP's own proximal iterations at eps_prox 1e-6, primal_tol 1e-10) is held to TIGHT_AGREEMENT (1e-8; measured
1.3e-9), with the default solver="osqp" (eps 1e-8, polished; where polishing fails the ADMM point stays) to
100 OSQP_EPS = 1e-6 (measured 1.5e-7). The plan z of the C is checked to be a solution: every row of the exported QP
holds to AGREE (its gains then make a robustly feasible policy), its cost equals the reference's.
"""

import ctypes
import shutil
import subprocess

import cvxpy as cp
import numpy as np
import pytest
from support.robust_cases import case
from support.tolerances import OSQP_EPS, TIGHT_AGREEMENT

import recede as rc
from recede.codegen import CFLAGS, build_library, find_compiler
from recede.codegen._c_text import fill_template
from recede.codegen._move_c import MOVE_STEP_TEMPLATE
from recede.codegen._prox_c import PROX_CORE
from recede.codegen._solver_c import SOLVER_CORE
from recede.errors import InvalidParameterError, SolverError

pytestmark = [pytest.mark.numerics,
              pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                 reason="no C compiler found")]

AGREE = 1e-9  # what the brief asks of the C's move against an exact reference (see the module docstring)
OSQP_AGREEMENT = 100 * OSQP_EPS
STRICT = ("-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Wstrict-prototypes", "-Wmissing-prototypes",
          "-Wcast-qual", "-Wundef")
X_MAX, U_MAX = 5.0, 1.0  # the notes' case: |x|_inf <= 5, |u| <= 1


class ExactReference:
    """The exported QP at theta = x solved by Clarabel at 1e-13 (cvxpy, a Parameter for theta): ``(u, cost)``."""

    def __init__(self, ctrl):
        export = ctrl.export()
        qp, move = export.qp, export.extra["move"]
        A, H = (np.asarray(m.toarray() if hasattr(m, "toarray") else m) for m in (qp.A, qp.H))
        self.A = A
        self.qp, self.move, self.expressions, self.N = qp, move, export.expressions, export.horizon
        self.theta, self.z = cp.Parameter(qp.n_parameters), cp.Variable(qp.n_variables)
        theta, z = self.theta, self.z
        eq, upper, lower = qp.equality, ~qp.equality & np.isfinite(qp.wu), ~qp.equality & np.isfinite(qp.wl)
        cons = [A[eq] @ z == qp.wu[eq] + qp.Su[eq] @ theta]
        if upper.any():
            cons.append(A[upper] @ z <= qp.wu[upper] + qp.Su[upper] @ theta)
        if lower.any():
            cons.append(A[lower] @ z >= qp.wl[lower] + qp.Sl[lower] @ theta)
        for bound, sign in ((qp.lb, 1.0), (qp.ub, -1.0)):
            keep = np.isfinite(bound)
            if keep.any():
                cons.append(sign * z[keep] >= sign * bound[keep])
        cost = 0.5 * cp.quad_form(z, cp.psd_wrap(H)) + (qp.f0 + theta @ qp.F) @ z
        self.problem = cp.Problem(cp.Minimize(cost), cons)

    def __call__(self, x):
        self.theta.value = x
        self.problem.solve(solver="CLARABEL", tol_gap_abs=1e-13, tol_gap_rel=1e-13, tol_feas=1e-13,
                           tol_ktratio=1e-13, max_iter=500)
        assert self.problem.status == "optimal", self.problem.status
        qp = self.qp
        u = self.move.S @ self.z.value + self.move.T @ x + self.move.c
        return u, float(self.problem.value + 0.5 * x @ qp.Y @ x + qp.y0 @ x + qp.c0)

    def plan(self, x):
        """The nominal plan ``U (N, nu)`` and predictions ``X (N+1, nx)`` of the last solve (at theta = x)."""
        z = self.z.value
        U, X = (self.expressions[k].S @ z + self.expressions[k].T @ x + self.expressions[k].c for k in ("U", "X"))
        return U.reshape(self.N, -1), X.reshape(self.N + 1, -1)

    def violation(self, z, x):
        """The largest violation of a row or bound of the exported QP by z at theta = x."""
        qp = self.qp
        _, lower, upper = qp.vectors(x)
        Az = self.A @ z
        parts = [Az - upper, lower - Az, qp.lb - z, z - qp.ub]
        return float(max(np.max(np.where(np.isfinite(p), p, -np.inf)) for p in parts))


class CSteps:
    """The generated C called directly (ctypes): ``<prefix>_solve_move`` gives (status, u, z), and the counters."""

    def __init__(self, library, prefix, nx, nu, nz):
        self.lib, self.p = ctypes.CDLL(str(library)), prefix
        self.x, self.z, self.u = np.zeros(nx), np.zeros(nz), np.zeros(nu)
        getattr(self.lib, f"{prefix}_prox_iterations").restype = ctypes.c_int

    def __call__(self, x):
        self.x[:] = x
        ptr = [ctypes.c_void_p(a.ctypes.data) for a in (self.x, self.z, self.u)]
        status = getattr(self.lib, f"{self.p}_solve_move")(ptr[0], None, 1, None, None, 1, ptr[1], ptr[2])
        return status, self.u.copy(), self.z.copy()

    def outer(self):
        return int(getattr(self.lib, f"{self.p}_prox_iterations")())

    def reset(self):
        getattr(self.lib, f"{self.p}_reset")()


def notes(**kw):
    c = case("notes", horizon=4)
    return rc.DisturbanceFeedbackMPC(c.plant, c.W, c.horizon, **c.kwargs(), **kw), c


def starts(ctrl, c):
    """The notes' x0 and 0.98 times the vertices of the feasible set with x1 > 0 (the problem is symmetric): from
    there the input bound and the robust rows bite."""
    F = ctrl.feasible_set(rc.Box(-6 * np.ones(2), 6 * np.ones(2)))
    return [c.x0] + [0.98 * v for v in F.vertices() if v[0] > 0]


def vertex_disturbances(c, steps, seed):
    V = c.W.vertices()
    return V[np.random.default_rng(seed).integers(len(V), size=steps)]


@pytest.fixture(scope="module")
def dfc():
    ctrl, c = notes()
    compiled = rc.compile(ctrl, prefix="dfc")
    return ctrl, c, compiled, ExactReference(ctrl)


def test_moves_along_closed_loops_equal_an_exact_reference(dfc):
    """Closed loops of the generated C from the feasible set's corners under vertex disturbances: at each state the
    move equals the exact reference (AGREE) and Python's DAQP and OSQP routes (their tolerances), the plan z is a
    solution of the exported QP (rows to AGREE, cost), and the loop keeps |x| <= 5 and |u| <= 1."""
    ctrl, c, compiled, exact = dfc
    daqp = ctrl.replace(solver="daqp")
    export = ctrl.export()
    qp, nz = export.qp, export.qp.n_variables
    equality_rows = {nz + k for k in np.flatnonzero(qp.equality)}
    run = CSteps(compiled.library, "dfc", 2, 1, nz)
    errors, outer, biting = [], [], 0
    for i, x0 in enumerate(starts(ctrl, c)):
        run.reset()
        x = x0.copy()
        for w in vertex_disturbances(c, 10, seed=i):
            status, u, z = run(x)
            assert status == 0
            outer.append(run.outer())
            u_ref, cost_ref = exact(x)
            errors.append(float(np.abs(u - u_ref).max()))
            assert exact.violation(z, x) <= AGREE
            assert qp.objective(z, x) == pytest.approx(cost_ref, rel=AGREE, abs=AGREE)
            np.testing.assert_allclose(u, daqp.solve(x).u, rtol=0, atol=TIGHT_AGREEMENT)
            np.testing.assert_allclose(u, ctrl.solve(x).u, rtol=0, atol=OSQP_AGREEMENT)
            sol = compiled.solve(x)  # the wrapper: the same C, its move and the plan's active set
            np.testing.assert_allclose(sol.u, u, rtol=0, atol=AGREE)
            biting += any(j >= nz and j not in equality_rows for j in sol.active_set)
            assert abs(u[0]) <= U_MAX + 1e-9
            x = c.plant.A @ x + c.plant.B @ u + w
            assert np.abs(x).max() <= X_MAX + 1e-9
    assert max(errors) <= AGREE
    assert biting >= 8  # input bounds or robust rows active at these steps: the active-set path is exercised
    assert max(outer) < 1000 and min(outer) >= 2  # converged, and it took the proximal iterations to say so


def test_solve_and_simulate_match_python(dfc):
    """The compiled controller in simulate under vertex disturbances: statuses, moves and states as Python's DAQP
    route; its Solution: the nominal plan v (unique), its predictions and its cost as the exact reference's (DAQP's
    later v_k are off by up to 5e-7 at these states, the C's by 1e-10)."""
    ctrl, c, compiled, exact = dfc
    daqp = ctrl.replace(solver="daqp")
    x0 = starts(ctrl, c)[1]
    w = vertex_disturbances(c, 20, seed=7)
    compiled.reset()
    py, cc = rc.simulate(c.plant, daqp, x0, 20, w=w), rc.simulate(c.plant, compiled, x0, 20, w=w)
    assert list(cc.status) == list(py.status) and all(s is rc.Status.OPTIMAL for s in py.status)
    np.testing.assert_allclose(cc.u, py.u, rtol=0, atol=TIGHT_AGREEMENT)
    np.testing.assert_allclose(cc.x, py.x, rtol=0, atol=TIGHT_AGREEMENT * X_MAX)
    assert np.abs(py.u).max() > 0.9  # the loop moves hard (the first moves reach 0.987)
    for x in py.x[:5]:
        b = compiled.solve(x)
        cost = exact(x)[1]
        U, X = exact.plan(x)
        np.testing.assert_allclose(b.U, U, rtol=0, atol=AGREE)
        np.testing.assert_allclose(b.X, X, rtol=0, atol=AGREE * X_MAX)
        np.testing.assert_allclose(b.Y, X, rtol=0, atol=AGREE * X_MAX)  # C = I
        assert b.cost == pytest.approx(cost, rel=AGREE)
        assert "proximal iterations" in b.message and b.iterations >= 0


def test_float_build_agrees_to_1e4_relative(dfc):
    ctrl, c, _, exact = dfc
    compiled = rc.compile(ctrl, float_type="float")
    worst = 0.0
    for i, x0 in enumerate(starts(ctrl, c)[:3]):
        compiled.reset()
        x = x0.copy()
        for w in vertex_disturbances(c, 8, seed=i):
            sol = compiled.solve(x)
            assert sol.status is rc.Status.OPTIMAL
            worst = max(worst, float(np.abs(sol.u - exact(x)[0]).max()))
            x = c.plant.A @ x + c.plant.B @ sol.u + w
    assert worst <= 1e-4 * U_MAX  # measured 7.7e-6


def test_fallback_plays_the_plans_disturbance_feedback():
    """An infeasible state after an optimal one: FALLBACK as in Python, with the move v_age + sum_j M_{age,j} w_j of
    the C's own plan (its gains, read by the controller's feedback(), need not equal Python's: they are not unique),
    the disturbances recovered from the states and moves since; K x beyond the horizon; the nominal plan v, which is
    unique, as Python's; reset() forgets the plan."""
    ctrl, c = notes(on_failure="fallback")
    compiled = rc.compile(ctrl)
    A, B, N = c.plant.A, c.plant.B, c.horizon
    first = compiled.solve(c.x0)
    np.testing.assert_allclose(first.u, ctrl.solve(c.x0).u, rtol=0, atol=OSQP_AGREEMENT)
    M = ctrl.feedback(compiled._memory.plan.z)
    assert np.abs(M).max() > 0.1  # the plan feeds back, so the checks below can fail
    states, moves = [c.x0], [first.u]
    for age in range(1, N + 2):
        x = np.array([40.0 + age, 40.0])  # outside X: infeasible
        a, b = ctrl.solve(x), compiled.solve(x)
        assert b.status is a.status is rc.Status.FALLBACK and b.cause is rc.Status.INFEASIBLE
        states.append(x)
        if age < N:
            u = first.U[age] + sum(M[age, j] @ (states[j + 1] - A @ states[j] - B @ moves[j]) for j in range(age))
            np.testing.assert_allclose(b.u, u, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(b.U, a.U, rtol=0, atol=OSQP_AGREEMENT)
        else:
            np.testing.assert_allclose(b.u, ctrl.K @ x, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(b.u, a.u, rtol=1e-12, atol=1e-12)
        moves.append(b.u)
    compiled.reset()
    held = compiled.solve(np.array([40.0, 40.0]))
    assert held.status is rc.Status.INFEASIBLE and "no earlier plan" in held.message


def test_iteration_caps_give_iteration_limit_and_no_move(tmp_path, dfc):
    """MAX_ITER caps the active-set iterations of a step, PROX_MAX_OUTER its proximal iterations: either gives
    ITERATION_LIMIT and leaves u unchanged (a capped solve is never a move)."""
    ctrl, c, _, _ = dfc
    x = starts(ctrl, c)[1]
    capped = rc.compile(ctrl, max_iter=5)
    assert capped.solve(x).status is rc.Status.ITERATION_LIMIT
    with pytest.raises(SolverError):
        capped(x)
    files = rc.generate_c(ctrl, tmp_path, prefix="cap")
    header = files["header"].read_text()
    assert "#define CAP_PROX_MAX_OUTER 1000 " in header
    files["header"].write_text(header.replace("#define CAP_PROX_MAX_OUTER 1000 ", "#define CAP_PROX_MAX_OUTER 1 "))
    run = CSteps(build_library([files["solver"], files["data"]], tmp_path / "libcap.so"), "cap", 2, 1,
                 ctrl.export().qp.n_variables)
    run.u[:] = 123.0
    status, u, _ = run(x)
    assert status == 2 and run.outer() == 1 and u[0] == 123.0


def test_generated_c_is_the_proximal_solver_and_strict_clean(tmp_path, dfc):
    """A semidefinite QP gets the proximal solver file and its macros; a positive definite one (TubeMPC) the plain
    file, unchanged; both float types build with the strict warnings."""
    ctrl, c, _, _ = dfc
    for float_type in ("double", "float"):
        out = tmp_path / float_type
        files = rc.generate_c(ctrl, out, prefix="sd", float_type=float_type)
        assert files["solver"].read_text() == fill_template(PROX_CORE + MOVE_STEP_TEMPLATE, "sd")
        header = files["header"].read_text()
        assert "#define SD_PROX_EPS" in header and "sd_prox_iterations(void)" in header
        assert "sd_data_twin[" in files["data"].read_text()
        command = [find_compiler(), *CFLAGS, *STRICT, "-c", str(files["solver"]), str(files["data"]), f"-I{out}"]
        done = subprocess.run(command, capture_output=True, text=True, cwd=out)
        assert done.returncode == 0, done.stderr
    tube = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    files = rc.generate_c(tube, tmp_path / "pd", prefix="pd")
    assert files["solver"].read_text() == fill_template(SOLVER_CORE + MOVE_STEP_TEMPLATE, "pd")
    assert "PROX" not in files["header"].read_text() and "twin" not in files["data"].read_text()


DRIVER = r"""
#include <stdio.h>
#include "san.h"

static const san_float xs[][SAN_NX] = {%(states)s};

int main(void)
{
    san_float u[SAN_NU], z[SAN_NZ];
    int i, k;
    for (k = 0; k < (int)(sizeof xs / sizeof xs[0]); ++k) {
        int status = k %% 2 == 0 ? san_step(xs[k], NULL, NULL, u) : san_solve_move(xs[k], NULL, 1, NULL, NULL, 1, z, u);
        printf("%%d %%d", status, san_prox_iterations());
        for (i = 0; i < SAN_NU; ++i) {
            printf(" %%.17g", status == SAN_OPTIMAL ? (double)u[i] : 0.0);
        }
        printf(" %%s\n", san_status_message(status));
    }
    san_reset();
    return 0;
}
"""


def test_runs_clean_under_sanitizers(tmp_path, dfc):
    """The C along a Python closed loop (DAQP route) and at an infeasible state under ASan/UBSan, as the other
    compiled controllers' tests run theirs."""
    ctrl, c, _, _ = dfc
    daqp = ctrl.replace(solver="daqp")
    sim = rc.simulate(c.plant, daqp, starts(ctrl, c)[1], 12, w=vertex_disturbances(c, 12, seed=2))
    rows_in = [*sim.x[:12], np.array([40.0, 40.0])]
    files = rc.generate_c(ctrl, tmp_path, prefix="san")
    rows = ", ".join("{" + ", ".join(f"{v:.17e}" for v in x) + "}" for x in rows_in)
    (tmp_path / "main.c").write_text(DRIVER % {"states": rows})
    exe = tmp_path / "driver"
    command = [find_compiler(), *CFLAGS, "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
               "-o", str(exe), str(tmp_path / "main.c"), str(files["solver"]), str(files["data"]), "-lm",
               f"-I{tmp_path}"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0 and "sanitize" in done.stderr:
        pytest.skip(f"the compiler has no sanitizer runtime: {done.stderr[:200]}")
    assert done.returncode == 0, done.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "runtime error" not in out.stderr and "ERROR" not in out.stderr, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == len(rows_in)
    assert all(line.split()[0] == "0" and line.endswith("optimal") for line in lines[:-1])
    assert lines[-1].split()[0] == "1" and "infeasible" in lines[-1]
    moves = np.array([float(line.split()[2]) for line in lines[:-1]])
    np.testing.assert_allclose(moves, sim.u[:12, 0], rtol=0, atol=TIGHT_AGREEMENT)


def test_zonotopic_tube_is_generated_with_the_same_iterations():
    """A TubeMPC beyond three states keeps its error set as a zonotope (generator coefficients without cost): its move
    u = ubar_0 + K (x - xbar_0) is unique, so its C takes the proximal path too. Along a loop under vertex
    disturbances the move equals the exact reference (AGREE) and Python's TubeMPC (DAQP at primal_tol 1e-10, itself
    3.9e-9 from the reference: TIGHT_AGREEMENT)."""
    c = case("four")
    tube = rc.TubeMPC(c.plant, c.W, c.horizon, **c.kwargs())
    assert isinstance(tube.error_set, rc.sets.Zonotope)
    compiled = rc.compile(tube)
    exact = ExactReference(tube)
    x = c.x0.copy()
    for w in vertex_disturbances(c, 12, seed=0):
        sol = compiled.solve(x)
        assert sol.status is rc.Status.OPTIMAL, sol.message
        np.testing.assert_allclose(sol.u, exact(x)[0], rtol=0, atol=AGREE)
        np.testing.assert_allclose(sol.u, tube.solve(x).u, rtol=0, atol=TIGHT_AGREEMENT)
        x = c.plant.A @ x + c.plant.B @ sol.u + w
        assert np.abs(x).max() <= 4 + 1e-9


def test_a_semidefinite_qp_is_refused_unless_its_move_is_unique(tmp_path):
    """A move that reads a variable without cost (here a feedback gain) is not unique on the solution set: refused,
    saying so; a LinearMPC with a semidefinite Hessian keeps its message (its move is the first planned input)."""
    from codegen.test_source import Foreign

    ctrl, _ = notes()
    export = ctrl.export()
    S = np.zeros((1, export.qp.n_variables))
    S[0, export.extra["m_index"][(1, 0)]] = 1.0  # an entry of M_{1,0}
    move = type("Move", (), {"S": S, "T": np.zeros((1, 2)), "c": np.zeros(1)})()
    with pytest.raises(InvalidParameterError, match="move is not unique on the QP's solution set"):
        rc.generate_c(Foreign(ctrl, move=move), tmp_path)
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5, 0.0], [1.0, 0.0]], dt=1.0)  # the second input is idle
    with pytest.warns(rc.errors.RecedeWarning, match="singular"):
        idle = rc.LinearMPC(plant, 5, weights=rc.Weights(x=[1.0, 1.0], u=[1.0, 0.0]))
    with pytest.raises(InvalidParameterError, match="positive definite QP Hessian.*Add an input"):
        rc.generate_c(idle, tmp_path)
