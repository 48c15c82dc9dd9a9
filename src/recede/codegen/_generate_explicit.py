"""generate_c for an ExplicitMPC: the region table and a point-location tree as data, a fixed C evaluator.

Only the controller's export is read: ``extra["regions"]`` (``polytope`` (A, b) over theta, ``gain``,
``offset``) and the parameter layout (theta = [x; r_1..r_N; u_prev; v_0..]), with the sizes of the protocol.
The tree is built here (``recede.sets.search_tree``, as the controller builds its own), not taken from it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_int
from ..errors import InvalidParameterError
from ..sets import SearchTree, search_tree
from ._c_text import c_array, fill_template, header_head, size_macros, status_enum, version
from ._explicit_c import EXPLICIT_TEMPLATE
from ._generate import write_files
from ._source import Source

FloatArray = NDArray[np.float64]

__all__ = ["ExplicitData", "explicit_data", "write_explicit_sources", "REGION_TOL"]

_OWNER = "generate_c"
REGION_TOL = {"double": 1e-8, "float": 1e-5}  # region membership: A theta - b <= tol (1 + max|theta|)


@dataclass(frozen=True, eq=False)
class ExplicitData:
    """The arrays of ``<prefix>_data.c`` for an explicit law, and the tree they encode."""

    __slots__ = ("arrays", "tree", "sizes", "digest")
    arrays: dict[str, NDArray[Any]]
    tree: SearchTree
    sizes: dict[str, int]
    digest: str


def _block_start(block: slice | None) -> int:
    return -1 if block is None else int(block.start)


def explicit_data(source: Source, float_type: str) -> ExplicitData:
    """Region table and tree of an explicit law (its export and its sizes only)."""
    export, law = source.export, source.controller
    lay = export.layout
    nth = int(lay.size)
    regions = export.extra["regions"]
    if not regions:
        raise InvalidParameterError(f"{_OWNER}: the ExplicitMPC has no region (its problem is infeasible on the "
                                    "whole parameter region), so there is no law to generate.")
    polytopes = [reg.polytope for reg in regions]
    tree = search_tree(polytopes, nth)
    nu = law.nu
    A = np.vstack([P.A for P in polytopes])
    b = np.concatenate([P.b for P in polytopes])
    row_start = np.concatenate([[0], np.cumsum([P.b.shape[0] for P in polytopes])]).astype(np.intp)
    gain = np.stack([np.asarray(reg.gain, dtype=np.float64).reshape(nu, nth) for reg in regions])
    offset = np.stack([np.asarray(reg.offset, dtype=np.float64).reshape(nu) for reg in regions])
    arrays: dict[str, NDArray[Any]] = {
        "A": A, "b": b, "gain": gain, "offset": offset, "normal": tree.normal, "split": tree.offset,
        "row_start": row_start, "left": tree.left, "right": tree.right, "leaf_start": tree.start,
        "leaf_count": tree.count, "leaf_regions": tree.regions,
    }
    for name in ("A", "b", "gain", "offset", "normal", "split"):
        value = arrays[name]
        if not np.all(np.isfinite(value)):
            raise InvalidParameterError(f"{_OWNER}: the explicit law's array {name} is not finite.")
        if float_type == "float" and np.abs(value).max(initial=0.0) > 3e38:
            raise InvalidParameterError(f"{_OWNER}: the array {name} overflows float; use float_type='double'.")
    n_v = law.nv
    sizes = dict(nx=law.nx, nu=nu, ny=law.ny, nv=n_v, horizon=export.horizon, ntheta=nth, regions=len(regions),
                 rows=int(b.shape[0]), nodes=tree.n_nodes, depth=tree.depth, max_leaf=tree.max_leaf,
                 theta_r=_block_start(lay.r), theta_u_prev=_block_start(lay.u_prev), theta_v=_block_start(lay.v),
                 v_rows=0 if lay.v is None else (lay.v.stop - lay.v.start) // max(n_v, 1),
                 input_delay=export.input_delay)
    digest = hashlib.sha256()
    digest.update(b"explicit")
    digest.update(repr(sorted(sizes.items())).encode())
    digest.update(float_type.encode())
    for name in sorted(arrays):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(arrays[name], dtype=np.float64).tobytes())
    return ExplicitData(arrays, tree, sizes, digest.hexdigest())


def _header(prefix: str, data: ExplicitData, float_type: str, source: Source) -> str:
    P, s = prefix.upper(), data.sizes
    macros = size_macros(s, "state length (with input delay: x, then queued inputs)") + [
              ("NTHETA", s["ntheta"], "length of theta"),
              ("THETA_R", s["theta_r"], "offset of r_1..r_N in theta (-1: not used)"),
              ("THETA_U_PREV", s["theta_u_prev"], "offset of u_prev in theta (-1: not used)"),
              ("THETA_V", s["theta_v"], "offset of v_0.. in theta (-1: not used)"),
              ("V_ROWS", s["v_rows"], "rows of the disturbance block (d + N + 1)"),
              ("INPUT_DELAY", s["input_delay"], "compensated input delay d"),
              ("REGIONS", s["regions"], "regions of the law"), ("ROWS", s["rows"], "half-spaces of all regions"),
              ("NODES", s["nodes"], "nodes of the search tree"), ("DEPTH", s["depth"], "depth of the search tree"),
              ("MAX_LEAF", s["max_leaf"], "most candidate regions in one leaf")]
    guard = f"{P}_H_INCLUDED"
    ft = f"{prefix}_float"
    v_arg = f"const {ft} *v, " if s["nv"] else ""
    outcome = (f"On {P}_OPTIMAL the move is written into u\n * ({P}_NU entries); outside every region "
               f"{P}_INFEASIBLE is returned and u is left unchanged.\n * No state is kept between calls except "
               f"the index of the last region ({prefix}_region).")
    head = header_head(prefix, "an ExplicitMPC", source.controller, "x", f"x has {P}_NX entries", s, outcome,
                       float_type, data.digest, macros)
    return head + f"""
#define {P}_TOL_REGION (({ft}){REGION_TOL[float_type]!r}) /* A theta - b <= TOL (1 + max|theta|) */

{status_enum(prefix)}

/* The move u (nu) at state x; returns a {prefix}_status. */
int {prefix}_step(const {ft} *x, const {ft} *r, const {ft} *u_prev, {v_arg}{ft} *u);
/* The same with reference and disturbance previews (nr, nvr >= 1 rows; NULL means zeros). */
int {prefix}_step_preview(const {ft} *x, const {ft} *r, int nr, const {ft} *u_prev, const {ft} *v, int nvr,
    {ft} *u);
/* A static text for a status code. */
const char *{prefix}_status_message(int status);
/* The region (0..{P}_REGIONS-1) of the last step, -1 if it found none. */
int {prefix}_region(void);
/* Forget the last region. */
void {prefix}_reset(void);

#endif /* {guard} */
"""


_ARRAYS = (("A", "float", "half-spaces of every region, stacked (ROWS x NTHETA)"),
           ("b", "float", "their right-hand sides (ROWS)"),
           ("row_start", "int", "region k has rows row_start[k]..row_start[k+1]-1 (REGIONS + 1)"),
           ("gain", "float", "u = gain_k theta + offset_k (REGIONS x NU x NTHETA)"),
           ("offset", "float", "(REGIONS x NU)"),
           ("normal", "float", "hyperplane of each tree node (NODES x NTHETA; zeros at leaves)"),
           ("split", "float", "go left when normal' theta <= split (NODES)"),
           ("left", "int", "left child, -1 at a leaf (NODES)"), ("right", "int", "right child (NODES)"),
           ("leaf_start", "int", "first candidate of a leaf in leaf_regions (NODES)"),
           ("leaf_count", "int", "number of candidates of a leaf (NODES)"),
           ("leaf_regions", "int", "candidate regions of the leaves, ascending within a leaf"))


def _data_files(prefix: str, data: ExplicitData, float_type: str) -> tuple[str, str]:
    P, ft = prefix.upper(), f"{prefix}_float"

    def ctype(kind: str) -> str:
        return ft if kind == "float" else "int"

    decl = "\n".join(f"extern const {ctype(kind)} {prefix}_data_{name}[]; /* {what} */" for name, kind, what in _ARRAYS)
    header = f"""/* {prefix}_data.h -- generated by recede {version()}; do not edit. Internal to the evaluator. */
#ifndef {P}_DATA_H_INCLUDED
#define {P}_DATA_H_INCLUDED

#include "{prefix}.h"

{decl}

#endif /* {P}_DATA_H_INCLUDED */
"""
    body = [f"""/* {prefix}_data.c -- generated by recede {version()}; do not edit.
 * Region table and point-location tree of an explicit MPC law; data hash {data.digest}.
 */
#include "{prefix}_data.h"
"""]
    for name, kind, what in _ARRAYS:
        body.append(f"/* {what} */\n" + c_array(ctype(kind), f"{prefix}_data_{name}", data.arrays[name], float_type))
    return header, "\n".join(body)


def write_explicit_sources(source: Source, directory: Path, prefix: str, float_type: str,
                           max_iter: int | None) -> tuple[dict[str, Path], ExplicitData]:
    """Write ``<prefix>.h``, ``<prefix>_data.h``, ``<prefix>_data.c`` and ``<prefix>_explicit.c``."""
    if max_iter is not None:
        as_int(max_iter, "max_iter", owner=_OWNER, minimum=1)  # checked, but an explicit law does not iterate
    data = explicit_data(source, float_type)
    directory.mkdir(parents=True, exist_ok=True)
    data_header, data_source = _data_files(prefix, data, float_type)
    files = {
        "header": (directory / f"{prefix}.h", _header(prefix, data, float_type, source)),
        "data_header": (directory / f"{prefix}_data.h", data_header),
        "data": (directory / f"{prefix}_data.c", data_source),
        "solver": (directory / f"{prefix}_explicit.c", fill_template(EXPLICIT_TEMPLATE, prefix)),
    }
    return write_files(files), data
