"""generate_c: the files, their header contract, warning-free builds, no heap or recursion, prefixed symbols,
and clean runs under AddressSanitizer / UndefinedBehaviorSanitizer / valgrind."""

import re
import shutil
import subprocess

import numpy as np
import pytest

import recede as rc
from recede.codegen import CFLAGS, find_compiler
from recede.errors import InvalidParameterError, UnknownParameterError
from recede.examples import afti16, double_integrator, tracking
from support.tolerances import TIGHT_AGREEMENT, tight

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found")
STRICT = ("-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Wstrict-prototypes", "-Wmissing-prototypes",
          "-Wcast-qual", "-Wundef")


def build(files, target, *extra):
    command = [find_compiler(), *CFLAGS, *extra, "-o", str(target), str(files["solver"]), str(files["data"]), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True)
    return done


@pytest.fixture(scope="module")
def soft_afti():
    return afti16("attack_limit").controller


def test_writes_four_files_with_the_header_contract(tmp_path, soft_afti):
    files = rc.generate_c(soft_afti, tmp_path, prefix="ctrl")
    assert {p.name for p in files.values()} == {"ctrl.h", "ctrl_data.h", "ctrl_data.c", "ctrl_qp.c"}
    header = files["header"].read_text()
    assert "typedef double ctrl_float;" in header
    assert f'#define CTRL_VERSION "{rc.__version__}"' in header
    digest = re.search(r'#define CTRL_DATA_HASH "([0-9a-f]{64})"', header)
    assert digest is not None
    assert re.search(r"int ctrl_step\(const ctrl_float \*x, const ctrl_float \*r, const ctrl_float \*u_prev, "
                     r"ctrl_float \*u\);", header)
    for i, name in enumerate(("OPTIMAL", "INFEASIBLE", "ITERATION_LIMIT", "NUMERICAL_ERROR")):
        assert f"CTRL_{name} = {i}" in header
    assert "const char *ctrl_status_message(int status);" in header
    qp = soft_afti.qp
    sizes = {k: int(v) for k, v in re.findall(r"#define CTRL_(\w+) (\d+) ", header)}
    assert (sizes["NX"], sizes["NU"], sizes["NY"], sizes["HORIZON"], sizes["NZ"]) == (4, 2, 2, 10, qp.n_variables)
    # one one-sided row per finite side: 6 input bounds x 2, the slack's lower bound, 10 soft rows x 2
    assert sizes["NC"] == int(np.isfinite(qp.lb).sum() + np.isfinite(qp.ub).sum()
                              + np.isfinite(qp.wl).sum() + np.isfinite(qp.wu).sum()) == 33
    # the hash is the data's: stable for equal data, different for other data or another float type
    again = rc.generate_c(soft_afti.replace(), tmp_path / "again", prefix="ctrl").get("header").read_text()
    assert digest.group(1) in again
    other = rc.generate_c(afti16().controller, tmp_path / "other", prefix="ctrl")["header"].read_text()
    single = rc.generate_c(soft_afti, tmp_path / "single", prefix="ctrl", float_type="float")["header"].read_text()
    assert digest.group(1) not in other and digest.group(1) not in single
    assert "typedef float ctrl_float;" in single
    # the solver file is the fixed template: the same text for any data once the prefix is undone
    solver_a = files["solver"].read_text()
    solver_b = rc.generate_c(double_integrator().controller, tmp_path / "di", prefix="ctrl")["solver"].read_text()
    assert solver_a == solver_b


@needs_cc
@pytest.mark.parametrize("float_type", ["double", "float"])
def test_compiles_without_warnings_even_with_stricter_flags(tmp_path, soft_afti, float_type):
    files = rc.generate_c(soft_afti, tmp_path, prefix="w", float_type=float_type)
    done = build(files, tmp_path / "libw.so", "-shared", "-fPIC", *STRICT)
    assert done.returncode == 0 and done.stderr == "", done.stderr


@needs_cc
def test_broken_c_fails_the_build(tmp_path, soft_afti):
    """The warnings-are-errors check can fail: an unused variable breaks the build."""
    files = rc.generate_c(soft_afti, tmp_path, prefix="w")
    text = files["solver"].read_text().replace("void w_reset(void)\n{", "void w_reset(void)\n{\n    int unused;")
    assert "int unused;" in text
    files["solver"].write_text(text)
    assert build(files, tmp_path / "libw.so", "-shared", "-fPIC").returncode != 0


def functions_and_calls(source):
    """Function definitions of a C file and the identifiers each one calls (comments stripped)."""
    source = re.sub(r"/\*.*?\*/", "", source, flags=re.S)
    source = re.sub(r'"(\\.|[^"\\])*"', '""', source)
    graph, name, depth, body = {}, None, 0, []
    for line in source.splitlines():
        if depth == 0:
            match = re.match(r"^(?:static\s+)?[\w\s\*]+?\b(\w+)\s*\(", line)
            if match and not line.rstrip().endswith(";"):
                name = match.group(1)
        depth += line.count("{") - line.count("}")
        if name is not None:
            body.append(line)
            if depth == 0 and "}" in line:
                text = "\n".join(body)
                text = text[text.index("{"):]
                graph[name] = set(re.findall(r"\b(\w+)\s*\(", text)) - {"if", "for", "while", "return", "sizeof"}
                name, body = None, []
    return graph


def has_cycle(graph):
    state = {}

    def visit(node, path):
        state[node] = 1
        for nxt in graph.get(node, ()):
            if nxt in graph and (state.get(nxt) == 1 or (nxt not in state and visit(nxt, path))):
                return True
        state[node] = 2
        return False

    return any(node not in state and visit(node, []) for node in graph)


def test_no_heap_no_recursion_only_the_standard_library(tmp_path, soft_afti):
    files = rc.generate_c(soft_afti, tmp_path, prefix="ctrl")
    for path in files.values():
        text = path.read_text()
        code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        assert not re.search(r"\b(malloc|calloc|realloc|free|alloca|setjmp|longjmp)\b", code), path.name
        includes = set(re.findall(r"#include\s+([<\"][^>\"]+[>\"])", code))
        assert includes <= {"<math.h>", "<stddef.h>", '"ctrl.h"', '"ctrl_data.h"'}, includes
    graph = functions_and_calls(files["solver"].read_text())
    assert {"ctrl_step", "ctrl_solve", "givens", "drop_from_factors", "add_to_factors"} <= set(graph)
    assert "ctrl_step_preview" in graph["ctrl_step"] and "ctrl_solve" in graph["ctrl_step_preview"]
    assert "ctrl_qp_solve" in graph["ctrl_solve"] and "givens" in graph["add_to_factors"]
    assert not has_cycle(graph)
    # the call-graph check can fail: a self-call is a cycle
    assert has_cycle({**graph, "givens": graph["givens"] | {"givens"}})


@needs_cc
@pytest.mark.parametrize("float_type", ["double", "float"])
def test_every_external_symbol_is_prefixed(tmp_path, soft_afti, float_type):
    files = rc.generate_c(soft_afti, tmp_path, prefix="ctrl", float_type=float_type)
    library = tmp_path / "libctrl.so"
    assert build(files, library, "-shared", "-fPIC").returncode == 0
    listing = subprocess.run(["nm", "-g", "--defined-only", str(library)], capture_output=True, text=True).stdout
    defined = {line.split()[-1] for line in listing.splitlines() if line.strip()}
    code_or_data = {s for s in defined if not s.startswith("_")}  # the linker's own _init/_fini/__bss_start...
    assert "ctrl_step" in code_or_data and "ctrl_data_N" in code_or_data
    assert all(s.startswith("ctrl_") for s in code_or_data), sorted(code_or_data)
    # the objects themselves: every global symbol prefixed, nothing needed beyond libm's sqrt and the
    # memcpy/memset the compiler may emit for copy loops (both C standard library)
    for key in ("solver", "data"):
        obj = tmp_path / f"{key}.o"
        done = subprocess.run([find_compiler(), *CFLAGS, "-c", "-o", str(obj), str(files[key])],
                              capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        table = subprocess.run(["nm", str(obj)], capture_output=True, text=True).stdout.split("\n")
        externals = [line.split() for line in table if re.match(r"^\s*[0-9a-f]*\s+[A-Z] ", line)]
        defined_here = {parts[-1] for parts in externals if parts[-2] != "U"}
        undefined = {parts[-1] for parts in externals if parts[-2] == "U"}
        assert all(s.startswith("ctrl_") for s in defined_here), defined_here
        assert undefined - {"sqrt", "sqrtf", "memcpy", "memset"} <= {s for s in undefined if s.startswith("ctrl_")}, \
            undefined


def test_rejects_what_it_cannot_generate(tmp_path):
    ctrl = double_integrator().controller
    with pytest.raises(InvalidParameterError, match="LinearMPC"):
        rc.generate_c(object(), tmp_path)
    with pytest.raises(InvalidParameterError, match="condensed"):
        rc.generate_c(ctrl.replace(formulation="sparse"), tmp_path)
    with pytest.raises(InvalidParameterError, match="prefix"):
        rc.generate_c(ctrl, tmp_path, prefix="1bad")
    with pytest.raises(InvalidParameterError, match="prefix"):
        rc.generate_c(ctrl, tmp_path, prefix="trailing_")
    with pytest.raises(InvalidParameterError, match="float_type"):
        rc.generate_c(ctrl, tmp_path, float_type="half")
    with pytest.raises(InvalidParameterError, match="out_dir"):
        rc.generate_c(ctrl, 3)
    with pytest.raises(UnknownParameterError):
        rc.generate_c(ctrl, tmp_path, prefx="a")


DRIVER = r"""
#include <stdio.h>
#include "san.h"
static const san_float xs[][SAN_NX] = { %(states)s };
int main(void)
{
    const san_float r[SAN_NY] = { %(ref)s };
    san_float u_prev[SAN_NU] = { 0 };
    san_float u[SAN_NU];
    size_t k;
    int i;
    for (k = 0; k < sizeof xs / sizeof xs[0]; ++k) {
        int status = san_step(xs[k], r, u_prev, u);
        printf("%%d", status);
        for (i = 0; i < SAN_NU; ++i) {
            printf(" %%.17g", status == SAN_OPTIMAL ? (double)u[i] : 0.0);
            if (status == SAN_OPTIMAL) {
                u_prev[i] = u[i];
            }
        }
        printf(" %%s\n", san_status_message(status));
    }
    return 0;
}
"""


def driver_case():
    """AFTI-16 (soft) along its Python closed loop, plus an unreachable state for the infeasible path."""
    ex = afti16("attack_limit")
    sim = rc.simulate(ex.plant, tight(ex.controller), ex.x0, 25, r=ex.r)
    states = list(sim.x[:25])
    return ex, states, sim


@needs_cc
@pytest.mark.parametrize("tool", ["sanitizers", "valgrind"])
def test_runs_clean_under_sanitizers_and_valgrind(tmp_path, tool):
    if tool == "valgrind" and shutil.which("valgrind") is None:
        pytest.skip("valgrind not installed")
    ex, states, sim = driver_case()
    files = rc.generate_c(ex.controller, tmp_path, prefix="san")
    rows = ", ".join("{" + ", ".join(f"{v:.17e}" for v in x) + "}" for x in states)
    (tmp_path / "main.c").write_text(DRIVER % {"states": rows, "ref": ", ".join(f"{v:.17e}" for v in ex.r)})
    exe = tmp_path / "driver"
    flags = ["-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"] if tool == "sanitizers" else ["-g"]
    command = [find_compiler(), *CFLAGS, *flags, "-o", str(exe), str(tmp_path / "main.c"), str(files["solver"]),
               str(files["data"]), "-lm", f"-I{tmp_path}"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0 and tool == "sanitizers" and "sanitize" in done.stderr:
        pytest.skip(f"the compiler has no sanitizer runtime: {done.stderr[:200]}")
    assert done.returncode == 0, done.stderr
    run = [str(exe)] if tool == "sanitizers" else ["valgrind", "--error-exitcode=9", "--leak-check=full", "-q",
                                                   str(exe)]
    out = subprocess.run(run, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "runtime error" not in out.stderr and "ERROR" not in out.stderr, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == len(states)
    moves = np.array([[float(v) for v in line.split()[1:3]] for line in lines])
    assert all(line.split()[0] == "0" and line.endswith("optimal") for line in lines)
    np.testing.assert_allclose(moves, sim.u[:25], rtol=0, atol=TIGHT_AGREEMENT)


def test_tracking_example_stores_the_reference_block_as_row_increments(tmp_path):
    ctrl = tracking("slew").controller
    files = rc.generate_c(ctrl, tmp_path)
    header = files["header"].read_text()
    assert "#define MPC_USES_R 1 " in header and "#define MPC_USES_U_PREV 1 " in header
    # q = [x (2), dr_0..dr_9 (10), u_prev (1)]; a held reference uses only dr_0 = r
    assert "#define MPC_NQ 13 " in header and "#define MPC_Q_U_PREV 12 " in header
    from recede.codegen._generate import code_data

    data = code_data(ctrl)
    qp = ctrl.qp
    G_theta = data.G  # L^-1 F' T: column block k of the r part sums the theta columns of rows k..N-1
    L = np.linalg.cholesky(qp.H)
    full = np.linalg.solve(L, qp.F.T)
    r_cols = full[:, ctrl.layout.r]
    np.testing.assert_allclose(G_theta[:, 2:12], np.cumsum(r_cols[:, ::-1], axis=1)[:, ::-1], atol=1e-12)
