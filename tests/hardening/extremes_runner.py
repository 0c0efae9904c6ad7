"""Runs ``subsume run`` on each case of a JSON file, one JSON line of outcome per case.

Used by ``test_config_extremes.py`` in a child process: a case that aborts the interpreter
(chipmunk's assertions end the process) then costs only the child, and the parent knows
which case it was (the first without an outcome line).

    python extremes_runner.py CASES.json FIRST
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
from pathlib import Path


def main() -> None:
    from subsume.cli import main as subsume

    cases = json.loads(Path(sys.argv[1]).read_text(encoding="utf-8"))
    first = int(sys.argv[2])
    for i in range(first, len(cases)):
        print(json.dumps({"case": i, "started": True}), flush=True)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = subsume(cases[i])
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
        print(json.dumps({"case": i, "code": code, "err": err.getvalue()[-2000:]}), flush=True)


if __name__ == "__main__":
    main()
