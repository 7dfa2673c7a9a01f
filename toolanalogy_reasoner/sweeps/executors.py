"""Executors: where a sweep's rollouts run.

Every executor has one method, :meth:`Executor.run`: it takes the sweep's
:class:`WorkerContext` (the rollout function and every tool, sent once per worker) and a
batch of :class:`JobSpec`, and yields one :class:`JobOutcome` per job as jobs complete, in any
order. Executors never touch the result store: the runner stores what they yield.

- :class:`SerialExecutor` runs jobs in the calling process (tests, ``pdb``).
- :class:`LocalProcessExecutor` runs them in a local pool of worker processes (the default),
  kept between sweeps until :meth:`Executor.close`.
- :class:`RayExecutor` runs them on Ray actors, on one machine or a cluster; it needs the
  ``distributed`` extra (``pip install toolanalogy[distributed]``).

A rollout that raises is reported as an outcome with ``error`` set, not raised here, so one bad
job never stops the others. A worker process that dies (a segfault in native code) is replaced.
The process pool then reruns the jobs that were in flight one at a time, so the job that kills
its worker alone is the one reported as failed; a Ray actor runs one job at a time, so its job
is retried once and then reported.
"""

from __future__ import annotations

import abc
import concurrent.futures as cf
import copyreg
import io
import multiprocessing
import os
import pathlib
import pickle
import shutil
import socket
import sys
import tempfile
import threading
import time
import traceback
import weakref
from collections import Counter, deque
from collections.abc import Callable, Generator, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from toolanalogy_reasoner.errors import ExecutorError, MissingDependencyError, SweepError
from toolanalogy_reasoner.jsonable import jsonable

__all__ = [
    "EXECUTORS",
    "Executor",
    "JobOutcome",
    "JobSpec",
    "LocalProcessExecutor",
    "RayExecutor",
    "SerialExecutor",
    "WorkerContext",
    "execute_job",
    "executor_for",
]

_PARENT_POLL = 0.5  # [s] how often a worker checks that the sweep process is still alive
_RAY_ATTEMPTS = 2  # runs of a job whose Ray actor dies before it is reported as failed
_RAY_INSTALL = "pip install toolanalogy[distributed]"


@dataclass(frozen=True)
class JobSpec:
    """What a worker needs to run one rollout (the tool travels separately, by hash).

    Attributes:
        key: The job's store key.
        task: Task or env id passed to the rollout function.
        tool_hash: ``content_hash`` of the tool, looked up in :attr:`WorkerContext.tools`.
        mass: Mass to simulate [kg]; None means the tool's own (the rollout gets it as given).
        seed: Rollout seed.
    """

    key: str
    task: str
    tool_hash: str
    mass: float | None
    seed: int


@dataclass(frozen=True)
class JobOutcome:
    """What a worker sends back for one job.

    Attributes:
        key: The job's store key.
        success: Task success, or None if the rollout raised.
        unstable: Whether the simulation went unstable, or None if the rollout raised.
        sim_time: Simulated time [s] if the rollout reports it.
        wall_time: Wall-clock time of the rollout call [s].
        metrics: The rollout's metrics, converted to JSON types.
        error: Formatted traceback if the rollout raised (or its worker died), else None.
        worker: ``"host:pid"`` of the process that ran the job.
    """

    key: str
    success: bool | None
    unstable: bool | None
    sim_time: float | None
    wall_time: float
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    worker: str = ""

    @property
    def ok(self) -> bool:
        """True if the rollout returned a result."""
        return self.error is None


@dataclass(frozen=True)
class WorkerContext:
    """Everything a sweep's workers share, sent to each worker once.

    Attributes:
        rollout_fn: ``rollout_fn(task, tool, *, seed, mass) -> result``, where the result has
            (or maps) ``success``, ``unstable`` and ``metrics`` and optionally ``sim_time``.
            Must be a module-level function, or an instance of a module-level class, so that
            worker processes can load it (the benchmark sends its observation jobs this way).
        tools: ``{tool.content_hash: tool}`` for every tool of the sweep.
    """

    rollout_fn: Callable[..., Any]
    tools: Mapping[str, Any]


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _read_result(result: Any) -> tuple[bool, bool, float | None, dict[str, Any]]:
    """Pull (success, unstable, sim_time, metrics) out of a RolloutResult-like object or dict."""
    get = (
        result.get if isinstance(result, Mapping) else lambda name, d=None: getattr(result, name, d)
    )
    success, unstable = get("success"), get("unstable", False)
    for name, flag in (("success", success), ("unstable", unstable)):
        if type(flag).__name__ not in ("bool", "bool_"):
            raise TypeError(
                f"rollout_fn must return a result whose {name!r} is a bool, got "
                f"{type(result).__name__} with {name}={flag!r}"
            )
    sim_time = get("sim_time")
    metrics = get("metrics") or {}
    if not isinstance(metrics, Mapping):
        raise TypeError(f"rollout metrics must be a mapping, got {type(metrics).__name__}")
    return (
        bool(success),
        bool(unstable),
        None if sim_time is None else float(sim_time),
        jsonable(metrics, strict=True),
    )


def execute_job(context: WorkerContext, spec: JobSpec) -> JobOutcome:
    """Run one job in the current process and package its outcome; never raises.

    Args:
        context: The sweep's rollout function and tools.
        spec: The job.

    Returns:
        The outcome; ``error`` holds the traceback if the rollout raised.
    """
    start = time.perf_counter()
    try:
        tool = context.tools[spec.tool_hash]
        result = context.rollout_fn(spec.task, tool, seed=spec.seed, mass=spec.mass)
        wall = time.perf_counter() - start
        success, unstable, sim_time, metrics = _read_result(result)
    except (Exception, SystemExit):  # reported to the parent, which decides
        return JobOutcome(
            key=spec.key,
            success=None,
            unstable=None,
            sim_time=None,
            wall_time=time.perf_counter() - start,
            error=traceback.format_exc(),
            worker=_worker_name(),
        )
    return JobOutcome(
        key=spec.key,
        success=success,
        unstable=unstable,
        sim_time=sim_time,
        wall_time=wall,
        metrics=metrics,
        worker=_worker_name(),
    )


def _failed(spec: JobSpec, message: str) -> JobOutcome:
    return JobOutcome(spec.key, None, None, None, 0.0, error=message, worker="")


def _rebuild_mesh(vertices: Any, faces: Any, metadata: dict) -> Any:
    return trimesh.Trimesh(vertices=vertices, faces=faces, metadata=metadata, process=False)


def _reduce_mesh(mesh: Any) -> tuple:
    """Pickle a trimesh as its geometry only. Trimesh pickles its caches, and a cached rtree
    index unpickles empty, after which ``trimesh.proximity`` queries (used by Tool validation,
    e.g. in ``with_mass``) fail with an IndexError. Visuals (colours) are dropped."""
    return _rebuild_mesh, (np.array(mesh.vertices), np.array(mesh.faces), dict(mesh.metadata))


def _pickle_context(context: WorkerContext) -> bytes:
    """Pickle the context once in the parent, with an error that says what to fix."""
    buffer = io.BytesIO()
    pickler = pickle.Pickler(buffer, protocol=pickle.HIGHEST_PROTOCOL)
    pickler.dispatch_table = copyreg.dispatch_table | {trimesh.Trimesh: _reduce_mesh}
    try:
        pickler.dump(context)
        return buffer.getvalue()
    except Exception as exc:
        names = ", ".join(sorted(str(getattr(t, "name", "?")) for t in context.tools.values()))
        raise ExecutorError(
            f"cannot send the sweep to worker processes ({type(exc).__name__}: {exc}); "
            f"rollout_fn {context.rollout_fn!r} must be a module-level function (not a lambda, "
            f"closure or bound method of a local object) and every tool must pickle "
            f"(tools: {names}); or run with SerialExecutor"
        ) from exc


def _load_context(payload: bytes) -> tuple[WorkerContext | None, str | None]:
    try:
        return pickle.loads(payload), None
    except Exception:  # every job of this worker reports it
        return None, (
            "the worker could not load the sweep (is the rollout function's module importable "
            "in worker processes?):\n" + traceback.format_exc()
        )


class Executor(abc.ABC):
    """Runs batches of rollout jobs and yields their outcomes as they complete.

    Executors are context managers; :meth:`close` frees what they hold (a process pool, a Ray
    connection).
    """

    n_workers: int

    @abc.abstractmethod
    def run(
        self, context: WorkerContext, specs: Sequence[JobSpec]
    ) -> Generator[JobOutcome, None, None]:
        """Run ``specs`` and yield one outcome per job, in completion order.

        Closing the generator early (an exception or Ctrl-C in the consumer) cancels jobs not
        yet started and stops the workers.

        Args:
            context: Rollout function and tools, sent to each worker once.
            specs: The jobs.

        Yields:
            One :class:`JobOutcome` per spec.
        """

    def close(self) -> None:
        """Release resources. The default does nothing."""
        return None

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


class SerialExecutor(Executor):
    """Runs jobs one after another in the calling process (for tests and debugging)."""

    n_workers = 1

    def run(
        self, context: WorkerContext, specs: Sequence[JobSpec]
    ) -> Generator[JobOutcome, None, None]:
        for spec in specs:
            yield execute_job(context, spec)

    def __repr__(self) -> str:
        return "SerialExecutor()"


# -- local process pool ------------------------------------------------------------------------
_WORKER_CONTEXT: WorkerContext | None = None
_WORKER_LOAD_ERROR: str | None = None
_WORKER_TICKET: str | None = None  # the file the worker's context came from
_WORKER_PARENT = -1  # pid of the worker's parent at start-up


def _watch_parent() -> None:
    """Exit this worker once its parent is gone (the sweep process, or the forkserver, which
    exits with the sweep process): the OS then re-parents the worker, changing ``getppid``."""
    while True:
        time.sleep(_PARENT_POLL)
        if os.getppid() != _WORKER_PARENT:
            os._exit(1)


def _init_pool_worker() -> None:
    global _WORKER_PARENT
    _WORKER_PARENT = os.getppid()
    threading.Thread(target=_watch_parent, daemon=True).start()


def _run_in_pool_worker(ticket: str, spec: JobSpec) -> JobOutcome:
    """Run ``spec`` with the context pickled in the file ``ticket``, read once per sweep."""
    global _WORKER_CONTEXT, _WORKER_LOAD_ERROR, _WORKER_TICKET
    if os.getppid() != _WORKER_PARENT:  # the sweep died; its result could not be stored
        os._exit(1)
    if ticket != _WORKER_TICKET:
        _WORKER_CONTEXT = None  # free the last sweep's tools before loading this one's
        try:
            payload = pathlib.Path(ticket).read_bytes()
        except OSError as exc:
            _WORKER_LOAD_ERROR = f"the worker could not read the sweep's context {ticket}: {exc}"
        else:
            _WORKER_CONTEXT, _WORKER_LOAD_ERROR = _load_context(payload)
        _WORKER_TICKET = ticket
    if _WORKER_CONTEXT is None:
        return _failed(spec, _WORKER_LOAD_ERROR or "worker not initialised")
    return execute_job(_WORKER_CONTEXT, spec)


def _stop_pool(state: dict[str, Any], *, wait: bool) -> None:
    """Shut down the pool held in ``state`` (if any), cancelling jobs not yet started."""
    pool = state.pop("pool", None)
    if pool is not None:
        pool.shutdown(wait=wait, cancel_futures=True)


def _release_pool(state: dict[str, Any]) -> None:
    """Shut a pool down without waiting for it and remove its context folder."""
    _stop_pool(state, wait=False)
    folder = state.pop("folder", None)
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)


class LocalProcessExecutor(Executor):
    """Runs jobs in a pool of local worker processes.

    Workers start with ``spawn`` (or ``forkserver``), never ``fork``: forking a process that
    holds MuJoCo, OpenGL or torch threads is unsafe. The pool is started by the first sweep
    and kept for the next ones until :meth:`close` (or until the executor is garbage
    collected): starting spawned workers and warming them up (imports, the robot model) left
    gaps of 1.5-3.8 s between a training run's batches, and a training run makes about twenty
    sweeps. Each sweep's context (the rollout
    function and its tools) is pickled once into a file in a private temporary folder; each
    worker reads it before its first job of that sweep, then receives only small job specs.
    Workers exit by themselves when the sweep process dies.

    Args:
        n_workers: Worker processes; default ``os.cpu_count()``.
        start_method: ``"spawn"`` (default) or ``"forkserver"`` (POSIX only).
        max_tasks_per_child: Replace a worker after this many jobs (bounds leaks); None: never.
        max_pool_restarts: How many times a pool whose worker died is rebuilt before giving up.

    Raises:
        ExecutorError: On an invalid argument.
    """

    def __init__(
        self,
        n_workers: int | None = None,
        *,
        start_method: str = "spawn",
        max_tasks_per_child: int | None = None,
        max_pool_restarts: int = 10,
    ) -> None:
        n_workers = (os.cpu_count() or 1) if n_workers is None else n_workers
        if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
            raise ExecutorError(f"n_workers must be an int >= 1, got {n_workers!r}")
        valid = ("spawn", "forkserver")
        if start_method not in valid:
            raise ExecutorError(
                f"start_method must be one of {valid}, got {start_method!r} ('fork' is unsafe "
                "with the native threads MuJoCo, OpenGL and torch start)"
            )
        if start_method not in multiprocessing.get_all_start_methods():
            raise ExecutorError(f"start_method {start_method!r} is not available here; use 'spawn'")
        if max_tasks_per_child is not None and sys.version_info < (3, 11):
            raise ExecutorError("max_tasks_per_child needs Python >= 3.11; leave it None")
        self.n_workers = n_workers
        self.start_method = start_method
        self.max_tasks_per_child = max_tasks_per_child
        self.max_pool_restarts = max_pool_restarts
        self._state: dict[str, Any] = {}  # "pool" and "folder", while they exist
        self._sweeps = 0
        self._finalizer = weakref.finalize(self, _release_pool, self._state)

    def __repr__(self) -> str:
        return (
            f"LocalProcessExecutor(n_workers={self.n_workers}, start_method={self.start_method!r})"
        )

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        """A pool of up to ``n_workers`` processes (each started when a job needs it)."""
        extra: dict[str, Any] = {}
        if self.max_tasks_per_child is not None:  # the argument exists from Python 3.11 on
            extra["max_tasks_per_child"] = self.max_tasks_per_child
        return cf.ProcessPoolExecutor(
            self.n_workers,
            multiprocessing.get_context(self.start_method),
            initializer=_init_pool_worker,
            **extra,
        )

    def _pool(self) -> cf.ProcessPoolExecutor:
        if "pool" not in self._state:
            self._state["pool"] = self._new_pool()
        return self._state["pool"]

    def _context_file(self, payload: bytes) -> str:
        """Write a sweep's pickled context where the workers read it; returns its path."""
        if "folder" not in self._state:
            self._state["folder"] = tempfile.mkdtemp(prefix="toolanalogy-sweep-")
        self._sweeps += 1
        path = pathlib.Path(self._state["folder"]) / f"context-{self._sweeps}.pickle"
        path.write_bytes(payload)
        return str(path)

    def close(self) -> None:
        """Stop the worker processes (after their current jobs) and remove the context files.
        A later sweep starts a new pool."""
        _stop_pool(self._state, wait=True)
        _release_pool(self._state)

    def run(
        self, context: WorkerContext, specs: Sequence[JobSpec]
    ) -> Generator[JobOutcome, None, None]:
        ticket = self._context_file(_pickle_context(context))
        try:
            yield from self._run(ticket, specs)
        finally:
            pathlib.Path(ticket).unlink(missing_ok=True)

    def _run(self, ticket: str, specs: Sequence[JobSpec]) -> Generator[JobOutcome, None, None]:
        pending = deque(specs)
        suspects: deque[JobSpec] = deque()  # jobs in flight when a worker died
        restarts = 0
        window = 2 * self.n_workers  # jobs queued ahead so workers never idle
        while pending or suspects:
            pool = self._pool()
            broken = finished = False
            try:
                # After a crash, rerun the suspects one at a time: a crash now names its job.
                while suspects and not broken:
                    spec = suspects.popleft()
                    try:
                        yield pool.submit(_run_in_pool_worker, ticket, spec).result()
                    except BrokenProcessPool:
                        broken = True
                        yield _failed(
                            spec,
                            "the worker process died while running this job on its own (a crash "
                            "in native code, e.g. MuJoCo, or an os._exit in the rollout)",
                        )
                in_flight: dict[cf.Future, JobSpec] = {}
                while not broken and (pending or in_flight):
                    while pending and len(in_flight) < window:
                        try:
                            future = pool.submit(_run_in_pool_worker, ticket, pending[0])
                        except BrokenProcessPool:  # a worker died since the last wait
                            broken = True
                            break
                        in_flight[future] = pending.popleft()
                    if broken:
                        break
                    done, _ = cf.wait(in_flight, return_when=cf.FIRST_COMPLETED)
                    for future in done:
                        spec = in_flight.pop(future)
                        try:
                            outcome = future.result()
                        except BrokenProcessPool:
                            broken = True
                            suspects.append(spec)
                            continue
                        yield outcome
                if broken:  # the pool fails every job still in flight, bar those already done
                    cf.wait(in_flight)
                    for future, spec in in_flight.items():
                        if future.exception() is None:
                            yield future.result()
                        else:
                            suspects.append(spec)
                finished = True
            finally:
                if not finished:
                    # Early exit (the consumer closed us, Ctrl-C): stop running rollouts now
                    # rather than wait for them; their results could not be stored anyway.
                    for proc in list((getattr(pool, "_processes", None) or {}).values()):
                        proc.terminate()
                if broken or not finished:
                    _stop_pool(self._state, wait=finished)
            if broken:
                restarts += 1
                if restarts > self.max_pool_restarts:
                    raise ExecutorError(
                        f"worker processes died {restarts} times; stopping. Finished results are "
                        "stored; run one failing job with SerialExecutor to see the crash"
                    )


# -- Ray -----------------------------------------------------------------------------------
def _import_ray() -> Any:
    try:  # Ray is the optional distributed extra: imported only when a RayExecutor is made
        import ray
    except ImportError as exc:
        raise MissingDependencyError(
            f"RayExecutor needs Ray, which is not installed; run `{_RAY_INSTALL}` "
            "(or `pip install ray`), or use LocalProcessExecutor"
        ) from exc
    return ray


class _RayActorBody:
    """The body of a Ray actor: it holds one sweep's context at a time and runs its jobs one
    after another."""

    def __init__(self) -> None:
        self._ticket: int | None = None
        self._context: WorkerContext | None = None
        self._error: str | None = "actor not initialised"

    def run(self, ticket: int, boxed_payload: list[Any], spec: JobSpec) -> JobOutcome:
        """Run ``spec``; on the first job of sweep ``ticket`` fetch its context (the object
        reference in ``boxed_payload``, boxed so that Ray does not fetch it for every job)."""
        if ticket != self._ticket:
            import ray

            self._context = None
            self._context, self._error = _load_context(ray.get(boxed_payload[0]))
            self._ticket = ticket
        if self._context is None:
            return _failed(spec, self._error or "actor not initialised")
        return execute_job(self._context, spec)


class RayExecutor(Executor):
    """Runs jobs on Ray actors: one actor per worker, kept between sweeps until :meth:`close`;
    each actor fetches a sweep's context (the rollout function and its tools) once.

    If Ray is not initialised yet, ``ray.init(address=address, **init_kwargs)`` is called and
    :meth:`close` shuts Ray down again; an already initialised Ray is used as it is and left
    running. The rollout function's module must be importable on every Ray node (install the
    project there, or pass ``runtime_env`` in ``init_kwargs``).

    Args:
        n_workers: Actors; default the cluster's CPU count divided by ``num_cpus``.
        address: Cluster address for ``ray.init`` (None: start a local Ray).
        init_kwargs: More keyword arguments for ``ray.init``.
        num_cpus: CPUs Ray reserves per actor.

    Raises:
        MissingDependencyError: If Ray is not installed (the message names the pip command).
        ExecutorError: On an invalid argument.
    """

    def __init__(
        self,
        n_workers: int | None = None,
        *,
        address: str | None = None,
        init_kwargs: Mapping[str, Any] | None = None,
        num_cpus: float = 1.0,
    ) -> None:
        ray = _import_ray()
        self._ray = ray
        self._owns_ray = not ray.is_initialized()
        if self._owns_ray:
            ray.init(address=address, **dict(init_kwargs or {}))
        if n_workers is None:
            n_workers = max(1, int(ray.cluster_resources().get("CPU", 1) // num_cpus))
        if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
            raise ExecutorError(f"n_workers must be an int >= 1, got {n_workers!r}")
        self.n_workers = n_workers
        self.num_cpus = num_cpus
        self._actor_cls = ray.remote(num_cpus=num_cpus)(_RayActorBody)
        self._actors: list[Any] = []
        self._sweeps = 0

    def __repr__(self) -> str:
        return f"RayExecutor(n_workers={self.n_workers})"

    def run(
        self, context: WorkerContext, specs: Sequence[JobSpec]
    ) -> Generator[JobOutcome, None, None]:
        ray = self._ray
        boxed = [ray.put(_pickle_context(context))]
        self._sweeps += 1
        ticket = self._sweeps
        pending = deque(specs)
        crashes: Counter[str] = Counter()
        while len(self._actors) < min(self.n_workers, len(specs)):
            self._actors.append(self._actor_cls.remote())
        actors = self._actors
        idle = list(actors)
        in_flight: dict[Any, tuple[JobSpec, Any]] = {}
        finished = False
        try:
            while pending or in_flight:
                while pending and idle:
                    actor, spec = idle.pop(), pending.popleft()
                    in_flight[actor.run.remote(ticket, boxed, spec)] = (spec, actor)
                ready, _ = ray.wait(list(in_flight), num_returns=1)
                for ref in ready:
                    spec, actor = in_flight.pop(ref)
                    try:
                        outcome = ray.get(ref)
                    except ray.exceptions.RayActorError:
                        crashes[spec.key] += 1
                        actors.remove(actor)
                        actor = self._actor_cls.remote()  # replace the dead actor
                        actors.append(actor)
                        if crashes[spec.key] < _RAY_ATTEMPTS:
                            pending.appendleft(spec)
                            idle.append(actor)
                            continue
                        outcome = _failed(
                            spec,
                            f"the Ray actor died while running this job {crashes[spec.key]} times",
                        )
                    except ray.exceptions.RayError as exc:
                        outcome = _failed(spec, f"Ray could not run this job: {exc!r}")
                    idle.append(actor)
                    yield outcome
            finished = True
        finally:
            if not finished:  # stop the rollouts still running: their results cannot be stored
                self._kill_actors()

    def _kill_actors(self) -> None:
        for actor in self._actors:
            self._ray.kill(actor)
        self._actors.clear()

    def close(self) -> None:
        """Stop the actors, and shut Ray down if this executor started it."""
        if self._ray.is_initialized():
            self._kill_actors()
        if self._owns_ray and self._ray.is_initialized():
            self._ray.shutdown()
        self._owns_ray = False


EXECUTORS = ("local", "ray")


def executor_for(workers: int | None, *, executor: str = "local",
                 ray_address: str | None = None) -> Executor:
    """The executor a command's ``--workers``, ``--executor`` and ``--ray-address`` ask for.

    Args:
        workers: Local: None a process pool over all CPUs, 0 this process
            (:class:`SerialExecutor`), N >= 1 a pool of N worker processes. Ray: None one actor
            per cluster CPU, N >= 1 N actors.
        executor: ``"local"`` (processes on this machine) or ``"ray"`` (:class:`RayExecutor`).
        ray_address: With ``"ray"``: the cluster to join (``"auto"``: the one ``ray start``
            runs on this machine; ``"ray://host:10001"``: a remote head); None starts a local
            Ray over this machine's CPUs.

    Raises:
        SweepError: ``workers`` is not an int >= 0 (>= 1 for Ray), an unknown ``executor``,
            or ``ray_address`` without ``executor="ray"``.
        MissingDependencyError: ``"ray"`` without Ray installed.
    """
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 0
    ):
        raise SweepError(f"workers must be an int >= 0 (0 runs in this process), got {workers!r}")
    if executor not in EXECUTORS:
        raise SweepError(f"unknown executor {executor!r}; use one of {', '.join(EXECUTORS)}")
    if executor == "ray":
        if workers == 0:
            raise SweepError("workers 0 runs in this process, which Ray cannot; give the number "
                             "of Ray actors (>= 1) or leave it out for one per cluster CPU")
        return RayExecutor(n_workers=workers, address=ray_address)
    if ray_address is not None:
        raise SweepError(f"a Ray address ({ray_address!r}) needs the Ray executor; add "
                         "--executor ray")
    return SerialExecutor() if workers == 0 else LocalProcessExecutor(n_workers=workers)
