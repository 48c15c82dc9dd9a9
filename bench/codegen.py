"""Per-step time of the generated C controller against recede.LinearMPC (DAQP) on the same closed loops.

Usage::

    python bench/codegen.py [--json out/bench_codegen.json] [--steps 200] [--repeat 5]

Problems: AFTI-16 with the soft attack limit (nx=4, nu=2, N=10, Nu=3) and the 12-state chain of six
masses (N=20, |u| <= 0.5, |positions| <= 4), the two problems of bench/linear_step.py.

Per problem, first a Python closed loop of ``--steps`` steps (LinearMPC, DAQP) records the states and
previous inputs; every method then solves exactly these QPs in order (warm-started along the loop):

python_call    ``mpc(x, r=, u_prev=)`` of LinearMPC, wall time per call
daqp_solve     DAQP's own ``update + solve`` inside that call (LinearMPC's Solution.solve_time)
compiled_call  ``rc.compile(mpc)(x, r=, u_prev=)``: Python checks + ctypes + the C step
python_solve   ``mpc.solve(...)`` (the path ``simulate`` takes: a full Solution)
compiled_solve ``rc.compile(mpc).solve(...)``, the same Solution from the C solution
c_step         ``<prefix>_step`` alone, timed in C (clock_gettime) by a driver built with the same flags
c_step_cpu     the same steps' thread CPU time (CLOCK_THREAD_CPUTIME_ID): blind to preemption, so the A/B
               ratio below stays meaningful on a loaded machine
c_step_previous  the same driver on the solver as it was before two changes, undone by text substitution:
               the dense constraint scan ``n_i' w`` over all NZ entries of every normal (now ``a_i' z`` over
               the nonzero columns of a_i only) and QR factors rebuilt from scratch at every warm start (now
               kept between solves, rebuilt every REFACTOR solves); runs alternate with c_step's, so that the
               two see the same load

A third problem times an ExplicitMPC (the notes' double integrator, N = 5, 65 regions): ``empc(x)`` (Python
point location and law), ``rc.compile(empc)(x)`` and the generated step in C, on random feasible states.

Each repeat runs the methods one after another on fresh controllers (the C driver resets its warm start);
statistics pool all steps; the JSON also holds per-repeat ratios. The first moves of every method are
compared with Python's (max abs difference in the JSON). Code and data size come from ``size`` on the
objects. Timings never decide pass/fail.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import recede as rc
from recede.codegen import CFLAGS, find_compiler

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "%(p)s.h"
static const %(p)s_float xs[%(T)d][%(P)s_NX] = { %(xs)s };
static const %(p)s_float ups[%(T)d][%(P)s_NU] = { %(ups)s };
static const %(p)s_float r[%(P)s_NY > 0 ? %(P)s_NY : 1] = { %(r)s };
int main(void)
{
    %(p)s_float u[%(P)s_NU];
    struct timespec a, b, ca, cb;
    int rep, k, i;
    for (rep = 0; rep < %(R)d; ++rep) {
        %(p)s_reset();
        for (k = 0; k < %(T)d; ++k) {
            int status;
            clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ca);
            clock_gettime(CLOCK_MONOTONIC, &a);
            status = %(p)s_step(xs[k], r, ups[k], u);
            clock_gettime(CLOCK_MONOTONIC, &b);
            clock_gettime(CLOCK_THREAD_CPUTIME_ID, &cb);
            printf("%%d %%ld %%ld", status, (long)((b.tv_sec - a.tv_sec) * 1000000000L + (b.tv_nsec - a.tv_nsec)),
                   (long)((cb.tv_sec - ca.tv_sec) * 1000000000L + (cb.tv_nsec - ca.tv_nsec)));
            for (i = 0; i < %(P)s_NU; ++i) {
                printf(" %%.17g", (double)u[i]);
            }
            printf("\n");
        }
    }
    return 0;
}
"""


def afti16() -> tuple[str, rc.LinearMPC, rc.LinearSystem, np.ndarray, np.ndarray | None]:
    ex = rc.examples.afti16("attack_limit")
    return "afti16", ex.controller, ex.plant, np.zeros(4), np.array([0.0, 10.0])


def chain() -> tuple[str, rc.LinearMPC, rc.LinearSystem, np.ndarray, np.ndarray | None]:
    """bench/linear_step.py's chain: six unit masses, springs 1, dampers 0.1, forces on masses 1, 3, 5."""
    n = 6
    L = 2.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    Ac = np.block([[np.zeros((n, n)), np.eye(n)], [-1.0 * L, -0.1 * L]])
    E = np.zeros((n, 3))
    E[[0, 2, 4], [0, 1, 2]] = 1.0
    plant = rc.LinearSystem.from_continuous(Ac, np.vstack([np.zeros((n, 3)), E]), dt=0.5)
    x_hi = np.concatenate([np.full(n, 4.0), np.full(n, np.inf)])
    mpc = rc.LinearMPC(plant, 20, weights=rc.Weights(x=np.eye(2 * n), u=0.1 * np.eye(3), terminal="lqr"),
                       constraints=rc.Constraints(u=(-0.5, 0.5), x=(-x_hi, x_hi)))
    return "chain", mpc, plant, np.concatenate([np.full(n, 3.5), np.zeros(n)]), None


def stats(times: list[float]) -> dict[str, float]:
    arr = np.asarray(times)
    return {"median_us": float(np.median(arr) * 1e6), "p90_us": float(np.percentile(arr, 90) * 1e6),
            "mean_us": float(arr.mean() * 1e6)}


def sizes(objects: dict[str, Path]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, path in objects.items():
        done = subprocess.run(["size", "-A", str(path)], capture_output=True, text=True)
        table = {}
        for line in done.stdout.splitlines():
            parts = line.split()
            if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
                table[parts[0]] = int(parts[1])
        rodata = sum(v for k, v in table.items() if k.startswith(".rodata"))
        out[key] = {"text": table.get(".text", 0), "rodata": rodata,
                    "data": table.get(".data", 0), "bss": table.get(".bss", 0)}
    return out


def run_problem(make: Any, steps: int, repeat: int, work: Path) -> dict[str, Any]:
    name, mpc, plant, x0, r = make()
    # the reference loop: states and previous inputs every method then sees
    ref = rc.simulate(plant, mpc.replace(), x0, steps, r=r)
    xs = ref.x[:steps]
    ups = np.vstack([np.zeros(mpc.nu), ref.u_commanded[:-1]])
    kw_r = {} if r is None else {"r": r}
    # the C driver, built once, run `repeat` passes per repeat
    prefix = f"bench_{name}"
    src = work / name
    files = rc.generate_c(mpc, src, prefix=prefix)

    def rows(arr: np.ndarray) -> str:
        return ", ".join("{" + ", ".join(f"{v:.17e}" for v in row) + "}" for row in arr)

    (src / "main.c").write_text(DRIVER % dict(p=prefix, P=prefix.upper(), T=steps, R=1, xs=rows(xs), ups=rows(ups),
                                              r=", ".join(f"{v:.17e}" for v in (r if r is not None else [0.0]))))
    exe = src / "driver"
    cc = find_compiler()
    subprocess.run([cc, *CFLAGS, f"-I{src}", "-o", str(exe), str(src / "main.c"), str(files["solver"]),
                    str(files["data"]), "-lm"], check=True, capture_output=True)
    dense = src / f"{prefix}_qp_dense.c"
    text = files["solver"].read_text()
    sparse_scan = "rcg_float viol = scan_row(i) - ws_b[i];".replace("rcg", prefix)
    if sparse_scan not in text:
        raise RuntimeError("bench/codegen.py: the solver's scan line changed; update the dense variant")
    kept = f"ws_nprev > 0 && ws_reuses < {prefix.upper()}_REFACTOR"
    if kept not in text:
        raise RuntimeError("bench/codegen.py: the solver's warm-start test changed; update the previous variant")
    dense.write_text(text.replace(sparse_scan, f"{prefix}_float viol = dot_row({prefix}_data_N + i * NZ, ws_w, NZ) "
                                               "- ws_b[i];").replace("        primal_z();\n", "")
                     .replace(kept, "ws_nprev > 0 && ws_reuses < 0"))
    exe_dense = src / "driver_dense"
    subprocess.run([cc, *CFLAGS, "-Wno-unused-function", f"-I{src}", "-o", str(exe_dense), str(src / "main.c"),
                    str(dense), str(files["data"]), "-lm"], check=True, capture_output=True)
    objects = {}
    for key in ("solver", "data"):
        obj = src / f"{key}.o"
        subprocess.run([cc, *CFLAGS, "-c", "-o", str(obj), str(files[key])], check=True)
        objects[key] = obj

    times: dict[str, list[float]] = {"python_call": [], "daqp_solve": [], "python_solve": [], "compiled_call": [],
                                     "compiled_solve": [], "c_step": [], "c_step_previous": [],
                                     "c_step_cpu": [], "c_step_previous_cpu": []}
    ratios: list[dict[str, float]] = []
    agreement: dict[str, float] = {}
    for _ in range(repeat):
        per: dict[str, list[float]] = {key: [] for key in times}
        py = mpc.replace()
        moves_py = np.empty((steps, mpc.nu))
        for k in range(steps):
            start = time.perf_counter()
            moves_py[k] = py(xs[k], u_prev=ups[k], **kw_r)
            per["python_call"].append(time.perf_counter() - start)
        py = mpc.replace()
        for k in range(steps):
            start = time.perf_counter()
            sol = py.solve(xs[k], u_prev=ups[k], **kw_r)
            per["python_solve"].append(time.perf_counter() - start)
            per["daqp_solve"].append(sol.solve_time)
        compiled = rc.compile(mpc, prefix=prefix)
        moves_cc = np.empty((steps, mpc.nu))
        for k in range(steps):
            start = time.perf_counter()
            moves_cc[k] = compiled(xs[k], u_prev=ups[k], **kw_r)
            per["compiled_call"].append(time.perf_counter() - start)
        compiled = rc.compile(mpc, prefix=prefix)
        for k in range(steps):
            start = time.perf_counter()
            compiled.solve(xs[k], u_prev=ups[k], **kw_r)
            per["compiled_solve"].append(time.perf_counter() - start)
        out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split("\n")
        parsed = [line.split() for line in out if line.strip()]
        if any(p[0] != "0" for p in parsed):
            raise RuntimeError(f"{name}: the C step did not return OPTIMAL at every step")
        per["c_step"] = [int(p[1]) * 1e-9 for p in parsed]
        per["c_step_cpu"] = [int(p[2]) * 1e-9 for p in parsed]
        moves_c = np.array([[float(v) for v in p[3:]] for p in parsed])
        out = subprocess.run([str(exe_dense)], capture_output=True, text=True, check=True).stdout.split("\n")
        parsed_dense = [line.split() for line in out if line.strip()]
        per["c_step_previous"] = [int(p[1]) * 1e-9 for p in parsed_dense]
        per["c_step_previous_cpu"] = [int(p[2]) * 1e-9 for p in parsed_dense]
        moves_dense = np.array([[float(v) for v in p[3:]] for p in parsed_dense])
        agreement = {"compiled_call_vs_python": float(np.abs(moves_cc - moves_py).max()),
                     "c_step_vs_python": float(np.abs(moves_c - moves_py).max()),
                     "c_step_previous_vs_python": float(np.abs(moves_dense - moves_py).max()),
                     "python_vs_reference_loop": float(np.abs(moves_py - ref.u_commanded).max())}
        for key in times:
            times[key] += per[key]
        med = {key: float(np.median(v)) for key, v in per.items()}
        ratios.append({"python_call/compiled_call": med["python_call"] / med["compiled_call"],
                       "python_solve/compiled_solve": med["python_solve"] / med["compiled_solve"],
                       "python_call/c_step": med["python_call"] / med["c_step"],
                       "daqp_solve/c_step": med["daqp_solve"] / med["c_step"],
                       "c_step_previous/c_step": med["c_step_previous"] / med["c_step"],
                       "c_step_previous_cpu/c_step_cpu": med["c_step_previous_cpu"] / med["c_step_cpu"]})
    qp = mpc.qp
    summary = {key: stats(v) for key, v in times.items()}
    return {
        "problem": name, "qp": {"variables": qp.n_variables, "rows": qp.n_constraints, "parameters": qp.n_parameters},
        "steps": steps, "repeat": repeat, "times": summary,
        "ratios_median_over_repeats": {k: float(np.median([r_[k] for r_ in ratios])) for k in ratios[0]},
        "ratios_per_repeat": ratios, "agreement_max_abs_u": agreement,
        "object_sizes_bytes": sizes(objects),
        "source_bytes": {key: path.stat().st_size for key, path in files.items()},
    }


def explicit_problem(steps: int, repeat: int, work: Path) -> dict[str, Any]:
    """The notes' double integrator (|u| <= 1, x2 >= -2, N = 5) as an ExplicitMPC on |x| <= 10: its Python
    point location against the generated C (search tree + region check), on the states of a closed loop."""
    C2 = np.array([[1.0, 0.0]])
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], C2, dt=1.0)
    mpc = rc.LinearMPC(plant, 5, weights=rc.Weights(x=C2.T @ C2, u=0.1, terminal=np.eye(2) - C2.T @ C2),
                       constraints=rc.Constraints(u=(-1, 1), x=([-np.inf, -2.0], [np.inf, np.inf])))
    empc = rc.ExplicitMPC(mpc, region=rc.Box([-10.0, -10.0], [10.0, 10.0]))
    rng = np.random.default_rng(0)
    xs = rng.uniform(-6.0, 6.0, (steps, 2))
    xs = np.array([x for x in xs if empc.locate(x) >= 0])  # feasible states only: every method returns a move
    prefix = "bench_explicit"
    src = work / "explicit"
    files = rc.generate_c(empc, src, prefix=prefix)

    def rows(arr: np.ndarray) -> str:
        return ", ".join("{" + ", ".join(f"{v:.17e}" for v in row) + "}" for row in arr)

    T = xs.shape[0]
    (src / "main.c").write_text(DRIVER % dict(p=prefix, P=prefix.upper(), T=T, R=1, xs=rows(xs),
                                              ups=rows(np.zeros((T, 1))), r="0.0"))
    exe = src / "driver"
    subprocess.run([find_compiler(), *CFLAGS, f"-I{src}", "-o", str(exe), str(src / "main.c"), str(files["solver"]),
                    str(files["data"])], check=True, capture_output=True)
    compiled = rc.compile(empc, prefix=prefix)
    times: dict[str, list[float]] = {"python_call": [], "compiled_call": [], "c_step": [], "c_step_cpu": []}
    worst = 0.0
    for _ in range(repeat):
        moves = {}
        for key, ctrl in (("python_call", empc), ("compiled_call", compiled)):
            out = np.empty((T, 1))
            for k in range(T):
                start = time.perf_counter()
                out[k] = ctrl(xs[k])
                times[key].append(time.perf_counter() - start)
            moves[key] = out
        parsed = [line.split() for line in subprocess.run([str(exe)], capture_output=True, text=True,
                                                          check=True).stdout.split("\n") if line.strip()]
        times["c_step"] += [int(p[1]) * 1e-9 for p in parsed]
        times["c_step_cpu"] += [int(p[2]) * 1e-9 for p in parsed]
        c_moves = np.array([[float(p[3])] for p in parsed])
        worst = max(worst, float(np.abs(moves["compiled_call"] - moves["python_call"]).max()),
                    float(np.abs(c_moves - moves["python_call"]).max()))
    summary = {key: stats(v) for key, v in times.items()}
    return {"problem": "explicit_double_integrator", "regions": len(empc.regions), "tree_depth": compiled.tree_depth,
            "states": T, "repeat": repeat, "times": summary, "agreement_max_abs_u": worst,
            "source_bytes": {key: path.stat().st_size for key, path in files.items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    try:
        find_compiler()
    except rc.errors.BackendNotInstalledError as exc:
        sys.exit(str(exc))
    work = Path(tempfile.mkdtemp(prefix="recede-bench-codegen-"))
    try:
        results = [run_problem(make, args.steps, args.repeat, work) for make in (afti16, chain)]
        results.append(explicit_problem(args.steps, args.repeat, work))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    cc_version = subprocess.run([find_compiler(), "--version"], capture_output=True, text=True).stdout.split("\n")[0]
    report = {"machine": {"platform": platform.platform(), "python": sys.version.split()[0], "cc": cc_version,
                          "cflags": list(CFLAGS)},
              "results": results}
    text = json.dumps(report, indent=2)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
