"""The supervisor: owns the lifecycle of every behaviour task of a run.

Each behaviour runs in a task of its own. One that raises is logged, marked failed and
leaves arbitration; the others go on. At the end every behaviour task, and every task they
started, is cancelled; one that ignores cancellation is let go after
:data:`~subsume.core.vtime.CANCEL_GRACE_S` instead of hanging the run.

Why not :class:`asyncio.TaskGroup`: its semantics are the opposite of what a subsumption
stack needs on two counts. A child that fails cancels its siblings (here a failing layer
must not stop the layers beside it), and leaving the group waits for every child without
bound (here a behaviour that catches its cancellation must not hang the host). Tasks a
behaviour starts with plain ``asyncio.create_task`` would not belong to the group either;
a task factory finds them instead.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from typing import Any

from subsume.core.behaviour import Behaviour, BehaviourState
from subsume.core.failures import FailureReport, describe_failure
from subsume.core.motor import MotorState
from subsume.core.observer import Observer
from subsume.core.vtime import CANCEL_GRACE_S, abandon, wait_bounded
from subsume.core.watchdog import BEHAVIOUR_TASK_PREFIX, BehaviourHang, Watchdog

__all__ = ["Heartbeat", "Supervisor", "describe"]

log = logging.getLogger("subsume")


def describe(exc: BaseException) -> str:
    """``Type: message`` (``Type`` alone when there is no message, as for ``sys.exit()``)."""
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class Heartbeat(Observer):
    """Beats the watchdog once per control iteration: the loop is alive."""

    def __init__(self, watchdog: Watchdog) -> None:
        self.watchdog = watchdog

    def iteration(self, now: float, state: MotorState) -> None:
        self.watchdog.beats += 1


class _Lineage:
    """The task factory of a loop that runs behaviours: it notes every task that a
    behaviour's task starts (and theirs) with that run's tasks, so that none outlives the
    run: they are cancelled with the behaviours at its end. One per loop, shared by every
    run on it (a team's); the loop's own factory comes back when the last of them ends."""

    __slots__ = ("owner", "previous", "runs")

    def __init__(self, previous: Any) -> None:
        self.previous = previous
        #: How many runs on the loop have begun and not ended.
        self.runs = 0
        #: The run whose tasks each task is among (a behaviour's, or one they started), for
        #: a lookup per task made however many runs share the loop.
        self.owner: dict[asyncio.Task[Any], set[asyncio.Task[Any]]] = {}

    def __call__(self, loop: asyncio.AbstractEventLoop, coro: Any, **kwargs: Any) -> Any:
        previous = self.previous
        if previous is None:
            task = asyncio.Task(coro, loop=loop, **kwargs)
        else:
            task = previous(loop, coro, **kwargs)
        # The behaviours' own tasks are noted by Supervisor.start (asyncio does not pass
        # a task's name to the factory).
        parent = asyncio.current_task(loop)
        descendants = self.owner.get(parent) if parent is not None else None
        if descendants is not None:
            self.note(task, descendants)
            task.add_done_callback(self._forget)
        return task

    def note(self, task: asyncio.Task[Any], descendants: set[asyncio.Task[Any]]) -> None:
        descendants.add(task)
        self.owner[task] = descendants

    def _forget(self, task: asyncio.Task[Any]) -> None:
        descendants = self.owner.pop(task, None)
        if descendants is not None:
            descendants.discard(task)

    def forget(self, descendants: set[asyncio.Task[Any]]) -> None:
        """A run lets go of its tasks (it clears ``descendants`` next)."""
        owner = self.owner
        for task in descendants:
            if owner.get(task) is descendants:
                del owner[task]

    def leave(self, descendants: set[asyncio.Task[Any]], loop: asyncio.AbstractEventLoop) -> None:
        """A run ended: stop noting tasks for it; the last one puts back the loop's factory."""
        self.forget(descendants)
        self.runs -= 1
        if self.runs <= 0 and loop.get_task_factory() is self:
            loop.set_task_factory(self.previous)


class Supervisor:
    """Starts, restarts, stops and fails the behaviour tasks of one run.

    ``emit(kind, data)`` records an event at the run's time; ``leave(b)`` takes ``b`` out of
    arbitration; ``stop_run(reason)`` ends the run (a Ctrl-C inside a behaviour).
    """

    def __init__(
        self,
        hang_after_s: float,
        *,
        emit: Callable[[str, dict[str, Any]], None],
        leave: Callable[[Behaviour], None],
        stop_run: Callable[[str], None],
    ) -> None:
        self._event = emit
        self._leave = leave
        self._stop_run = stop_run
        #: Fails a behaviour that holds the loop without awaiting (see subsume.core.watchdog).
        self.watchdog = Watchdog(hang_after_s, on_stall=self._stalled, on_busy=self._busy)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._lineage: _Lineage | None = None
        #: The latest task of each layer, and every task started (layers and helpers).
        self._by_name: dict[str, asyncio.Task[None]] = {}
        self._tasks: list[asyncio.Task[None]] = []
        #: The behaviours' tasks and every task they started (see _task_factory).
        self._descendants: set[asyncio.Task[Any]] = set()
        #: Behaviour tasks the watchdog found keeping virtual time still, cancelled to fail.
        self._busy_hangs: dict[asyncio.Task[Any], BehaviourHang] = {}
        self._behaviours: dict[str, Behaviour] = {}

    def begin(self, loop: asyncio.AbstractEventLoop) -> None:
        """Note every task the behaviours start from now on (see :class:`_Lineage`)."""
        self._loop = loop
        lineage = loop.get_task_factory()
        if not isinstance(lineage, _Lineage):
            # The first run on this loop: the runs of a team share one factory (one each,
            # chained, would cost every task made a call per run on the loop).
            lineage = _Lineage(lineage)
            loop.set_task_factory(lineage)
        lineage.runs += 1
        self._lineage = lineage

    def start(self, b: Behaviour) -> None:
        """Run ``b`` in a task of its own (after its previous task ended, on a restart)."""
        assert self._loop is not None
        previous = self._by_name.get(b.name)
        # Without a previous task, no wrapper: each coroutine frame between the task and
        # the behaviour is resumed at every step (two steps per control iteration in robot4).
        coro = self._supervise(b) if previous is None else self._supervise_after(previous, b)
        task = self._loop.create_task(coro, name=f"{BEHAVIOUR_TASK_PREFIX}{b.name}")
        assert self._lineage is not None
        self._lineage.note(task, self._descendants)
        self._by_name[b.name] = task
        self._tasks.append(task)
        self._behaviours[task.get_name()] = b

    def spawn(self, coro: Any, name: str) -> None:
        """A helper task of the run (the file watcher), cancelled with the behaviours."""
        assert self._loop is not None
        self._tasks.append(self._loop.create_task(coro, name=name))

    def stop(self, b: Behaviour, *, release: bool = True) -> None:
        """Cancel ``b``'s task; ``release``: silent from this boundary on, not from whenever
        its task ends."""
        task = self._by_name.get(b.name)
        if task is not None:
            task.cancel()
        if release:
            b.release()

    async def finish(self) -> None:
        """Cancel every task; let go of those that ignore it (failing their behaviour)."""
        tasks = self._tasks
        try:
            children = [t for t in self._descendants if t not in tasks and not t.done()]
            for t in (*tasks, *children):
                t.cancel()
            pending = await wait_bounded([*tasks, *children], CANCEL_GRACE_S)
            for child in children:
                if child in pending:
                    abandon(child)  # a task a behaviour started that ignores cancellation too
            if self._lineage is not None:
                self._lineage.forget(self._descendants)
            self._descendants.clear()
            for task in tasks:
                if task in pending:
                    # It caught CancelledError and went on: waiting for it would hang the run
                    # (and the host) forever. The motors are already stopped; let it go.
                    abandon(task)
                    b = self._behaviours.get(task.get_name())
                    if b is not None:
                        b.release()
                        self.failed(
                            b, f"ignored cancellation: still running {CANCEL_GRACE_S:g} s later"
                        )
        finally:
            self.watchdog.stop()
            if self._lineage is not None and self._loop is not None:
                self._lineage.leave(self._descendants, self._loop)

    def failed(self, b: Behaviour, failure: str, report: FailureReport | None = None) -> None:
        """Mark ``b`` failed: logged, recorded as a ``behaviour_failed`` event.

        With a ``report``, the log shows where in the behaviour's code (the whole traceback
        with ``-v``) and the event holds both.
        """
        b.state = BehaviourState.FAILED
        b.failure = failure
        data: dict[str, Any] = {"behaviour": b.name, "error": b.failure}
        shown = failure
        if report is not None:
            data.update(where=report.where, traceback=report.traceback)
            shown = report.message(verbose=log.isEnabledFor(logging.DEBUG))
        log.error("behaviour '%s' failed: %s", b.name, shown)
        self._event("behaviour_failed", data)

    async def _supervise_after(self, previous: asyncio.Task[None], b: Behaviour) -> None:
        # A restarted layer runs again once its old task has torn down: never two at once.
        await asyncio.gather(previous, return_exceptions=True)
        await self._supervise(b)

    async def _supervise(self, b: Behaviour) -> None:
        b.state = BehaviourState.RUNNING
        try:
            b.setup()
            await b.run()
            b.state = BehaviourState.DONE
            # A run() that returns ends the layer for good: say so, in the trace too.
            self._event("done", {"behaviour": b.name})
        except asyncio.CancelledError as exc:
            task = asyncio.current_task()
            hang = None if task is None else self._busy_hangs.pop(task, None)
            if task is not None and hang is not None and task.uncancel() == 0:
                # Cancelled by the watchdog at its await: fail it there, as if it raised.
                report = describe_failure(hang.with_traceback(exc.__traceback__), type(b))
                self.failed(b, describe(hang), report)
                return
            if task is None or task.cancelling():
                raise  # the run is ending
            self.failed(b, f"{describe(exc)} (raised by the behaviour, not a stop)")
        except KeyboardInterrupt:
            # Ctrl-C landed inside this behaviour's code: a stop request, like SIGINT.
            b.state = BehaviourState.DONE
            self._stop_run("interrupted")
        except BaseException as exc:  # SystemExit and GeneratorExit too: the host goes on
            if b.state is not BehaviourState.RUNNING:
                raise  # abandoned by finish(), and now closed: it failed already
            self.failed(b, describe(exc), describe_failure(exc, type(b)))
        finally:
            b.release()
            if b.state is not BehaviourState.RUNNING:
                self._leave(b)
            try:
                b.teardown()
            except BaseException as exc:
                log.error("behaviour '%s' teardown failed: %s", b.name, describe(exc))

    def _busy(self, task: asyncio.Task[Any], hang: BehaviourHang) -> None:
        # The behaviour awaits, so it can be stopped at its await: cancel it there, and
        # _supervise fails it with ``hang`` (a cancellation of the run still ends it).
        if task not in self._busy_hangs:
            self._busy_hangs[task] = hang
            task.cancel()

    def _stalled(self, task: str | None, stalled_s: float) -> None:
        log.warning(
            "watchdog: the event loop was held for %.2f s by %s, not by a behaviour",
            stalled_s,
            task or "a callback",
        )
        self._event("watchdog", {"task": task, "stalled_s": stalled_s})
