"""Open a plan page in headless Chromium with the network blocked (Playwright driving Debian's
chromium): how the viewer's test and `demo-planner view --check` see the page.

Every request that is not the file itself (file:) or embedded (data:, blob:) is aborted and
counted, so a page that needs the network shows it as blocked requests, not as a silent fetch.
"""

from __future__ import annotations

import shutil
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

CHROMIUM_NAMES = ("chromium", "chromium-browser")
# Debian's /usr/bin/chromium is a shell wrapper for desktop sessions (its /etc/chromium.d snippets
# print shell errors when headless); the binary behind it is started directly when present.
DEBIAN_CHROMIUM = Path("/usr/lib/chromium/chromium")
# WebGL without a GPU: ANGLE on SwiftShader, the software renderer Chromium ships.
CHROMIUM_ARGS = ("--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist")
VIEWPORT = {"width": 1200, "height": 800}
READY_TIMEOUT_MS = 30_000


class BrowserUnavailable(RuntimeError):
    """No chromium on PATH, or Playwright is not installed."""


def find_chromium() -> str:
    if DEBIAN_CHROMIUM.is_file():
        return str(DEBIAN_CHROMIUM)
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    raise BrowserUnavailable("no chromium on PATH (Debian: apt-get install chromium; "
                             "tools/ensure_system_deps.sh installs it)")


@dataclass
class OfflinePage:
    """A Playwright page whose network is blocked; what it tried and what failed."""

    page: object
    blocked: list[str] = field(default_factory=list)    # requests that would have left the file
    failed: list[str] = field(default_factory=list)     # requests that failed (blocked ones included)
    errors: list[str] = field(default_factory=list)     # uncaught JavaScript errors

    def open(self, html_file: str | Path, fragment: str = "") -> float:
        """Load the page (with `#fragment`), wait until it has drawn; returns the seconds it took."""
        url = Path(html_file).resolve().as_uri() + (f"#{fragment}" if fragment else "")
        started = time.perf_counter()
        self.page.goto(url)
        self.page.wait_for_function("document.body.dataset.ready === 'true'", timeout=READY_TIMEOUT_MS)
        self.rendered()
        return time.perf_counter() - started

    def rendered(self) -> None:
        self.page.evaluate("window.planView.rendered()")

    def show(self, fragment: str) -> None:
        """Jump to a time the way a link does: set the URL fragment, wait for the frame."""
        self.page.evaluate(f"window.location.hash = {fragment!r}")
        self.page.wait_for_function("f => window.location.hash === '#' + f", arg=fragment)
        self.rendered()

    def screenshot(self) -> bytes:
        return self.page.screenshot()


@contextmanager
def offline_browser():
    """Yields an OfflinePage in a fresh headless Chromium; closes it afterwards."""
    executable = find_chromium()
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        raise BrowserUnavailable(f"playwright is not installed ({exc})") from None
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=executable, args=list(CHROMIUM_ARGS))
        try:
            page = browser.new_page(viewport=VIEWPORT)
            view = OfflinePage(page)

            def route(r) -> None:
                if r.request.url.startswith(("file:", "data:", "blob:")):
                    r.continue_()
                else:
                    view.blocked.append(r.request.url)
                    r.abort()

            page.route("**/*", route)
            page.on("requestfailed", lambda r: view.failed.append(r.url))
            page.on("pageerror", lambda e: view.errors.append(str(e)))
            yield view
        finally:
            browser.close()
