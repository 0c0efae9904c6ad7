"""No module of subsume touches asyncio's private attributes, the virtual clock included.

A release of CPython may rename or drop any of them, and a simulated run must not depend on
which: the clock is built on asyncio's public extension points only.
"""

from __future__ import annotations

import ast
import asyncio
import re

from conftest import REPO


def _asyncio_private_names() -> frozenset[str]:
    """Every ``_name`` (not dunder) of asyncio's loop, handle, future and task objects."""
    loop = asyncio.SelectorEventLoop()
    try:
        handle = loop.call_soon(lambda: None)
        timer = loop.call_later(1.0, lambda: None)
        future = loop.create_future()

        async def idle() -> None:
            pass

        task = loop.create_task(idle())
        objects: list[object] = [loop, handle, timer, future, task, loop._selector]  # type: ignore[attr-defined]
        names = {n for obj in objects for n in dir(obj)}
        names.update(n for obj in objects for n in getattr(obj, "__dict__", {}))
        loop.run_until_complete(task)
        handle.cancel()
        timer.cancel()
    finally:
        loop.close()
    return frozenset(n for n in names if n.startswith("_") and not n.startswith("__"))


PRIVATE = _asyncio_private_names()


def _own_attributes(tree: ast.AST) -> set[str]:
    """Names a module defines itself (methods, ``self.x = ...``), whatever asyncio's are."""
    own = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            own.add(node.name)
        elif (
            isinstance(node, ast.Attribute)
            and isinstance(node.ctx, ast.Store)
            and isinstance(node.value, ast.Name)
            and node.value.id == "self"
        ):
            own.add(node.attr)
    return own


def private_uses(source: str) -> list[tuple[int, str]]:
    """``(line, name)`` of every access to one of asyncio's private attributes."""
    tree = ast.parse(source)
    own = _own_attributes(tree)
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute) or node.attr not in PRIVATE:
            continue
        if node.attr in own:
            continue  # e.g. ``self._loop`` set by the module itself
        found.append((node.lineno, node.attr))
    return sorted(found)


def test_the_checker_finds_private_uses() -> None:
    snippet = (
        "class L(asyncio.SelectorEventLoop):\n"
        "    def f(self, h):\n"
        "        return self._ready, self._scheduled[0]._when, h._run()\n"
        "    def g(self):\n"
        "        self._loop = None\n"
        "        return self._loop, self._result()\n"
        "    def _result(self):\n"
        "        pass\n"
    )
    assert private_uses(snippet) == [(3, "_ready"), (3, "_run"), (3, "_scheduled"), (3, "_when")]
    assert {"_ready", "_scheduled", "_selector", "_when", "_run"} <= PRIVATE


def test_no_module_uses_asyncio_private_attributes() -> None:
    offenders = []
    for path in sorted((REPO / "subsume").rglob("*.py")):
        rel = path.relative_to(REPO)
        for line, name in private_uses(path.read_text(encoding="utf-8")):
            offenders.append(f"{rel}:{line}: {name}")
    assert offenders == [], "asyncio internals used:\n" + "\n".join(offenders)


def test_not_even_by_name_the_loop_internals_the_clock_once_read() -> None:
    # The AST check above forgives a name a module sets on ``self`` itself; this one does not.
    internals = re.compile(
        r"\._(ready|scheduled|selector|process_events|timer_cancelled_count|run_once)\b"
    )
    hits = [
        f"{path.relative_to(REPO)}:{n}: {line.strip()}"
        for path in sorted((REPO / "subsume").rglob("*.py"))
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if internals.search(line)
    ]
    assert hits == []
    assert not (REPO / "subsume" / "asyncio_internals.py").exists()


def test_the_virtual_clock_stays_one_module_of_at_most_250_lines() -> None:
    # The redesign's bound (docs/architecture.md): virtual time on public asyncio, small
    # enough to read in one sitting, as trio's MockClock is.
    lines = (REPO / "subsume" / "core" / "vtime.py").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 250
