"""The HTML replay of `scooter-drake simulate --replay` renders the scene in a real browser.

Headless Chromium (Debian package ``chromium``; ``.ci/run`` installs it when apt-get is there)
opens the replay and takes a screenshot; the scene must be drawn: the dark scooter (tyres, deck)
and the blue lumped rider must be on the canvas, and the picture must differ from an empty
Meshcat page. WebGL: with ``--disable-gpu`` Chromium falls back to its software rasteriser
(SwiftShader) by itself here; ``--use-gl=swiftshader`` gives a blank page with Chromium 156,
``--enable-unsafe-swiftshader`` changes nothing, so neither is passed.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium not installed (apt-get install chromium)"
)

SHORT_MANEUVER = textwrap.dedent(
    """\
    maneuver: {standstill_s: 0.2, throttle_ramp_s: 0.5, acceleration_s: 1.0, braking_s: 1.0}
    """
)


def screenshot(html: Path, png: Path) -> np.ndarray:
    """Render ``html`` in headless Chromium (800 x 600) and return the RGB image as uint8.

    A Chromium that hangs (seen once in a fresh-clone CI run: no output after 120 s, and its
    profile still being written when the test removed it) is killed with its child processes
    and started once more with a fresh profile; a second hang fails the test."""
    for _ in range(2):
        result = _render(html, png)
        if result is not None:
            break
    assert result is not None, "chromium hung twice (120 s each)"
    assert result.returncode == 0 and png.is_file(), (
        f"chromium failed ({result.returncode}): {result.stderr[-2000:]}"
    )
    from PIL import Image

    with Image.open(png) as image:
        return np.asarray(image.convert("RGB"), dtype=np.uint8)


def _render(html: Path, png: Path):
    """One headless Chromium run (its CompletedProcess), or None when it hung."""
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile:
        command = [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={profile}",
            f"--screenshot={png}",
            "--window-size=800,600",
            "--virtual-time-budget=8000",
            html.resolve().as_uri(),
        ]
        process = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True,
        )  # fmt: skip
        try:
            stdout, stderr = process.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
            return None
    return subprocess.CompletedProcess(command, process.returncode, stdout, stderr)


@pytest.fixture(scope="module")
def replay(tmp_path_factory) -> Path:
    """A replay written by the command-line interface, a short lumped-rider maneuver."""
    folder = tmp_path_factory.mktemp("replay")
    config = folder / "short.yaml"
    config.write_text(SHORT_MANEUVER)
    html = folder / "out.html"
    code = "import sys; from scooter_drake.cli import main; sys.exit(main())"
    args = ["simulate", "--config", str(config), "--out", str(folder / "run.csv")]
    result = subprocess.run(
        [sys.executable, "-c", code, *args, "--replay", str(html)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=folder,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert html.is_file()
    return html


def test_replay_renders_the_scooter_and_rider(replay, tmp_path):
    from pydrake.geometry import StartMeshcat

    image = screenshot(replay, tmp_path / "replay.png")
    empty_html = tmp_path / "empty.html"
    empty_html.write_text(StartMeshcat().StaticHtml())
    empty = screenshot(empty_html, tmp_path / "empty.png")

    assert image.shape == (600, 800, 3)
    r, g, b = (image[..., i].astype(int) for i in range(3))
    # Not blank: many colours, and the scene differs from the empty page over a real area.
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 500
    changed = np.abs(image.astype(int) - empty.astype(int)).sum(axis=2) > 60
    assert changed.mean() > 0.01, f"only {changed.mean():.2%} of the pixels differ from empty"
    # The scooter's tyres and deck are near-black; the background and grid are light grey (the
    # top 30 rows hold Meshcat's black "Open Controls" bar, left out).
    dark = ((r < 50) & (g < 50) & (b < 50))[30:]
    assert dark.sum() > 1500, f"{dark.sum()} dark pixels: the scooter is not drawn"
    assert (empty[30:].max(axis=2) < 50).sum() < 100
    # The lumped rider is a blue ellipsoid (diffuse 0.2 0.4 0.8).
    blue = (b > 120) & (b > r + 60) & (b > g + 30)
    assert blue.sum() > 1500, f"{blue.sum()} blue pixels: the rider is not drawn"
