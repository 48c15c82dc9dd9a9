"""Invariant sets, vertices and volume at 4 to 8 states: recede.sets against pycddlib written by hand.

Usage::

    python bench/sets_cdd.py [--json out/bench_sets_cdd.json] [--repeat 15] [--problems ...] [--only ...]

Problems: chains of double integrators (``docs/benchmarks.md``, section "Sets at 4 to 8 states"): ``b``
blocks x_i = (position, velocity), each A_i = [[1, 1], [0, 1]], B_i = [0.5, 1]' (dt = 1, one input per
block), the velocity of block i driving the position of block i + 1 by 0.05 (``fwd``) or also the velocity
of block i + 1 driving the position of block i (``both``); K = LQR(Q = I, R = I) from ``rc.dlqr``,
u = K x; X = {|position| <= 5, |velocity| <= v_max} & {|K x|_inf <= 1}; W = {|w|_inf <= 0.2}.

chain2       1 block (2 states), fwd, v_max = 5          the 2-state reference point
chain4       2 blocks (4 states), fwd, v_max = 5
chain6       3 blocks (6 states), fwd, v_max = 5         the issue's 6-state MRPI
chain6_both  3 blocks, both ways, v_max = 2              30 facets, 814 vertices (Qhull used to fail here)
chain8       4 blocks (8 states), fwd, v_max = 5         24 facets, 1296 vertices

Methods:

recede          ``maximal_invariant_set(A + B K, X, W)``; then, on a fresh ``Polytope`` of its rows,
                ``vertices()`` and ``volume()`` (timed apart: ``recede_vertices``, ``recede_volume``)
cdd_gt          the same algorithm (Gilbert-Tan rows with the robust tightening, a row kept when it cuts the
                current set) written by hand on pycddlib: one cdd LP per new row
                (``cdd.linprog_from_array`` / ``linprog_solve``), the kept rows reduced at the end by
                ``cdd.matrix_redundancy_remove``
cdd_pre         the notes' iteration X_{k+1} = pre(X_k; W) & X_k on pycddlib: each set reduced by
                ``cdd.matrix_redundancy_remove``, stopped when every new row holds on X_k (cdd LPs)
cdd_vertices    pycddlib's vertex enumeration (``polyhedron_from_matrix``, ``copy_generators``) of the MRPI,
                with its default row order, and (``cdd_volume``, up to 6 states) scipy's ConvexHull volume
                of those vertices

pycddlib-standalone 3.0.0 (PyPI) builds from source with a C compiler and has floating-point cdd only (no
cdd.gmp). Every set is compared with recede's by support values in 64 directions; the vertex lists by count
and Hausdorff distance against an exhaustive reference (every n-subset of the facet rows, solved and kept
when feasible; untimed). A sample is the mean of enough back-to-back calls to last about 50 ms; the table
gives the median over ``--repeat`` samples, methods in rotating order, and each method's time as a ratio to
the fastest cdd route of the same problem (``x cdd``). A peer that is missing or fails is reported, never
fatal.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import itertools
import json
import math
import platform
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import recede as rc
from recede.sets import Polytope, maximal_invariant_set
from recede.sets._reachability import maximize, support_program


# -- problems --------------------------------------------------------------------------------------
def chain(blocks: int, coupling: str, v_max: float) -> dict[str, Any]:
    n = 2 * blocks
    A, B = np.zeros((n, n)), np.zeros((n, blocks))
    for i in range(blocks):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[1.0, 1.0], [0.0, 1.0]]
        B[2 * i:2 * i + 2, i] = [0.5, 1.0]
        if i + 1 < blocks:
            A[2 * (i + 1), 2 * i + 1] = 0.05
            if coupling == "both":
                A[2 * i, 2 * (i + 1) + 1] = 0.05
    K, _ = rc.dlqr(A, B, np.eye(n), np.eye(blocks))
    hi = np.tile([5.0, v_max], blocks)
    H = np.vstack([np.eye(n), -np.eye(n), K, -K])
    h = np.concatenate([hi, hi, np.ones(2 * blocks)])
    return dict(A_cl=A + B @ K, H=H, h=h, w=0.2 * np.ones(n), n=n)


def problems() -> dict[str, dict[str, Any]]:
    return {"chain2": chain(1, "fwd", 5.0), "chain4": chain(2, "fwd", 5.0), "chain6": chain(3, "fwd", 5.0),
            "chain6_both": chain(3, "both", 2.0), "chain8": chain(4, "fwd", 5.0)}


# -- pycddlib by hand --------------------------------------------------------------------------------
def _cdd_max(G: np.ndarray, g: np.ndarray, d: np.ndarray) -> float:
    import cdd

    lp = cdd.linprog_from_array(np.vstack([np.column_stack([g, -G]), np.r_[0.0, d]]),
                                obj_type=cdd.LPObjType.MAX)
    cdd.linprog_solve(lp)
    if lp.status != cdd.LPStatusType.OPTIMAL:
        raise RuntimeError(f"cdd LP status {lp.status}")
    return float(lp.obj_value)


def _cdd_reduce(G: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[int | None]]:
    import cdd

    mat = cdd.matrix_from_array(np.column_stack([g, -G]), rep_type=cdd.RepType.INEQUALITY)
    _, positions = cdd.matrix_redundancy_remove(mat)
    M = np.array(mat.array, dtype=float)
    return -M[:, 1:], M[:, 0], list(positions)


def run_cdd_gt(p: dict[str, Any], iters: int = 200, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Gilbert-Tan on pycddlib: one cdd LP per new row, redundancy removed by cdd at the end."""
    A_cl, H, h, w = p["A_cl"], p["H"], p["h"], p["w"]
    norms = np.linalg.norm(H, axis=1)
    H, h = H / norms[:, None], h / norms
    KA, Kb = H, h
    P, tight = H.copy(), np.zeros(H.shape[0])
    for _ in range(iters):
        tight = tight + np.abs(P) @ w                      # h_W((A^t)' H_i') for the box W, closed form
        P = P @ A_cl
        nr = np.linalg.norm(P, axis=1)
        R, r = P / nr[:, None], (h - tight) / nr
        new = [i for i in range(R.shape[0]) if _cdd_max(KA, Kb, R[i]) > r[i] + tol * (1 + abs(r[i]))]
        if not new:
            G, g, _ = _cdd_reduce(KA, Kb)
            return G, g
        KA, Kb = np.vstack([KA, R[new]]), np.concatenate([Kb, r[new]])
    raise RuntimeError("no convergence")


def run_cdd_pre(p: dict[str, Any], iters: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """X_{k+1} = pre(X_k; W) & X_k on pycddlib, stopped when X_k is inside pre(X_k; W)."""
    A_cl, G, g, w = p["A_cl"], p["H"], p["h"], p["w"]
    for _ in range(iters):
        A2 = np.vstack([G, G @ A_cl])
        b2 = np.concatenate([g, g - np.abs(G) @ w])
        G2, g2, pos = _cdd_reduce(A2, b2)
        new = [q for q in pos[G.shape[0]:] if q is not None]
        if all(_cdd_max(G, g, G2[q]) <= g2[q] + 1e-9 * (1 + abs(g2[q])) for q in new):
            return G2, g2
        G, g = G2, g2
    raise RuntimeError("no convergence")


def cdd_vertices(G: np.ndarray, g: np.ndarray) -> np.ndarray:
    import cdd

    mat = cdd.matrix_from_array(np.column_stack([g, -G]), rep_type=cdd.RepType.INEQUALITY)
    gen = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array, dtype=float)
    gen = gen.reshape(-1, G.shape[1] + 1)
    if np.any(gen[:, 0] == 0):
        raise RuntimeError("cdd returned rays for a bounded set")
    return gen[:, 1:]


# -- references -----------------------------------------------------------------------------------
def exhaustive_vertices(G: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Every feasible intersection of n rows, near-duplicates merged (the reference; untimed)."""
    m, n = G.shape
    found = []
    for chunk in _batched(itertools.combinations(range(m), n), 50_000):
        rows = np.array(chunk)
        M = G[rows]
        ok = np.linalg.cond(M) < 1e10
        X = np.linalg.solve(M[ok], g[rows[ok]][..., None])[..., 0]
        found.append(X[np.all(X @ G.T <= g + 1e-9 * max(1.0, float(np.abs(g).max())), axis=1)])
    V = np.vstack(found)
    V = V[np.lexsort(V.T[::-1])]
    keep = [0]
    scale = 1e-7 * max(1.0, float(np.abs(V).max()))
    for i in range(1, V.shape[0]):
        if np.min(np.max(np.abs(V[keep] - V[i]), axis=1)) > scale:
            keep.append(i)
    return V[keep]


def _batched(it: Any, size: int) -> Any:
    while True:
        chunk = tuple(itertools.islice(it, size))
        if not chunk:
            return
        yield chunk


def hausdorff(V: np.ndarray, W: np.ndarray) -> float:
    if V.shape[0] == 0 or W.shape[0] == 0:
        return float("inf")
    D = np.max(np.abs(V[:, None, :] - W[None, :, :]), axis=2)
    return float(max(D.min(axis=0).max(), D.min(axis=1).max()))


def directions(n: int, k: int = 64) -> np.ndarray:
    rng = np.random.default_rng(0)
    D = np.vstack([np.eye(n), -np.eye(n), rng.normal(size=(k - 2 * n, n))])
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def supports(A: np.ndarray, b: np.ndarray, D: np.ndarray) -> np.ndarray:
    return np.asarray(maximize(support_program(A, b), D))


# -- methods --------------------------------------------------------------------------------------
def run_recede(p: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    S = maximal_invariant_set(p["A_cl"], Polytope(p["H"], p["h"]), rc.Box(-p["w"], p["w"]))
    return np.asarray(S.A), np.asarray(S.b)


SET_METHODS: dict[str, Callable[[dict[str, Any]], tuple[np.ndarray, np.ndarray]]] = {
    "recede": run_recede, "cdd_gt": run_cdd_gt, "cdd_pre": run_cdd_pre,
}


def timed(f: Callable[[], Any], inner: int) -> tuple[float, Any]:
    t0 = time.perf_counter()
    for _ in range(inner):
        out = f()
    return (time.perf_counter() - t0) / inner, out


def version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def bench_problem(p: dict[str, Any], methods: list[str], repeat: int) -> dict[str, Any]:
    """Time the MRPI methods in rotating order, then the vertex and volume routes on the MRPI."""
    times: dict[str, list[float]] = {m: [] for m in methods}
    inner: dict[str, int] = {}
    sets: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    errors: dict[str, str] = {}
    for rep in range(repeat + 1):
        order = methods[rep % len(methods):] + methods[:rep % len(methods)]
        for m in order:
            if m in errors:
                continue
            try:
                k = inner.get(m, 1)
                elapsed, sets[m] = timed(lambda: SET_METHODS[m](p), k)
            except Exception as exc:  # a peer's failure is reported, never fatal
                errors[m] = f"{type(exc).__name__}: {str(exc)[:160]}"
                continue
            if m not in inner:  # the first (single) call warms up and sets the calls per sample
                inner[m] = max(1, min(200, int(0.05 / max(elapsed, 1e-6))))
            else:
                times[m].append(elapsed)
    entry: dict[str, Any] = {}
    D = directions(p["n"])
    ref_support = supports(*sets["recede"], D) if "recede" in sets else None
    for m in methods:
        if m in errors or not times[m]:
            entry[m] = {"status": "unavailable", "error": errors.get(m, "no sample")}
            continue
        row: dict[str, Any] = {"status": "ok", "median_s": float(np.median(times[m])),
                               "min_s": float(np.min(times[m])), "max_s": float(np.max(times[m])),
                               "samples": len(times[m]), "calls_per_sample": inner[m],
                               "halfspaces": int(sets[m][0].shape[0])}
        if ref_support is not None:
            h = supports(*sets[m], D)
            row["max_support_diff_rel"] = float(np.max(np.abs(h - ref_support)) / np.max(np.abs(ref_support)))
        entry[m] = row
    peers = [entry[m]["median_s"] for m in ("cdd_gt", "cdd_pre") if entry.get(m, {}).get("status") == "ok"]
    if peers:
        for m in methods:
            if entry[m].get("status") == "ok":
                entry[m]["ratio_to_cdd"] = entry[m]["median_s"] / min(peers)
    if "recede" in sets:
        entry.update(bench_vertices(*sets["recede"], repeat))
    return entry


def bench_vertices(G: np.ndarray, g: np.ndarray, repeat: int) -> dict[str, Any]:
    """vertices() and volume() of recede on a fresh Polytope of the MRPI's rows, and pycddlib's vertices."""
    n = G.shape[1]
    out: dict[str, Any] = {}
    ref = exhaustive_vertices(G, g) if math.comb(G.shape[0], n) <= 2_000_000 else None
    ref_note = {} if ref is None else {"reference_vertices": int(ref.shape[0])}

    def fresh_vertices() -> np.ndarray:
        return Polytope(G, g).vertices()

    def fresh_volume() -> float:
        return Polytope(G, g).volume()

    routes: dict[str, Callable[[], Any]] = {"recede_vertices": fresh_vertices, "recede_volume": fresh_volume,
                                            "cdd_vertices": lambda: cdd_vertices(G, g)}
    if n <= 6:
        from scipy.spatial import ConvexHull

        routes["cdd_volume"] = lambda: float(ConvexHull(cdd_vertices(G, g)).volume)
    results: dict[str, Any] = {}
    for name, f in routes.items():
        try:
            first, value = timed(f, 1)
            k = max(1, min(50, int(0.05 / max(first, 1e-6))))
            samples = [timed(f, k)[0] for _ in range(max(3, repeat // 3))]
        except Exception as exc:
            out[name] = {"status": "failed", "error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:160]}"}
            continue
        results[name] = value
        row: dict[str, Any] = {"status": "ok", "median_s": float(np.median(samples)), **ref_note}
        if name.endswith("vertices"):
            V = np.asarray(value)
            row["vertices"] = int(V.shape[0])
            if ref is not None:
                row["hausdorff_to_reference"] = hausdorff(V, ref)
                row["correct"] = bool(V.shape[0] == ref.shape[0] and row["hausdorff_to_reference"] <= 1e-6)
        else:
            row["volume"] = float(value)
        out[name] = row
    if "recede_volume" in results and "cdd_volume" in results:
        out["recede_volume"]["rel_diff_to_cdd_volume"] = abs(results["recede_volume"] - results["cdd_volume"]) / \
            results["cdd_volume"]
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default=None, help="write the results here")
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--problems", nargs="*", default=None)
    parser.add_argument("--only", nargs="*", default=None, help="MRPI methods to run (recede, cdd_gt, cdd_pre)")
    args = parser.parse_args(argv)
    probs = problems()
    names = args.problems or list(probs)
    methods = args.only or list(SET_METHODS)
    results = {name: bench_problem(probs[name], methods, args.repeat) for name in names}
    meta = {
        "python": platform.python_version(), "machine": platform.platform(),
        "versions": {k: version(k) for k in ("recede", "numpy", "scipy", "highspy", "pycddlib-standalone",
                                              "pycddlib")},
        "repeat": args.repeat, "command": " ".join([sys.executable.split("/")[-1], *sys.argv]),
    }
    print_table(results)
    print("versions:", ", ".join(f"{k} {v}" for k, v in meta["versions"].items()))
    out = {"meta": meta, "results": results}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return out


def print_table(results: dict[str, Any]) -> None:
    print(f"{'problem':<12} {'method':<16} {'median':>10} {'x cdd':>7} {'rows':>5} {'support diff':>12}  notes")
    for name, entry in results.items():
        for m, row in entry.items():
            if row.get("status") != "ok":
                print(f"{name:<12} {m:<16} {row.get('status', ''):>10}  {row.get('error', '')[:90]}")
                continue
            ratio = row.get("ratio_to_cdd")
            notes = []
            if "vertices" in row:
                notes.append(f"{row['vertices']} vertices")
                if "reference_vertices" in row:
                    notes.append(f"reference {row['reference_vertices']}, "
                                 f"{'correct' if row.get('correct') else 'WRONG'}")
            if "volume" in row:
                notes.append(f"volume {row['volume']:.6g}")
            print(f"{name:<12} {m:<16} {row['median_s'] * 1e3:>8.2f}ms "
                  f"{'' if ratio is None else f'{ratio:.2f}x':>7} {row.get('halfspaces', ''):>5} "
                  f"{row.get('max_support_diff_rel', float('nan')):>12.1e}  {'; '.join(notes)}")


if __name__ == "__main__":
    main()
