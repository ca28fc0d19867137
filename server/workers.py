"""Planning worker processes.

Numerics (fit, plan, stream planning, cache warm-up) run in a
``ProcessPoolExecutor`` (``spawn`` start method, so no zenoh threads are forked);
each worker loads every configured mesh once in its initializer and keeps its
own :class:`meshdmp.GeodesicCache` per mesh. The streaming publisher in the main
process is therefore never blocked by planning holding the GIL.

Every task takes the raw query payload (decoding big requests is work too) and
returns encoded reply payloads; any exception becomes a structured error reply.
A warm-up is *broadcast*: one task per worker, held at a barrier until every
worker has taken one, so each worker's cache gets warmed.

The workers are the server's parallelism (``workers``, one per core), so each runs its
BLAS single-threaded (:data:`BLAS_THREADS`, unless the environment already sets them):
a multi-threaded BLAS in every worker oversubscribes the cores, and its threads spin
while they wait.  Measured on 2 shared cores (load ~10): the fender's default fit took
1.4-3.2 s wall (most of it in the small least-squares products of the demonstration's
mean cycle) with two OpenBLAS threads per worker, 0.17-0.63 s with one; the fitted skill
is the same bit for bit.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
import traceback
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from meshdmp.protocol import messages
from meshdmp.realtime import freeze_start_up_heap

from . import handlers
from .config import MeshSpec, ServerConfig
from .store_backends import open_store
from .streaming import watch_parent

_CATALOG: handlers.Catalog | None = None
_INIT_ERROR: str | None = None
_PROGRESS: Any = None
_BARRIER: Any = None
_STREAM_DEFAULTS: dict[str, Any] = {}
_WARM_SECONDS = 0.0

#: the thread-count variables of the BLAS/OpenMP libraries numpy may load, set to 1 for the
#: workers (a value the environment already has is kept)
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def load_entry(spec: MeshSpec) -> handlers.MeshEntry:
    """Load one configured mesh and make its cache (warmed at the configured centres)."""
    import meshdmp
    from meshdmp import surfaces

    if spec.builtin:
        mesh = surfaces.builtin(spec.builtin)
    else:
        assert spec.file is not None  # a MeshSpec names a built-in or a file (mesh_spec)
        mesh = meshdmp.load_mesh(spec.file, repair=spec.repair, units=spec.units)
    cache = mesh.cache  # the mesh's own GeodesicCache: fit and rollout use it
    cache.max_bytes = int(spec.cache_mb * 2**20)
    if spec.warm:
        cache.warm([mesh.project(c) for c in spec.warm])
    return handlers.MeshEntry(name=spec.name, mesh=mesh, cache=cache, source=spec.source,
                              file_units=spec.units)


def build_catalog(config: ServerConfig) -> handlers.Catalog:
    """The per-process planning state for ``config``."""
    meshes = {spec.name: load_entry(spec) for spec in config.meshes}
    recordings = None
    if config.record_dir:
        from .recorder import WorkerRecordings

        recordings = WorkerRecordings(config.record_dir, config.server_id)
    from meshdmp.cell import load_cell

    cells = {robot: load_cell(path) for robot, path in config.cells.items()}
    return handlers.Catalog(meshes=meshes,
                            store=open_store(config.skills_db, config.database_options()),
                            server=config.server_id, recordings=recordings, cells=cells)


def _init(config: dict[str, Any], progress: Any, barrier: Any) -> None:
    global _CATALOG, _INIT_ERROR, _PROGRESS, _BARRIER, _STREAM_DEFAULTS, _WARM_SECONDS
    _PROGRESS, _BARRIER = progress, barrier
    if progress is not None:  # a real worker process (tests call this in-process)
        watch_parent()
    try:
        cfg = ServerConfig.from_dict(config)
        if cfg.worker_nice > 0 and hasattr(os, "nice"):
            os.nice(cfg.worker_nice)  # numerics yield the CPU to the streamer and zenoh
        _STREAM_DEFAULTS = cfg.stream_defaults
        _CATALOG = build_catalog(cfg)
        if cfg.warm_kernels:  # compiled (or loaded from numba's cache) before the first request
            from .warm import warm_kernels

            _WARM_SECONDS = warm_kernels(_CATALOG.meshes)
        # the warm-up leaves the heap just under gen 2's threshold: without this a ~50 ms
        # full collection of ~160k start-up objects lands on an early fit
        freeze_start_up_heap()
    except Exception as exc:  # reported by hello(), so the server can say what failed
        _INIT_ERROR = f"{type(exc).__name__}: {exc}"


def hello() -> dict[str, Any]:
    """Start-up check: mesh infos of this worker, or the error that stopped it."""
    if _INIT_ERROR is not None:
        return {"error": _INIT_ERROR}
    assert _CATALOG is not None
    return {"pid": os.getpid(), "meshes": {n: e.info() for n, e in _CATALOG.meshes.items()},
            "warm_seconds": _WARM_SECONDS}


def _catalog() -> handlers.Catalog:
    if _CATALOG is None:
        raise RuntimeError(f"worker failed to start: {_INIT_ERROR}")
    return _CATALOG


def _error(exc: BaseException) -> bytes:
    server = _CATALOG.server if _CATALOG is not None else "meshdmp"
    if messages.error_code(exc) == messages.INTERNAL:
        traceback.print_exc()
    return messages.encode(messages.error_reply_for(server, exc))


def run_fit(mesh: str, payload: bytes) -> list[bytes]:
    """Decode a fit request, fit and store the skill; encoded reply."""
    try:
        cat = _catalog()
        return [messages.encode(handlers.handle_fit(cat, mesh, messages.FitRequest.decode(payload)))]
    except Exception as exc:
        return [_error(exc)]


def run_plan(mesh: str, payload: bytes) -> list[bytes]:
    """Decode a plan request and plan; encoded reply parts."""
    try:
        cat = _catalog()
        parts = handlers.handle_plan(cat, mesh, messages.PlanRequest.decode(payload))
        return [p if isinstance(p, bytes) else messages.encode(p) for p in parts]
    except Exception as exc:
        return [_error(exc)]


def run_geometry(mesh: str, payload: bytes) -> list[bytes]:
    """Decode a geometry request; the encoded JSON reply and the binary geometry."""
    try:
        cat = _catalog()
        head, body = handlers.handle_geometry(cat, mesh, messages.GeometryRequest.decode(payload))
        return [messages.encode(head), body]
    except Exception as exc:
        return [_error(exc)]


def run_stream_plan(mesh: str, payload: bytes) -> tuple[Any, Any]:
    """Plan a stream: ``(records, meta)`` or ``(None, encoded error reply)``."""
    try:
        cat = _catalog()
        req = messages.StreamStartRequest.decode(payload).with_defaults(_STREAM_DEFAULTS)
        return handlers.stream_records(cat, mesh, req)
    except Exception as exc:
        return None, _error(exc)


def run_warmup(mesh: str, payload: bytes, token: int, n_workers: int) -> list[bytes]:
    """Warm this worker's cache (one of ``n_workers`` broadcast tasks); encoded reply."""
    try:
        if n_workers > 1:
            _BARRIER.wait(timeout=600)  # each worker takes exactly one of the broadcast tasks
        cat = _catalog()
        req = messages.WarmupRequest.decode(payload)
        pid = os.getpid()

        def progress(done: int, total: int) -> None:
            if _PROGRESS is not None:
                _PROGRESS.put((token, pid, done, total))

        return [messages.encode(handlers.handle_warmup(cat, mesh, req, progress))]
    except Exception as exc:
        return [_error(exc)]


class WorkerPool:
    """The planning processes of one server (restarted if a worker dies).

    Parameters
    ----------
    config : ServerConfig
    """

    def __init__(self, config: ServerConfig) -> None:
        self.config = config
        self.n = config.workers
        self._ctx = mp.get_context("spawn")
        self.progress = self._ctx.Queue()
        self._lock = threading.Lock()
        self._broadcast = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None
        self.mesh_infos: dict[str, dict[str, Any]] = {}
        self.restarts = 0
        #: seconds the slowest worker took to compile (or load) its kernels at start
        self.warm_seconds = 0.0

    def start(self, timeout: float | None = None) -> dict[str, dict[str, Any]]:
        """Start the workers and wait until each has loaded the meshes (and compiled its
        kernels, :mod:`meshdmp.server.warm`).

        ``timeout`` (s) defaults to 300, or 1800 with ``warm_kernels``: compiling every kernel
        into an empty numba cache takes about a minute on 2 idle cores, ten times that on a
        loaded machine. Returns the mesh infos; raises ConfigError-like MeshDMPError if a
        worker failed.
        """
        from meshdmp.errors import MeshDMPError

        if timeout is None:
            timeout = 1800.0 if self.config.warm_kernels else 300.0

        barrier = self._ctx.Barrier(self.n)
        self._barrier = barrier
        for var in BLAS_THREADS:  # read by the workers' numpy when they start (spawn)
            os.environ.setdefault(var, "1")
        pool = ProcessPoolExecutor(max_workers=self.n, mp_context=self._ctx,
                                   initializer=_init,
                                   initargs=(self.config.to_dict(), self.progress, barrier))
        t0 = time.perf_counter()
        futures = [pool.submit(hello) for _ in range(self.n)]
        try:
            results = [f.result(timeout=max(1.0, timeout - (time.perf_counter() - t0)))
                       for f in futures]
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        errors = [r["error"] for r in results if "error" in r]
        if errors:
            pool.shutdown(wait=True, cancel_futures=True)
            raise MeshDMPError(f"server start-up failed in a worker: {errors[0]}")
        self._pool = pool
        self.mesh_infos = dict(results[0]["meshes"])
        self.warm_seconds = max(float(r.get("warm_seconds", 0.0)) for r in results)
        return self.mesh_infos

    def submit(self, fn: Any, *args: Any) -> Future[Any]:
        """Submit a task (restarting the pool first if a worker had died)."""
        with self._lock:
            if self._pool is None:
                raise RuntimeError("worker pool is closed")
            try:
                return self._pool.submit(fn, *args)
            except BrokenProcessPool:
                self._restart()
                return self._pool.submit(fn, *args)

    def broadcast(self, fn: Any, *args: Any) -> list[Future[Any]]:
        """Run ``fn(*args, n_workers)`` once on every worker (fn waits at the barrier)."""
        with self._broadcast:  # two broadcasts must not share the barrier
            return [self.submit(fn, *args, self.n) for _ in range(self.n)]

    def note_broken(self) -> None:
        """Called when a task failed with BrokenProcessPool: restart for later requests."""
        with self._lock:
            if self._pool is not None and getattr(self._pool, "_broken", False):
                self._restart()  # once per broken pool, however many tasks it failed

    def _restart(self) -> None:
        old = self._pool
        self.restarts += 1
        if old is not None:
            old.shutdown(wait=False, cancel_futures=True)
        self._pool = None
        self.start()

    def close(self, timeout: float = 5.0) -> None:
        """Cancel queued tasks, give running ones ``timeout`` s, then end the workers."""
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            procs = list(getattr(pool, "_processes", {}).values())  # to bound the wait
            pool.shutdown(wait=False, cancel_futures=True)
            deadline = time.monotonic() + timeout
            for p in procs:
                p.join(max(0.0, deadline - time.monotonic()))
            for p in procs:
                if p.is_alive():
                    p.terminate()
                    p.join(2.0)
            pool.shutdown(wait=True)
        self.progress.close()
        self.progress.join_thread()
