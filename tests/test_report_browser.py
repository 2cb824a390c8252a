"""The HTML report renders in real headless Chromium: every image decodes, every table is present."""

from __future__ import annotations

import re
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh

from shapeclone.population import DNA
from shapeclone.report import compare, write_report
from shapeclone.shape import Shape

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--mute-audio",
]
WINDOW = (1280, 2400)


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name) or (f"/usr/bin/{name}" if Path(f"/usr/bin/{name}").exists() else None)
        if path:
            return path
    pytest.skip("chromium is not installed (apt-get install chromium)")


def run_chromium(args: list[str], profile: Path, timeout: float = 90) -> subprocess.CompletedProcess:
    cmd = [chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    rng = np.random.default_rng(3)

    def table(n, shift):
        d = np.exp(rng.uniform(0.0, np.log(3.0), n))
        ar = rng.normal(1.5 + shift, 0.2, n)
        return DNA(
            {
                "equivalent_diameter": d,
                "aspect_ratio": ar,
                "flatness": 1 - 0.3 * ar + rng.normal(0, 0.05, n),
                "roundness": rng.uniform(0.2, 0.8, n),
            },
            {"equivalent_diameter": "L"},
        )

    comp = compare(table(120, 0.0), table(100, 0.05), n_boot=100, rng=rng)
    shapes = [Shape(mesh=trimesh.creation.icosphere(1)), Shape(mesh=trimesh.creation.box((1.5, 1.0, 0.6)))]
    return write_report(comp, tmp_path_factory.mktemp("browser_report"), shapes, shapes[::-1], seed=1)


def test_every_image_decodes_and_every_table_is_in_the_rendered_dom(report, tmp_path):
    proc = run_chromium(["--virtual-time-budget=10000", "--dump-dom", report.as_uri()], tmp_path / "profile")
    assert proc.returncode == 0, proc.stderr[-2000:]
    dom = proc.stdout
    check = re.search(r'<p id="image-check"([^>]*)>', dom)
    assert check, "the report's image-check element is missing from the rendered DOM"
    attrs = dict(re.findall(r'data-(\w+)="(\d*)"', check.group(1)))
    html_text = report.read_text()
    n_images = html_text.count("<img ")
    n_tables = html_text.count('class="report-table"')
    assert attrs["images"] == str(n_images) and n_images >= 8  # the load handler ran over every <img>
    assert attrs["broken"] == "0"
    assert attrs["tables"] == str(n_tables)
    for tid in re.findall(r'<table id="([^"]+)"', html_text):
        assert f'id="{tid}"' in dom


def test_screenshot_renders_a_full_page(report, tmp_path):
    shot = tmp_path / "report.png"
    proc = run_chromium(
        [f"--screenshot={shot}", f"--window-size={WINDOW[0]},{WINDOW[1]}", "--virtual-time-budget=10000", report.as_uri()],
        tmp_path / "profile",
    )
    assert proc.returncode == 0 and shot.exists(), proc.stderr[-2000:]
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", data[16:24]) == WINDOW
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)[..., :3]
    # a rendered page has text and figures: many distinct colours and a non-white share well above zero
    assert len(np.unique((pixels * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 200
    assert (pixels.mean(axis=2) < 0.9).mean() > 0.02
