"""The geometry stages (select, pointmaps, align) on one dataset by this checkout and by the code of git revision REV,
one after the other in the same run, each in its own child process and run folder (so neither reuses the other's
cached pointmaps): the seconds of each stage, the pointmap backend's phases, the registered and placed views, the ATE
and the child's peak memory (after pointmaps / after align: the process's maximum resident set), then this checkout's
speed-up per stage (a speed-up must leave the poses as they were).

    flock /tmp/exploregs-bench.lock .venv/bin/python benchmarks/geometry_stages.py DATASET [--against REV]
        [--out /tmp/exploregs_geometry] [--set KEY=VALUE ...]

DATASET: any ``exploregs run`` dataset, e.g. a mission of ``benchmarks/mission.py`` (``/work/cache/missions/
warehouse_s0``) or ``exploregs/data/warehouse_flight``. REV's code runs from a ``git archive`` of it in a temporary
folder, with this checkout's virtual environment (the child runs in that folder with it first on its import path,
so ``server`` and ``shared`` are REV's). ``--set``: RunConfig settings for both (``align.backend=depth``), read as
``benchmarks/end_to_end.py`` reads its own.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import resource
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def child(code: Path, dataset: str, run_dir: Path, changes: dict) -> dict:
    """Select, pointmaps and align of ``dataset`` into ``run_dir`` with the package at ``code``."""
    sys.path.insert(0, str(code))
    from shared.runtime import passive_openmp

    passive_openmp()
    import server
    from server import pipeline
    from server.config import RunConfig
    from shared.config import override

    cfg = override(RunConfig(dataset=dataset, engine="local"), changes)
    run_dir.mkdir(parents=True, exist_ok=True)
    sec = {}
    t = time.perf_counter()
    pipeline.select(cfg, run_dir)
    sec["select"] = time.perf_counter() - t
    t = time.perf_counter()
    pm = pipeline.pointmaps(cfg, run_dir)
    sec["pointmaps"] = time.perf_counter() - t
    peak = {"pointmaps": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20}
    t = time.perf_counter()
    al = pipeline.align(cfg, run_dir)
    sec["align"] = time.perf_counter() - t
    peak["align"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB -> GiB, the process so far
    backends = list(pipeline._BACKENDS.values())
    phases = dict(getattr(backends[0], "seconds", {})) if backends else {}
    return {"code": str(Path(server.__file__).parent.parent), "seconds": sec, "peak_gb": peak,
            "pairs": pm.get("n_pairs"),
            "phases": phases, "n_registered": al.get("n_registered"), "n_placed_by_prior": al.get("n_placed_by_prior"),
            "ate": al.get("ate"), "rre_deg": al.get("rre_deg")}


def archive(rev: str, dest: Path) -> Path:
    """The tree of git revision ``rev`` extracted into ``dest`` (the benchmarks that compare with a revision)."""
    data = subprocess.run(["git", "-C", str(REPO), "archive", rev], capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    return dest


def run_child(code: Path, dataset: str, run_dir: Path, changes: dict) -> dict:
    cmd = [sys.executable, __file__, "--child", str(code), dataset, "--out", str(run_dir), "--changes",
           json.dumps(changes)]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=str(code))
    if out.returncode:
        raise SystemExit(f"{code}: failed\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--against", default=None, metavar="REV", help="the revision compared with (default: none)")
    ap.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "exploregs_geometry")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--child", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--changes", default="{}", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child is not None:
        print(json.dumps(child(a.child, a.dataset, a.out, json.loads(a.changes)), default=float))
        return 0
    sys.path.insert(0, str(REPO / "benchmarks"))
    from end_to_end import _setting

    changes = dict(_setting(kv) for kv in a.set)
    dataset = str(Path(a.dataset).resolve())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        codes = [("this checkout", REPO)]
        if a.against:
            codes.insert(0, (a.against, archive(a.against, Path(tmp) / "rev")))
        for k, (label, code) in enumerate(codes):
            run_dir = a.out / f"run{k}"
            subprocess.run(["rm", "-rf", str(run_dir)], check=True)
            print(f"{label}: select, pointmaps, align of {dataset} ...", file=sys.stderr, flush=True)
            rows.append((label, run_child(code, dataset, run_dir, changes)))
    load = os.getloadavg()[0]
    print(f"\ngeometry stages of {dataset} (load average {load:.1f} at the end)")
    print(f"{'code':18s} {'pairs':>6s} {'select s':>9s} {'pointmaps s':>12s} {'s/pair':>7s} {'align s':>8s} "
          f"{'reg':>5s} {'prior':>5s} {'ATE %':>8s} {'peak GB':>12s}  pointmap phases s")
    for label, r in rows:
        s = r["seconds"]
        ate = "-" if r["ate"] is None else f"{100 * r['ate']:.4f}"
        ph = ", ".join(f"{k} {v:.1f}" for k, v in r["phases"].items())
        pk = f"{r['peak_gb']['pointmaps']:.2f} / {r['peak_gb']['align']:.2f}"
        print(f"{label:18s} {r['pairs'] or 0:6d} {s['select']:9.1f} {s['pointmaps']:12.1f} "
              f"{s['pointmaps'] / max(r['pairs'] or 1, 1):7.3f} {s['align']:8.1f} {r['n_registered']:5d} "
              f"{r['n_placed_by_prior'] or 0:5d} {ate:>8s} {pk:>12s}  {ph}")
    if len(rows) == 2:
        (_, old), (_, new) = rows
        ratio = ", ".join(f"{k} {old['seconds'][k] / max(new['seconds'][k], 1e-9):.2f}x"
                          for k in ("pointmaps", "align"))
        same = old["n_registered"] == new["n_registered"] and old["n_placed_by_prior"] == new["n_placed_by_prior"]
        d_ate = None if old["ate"] is None or new["ate"] is None else abs(old["ate"] - new["ate"])
        print(f"speed-up of this checkout against {a.against}: {ratio}; the same views posed: {same}; "
              f"ATE difference {'-' if d_ate is None else f'{100 * d_ate:.5f} %'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
