"""The Monte Carlo inner loop: one chunk of closed-loop runs, in whatever process runs it.

Everything a worker needs travels in one picklable ``Task``. ``run_chunk(task, start, stop)`` builds a
fresh controller with ``replace()`` once, then runs ``start..stop-1``, resetting the controller's
per-loop state between runs with its ``reset()``, and returns plain arrays. Run ``i`` depends only on
the task and ``i`` (its random stream is the ``i``-th child of the batch's SeedSequence) and on the
solver's warm start left by the previous run of the same chunk; chunk boundaries depend only on
``runs`` and ``chunk_size``, so every executor computes the same numbers.
"""

from __future__ import annotations

import pickle
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InfeasibleError, InvalidParameterError, SolverError
from ..qp import Status
from ._constraint_rows import ConstraintRows
from ._loop import closed_loop
from ._sampling import SetSampler

__all__ = ["Task", "Checks", "stacked_samples", "run_chunk", "run_payload", "dumps", "resets_in_place",
           "OK", "FALLBACK", "FAILED", "NOT_RUN", "STATUS_NAMES"]

FloatArray = NDArray[np.float64]

#: Per-step status codes of a Monte Carlo run.
OK, FALLBACK, FAILED, NOT_RUN = 0, 1, 2, 3
STATUS_NAMES = ("ok", "fallback", "failed", "not_run")

def resets_in_place(controller: Any) -> bool:
    """Whether the controller forgets its per-loop state itself: the protocol's ``reset()`` (every recede
    controller), which Monte Carlo calls between the runs of a chunk instead of rebuilding it."""
    return callable(getattr(controller, "reset", None))


def dumps(task: Task) -> bytes:
    """The task as bytes for another process (its controller as constructor arguments)."""
    return pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL)


_LOADED: dict[str, Task] = {}


def run_payload(token: str, payload: bytes, start: int, stop: int) -> dict[str, Any]:
    """``run_chunk`` on a pickled task, unpickled (and its controller built) once per process and batch."""
    task = _LOADED.get(token)
    if task is None:
        _LOADED.clear()  # keep only the current batch
        task = _LOADED[token] = pickle.loads(payload)
    return run_chunk(task, start, stop)




@dataclass(eq=False)
class Task:
    """Everything a chunk of runs needs (picklable; built once per batch)."""

    controller: Any
    A: FloatArray
    B: FloatArray
    C: FloatArray
    x0s: FloatArray
    steps: int
    runs: int
    modes: tuple[str, ...]
    w_sampler: SetSampler | None
    v_sampler: SetSampler | None
    r_table: FloatArray
    has_r: bool
    u0: FloatArray
    entropy: Any
    spawn_key: tuple[int, ...]
    pool_size: int
    keep: bool
    checks: Checks
    reset: str
    use_solve: bool
    measures: bool
    n_meas: int
    plant: Any = None  # a plant with step/output when it is not linear (then A, B, C are unused)

    def outputs(self, X: FloatArray) -> FloatArray:
        """``y`` of every state in X (..., nx): ``X C'`` for a linear plant, else ``plant.output`` per state."""
        if self.plant is None:
            return X @ self.C.T
        flat = X.reshape(-1, X.shape[-1])
        ny = self.C.shape[0]
        Y = np.full((flat.shape[0], ny), np.nan)
        for i, x in enumerate(flat):
            if np.isfinite(x).all():
                Y[i] = self.plant.output(x)
        return Y.reshape(*X.shape[:-1], ny)

    def seed_sequence(self, run: int) -> np.random.SeedSequence:
        """The random stream of run ``run``: child ``run`` of the batch's SeedSequence."""
        return np.random.SeedSequence(self.entropy, spawn_key=(*self.spawn_key, run), pool_size=self.pool_size)

    def mode_of(self, run: int) -> int:
        """Index into ``modes`` of run ``run`` (blocks of len(x0s) runs per mode, cycling)."""
        return (run // self.x0s.shape[0]) % len(self.modes)


class Checks:
    """Constraint rows and cost weights on the stacked sample ``z_t = [x_{t+1}, u_t, du_t, y_{t+1}]``.

    ``G z <= g`` holds every checked row (``slices[kind]`` picks a kind's rows); the closed-loop cost is
    ``sum_t (z_t - o_t)' Q (z_t - o_t)`` with ``Q = blkdiag(Qx, Ru, Rdu, Qy)`` (weights that do not fit
    the plant left out, as in ``closed_loop_cost``) and ``o_t = [0, u_ref, 0, r_{t+1}]``; for ``kind``
    "1-norm" / "inf-norm" the sum over the terms of ``||W (z_t - o_t)||`` in that norm, and NaN when the
    controller's cost is of none of these forms (``cost_kind`` None).
    """

    __slots__ = ("G", "g", "tolerance", "slices", "Q", "offset", "kind", "terms")

    def __init__(self, rows: Mapping[str, ConstraintRows], weights: Mapping[str, FloatArray],
                 u_ref: FloatArray | None, r_table: FloatArray, nx: int, nu: int, ny: int,
                 cost_kind: str | None = "quadratic") -> None:
        columns = {"x": slice(0, nx), "u": slice(nx, nx + nu), "du": slice(nx + nu, nx + 2 * nu),
                   "y": slice(nx + 2 * nu, nx + 2 * nu + ny)}
        nz = nx + 2 * nu + ny
        blocks, offsets, tolerances, slices, first = [], [], [], {}, 0
        for kind, spec in rows.items():
            block = np.zeros((spec.n_rows, nz))
            block[:, columns[kind]] = spec.G
            blocks.append(block)
            offsets.append(spec.g)
            tolerances.append(spec.tolerance)
            slices[kind] = slice(first, first + spec.n_rows)
            first += spec.n_rows
        self.G = np.ascontiguousarray(np.vstack(blocks).T) if blocks else np.zeros((nz, 0))  # (nz, rows)
        self.g = np.concatenate(offsets) if offsets else np.zeros(0)
        self.tolerance = np.concatenate(tolerances) if tolerances else np.zeros(0)
        self.slices = slices
        Q = np.zeros((nz, nz))
        self.terms: list[tuple[slice, FloatArray]] = []  # (columns, W) of each norm term
        for signal, key, size in (("x", "Qx", nx), ("u", "Ru", nu), ("du", "Rdu", nu), ("y", "Qy", ny)):
            W = weights.get(key)
            if W is not None and W.shape == (size, size):
                Q[columns[signal], columns[signal]] = W
            if W is not None and W.size and W.shape[1] == size:
                self.terms.append((columns[signal], W))
        self.Q = Q
        self.kind = cost_kind
        steps = r_table.shape[0] - 1
        offset = np.zeros((steps, nz))
        if u_ref is not None:
            offset[:, columns["u"]] = u_ref
        offset[:, columns["y"]] = r_table[1:]
        self.offset = offset


def run_chunk(task: Task, start: int, stop: int) -> dict[str, Any]:
    """Runs ``start..stop-1`` of the batch; returns their records as arrays (first axis: run)."""
    cpu_start = time.process_time()
    template = task.controller
    ctrl = template.replace()
    in_place = task.reset == "auto" and resets_in_place(ctrl)
    n, steps = stop - start, task.steps
    nx, nu = task.A.shape[0], task.B.shape[1]
    status = np.full((n, steps), NOT_RUN, dtype=np.int8)
    completed = np.zeros(n, dtype=np.int64)
    failure: list[str | None] = [None] * n
    X = np.full((n, steps + 1, nx), np.nan)
    U = np.full((n, steps, nu), np.nan)
    Wd = np.zeros((n, steps, nx))
    V = None if task.v_sampler is None else np.zeros((n, steps, task.n_meas))
    for j, run in enumerate(range(start, stop)):
        if j:
            if in_place:
                ctrl.reset()
            else:
                ctrl = template.replace()
        rng = np.random.Generator(np.random.PCG64(task.seed_sequence(run)))
        mode = task.modes[task.mode_of(run)]
        if task.w_sampler is not None:
            Wd[j] = task.w_sampler.draw(mode, rng, steps)
        if V is not None and task.v_sampler is not None:
            V[j] = task.v_sampler.draw(mode, rng, steps)
        completed[j], failure[j] = _run_one(task, ctrl, run, X[j], U[j], Wd[j], None if V is None else V[j],
                                            status[j])
    out = _summarise(task, X, U, completed)
    out.update(status=status, completed=completed, failure=failure,
               x_final=X[np.arange(n), completed])
    if task.keep:
        out.update(x=X, u=U, w=Wd)
        if V is not None:
            out["noise"] = V
    out["cpu_seconds"] = time.process_time() - cpu_start
    return out


def _run_one(task: Task, ctrl: Any, run: int, X: FloatArray, U: FloatArray, W: FloatArray,
             V: FloatArray | None, status: NDArray[np.int8]) -> tuple[int, str | None]:
    """One closed loop; fills X, U and status; returns (steps completed, failure message or None)."""
    steps = task.steps
    A, B, C, plant = task.A, task.B, task.C, task.plant
    measures, use_solve = task.measures, task.use_solve
    refs = task.r_table if task.has_r else None
    call = ctrl.solve if use_solve else ctrl
    codes: list[int] = []
    failure = None

    def observe(t: int, x: FloatArray) -> FloatArray:
        if measures:
            seen = C.dot(x) if plant is None else plant.output(x)
            if V is not None:
                seen += V[t]
            return seen
        return x if V is None else x + V[t]

    def decide(t: int, x: FloatArray, seen: FloatArray, u: FloatArray) -> FloatArray | None:
        nonlocal failure
        try:
            if use_solve:
                solution = call(seen, r=None if refs is None else refs[t], u_prev=u)
                code = solution.status
                if code is Status.OPTIMAL:
                    codes.append(OK)
                elif code is Status.FALLBACK:
                    codes.append(FALLBACK)
                else:
                    raise _failure_of(solution)
                return solution.u
            if refs is None:
                return call(seen, u_prev=u)
            return call(seen, r=refs[t], u_prev=u)
        except (InfeasibleError, SolverError) as exc:
            failure = f"step {t}: {type(exc).__name__}: {exc}"
        except InvalidParameterError:
            if np.isfinite(x).all():
                raise
            failure = f"step {t}: the plant state is not finite (the closed loop diverged)"
        return None

    def advance(t: int, x: FloatArray, u: FloatArray) -> FloatArray:
        if plant is None:
            x = A.dot(x)
            x += B.dot(u)
            x += W[t]
            return x
        with np.errstate(over="ignore", invalid="ignore"):  # divergence is reported below
            return np.asarray(plant.step(x, u, w=W[t]), dtype=np.float64)

    xs, us = closed_loop(steps, np.array(task.x0s[run % task.x0s.shape[0]]), task.u0, observe, decide, advance)
    k = len(us)
    X[: k + 1] = xs
    if k:
        U[:k] = us
    if failure is None and not np.isfinite(X[k]).all():
        bad = int(np.flatnonzero(~np.all(np.isfinite(X[: k + 1]), axis=1))[0])
        failure = f"step {bad - 1}: the plant state became non-finite (the closed loop diverged)"
        X[bad:] = np.nan
        U[bad - 1:] = np.nan
        k = bad - 1
    if use_solve:
        status[:k] = codes[:k]
    else:
        status[:k] = OK
    if k < steps:
        status[k] = FAILED
    return k, failure


def _failure_of(solution: Any) -> Exception:
    try:
        solution.raise_for_status()
    except (InfeasibleError, SolverError) as exc:
        return exc
    return SolverError(f"solve ended with status {solution.status.name}")


def stacked_samples(Y: FloatArray, u0: FloatArray, X: FloatArray, U: FloatArray) -> FloatArray:
    """``z_t = [x_{t+1}, u_t, du_t, y_{t+1}]`` for runs X (n, T+1, nx), U (n, T, nu) and the outputs
    Y (n, T, ny) of ``X[:, 1:]``: shape (n, T, nz)."""
    n, T, nu = U.shape
    nx = X.shape[2]
    Z = np.empty((n, T, nx + 2 * nu + Y.shape[2]))
    Z[..., :nx] = X[:, 1:]
    Z[..., nx: nx + nu] = U
    Z[:, 0, nx + nu: nx + 2 * nu] = U[:, 0] - u0
    Z[:, 1:, nx + nu: nx + 2 * nu] = U[:, 1:] - U[:, :-1]
    Z[..., nx + 2 * nu:] = Y
    return Z


def _summarise(task: Task, X: FloatArray, U: FloatArray, completed: NDArray[np.int64]) -> dict[str, Any]:
    """Violations per row and closed-loop costs of a chunk, over each run's simulated steps."""
    checks: Checks = task.checks
    Z = stacked_samples(task.outputs(X[:, 1:]), task.u0, X, U)
    valid = np.arange(task.steps)[None, :] < completed[:, None]
    Z[~valid] = 0.0
    excess = Z @ checks.G - checks.g
    bad = (excess > checks.tolerance) & valid[:, :, None]
    count = np.count_nonzero(bad, axis=1)
    worst = np.max(np.where(bad, excess, 0.0), axis=1, initial=0.0)
    D = Z - checks.offset
    D[~valid] = 0.0
    if checks.kind == "quadratic":
        cost = np.einsum("ntk,ntk->n", D @ checks.Q, D)
    elif checks.kind is None:
        cost = np.full(D.shape[0], np.nan)
    else:
        cost = np.zeros(D.shape[0])
        for columns, W in checks.terms:
            E = np.abs(D[..., columns] @ W.T)
            cost += E.sum(axis=(1, 2)) if checks.kind == "1-norm" else E.max(axis=2, initial=0.0).sum(axis=1)
    return {
        "violation_count": {k: np.ascontiguousarray(count[:, sl]) for k, sl in checks.slices.items()},
        "violation_max": {k: np.ascontiguousarray(worst[:, sl]) for k, sl in checks.slices.items()},
        "cost": cost,
    }
