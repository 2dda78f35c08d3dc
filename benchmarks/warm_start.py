"""The in-flight model's warm start against training from the cloud, on a recorded mission, in one process.

A mission is cut at a fraction of its frames (``--at``, the drone "in flight" there): the chain runs on that part
(pairs, pointmaps, alignment) and the in-flight model trains ``--in-flight`` steps on it, as the streaming server
does (:func:`server.pipeline.train_in_flight`); then the chain runs on the whole mission in the same run folder and
trains three ways: from the in-flight model (the warm start: the schedule continued, at least
``train.warm_min_fraction`` of the steps), from the cloud with every step, and from the cloud with only as many steps
as the warm start had after landing. Prints held-out PSNR/SSIM and training seconds for each.

    flock /tmp/exploregs-bench.lock .venv/bin/python benchmarks/warm_start.py [--mission DIR] [--at 0.6]
        [--in-flight 200] [--iterations 400]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def cut_mission(src: Path, dst: Path, n: int) -> None:
    """``dst``: the first ``n`` frames of mission ``src`` (transforms, onboard pairs, ground truth), images linked."""
    from shared.pairs import PairSet

    dst.mkdir(parents=True)
    for sub in ("images", "depth"):
        if (src / sub).is_dir():
            (dst / sub).symlink_to((src / sub).resolve())
    tf = json.loads((src / "transforms.json").read_text())
    tf["frames"] = tf["frames"][:n]
    (dst / "transforms.json").write_text(json.dumps(tf))
    names = [f["file_path"] for f in tf["frames"]]
    if (src / "ground_truth.json").is_file():
        gt = json.loads((src / "ground_truth.json").read_text())
        keep = set(names)
        gt["frames"] = [f for f in gt["frames"] if f.get("file_path") in keep] if isinstance(gt["frames"], list) \
            else {k: v for k, v in gt["frames"].items() if k in keep}
        (dst / "ground_truth.json").write_text(json.dumps(gt))
    if (src / "pairs.json").is_file():
        PairSet.load(src / "pairs.json").without(set(PairSet.load(src / "pairs.json").keyframes) - set(names)).save(
            dst / "pairs.json")


def main() -> int:
    from server import pipeline
    from server.config import MISSION_RUN_DEFAULTS, RunConfig
    from shared.config import override

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=REPO / "exploregs" / "data" / "warehouse_flight")
    ap.add_argument("--at", type=float, default=0.6, help="fraction of the frames flown when the model trains")
    ap.add_argument("--in-flight", type=int, default=200, help="training steps in flight")
    ap.add_argument("--iterations", type=int, default=400, help="train.iterations")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="exploregs-warm-"))
    n_all = len(json.loads((a.mission / "transforms.json").read_text())["frames"])
    n_cut = int(round(a.at * n_all))
    cut_mission(a.mission, tmp / "partial", n_cut)
    base = override(RunConfig(engine="local"), {**MISSION_RUN_DEFAULTS, "train.iterations": a.iterations})
    run = tmp / "run"
    part = override(base, {"dataset": str(tmp / "partial")})
    for st in pipeline.STAGES[:3]:
        st.run(part, run, **({"selector": None} if st.name == "select" else {}))
    t = time.perf_counter()
    done, _ = pipeline.train_in_flight(part, run, a.in_flight)
    t_flight = time.perf_counter() - t
    full = override(base, {"dataset": str(a.mission)})
    for st in pipeline.STAGES[:3]:
        st.run(full, run, **({"selector": None} if st.name == "select" else {}))
    rows = []
    warm_after = None
    for name, cfg in (("warm start", full), ("from the cloud", override(full, {"train.warm_start": False})),
                      ("from the cloud, as many steps as the warm start after landing", None)):
        if cfg is None:
            cfg = override(full, {"train.warm_start": False, "train.iterations": warm_after})
        t = time.perf_counter()
        tr = pipeline.train(cfg, run)
        secs = time.perf_counter() - t
        if name == "warm start":
            warm_after = tr["iterations"]
        ev = pipeline.evaluate(cfg, run)
        rows.append((name, tr["iterations"], secs, ev["psnr"], ev["ssim"], tr.get("warm_start")))
        shutil.copy(pipeline.trained_path(run), tmp / f"trained-{len(rows)}.pkl")
    print(f"mission {a.mission}: {n_cut} of {n_all} frames in flight, {done['iterations']} steps on {done['views']} "
          f"views there ({t_flight:.1f} s)")
    print("| training | steps after landing | train s | PSNR dB | SSIM |")
    print("|---|---|---|---|---|")
    for name, it, secs, p, s, _w in rows:
        print(f"| {name} | {it} | {secs:.1f} | {p:.2f} | {s:.3f} |")
    print(f"warm start: {rows[0][5]}")
    print(f"outputs: {tmp}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
