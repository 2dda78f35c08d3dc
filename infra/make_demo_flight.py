"""Make the built-in demo dataset ``exploregs/data/warehouse_flight`` from a simulated flight.

    .venv/bin/python infra/make_demo_flight.py [--max-time 20] [--frame-period 0.5] [--seed 0]
        [--out exploregs/data/warehouse_flight]

Runs ``exploregs simulate`` in the vendored AWS small warehouse (MIT-0), then shrinks the mission for shipping:
RGB as JPEG (quality 92), depth kept as 16-bit PNG in millimetres, ``transforms.json``, ``ground_truth.json`` and
``pairs.json`` rewritten to the new file names. Everything else (poses, the onboard selector's keyframes and pairs,
mission.json, config.json, map.png) is the simulator's own output. Deterministic for a seed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--max-time", type=float, default=20.0, help="simulated flight seconds")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frame-period", type=float, default=0.5, help="simulated seconds between frames")
    ap.add_argument("--quality", type=int, default=92, help="JPEG quality")
    ap.add_argument("--out", type=Path, default=REPO / "exploregs" / "data" / "warehouse_flight")
    a = ap.parse_args(argv)
    import cv2

    with tempfile.TemporaryDirectory(prefix="exploregs-demo-") as tmp:
        sim = Path(tmp) / "sim"
        subprocess.run([sys.executable, "-m", "exploregs", "simulate", "--world", "warehouse", "--out", str(sim),
                        "--max-time", str(a.max_time), "--seed", str(a.seed), "--frame-period", str(a.frame_period),
                        "--quiet"], check=True)
        if a.out.exists():
            shutil.rmtree(a.out)
        (a.out / "images").mkdir(parents=True)
        (a.out / "depth").mkdir()
        rename = {}
        tf = json.loads((sim / "transforms.json").read_text())
        for fr in tf["frames"]:
            src = Path(fr["file_path"])
            dst = src.with_suffix(".jpg")
            img = cv2.imread(str(sim / src), cv2.IMREAD_COLOR)
            if img is None:
                raise SystemExit(f"cannot read {sim / src}")
            cv2.imwrite(str(a.out / dst), img, [cv2.IMWRITE_JPEG_QUALITY, a.quality])
            shutil.copy2(sim / fr["depth_file_path"], a.out / fr["depth_file_path"])
            rename[str(src)] = str(dst)
            fr["file_path"] = str(dst)
        tf["world"] = "warehouse (vendored AWS small warehouse, MIT-0)"
        (a.out / "transforms.json").write_text(json.dumps(tf, indent=1))
        gt = json.loads((sim / "ground_truth.json").read_text())
        for fr in gt["frames"]:
            fr["file_path"] = rename[fr["file_path"]]
        (a.out / "ground_truth.json").write_text(json.dumps(gt, indent=1))
        ps = json.loads((sim / "pairs.json").read_text())
        ps["keyframes"] = [rename[k] for k in ps["keyframes"]]
        (a.out / "pairs.json").write_text(json.dumps(ps, indent=1))
        mission = json.loads((sim / "mission.json").read_text())
        mission["world"] = tf["world"]
        (a.out / "mission.json").write_text(json.dumps(mission, indent=1))
        shutil.copy2(sim / "map.png", a.out / "map.png")
        shutil.copy2(sim / "config.json", a.out / "config.json")
    n = len(tf["frames"])
    (a.out / "README.md").write_text(f"""# warehouse_flight: the built-in demo mission

A {a.max_time:g} s autonomous flight in the AWS RoboMaker small warehouse (MIT-0; models vendored in
`edge/data/warehouse`), made by `.venv/bin/python infra/make_demo_flight.py --max-time {a.max_time:g}
--frame-period {a.frame_period:g} --seed {a.seed}`: `exploregs simulate` (ray-cast RGB-D camera, MAVLink
vehicle on loopback, frontier planner, the onboard Match Selector), then RGB re-encoded as JPEG q{a.quality} for size.

- {n} frames, 320x240, pinhole fx = fy = 160 (no distortion), `transforms.json` in the nerfstudio convention
  (camera-to-world, OpenGL axes), poses = the vehicle's estimated odometry (drift and noise of
  `edge.sim.vehicle.OdometryConfig`); `ground_truth.json`: the true poses, read only by evaluation;
- `depth/*.png`: 16-bit, millimetres (`depth_unit_scale_factor` 0.001), 0 = no return (beyond 8 m);
- `pairs.json`: the keyframes and pairs the onboard selector emitted during the flight;
- `mission.json`, `map.png`: the flight's own record (coverage, path, replanning times); `config.json`: its
  settings (`exploregs simulate --config config.json` flies it again).

Licence: MIT-0, like the world it was rendered from.
""")
    print(f"wrote {a.out}: {n} frames, {len(ps['keyframes'])} keyframes, {len(ps['pairs'])} pairs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
