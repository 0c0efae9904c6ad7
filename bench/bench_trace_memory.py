"""The memory and time of reading a big trace: ``explain`` (summary and ``--at``), ``plot``
and ``view`` on a generated trace of a given size.

The trace is robot4 in ``sims/arena.yaml`` for 60 simulated seconds (seed 0), its
iterations and events repeated, with ``k`` and ``t`` running on, until the file has the
size asked (default 500 MB); the ``end`` record counts them all. Each command runs in a
child process; its peak resident set is the child's own ``ru_maxrss`` (``os.wait4``).
Goals: ``explain`` under 1.5 GB on a 500 MB trace, every view within 3x the trace's size.

    python bench/bench_trace_memory.py [--mb 500] [--keep PATH] [--only explain,plot]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
ROBOT4 = REPO / "robots" / "robot4.yaml"
ARENA = REPO / "sims" / "arena.yaml"
SUBSUME = [sys.executable, "-m", "subsume.cli"]
VIEWS = ("explain", "explain-at", "plot", "view")


def _line(rec: dict[str, Any]) -> str:
    return json.dumps(rec, separators=(",", ":"), sort_keys=True) + "\n"


def generate(path: Path, megabytes: float) -> tuple[int, float]:
    """Write a trace of about ``megabytes`` MB; returns its iterations and duration (s)."""
    with tempfile.TemporaryDirectory() as tmp:
        seed_trace = Path(tmp) / "seed.jsonl"
        run = ["run", str(ROBOT4), "--arena", str(ARENA), "--duration", "60"]
        subprocess.run(
            [*SUBSUME, *run, "--trace", str(seed_trace)],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        lines = seed_trace.read_text().splitlines(keepends=True)
    header, body, end = lines[0], [json.loads(x) for x in lines[1:-1]], json.loads(lines[-1])
    its = [r for r in body if r["type"] == "it"]
    span_k = its[-1]["k"]
    span_t = span_k / 20.0  # robot4's control period is 1/20 s
    target = megabytes * 1e6
    size = len(header)
    rounds = 0
    with path.open("w") as f:
        f.write(header)
        while size < target:
            chunk = []
            for rec in body:
                shifted = dict(rec)
                shifted["t"] = round(rec["t"] + rounds * span_t, 6)
                if rec["type"] == "it":
                    shifted["k"] = rec["k"] + rounds * span_k
                chunk.append(_line(shifted))
            text = "".join(chunk)
            f.write(text)
            size += len(text)
            rounds += 1
        end["iterations"] = rounds * span_k
        end["sim_time_s"] = rounds * span_t
        f.write(_line(end))
    return rounds * span_k, rounds * span_t


def measure(args: list[str]) -> tuple[float, int, int]:
    """Run ``subsume ARGS``: wall seconds, peak resident set (bytes), exit status."""
    start = time.perf_counter()
    proc = subprocess.Popen([*SUBSUME, *args], stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return time.perf_counter() - start, usage.ru_maxrss * 1024, proc.returncode


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=float, default=500.0, help="trace size, MB (default 500)")
    parser.add_argument("--keep", type=Path, help="write the trace here and keep it")
    parser.add_argument("--only", default=",".join(VIEWS), help="comma-separated views")
    opts = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        trace = opts.keep or Path(tmp) / "big.jsonl"
        if not trace.exists():
            start = time.perf_counter()
            iterations, duration = generate(trace, opts.mb)
            print(
                f"generated {trace}: {iterations:,} iterations, {duration:,.0f} s,"
                f" in {time.perf_counter() - start:.0f} s"
            )
        size = trace.stat().st_size
        print(f"trace: {size / 1e6:.0f} MB")
        out = Path(tmp)
        commands = {
            "explain": ["explain", str(trace)],
            "explain-at": ["explain", str(trace), "--at", "1000"],
            "plot": ["plot", str(trace), "-o", str(out / "p.png")],
            "view": ["view", str(trace), "-o", str(out / "v.html")],
        }
        results: dict[str, dict[str, float]] = {}
        for name in opts.only.split(","):
            wall, rss, code = measure(commands[name])
            results[name] = {"wall_s": round(wall, 2), "peak_rss_mb": round(rss / 1e6, 1)}
            goal = "met" if rss < 3 * size else "NOT met"
            print(
                f"{name:>10}: {wall:6.1f} s, peak RSS {rss / 1e6:7.1f} MB"
                f" = {rss / size:.2f}x the trace (goal < 3x: {goal}), exit {code}"
            )
        print(json.dumps({"trace_mb": round(size / 1e6, 1), **results}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
