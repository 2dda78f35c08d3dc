// What the run page and the ground-station page share: the 3D view (a splat drawn by GaussianSplats3D, with
// cameras, pair lines, tracks and point clouds drawn by three.js on top) and small SVG figures.
import * as THREE from "three";
import * as GS from "gaussian-splats-3d";

export const COLORS = {keyframe: 0xff8c1a, attached: 0x3fa9f5, other: 0xaaaaaa, pair: 0x7fdc7f};

export class SplatView {
  // root: the element to fill; frame: {eye, target, up, scale} (the server's starting view)
  constructor(root, frame) {
    this.root = root;
    this.frame = frame;
    this.renderer = new THREE.WebGLRenderer({antialias: false});
    this.renderer.setPixelRatio(1);
    this.renderer.setClearColor(0x000000, 1);
    root.appendChild(this.renderer.domElement);
    const s = frame.scale;
    this.camera = new THREE.PerspectiveCamera(60, 1, 0.005 * s, 500 * s);
    this.camera.up.set(...frame.up);
    this.overlay = new THREE.Scene();
    this.frustums = new THREE.Group();
    this.pairLines = new THREE.Group();
    this.tracks = new THREE.Group();
    this.clouds = new THREE.Group();
    this.overlay.add(this.frustums, this.pairLines, this.tracks, this.clouds);
    this.controls = new GS.OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = false;
    this.controls.addEventListener("change", () => this.redraw());
    this.userMoved = false;  // set once the user drags or zooms (the live page stops reframing then)
    this.controls.addEventListener("start", () => { this.userMoved = true; });
    this.viewer = null;
    this.renderUntil = 0;
    this.frames = 0;
    this.reset();
    new ResizeObserver(() => this.resize()).observe(root);
    this.resize();
    const loop = () => { this.tick(); requestAnimationFrame(loop); };
    requestAnimationFrame(loop);
  }

  resize() {
    const w = Math.max(1, this.root.clientWidth), h = Math.max(1, this.root.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.redraw();
  }

  // keep drawing a while after anything changed (the splat sort runs in a worker and lands a few frames later)
  redraw(ms = 1500) { this.renderUntil = Math.max(this.renderUntil, performance.now() + ms); }

  tick() {
    this.controls.update();
    if (performance.now() > this.renderUntil) return;
    const r = this.renderer;
    if (this.viewer && this.viewer.splatRenderReady) {
      this.viewer.update();
      this.viewer.render();
      r.autoClear = false;
      r.render(this.overlay, this.camera);
      r.autoClear = true;
    } else {
      r.render(this.overlay, this.camera);
    }
    this.frames++;
  }

  reset() {
    const f = this.frame;
    this.camera.up.set(...f.up);
    this.camera.position.set(...f.eye);
    this.controls.target.set(...f.target);
    this.camera.lookAt(...f.target);
    this.controls.update();
    this.redraw();
  }

  setFrame(frame) { this.frame = frame; this.reset(); }

  // look through a camera of the run (OpenCV camera-to-world: x right, y down, z forward)
  lookThrough(c) {
    const m = c.c2w, eye = [m[0][3], m[1][3], m[2][3]], fwd = [m[0][2], m[1][2], m[2][2]];
    const d = this.frame.scale * 0.5;
    this.camera.position.set(...eye);
    this.controls.target.set(eye[0] + fwd[0] * d, eye[1] + fwd[1] * d, eye[2] + fwd[2] * d);
    this.camera.lookAt(this.controls.target);
    this.controls.update();
    this.redraw();
  }

  async loadSplat(url) {
    if (!this.viewer) {
      this.viewer = new GS.Viewer({selfDrivenMode: false, renderer: this.renderer, camera: this.camera,
                                   useBuiltInControls: false, rootElement: this.root, sharedMemoryForWorkers: false,
                                   gpuAcceleratedSort: false, sceneRevealMode: GS.SceneRevealMode.Instant,
                                   logLevel: GS.LogLevel.None});
    } else if (this.viewer.getSceneCount() > 0) {
      await this.viewer.removeSplatScene(0, false);
    }
    await this.viewer.addSplatScene(url, {format: GS.SceneFormat.Splat, showLoadingUI: false,
                                          splatAlphaRemovalThreshold: 1});
    this.redraw(3000);
  }

  // cameras: [{c2w, fx, fy, cx, cy, w, h, kind}]; pairs: [[i, j]] into cameras
  setCameras(cameras, pairs) {
    this.frustums.clear();
    this.pairLines.clear();
    const d = this.frame.scale * 0.08;
    const byKind = {};
    for (const c of cameras) {
      const m = new THREE.Matrix4().set(...c.c2w.flat());
      const pts = [[0, 0], [c.w, 0], [c.w, c.h], [0, c.h]].map(([u, v]) =>
        new THREE.Vector3((u - c.cx) / c.fx * d, (v - c.cy) / c.fy * d, d).applyMatrix4(m));
      const o = new THREE.Vector3(0, 0, 0).applyMatrix4(m);
      const seg = byKind[c.kind] || (byKind[c.kind] = []);
      for (let k = 0; k < 4; k++) seg.push(o, pts[k], pts[k], pts[(k + 1) % 4]);
    }
    for (const [kind, seg] of Object.entries(byKind)) {
      const g = new THREE.BufferGeometry().setFromPoints(seg);
      this.frustums.add(new THREE.LineSegments(g, new THREE.LineBasicMaterial({color: COLORS[kind] ?? 0xffffff})));
    }
    const centre = (c) => new THREE.Vector3(c.c2w[0][3], c.c2w[1][3], c.c2w[2][3]);
    const seg = [];
    for (const [i, j] of pairs) seg.push(centre(cameras[i]), centre(cameras[j]));
    if (seg.length) {
      const g = new THREE.BufferGeometry().setFromPoints(seg);
      this.pairLines.add(new THREE.LineSegments(g, new THREE.LineBasicMaterial({color: COLORS.pair,
        transparent: true, opacity: 0.7})));
    }
    this.redraw();
  }

  // a polyline (a drone's track): name -> [[x, y, z], ...]; a new geometry each time (three's buffers do not grow)
  setTrack(name, points, color = 0xffff00) {
    let line = this.tracks.getObjectByName(name);
    if (!line) {
      line = new THREE.Line(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({color}));
      line.name = name;
      this.tracks.add(line);
    }
    line.geometry.dispose();
    line.geometry = new THREE.BufferGeometry().setFromPoints(points.map((p) => new THREE.Vector3(...p)));
    this.redraw();
  }

  // a coloured point cloud: xyz Float32Array (3N), rgb Uint8Array (3N)
  setCloud(name, xyz, rgb) {
    const old = this.clouds.getObjectByName(name);
    if (old) { this.clouds.remove(old); old.geometry.dispose(); }
    const g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(xyz, 3));
    g.setAttribute("color", new THREE.BufferAttribute(rgb, 3, true));
    const pts = new THREE.Points(g, new THREE.PointsMaterial({size: 2, sizeAttenuation: false, vertexColors: true}));
    pts.name = name;
    this.clouds.add(pts);
    this.redraw();
  }
}

export function figure(inner, caption) {
  const f = document.createElement("figure");
  f.innerHTML = `${inner}<figcaption>${caption}</figcaption>`;
  return f;
}

// series: name -> [y, ...] or [[x, y], ...]
export function linePlot(series, xlabel, width = 300, height = 160) {
  const pad = 28, colors = ["#1f77b4", "#d62728", "#2ca02c"];
  const all = Object.values(series).map((s) => s.map((p, k) => (Array.isArray(p) ? p : [k, p])));
  const pts = all.flat().filter(([, y]) => Number.isFinite(y));
  if (!pts.length) return "<span class=muted>no data</span>";
  const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
  const [x0, x1] = [Math.min(...xs), Math.max(...xs) || 1], [y0, y1] = [Math.min(...ys), Math.max(...ys)];
  const sx = (x) => pad + (width - 2 * pad) * (x - x0) / Math.max(x1 - x0, 1e-9);
  const sy = (y) => height - pad - (height - 2 * pad) * (y - y0) / Math.max(y1 - y0, 1e-9);
  const lines = all.map((s, k) => `<polyline fill="none" stroke="${colors[k % 3]}" stroke-width="1.5" points="` +
    s.filter(([, y]) => Number.isFinite(y)).map(([x, y]) => `${sx(x).toFixed(1)},${sy(y).toFixed(1)}`).join(" ") +
    `"/>`).join("");
  return `<svg width="${width}" height="${height}" style="background:#fff">${lines}` +
    `<text x="2" y="${pad}" font-size="10">${y1.toPrecision(3)}</text>` +
    `<text x="2" y="${height - pad}" font-size="10">${y0.toPrecision(3)}</text>` +
    `<text x="${width - pad}" y="${height - 6}" font-size="10" text-anchor="end">${xlabel} ${x1.toPrecision(3)}` +
    `</text></svg>`;
}

const SUMMARY_KEYS = [["psnr", "PSNR (dB)"], ["ssim", "SSIM"], ["ate", "ATE"], ["n_images", "images"],
  ["n_keyframes", "keyframes"], ["n_views", "views"], ["n_pairs", "pairs"], ["n_registered", "registered"],
  ["gaussians", "Gaussians"], ["route", "route"], ["backend", "backend"], ["poses", "poses"]];

export function summaryRows(table, summary, splat) {
  const fmt = (v) => (typeof v === "number" && !Number.isInteger(v) ? v.toPrecision(4) : String(v));
  const rows = SUMMARY_KEYS.filter(([k]) => summary[k] !== undefined && summary[k] !== null)
    .map(([k, label]) => `<tr><th>${label}</th><td>${fmt(summary[k])}</td></tr>`);
  if (summary.seconds && summary.seconds.total) rows.push(`<tr><th>run time</th><td>${fmt(summary.seconds.total)} s</td></tr>`);
  if (splat) rows.push(`<tr><th>splat</th><td>${splat.source}</td></tr>`);
  table.innerHTML = rows.join("");
}
