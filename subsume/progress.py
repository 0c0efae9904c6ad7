"""One progress bar for every command: a run, a batch, an animation.

On a terminal it redraws one line of stderr a few times a second; anywhere else (a pipe, a
file, a test's captured stream) it writes nothing, so output stays clean for tools.

>>> import io
>>> bar = ProgressBar(4, "episodes", stream=io.StringIO())  # not a terminal: silent
>>> bar.update(2)
>>> bar.close()
>>> bar.stream.getvalue()
''
"""

from __future__ import annotations

import sys
import time
from typing import IO

__all__ = ["ProgressBar"]

_WIDTH = 30


class ProgressBar:
    """``label [#####     ] 37/120 episodes  12.3/s  ETA 7 s  note``.

    ``total`` and ``done`` are counts (episodes, frames) or seconds (a run's clock).
    """

    def __init__(
        self,
        total: float,
        unit: str,
        *,
        label: str = "",
        stream: IO[str] | None = None,
        rate: bool = True,
        min_interval_s: float = 0.1,
    ) -> None:
        self.total = total
        self.unit = unit
        self.label = f"{label} " if label else ""
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.enabled = bool(isatty()) if callable(isatty) else False
        self.show_rate = rate
        self.min_interval_s = min_interval_s
        self._t0 = time.monotonic()
        self._last = -float("inf")
        self._width = 0

    def update(self, done: float, note: str = "", *, force: bool = False) -> None:
        """Show ``done`` of ``total`` (at most every ``min_interval_s``, and always at the end)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last < self.min_interval_s and done < self.total:
            return
        self._last = now
        frac = min(done / self.total, 1.0) if self.total > 0 else 1.0
        bar = "#" * int(frac * _WIDTH)
        text = f"\r{self.label}[{bar:<{_WIDTH}}] {_number(done)}/{_number(self.total)} {self.unit}"
        elapsed = now - self._t0
        if self.show_rate and elapsed > 0 and done > 0:
            rate = done / elapsed
            text += f"  {rate:.1f}/s"
            if done < self.total:
                text += f"  ETA {_duration((self.total - done) / rate)}"
        if note:
            text += f"  {note}"
        self._width = max(self._width, len(text))
        self.stream.write(text.ljust(self._width))
        self.stream.flush()

    def close(self) -> None:
        """Erase the line (what the command prints next starts at its beginning)."""
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()


def _number(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:.1f}"


def _duration(seconds: float) -> str:
    """``7 s``, ``3 min 20 s``, ``2 h 05 min``."""
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"
