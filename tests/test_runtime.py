"""Process-wide import order: pycolmap after the system zlib (see shared/__init__.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytest.importorskip("pycolmap")


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_png_writing_survives_pycolmap_after_shared(tmp_path):
    r = _run("import shared, pycolmap, numpy as np\nfrom shared.images import save_image\n"
             f"save_image({str(tmp_path / 'a.png')!r}, np.zeros((4, 4, 3), np.float32))\nprint('ok')")
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-500:]
    assert (tmp_path / "a.png").stat().st_size > 0


def test_pycolmap_imported_first_is_warned():
    r = _run("import warnings\nwarnings.simplefilter('always')\nimport pycolmap, shared")
    assert "pycolmap was imported before exploregs" in r.stderr, r.stderr[-500:]
