"""Mutation testing: how many small faults planted in the core do its tests catch?

Cosmic Ray (``cosmic-ray``, in the ``dev`` extra) makes the mutants: its session database
(``WorkDB``) is initialised with every mutant of the ``--paths`` modules, a seeded random
``--sample`` of them is kept and the rest are marked skipped, the way Cosmic Ray's own
filters do it. Each kept mutant is applied and tested with Cosmic Ray's ``mutate_and_test``.

To keep 300 mutants within minutes on two cores, each mutant runs only the tests that
execute its line: one unmutated run of ``--tests`` under ``coverage``, a context per test,
maps every line of the mutated modules to the test ids that reach it (fastest first, with
``-x``, so a killed mutant stops at its first failure). A mutant whose line no test reaches
while running (a ``def`` line, a default value, a module constant: run at import) gets every
test that reaches its module; one in a module no test reaches gets all of ``--tests``. Each
of the ``--jobs`` workers has a copy of the repository of its own, so mutants never see each
other. A mutant that makes its tests run past the per-mutant timeout counts as killed (and
is counted again under ``timeouts``).

Prints the survivors (module:line, operator, the changed line) and ends with a JSON line:
``mutants``, ``killed``, ``survived``, ``timeouts``, ``errors``, ``kill_rate``, ``goal``,
``met``, ``seconds``.

    python bench/bench_mutation.py [--paths subsume/core] [--sample 300] [--seed 1]
        [--tests tests/core] [--jobs N] [--json FILE] [--strict]
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import random
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import attrs
import coverage
from cosmic_ray.commands.init import init as cr_init
from cosmic_ray.mutating import mutate_and_test
from cosmic_ray.work_db import WorkDB, use_db
from cosmic_ray.work_item import TestOutcome, WorkerOutcome, WorkItem, WorkResult

REPO = Path(__file__).resolve().parent.parent
GOAL = 0.85
DEFAULT_PATHS = ["subsume/core"]
PYTEST_FLAGS = ["-x", "-q", "-p", "no:cacheprovider"]
#: Not copied into the workers: large, or written by the tools themselves.
IGNORE = shutil.ignore_patterns(
    ".git", ".venv", "__pycache__", ".mypy_cache", ".ruff_cache", ".pytest_cache", "*.egg-info"
)

#: A pytest plugin for the mapping run: one coverage context per test id, and each test's
#: duration, so a mutant's tests can be ordered fastest first. Coverage starts when the
#: plugin is imported, before any conftest imports the modules under test.
COVER_PLUGIN = """
from __future__ import annotations
import json, os, time
import coverage
_cov = coverage.Coverage(
    data_file=os.environ["MUTCOV_DATA"], include=json.loads(os.environ["MUTCOV_FILES"])
)
_cov.start()
_cov.switch_context("import")
_durations: dict[str, float] = {}

import pytest

@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _cov.switch_context(item.nodeid)
    t0 = time.perf_counter()
    yield
    _durations[item.nodeid] = time.perf_counter() - t0
    _cov.switch_context("import")

def pytest_unconfigure(config):
    _cov.stop()
    _cov.save()
    with open(os.environ["MUTCOV_DURATIONS"], "w") as f:
        json.dump(_durations, f)
"""


def module_files(paths: Sequence[str]) -> list[Path]:
    """The ``.py`` files named, or under the directories named, relative to the repository."""
    files: list[Path] = []
    for p in paths:
        full = (REPO / p).resolve()
        if full.is_dir():
            files += sorted(full.rglob("*.py"))
        elif full.is_file() and full.suffix == ".py":
            files.append(full)
        else:
            print(f"bench_mutation: {p}: no such module or package", file=sys.stderr)
            sys.exit(2)
    return [f.relative_to(REPO) for f in files]


def make_worker(root: Path, n: int) -> Path:
    dest = root / f"w{n}"
    shutil.copytree(REPO, dest, ignore=IGNORE, symlinks=True)
    return dest


def pytest_command(worker: Path, args: Iterable[str]) -> str:
    """A shell line running pytest in ``worker`` on its own copy of the package."""
    inner = " ".join(
        shlex.quote(a) for a in [sys.executable, "-m", "pytest", *PYTEST_FLAGS, "--", *args]
    )
    return f"sh -c {shlex.quote(f'cd {shlex.quote(str(worker))} && PYTHONPATH=. exec {inner}')}"


class TestMap:
    """Which tests reach which line, from one covered run of the unmutated tests."""

    def __init__(self, worker: Path, modules: list[Path], tests: list[str], tmp: Path) -> None:
        plugin_dir = tmp / "plugin"
        plugin_dir.mkdir()
        (plugin_dir / "mutcov.py").write_text(COVER_PLUGIN)
        env = dict(os.environ)
        env.update(
            PYTHONPATH=f"{worker}{os.pathsep}{plugin_dir}",
            PYTHONDONTWRITEBYTECODE="1",
            MUTCOV_DATA=str(tmp / "coverage.db"),
            MUTCOV_DURATIONS=str(tmp / "durations.json"),
            MUTCOV_FILES=json.dumps([str(worker / m) for m in modules]),
        )
        t0 = time.perf_counter()
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "pytest",
                "-q",
                "-p",
                "no:cacheprovider",
                "-p",
                "mutcov",
                *tests,
            ],
            cwd=worker,
            env=env,
            capture_output=True,
            text=True,
        )
        self.seconds = time.perf_counter() - t0
        if proc.returncode != 0:
            sys.exit(
                f"bench_mutation: the unmutated tests fail (exit {proc.returncode}); "
                f"fix them first:\n{proc.stdout[-3000:]}{proc.stderr[-2000:]}"
            )
        self.tests = tests
        self.durations: dict[str, float] = json.loads((tmp / "durations.json").read_text())
        data = coverage.CoverageData(basename=str(tmp / "coverage.db"))
        data.read()
        self.by_line: dict[Path, dict[int, set[str]]] = {}
        self.by_module: dict[Path, set[str]] = {}
        for m in modules:
            lines = data.contexts_by_lineno(str(worker / m))
            per_line = {ln: {c for c in ctxs if c and c != "import"} for ln, ctxs in lines.items()}
            self.by_line[m] = per_line
            self.by_module[m] = set().union(*per_line.values()) if per_line else set()

    def select(self, module: Path, first: int, last: int) -> tuple[list[str], str]:
        """Test ids for a mutant on lines ``first``..``last``, fastest first, and how chosen."""
        per_line = self.by_line.get(module, {})
        ids: set[str] = set()
        for ln in range(first, last + 1):
            ids |= per_line.get(ln, set())
        how = "line"
        if not ids:
            ids, how = self.by_module.get(module, set()), "module"
        if not ids:
            return list(self.tests), "all"
        return sorted(ids, key=lambda i: (self.durations.get(i, 0.0), i)), how

    def cost(self, ids: Sequence[str]) -> float:
        return sum(self.durations.get(i, 1.0) for i in ids)


Span = tuple[tuple[int, int], tuple[int, int]]


def annotation_spans(path: Path) -> list[Span]:
    """Where a function's annotations are, in a module that never evaluates them.

    Under ``from __future__ import annotations`` a parameter's or return annotation is a
    string nobody reads at run time, and a local variable's annotation is never evaluated
    anyway: a mutant inside one is equivalent. Class-level annotations are kept, since
    pydantic and dataclasses read them.
    """
    tree = ast.parse(path.read_text())
    lazy = any(
        isinstance(n, ast.ImportFrom)
        and n.module == "__future__"
        and any(a.name == "annotations" for a in n.names)
        for n in tree.body
    )
    spans: list[Span] = []

    def add(node: ast.expr | None) -> None:
        if node is not None and node.end_lineno is not None and node.end_col_offset is not None:
            spans.append(((node.lineno, node.col_offset), (node.end_lineno, node.end_col_offset)))

    for fn in ast.walk(tree):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for sub in ast.walk(fn):
            if isinstance(sub, ast.AnnAssign):
                add(sub.annotation)
        if lazy:
            a = fn.args
            for arg in [*a.posonlyargs, *a.args, *a.kwonlyargs, a.vararg, a.kwarg]:
                if arg is not None:
                    add(arg.annotation)
            add(fn.returns)
    return spans


def in_annotation(item: WorkItem, spans: dict[Path, list[Span]]) -> bool:
    spec = item.mutations[0]
    return any(
        lo <= spec.start_pos and spec.end_pos <= hi for lo, hi in spans.get(spec.module_path, [])
    )


def sample_session(
    db: WorkDB, size: int, seed: int, spans: dict[Path, list[Span]]
) -> tuple[list[WorkItem], int]:
    """Keep a seeded random ``size`` of the session's mutants; mark the others skipped.

    Mutants inside annotations (:func:`annotation_spans`) are marked skipped first, as
    equivalent; the sample is drawn from the rest. Returns the sample and how many were
    set aside as equivalent.

    Cosmic Ray names work items by random UUIDs, so the draw is made from the items in a
    stable order (module, operator, occurrence): the same seed and sources, the same sample.
    """
    items = sorted(
        db.work_items,
        key=lambda w: (
            str(w.mutations[0].module_path.relative_to(REPO)),
            w.mutations[0].operator_name,
            w.mutations[0].occurrence,
        ),
    )
    equivalent = {w.job_id for w in items if in_annotation(w, spans)}
    candidates = [w for w in items if w.job_id not in equivalent]
    kept = candidates if size >= len(candidates) else random.Random(seed).sample(candidates, size)
    kept_ids = {w.job_id for w in kept}
    skipped = [w.job_id for w in items if w.job_id not in kept_ids]
    if skipped:
        db.set_multiple_results(skipped, WorkResult(worker_outcome=WorkerOutcome.SKIPPED))
    return kept, len(equivalent)


def last_line(output: str) -> str:
    lines = [ln.strip() for ln in output.splitlines() if ln.strip()]
    return lines[-1] if lines else ""


def changed_line(diff: str) -> str:
    added = [
        ln[1:].strip()
        for ln in diff.splitlines()
        if ln.startswith("+") and not ln.startswith("+++")
    ]
    return added[0] if added else "(line removed)"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--paths", nargs="+", default=DEFAULT_PATHS, help="packages or module files to mutate"
    )
    ap.add_argument(
        "--sample",
        type=int,
        default=300,
        help="mutants to run, a seeded random sample (default 300)",
    )
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--tests", nargs="+", default=["tests/core"], help="the pytest selection mutants may run"
    )
    ap.add_argument(
        "--jobs",
        type=int,
        default=len(os.sched_getaffinity(0)),
        help="parallel workers (default: cores available)",
    )
    ap.add_argument(
        "--timeout-factor",
        type=float,
        default=4.0,
        help="per-mutant timeout: this x the tests' unmutated time, + 30 s",
    )
    ap.add_argument("--json", metavar="FILE", help="also write every mutant's result to FILE")
    ap.add_argument("--strict", action="store_true", help="exit 1 when the goal is not met")
    args = ap.parse_args(argv)

    started = time.perf_counter()
    if args.paths == DEFAULT_PATHS and not (REPO / DEFAULT_PATHS[0]).exists():
        # `make bench` runs every bench; before the core package exists there is nothing
        # to mutate, which is not a failure of the tests.
        print(f"{DEFAULT_PATHS[0]} does not exist yet: nothing to mutate (name --paths)")
        print(json.dumps({"bench": "mutation", "paths": args.paths, "mutants": 0, "met": None}))
        return 0
    modules = module_files(args.paths)
    with tempfile.TemporaryDirectory(prefix="subsume-mutation-") as tmp_s:
        tmp = Path(tmp_s)
        workers = [make_worker(tmp, n) for n in range(max(1, args.jobs))]
        print(f"mapping lines to tests: {' '.join(args.tests)} under coverage ...", flush=True)
        tmap = TestMap(workers[0], modules, args.tests, tmp)
        startup = 3.0  # pytest's start-up and collection, on top of the tests' own time
        print(f"  {len(tmap.durations)} tests, {tmap.seconds:.1f} s", flush=True)

        with use_db(str(tmp / "session.sqlite"), WorkDB.Mode.create) as db:
            cr_init([REPO / m for m in modules], db, {})
            total = db.num_work_items
            spans = {REPO / m: annotation_spans(REPO / m) for m in modules}
            kept, equivalent = sample_session(db, args.sample, args.seed, spans)
            print(
                f"{total} mutants in {len(modules)} modules, {equivalent} in annotations "
                f"(equivalent, set aside); running {len(kept)} "
                f"(seed {args.seed}) with {len(workers)} workers",
                flush=True,
            )
            free = list(workers)
            lock = threading.Lock()

            def run(item: WorkItem) -> tuple[WorkItem, WorkResult, str, float]:
                spec = item.mutations[0]
                rel = spec.module_path.relative_to(REPO)
                with lock:
                    worker = free.pop()
                try:
                    ids, how = tmap.select(rel, spec.start_pos[0], spec.end_pos[0])
                    timeout = args.timeout_factor * (tmap.cost(ids) + startup) + 30.0
                    local = attrs.evolve(spec, module_path=worker / rel)
                    t0 = time.perf_counter()
                    result = mutate_and_test([local], pytest_command(worker, ids), timeout)
                    return item, result, how, time.perf_counter() - t0
                finally:
                    with lock:
                        free.append(worker)

            records: list[dict[str, Any]] = []
            with ThreadPoolExecutor(max_workers=len(workers)) as pool:
                futures = [pool.submit(run, w) for w in kept]
                for done, fut in enumerate(as_completed(futures), 1):
                    item, result, how, secs = fut.result()
                    db.set_result(item.job_id, result)
                    spec = item.mutations[0]
                    if result.worker_outcome == WorkerOutcome.NO_TEST:
                        outcome = "no-mutation"
                    elif result.worker_outcome != WorkerOutcome.NORMAL:
                        outcome = "error"
                    elif result.test_outcome == TestOutcome.SURVIVED:
                        outcome = "survived"
                    elif result.output == "timeout":
                        outcome = "timeout"
                    else:
                        outcome = "killed"
                    records.append(
                        {
                            "module": str(spec.module_path.relative_to(REPO)),
                            "line": spec.start_pos[0],
                            "operator": spec.operator_name.removeprefix("core/"),
                            "occurrence": spec.occurrence,
                            "outcome": outcome,
                            "tests": how,
                            "seconds": round(secs, 2),
                            "change": changed_line(result.diff or ""),
                            # pytest's last line (e.g. "1 failed, 4 passed in 3.1s"), to
                            # check a kill came from a failing test, not a broken command.
                            "output": (result.output or "")[-2000:]
                            if outcome == "error"
                            else last_line(result.output or ""),
                        }
                    )
                    if done % 10 == 0 or done == len(futures):
                        print(
                            f"  {done}/{len(futures)} done, {time.perf_counter() - started:.0f} s",
                            flush=True,
                        )

    records.sort(key=lambda r: (r["module"], r["line"], r["operator"], r["occurrence"]))
    count = {
        k: sum(r["outcome"] == k for r in records)
        for k in ("killed", "timeout", "survived", "error", "no-mutation")
    }
    mutants = len(records) - count["no-mutation"]
    caught = count["killed"] + count["timeout"]
    rate = caught / mutants if mutants else 0.0
    survivors = [r for r in records if r["outcome"] in ("survived", "error")]
    print()
    print(f"survivors ({len(survivors)}):")
    width = max((len(f"{r['module']}:{r['line']}") for r in survivors), default=10)
    for r in survivors:
        where = f"{r['module']}:{r['line']}"
        tag = " [error]" if r["outcome"] == "error" else ""
        print(f"  {where:<{width}}  {r['operator']:<34} {r['change']}{tag}")
    seconds = time.perf_counter() - started
    summary = {
        "bench": "mutation",
        "paths": args.paths,
        "tests": args.tests,
        "seed": args.seed,
        "population": total,
        "equivalent_annotations": equivalent,
        "mutants": mutants,
        "killed": caught,
        "survived": count["survived"],
        "timeouts": count["timeout"],
        "errors": count["error"],
        "kill_rate": round(rate, 4),
        "goal": GOAL,
        "met": rate >= GOAL,
        "jobs": len(workers),
        "seconds": round(seconds, 1),
    }
    print()
    verdict = "met" if rate >= GOAL else "not met"
    print(f"killed {caught}/{mutants} = {rate:.1%} (goal {GOAL:.0%}: {verdict})")
    print(f"time: {seconds / 60:.1f} min with {len(workers)} workers")
    if args.json:
        Path(args.json).write_text(
            json.dumps({"summary": summary, "mutants": records}, indent=1) + "\n"
        )
    print(json.dumps(summary))
    return 1 if args.strict and rate < GOAL else 0


if __name__ == "__main__":
    sys.exit(main())
