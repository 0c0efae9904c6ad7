"""Where episodes run: a local process pool, or a Dask cluster.

Both run :func:`~subsume.batch.episodes.run_episode` on each spec and yield results as
they complete, in any order. A worker that dies mid-episode is reported for that episode
(its ``error``), and the rest of the batch goes on. ``stop`` (an event set on Ctrl-C or
SIGTERM) ends the iteration early; the episodes still running are abandoned.
"""

from __future__ import annotations

import collections
import contextlib
import importlib
import itertools
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from types import TracebackType
from typing import Any, Protocol

from subsume.batch.episodes import (
    EpisodeResult,
    EpisodeSpec,
    describe,
    failed_result,
    run_episode,
    run_episodes,
    worker_init,
)
from subsume.errors import UsageError
from subsume.text import plural

__all__ = [
    "DaskExecutor",
    "EpisodeExecutor",
    "LocalPool",
    "chunk_size",
    "default_workers",
]

#: How often a waiting executor looks at ``stop``, seconds.
_POLL_S = 0.05
#: Dask: at least this many tasks per worker thread, most episodes per task, and most
#: simulated seconds per task (about a second of work for robot4).
TASKS_PER_SLOT = 4
MAX_CHUNK = 8
CHUNK_SIM_S = 1200.0


class EpisodeExecutor(Protocol):
    """Runs episodes somewhere; a context manager that starts and stops its workers."""

    #: A short description for the summary: ``local pool, 2 workers``.
    description: str

    def __enter__(self) -> EpisodeExecutor: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...

    def run(
        self, specs: Sequence[EpisodeSpec], stop: threading.Event
    ) -> Iterator[EpisodeResult]: ...


def default_workers() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _context() -> multiprocessing.context.BaseContext:
    # Never fork: the parent may hold an asyncio loop, threads (Dask's, the pool's own
    # manager) and locks. A forkserver is forked once, early, from a clean process and
    # preloads the simulator, so that each worker starts in milliseconds.
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(
            [
                "subsume.batch.episodes",
                "subsume.core.runtime",
                "subsume.backends.sim.backend",
                "subsume.behaviours",
            ]
        )
        return ctx
    return multiprocessing.get_context("spawn")  # pragma: no cover - Windows


def _died(exitcode: int | None) -> str:
    if exitcode is None:
        return "the worker process died while running this episode"
    if exitcode < 0:
        return f"the worker process was killed by signal {-exitcode} while running this episode"
    return f"the worker process exited with status {exitcode} while running this episode"


class LocalPool:
    """A ``concurrent.futures`` process pool of ``workers`` processes on this machine.

    At most two episodes per worker are in flight, so when a worker dies (and the pool
    breaks) only those are suspects: each is then run again alone in a fresh one-process
    pool, and the one that kills its worker again is reported as failed.
    """

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise UsageError(f"--workers must be at least 1, got {workers}")
        self.workers = workers
        self.description = f"local pool, {workers} worker{'s' if workers != 1 else ''}"
        self._ctx = _context()
        self._pool: ProcessPoolExecutor | None = None
        self._abandon = False

    def _new_pool(self, workers: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(workers, mp_context=self._ctx, initializer=worker_init)

    def __enter__(self) -> LocalPool:
        self._pool = self._new_pool(self.workers)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._pool is not None:
            _close(self._pool, abandon=exc_type is not None or self._abandon)
            self._pool = None

    def run(self, specs: Sequence[EpisodeSpec], stop: threading.Event) -> Iterator[EpisodeResult]:
        assert self._pool is not None, "use LocalPool as a context manager"
        pending = deque(specs)
        inflight: dict[Future[EpisodeResult], EpisodeSpec] = {}
        limit = 2 * self.workers
        while pending or inflight:
            if stop.is_set():
                self._abandon = True
                return
            broken = False
            while pending and len(inflight) < limit:
                spec = pending.popleft()
                try:
                    inflight[self._pool.submit(run_episode, spec)] = spec
                except BrokenProcessPool:
                    # A worker died since the last wait: this episode never ran, so it
                    # waits for the new pool; those in flight are the suspects.
                    pending.appendleft(spec)
                    broken = True
                    break
            done, _ = wait(inflight, timeout=0 if broken else _POLL_S, return_when=FIRST_COMPLETED)
            suspects: list[EpisodeSpec] = []
            for fut in done:
                spec = inflight.pop(fut)
                try:
                    result = _outcome(fut, spec)
                except BrokenProcessPool:
                    suspects.append(spec)
                    continue
                yield result
            if suspects or broken:
                # The pool is broken: every episode still in flight fails with it (except
                # one that finished just before the break).
                for fut, spec in inflight.items():
                    if fut.done() and not fut.cancelled() and fut.exception() is None:
                        yield fut.result()
                    else:
                        suspects.append(spec)
                inflight.clear()
                _close(self._pool, abandon=True)
                self._pool = self._new_pool(self.workers)
                yield from self._isolate(suspects, stop)

    def _isolate(
        self, suspects: list[EpisodeSpec], stop: threading.Event
    ) -> Iterator[EpisodeResult]:
        """Run each suspect alone in a fresh one-process pool, ``workers`` at a time."""
        queue = deque(sorted(suspects, key=lambda s: (s.combination, s.seed)))
        while queue:
            batch = [queue.popleft() for _ in range(min(self.workers, len(queue)))]
            pools = [self._new_pool(1) for _ in batch]
            try:
                futures = {
                    pool.submit(run_episode, spec): (pool, spec)
                    for pool, spec in zip(pools, batch, strict=True)
                }
                procs = {pool: list(getattr(pool, "_processes", {}).values()) for pool in pools}
                remaining = set(futures)
                while remaining:
                    if stop.is_set():
                        self._abandon = True
                        return
                    done, remaining = wait(remaining, timeout=_POLL_S, return_when=FIRST_COMPLETED)
                    for fut in done:
                        pool, spec = futures[fut]
                        try:
                            result = _outcome(fut, spec)
                        except BrokenProcessPool:
                            # The pool's own thread reaps its dead worker: read the status
                            # only once it has (two readers of the forkserver's status pipe
                            # race, and the one that loses reads 255).
                            pool.shutdown(wait=True)
                            codes = [p.exitcode for p in procs[pool]]
                            result = failed_result(spec, _died(codes[0] if codes else None))
                        yield result
            finally:
                for pool in pools:
                    _close(pool, abandon=True)


def _outcome(fut: Future[EpisodeResult], spec: EpisodeSpec) -> EpisodeResult:
    """A done future's result; whatever the worker raised becomes the episode's error.

    Raises :class:`BrokenProcessPool` (a worker died) for the caller to handle.
    """
    try:
        return fut.result()
    except BrokenProcessPool:
        raise
    except BaseException as exc:  # the worker's own exception (SystemExit too), or no result
        if isinstance(exc, KeyboardInterrupt):  # ours: a second Ctrl-C, while in here
            raise
        return failed_result(spec, describe(exc))


def _close(pool: ProcessPoolExecutor, *, abandon: bool) -> None:
    """Shut a pool down; when abandoning, cancel what is queued and end its processes."""
    if not abandon:
        pool.shutdown(wait=True)
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.join(timeout=2.0)
    # Now that no process is left, the pool's manager thread can wind up.
    with contextlib.suppress(Exception):
        pool.shutdown(wait=True)


def chunk_size(episodes: int, duration_s: float, slots: int) -> int:
    """Episodes per Dask task.

    A task costs a few milliseconds of scheduling, as much as a tenth of a short episode,
    so short episodes travel a few to a task. There stay at least :data:`TASKS_PER_SLOT`
    tasks per worker thread (``slots``) to balance the load, at most :data:`MAX_CHUNK`
    episodes and :data:`CHUNK_SIM_S` simulated seconds a task.

    >>> chunk_size(16, 60.0, 2), chunk_size(1000, 300.0, 2), chunk_size(50, 3600.0, 2)
    (2, 4, 1)
    """
    by_count = episodes // (max(1, slots) * TASKS_PER_SLOT)
    by_time = int(CHUNK_SIM_S // duration_s) if duration_s > 0 else MAX_CHUNK
    return max(1, min(MAX_CHUNK, by_count, by_time))


def _distributed() -> Any:
    """``distributed`` (Dask), imported on first use (the optional ``cluster`` extra)."""
    return importlib.import_module("distributed")


def _dask_config() -> Any:
    """``dask.config`` (installed with ``distributed``)."""
    return importlib.import_module("dask.config")


class DaskExecutor:
    """A ``dask.distributed`` cluster: a scheduler's address, or ``local:K`` for a
    ``LocalCluster`` of K single-threaded worker processes on this machine.

    The workers need this package (and any behaviour module the robot file names by import
    path) importable; the robot and arena data travel with each episode, so they need no files.
    """

    def __init__(self, address: str, *, chunk: int | None = None) -> None:
        self.address = address
        #: Episodes per task (None: chosen per batch, see :meth:`chunk_size`).
        self.chunk = chunk
        self.local_workers: int | None = None
        if address.startswith("local:"):
            count = address.removeprefix("local:")
            if not count.isdigit() or int(count) < 1:
                raise UsageError(f"--cluster {address}: expected local:K with K >= 1 workers")
            self.local_workers = int(count)
            self.description = f"Dask LocalCluster, {plural(self.local_workers, 'worker')}"
        elif "://" in address or ":" in address:
            self.description = f"Dask cluster at {address}"
        else:
            raise UsageError(
                f"--cluster {address}: expected a scheduler address (tcp://host:8786) or local:K"
            )
        self._client: Any = None
        self._cluster: Any = None
        self._config: Any = None

    def __enter__(self) -> DaskExecutor:
        dd = _distributed()
        if logging.getLogger().getEffectiveLevel() > logging.DEBUG:
            # Dask logs every start and stop at INFO, and every worker death (which we
            # report per episode) at WARNING and ERROR: say only what else goes wrong.
            level = logging.CRITICAL if self.local_workers is not None else logging.WARNING
            logging.getLogger("distributed").setLevel(level)

        if self.local_workers is not None:
            # A LocalCluster forgets a worker whose nanny has not brought it back within
            # ``lost-worker-timeout`` (15 s): on a busy machine, with workers dying one
            # after another, that shrank the cluster to no workers, and the batch waited
            # for ever. Here every worker is this cluster's own, restarted by its nanny.
            self._config = _dask_config().set({"distributed.deploy.lost-worker-timeout": "1h"})
            self._config.__enter__()
            with _sigint_ignored():
                self._cluster = dd.LocalCluster(
                    n_workers=self.local_workers,
                    threads_per_worker=1,
                    processes=True,
                    # No dashboard, and its HTTP server (metrics) on a free local port:
                    # the default, 8787, may be taken by another cluster.
                    dashboard_address="127.0.0.1:0",
                    # A task whose worker dies fails at once (KilledWorker) instead of
                    # being tried on three more workers, killing each: run() splits a
                    # task of several episodes itself, to find the episode that did it.
                    scheduler_kwargs={"dashboard": False, "allowed_failures": 0},
                    silence_logs=logging.CRITICAL,
                )
            self._client = dd.Client(self._cluster)
        else:
            try:
                self._client = dd.Client(self.address, timeout="10s")
            except OSError as exc:
                raise UsageError(
                    f"--cluster {self.address}: cannot reach the scheduler ({exc})"
                ) from None
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        with contextlib.suppress(Exception):
            if self._client is not None:
                self._client.close()
        with contextlib.suppress(Exception):
            if self._cluster is not None:
                self._cluster.close()
        self._client = self._cluster = None
        if self._config is not None:
            self._config.__exit__(None, None, None)
            self._config = None

    @property
    def client(self) -> Any:
        """The ``distributed.Client`` (while inside the ``with``)."""
        return self._client

    def chunk_size(self, specs: Sequence[EpisodeSpec]) -> int:
        """Episodes per task for this batch on this cluster (see :func:`chunk_size`)."""
        if self.chunk is not None:
            return max(1, self.chunk)
        if not specs:
            return 1
        slots = int(sum(self._client.nthreads().values()))
        return chunk_size(len(specs), max(s.duration_s for s in specs), slots)

    def run(self, specs: Sequence[EpisodeSpec], stop: threading.Event) -> Iterator[EpisodeResult]:
        client = self._client
        assert client is not None, "use DaskExecutor as a context manager"
        if not specs:
            return
        size = self.chunk_size(specs)
        token = f"{os.getpid()}-{time.monotonic_ns()}"
        attempt = itertools.count()
        chunks = [list(specs[i : i + size]) for i in range(0, len(specs), size)]
        dd = _distributed()
        # Without results: gathering a result whose worker died meanwhile makes as_completed
        # reschedule it and then fail in a callback of its own, and the future is never
        # yielded (the batch hung). Each result is fetched below, where a loss is handled.
        ac = dd.as_completed()
        # The tasks not yet delivered. A future is dropped as soon as its results are here:
        # while the client holds one, the scheduler keeps its result on the worker, and
        # recomputes it when that worker dies (on a worker killed again and again, that
        # was most of the batch, over and over).
        pending: dict[str, tuple[Any, list[EpisodeSpec]]] = {}
        # Keys of the tasks running now. A worker is sent more than the task it runs, and
        # when it dies the scheduler fails them all (KilledWorker): only the one running
        # can have killed it. (A task that finished counts no more: its result may have
        # been lost with the worker and its recomputation queued behind the culprit.) The
        # scheduler relays each task's word before it reports the task's failure.
        running: set[str] = set()
        # How often each group (by its first episode) was sent again for another's fault.
        retries: dict[tuple[int, int], Iterator[int]] = collections.defaultdict(itertools.count)
        topic = f"subsume-tasks-{token}"

        def on_event(event: tuple[float, tuple[str, str]]) -> None:
            what, key = event[1]
            (running.add if what == "started" else running.discard)(key)

        client.subscribe_topic(topic, on_event)

        def submit(groups: list[list[EpisodeSpec]]) -> None:
            # One message for many tasks (submit() one by one costs a round trip each).
            keys = [
                f"episodes-{g[0].combination}-{g[0].seed}-{len(g)}-{token}-{next(attempt)}"
                for g in groups
            ]
            new = client.map(_run_task, groups, [topic] * len(groups), keys, key=keys, pure=False)
            pending.update(zip(keys, zip(new, groups, strict=True), strict=True))
            ac.update(new)

        submit(chunks)
        try:
            while pending:
                if stop.is_set():
                    return
                batch = ac.next_batch(block=False)
                if not batch:
                    time.sleep(_POLL_S)
                    continue
                for fut in batch:
                    key = fut.key
                    _, group = pending.pop(key)
                    status, value = _settle(fut)
                    fut.release()
                    if status == "finished" and isinstance(value, list):
                        yield from value
                    elif (status == "lost" or (_killed(status, value) and key not in running)) and (
                        next(retries[group[0].combination, group[0].seed]) < _MAX_RESENDS
                    ):
                        # It only waited on a worker that another task killed, or it finished
                        # there and its result went down with that worker: again.
                        submit([group])
                    elif len(group) > 1:
                        # The task failed as a whole (its worker died, say): run each of its
                        # episodes as a task of its own, so that only the culprit fails.
                        submit([[spec] for spec in group])
                    else:
                        yield failed_result(group[0], _task_error(status, value))
        finally:
            with contextlib.suppress(Exception):
                client.cancel([fut for fut, _ in pending.values()])
            with contextlib.suppress(Exception):
                client.unsubscribe_topic(topic)


#: A task that did not fail of itself (its worker was killed by another, or its result was
#: lost with that worker) is sent again this many times at most.
_MAX_RESENDS = 8


def _run_task(specs: list[EpisodeSpec], topic: str, key: str) -> list[EpisodeResult]:
    """A Dask task: its episodes, between two words to the client (see DaskExecutor.run).

    Each word waits until the scheduler has it, so it cannot be lost with the worker.
    """
    client = _distributed().get_client()
    client.log_event(topic, ("started", key))
    results = run_episodes(specs)
    client.log_event(topic, ("finished", key))
    return results


def _settle(fut: Any) -> tuple[str, Any]:
    """A completed future's status and its result (or exception); ``lost`` when the result
    cannot be fetched any more (its worker died after the task finished)."""
    status = fut.status
    try:
        if status == "finished":
            return status, fut.result(timeout=_FETCH_S)
        if status == "error":
            return status, fut.exception(timeout=_FETCH_S)
    except Exception:
        return "lost", None
    return status, None


#: How long fetching a finished task's result may take before it counts as lost.
_FETCH_S = 30.0


def _exception(value: Any) -> Any:
    """The exception in what ``as_completed`` gives for a failed task."""
    return value[1] if isinstance(value, tuple) and len(value) == 3 else value


def _killed(status: str, value: Any) -> bool:
    """Whether a task failed because a worker died while it was assigned to it."""
    return status == "error" and type(_exception(value)).__name__ == "KilledWorker"


def _task_error(status: str, value: Any) -> str:
    """Why a one-episode Dask task gave no result, as the episode's ``error``."""
    if status != "error":
        return f"the episode's task ended with status '{status}'"
    exc = _exception(value)
    if _killed(status, value):
        # Dask's own message is five sentences about the task key and a web page.
        return "KilledWorker: the Dask worker process died while running this episode"
    return describe(exc)


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Start processes with Ctrl-C ignored (an ignored signal stays ignored across exec):
    the parent handles it and winds the batch up; workers must not die of it mid-episode."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
