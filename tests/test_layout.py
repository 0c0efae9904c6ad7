"""The package stays easy to see: no module of subsume/ over 600 lines (CONTRIBUTING.md)."""

from __future__ import annotations

from conftest import REPO

MAX_MODULE_LINES = 600


def test_no_module_is_over_600_lines() -> None:
    long = {
        str(path.relative_to(REPO)): n
        for path in sorted((REPO / "subsume").rglob("*.py"))
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    }
    assert long == {}
