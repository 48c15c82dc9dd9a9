"""monte_carlo: many closed loops under random disturbances, serial, in local processes or on Dask."""

from __future__ import annotations

import concurrent.futures
import math
import multiprocessing
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_choice, as_int, as_matrix, as_vector, checked_keywords, describe
from ..errors import DimensionError, InvalidParameterError
from ..systems import LinearSystem, as_linear_system, is_control_model
from ._constraint_rows import constraint_rows
from ._mc_runner import Checks, Task, dumps, resets_in_place, run_chunk, run_payload
from ._monte_carlo_result import MonteCarloResult
from ._sampling import MODES, SetSampler
from ._simulate import _dimension, _signal_table, controller_cost

__all__ = ["monte_carlo"]

FloatArray = NDArray[np.float64]
_OWNER = "monte_carlo"

#: Trajectories are kept by default (keep="auto") while they take at most this many bytes.
KEEP_BYTES = 256 * 2**20
#: Default chunking: about TARGET_CHUNKS chunks of MIN_CHUNK..MAX_CHUNK runs (a chunk builds its controller
#: once, so tiny chunks pay for construction; many chunks balance the load across workers).
TARGET_CHUNKS, MIN_CHUNK, MAX_CHUNK = 32, 10, 250
_DEFAULT_WORKERS = 2


# -- argument checks ---------------------------------------------------------------------------------
def _modes(mode: Any) -> tuple[str, ...]:
    if isinstance(mode, str):
        return (as_choice(mode, "mode", owner=_OWNER, choices=MODES),)
    if isinstance(mode, (list, tuple)) and mode:
        return tuple(as_choice(m, "mode", owner=_OWNER, choices=MODES) for m in mode)
    raise InvalidParameterError(
        f"The 'mode' parameter of {_OWNER} must be one of {', '.join(repr(m) for m in MODES)} or a non-empty "
        f"list of them. Got {describe(mode)} instead.")


def _initial_states(x0s: Any, nx: int) -> FloatArray:
    arr = np.asarray(x0s, dtype=np.float64) if not isinstance(x0s, np.ndarray) else x0s
    if arr.ndim == 1:
        return as_vector(arr, "x0s", owner=_OWNER, size=nx, label="nx", broadcast=False).reshape(1, nx)
    if arr.ndim != 2 or arr.shape[1] != nx or arr.shape[0] == 0:
        raise DimensionError(
            f"x0s of {_OWNER} must have shape (nx,) or (k, nx) with nx={nx} and k >= 1; got shape {arr.shape}.")
    return as_matrix(arr, "x0s", owner=_OWNER, shape=(None, nx), labels=("k", "nx")).copy()


def _seed(seed: Any) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) and seed >= 0:
        return np.random.SeedSequence(int(seed))
    raise InvalidParameterError(
        f"The 'seed' parameter of {_OWNER} must be an int >= 0 or a numpy.random.SeedSequence. "
        f"Got {describe(seed)} instead.")


def _is_dask_client(executor: Any) -> bool:
    return type(executor).__module__.split(".")[0] == "distributed" and hasattr(executor, "scatter")


class _Progress:
    """Reports runs done: a callable ``(done, total)``, a tqdm bar, or a line on stderr."""

    def __init__(self, progress: Any, total: int) -> None:
        self.total, self.done = total, 0
        self.callback: Callable[[int, int], Any] | None = None
        self.bar: Any = None
        self.text = False
        if callable(progress):
            self.callback = progress
        elif progress is True:
            try:
                from tqdm.auto import tqdm
            except ImportError:
                self.text = True
            else:
                self.bar = tqdm(total=total, desc=_OWNER, unit="run")
        elif progress is not False and progress is not None:
            raise InvalidParameterError(
                f"The 'progress' parameter of {_OWNER} must be a bool or a callable (done, total). "
                f"Got {describe(progress)} instead.")

    def update(self, runs: int) -> None:
        self.done += runs
        if self.callback is not None:
            self.callback(self.done, self.total)
        elif self.bar is not None:
            self.bar.update(runs)
        elif self.text:
            sys.stderr.write(f"\r{_OWNER}: {self.done}/{self.total} runs ({100.0 * self.done / self.total:.0f}%)")
            sys.stderr.flush()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.text:
            sys.stderr.write("\n")


def _process_context() -> multiprocessing.context.BaseContext:
    """fork while this process has one thread (workers inherit the imports: no start-up cost), else
    forkserver with recede preloaded (forking a threaded process can deadlock), else spawn."""
    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    if "forkserver" in methods:
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(["recede.sim"])
        return context
    return multiprocessing.get_context("spawn")


# -- the batch -------------------------------------------------------------------------------------------
def _chunks(runs: int, chunk_size: int) -> list[tuple[int, int]]:
    return [(s, min(s + chunk_size, runs)) for s in range(0, runs, chunk_size)]


def _collect(pool: concurrent.futures.Executor, token: str, payload: bytes, chunks: list[tuple[int, int]],
             outputs: dict[int, dict[str, Any]], progress: _Progress) -> None:
    """Submit every chunk to ``pool`` and store each chunk's output at its index as it completes."""
    futures = {pool.submit(run_payload, token, payload, start, stop): k for k, (start, stop) in enumerate(chunks)}
    for future in concurrent.futures.as_completed(futures):
        k = futures[future]
        outputs[k] = future.result()
        progress.update(chunks[k][1] - chunks[k][0])


def _execute(task: Task, chunks: list[tuple[int, int]], executor: Any, workers: int | None,
             progress: _Progress) -> tuple[list[dict[str, Any]], str]:
    """Run every chunk; return the chunk outputs in chunk order and a description of the executor."""
    outputs: dict[int, dict[str, Any]] = {}
    if executor is None or executor == "serial":
        for k, (start, stop) in enumerate(chunks):
            outputs[k] = run_chunk(task, start, stop)
            progress.update(stop - start)
        return [outputs[k] for k in range(len(chunks))], "serial"
    payload = dumps(task)
    token = uuid.uuid4().hex
    if executor == "processes":
        n = _DEFAULT_WORKERS if workers is None else workers
        context = _process_context()
        with concurrent.futures.ProcessPoolExecutor(max_workers=n, mp_context=context) as pool:
            _collect(pool, token, payload, chunks, outputs, progress)
        return [outputs[k] for k in range(len(chunks))], f"processes ({n} workers, {context.get_start_method()})"
    if _is_dask_client(executor):
        from distributed import as_completed

        shipped = executor.scatter(payload, broadcast=True, hash=False)
        submitted = [executor.submit(run_payload, token, shipped, start, stop, pure=False) for start, stop in chunks]
        index = {remote.key: k for k, remote in enumerate(submitted)}
        for remote in as_completed(submitted):
            k = index[remote.key]
            outputs[k] = remote.result()
            progress.update(chunks[k][1] - chunks[k][0])
            remote.release()
        shipped.release()
        n_workers = len(executor.scheduler_info().get("workers", {}))
        return [outputs[k] for k in range(len(chunks))], f"dask ({n_workers} workers)"
    if isinstance(executor, concurrent.futures.Executor):
        _collect(executor, token, payload, chunks, outputs, progress)
        return [outputs[k] for k in range(len(chunks))], type(executor).__name__
    raise InvalidParameterError(
        f"The 'executor' parameter of {_OWNER} must be None (serial), 'processes', a "
        f"dask.distributed.Client or a concurrent.futures.Executor. Got {describe(executor)} instead.")


def _merge(outputs: list[dict[str, Any]], keep: bool) -> dict[str, Any]:
    merged: dict[str, Any] = {}
    for key in ("status", "completed", "x_final", "cost"):
        merged[key] = np.concatenate([o[key] for o in outputs])
    merged["failure"] = [m for o in outputs for m in o["failure"]]
    merged["cpu_seconds"] = float(sum(o["cpu_seconds"] for o in outputs))
    for group in ("violation_count", "violation_max"):
        merged[group] = {k: np.concatenate([o[group][k] for o in outputs]) for k in outputs[0][group]}
    if keep:
        for key in ("x", "u", "w", "noise"):
            if key in outputs[0]:
                merged[key] = np.concatenate([o[key] for o in outputs])
    return merged


def _frozen(arr: Any) -> Any:
    if isinstance(arr, np.ndarray):
        arr.flags.writeable = False
    return arr


@checked_keywords
def monte_carlo(
    plant: LinearSystem,
    controller: Any,
    x0s: Any,
    steps: int,
    *,
    disturbance: Any = None,
    runs: int | None = None,
    mode: str | Sequence[str] = "uniform",
    seed: int | np.random.SeedSequence = 0,
    executor: Any = None,
    workers: int | None = None,
    noise: Any = None,
    r: Any = None,
    u0: Any = None,
    keep: str = "auto",
    chunk_size: int | None = None,
    reset: str = "auto",
    progress: bool | Callable[[int, int], Any] = False,
) -> MonteCarloResult:
    """Run many closed loops ``x+ = A x + B u + w`` (or ``plant.step``), ``w_t`` in ``W``; collect statistics.

    Run ``i`` starts from ``x0s[i % len(x0s)]`` with fresh controller state, draws its disturbance
    sequence (and measurement noise) from child ``i`` of ``SeedSequence(seed)``, and applies the
    controller's move at every step: ``u_t = controller(x_t, r=r_t, u_prev=u_{t-1})`` (a controller
    with ``measures_outputs`` gets ``y_t + noise_t``, ``y_t = C x_t``; a state-feedback controller gets
    ``x_t + noise_t`` when ``noise`` is given). Sampling and chunking do not depend on the executor, so
    serial, process and Dask runs give the same numbers bit for bit for a deterministic controller.

    Parameters
    ----------
    plant : LinearSystem, NonlinearSystem or PWASystem
        The simulated plant: a LinearSystem (no measured disturbance, D = 0; or a discrete-time
        python-control model, read as one) runs as matrix products;
        any other plant with ``step(x, u, w=)``, ``output(x)``, ``nx``, ``nu``, ``ny``, ``dt`` through
        its own ``step`` and ``output``.
    controller : controller
        Called as ``controller(x, r=, u_prev=)`` (or ``solve`` when its ``on_failure`` is
        ``"fallback"``, to see the status). It is never mutated: each chunk of runs works on
        ``controller.replace()``; for processes and Dask it is shipped as ``(type, _args)``.
    x0s : array_like, shape (nx,) or (k, nx)
        Initial states; runs cycle through them.
    steps : int
        Steps per run, >= 1.
    disturbance : Box, Polytope, Zonotope or a distribution, optional
        The bounded, nonempty set W (dimension nx) that ``w_t`` is drawn from, or a distribution with
        ``sample(rng, n)`` and ``dim`` (``recede.mpc.Gaussian``, ``Empirical``), drawn i.i.d. None means w = 0.
    runs : int, optional
        Number of runs >= 1; default ``len(x0s) * len(modes)``.
    mode : {"uniform", "vertex", "constant"} or list of them, default "uniform"
        ``"uniform"``: ``w_t`` independent and uniform in W (exactly: per coordinate for a Box, by
        volume-weighted simplices of a triangulation otherwise); ``"vertex"``: an independent random
        vertex of W at every step; ``"constant"``: one random vertex held over the run. A list
        splits the runs across modes in blocks of ``len(x0s)`` (run ``i`` has mode
        ``modes[(i // len(x0s)) % len(modes)]``).
    seed : int or numpy.random.SeedSequence, default 0
        Root of the random streams.
    executor : None, "processes", dask.distributed.Client or concurrent.futures.Executor
        Where the chunks run: in this process, in a local process pool (``workers`` processes),
        on a Dask cluster, or on any executor given.
    workers : int, optional
        Processes for ``executor="processes"`` (default 2).
    noise : Box, Polytope or Zonotope, optional
        Measurement-noise set V, sampled in the same mode as W: dimension ny for a controller that
        measures outputs, nx otherwise. None means no noise.
    r : array_like, optional
        Output reference, (ny,) held or (rows, ny) over samples (last row held), for every run.
    u0 : array_like, shape (nu,), optional
        ``u_prev`` at the first step (zeros by default).
    keep : {"auto", "all", "summary"}, default "auto"
        Keep the trajectories (``"all"``) or only per-run summaries; ``"auto"`` keeps them while they
        take at most 256 MiB.
    chunk_size : int, optional
        Runs per chunk (default ``ceil(runs / 32)`` clipped to 10..250). Each chunk builds its
        controller once. Results depend only on it, not on the executor.
    reset : {"auto", "replace"}, default "auto"
        Fresh state per run: ``"auto"`` rebuilds the controller once per chunk and calls its
        ``reset()`` between runs (every recede controller has one: it forgets the last plan, an
        observer estimate, a learned model), else rebuilds it with ``replace()`` for every run;
        ``"replace"`` always rebuilds. With ``"auto"`` the solver's warm start (DAQP's working set) carries over between
        the runs of a chunk, which can move results at round-off level when ``chunk_size`` changes.
    progress : bool or callable, default False
        Show a progress bar (tqdm if installed, else a line on stderr), or call ``progress(done,
        total)`` after each chunk.

    Returns
    -------
    MonteCarloResult
        Statuses per step, violation counts and magnitudes per constraint row (of the controller's
        ``constraint_sets`` if it has them, else of its ``bounds``), costs, trajectories.

    Raises
    ------
    InvalidParameterError
        If the plant lacks step or output, a linear plant has D != 0 or measured disturbances, a set
        is unbounded, empty or not a set, ``mode``, ``keep``, ``reset`` or ``executor`` is unknown, or
        ``runs``, ``steps`` or ``chunk_size`` is not an int >= 1.
    DimensionError
        If ``x0s``, a set or ``r`` does not fit the plant, or the controller's sizes differ from it.
    """
    if is_control_model(plant):
        plant = as_linear_system(plant, "plant", _OWNER)
    for attribute in ("step", "output", "nx", "nu", "ny", "dt"):
        if not hasattr(plant, attribute):
            raise InvalidParameterError(
                f"The 'plant' parameter of {_OWNER} must be a LinearSystem, NonlinearSystem or PWASystem (with "
                f"step, output, nx, nu, ny, dt); got {describe(plant)} without {attribute!r}.")
    linear = isinstance(plant, LinearSystem)
    if linear and (plant.nv or np.any(plant.D != 0)):
        raise InvalidParameterError(
            f"The 'plant' parameter of {_OWNER} must have no measured disturbance and D = 0; got nv = {plant.nv}, "
            f"max |D| = {float(np.abs(plant.D).max()) if plant.D.size else 0.0:g}.")
    if not callable(controller) or not callable(getattr(controller, "replace", None)):
        raise InvalidParameterError(
            f"The 'controller' parameter of {_OWNER} must be a callable controller with replace() "
            f"(such as LinearMPC); got {describe(controller)}.")
    steps = as_int(steps, "steps", owner=_OWNER, minimum=1)
    nx, nu, ny, dt = plant.nx, plant.nu, plant.ny, float(plant.dt)
    measures = bool(getattr(controller, "measures_outputs", False))
    if not measures:
        _dimension(controller, "nx", nx, "monte_carlo feeds the plant state to the controller")
    _dimension(controller, "nu", nu, "the controller must drive every plant input")
    _dimension(controller, "ny", ny, "references are given per plant output")
    x0_table = _initial_states(x0s, nx)
    modes = _modes(mode)
    runs = x0_table.shape[0] * len(modes) if runs is None else as_int(runs, "runs", owner=_OWNER, minimum=1)
    w_sampler = None if disturbance is None else SetSampler(disturbance, "disturbance", _OWNER, nx)
    n_meas = ny if measures else nx
    v_sampler = None if noise is None else SetSampler(noise, "noise", _OWNER, n_meas)
    keep = as_choice(keep, "keep", owner=_OWNER, choices=("auto", "all", "summary"))
    reset = as_choice(reset, "reset", owner=_OWNER, choices=("auto", "replace"))
    if chunk_size is None:
        chunk_size = max(MIN_CHUNK, min(MAX_CHUNK, math.ceil(runs / TARGET_CHUNKS)))
    chunk_size = as_int(chunk_size, "chunk_size", owner=_OWNER, minimum=1)
    if workers is not None:
        workers = as_int(workers, "workers", owner=_OWNER, minimum=1)
        if executor != "processes":
            raise InvalidParameterError(
                f"The 'workers' parameter of {_OWNER} applies to executor='processes' only (a Dask cluster or "
                f"an executor brings its own workers); got executor={describe(executor)}.")
    if executor is not None and not isinstance(executor, str) and not _is_dask_client(executor) \
            and not isinstance(executor, concurrent.futures.Executor):
        raise InvalidParameterError(
            f"The 'executor' parameter of {_OWNER} must be None (serial), 'processes', a "
            f"dask.distributed.Client or a concurrent.futures.Executor. Got {describe(executor)} instead.")
    if isinstance(executor, str):
        as_choice(executor, "executor", owner=_OWNER, choices=("serial", "processes"))
    u_start = np.zeros(nu) if u0 is None else as_vector(u0, "u0", owner=_OWNER, size=nu, label="nu")
    r_table = _signal_table(r, "r", ny, steps + 1, dt, owner=_OWNER)
    n_kept = runs * ((steps + 1) * nx + steps * (nu + nx + (n_meas if v_sampler else 0)))
    kept = keep == "all" or (keep == "auto" and 8 * n_kept <= KEEP_BYTES)
    names = {key: tuple(value) for key, value in getattr(plant, "names", {}).items()}
    for key, size in (("x", nx), ("u", nu), ("y", ny)):
        if len(names.get(key, ())) != size:
            names[key] = tuple(f"{key}{i + 1}" for i in range(size))
    rows = constraint_rows(controller, {"x": nx, "u": nu, "y": ny}, names, _OWNER)
    cost_kind, weights = controller_cost(controller, nu)
    root = _seed(seed)
    task = Task(
        controller=controller, A=np.array(plant.A) if linear else np.zeros((nx, nx)),
        B=np.array(plant.B) if linear else np.zeros((nx, nu)), C=np.array(plant.C) if linear else np.zeros((ny, nx)),
        x0s=x0_table, steps=steps, runs=runs, modes=modes, w_sampler=w_sampler, v_sampler=v_sampler,
        r_table=r_table, has_r=r is not None, u0=u_start, entropy=root.entropy, spawn_key=tuple(root.spawn_key),
        pool_size=root.pool_size, keep=kept, checks=Checks(rows, weights, weights.get("u_ref"), r_table, nx, nu, ny,
                                                              cost_kind),
        reset=reset, use_solve=getattr(controller, "on_failure", "raise") != "raise", measures=measures,
        n_meas=n_meas, plant=None if linear else plant,
    )
    reporter = _Progress(progress, runs)
    start = time.perf_counter()
    try:
        outputs, where = _execute(task, _chunks(runs, chunk_size), executor, workers, reporter)
    finally:
        reporter.close()
    elapsed = time.perf_counter() - start
    merged = _merge(outputs, kept)
    X = merged.get("x")
    fresh = "state" if reset == "auto" and resets_in_place(controller) else "replace"
    run_index = np.arange(runs)
    return MonteCarloResult(
        runs=runs, steps=steps, dt=dt, modes=modes,
        mode=_frozen((run_index // x0_table.shape[0]) % len(modes)),
        x0s=_frozen(x0_table), seed={"entropy": root.entropy, "spawn_key": tuple(root.spawn_key)},
        status=_frozen(merged["status"]), completed=_frozen(merged["completed"]),
        failures={i: m for i, m in enumerate(merged["failure"]) if m is not None},
        x_final=_frozen(merged["x_final"]), cost=_frozen(merged["cost"]), constraints=rows,
        violation_count={k: _frozen(v) for k, v in merged["violation_count"].items()},
        violation_max={k: _frozen(v) for k, v in merged["violation_max"].items()},
        x=_frozen(X), u=_frozen(merged.get("u")),
        y=None if X is None else _frozen(task.outputs(X)),
        w=_frozen(merged.get("w")), noise=_frozen(merged.get("noise")),
        names=names, weights=weights, reset=fresh, chunk_size=chunk_size, executor=where, elapsed=elapsed,
        cpu_seconds=merged["cpu_seconds"],
    )
