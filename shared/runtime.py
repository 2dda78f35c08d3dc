"""Process-wide runtime settings that must be made before torch or numba load their OpenMP runtime."""

from __future__ import annotations

import os


def passive_openmp() -> None:
    """Let idle OpenMP threads sleep instead of spin (``OMP_WAIT_POLICY=PASSIVE``) unless the user chose a policy.

    torch and the numba rasterizer each keep an OpenMP pool; with the default spinning policy on 2 cores the idle
    pool's threads starve the busy one. Measured on fox training (same run, load ~3): 0.57 it/s spinning,
    6.6 it/s passive. Call it before torch is imported (the CLI, the test suite and the benchmarks do).

    numba's threading layer is set to ``omp`` unless chosen (the one measured fastest here; its default probe tries
    TBB first and warns on every run where the installed TBB is too old)."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")
