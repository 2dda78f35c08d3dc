"""Headless Chromium from Debian's package, driven by Playwright: one launch recipe for the tests and the
viewer benchmark (Playwright's own browser builds cannot be fetched here)."""

from __future__ import annotations

from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--ignore-gpu-blocklist", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run", "--disable-background-timer-throttling",
        "--disable-renderer-backgrounding"]


def chromium_missing() -> str | None:
    """Why the browser cannot run here (None when it can)."""
    if not Path(CHROMIUM).is_file():
        return f"{CHROMIUM} not found (Debian: apt-get install chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "Playwright for Python is not installed (pip install playwright)"
    return None


def launch_chromium(pw):  # noqa: ANN001, ANN201 - Playwright's own types
    """Launch Debian's Chromium headless with software WebGL (SwiftShader)."""
    return pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
