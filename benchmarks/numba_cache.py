"""The CPU rasterizer's first render in a fresh process: with numba's on-disk cache empty (a fresh checkout
before ``make setup``: every kernel compiles) and with it filled (after ``make setup`` or any earlier run: the
kernels load). Both in one run, side by side, each in its own subprocess with its own ``NUMBA_CACHE_DIR``.

    flock /tmp/exploregs-bench.lock .venv/bin/python benchmarks/numba_cache.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CHILD = "from server.splat.cpu import warm_up; print(warm_up())"


def first_render(cache_dir: str) -> float:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, cwd=REPO, capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="exploregs-numba-") as d:
        cold = first_render(d)
        warm = first_render(d)
        warm2 = first_render(d)
    print(f"first forward+backward, float32: empty cache {cold:.2f} s (compiles), filled cache {warm:.2f} s and "
          f"{warm2:.2f} s (loads): {cold / min(warm, warm2):.1f}x")


if __name__ == "__main__":
    main()
