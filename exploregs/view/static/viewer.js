// The run viewer: a Gaussian splat (GaussianSplats3D on three.js), the cameras as frustums, the pair graph,
// the summary and the mission's figures, all read from the run folder through the local server's /api.
import {figure, linePlot, summaryRows, SplatView} from "./common.js";

const state = window.exploregs = {ready: false, error: null, cameras: [], nGaussians: 0};
const $ = (id) => document.getElementById(id);

function fail(msg) {
  state.error = msg;
  $("status").textContent = msg;
  $("status").className = "error";
}

async function main() {
  const res = await fetch("api/run");
  if (!res.ok) throw new Error(`api/run: HTTP ${res.status}`);
  const run = await res.json();
  $("run-name").textContent = run.name;
  document.title = `ExploreGS: ${run.name}`;
  summaryRows($("summary"), run.summary, run.splat);
  state.cameras = run.cameras.map((c) => ({name: c.name, kind: c.kind}));
  const counts = {keyframe: 0, attached: 0, other: 0};
  for (const c of run.cameras) counts[c.kind] += 1;
  $("n-cameras").textContent = `(${run.cameras.length}: ${counts.keyframe} keyframes, ${counts.attached} attached)`;

  const view = new SplatView($("view"), run.frame);
  state.view = view;
  view.setCameras(run.cameras, run.pairs);
  const list = $("cameras");
  run.cameras.forEach((c, k) => {
    const li = document.createElement("li");
    li.className = c.kind;
    li.dataset.name = c.name;
    li.textContent = `${c.name} (${c.kind}${c.test ? ", held out" : ""})`;
    li.addEventListener("click", () => view.lookThrough(run.cameras[k]));
    list.appendChild(li);
  });
  $("reset").addEventListener("click", () => view.reset());
  window.addEventListener("keydown", (e) => { if (e.key === "r" || e.key === "R") view.reset(); });
  $("show-frustums").addEventListener("change", (e) => { view.frustums.visible = e.target.checked; view.redraw(); });
  $("show-pairs").addEventListener("change", (e) => { view.pairLines.visible = e.target.checked; view.redraw(); });

  const figs = $("figures");
  if (run.map) figs.appendChild(figure(`<img src="api/map.png" alt="coverage map">`, "mission coverage map"));
  if (run.mission.coverage_curve) {
    figs.appendChild(figure(linePlot({coverage: run.mission.coverage_curve}, "time (s)"),
                            `coverage over the flight (final ${run.mission.coverage})`));
  }
  const steps = (ys) => ys.map((y, k) => [(k + 1) * (run.history.iterations || ys.length) / ys.length, y]);
  for (const [key, caption] of [["loss", "training loss"], ["psnr", "train PSNR (dB)"]]) {
    if (run.history[key]) figs.appendChild(figure(linePlot({[key]: steps(run.history[key])}, "iteration"), caption));
  }
  const secs = run.summary.seconds || {};
  const total = Math.max(secs.total || 0, 1e-9);
  const bars = Object.entries(secs).filter(([k]) => k !== "total")
    .map(([k, v]) => `<tr><td>${k}</td><td>${(+v).toFixed(1)} s</td><td><div style="background:#1f77b4;height:9px;` +
         `width:${Math.round(200 * v / total)}px"></div></td></tr>`).join("");
  if (bars) figs.appendChild(figure(`<table>${bars}</table>`, `stage times (total ${(+secs.total).toFixed(0)} s)`));

  $("status").textContent = `loading ${run.splat.n_gaussians} Gaussians...`;
  const t0 = performance.now();
  await view.loadSplat(run.splat.url);
  state.nGaussians = run.splat.n_gaussians;
  state.loadMs = performance.now() - t0;
  $("status").textContent = `${run.splat.n_gaussians} Gaussians (${run.splat.source}), ` +
    `${run.cameras.length} cameras, ${run.pairs.length} pairs`;
  state.ready = true;
}

main().catch((e) => fail(`could not show the run: ${e.message || e}`));
