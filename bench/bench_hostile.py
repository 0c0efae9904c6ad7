"""Hostile inputs: the cost of refusing an alias bomb, and the exit after a signal when a
behaviour ignores cancellation.

* **alias bomb**: ``subsume check`` on a 380-byte file of 7 levels of 10 aliases (10 million
  values expanded), in a child process: wall time and peak resident set (``ru_maxrss`` of
  the child), against ``subsume check robots/robot4.yaml`` measured the same way (the ratio
  is what the bomb costs over a normal check; before the linear loader it took more than
  120 s and 3 GB).
* **signal exit**: ``subsume run`` of robot4 with one more behaviour that swallows every
  ``CancelledError``, ``--realtime`` and fast, sent SIGTERM once it has written a few trace
  lines: wall seconds from the signal to the exit (goal: under 1 s), against the same run
  without that behaviour.

    python bench/bench_hostile.py [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ROBOT4 = REPO / "robots" / "robot4.yaml"
BOMB = "\n".join(
    ["a0: &a0 [" + ", ".join(["x"] * 10) + "]"]
    + [f"a{n}: &a{n} [" + ", ".join([f"*a{n - 1}"] * 10) + "]" for n in range(1, 7)]
    + ["robot: bomb", ""]
)
DEAF = """
import asyncio
from subsume.core.behaviour import Behaviour


class Deaf(Behaviour):
    async def run(self):
        while True:
            try:
                await asyncio.sleep(0.05)
            except asyncio.CancelledError:
                pass
"""


_CHECK = """
import resource, sys
from subsume.cli import main
code = main(["check", sys.argv[1]])
print("RSS", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "CODE", code)
"""


def check_cost(path: Path) -> tuple[float, float, int]:
    """Wall seconds, peak RSS (MiB) and exit status of ``subsume check PATH`` in a child."""
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", _CHECK, str(path)],
        capture_output=True,
        text=True,
        cwd=REPO,
        check=True,
    )
    wall = time.perf_counter() - t0
    words = done.stdout.split()
    return wall, int(words[words.index("RSS") + 1]) / 1024.0, int(words[words.index("CODE") + 1])


def signal_exit(robot: Path, folder: Path, *extra: str) -> float:
    trace = folder / "t.jsonl"
    trace.unlink(missing_ok=True)
    env = {**os.environ, "PYTHONPATH": str(folder)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "subsume.cli", "run", str(robot), "--trace", str(trace), *extra],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=REPO,
        env=env,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if trace.exists() and trace.read_bytes().count(b"\n") >= 3:
            break
        time.sleep(0.02)
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        bomb = folder / "bomb.yaml"
        bomb.write_text(BOMB)
        ref_wall, ref_rss, ref_code = check_cost(ROBOT4)
        wall, rss, code = check_cost(bomb)
        print(f"alias bomb ({len(BOMB.encode())} bytes): check exit {code}")
        print(
            f"  wall {wall:.2f} s, robot4.yaml {ref_wall:.2f} s (exit {ref_code}):"
            f" ratio {wall / ref_wall:.2f}"
        )
        print(f"  peak RSS {rss:.0f} MiB, robot4.yaml {ref_rss:.0f} MiB: ratio {rss / ref_rss:.2f}")

        (folder / "deafmod.py").write_text(DEAF)
        text = ROBOT4.read_text().replace("../sims/arena.yaml", str(REPO / "sims" / "arena.yaml"))
        plain = folder / "plain.yaml"
        plain.write_text(text)
        deaf = folder / "deaf.yaml"
        deaf.write_text(
            text.replace(
                "behaviours:\n",
                "behaviours:\n  - {name: deaf, type: 'deafmod:Deaf', priority: 5}\n",
                1,
            )
        )
        summary: dict[str, float] = {
            "bomb_wall_s": round(wall, 3),
            "bomb_wall_ratio": round(wall / ref_wall, 3),
            "bomb_rss_mib": round(rss, 1),
            "bomb_rss_ratio": round(rss / ref_rss, 3),
        }
        for label, extra in (
            ("--realtime", ("--realtime", "--duration", "60")),
            ("fast", ("--duration", "1e5")),
        ):
            base = [signal_exit(plain, folder, *extra) for _ in range(args.repeat)]
            hostile = [signal_exit(deaf, folder, *extra) for _ in range(args.repeat)]
            b, h = statistics.median(base), statistics.median(hostile)
            print(
                f"SIGTERM to exit, {label}: median {h:.3f} s (max {max(hostile):.3f} s) with a"
                f" behaviour that ignores cancellation, {b:.3f} s without: ratio {h / b:.1f}"
            )
            key = label.strip("-")
            summary[f"sigterm_exit_{key}_s"] = round(h, 3)
            summary[f"sigterm_exit_{key}_ratio"] = round(h / b, 3)
        print(json.dumps(summary, sort_keys=True))


if __name__ == "__main__":
    main()
