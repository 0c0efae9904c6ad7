"""A device served on a pseudo-terminal by a thread of its own: the lifecycle the serial
protocol's emulator and the StandardFirmata emulator share (open the pty, serve it, stop,
close it; a wake pipe tells the serving thread to stop)."""

from __future__ import annotations

import contextlib
import os
import threading
import time
import tty
from types import TracebackType
from typing import Self

__all__ = ["WAKE_STOP", "PtyDevice"]

#: Written to the wake pipe to stop the serving thread.
WAKE_STOP = b"s"


class PtyDevice:
    """Subclasses serve the pty in :meth:`_serve` (reading ``_master`` and ``_wake_r``) and
    may prepare it in :meth:`_before_serving`; :attr:`port` is the path for the host."""

    #: How the serving thread is named (with the port).
    THREAD_NAME = "emulator"

    def __init__(self) -> None:
        self.port = ""
        self.started_at = 0.0
        self._master = self._slave = self._wake_r = self._wake_w = -1
        self._thread: threading.Thread | None = None

    def _serve(self) -> None:
        raise NotImplementedError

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
        self._thread = threading.Thread(target=self._serve, name=name, daemon=True)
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
