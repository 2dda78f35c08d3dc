"""``report.html``: one self-contained page (images inlined as data URIs, SVG drawn here, no network)."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from shared.datasets import read_points_ply, read_transforms
from shared.files import write_bytes, write_text
from shared.images import load_image, resize, to_uint8

CSS = """body{font-family:system-ui,sans-serif;margin:2em;max-width:1200px;color:#222}
h1{margin-bottom:0}h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse}td,th{padding:.25em .8em;border-bottom:1px solid #eee;text-align:left}
.thumbs img{height:90px;margin:2px}.pair{display:inline-block;margin:4px;text-align:center;font-size:12px}
.pair img{height:160px;display:block}.muted{color:#777}svg{background:#fafafa;border:1px solid #eee}"""


THUMBS = 24
"""keyframe thumbnails shown at most (evenly spread over the flight); all of them go on the contact sheet"""
HELD_OUT_SHOWN = 12
"""held-out views shown as ground truth / render pairs at most (the others are linked)"""
CONTACT_SHEET = "keyframes.jpg"
"""the contact sheet of every keyframe, written beside report.html when the report shows a sample"""


def _spread(items: list, n: int) -> list:
    """At most ``n`` of ``items``, evenly spread, first and last included."""
    if len(items) <= n:
        return list(items)
    return [items[round(k * (len(items) - 1) / (n - 1))] for k in range(n)]


def _contact_sheet(root: Path, names: list[str], path: Path, height: int = 60, columns: int = 16) -> Path:
    """Every image of ``names`` (under ``root``) as a small tile, in order, on one JPEG; returns its path."""
    import cv2

    tiles = []
    for n in names:
        img = to_uint8(load_image(root / n))
        w = max(1, round(img.shape[1] * height / img.shape[0]))
        tiles.append(cv2.resize(img, (w, height), interpolation=cv2.INTER_AREA))
    w = max(t.shape[1] for t in tiles)
    rows = -(-len(tiles) // columns)
    sheet = np.full((rows * (height + 2), columns * (w + 2), 3), 255, np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, columns)
        sheet[r * (height + 2):r * (height + 2) + height, c * (w + 2):c * (w + 2) + t.shape[1]] = t
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 80])
    write_bytes(path, buf.tobytes())
    return path


def _data_uri(img: np.ndarray, fmt: str = ".jpg") -> str:
    import cv2

    a = to_uint8(img) if img.dtype != np.uint8 else img
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(fmt, a, [cv2.IMWRITE_JPEG_QUALITY, 85] if fmt == ".jpg" else [])
    mime = "image/jpeg" if fmt == ".jpg" else "image/png"
    return f"data:{mime};base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def _thumb(path: Path, height: int = 90) -> str:
    img = load_image(path)
    w = max(1, round(img.shape[1] * height / img.shape[0]))
    return _data_uri(resize(img, w, height))


def _polyline_svg(series: dict[str, list[float]], title: str, width: int = 520, height: int = 220) -> str:
    """A small line chart: x = index (or given xs), one polyline per series."""
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"]
    vals = [v for s in series.values() for v in s if v is not None and np.isfinite(v)]
    if not vals:
        return f"<p class=muted>{html.escape(title)}: no data</p>"
    lo, hi = min(vals), max(vals)
    hi = lo + 1e-9 if hi == lo else hi
    pad = 30
    parts = [f'<svg width="{width}" height="{height}" viewBox="0 0 {width} {height}">',
             f'<text x="{pad}" y="16" font-size="13">{html.escape(title)}</text>']
    for k, (name, ys) in enumerate(series.items()):
        n = max(2, len(ys))
        pts = " ".join(f"{pad + (width - 2 * pad) * t / (n - 1):.1f},"
                       f"{height - pad - (height - 2 * pad) * (y - lo) / (hi - lo):.1f}"
                       for t, y in enumerate(ys) if y is not None and np.isfinite(y))
        c = colors[k % len(colors)]
        parts.append(f'<polyline fill="none" stroke="{c}" stroke-width="1.5" points="{pts}"/>')
        parts.append(f'<text x="{width - 150}" y="{18 + 14 * k}" font-size="11" fill="{c}">{html.escape(name)}</text>')
    parts.append(f'<text x="2" y="{pad}" font-size="10">{hi:.3g}</text>'
                 f'<text x="2" y="{height - pad}" font-size="10">{lo:.3g}</text></svg>')
    return "".join(parts)


def _pair_graph_svg(keyframes: list[str], pairs: list[list[int]], centers: dict[str, np.ndarray] | None,
                    selected: set[str] | None = None, size: int = 420) -> str:
    """Views as nodes (top-down camera positions when known, else on a circle), pairs as edges; the selector's
    keyframes (``selected``, default all) as blue dots, frames attached to them as small grey ones."""
    n = len(keyframes)
    if centers and all(k in centers for k in keyframes) and n > 1:
        xy = np.array([centers[k][:2] for k in keyframes], dtype=np.float64)
    else:
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        xy = np.stack([np.cos(a), np.sin(a)], 1)
    lo, hi = xy.min(0), xy.max(0)
    span = float(max((hi - lo).max(), 1e-9))
    p = 20 + (size - 40) * (xy - lo) / span
    parts = [f'<svg width="{size}" height="{size}" viewBox="0 0 {size} {size}">']
    for i, j in pairs:
        parts.append(f'<line x1="{p[i, 0]:.1f}" y1="{p[i, 1]:.1f}" x2="{p[j, 0]:.1f}" y2="{p[j, 1]:.1f}" '
                     'stroke="#888" stroke-width="1"/>')
    for k, (x, y) in enumerate(p):
        key = selected is None or keyframes[k] in selected
        parts.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{4 if key else 1.5}" fill="{"#1f77b4" if key else "#999"}">'
                     f'<title>{k}: {html.escape(keyframes[k])}</title></circle>')
    parts.append("</svg>")
    return "".join(parts)


def _cloud_views(points: np.ndarray, colors: np.ndarray | None, cams: np.ndarray, size: int = 360) -> list[str]:
    """Top-down and side views of the fused cloud with the camera path, drawn as images."""
    import cv2

    out = []
    if len(points) == 0:
        return out
    cols = colors if colors is not None else np.full_like(points, 0.5)
    lo = np.percentile(points, 1, axis=0)
    hi = np.percentile(points, 99, axis=0)
    if len(cams):
        lo, hi = np.minimum(lo, cams.min(0)), np.maximum(hi, cams.max(0))
    for axes, name in (((0, 1), "top (x, y)"), ((0, 2), "side (x, z)")):
        span = float(max((hi - lo)[list(axes)].max(), 1e-9))
        img = np.full((size, size, 3), 255, np.uint8)

        def px(p, axes=axes, span=span):
            q = (p[:, list(axes)] - lo[list(axes)]) / span * (size - 20) + 10
            return np.stack([q[:, 0], size - 1 - q[:, 1]], 1).astype(int)

        # far to near along the remaining axis so nearer points draw last
        other = 3 - sum(axes)
        order = np.argsort(points[:, other])
        q = px(points[order])
        ok = (q >= 0).all(1) & (q < size).all(1)
        img[q[ok, 1], q[ok, 0]] = to_uint8(cols[order][ok])
        if len(cams):
            c = px(cams)
            cv2.polylines(img, [c.reshape(-1, 1, 2)], False, (220, 30, 30), 1, cv2.LINE_AA)
            for x, y in c:
                cv2.circle(img, (int(x), int(y)), 2, (220, 30, 30), -1)
        out.append(f'<figure style="display:inline-block"><img src="{_data_uri(img, ".png")}">'
                   f"<figcaption>{name}</figcaption></figure>")
    return out


def write_report(out_dir: Path, summary: dict, dataset_root: Path | None = None,
                 history: dict | None = None) -> Path:
    """Write ``out_dir/report.html`` from what the run left in ``out_dir``; returns its path."""
    out_dir = Path(out_dir)
    sec = []
    sec.append(f"<h1>ExploreGS run</h1><p class=muted>{html.escape(str(summary.get('dataset', '')))}</p>")
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(_fmt(v))}</td></tr>"
                   for k, v in summary.items() if k not in ("seconds", "dataset"))
    if (out_dir / "splat.splat").is_file() or (out_dir / "splat.ply").is_file():
        sec.append("<p class=viewer>Orbit the splat with its cameras and pair graph in the interactive viewer: run "
                   f"<code>exploregs view {html.escape(str(out_dir.resolve()))}</code> and open the address it prints "
                   "(<code>http://127.0.0.1:8765/</code> by default).</p>")
    sec.append(f"<h2>Summary</h2><table>{rows}</table>")
    secs = summary.get("seconds", {})
    if secs:
        total = max(float(secs.get("total") or 0), 1e-9)
        trs = "".join(
            f"<tr><td>{html.escape(k)}</td><td>{float(v or 0):.1f} s</td><td><div style='background:#1f77b4;"
            f"height:10px;width:{300 * float(v or 0) / total:.0f}px'></div></td></tr>" for k, v in secs.items())
        sec.append(f"<h2>Timings</h2><table>{trs}</table>")
    pairs_file = out_dir / "pairs.json"
    centers = None
    tf = out_dir / "transforms.json"
    if tf.is_file():
        try:
            ds = read_transforms(tf)
            centers = {f.name: f.c2w[:3, 3] for f in ds.frames}
        except Exception:  # noqa: BLE001 - a report never fails the run over a figure
            centers = None
    if pairs_file.is_file():
        pj = json.loads(pairs_file.read_text())
        kf = pj.get("keyframes", [])
        sel = pj.get("selector", {}).get("keyframes")
        sel = sel if isinstance(sel, list) else None  # pairs.json of older runs: no selector record
        sec.append("<h2>Select</h2>")
        if dataset_root is not None:
            names = [n for n in (sel if sel else kf) if (Path(dataset_root) / n).is_file()]
            shown = _spread(names, THUMBS)
            thumbs = "".join(f'<img title="{html.escape(n)}" src="{_thumb(Path(dataset_root) / n)}">' for n in shown)
            more = (f"; {len(kf) - len(sel)} more frames attached to them for the splats ({len(kf)} views in "
                    "the pair graph)") if sel and len(kf) > len(sel) else ""
            sheet = ""
            if len(names) > len(shown):
                sheet_file = _contact_sheet(Path(dataset_root), names, out_dir / CONTACT_SHEET)
                sheet = (f" {len(shown)} of them, evenly spread over the flight, are shown; all {len(names)} are on "
                         f'the <a href="{sheet_file.name}">contact sheet</a>.')
            sec.append(f"<h3>Keyframes ({len(names)})</h3><p class=muted>The Match Selector's keyframes{more}."
                       f"{sheet}</p><div class=thumbs>{thumbs}</div>")
            cover = Path(dataset_root) / "map.png"
            if cover.is_file():  # a simulated mission's coverage map (the explorer's occupancy and path)
                sec.append(f'<h3>Coverage map of the flight</h3><img style="max-width:480px" '
                           f'src="{_data_uri(load_image(cover), ".png")}">')
        sec.append(f"<h3>Pair graph ({len(pj.get('pairs', []))} pairs)</h3>"
                   f"{_pair_graph_svg(kf, pj.get('pairs', []), centers, set(sel) if sel else None)}"
                   "<p class=muted>Views at the estimated camera positions seen from above (x, y); keyframes blue, "
                   "attached frames grey.</p>")
    ply = out_dir / "points.ply"
    if ply.is_file():
        pts, cols = read_points_ply(ply)
        if len(pts) > 200_000:
            idx = np.random.default_rng(0).choice(len(pts), 200_000, replace=False)
            pts, cols = pts[idx], None if cols is None else cols[idx]
        cams = np.array(list(centers.values())) if centers else np.zeros((0, 3))
        sec.append(f"<h2>Align</h2><h3>Fused point cloud and camera trajectory ({len(pts)} points shown)</h3>"
                   + "".join(_cloud_views(pts, cols, cams)))
    if history:
        charts = []
        if history.get("loss"):
            charts.append(_polyline_svg({"loss": history["loss"]}, "training loss"))
        if history.get("psnr"):
            charts.append(_polyline_svg({"train PSNR (dB)": history["psnr"]}, "PSNR"))
        if charts:
            sec.append("<h2>Train</h2><h3>Training curves</h3>" + "".join(charts))
    test_dir, gt_dir = out_dir / "renders" / "test", out_dir / "renders" / "gt"
    if test_dir.is_dir():
        per_view = summary.get("per_view", {})
        done = [f for f in sorted(test_dir.glob("*.png")) if (gt_dir / f.name).is_file()]
        shown = _spread(done, HELD_OUT_SHOWN)
        figs = []
        for f in shown:
            cap = html.escape(f.name) + (f" - {per_view[f.name]:.2f} dB" if f.name in per_view else "")
            figs.append(f'<div class=pair><img src="{_data_uri(load_image(gt_dir / f.name))}"><img '
                        f'src="{_data_uri(load_image(f))}">{cap}</div>')
        rest = [f for f in done if f not in shown]
        links = ("<p class=muted>The other held-out views: " + ", ".join(
            f'<a href="renders/test/{html.escape(f.name)}">{html.escape(f.name)}</a>' for f in rest) + "</p>"
                 ) if rest else ""
        sec.append("<h2>Evaluate</h2><h3>Held-out views: ground truth (top) and render (bottom)</h3>"
                   + "".join(figs) + links)
    files = [n for n in ("splat.ply", "points.ply", "transforms.json", "pairs.json", "summary.json", "train.json",
                         "align.json", "config.json") if (out_dir / n).is_file()]
    sec.append("<h2>Files</h2><ul>" + "".join(f'<li><a href="{n}">{n}</a></li>' for n in files) + "</ul>")
    page = (f"<!doctype html><html><head><meta charset=utf-8><title>ExploreGS report</title><style>{CSS}</style>"
            f"</head><body>{''.join(sec)}</body></html>")
    return write_text(out_dir / "report.html", page)


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict | list):
        return json.dumps(v)[:200]
    return str(v)
