"""ExplicitMPC: a LinearMPC's exact piecewise-affine law, computed offline by multiparametric QP.

The law is over the QP's parameter vector ``theta = (x, r, u_prev, v)`` restricted to the blocks the
controller uses (``mpc.layout``). Online, ``solve`` locates theta in the partition (a binary search
tree over region facets, or a sequential search) and evaluates ``z = F theta + g`` there.
"""

from __future__ import annotations

import dataclasses
import itertools
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from ..._controller import ConstraintSpec, Controller, CostTerms, Export, Signals, Step
from ..._frozen import Frozen, view
from ..._validate import as_choice, describe
from ...errors import DimensionError, InfeasibleError, InvalidParameterError
from ...qp import Status
from ...sets import Polytope, SearchTree, search_tree
from ..linear import LinearMPC
from ._mpqp import CriticalRegion, _vertices, solve_mpqp

FloatArray = NDArray[np.float64]

__all__ = ["ExplicitMPC", "Region", "parameter_bound"]

_OWNER = "ExplicitMPC"
_OPTIMAL, _INFEASIBLE = Status.OPTIMAL, Status.INFEASIBLE
_NAN = float("nan")
_OUTSIDE = ("outside every region of the explicit law (the QP is infeasible here, or theta lies outside the "
            "region the law was computed on)")


@dataclass(frozen=True, eq=False)
class Region(Frozen):
    """One region of an explicit law: ``u = gain @ theta + offset`` for theta in ``polytope``.

    Attributes
    ----------
    polytope : Polytope
        The critical region in theta-space (``mpc.layout`` says which entry is which).
    gain : ndarray (nu, n_theta)
    offset : ndarray (nu,)
        The first move's affine law on the region.
    active_set : tuple of int
        The QP's active constraints (``Solution.active_set``'s numbering).
    """

    __slots__ = ("polytope", "gain", "offset", "active_set")
    polytope: Polytope
    gain: FloatArray
    offset: FloatArray
    active_set: tuple[int, ...]

    def __repr__(self) -> str:
        return f"Region(halfspaces={self.polytope.n_constraints}, active_set={self.active_set})"


def _linear(coefficients: Any, constant: float | None = None) -> str:
    """Python source of ``sum_j c_j t_j (+ constant)``; zero coefficients kept so that NaN propagates."""
    terms = " + ".join(f"{float(c)!r}*t{j}" for j, c in enumerate(coefficients))
    return terms if constant is None else f"{terms} + {float(constant)!r}"


def _compile_point(tree: SearchTree, regions: tuple[Region, ...], n: int, tol: float) -> Callable[..., Any]:
    """The tree as one generated Python function ``point(t0, .., t{n-1}) -> (k, u)``, ``(-1, None)`` outside.

    Every node is an ``if`` on its hyperplane; every leaf checks its regions' rows (``<= b + tol``) and
    returns the region index and its first move as a tuple. Plain float arithmetic, so a call costs
    about a microsecond; NaN or infinite entries fail every row and give ``(-1, None)``.
    """
    lines = [f"def point({', '.join(f't{j}' for j in range(n))}):"]

    def emit(node: int, depth: int) -> None:
        pad = "    " * (depth + 1)
        if tree.left[node] >= 0:
            lines.append(f"{pad}if {_linear(tree.normal[node])} <= {float(tree.offset[node])!r}:")
            emit(tree.left[node], depth + 1)
            lines.append(f"{pad}else:")
            emit(tree.right[node], depth + 1)
            return
        for k in tree.candidates(node).tolist():
            reg = regions[k]
            rows = " and ".join(f"{_linear(a)} <= {float(b) + tol!r}" for a, b in zip(reg.polytope.A, reg.polytope.b))
            law = ", ".join(_linear(g, o) for g, o in zip(reg.gain, reg.offset))
            lines.append(f"{pad}if {rows}:")
            lines.append(f"{pad}    return {k}, ({law},)")
        lines.append(f"{pad}return -1, None")

    if regions:
        emit(0, 0)
    else:
        lines.append("    return -1, None")
    namespace: dict[str, Any] = {}
    exec(compile("\n".join(lines), "<explicit-mpc point location>", "exec"), namespace)  # noqa: S102 (our floats only)
    point: Callable[..., Any] = namespace["point"]
    return point


class ExplicitMPC(Controller):
    """The explicit (piecewise-affine) form of a condensed LinearMPC, exact on a bounded parameter region.

    Parameters
    ----------
    mpc : LinearMPC
        A condensed LinearMPC (positive definite Hessian).
    region : Polytope, optional
        Bounded set of states x (dimension ``mpc.nx``) over which to compute the law.
    parameter_region : Polytope, optional
        Bounded set over the whole theta (dimension ``mpc.layout.size``), intersected with ``region``.
        Required when theta holds more than the state (references, ``u_prev``, measured disturbances):
        those blocks have no natural bound.
    merge : bool, default False
        Merge regions with the same first-move law whose union is convex (greedy, pairwise; theta of at
        most 6 entries). A merged region's ``active_set`` is that of its first constituent; ``solve``
        still reports the plan and active set of the unmerged critical region holding theta.
    location : {"tree", "sequential"}, default "tree"
        Point location online: a binary search tree over region facets (compiled once into a Python
        function of plain float comparisons), or a search of the regions in turn (one matrix product).
    progress : bool or callable, optional
        ``True`` prints a one-line progress count to stderr while the partition is built; a callable is
        called as ``progress(regions_found, regions_queued)``.

    Notes
    -----
    ``empc.regions`` holds :class:`Region` objects, ``u = gain @ theta + offset`` with theta from
    ``mpc.parameters(x, r=, u_prev=, v=)``. ``solve`` returns a :class:`Solution` whose ``message``
    names the region (``"explicit law, region k"``) and whose ``active_set`` is the region's; ``locate``
    gives the region index alone (-1 outside the partition); ``evaluate(theta)`` is the lean path from a
    ready parameter vector to the move. Outside every region (the QP is infeasible there, or theta lies
    outside the given region) ``solve`` returns status INFEASIBLE and ``empc(...)`` raises
    InfeasibleError. Points within ``1e-8 (1 + max |theta| over the bound)`` of a region count as inside.
    The controller keeps no state between calls. ``replace(**changes)`` takes this class's arguments and
    the LinearMPC's (``horizon=``, ``weights=``, ...; those go to ``mpc.replace``) and builds a new law.
    Pickling ships the partition (unpickling does not recompute it).
    """

    __slots__ = ("mpc", "regions", "bound", "build_time", "location", "_critical", "_members", "_stack",
                 "_tree", "_tol", "_point", "_x_only")
    _replace_through: ClassVar[str] = "mpc"
    mpc: LinearMPC
    regions: tuple[Region, ...]
    bound: Polytope
    build_time: float
    location: str
    _critical: tuple[CriticalRegion, ...]
    _members: tuple[tuple[int, ...], ...]
    _stack: tuple[FloatArray, FloatArray, NDArray[np.intp]]
    _tree: SearchTree
    _tol: float
    _point: Callable[..., Any]
    _x_only: bool

    def __init__(self, mpc: LinearMPC, region: Polytope | None = None, *, parameter_region: Polytope | None = None,
                 merge: bool = False, location: str = "tree",
                 progress: bool | Callable[[int, int], None] | None = None) -> None:
        if not isinstance(mpc, LinearMPC):
            raise InvalidParameterError(f"The 'mpc' parameter of {_OWNER} must be a LinearMPC; got {describe(mpc)}.")
        if mpc.tail_gain is not None:
            raise InvalidParameterError(f"The 'mpc' parameter of {_OWNER} must have tail='hold': the law is read from "
                                        "the QP's variables, and tail='lqr' inputs are not among them.")
        if mpc.formulation != "condensed":
            raise InvalidParameterError(f"The 'mpc' of {_OWNER} must use formulation='condensed'; got "
                                        f"{mpc.formulation!r}. Use mpc.replace(formulation='condensed').")
        location = as_choice(location, "location", owner=_OWNER, choices=("tree", "sequential"))
        if not isinstance(merge, (bool, np.bool_)):
            raise InvalidParameterError(f"The 'merge' parameter of {_OWNER} must be a bool; got {describe(merge)}.")
        bound = parameter_bound(mpc, region, parameter_region)
        if merge and bound.dim > 6:
            raise InvalidParameterError(f"merge=True of {_OWNER} needs theta of at most 6 entries (vertex hulls); "
                                        f"theta has {bound.dim}.")
        start = time.perf_counter()
        sol = solve_mpqp(mpc.qp, bound, progress=_progress_printer() if progress is True else progress or None)
        if progress is True:
            print(file=sys.stderr)
        first = mpc.design.u_index[0]
        regions = []
        for cr in sol.regions:
            gain, offset = cr.F[first].copy(), cr.g[first].copy()
            gain.flags.writeable = offset.flags.writeable = False
            regions.append(Region(cr.polytope, gain, offset, cr.active_set))
        members: list[tuple[int, ...]] = [(k,) for k in range(len(regions))]
        if merge:
            regions, members = _merge(regions)
        A = np.vstack([r.polytope.A for r in regions]) if regions else np.zeros((0, bound.dim))
        b = np.concatenate([r.polytope.b for r in regions]) if regions else np.zeros(0)
        starts = np.cumsum([0] + [r.polytope.b.shape[0] for r in regions])[:-1].astype(np.intp)
        tree = search_tree([r.polytope for r in regions], bound.dim,
                           vertices=None if merge else lambda k: _vertices(regions[k].polytope.A,
                                                                           regions[k].polytope.b,
                                                                           sol.regions[k].center))
        extent = sol.bound.support(np.vstack([np.eye(bound.dim), -np.eye(bound.dim)]))
        tol = 1e-8 * (1.0 + float(np.max(np.abs(extent))))
        self._set(mpc=mpc, regions=tuple(regions), bound=sol.bound, location=location, _critical=sol.regions,
                  _members=tuple(members), _stack=(A, b, starts), _tree=tree, _tol=tol,
                  _x_only=bool(mpc.layout.size == mpc.nx))
        self._set(_point=_compile_point(tree, self.regions, bound.dim, tol))
        self._set(build_time=time.perf_counter() - start)

    def _portable_fields(self) -> dict[str, Any]:
        """The computed partition (unpickling does not rebuild it; the compiled locator is regenerated on first
        use, see ``__getattr__``)."""
        fields = {name: getattr(self, name) for name in self.__slots__ if name != "_point"}
        return {**fields, "_params": self._params, "_policy": self._policy, "_memory": self._new_memory()}

    def __getattr__(self, name: str) -> Any:
        """Only for ``_point`` of an unpickled controller (a generated function does not pickle): compiled anew
        from the tree and the regions, once."""
        if name != "_point":
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        point = _compile_point(self._tree, self.regions, self.bound.dim, self._tol)
        object.__setattr__(self, "_point", point)
        return point

    # -- views used by simulate and friends ---------------------------------------------------------
    nx: int = view("mpc.nx", "Length of the state ``solve`` expects.")
    nu: int = view("mpc.nu", "Number of inputs.")
    ny: int = view("mpc.ny", "Number of outputs.")
    nv: int = view("mpc.nv", "Number of measured disturbances.")
    horizon: int = view("mpc.horizon", "Prediction horizon N.")
    dt: float = view("mpc.dt", "Sample time in seconds.")
    layout: Any = view("mpc.layout", "Where each block sits in theta (``mpc.layout``).")
    signals: Signals = view("mpc.signals", "The signal names and time unit of ``mpc``.")
    bounds: dict[str, tuple[FloatArray, FloatArray]] = view("mpc.bounds", "The MPC's resolved bounds.")
    u_ref: FloatArray = view("mpc.u_ref", "Target of the input weight.")
    tree_depth: int = view("_tree.depth", "Depth of the point-location tree.")

    # -- point location ------------------------------------------------------------------------------
    def _locate(self, theta: FloatArray, method: str) -> int:
        if method == "sequential":
            A, b, starts = self._stack
            if not starts.size:
                return -1
            worst = np.maximum.reduceat(A @ theta - b, starts)
            hit = np.flatnonzero(worst <= self._tol)
            return int(hit[0]) if hit.size else -1
        k: int = self._point(*theta.tolist())[0]
        return k

    def _member(self, k: int, theta: FloatArray) -> int:
        """The critical region (index into the unmerged partition) of region ``k`` that holds theta."""
        members = self._members[k]
        if len(members) == 1:
            return members[0]
        worst = [float(np.max(self._critical[j].polytope.A @ theta - self._critical[j].polytope.b))
                 for j in members]
        return members[int(np.argmin(worst))]

    def locate(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, method: str | None = None) -> int:
        """Index into ``regions`` of the region holding this call's theta, or -1 outside the partition.

        Parameters
        ----------
        x, r, u_prev, v : array_like
            As in :meth:`LinearMPC.solve`.
        method : {"tree", "sequential"}, optional
            Point-location method (default: the ``location`` given at construction).

        Returns
        -------
        int
        """
        how = self.location if method is None else as_choice(method, "method", owner=f"{_OWNER}.locate",
                                                             choices=("tree", "sequential"))
        return self._locate(self.mpc.design.parameters.build(x, r, u_prev, v), how)

    def evaluate(self, theta: Any) -> FloatArray:
        """The move at a ready parameter vector: the lean per-step path (about a microsecond of lookup).

        Parameters
        ----------
        theta : ndarray (n_theta,) of float
            ``mpc.parameters(x, r=, u_prev=, v=)``, or theta assembled by the caller in ``mpc.layout``'s
            order. Only the length is checked (and NaN, on the failure path).

        Returns
        -------
        ndarray, shape (nu,)
            ``gain @ theta + offset`` of the region holding theta (found by the compiled tree, whatever
            ``location`` says).

        Raises
        ------
        InfeasibleError
            Outside every region.
        DimensionError, InvalidParameterError
            theta of the wrong length, or not finite.
        """
        try:
            k, u = self._point(*theta.tolist())
        except (TypeError, AttributeError):  # wrong length, or not an ndarray
            arr = np.asarray(theta, dtype=np.float64)
            if arr.shape != (self.bound.dim,):
                raise DimensionError(f"theta of {_OWNER}.evaluate must have shape ({self.bound.dim},) "
                                     f"(mpc.layout: {self.layout}); got {arr.shape}.") from None
            k, u = self._point(*arr.tolist())
        if k < 0:
            self._outside(np.asarray(theta, dtype=np.float64), "evaluate")
        return np.array(u)

    def _outside(self, theta: FloatArray, where: str) -> None:
        """Raise for a theta outside every region: InvalidParameterError if not finite, else InfeasibleError."""
        if not np.all(np.isfinite(theta)):
            raise InvalidParameterError(f"theta of {_OWNER}.{where} must be finite; got {describe(theta)}.")
        raise InfeasibleError(f"theta = {np.array2string(theta, precision=4)} lies outside every region of the "
                              "explicit law (the QP is infeasible there, or theta is outside the region the law "
                              "was computed on).")

    # -- per-step path ------------------------------------------------------------------------------
    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """Locate theta and evaluate the region's law: with ``detail`` the whole plan, cost and predictions of
        the critical region holding theta; without, the first move ``gain @ theta + offset`` alone."""
        if not detail:
            if self._x_only and r is None and u_prev is None and v is None and self.location == "tree":
                xa = np.asarray(x, dtype=np.float64)  # theta = x (bad input: the builder says why)
                if xa.shape == (self.bound.dim,):
                    k, u = self._point(*xa.tolist())
                    if k >= 0:
                        return Step.brief(_OPTIMAL, np.array(u), None, None, None, "")
            theta = self.mpc.design.parameters.build(x, r, u_prev, v, False)  # the scratch theta: nothing keeps it
            k = self._locate(theta, self.location)
            if k >= 0:
                reg = self.regions[k]
                return Step.brief(_OPTIMAL, reg.gain @ theta + reg.offset, None, None, theta, "")
            return self._step(x, r, u_prev, v, True)  # outside: the detailed failure (its message, its timing)
        start = time.perf_counter()
        mpc = self.mpc
        theta = mpc.design.parameters.build(x, r, u_prev, v)
        k = self._locate(theta, self.location)
        prediction = mpc.design.prediction
        if k < 0:
            return Step(_INFEASIBLE, None, None, None, theta, _OUTSIDE, 0, time.perf_counter() - start, _NAN, (),
                        _NAN, prediction.of(None, theta))
        cr = self._critical[self._member(k, theta)]
        z = cr.F @ theta + cr.g
        elapsed = time.perf_counter() - start
        U = z[mpc.design.u_index]
        U.flags.writeable = False
        qp = mpc.qp
        cost = float(0.5 * z @ (qp.H @ z) + (qp.f0 + theta @ qp.F) @ z + 0.5 * theta @ qp.Y @ theta
                     + qp.y0 @ theta + qp.c0)
        slack = float(z[-1]) if mpc.design.resolved.soft else 0.0
        return Step(_OPTIMAL, U[0].copy(), U, U, theta, f"explicit law, region {k}", 0, elapsed, cost,
                    cr.active_set, slack, prediction.of(z, theta))

    # -- the protocol ---------------------------------------------------------------------------------
    def cost_terms(self) -> CostTerms | None:
        """``mpc``'s quadratic cost: the law is that QP's solution, exactly, inside the partition (None for
        weights given per stage, as ``mpc``'s)."""
        return self.mpc.cost_terms()

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """``mpc``'s constraints (every move of the law satisfies them; outside the partition there is none)."""
        return self.mpc.constraint_specs()

    def export(self) -> Export:
        """The parametric QP the law was computed from (``mpc.export()``), with the law in ``extra``:
        ``"regions"`` (the :class:`Region` tuple, first-move laws over theta), ``"critical_regions"`` (the
        unmerged partition with its whole-plan laws ``z = F theta + g``) and ``"bound"`` (the theta-polytope
        partitioned)."""
        inner = self.mpc.export()
        return dataclasses.replace(inner, extra={**inner.extra, "regions": self.regions,
                                                 "critical_regions": self._critical, "bound": self.bound})

    # -- figures ------------------------------------------------------------------------------------
    def plot(self, ax: Any = None, *, trajectory: Any = None, fixed: Any = None, alpha: float = 0.8) -> Any:
        """Draw a 2-D partition, regions coloured by active set (same colour, same active set).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Where to draw; default a new ``matplotlib.figure.Figure``.
        trajectory : array_like (T, 2), optional
            States drawn on top (a closed loop, say ``simulate(...).x``).
        fixed : array_like, optional
            For theta of more than 2 entries: the values of theta[2:], so that the slice through them is
            drawn (regions are intersected with that affine subspace).
        alpha : float, default 0.8
            Fill opacity.

        Returns
        -------
        matplotlib Axes
        """
        n = self.bound.dim
        if ax is None:
            from matplotlib.figure import Figure

            ax = Figure().add_subplot()
        rest = np.zeros(0) if n == 2 else np.asarray(fixed, dtype=np.float64) if fixed is not None else None
        if rest is None or rest.shape != (n - 2,):
            raise DimensionError(f"{_OWNER}.plot needs fixed= with the {n - 2} values of theta[2:] for a theta of "
                                 f"{n} entries; got {None if fixed is None else np.shape(fixed)}.")
        from matplotlib import colormaps

        cmap = colormaps["tab20"]
        colours: dict[tuple[tuple[int, int], ...], Any] = {}
        for cr in self._critical:
            P = cr.polytope
            cut = Polytope(P.A[:, :2], P.b - P.A[:, 2:] @ rest) if n > 2 else P
            if cut.is_empty():
                continue
            _, radius = cut.chebyshev_center()
            if radius <= 1e-9:
                continue
            colour = colours.setdefault(cr.sides, cmap(len(colours) % 20))
            cut.plot(ax, facecolor=colour, edgecolor="k", linewidth=0.4, alpha=alpha)
        if trajectory is not None:
            T = np.asarray(trajectory, dtype=np.float64)
            ax.plot(T[:, 0], T[:, 1], "k.-", linewidth=1.2, markersize=4)
        names = list(self.mpc.model.names["x"]) if self.mpc.nx == self.mpc.model.nx else []
        labels = (names + [f"theta[{i}]" for i in range(len(names), 2)])[:2]
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_title(f"explicit MPC: {len(self.regions)} regions, {len(colours)} active sets")
        ax.autoscale_view()
        return ax

    def _summary(self) -> str:
        return (f"nx={self.nx}, nu={self.nu}, n_theta={self.bound.dim}, horizon={self.horizon}, "
                f"regions={len(self.regions)}, tree_depth={self._tree.depth}, location={self.location!r}, "
                f"build_time={self.build_time:.3g} s")


def _progress_printer() -> Callable[[int, int], None]:
    def show(found: int, queued: int) -> None:
        print(f"\rexplicit MPC: {found} regions found, {queued} to explore", end="", file=sys.stderr, flush=True)

    return show


def _merge(regions: list[Region]) -> tuple[list[Region], list[tuple[int, ...]]]:
    """Greedy pairwise merging of neighbouring regions with the same law whose union is convex.

    Two regions are tried when they share a facet hyperplane (opposite normals); the union of two
    non-overlapping convex sets is convex exactly when the volume of their hull is the sum of theirs.
    """
    groups: list[list[int]] = []
    for k, r in enumerate(regions):
        scale = 1e-9 * (1.0 + float(np.abs(r.gain).max()) + float(np.abs(r.offset).max()))
        for group in groups:
            q = regions[group[0]]
            if np.allclose(q.gain, r.gain, rtol=0, atol=scale) and np.allclose(q.offset, r.offset, rtol=0, atol=scale):
                group.append(k)
                break
        else:
            groups.append([k])
    out: list[Region] = []
    out_members: list[tuple[int, ...]] = []
    for group in groups:
        pieces: list[tuple[Region, tuple[int, ...], FloatArray, float]] = []
        for k in group:
            V = regions[k].polytope.vertices()
            pieces.append((regions[k], (k,), V, float(ConvexHull(V).volume)))
        merged = True
        while merged and len(pieces) > 1:
            merged = False
            for i, j in itertools.combinations(range(len(pieces)), 2):
                ri, mi, Vi, vi = pieces[i]
                rj, mj, Vj, vj = pieces[j]
                if not _neighbours(ri.polytope, rj.polytope):
                    continue
                joint = ConvexHull(np.vstack([Vi, Vj]))
                volume = float(joint.volume)
                if volume > (vi + vj) * (1.0 + 1e-9) + 1e-12:
                    continue
                hull = Polytope.from_vertices(joint.points[joint.vertices])
                pieces[i] = (Region(hull, ri.gain, ri.offset, ri.active_set), mi + mj, hull.vertices(), volume)
                del pieces[j]
                merged = True
                break
        out.extend(p[0] for p in pieces)
        out_members.extend(p[1] for p in pieces)
    order = np.argsort([min(m) for m in out_members], kind="stable")  # keep the build order
    return [out[i] for i in order], [out_members[i] for i in order]


def _neighbours(P: Polytope, Q: Polytope) -> bool:
    """True when some facet hyperplane of P is one of Q with the opposite normal."""
    nP = np.c_[P.A, P.b] / np.linalg.norm(P.A, axis=1)[:, None]
    nQ = np.c_[Q.A, Q.b] / np.linalg.norm(Q.A, axis=1)[:, None]
    return bool(np.any(np.abs(nP[:, None, :] + nQ[None, :, :]).max(axis=2) <= 1e-7))


def parameter_bound(mpc: LinearMPC, region: Any, parameter_region: Any, owner: str = _OWNER) -> Polytope:
    """The bounded theta-polytope to partition: ``region`` lifted to theta, intersected with ``parameter_region``."""
    n_th, n_x = int(mpc.layout.size), int(mpc.nx)
    rows_A: list[FloatArray] = []
    rows_b: list[FloatArray] = []
    if region is not None:
        if not isinstance(region, Polytope):
            raise InvalidParameterError(f"The 'region' parameter of {owner} must be a Polytope (or Box) over the "
                                        f"state; got {describe(region)}.")
        if region.dim != n_x:
            raise DimensionError(f"region of {owner} has dimension {region.dim} but the controller has nx={n_x} "
                                 "states.")
        rows_A.append(np.hstack([region.A, np.zeros((region.A.shape[0], n_th - n_x))]))
        rows_b.append(region.b)
    if parameter_region is not None:
        if not isinstance(parameter_region, Polytope):
            raise InvalidParameterError(f"The 'parameter_region' parameter of {owner} must be a Polytope over "
                                        f"theta; got {describe(parameter_region)}.")
        if parameter_region.dim != n_th:
            raise DimensionError(f"parameter_region of {owner} has dimension {parameter_region.dim} but theta "
                                 f"has {n_th} entries (mpc.layout: {mpc.layout}).")
        rows_A.append(parameter_region.A)
        rows_b.append(parameter_region.b)
    elif n_th > n_x:
        raise InvalidParameterError(
            f"theta of this controller has {n_th} entries ({mpc.layout}), not only the {n_x} states: pass "
            f"parameter_region= (a bounded Polytope over theta) to {owner} to bound the reference, previous "
            "input or disturbance entries.")
    if not rows_A:
        raise InvalidParameterError(f"{owner} needs region= (a bounded Polytope over the state); got none.")
    bound = Polytope(np.vstack(rows_A), np.concatenate(rows_b))
    if not bound.is_bounded():
        raise InvalidParameterError(f"The parameter region of {owner} must be bounded; got {bound!r}.")
    return bound
