"""Generated C for ExplicitMPC: region table + search tree against the Python law at 10^4 parameters each,
outside-the-partition points included; header contract, strict warnings, prefixes, sanitizers."""

import re
import shutil
import subprocess

import numpy as np
import pytest

import recede as rc
from recede.codegen import CFLAGS, find_compiler
from recede.sets import search_tree as build_tree
from recede.errors import InfeasibleError
from recede.examples import double_integrator, tracking

pytestmark = [pytest.mark.numerics,
              pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                 reason="no C compiler found")]

C2 = np.array([[1.0, 0.0]])
BOX = rc.Box([-10.0, -10.0], [10.0, 10.0])
STRICT = ("-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Wstrict-prototypes", "-Wmissing-prototypes",
          "-Wcast-qual", "-Wundef")


def regulator(N):
    """The notes' double integrator as a regulator with a velocity bound: theta = x, infeasible states inside."""
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], C2, dt=1.0)
    return rc.LinearMPC(plant, N, weights=rc.Weights(x=C2.T @ C2, u=0.1, terminal=np.eye(2) - C2.T @ C2),
                        constraints=rc.Constraints(u=(-1, 1), x=([-np.inf, -2.0], [np.inf, np.inf])))


def moves(ctrl, X, **columns):
    """First moves at each row (NaN where the controller raises InfeasibleError)."""
    out = np.full((X.shape[0], ctrl.nu), np.nan)
    for i, x in enumerate(X):
        try:
            out[i] = ctrl(x, **{k: v[i] for k, v in columns.items()})
        except InfeasibleError:
            pass
    return out


@pytest.fixture(scope="module", params=[2, 3, 4, 5])
def regulators(request):
    empc = rc.ExplicitMPC(regulator(request.param), region=BOX)
    return empc, rc.compile(empc, prefix=f"di{request.param}")


def test_compiled_law_equals_python_on_10k_states(regulators):
    empc, compiled = regulators
    X = np.random.default_rng(len(empc.regions)).uniform(-13.0, 13.0, (10_000, 2))  # 41% outside the box
    python, c = moves(empc, X), moves(compiled, X)
    np.testing.assert_array_equal(np.isnan(c), np.isnan(python))  # statuses equal
    outside_box = np.abs(X).max(axis=1) > 10.0
    inside_infeasible = np.isnan(python[:, 0]) & ~outside_box
    assert np.isnan(python[outside_box]).all() and inside_infeasible.sum() > 100
    assert (~np.isnan(python[:, 0])).sum() > 3000
    np.testing.assert_allclose(c, python, rtol=0, atol=1e-10)


def test_solution_and_statuses_of_the_compiled_law(regulators):
    empc, compiled = regulators
    rng = np.random.default_rng(3)
    for x in rng.uniform(-11.0, 11.0, (200, 2)):
        a, b = empc.solve(x), compiled.solve(x)
        assert a.status is b.status
        if a.ok:
            np.testing.assert_allclose(b.U, a.U, rtol=0, atol=1e-10)
            np.testing.assert_allclose(b.X, a.X, rtol=0, atol=1e-9)
            assert b.cost == pytest.approx(a.cost, rel=1e-10, abs=1e-10)
            assert b.active_set == a.active_set and b.message.endswith(a.message.split()[-1])
        else:
            assert np.isnan(b.u).all() and not b.usable
    with pytest.raises(InfeasibleError):
        compiled(np.array([0.0, -9.0]))


def test_tree_finds_every_region_and_is_shallow(regulators):
    empc, compiled = regulators
    tree = build_tree([reg.polytope for reg in empc.regions], 2)
    assert compiled.tree_depth == tree.depth <= 2 * int(np.ceil(np.log2(len(empc.regions)))) + 2
    for k, reg in enumerate(empc.regions):
        center, radius = reg.polytope.chebyshev_center()
        assert radius > 0
        assert tree.locate(center, [r.polytope for r in empc.regions], 1e-9) == k


@pytest.fixture(scope="module")
def tracking_law():
    """Held or previewed reference: theta = (x, r_1, r_2) of the notes' double integrator with an output weight."""
    mpc = double_integrator().controller
    lo = np.r_[-10.0, -10.0, -5.0, -5.0]
    empc = rc.ExplicitMPC(mpc, parameter_region=rc.Box(lo, -lo))
    return empc, rc.compile(empc, prefix="track"), lo


def test_tracking_form_with_held_and_previewed_reference(tracking_law):
    empc, compiled, lo = tracking_law
    P = np.random.default_rng(7).uniform(1.2 * lo, -1.2 * lo, (10_000, 4))
    X, preview, held = P[:, :2], P[:, 2:].reshape(-1, 2, 1), P[:1000, 2:3]
    for R in (preview, held):
        python, c = moves(empc, X[:len(R)], r=R), moves(compiled, X[:len(R)], r=R)
        np.testing.assert_array_equal(np.isnan(c), np.isnan(python))
        assert 0.1 < np.isnan(python).mean() < 0.9
        np.testing.assert_allclose(c, python, rtol=0, atol=1e-10)
    # a preview longer than the horizon: rows beyond N are ignored, as in Python
    long = np.array([[1.0], [2.0], [30.0]])
    np.testing.assert_allclose(compiled(np.zeros(2), r=long), empc(np.zeros(2), r=long), atol=1e-10)


def test_tracking_closed_loop_with_slew_bound():
    ex = tracking("slew")
    mpc = ex.controller.replace(horizon=3)  # theta = (x, r_1..r_3, u_prev)
    lo = np.r_[-3.0, -3.0, -2.0, -2.0, -2.0, -1.5]
    empc = rc.ExplicitMPC(mpc, parameter_region=rc.Box(lo, -lo))
    compiled = rc.compile(empc, prefix="slew")
    a = rc.simulate(ex.plant, empc, ex.x0, 25, r=ex.r)
    b = rc.simulate(ex.plant, compiled, ex.x0, 25, r=ex.r)
    assert a.status == b.status and np.abs(a.u).max() > 0.5
    np.testing.assert_allclose(b.u, a.u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(b.cost, a.cost, rtol=1e-10, atol=1e-10)
    P = np.random.default_rng(9).uniform(1.2 * lo, -1.2 * lo, (600, 6))
    R = P[:, 2:5].reshape(-1, 3, 1)
    python = moves(empc, P[:, :2], r=R, u_prev=P[:, 5:])
    c = moves(compiled, P[:, :2], r=R, u_prev=P[:, 5:])
    np.testing.assert_array_equal(np.isnan(c), np.isnan(python))
    np.testing.assert_allclose(c, python, rtol=0, atol=1e-10)


def test_measured_disturbance_in_theta_and_float_build(tmp_path):
    plant = rc.LinearSystem([[0.9, 0.2], [0.0, 0.8]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0, Bv=[[0.5], [0.1]])
    mpc = rc.LinearMPC(plant, 2, weights=rc.Weights(y=1.0, u=0.2), constraints=rc.Constraints(u=(-1, 1)))
    assert mpc.layout.v is not None  # theta = (x, r_1, r_2, v_0, v_1, v_2)
    lo = np.r_[-4.0, -4.0, -2.0, -2.0, -1.0, -1.0, -1.0]
    empc = rc.ExplicitMPC(mpc, parameter_region=rc.Box(lo, -lo))
    compiled = rc.compile(empc, prefix="dist")
    single = rc.compile(empc, prefix="dist", float_type="float")
    P = np.random.default_rng(11).uniform(1.1 * lo, -1.1 * lo, (800, 7))
    cols = dict(r=P[:, 2:4].reshape(-1, 2, 1), v=P[:, 4:].reshape(-1, 3, 1))
    python, c, f = moves(empc, P[:, :2], **cols), moves(compiled, P[:, :2], **cols), moves(single, P[:, :2], **cols)
    np.testing.assert_array_equal(np.isnan(c), np.isnan(python))
    assert np.isnan(python).any() and not np.isnan(python).all()
    np.testing.assert_allclose(c, python, rtol=0, atol=1e-10)
    both = ~np.isnan(f[:, 0]) & ~np.isnan(python[:, 0])
    assert both.mean() > 0.5  # float differs only within its tolerance of the partition's boundary
    assert np.abs(f[both] - python[both]).max() <= 1e-4 * max(1.0, np.abs(python[both]).max())
    held = compiled(np.array([1.0, -0.5]), r=[0.2], v=[0.3])
    np.testing.assert_allclose(held, empc(np.array([1.0, -0.5]), r=[0.2], v=[0.3]), atol=1e-10)
    header = (compiled.files["header"]).read_text()
    assert re.search(r"int dist_step\(const dist_float \*x, const dist_float \*r, const dist_float \*u_prev, "
                     r"const dist_float \*v, dist_float \*u\);", header)


# -- the generated files ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_law():
    return rc.ExplicitMPC(regulator(3), region=BOX)


def test_header_contract_and_hash(tmp_path, small_law):
    files = rc.generate_c(small_law, tmp_path, prefix="ctrl")
    assert {p.name for p in files.values()} == {"ctrl.h", "ctrl_data.h", "ctrl_data.c", "ctrl_explicit.c"}
    header = files["header"].read_text()
    assert "typedef double ctrl_float;" in header and f'#define CTRL_VERSION "{rc.__version__}"' in header
    digest = re.search(r'#define CTRL_DATA_HASH "([0-9a-f]{64})"', header).group(1)
    for i, name in enumerate(("OPTIMAL", "INFEASIBLE", "ITERATION_LIMIT", "NUMERICAL_ERROR")):
        assert f"CTRL_{name} = {i}" in header
    assert re.search(r"int ctrl_step\(const ctrl_float \*x, const ctrl_float \*r, const ctrl_float \*u_prev, "
                     r"ctrl_float \*u\);", header)
    assert "const char *ctrl_status_message(int status);" in header
    sizes = {k: int(v) for k, v in re.findall(r"#define CTRL_(\w+) (-?\d+) ", header)}
    assert sizes["REGIONS"] == len(small_law.regions) and sizes["NTHETA"] == 2 and sizes["THETA_R"] == -1
    assert sizes["ROWS"] == sum(reg.polytope.b.shape[0] for reg in small_law.regions)
    other = rc.generate_c(rc.ExplicitMPC(regulator(2), region=BOX), tmp_path / "o", prefix="ctrl")
    assert digest not in other["header"].read_text()
    again = rc.generate_c(small_law, tmp_path / "a", prefix="ctrl")["header"].read_text()
    assert digest in again
    # the evaluator is the fixed template
    assert files["solver"].read_text() == other["solver"].read_text()


@pytest.mark.parametrize("float_type", ["double", "float"])
def test_strict_warnings_prefixed_symbols_no_recursion(tmp_path, small_law, float_type):
    files = rc.generate_c(small_law, tmp_path, prefix="ctrl", float_type=float_type)
    library = tmp_path / "libctrl.so"
    command = [find_compiler(), *CFLAGS, *STRICT, "-shared", "-fPIC", "-o", str(library), str(files["solver"]),
               str(files["data"])]
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0 and done.stderr == "", done.stderr
    listing = subprocess.run(["nm", "-g", "--defined-only", str(library)], capture_output=True, text=True).stdout
    defined = {line.split()[-1] for line in listing.splitlines() if line.strip()}
    ours = {s for s in defined if not s.startswith("_")}
    assert {"ctrl_step", "ctrl_step_preview", "ctrl_region", "ctrl_data_A", "ctrl_data_left"} <= ours
    assert all(s.startswith("ctrl_") for s in ours), sorted(ours)
    undefined = subprocess.run(["nm", "-u", str(library)], capture_output=True, text=True).stdout.split()
    assert not any("sqrt" in s or "malloc" in s for s in undefined), undefined  # no libm, no heap
    code = re.sub(r"/\*.*?\*/", "", files["solver"].read_text(), flags=re.S)
    assert not re.search(r"\b(malloc|calloc|realloc|free|alloca)\b", code)
    definition = r"^(?!\s)(?:static\s+)?[\w \*]+?\b(\w+)\s*\([^;{]*?\)\s*\{"
    functions = re.findall(definition, code, flags=re.M)
    bodies = re.split(definition, code, flags=re.M)[2::2]
    assert len(functions) == len(bodies) >= 5
    for name, body in zip(functions, bodies):
        assert not re.search(rf"\b{name}\s*\(", body), f"{name} calls itself"
    calls = {name: set(re.findall(r"\b(\w+)\s*\(", body)) & set(functions) for name, body in zip(functions, bodies)}
    assert "ctrl_step_preview" not in calls["dot_theta"] and "dot_theta" in calls["ctrl_step_preview"]
    assert not any(name in calls[callee] for name in calls for callee in calls[name])  # no 2-cycles either


DRIVER = r"""
#include <stdio.h>
#include "san.h"
int main(void)
{
    san_float x[2], u[1];
    int i, k;
    for (k = 0; k < 400; ++k) {
        int status;
        x[0] = (san_float)(-13.0 + 0.065 * k);
        x[1] = (san_float)(9.0 - 0.047 * k);
        status = san_step(x, NULL, NULL, u);
        printf("%d %d %.17g\n", status, san_region(), status == SAN_OPTIMAL ? (double)u[0] : 0.0);
        for (i = 0; i < 4; ++i) {
            if (san_status_message(i) == NULL) {
                return 1;
            }
        }
    }
    return 0;
}
"""


def test_runs_clean_under_sanitizers(tmp_path, small_law):
    files = rc.generate_c(small_law, tmp_path, prefix="san")
    (tmp_path / "main.c").write_text(DRIVER)
    exe = tmp_path / "driver"
    command = [find_compiler(), *CFLAGS, "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
               "-o", str(exe), str(tmp_path / "main.c"), str(files["solver"]), str(files["data"]), f"-I{tmp_path}"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0 and "sanitize" in done.stderr:
        pytest.skip(f"the compiler has no sanitizer runtime: {done.stderr[:200]}")
    assert done.returncode == 0, done.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "runtime error" not in out.stderr, out.stderr
    rows = [line.split() for line in out.stdout.strip().splitlines()]
    assert len(rows) == 400
    X = np.array([[-13.0 + 0.065 * k, 9.0 - 0.047 * k] for k in range(400)])
    python = moves(small_law, X)
    for row, want in zip(rows, python[:, 0]):
        assert (row[0] == "0") == (not np.isnan(want))
        if row[0] == "0":
            assert 0 <= int(row[1]) < len(small_law.regions)
            assert float(row[2]) == pytest.approx(want, abs=1e-10)
        else:
            assert row[0] == "1" and row[1] == "-1"
    if shutil.which("valgrind"):
        plain = tmp_path / "plain"
        subprocess.run([find_compiler(), *CFLAGS, "-g", "-o", str(plain), str(tmp_path / "main.c"),
                        str(files["solver"]), str(files["data"]), f"-I{tmp_path}"], check=True)
        memcheck = subprocess.run(["valgrind", "--error-exitcode=9", "-q", str(plain)], capture_output=True,
                                  text=True, timeout=120)
        assert memcheck.returncode == 0, memcheck.stderr


def test_pickle_and_empty_partition(tmp_path, small_law):
    import pickle

    compiled = rc.compile(small_law, out_dir=tmp_path, prefix="pk")
    clone = pickle.loads(pickle.dumps(compiled))
    x = np.array([3.0, -1.0])
    np.testing.assert_allclose(clone(x), compiled(x), atol=0)
    np.testing.assert_allclose(compiled(x), small_law(x), atol=1e-10)
    assert "CompiledExplicitMPC" in repr(compiled) and compiled.nx == 2 and compiled.horizon == 3
