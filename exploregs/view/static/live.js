// The ground station: the fleet's drones (presence from liveliness), their tracks and coverage, each mission's
// progress by stage, the fused cloud as it streams and the splat once trained; pushed by server-sent events.
import {linePlot, SplatView} from "./common.js";

const state = window.exploregs = {ready: false, error: null, live: null, clouds: {}, splats: {}};
const $ = (id) => document.getElementById(id);
const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"}[c]));
const view = new SplatView($("view"), {eye: [-6, -6, 5], target: [0, 0, 1], up: [0, 0, 1], scale: 3});
const TRACK_COLORS = [0xffd400, 0xff5ad2, 0x5affc8, 0xff7f50, 0x9f8cff];

function frameTracks(missions) {
  const pts = missions.flatMap((m) => m.track);
  if (!pts.length) return false;
  const lo = [0, 1, 2].map((k) => Math.min(...pts.map((p) => p[k])));
  const hi = [0, 1, 2].map((k) => Math.max(...pts.map((p) => p[k])));
  const c = lo.map((v, k) => (v + hi[k]) / 2);
  const r = Math.max(2, Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]));
  view.setFrame({target: c, eye: [c[0] - r, c[1] - r, c[2] + r], up: [0, 0, 1], scale: r / 2});
  return true;
}

function topDown(track, size = 150) {
  if (track.length < 2) return "<span class=muted>no track yet</span>";
  const xs = track.map((p) => p[0]), ys = track.map((p) => p[1]);
  const x0 = Math.min(...xs), y0 = Math.min(...ys);
  const s = (size - 12) / Math.max(Math.max(...xs) - x0, Math.max(...ys) - y0, 1e-6);
  const pts = track.map(([x, y]) => `${(6 + (x - x0) * s).toFixed(1)},${(size - 6 - (y - y0) * s).toFixed(1)}`);
  const [lx, ly] = pts[pts.length - 1].split(",");
  return `<svg width="${size}" height="${size}" style="background:#fff"><polyline fill="none" stroke="#b8860b" ` +
    `stroke-width="1.5" points="${pts.join(" ")}"/><circle cx="${lx}" cy="${ly}" r="3" fill="#d62728"/></svg>`;
}

function card(m) {
  const t = m.telemetry || {}, st = m.status || {};
  const cov = t.coverage === null || t.coverage === undefined ? "-" : `${(100 * t.coverage).toFixed(1)} %`;
  const stages = m.progress.map((p) => `<div class="stage" data-stage="${esc(p.stage)}">${esc(p.stage)} ` +
    `${p.done}/${p.total} <span class=muted>${esc(p.message || "")}</span><progress max="${Math.max(p.total, 1)}" ` +
    `value="${p.done}"></progress></div>`).join("");
  return `<div class="drone ${m.online ? "online" : "offline"}" data-id="${esc(m.id)}">` +
    `<b><span class=dot></span> ${esc(m.drone)}</b> <span class="presence">${m.online ? "online" : "offline"}` +
    `</span> <span class=muted>${esc(m.fleet)} / ${esc(m.mission)}</span><br>` +
    `state <span class="state">${esc(st.state || "-")}</span>, mode ${esc(t.mode || "-")}, coverage ${cov}<br>` +
    `${st.n_frames ?? 0} frames, ${st.n_keyframes ?? 0} keyframes, ${st.n_pairs ?? 0} pairs, ` +
    `${m.track.length} track points<br>${stages || "<span class=muted>no server progress yet</span>"}` +
    (m.points.n ? `<br>fused cloud: <span class="cloud-n">${m.points.n}</span> points` : "") +
    (m.splat.n ? `<br>splat: ${m.splat.n} Gaussians <span class=muted>(${esc(m.splat.note)})</span>` : "") +
    (m.summary ? `<br>summary: <span class="summary">${esc(JSON.stringify(m.summary).slice(0, 160))}</span>` : "") +
    m.refusals.map((r) => `<br><span class=error>refused ${esc(r.key)}: ${esc(r.reason)}</span>`).join("") +
    `</div>`;
}

async function fetchCloud(m) {
  const res = await fetch(`api/live/points/${m.id}`);
  if (!res.ok) return;
  const buf = await res.arrayBuffer();
  const n = new DataView(buf).getUint32(0, true);
  view.setCloud(m.id, new Float32Array(buf.slice(4, 4 + 12 * n)), new Uint8Array(buf.slice(4 + 12 * n)));
  state.clouds[m.id] = n;
}

async function fetchSplat(m) {
  await view.loadSplat(`api/live/splat/${m.id}?v=${m.splat.version}`);
  state.splats[m.id] = m.splat.version;
  if (state.splats[m.id] === 1) setVisible("show-clouds", view.clouds, false);  // the splat shows the scene now
}

function setVisible(box, group, on) {
  $(box).checked = on;
  group.visible = on;
  view.redraw();
}
$("show-clouds").addEventListener("change", (e) => setVisible("show-clouds", view.clouds, e.target.checked));
$("show-tracks").addEventListener("change", (e) => setVisible("show-tracks", view.tracks, e.target.checked));

const have = {points: {}, splat: {}};
function update(snap) {
  state.live = snap;
  const servers = Object.entries(snap.servers);
  $("servers").textContent = servers.length
    ? "servers: " + servers.map(([k, on]) => `${k} ${on ? "online" : "offline"}`).join(", ") : "no server seen";
  $("status").textContent = `${snap.endpoint}: ${snap.missions.length} missions` +
    (snap.n_errors ? `, ${snap.n_errors} messages refused (${snap.errors[snap.errors.length - 1]})` : "");
  $("n-drones").textContent = `(${snap.missions.filter((m) => m.online).length} online)`;
  $("drones").innerHTML = snap.missions.map(card).join("");
  const figs = $("figures");
  figs.innerHTML = "";
  snap.missions.forEach((m, k) => {
    view.setTrack(m.id, m.track, TRACK_COLORS[k % TRACK_COLORS.length]);
    const f = document.createElement("figure");
    f.innerHTML = `${topDown(m.track)}` + (m.coverage.length > 1
      ? linePlot({coverage: m.coverage.map(([t, c]) => [t - m.coverage[0][0], c])}, "s", 220, 150) : "") +
      `<figcaption>${esc(m.drone)} / ${esc(m.mission)}: track from above, coverage</figcaption>`;
    figs.appendChild(f);
    if (m.points.version && have.points[m.id] !== m.points.version) {
      have.points[m.id] = m.points.version;
      fetchCloud(m).catch((e) => { state.error = String(e); });
    }
    if (m.splat.version && have.splat[m.id] !== m.splat.version) {
      have.splat[m.id] = m.splat.version;
      fetchSplat(m).catch((e) => { state.error = String(e); });
    }
  });
  if (!view.userMoved) frameTracks(snap.missions);  // follow the fleet until the user takes the camera
}

$("reset").addEventListener("click", () => {
  view.userMoved = false;
  if (!frameTracks(state.live?.missions || [])) view.reset();
});
window.addEventListener("keydown", (e) => { if (e.key === "r" || e.key === "R") $("reset").click(); });
const events = new EventSource("api/live/events");
events.onmessage = (e) => { update(JSON.parse(e.data)); state.ready = true; };
events.onerror = () => { $("status").textContent = "connection to the viewer's server lost; retrying..."; };
