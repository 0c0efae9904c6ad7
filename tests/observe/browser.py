"""Headless Chromium for the replay page's tests: Debian's ``chromium`` driven by Playwright.

Playwright's own browsers are never downloaded (no ``playwright install``): the page is
opened in the system's Chromium (``/usr/bin/chromium``, or ``$SUBSUME_CHROMIUM``), which
``scripts/install-browser.sh`` installs. The flags keep Chromium off the network.

Run as a script it takes the screenshot for ``docs/replay.md``::

    python tests/observe/browser.py PAGE.html docs/images/replay.png --at 89.2
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

#: Chromium's flags: headless, and nothing that phones home (updates, sync, QUIC, ...).
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
INSTALL_HINT = "run scripts/install-browser.sh (Debian: apt-get install chromium)"


def chromium_path() -> str | None:
    """The system Chromium: ``$SUBSUME_CHROMIUM``, ``/usr/bin/chromium`` or on the PATH."""
    env = os.environ.get("SUBSUME_CHROMIUM")
    if env:
        return env if os.access(env, os.X_OK) else None
    for candidate in ("/usr/bin/chromium", "/usr/bin/chromium-browser"):
        if os.access(candidate, os.X_OK):
            return candidate
    return shutil.which("chromium") or shutil.which("chromium-browser")


def unavailable() -> str | None:
    """Why the browser tests cannot run here, or None when they can."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the Python package 'playwright' is not installed (pip install playwright)"
    if chromium_path() is None:
        return f"Chromium is not installed: {INSTALL_HINT}"
    return None


@contextmanager
def chromium(width: int = 1200, height: int = 860) -> Iterator[Any]:
    """A fresh headless Chromium (its own empty profile) as a Playwright browser context."""
    from playwright.sync_api import sync_playwright

    executable = chromium_path()
    if executable is None:
        raise RuntimeError(f"Chromium is not installed: {INSTALL_HINT}")
    with (
        tempfile.TemporaryDirectory(prefix="subsume-chromium-") as profile,
        sync_playwright() as pw,
    ):
        context = pw.chromium.launch_persistent_context(
            profile,
            executable_path=executable,
            headless=True,
            args=list(CHROMIUM_FLAGS),
            viewport={"width": width, "height": height},
            device_scale_factor=1,
            service_workers="block",
        )
        try:
            yield context
        finally:
            context.close()


def open_page(
    context: Any, path: Path, *, errors: list[str] | None = None, clock_paused: bool = False
) -> Any:
    """Open a replay page from its ``file://`` URL and wait until its script is ready.

    Script errors are appended to ``errors`` (from before the page loads). With
    ``clock_paused`` the page's clock (its timers, ``performance.now`` and
    ``requestAnimationFrame``) stands still from before it loads and moves only by
    ``page.clock.run_for(ms)``, one animation frame per 16 ms, however busy the machine.
    """
    page = context.new_page()
    if errors is not None:
        page.on("pageerror", lambda exc: errors.append(str(exc)))
    if clock_paused:
        page.clock.install(time=0)
        page.clock.pause_at(1000)
    page.goto(path.resolve().as_uri())
    # The page's CSP forbids eval, which wait_for_function needs: poll with evaluate.
    for _ in range(200):
        if page.evaluate("() => Boolean(window.subsume && window.subsume.ready)"):
            return page
        page.wait_for_timeout(50)
    raise TimeoutError(f"{path}: the replay page did not start")


CANVAS_SIGNATURE_JS = """(id) => {
  const c = document.getElementById(id);
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  const bg = [d[0], d[1], d[2]];
  let other = 0, hash = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (d[i] !== bg[0] || d[i + 1] !== bg[1] || d[i + 2] !== bg[2]) other++;
    hash = (Math.imul(hash, 31) + d[i] * 65536 + d[i + 1] * 256 + d[i + 2]) | 0;
  }
  return {width: c.width, height: c.height, background: bg, other: other, hash: hash};
}"""


def canvas_signature(page: Any, canvas_id: str = "canvas") -> dict[str, Any]:
    """Pixels of a canvas: how many differ from its corner's colour, and a hash of all."""
    result: dict[str, Any] = page.evaluate(CANVAS_SIGNATURE_JS, canvas_id)
    return result


def screenshot(page_path: Path, out: Path, *, at: float, width: int = 1200) -> None:
    """Save the page at time ``at`` as a small PNG (palette colours) for the docs."""
    from PIL import Image

    with chromium(width=width, height=760) as context:
        page = open_page(context, page_path)
        page.evaluate("(t) => window.subsume.seek(t)", at)
        with tempfile.TemporaryDirectory() as tmp:
            raw = Path(tmp) / "shot.png"
            page.screenshot(path=str(raw), full_page=True)
            image = Image.open(raw).convert("RGB")
            image = image.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
            out.parent.mkdir(parents=True, exist_ok=True)
            image.save(out, optimize=True)


def main() -> None:
    parser = argparse.ArgumentParser(description="screenshot a replay page for the docs")
    parser.add_argument("page", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--at", type=float, default=0.0, help="the time shown, seconds")
    args = parser.parse_args()
    screenshot(args.page, args.out, at=args.at)


if __name__ == "__main__":
    main()
