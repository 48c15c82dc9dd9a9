"""Explicit MPC of the notes' double integrator with |u| <= 1: partitions, region counts, build times.

    python examples/explicit_mpc.py [--out docs/figures/explicit] [--horizons 2 3 4 5 10] [--repeats 3]

The plant is x+ = [[1, 1], [0, 1]] x + [0, 1]' u with the notes' cost (position weight 1, input weight
0.1, terminal weight I on x_N), as a regulator (theta = x) over the box |x_i| <= 10. For each horizon
it prints a Markdown table row (regions, regions after merge=True, median build time, tree depth, point-location
times, the largest |u_explicit - u_QP| over 10^4 random states) and writes partition_N<N>.png with
the closed loop from x0 = (10, 0) on top. partition_state_constraint.png adds the velocity bound
x2 >= -1 (N = 4, the feasible set is then part of the box) and tracking_slice.png shows the
tracking form (theta = (x, r_1, r_2), N = 2) sliced at r = 2. The rows also go to table.json.

Partial enumeration (the notes' "build the database as you go"): PartialEnumerationMPC on the N = 10
regulator runs 30 closed loops of 25 steps from random states in [-8, 8] x [-3, 3] (their loops stay in
the box the cached regions are clipped to), with a table of 100 and of 8 regions; partial_enumeration.png
shows the cumulative hit rate and the table size against the step, and the regions the table holds at the
end (the 8-region table) on the full partition.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import recede as rc
from recede.examples import double_integrator

C = np.array([[1.0, 0.0]])
BOX = rc.Box([-10.0, -10.0], [10.0, 10.0])


def regulator(horizon: int, **constraints: object) -> rc.LinearMPC:
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], C, dt=1.0,
                            names={"x": ("position", "velocity")})
    return rc.LinearMPC(plant, horizon, weights=rc.Weights(x=C.T @ C, u=0.1, terminal=np.eye(2) - C.T @ C),
                        constraints=rc.Constraints(u=(-1, 1), **constraints))


def per_call(fn: object, points: object) -> float:
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        for p in points:  # type: ignore[attr-defined]
            fn(p)  # type: ignore[operator]
        best = min(best, (time.perf_counter() - start) / len(points))  # type: ignore[arg-type]
    return float(best)


def partial_enumeration(out: Path) -> dict[str, object]:
    """Closed loops through PartialEnumerationMPC with two table sizes; the cache statistics figure."""
    mpc = regulator(10)
    plant = mpc.model
    starts = np.random.default_rng(1).uniform([-8.0, -3.0], [8.0, 3.0], (30, 2))
    fig = Figure(figsize=(12, 4))
    ax_rate, ax_size, ax_part = fig.subplots(1, 3)
    summary: dict[str, object] = {}
    tables = {}
    for size, colour in ((100, "C0"), (8, "C3")):
        pe = rc.mpc.PartialEnumerationMPC(mpc, BOX, max_regions=size)
        hits, sizes, t_hit, t_miss = [], [], [], []
        for x0 in starts:
            x = x0.copy()
            for _ in range(25):
                before = pe.statistics["hits"]
                start = time.perf_counter()
                u = pe(x)
                elapsed = time.perf_counter() - start
                hit = pe.statistics["hits"] > before
                (t_hit if hit else t_miss).append(elapsed)
                hits.append(hit)
                sizes.append(pe.statistics["regions"])
                x = plant.A @ x + plant.B @ u
        steps = np.arange(1, len(hits) + 1)
        ax_rate.plot(steps, np.cumsum(hits) / steps, colour, label=f"table of {size}")
        ax_size.plot(steps, sizes, colour, label=f"table of {size}")
        stats = pe.statistics
        summary[f"max_regions={size}"] = {**stats, "hit_us": 1e6 * float(np.median(t_hit)),
                                          "miss_us": 1e6 * float(np.median(t_miss))}
        tables[size] = pe
    ax_rate.set_xlabel("call")
    ax_rate.set_ylabel("cumulative hit rate")
    ax_rate.set_ylim(0, 1)
    ax_rate.legend()
    ax_rate.set_title("30 closed loops of 25 steps, N = 10")
    ax_size.set_xlabel("call")
    ax_size.set_ylabel("regions in the table")
    ax_size.set_title("table size (LRU eviction at the cap)")
    full = rc.ExplicitMPC(mpc, region=BOX)
    for reg in full.regions:
        reg.polytope.plot(ax_part, facecolor="0.92", edgecolor="0.6", linewidth=0.3)
    for cr in tables[8]._table.regions.values():
        cr.polytope.plot(ax_part, facecolor="C3", edgecolor="k", linewidth=0.5, alpha=0.7)
    ax_part.set_title(f"8 cached regions at the end (of {len(full.regions)})")
    ax_part.set_xlabel("position")
    ax_part.set_ylabel("velocity")
    ax_part.autoscale_view()
    fig.tight_layout()
    fig.savefig(out / "partial_enumeration.png", dpi=110)
    return summary


def save(ax: object, path: Path) -> None:
    fig = ax.figure  # type: ignore[attr-defined]
    fig.set_size_inches(6, 5)
    fig.savefig(path, dpi=110, bbox_inches="tight")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/figures/explicit")
    parser.add_argument("--horizons", type=int, nargs="+", default=[2, 3, 4, 5, 10])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    X = rng.uniform(-10, 10, (10_000, 2))
    rows = []
    print("| N | regions | merged | build time (s) | tree depth | evaluate (us) | empc(x) (us) | sequential (us) "
          "| online QP (us) | max abs(u_explicit - u_QP) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for N in args.horizons:
        mpc = regulator(N)
        times = []
        for _ in range(args.repeats):
            empc = rc.ExplicitMPC(mpc, region=BOX)
            times.append(empc.build_time)
        seq = rc.ExplicitMPC(mpc, region=BOX, location="sequential")
        merged = len(rc.ExplicitMPC(mpc, region=BOX, merge=True).regions)
        err = max(float(np.abs(empc(x) - mpc(x)).max()) for x in X)
        thetas = [mpc.parameters(x) for x in X[:2000]]
        t_eval = per_call(empc.evaluate, thetas) * 1e6
        t_tree = per_call(empc, X[:2000]) * 1e6
        t_seq = per_call(seq, X[:2000]) * 1e6
        t_qp = per_call(mpc, X[:2000]) * 1e6
        row = dict(N=N, regions=len(empc.regions), merged=merged, build_time=float(np.median(times)),
                   tree_depth=empc.tree_depth, evaluate_us=t_eval, call_us=t_tree, sequential_us=t_seq, qp_us=t_qp,
                   max_error=err)
        rows.append(row)
        print(f"| {N} | {row['regions']} | {merged} | {row['build_time']:.3f} | {empc.tree_depth} "
              f"| {t_eval:.1f} | {t_tree:.1f} | {t_seq:.1f} | {t_qp:.1f} | {err:.1e} |")
        sim = rc.simulate(mpc.model, empc, [10.0, 0.0], 30)
        ax = empc.plot(trajectory=sim.x)
        ax.set_title(f"N = {N}: {len(empc.regions)} regions (closed loop from (10, 0))")
        save(ax, out / f"partition_N{N}.png")
    constrained = regulator(4, x=([-np.inf, -1.0], None))
    empc = rc.ExplicitMPC(constrained, region=BOX)
    sim = rc.simulate(constrained.model, empc, [8.0, 0.0], 30)
    ax = empc.plot(trajectory=sim.x)
    ax.set_title(f"N = 4, x2 >= -1: {len(empc.regions)} regions")
    save(ax, out / "partition_state_constraint.png")
    tracking = double_integrator().controller  # theta = (x, r_1, r_2)
    lo = np.r_[-10.0, -10.0, -5.0, -5.0]
    empc = rc.ExplicitMPC(tracking, parameter_region=rc.Box(lo, -lo))
    ax = empc.plot(fixed=[2.0, 2.0])
    ax.set_title(f"tracking, N = 2: {len(empc.regions)} regions in (x, r); slice r = 2")
    save(ax, out / "tracking_slice.png")
    stats = partial_enumeration(out)
    print("partial enumeration:", json.dumps(stats, indent=1))
    (out / "table.json").write_text(json.dumps({"explicit": rows, "partial_enumeration": stats}, indent=2))
    print(f"wrote {out}/partition_N*.png, partition_state_constraint.png, tracking_slice.png, "
          "partial_enumeration.png, table.json")


if __name__ == "__main__":
    main()
