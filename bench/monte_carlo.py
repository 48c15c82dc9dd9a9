"""Monte Carlo throughput: recede.monte_carlo serial, in local processes and on a Dask LocalCluster.

Usage::

    python bench/monte_carlo.py --json out/bench_monte_carlo.json [--runs 2000] [--steps 50] [--repeat 3]

Problem: ``recede.examples.double_integrator()`` (the notes' LinearMPC, N = 2, |u| <= 1) from its
``x0 = [10, 0]``, with ``w_t`` uniform in the Box ``|w_i| <= 0.1``; ``runs`` closed loops of ``steps``
steps. Methods:

bare        a hand loop over the same runs: one controller, ``u = ctrl(x, u_prev=u)`` and
            ``x = A x + B u + w_t`` with the disturbances drawn up front, its plan memory cleared per run;
            no statuses, no constraint accounting, no results (the floor for a Python loop)
serial      ``monte_carlo(..., executor=None)``
processes   ``monte_carlo(..., executor="processes", workers=2)`` (the pool start-up is inside the time)
dask        ``monte_carlo(..., executor=client)`` on ``LocalCluster(n_workers=2, threads_per_worker=1,
            processes=True)``; the cluster is started and its workers import recede before timing
            (start-up reported apart)

Throughput is closed-loop steps per wall-clock second; parallel efficiency is
``(t_serial / t_parallel) / workers``. "work" is the CPU time spent inside the chunks (summed over the
workers) relative to serial: the extra work parallel execution costs, whatever the machine load (the
wall-clock speedup on a shared machine is bounded by the idle cores, the work ratio is not). Each phase-1
repeat also measures the machine's ceiling: the speedup of trivially parallel pure-Python work on the same
number of forked processes. Before timing, the three executors' results are compared bit for
bit (statuses, states, inputs, costs, violation counts). Phase 1 (no threads in this process, so the
pool forks its workers) repeats bare, serial and processes in turn; phase 2 starts the cluster and repeats
serial and dask in turn; serial is the median over both phases.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import platform
import statistics
import sys
import time
from typing import Any

import numpy as np

import recede as rc
from recede.examples import double_integrator

WORKERS = 2


def _versions() -> dict[str, str]:
    names = ("numpy", "scipy", "daqp", "dask", "distributed")
    out = {"python": platform.python_version(), "recede": rc.__version__}
    for name in names:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _machine() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"system": f"{platform.system()} {platform.release()} {platform.machine()}", "cpu": cpu,
            "cpus": os.cpu_count(), "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None}


def bare_loop(example: Any, W: rc.Box, runs: int, steps: int, seed: int) -> tuple[float, float]:
    """Wall and CPU seconds of the hand loop over the same runs (same disturbance streams)."""
    ctrl = example.controller.replace()
    A, B = example.plant.A, example.plant.B
    x0 = np.array(example.x0)
    lo, hi = W.lo, W.hi
    children = np.random.SeedSequence(seed).spawn(runs)
    start, cpu = time.perf_counter(), time.process_time()
    for i in range(runs):
        w = lo + (hi - lo) * np.random.default_rng(children[i]).random((steps, 2))
        ctrl._memory.plan, ctrl._memory.age = None, 0
        x, u = x0, np.zeros(1)
        for t in range(steps):
            u = ctrl(x, u_prev=u)
            x = A @ x + B @ u + w[t]
    return time.perf_counter() - start, time.process_time() - cpu


def _spin(n: int) -> float:
    total = 0
    for i in range(n):
        total += i * i
    return float(total)


def ceiling(seconds: float = 1.0) -> float:
    """Speedup of trivially parallel pure-Python work in WORKERS forked processes over one process:
    what the machine offers right now (other load included), measured next to the methods."""
    import multiprocessing

    n = 1
    while True:  # size the work to about `seconds` per call
        t0 = time.perf_counter()
        _spin(n)
        if time.perf_counter() - t0 > 0.05:
            break
        n *= 2
    n = int(n * seconds / max(time.perf_counter() - t0, 1e-9))
    t0 = time.perf_counter()
    for _ in range(WORKERS):
        _spin(n)
    serial = time.perf_counter() - t0
    with multiprocessing.get_context("fork").Pool(WORKERS) as pool:
        t0 = time.perf_counter()
        pool.map(_spin, [n] * WORKERS)
        parallel = time.perf_counter() - t0
    return serial / parallel


def reset_costs(example: Any, repeat: int = 200) -> dict[str, float]:
    """Seconds of a fresh controller by replace() against its own reset() (what Monte Carlo calls between runs)."""
    ctrl = example.controller.replace()
    ctrl(np.array(example.x0))
    t0 = time.perf_counter()
    for _ in range(repeat):
        example.controller.replace()
    t1 = time.perf_counter()
    for _ in range(repeat):
        ctrl.reset()
    t2 = time.perf_counter()
    return {"replace_seconds": (t1 - t0) / repeat, "reset_seconds": (t2 - t1) / repeat}


def _same(a: rc.sim.MonteCarloResult, b: rc.sim.MonteCarloResult) -> bool:
    arrays = ("status", "completed", "x_final", "cost", "x", "u", "w")
    same = all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True) for k in arrays)
    return same and all(np.array_equal(a.violation_count[k], b.violation_count[k]) for k in a.violation_count)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", default="out/bench_monte_carlo.json")
    parser.add_argument("--runs", type=int, default=2000)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    import dask
    import distributed

    example = double_integrator()
    W = rc.Box([-0.1, -0.1], [0.1, 0.1])
    common = dict(disturbance=W, runs=args.runs, seed=args.seed, keep="all")
    total_steps = args.runs * args.steps

    def mc(executor: Any = None, **extra: Any) -> rc.sim.MonteCarloResult:
        return rc.monte_carlo(example.plant, example.controller, example.x0, args.steps, executor=executor,
                              **common, **extra)

    # phase 1, no threads in this process (so the process pool forks): bare, serial, processes
    reference = mc()
    agree = {"processes": _same(reference, mc("processes", workers=WORKERS))}
    times: dict[str, list[float]] = {"bare": [], "serial": [], "processes": [], "dask": []}
    cpu: dict[str, list[float]] = {"bare": [], "serial": []}
    ceilings: list[float] = []
    work: dict[str, list[float]] = {"serial": [], "processes": [], "dask": []}  # CPU s inside the chunks
    for _ in range(args.repeat):
        ceilings.append(ceiling())
        wall, used = bare_loop(example, W, args.runs, args.steps, args.seed)
        times["bare"].append(wall)
        cpu["bare"].append(used)
        t0, c0 = time.perf_counter(), time.process_time()
        done = mc()
        times["serial"].append(time.perf_counter() - t0)
        cpu["serial"].append(time.process_time() - c0)
        work["serial"].append(done.cpu_seconds)
        t0 = time.perf_counter()
        done = mc("processes", workers=WORKERS)
        times["processes"].append(time.perf_counter() - t0)
        work["processes"].append(done.cpu_seconds)
    # phase 2: a LocalCluster (started and warmed before timing), alternating with serial runs
    started = time.perf_counter()
    cluster = distributed.LocalCluster(n_workers=WORKERS, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=40)
    client = distributed.Client(cluster)
    client.run(lambda: __import__("recede.sim"))
    startup = time.perf_counter() - started
    try:
        agree["dask"] = _same(reference, mc(client))
        for _ in range(args.repeat):
            for name, call in (("serial", lambda: mc()), ("dask", lambda: mc(client))):
                t0 = time.perf_counter()
                done = call()
                times[name].append(time.perf_counter() - t0)
                work[name].append(done.cpu_seconds)
    finally:
        client.close()
        cluster.close()
    del dask

    costs = reset_costs(example)
    median = {k: statistics.median(v) for k, v in times.items()}
    rows = []
    for name, label, workers in (("bare", "bare hand loop (1 process)", 1), ("serial", "monte_carlo serial", 1),
                                 ("processes", f"monte_carlo processes ({WORKERS} workers)", WORKERS),
                                 ("dask", f"monte_carlo Dask LocalCluster ({WORKERS} workers)", WORKERS)):
        t = median[name]
        speedup = median["serial"] / t
        inflation = (statistics.median(work[name]) / statistics.median(work["serial"])) if name in work else None
        rows.append({"method": name, "label": label, "workers": workers, "seconds": t, "all_seconds": times[name],
                     "chunk_cpu_seconds": work.get(name), "work_inflation": inflation,
                     "steps_per_second": total_steps / t, "speedup_vs_serial": speedup,
                     "parallel_efficiency": speedup / workers if name in ("processes", "dask") else None,
                     "efficiency_vs_ceiling": (speedup / statistics.median(ceilings)
                                               if name in ("processes", "dask") else None),
                     "us_per_step": 1e6 * t / total_steps})
    overhead = 1e6 * (median["serial"] - median["bare"]) / total_steps
    cpu_median = {k: statistics.median(v) for k, v in cpu.items()}
    cpu_overhead = 1e6 * (cpu_median["serial"] - cpu_median["bare"]) / total_steps
    report = {
        "problem": "double_integrator() LinearMPC (N=2, |u|<=1), x0=[10, 0], W = Box(|w_i| <= 0.1), uniform",
        "runs": args.runs, "steps": args.steps, "repeat": args.repeat, "chunk_size": reference.chunk_size,
        "bit_for_bit_equal_to_serial": agree, "dask_cluster_startup_seconds": startup,
        "serial_overhead_us_per_step": overhead, "serial_overhead_ratio": median["serial"] / median["bare"],
        "cpu_seconds": cpu, "serial_cpu_overhead_us_per_step": cpu_overhead,
        "serial_cpu_overhead_ratio": cpu_median["serial"] / cpu_median["bare"],
        "bare_cpu_us_per_step": 1e6 * cpu_median["bare"] / total_steps,
        "serial_cpu_us_per_step": 1e6 * cpu_median["serial"] / total_steps,
        "fresh_state": costs, "parallel_ceiling": ceilings, "results": rows, "machine": _machine(), "versions": _versions(),
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]),
    }
    print(f"Monte Carlo: {args.runs} runs x {args.steps} steps = {total_steps} closed-loop steps, "
          f"median of {args.repeat} (chunk_size {reference.chunk_size})")
    print(f"{'method':<44} {'seconds':>8} {'steps/s':>10} {'us/step':>8} {'speedup':>8} {'efficiency':>10} "
          f"{'work':>6}")
    for row in rows:
        eff = "" if row["parallel_efficiency"] is None else f"{row['parallel_efficiency']:.2f}"
        inflation = "" if row["work_inflation"] is None else f"{row['work_inflation']:.2f}"
        print(f"{row['label']:<44} {row['seconds']:>8.3f} {row['steps_per_second']:>10.0f} "
              f"{row['us_per_step']:>8.1f} {row['speedup_vs_serial']:>8.2f} {eff:>10} {inflation:>6}")
    print(f"machine ceiling: trivially parallel work ran {statistics.median(ceilings):.2f}x faster on {WORKERS} "
          f"processes (median of {ceilings and len(ceilings)}; {', '.join(f'{c:.2f}' for c in ceilings)})")
    print(f"CPU time per step: bare {report['bare_cpu_us_per_step']:.1f} us, serial "
          f"{report['serial_cpu_us_per_step']:.1f} us: overhead {cpu_overhead:.1f} us/step "
          f"({report['serial_cpu_overhead_ratio']:.2f}x)")
    print(f"serial overhead over the bare loop (wall): {overhead:.1f} us/step "
          f"({report['serial_overhead_ratio']:.2f}x); "
          f"bit-for-bit equal to serial: {agree}; Dask cluster start-up {startup:.1f} s (not timed)")
    print(f"fresh controller state: replace() {1e3 * costs['replace_seconds']:.2f} ms, reset() "
          f"{1e6 * costs['reset_seconds']:.1f} us")
    os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
    with open(args.json, "w", encoding="utf-8") as handle:
        json.dump(report, handle, indent=2)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
