"""After-landing latency of the distributed system against the batch run, on the same mission in one run.

Streaming: a router, a server and ``exploregs edge --replay MISSION`` (at the recorded frame rate, so the server
works while the drone "flies") as processes on loopback; this script watches the wire and takes the time from
the drone's last keyframe to the trained splat arriving back (and to the summary). Batch: ``exploregs run
MISSION`` on the same folder with the same options, its total. Target (issue 10): latency <= 0.5x the batch
total, held-out PSNR no more than 0.2 dB below the batch run's.

    flock /tmp/exploregs-bench.lock .venv/bin/python benchmarks/streaming.py [--mission DIR] [--speed 1]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from shared.procs import free_port, start_exploregs, stop, wait_line  # noqa: E402


def streaming(mission: Path, tmp: Path, opts: list[str], speed: float) -> dict:
    from shared import wire
    from shared.transport import open_session

    tmp.mkdir(parents=True, exist_ok=True)
    ep = f"tcp/127.0.0.1:{free_port()}"
    router = start_exploregs(["router", "--listen", ep], tmp / "router.log")
    procs = [router]
    try:
        wait_line(tmp / "router.log", "router ready", router, 120)
        server = start_exploregs(["server", "--connect", ep, "--store", str(tmp / "store"), "--log",
                                  str(tmp / "server.log"), *opts], tmp / "server.out")
        procs.append(server)
        wait_line(tmp / "server.out", "server ready", server, 120)
        wait_line(tmp / "server.log", "Prefect API up", server, 180)  # as on a ground station that has been up a while
        times: dict[str, float] = {}
        lock = threading.Lock()

        def seen(sample) -> None:
            k = wire.parse_key(str(sample.key_expr))
            with lock:
                times["keyframe" if k.topic == "keyframe" else k.topic] = time.time()

        s = open_session("client", [ep])
        subs = [s.declare_subscriber(wire.key_expr("bench", "drone1", "*", t, "*" if t == "keyframe" else None,
                                                   pattern=True), seen)
                for t in ("keyframe", "result/splat", "result/summary")]
        t0 = time.time()
        edge = start_exploregs(["edge", "--connect", ep, "--fleet", "bench", "--drone", "drone1", "--mission", "m1",
                                "--replay", str(mission), "--speed", str(speed), "--out", str(tmp / "edge"),
                                "--quiet", "--timeout", "1200"], tmp / "edge.log")
        rc = edge.wait(timeout=1800)
        for sub in subs:
            sub.undeclare()
        s.close()
        if rc != 0:
            raise SystemExit(f"edge exited {rc}; see {tmp / 'edge.log'}")
        summary = json.loads((tmp / "edge" / "summary.json").read_text())
        return {"flight_s": times["keyframe"] - t0, "splat_after_last_keyframe_s": times["result/splat"] -
                times["keyframe"], "summary_after_last_keyframe_s": times["result/summary"] - times["keyframe"],
                "psnr": summary.get("psnr"), "seconds": summary.get("seconds"), "n_views": summary.get("n_views"),
                "warm_start": summary.get("warm_start")}
    finally:
        for p in reversed(procs):
            stop(p)


def batch(mission: Path, tmp: Path, opts: list[str]) -> dict:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "exploregs", "run", str(mission), "--out", str(tmp / "batch"), *opts],
                       cwd=REPO, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"exploregs run failed:\n{r.stderr[-3000:]}")
    s = json.loads((tmp / "batch" / "summary.json").read_text())
    return {"wall_s": wall, "total_s": s["seconds"]["total"], "psnr": s["psnr"], "seconds": s["seconds"],
            "n_views": s["n_views"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=REPO / "exploregs" / "data" / "warehouse_flight")
    ap.add_argument("--speed", type=float, default=1.0, help="replay speed (1: the recorded frame rate)")
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--keep", type=Path, default=None, help="keep the outputs here")
    ap.add_argument("--ablate", action="store_true",
                    help="also stream with no training in flight (`exploregs server --train-steps 0`), in the same run")
    a = ap.parse_args()
    tmp = a.keep or Path(tempfile.mkdtemp(prefix="exploregs-streaming-"))
    tmp.mkdir(parents=True, exist_ok=True)
    # one set of flags: `exploregs server` takes every RunConfig setting as `exploregs run` does
    common = ["--align.poses", "prior"] + (["--train.iterations", str(a.iterations)] if a.iterations else [])
    b = batch(a.mission, tmp, common)
    st = streaming(a.mission, tmp / "streaming", common, a.speed)
    st0 = streaming(a.mission, tmp / "streaming-no-train", [*common, "--train-steps", "0"], a.speed) if a.ablate \
        else None
    ratio = st["splat_after_last_keyframe_s"] / b["wall_s"]
    dpsnr = st["psnr"] - b["psnr"]
    print(f"mission {a.mission} ({b['n_views']} views), 2-core CPU, same run")
    print("| | seconds | PSNR dB |")
    print("|---|---|---|")
    print(f"| batch `exploregs run` (wall, Prefect start-up included) | {b['wall_s']:.1f} | {b['psnr']:.2f} |")
    print(f"| streaming: last keyframe -> splat at the edge | {st['splat_after_last_keyframe_s']:.1f} | "
          f"{st['psnr']:.2f} |")
    print(f"| streaming: last keyframe -> summary at the edge | {st['summary_after_last_keyframe_s']:.1f} | |")
    if st0:
        print(f"| streaming, no training in flight (`--train-steps 0`): last keyframe -> splat | "
              f"{st0['splat_after_last_keyframe_s']:.1f} ({st0['splat_after_last_keyframe_s'] / b['wall_s']:.2f}x) | "
              f"{st0['psnr']:.2f} |")
    print(f"in-flight training: {st.get('warm_start')}")
    print(f"latency / batch = {ratio:.2f}x (target <= 0.5x: {'met' if ratio <= 0.5 else 'NOT met'}); "
          f"PSNR streaming - batch = {dpsnr:+.2f} dB (target >= -0.2: {'met' if dpsnr >= -0.2 else 'NOT met'})")
    print(f"batch stages s: {b['seconds']}")
    print(f"streaming stages after landing s: {st['seconds']}")
    (tmp / "streaming.json").write_text(json.dumps({"batch": b, "streaming": st, "ratio": ratio,
                                                    "dpsnr": dpsnr, "streaming_no_train": st0}, indent=1))
    print(f"outputs: {tmp}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
