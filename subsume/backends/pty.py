"""A simulated robot's board served on a pseudo-terminal by a thread of its own: what the
serial protocol's emulator and the StandardFirmata emulator share (open the pty, serve it,
stop, close it; a wake pipe tells the serving thread to stop; the simulated world behind the
board's pins)."""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import sys
import threading
import time
import tty
from collections.abc import Callable
from types import FrameType, TracebackType
from typing import TYPE_CHECKING, Any, Self

if TYPE_CHECKING:
    from subsume.schema.arena import ArenaConfig
    from subsume.schema.robot import RobotConfig

__all__ = ["WAKE_STOP", "PtyDevice"]

#: Written to the wake pipe to stop the serving thread.
WAKE_STOP = b"s"


class PtyDevice:
    """Subclasses serve the pty in :meth:`_serve` (reading ``_master`` and ``_wake_r``) and
    may prepare it in :meth:`_before_serving`; :attr:`port` is the path for the host.

    ``config`` is the robot the board is; its simulated :class:`~subsume.backends.sim.world.World`
    in ``arena`` gives the sensors' readings and takes the wheels' powers.
    """

    #: How the serving thread is named (with the port).
    THREAD_NAME = "emulator"
    #: What the board did, by name; each subclass's has ``tx_overflow`` (bytes nobody read).
    counters: dict[str, int]

    def __init__(
        self,
        config: RobotConfig,
        arena: ArenaConfig,
        *,
        seed: int,
        physics_dt_s: float,
        unplug_after: float | None,
    ) -> None:
        from subsume.backends.sim.world import World  # pymunk: only when emulating

        self.port = ""
        self.started_at = 0.0
        self._master = self._slave = self._wake_r = self._wake_w = -1
        self._thread: threading.Thread | None = None
        self.config = config
        self.arena = arena
        self.unplug_after = unplug_after
        self.world = World(arena, config.body, config.sensors, seed=seed, physics_dt_s=physics_dt_s)
        #: Held while the thread steps or reads the world; hold it to read the world safely.
        self.lock = threading.Lock()
        self.frozen = threading.Event()
        self.unplugged = threading.Event()
        #: What ended the serving thread, kept for the test or CLI that started it.
        self.error: BaseException | None = None

    def _serve(self) -> None:
        raise NotImplementedError

    def _serve_keeping_error(self) -> None:
        try:
            self._serve()
        except BaseException as exc:
            self.error = exc
            raise

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def pose(self) -> tuple[float, float, float]:
        with self.lock:
            return self.world.pose

    @property
    def lamps_reached(self) -> int:
        with self.lock:
            return self.world.lamps_reached

    def summary(self) -> dict[str, Any]:
        """:attr:`counters` and the lamps the simulated robot reached."""
        return {**self.counters, "lamps_reached": self.lamps_reached}

    def serve_in_foreground(self, describe: Callable[[dict[str, Any]], str]) -> int:
        """``subsume emulate``: print ``port: PATH``, serve until SIGINT or SIGTERM (or the
        unplug), then say on stderr how it ended and ``describe`` its :meth:`summary`."""
        stop = threading.Event()

        def on_signal(signum: int, frame: FrameType | None) -> None:
            stop.set()

        previous = {n: signal.signal(n, on_signal) for n in (signal.SIGINT, signal.SIGTERM)}
        try:
            self.start()
            print(f"port: {self.port}", flush=True)
            while not stop.is_set() and self.running:
                stop.wait(0.2)
        finally:
            self.stop()
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        how = "unplugged" if self.unplugged.is_set() else "stopped"
        print(f"{self.THREAD_NAME} {how}: {describe(self.summary())}", file=sys.stderr)
        if self.error is not None:
            print(f"subsume: emulator failed: {self.error}", file=sys.stderr)
            return 1
        return 0

    def _before_serving(self) -> None:
        """Called once the pty is open, before the serving thread starts."""

    def start(self) -> Self:
        """Open the pty and start serving it; :attr:`port` is the path for the host."""
        if self._thread is not None:
            raise RuntimeError("the emulator is already started")
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.port = os.ttyname(slave)
        self._wake_r, self._wake_w = os.pipe()
        self.started_at = time.monotonic()
        self._before_serving()
        name = f"{self.THREAD_NAME} {self.port}"
        self._thread = threading.Thread(target=self._serve_keeping_error, name=name, daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop serving and close the pty (the port vanishes); safe to call twice."""
        thread = self._thread
        if thread is not None and thread.is_alive():
            with contextlib.suppress(OSError):
                os.write(self._wake_w, WAKE_STOP)
            thread.join(timeout_s)
        self._close_pty()
        for fd in (self._wake_r, self._wake_w):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._wake_r = self._wake_w = -1

    def __enter__(self) -> Self:
        return self.start() if self._thread is None else self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    def _close_pty(self) -> None:
        for fd in (self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = -1

    def _read(self, size: int) -> bytes:
        """What the host has sent, up to ``size`` bytes (none while no host has the port)."""
        try:
            return os.read(self._master, size)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:  # no slave open: nothing to read
                return b""
            raise

    def _write(self, data: bytes | bytearray) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._master, view)
            except BlockingIOError:
                # Nobody is reading (no host, or a stalled one): the bytes are lost, as on a
                # UART with nothing listening.
                self.counters["tx_overflow"] += 1
                return
            except OSError:  # the pty is closed (unplugged): nobody to send to
                return
            view = view[n:]
