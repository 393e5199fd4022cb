"""Screenshots of exported pages with headless Chromium (for tests and the README).

Chromium is found on PATH (``chromium``, ``chromium-browser``, ``google-chrome``) or
through ``$ROTRI_CHROMIUM``. The flags are those that render WebGL in a container
without a GPU (SwiftShader) and without network access or a user profile.
"""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from rotri_exec.exceptions import RotriError

log = logging.getLogger(__name__)

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


class BrowserError(RotriError):
    """Chromium is missing or did not produce a screenshot."""


def find_chromium() -> str | None:
    """Path of a Chromium executable, or None."""
    env = os.environ.get("ROTRI_CHROMIUM")
    if env:
        return env if Path(env).is_file() and os.access(env, os.X_OK) else None
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(html: str | Path, png: str | Path, size: tuple[int, int] = (1280, 800),
               budget_ms: int = 5000, timeout_s: float = 120.0) -> Path:
    """Render ``html`` in headless Chromium and write a PNG screenshot of ``size`` (w, h) px.

    Raises:
        BrowserError: no Chromium, or it failed / wrote no image.
    """
    exe = find_chromium()
    if exe is None:
        raise BrowserError("no Chromium found (install Debian's `chromium` or set $ROTRI_CHROMIUM)")
    html, png = Path(html).resolve(), Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    if png.exists():
        png.unlink()
    with tempfile.TemporaryDirectory(prefix="rotri-chromium-") as profile:
        cmd = [exe, "--headless", "--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               "--no-first-run", "--hide-scrollbars", f"--user-data-dir={profile}",
               f"--virtual-time-budget={int(budget_ms)}", f"--screenshot={png}",
               f"--window-size={int(size[0])},{int(size[1])}", html.as_uri()]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired as exc:
            raise BrowserError(f"chromium did not finish in {timeout_s} s") from exc
    if not png.is_file():
        raise BrowserError(f"chromium wrote no screenshot (exit {proc.returncode}): {proc.stderr[-800:]}")
    log.info("screenshot %s (%s)", png, exe)
    return png
