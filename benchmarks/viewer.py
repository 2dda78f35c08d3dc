"""Which browser splat viewer: load time to the first frame and frame rate, side by side in one headless Chromium.

The candidates are fetched from the npm registry into a temporary folder (``npm pack``; only the chosen one is
vendored in ``exploregs/view/static/vendor``): gsplat.js, @mkkellogg/gaussian-splats-3d (+ three) and
@sparkjsdev/spark (+ three). Each gets the same page: an 800x600 canvas, a 60-degree vertical field of view, the
camera orbiting the splat's centre about the cameras' up axis. "first frame" is the time from navigation start
(library download and parse, splat download, parse, sort, upload included) to the first animation frame whose
pixels show the splat (over 1 % of the canvas differs from the black background, read back with readPixels),
"full frame" to the first frame showing at least 90 % of what the same still camera shows within 4 s (a library
may draw before its sort has landed, or fade in); "fps" counts animation frames over ``--seconds`` of orbiting
after that (no read-backs then).

    flock /tmp/exploregs-bench.lock .venv/bin/python benchmarks/viewer.py [--splat out/demo/splat.splat]

Needs Chromium (``/usr/bin/chromium``, Debian's package), Playwright for Python and ``npm``. WebGL runs on
SwiftShader (software, the CPU), as in the tests; a GPU changes the absolute numbers, not what is compared.
"""

from __future__ import annotations

import argparse
import functools
import json
import shutil
import subprocess
import sys
import tempfile
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from exploregs.view.browser import CHROMIUM, launch_chromium  # noqa: E402
from shared.splatfile import decode_splat  # noqa: E402

PACKAGES = {"gsplat": ["gsplat"], "gaussian-splats-3d": ["@mkkellogg/gaussian-splats-3d", "three"],
            "spark": ["@sparkjsdev/spark", "three"]}

# One measuring loop for every candidate: ``setup(canvas)`` returns {gl, render(eye, target, up)} once the splat
# is loaded; the loop times the first frame that shows it, then counts frames while orbiting.
COMMON = """
const P = new URLSearchParams(location.search);
const C = JSON.parse(P.get("orbit"));
const W = 800, H = 600, FOVY = 60;
window.bench = {done: false};
function eyeAt(t) {
  const a = t * 0.6, [ux, uy, uz] = C.up, [ex, ey, ez] = C.e1, [fx, fy, fz] = C.e2, r = C.radius;
  const ca = Math.cos(a) * r, sa = Math.sin(a) * r, h = 0.35 * r;
  return [C.center[0] + ca * ex + sa * fx + h * ux, C.center[1] + ca * ey + sa * fy + h * uy,
          C.center[2] + ca * ez + sa * fz + h * uz];
}
function shows(gl) {
  const px = new Uint8Array(W * H * 4);
  gl.readPixels(0, 0, W, H, gl.RGBA, gl.UNSIGNED_BYTE, px);
  let n = 0;
  for (let i = 0; i < px.length; i += 4) if (px[i] + px[i + 1] + px[i + 2] > 24) n++;
  return n / (W * H);
}
async function measure(setup) {
  try {
    const v = await setup(document.getElementById("c"));
    const tLoaded = performance.now();
    // phase 1, camera still: read the canvas back every frame for STILL s after the splat first shows;
    // phase 2: orbit for C.seconds without reading back, counting frames
    const STILL = 4000, trace = [];
    let first = null, frames = 0, t0 = 0;
    const tick = () => {
      const now = performance.now();
      const orbiting = first !== null && now - first > STILL;
      v.render(eyeAt(orbiting ? (now - t0) / 1000 : 0), C.center, C.up);
      if (!orbiting) {
        const shown = shows(v.gl);
        if (first === null && shown > 0.01) first = now;
        if (first === null && now - tLoaded > 60000) throw new Error("the splat never showed");
        if (first !== null) { trace.push([now, shown]); t0 = now; }
      } else {
        frames++;
        if (now - t0 >= C.seconds * 1000) {
          const top = Math.max(...trace.map((p) => p[1]));
          const full = trace.find((p) => p[1] >= 0.9 * top)[0];
          window.bench = {done: true, loaded_ms: tLoaded, first_frame_ms: first, full_frame_ms: full,
                          shown_first: trace[0][1], shown: top, fps: frames / ((now - t0) / 1000), frames};
          return;
        }
      }
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  } catch (e) { window.bench = {done: true, error: String(e && e.stack || e)}; }
}
"""

HARNESS = {
    "gsplat": """
import * as SPLAT from "./gsplat/package/dist/index.es.js";
measure(async (canvas) => {
  const renderer = new SPLAT.WebGLRenderer(canvas), scene = new SPLAT.Scene(), camera = new SPLAT.Camera();
  renderer.setSize(W, H);
  camera.data.fx = camera.data.fy = (H / 2) / Math.tan(FOVY * Math.PI / 360);
  const splat = await SPLAT.Loader.LoadAsync("scene.splat", scene, () => {});
  // gsplat.js orbits in a y-down world: rotate the splat so that the cameras' up is -y, and orbit there
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const unit = (a) => { const n = Math.hypot(...a); return a.map((x) => x / n); };
  const u = unit(C.up), e1 = unit(C.e1), e2 = cross(u, e1);  // rows: world -> gsplat (e1 -> x, -u -> y, e2 -> z)
  const M = [e1, u.map((x) => -x), e2];
  const apply = (p) => M.map((row) => row[0] * p[0] + row[1] * p[1] + row[2] * p[2]);
  splat.rotation = SPLAT.Quaternion.FromMatrix3(new SPLAT.Matrix3(...M[0], ...M[1], ...M[2]));
  splat.applyRotation();
  return {gl: renderer.gl, render: (eye, target) => {
    const b = unit(sub(apply(target), apply(eye)));
    camera.position = new SPLAT.Vector3(...apply(eye));
    camera.rotation = SPLAT.Quaternion.FromEuler(new SPLAT.Vector3(Math.asin(-b[1]), Math.atan2(b[0], b[2]), 0));
    renderer.render(scene, camera);
  }};
});
""",
    "gaussian-splats-3d": """
import * as THREE from "three";
import * as GS from "./gaussian-splats-3d/package/build/gaussian-splats-3d.module.js";
measure(async (canvas) => {
  const renderer = new THREE.WebGLRenderer({canvas, antialias: false});
  renderer.setSize(W, H, false);
  const camera = new THREE.PerspectiveCamera(FOVY, W / H, 0.01, 1000);
  const viewer = new GS.Viewer({selfDrivenMode: false, renderer, camera, useBuiltInControls: false,
                                sharedMemoryForWorkers: false, gpuAcceleratedSort: false,
                                sceneRevealMode: GS.SceneRevealMode.Instant,  // as the viewer's page: no fade-in
                                rootElement: canvas.parentElement});
  await viewer.addSplatScene("scene.splat", {showLoadingUI: false, format: GS.SceneFormat.Splat});
  return {gl: renderer.getContext(), render: (eye, target, up) => {
    camera.up.set(...up); camera.position.set(...eye); camera.lookAt(...target);
    viewer.update(); viewer.render();
  }};
});
""",
    "spark": """
import * as THREE from "three";
import {SparkRenderer, SplatMesh} from "./spark/package/dist/spark.module.js";
measure(async (canvas) => {
  const renderer = new THREE.WebGLRenderer({canvas, antialias: false});
  renderer.setSize(W, H, false);
  const camera = new THREE.PerspectiveCamera(FOVY, W / H, 0.01, 1000);
  const scene = new THREE.Scene();
  scene.add(new SparkRenderer({renderer}));
  const mesh = new SplatMesh({url: "scene.splat"});
  scene.add(mesh);
  await mesh.initialized;
  return {gl: renderer.getContext(), render: (eye, target, up) => {
    camera.up.set(...up); camera.position.set(...eye); camera.lookAt(...target);
    renderer.render(scene, camera);
  }};
});
""",
}


def page(name: str) -> str:
    imports = ('<script type="importmap">{"imports": {"three": "./three/package/build/three.module.js", '
               '"three/addons/": "./three/package/examples/jsm/"}}</script>')
    return (f"<!doctype html><html><head><meta charset=utf-8>{imports}<style>body{{margin:0;background:#000}}"
            "</style></head><body><div><canvas id=c width=800 height=600></canvas></div>"
            f"<script type=module>{COMMON}{HARNESS[name]}</script></body></html>")


def orbit(splat: Path, seconds: float) -> dict:
    """Where the camera orbits: about the run's cameras (centre, up = their mean -y axis, radius twice their
    spread), as the viewer frames a run; without transforms.json about the splat's median, z up."""
    rec = decode_splat(splat.read_bytes(), str(splat))
    pos = rec["pos"].astype(np.float64)
    center, up = np.median(pos, 0), np.array([0.0, 0.0, 1.0])
    radius = float(np.percentile(np.linalg.norm(pos - center, axis=1), 80)) * 1.6
    tf = splat.parent / "transforms.json"
    if tf.is_file():
        from shared.datasets import read_transforms

        frames = [f for f in read_transforms(tf).frames if f.c2w is not None]
        cams = np.array([f.c2w[:3, 3] for f in frames])
        center = cams.mean(0)
        up = -np.mean([f.c2w[:3, 1] for f in frames], 0)
        radius = max(2.0 * float(np.linalg.norm(cams - center, axis=1).max()), 1e-3)
    up /= np.linalg.norm(up)
    e1 = np.cross(up, [1.0, 0, 0] if abs(up[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    return {"center": center.tolist(), "up": up.tolist(), "e1": e1.tolist(), "e2": np.cross(up, e1).tolist(),
            "radius": radius, "seconds": seconds}


def fetch_candidates(folder: Path) -> dict[str, str]:
    """``npm pack`` each candidate into ``folder`` and unpack it; returns name -> version."""
    versions = {}
    names = sorted({p for pkgs in PACKAGES.values() for p in pkgs})
    out = subprocess.run(["npm", "pack", "--json", *names], cwd=folder, check=True, capture_output=True, text=True)
    for item in json.loads(out.stdout):
        short = {"@mkkellogg/gaussian-splats-3d": "gaussian-splats-3d", "@sparkjsdev/spark": "spark"}.get(
            item["name"], item["name"])
        (folder / short).mkdir()
        subprocess.run(["tar", "xzf", item["filename"], "-C", short], cwd=folder, check=True)
        versions[short] = item["version"]
    return versions


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--splat", type=Path, default=REPO / "out" / "demo" / "splat.splat",
                    help="a .splat file (default: the demo's; make it with `make demo`)")
    ap.add_argument("--seconds", type=float, default=6.0, help="orbiting time per candidate for the frame rate")
    ap.add_argument("--repeats", type=int, default=2, help="rounds over all candidates (each reported)")
    ap.add_argument("--only", nargs="*", default=list(HARNESS), choices=list(HARNESS), help="candidates to run")
    args = ap.parse_args()
    if not args.splat.is_file():
        print(f"error: {args.splat} not found (run `make demo` first, or pass --splat)", file=sys.stderr)
        return 2
    if not Path(CHROMIUM).is_file() or not shutil.which("npm"):
        print(f"error: needs {CHROMIUM} (apt-get install chromium) and npm", file=sys.stderr)
        return 2
    n = len(decode_splat(args.splat.read_bytes(), str(args.splat)))
    with tempfile.TemporaryDirectory(prefix="viewer-bench-") as tmp:
        root = Path(tmp)
        versions = fetch_candidates(root)
        shutil.copy(args.splat, root / "scene.splat")
        for name in args.only:
            (root / f"{name}.html").write_text(page(name))
        handler = functools.partial(_QuietHandler, directory=str(root))
        httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
        threading.Thread(target=httpd.serve_forever, daemon=True).start()
        base = f"http://127.0.0.1:{httpd.server_address[1]}"
        params = json.dumps(orbit(args.splat, args.seconds))
        rows: dict[str, list[dict]] = {name: [] for name in args.only}
        from playwright.sync_api import Error as PlaywrightError
        from playwright.sync_api import sync_playwright

        with sync_playwright() as pw:
            browser = launch_chromium(pw)
            for _ in range(args.repeats):
                for name in args.only:
                    print(f"{name}...", file=sys.stderr, flush=True)
                    ctx = browser.new_context(viewport={"width": 800, "height": 600})
                    pg = ctx.new_page()
                    errors: list[str] = []
                    pg.on("pageerror", lambda e, errors=errors: errors.append(str(e)))
                    pg.goto(f"{base}/{name}.html?orbit={params}")
                    try:
                        pg.wait_for_function("window.bench && window.bench.done", timeout=120_000, polling=250)
                        rows[name].append(pg.evaluate("window.bench"))
                    except PlaywrightError as e:
                        rows[name].append({"error": "; ".join(errors) or str(e)})
                    ctx.close()
            browser.close()
        httpd.shutdown()
        kb = {name: loaded_kb(root, name) for name in args.only}
    print(f"splat: {args.splat} ({n} Gaussians); Chromium {CHROMIUM}, SwiftShader WebGL, 800x600; "
          f"{args.repeats} rounds, candidates interleaved")
    print(f"{'library':<20}{'version':<9}{'loads KB':>10}{'first frame ms':>17}{'full frame ms':>17}"
          f"{'fps':>6}{'fps/gsplat':>11}{'shown':>7}")
    ref = _mean([r.get("fps") for r in rows.get("gsplat", [])])
    for name, rs in rows.items():
        errs = [r["error"] for r in rs if "error" in r]
        if errs:
            print(f"{name:<20}{versions.get(name, '?'):<9} failed: {errs[0].splitlines()[0]}")
            continue
        first = "/".join(f"{r['first_frame_ms']:.0f}" for r in rs)
        full = "/".join(f"{r['full_frame_ms']:.0f}" for r in rs)
        fps = _mean([r["fps"] for r in rs])
        print(f"{name:<20}{versions.get(name, '?'):<9}{kb[name]:>10}{first:>17}{full:>17}{fps:>6.1f}"
              f"{fps / ref if ref else float('nan'):>11.2f}{_mean([r['shown'] for r in rs]):>7.2f}")
    print("first frame: navigation start to the first frame showing the splat (> 1 % of the pixels off the black "
          "background); full frame: to the first showing >= 90 % of the most it shows from that still camera; "
          "shown: that most (the same camera for every library); fps: while orbiting")
    return 0


# what a page loads from each package: the built module and what it imports (three's module and core)
LOADS = {"gsplat": ["gsplat/package/dist/index.es.js"],
         "gaussian-splats-3d": ["gaussian-splats-3d/package/build/gaussian-splats-3d.module.js"],
         "spark": ["spark/package/dist/spark.module.js"]}
THREE = ["three/package/build/three.module.js", "three/package/build/three.core.js"]


def loaded_kb(root: Path, name: str) -> str:
    own = sum((root / f).stat().st_size for f in LOADS[name]) // 1024
    three = sum((root / f).stat().st_size for f in THREE) // 1024
    return f"{own}" if name == "gsplat" else f"{own}+{three}"


def _mean(xs: list) -> float:
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else float("nan")


class _QuietHandler(SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:  # noqa: D102 - the benchmark prints its own table
        pass


if __name__ == "__main__":
    sys.exit(main())
