"""The page's what-if: the last seconds of the run again, with the edited robot file, and
the diff.

A simulated run is a pure function of its robot file, arena and seed, so the run so far
can be made again; what cannot be done is to take it up from its middle. So both runs
start from the beginning with the run's seed and arena, as the run started (its first
config, and every hot reload it took replayed at the iteration it took it), and at
``T - N`` (``T``: the run's time now, ``N``: the seconds asked for) both hand over through
the hot reload's own hand-over (:func:`subsume.core.reload.apply_reload`): the "now" run to
the config it was running then, the "edited" run to the edited file; both go on to ``T``.
Before ``T - N`` the two are the same run, byte for byte; from there the only difference
is the file (a reload starts the wires' holds afresh, in both runs alike), and only that
stretch is compared, with ``subsume diff``'s words (:mod:`subsume.observe.diff`): where
the two first part ways, who had control how often, what the mission scored by ``T``. The
run's own reloads after ``T - N`` are replayed in the "now" run only: the edited file is
the one the edited run runs from there. When ``N`` covers the whole run so far, the edited
run is the edited file from the start, with no hand-over.

Both are ordinary :class:`~subsume.core.session.Session` runs, as fast as they can, in a
thread of the server; one what-if at a time.
"""

from __future__ import annotations

import tempfile
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from subsume.observe.trace_data import TraceData
    from subsume.schema.robot import RobotConfig

__all__ = ["MAX_WHATIF_S", "WhatIf", "what_if"]

#: The longest stretch a what-if compares, simulated seconds. Both runs go from the start
#: to now whatever it is (robot4: about a second of wall time per 300 simulated seconds).
MAX_WHATIF_S = 300.0
#: Times are sums of float periods: a reload this close to the hand-over is at it.
_EPS_S = 1e-9
_busy = threading.Lock()


@dataclass(frozen=True)
class WhatIf:
    """The stretch ``from_s`` to ``to_s`` of two runs compared: ``text`` as ``subsume
    diff`` prints it; ``replayed``: when the run's own hot reloads were replayed."""

    from_s: float
    to_s: float
    identical: bool
    text: str
    diff: dict[str, Any]
    replayed: tuple[float, ...] = ()
    #: The first instant of the stretch at which the "now" run's winner or its wiring's
    #: note (``arb``: held, committed, inhibited) is not the live run's (None: it is the run
    #: as it ran, or the live run was not given).
    departs_s: float | None = None

    @property
    def seconds(self) -> float:
        return self.to_s - self.from_s

    @property
    def window_text(self) -> str:
        """The stretch compared, as the page says it."""
        return f"the last {self.seconds:.1f} s: {self.from_s:.1f}\u2013{self.to_s:.1f} s"

    def to_json(self) -> dict[str, Any]:
        return {
            "seconds": self.seconds,
            "from_s": self.from_s,
            "to_s": self.to_s,
            "window": self.window_text,
            "replayed": list(self.replayed),
            "departs_s": self.departs_s,
            "identical": self.identical,
            "text": self.text,
            "diff": self.diff,
        }


def what_if(
    start: RobotConfig,
    edited: RobotConfig,
    *,
    seed: int,
    now_s: float,
    seconds: float,
    reloads: Sequence[tuple[float, RobotConfig]] = (),
    options: Mapping[str, Any] | None = None,
    backend: str | None = None,
    robot_file: str | Path | None = None,
    keep: str | Path | None = None,
    seen: Sequence[tuple[float, str | None, Any]] = (),
) -> WhatIf | None:
    """The last ``seconds`` (at most :data:`MAX_WHATIF_S`) up to ``now_s`` of a run that
    started as ``start`` with ``seed`` and took ``reloads`` (``(time, config)``, in time
    order), run again as it ran and with ``edited`` from ``now_s - seconds``; their diff
    over that stretch. None when another what-if is running. ``robot_file``: where the
    configs' relative paths (the arena) are taken from; ``keep``: a folder to leave the
    two runs' traces in (``now.jsonl``, ``edited.jsonl``); ``seen``: the live run's
    ``(time, winner, arb note)`` of its iterations, to say whether the "now" run is the run as it
    ran (:attr:`WhatIf.departs_s`). Raises ValueError for an edit a
    running robot cannot take (the body, the sensors: see
    :func:`subsume.core.reload.reload_problems`)."""
    from subsume.core.session import Session
    from subsume.observe.diff import diff_traces, format_diff
    from subsume.observe.trace_data import load_trace

    if not _busy.acquire(blocking=False):
        return None
    try:
        to_s = max(now_s, 0.0)
        from_s = max(to_s - min(max(seconds, 0.1), MAX_WHATIF_S), 0.0)
        before = [(t, c) for t, c in reloads if t < from_s - _EPS_S]
        after = [(t, c) for t, c in reloads if from_s - _EPS_S <= t <= to_s + _EPS_S]
        if from_s > _EPS_S:
            then = before[-1][1] if before else start
            runs = {
                "now": (start, [*before, (from_s, then), *after]),
                "edited": (start, [*before, (from_s, edited)]),
            }
        else:  # the whole run so far: the edited file from the start
            runs = {"now": (start, after), "edited": (edited, [])}
        opts = {k: v for k, v in (options or {}).items() if v is not None}
        with tempfile.TemporaryDirectory(prefix="subsume-whatif-") as tmp:
            folder = Path(tmp if keep is None else keep)
            paths = []
            for name, (config, handovers) in runs.items():
                path = folder / f"{name}.jsonl"
                Session(
                    config,
                    backend=backend,
                    seed=seed,
                    options=opts,
                    trace=path,
                    duration_s=to_s,
                    robot_file=robot_file,
                    reloads=handovers,
                ).run_sync()
                paths.append(path)
            window = (from_s, to_s)
            now = load_trace(paths[0], window=window)
            diff = diff_traces(now, load_trace(paths[1], window=window))
            text = format_diff(diff, labels=("now", "edited"))
            departs = _departs(now, seen, window)
            if departs is not None:
                text += (
                    f"\nnote: the run as it ran, rerun, is not the run the page showed from"
                    f" {departs:.2f} s on (its hand-over at {from_s:.2f} s started the wires'"
                    " holds and commitments afresh, as every hot reload does)"
                )
            # The temporary paths mean nothing to the reader: name the runs instead.
            text = text.replace(str(paths[0]), "the robot as it runs").replace(
                str(paths[1]), "the edited file"
            )
            data = diff.to_json()
            data["a"], data["b"] = "now", "edited"
            replayed = tuple(t for t, _ in [*before, *after])
            return WhatIf(from_s, to_s, diff.identical, text, data, replayed, departs)
    finally:
        _busy.release()


def _departs(
    now: TraceData, seen: Sequence[tuple[float, str | None, Any]], window: tuple[float, float]
) -> float | None:
    """The first time in ``window`` at which ``now``'s winner or note is not ``seen``'s."""
    # The trace keeps times to 5 decimals: match the iterations to 4.
    rerun = {
        round(float(t), 4): (w, r.get("arb"))
        for t, w, r in zip(now.t, now.winners, now.records, strict=True)
    }
    for t, winner, note in seen:
        if window[0] - 1e-6 <= t <= window[1] + 1e-6:
            got = rerun.get(round(t, 4))
            if got is not None and got != (winner, note):
                return t
    return None
