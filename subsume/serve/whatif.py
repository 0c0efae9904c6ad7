"""The page's what-if: the run so far again, with the edited robot file, and the diff.

A simulated run cannot be taken up from the middle, so both runs start from the beginning:
the robot as it runs now and the edited file, with the run's seed and arena, for the
seconds the run has gone (at most ``seconds``). The diff is ``subsume diff``'s
(:mod:`subsume.observe.diff`): where the two first part ways, who had control how often,
what the mission scored. Both are ordinary :class:`~subsume.core.session.Session` runs, as
fast as they can, in a thread of the server; one what-if at a time.
"""

from __future__ import annotations

import tempfile
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from subsume.schema.robot import RobotConfig

__all__ = ["MAX_WHATIF_S", "WhatIf", "what_if"]

#: The longest span a what-if reruns, simulated seconds (two runs of robot4: about a
#: second of wall time each on a laptop).
MAX_WHATIF_S = 300.0
_busy = threading.Lock()


@dataclass(frozen=True)
class WhatIf:
    """Two runs of ``seconds`` compared: ``text`` as ``subsume diff`` prints it."""

    seconds: float
    identical: bool
    text: str
    diff: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        return {
            "seconds": self.seconds,
            "identical": self.identical,
            "text": self.text,
            "diff": self.diff,
        }


def what_if(
    running: RobotConfig,
    edited: RobotConfig,
    *,
    seed: int,
    seconds: float,
    options: Mapping[str, Any] | None = None,
    backend: str | None = None,
    robot_file: str | Path | None = None,
) -> WhatIf | None:
    """Run ``running`` and ``edited`` for ``seconds`` each with ``seed``; their diff. None
    when another what-if is running. ``robot_file``: where the configs' relative paths
    (the arena) are taken from."""
    from subsume.core.session import Session
    from subsume.observe.diff import diff_traces, format_diff
    from subsume.observe.trace_data import load_trace

    if not _busy.acquire(blocking=False):
        return None
    try:
        seconds = min(max(seconds, 0.1), MAX_WHATIF_S)
        opts = {k: v for k, v in (options or {}).items() if v is not None}
        with tempfile.TemporaryDirectory(prefix="subsume-whatif-") as tmp:
            paths = []
            for name, config in (("now", running), ("edited", edited)):
                path = Path(tmp) / f"{name}.jsonl"
                Session(
                    config,
                    backend=backend,
                    seed=seed,
                    options=opts,
                    trace=path,
                    duration_s=seconds,
                    robot_file=robot_file,
                ).run_sync()
                paths.append(path)
            diff = diff_traces(load_trace(paths[0]), load_trace(paths[1]))
            text = format_diff(diff, labels=("now", "edited"))
            # The temporary paths mean nothing to the reader: name the runs instead.
            text = text.replace(str(paths[0]), "the robot as it runs").replace(
                str(paths[1]), "the edited file"
            )
            data = diff.to_json()
            data["a"], data["b"] = "now", "edited"
            return WhatIf(seconds, diff.identical, text, data)
    finally:
        _busy.release()
