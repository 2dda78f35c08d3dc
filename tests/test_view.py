"""``exploregs view``: the run folder reader, the CLI's bad-input errors, and the page in a real browser (Debian's
headless Chromium driven by Playwright; skipped, saying why, when either is absent)."""

from __future__ import annotations

import json
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from exploregs.cli import main
from exploregs.view.run import open_run
from shared.camera import Camera, look_at
from shared.datasets import write_transforms
from shared.errors import InputError
from shared.splatfile import decode_splat, encode_splat
from tests.procs import start, stop

N_CAMERAS = 9
KEYFRAMES = (0, 2, 4, 6, 8)  # the selector's; the others are attached frames


def gaussians(n: int = 400, seed: int = 0) -> dict[str, np.ndarray]:
    """A coloured ball of Gaussians at the origin, radius 1 (colour from the direction)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    means = d * rng.uniform(0.6, 1.0, (n, 1))
    return {"means": means, "log_scales": np.full((n, 3), np.log(0.09)), "quats": np.tile([1.0, 0, 0, 0], (n, 1)),
            "opacity_logits": np.full(n, 2.0), "rgb": 0.5 + 0.45 * d}


def make_run(folder: Path, splat: str = "splat", n: int = 400) -> Path:
    """A small run folder as `exploregs run` leaves it: cameras on an arc round the ball, pairs.json with the
    selector's record, summary.json, train.json, and the splat (``splat``: .splat, ``ply``: PLY only)."""
    folder.mkdir(parents=True, exist_ok=True)
    g = gaussians(n)
    if splat == "splat":
        (folder / "splat.splat").write_bytes(encode_splat(**g))
    else:
        import torch

        from server.splat.export import save_ply
        from server.splat.model import Gaussians, rgb_to_sh

        save_ply(Gaussians(means=torch.tensor(g["means"], dtype=torch.float32),
                           scales=torch.tensor(g["log_scales"], dtype=torch.float32),
                           quats=torch.tensor(g["quats"], dtype=torch.float32),
                           opacities=torch.tensor(g["opacity_logits"], dtype=torch.float32),
                           sh0=torch.tensor(rgb_to_sh(g["rgb"])[:, None, :], dtype=torch.float32),
                           shN=torch.zeros(n, 0, 3)), folder / "splat.ply")
    angles = np.linspace(-0.6 * np.pi, 0.6 * np.pi, N_CAMERAS)
    c2w = np.stack([look_at([4 * np.cos(a), 4 * np.sin(a), 0.8], [0, 0, 0]) for a in angles])
    names = [f"images/{k:06d}.png" for k in range(N_CAMERAS)]
    write_transforms(folder / "transforms.json", names, c2w, [Camera(64, 48, 60.0, 60.0, 31.5, 23.5)] * N_CAMERAS)
    pairs = [[k, k + 1] for k in range(N_CAMERAS - 1)] + [[0, 4], [4, 8]]
    (folder / "pairs.json").write_text(json.dumps({
        "keyframes": names, "pairs": pairs, "strategy": "bow", "test_views": [names[3]],
        "selector": {"keyframes": [names[k] for k in KEYFRAMES]}}))
    (folder / "summary.json").write_text(json.dumps({"dataset": str(folder / "no-dataset"), "n_images": N_CAMERAS,
                                                     "psnr": 21.5, "n_pairs": len(pairs),
                                                     "seconds": {"train": 1.0, "total": 2.0}}))
    (folder / "train.json").write_text(json.dumps({"iterations": 40, "history": {"loss": [0.3, 0.2, 0.1]}}))
    return folder


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    return make_run(tmp_path_factory.mktemp("view") / "run")


def test_open_run_reads_cameras_kinds_and_pairs(run_dir):
    v = open_run(run_dir)
    names = [f["file_path"] for f in json.loads((run_dir / "transforms.json").read_text())["frames"]]
    assert [c["name"] for c in v.cameras] == names
    assert [c["kind"] for c in v.cameras] == ["keyframe" if k in KEYFRAMES else "attached" for k in range(N_CAMERAS)]
    assert [c["test"] for c in v.cameras] == [k == 3 for k in range(N_CAMERAS)]
    assert v.pairs[:2] == [[0, 1], [1, 2]] and len(v.pairs) == N_CAMERAS + 1
    assert v.n_gaussians == 400 and v.splat_source == "splat.splat"
    np.testing.assert_allclose(v.frame["up"], [0, 0, 1], atol=1e-6)  # the cameras' up is the world's z
    d = v.describe()
    assert d["history"] == {"loss": [0.3, 0.2, 0.1], "iterations": 40} and d["map"] is False


def test_ply_only_run_is_converted_like_the_export(tmp_path):
    """A run with only splat.ply: the viewer's conversion gives the bytes the trainer's .splat export writes."""
    from server.splat.export import load_ply, save_splat

    run = make_run(tmp_path / "run", splat="ply")
    v = open_run(run)
    save_splat(load_ply(run / "splat.ply"), tmp_path / "ref.splat")
    assert v.splat == (tmp_path / "ref.splat").read_bytes()
    assert v.splat_source.startswith("splat.ply")


@pytest.mark.parametrize("case", ["missing", "not-a-run", "no-splat", "truncated", "nan"])
def test_bad_run_folders_say_what_is_wrong(tmp_path, capsys, case):
    run = tmp_path / "run"
    if case != "missing":
        make_run(run)
    if case == "not-a-run":
        for f in run.iterdir():
            f.unlink()
        (run / "notes.txt").write_text("hello")
    elif case == "no-splat":
        (run / "splat.splat").unlink()
    elif case == "truncated":
        (run / "splat.splat").write_bytes((run / "splat.splat").read_bytes()[:1000])
    elif case == "nan":
        rec = decode_splat((run / "splat.splat").read_bytes()).copy()
        rec["pos"][5] = np.nan
        (run / "splat.splat").write_bytes(rec.tobytes())
    expect = {"missing": "run folder not found", "not-a-run": "is not a run folder", "no-splat": "no splat.splat",
              "truncated": "not a positive multiple of 32", "nan": "non-finite"}[case]
    with pytest.raises(InputError, match=expect):
        open_run(run)
    assert main(["view", str(run), "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert expect in err and str(run) in err and "Traceback" not in err


def test_port_in_use_is_a_clear_error(run_dir):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        p = subprocess.run([sys.executable, "-m", "exploregs", "view", str(run_dir), "--port", str(port)],
                           capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert f"port {port} on 127.0.0.1 is in use" in p.stderr and "Traceback" not in p.stderr


def test_neither_or_both_modes_is_an_error(run_dir, capsys):
    assert main(["view"]) == 2
    assert main(["view", str(run_dir), "--connect", "tcp/127.0.0.1:1"]) == 2
    assert "either a run folder or --connect" in capsys.readouterr().err


class ViewerProcess:
    """``exploregs view ARGS --port 0`` as its own process (log ``log``); ``url`` from the address it prints."""

    def __init__(self, *args: str, log: Path) -> None:
        self.proc = start(["exploregs", "view", *args, "--port", "0"], log, ready="viewer: http", timeout=60)
        self.url = re.search(r"http://[\d.]+:\d+/", log.read_text()).group(0)

    def close(self) -> None:
        stop(self.proc)


def canvas_rgb(page) -> np.ndarray:
    import cv2

    png = page.locator("#view canvas").screenshot()
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1].astype(np.int16)


def settle(page, seconds: float = 1.0) -> np.ndarray:
    """The canvas once it stopped changing (the sort lands a few frames after a move)."""
    prev = canvas_rgb(page)
    end = time.monotonic() + 30
    while time.monotonic() < end:
        time.sleep(seconds)
        cur = canvas_rgb(page)
        if np.abs(cur - prev).max(-1).mean() < 0.5:
            return cur
        prev = cur
    return prev


SHOWN = 0.05  # the splat covers at least this fraction of the canvas (pixels off the black background)
MOVED = 0.05  # an orbit changes at least this fraction of the canvas' pixels


def test_page_shows_the_splat_the_cameras_and_orbits(browser, run_dir, tmp_path):
    server = ViewerProcess(str(run_dir), log=tmp_path / "view.log")
    try:
        page = browser.new_page(viewport={"width": 1000, "height": 700})
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(server.url)
        page.wait_for_function("window.exploregs && (window.exploregs.ready || window.exploregs.error)",
                               timeout=90_000)
        assert page.evaluate("window.exploregs.error") is None and not errors, errors
        # the camera list matches transforms.json, kinds from pairs.json's selector record
        frames = json.loads((run_dir / "transforms.json").read_text())["frames"]
        items = page.locator("#cameras li")
        assert [items.nth(k).get_attribute("data-name") for k in range(items.count())] == \
            [f["file_path"] for f in frames]
        assert [items.nth(k).get_attribute("class") for k in range(items.count())] == \
            ["keyframe" if k in KEYFRAMES else "attached" for k in range(N_CAMERAS)]
        assert page.evaluate("window.exploregs.nGaussians") == 400
        # frustums and pair lines off: what is left on the canvas is the splat alone
        with_overlay = settle(page)
        page.uncheck("#show-frustums")
        page.uncheck("#show-pairs")
        first = settle(page)
        shown = float((first.max(-1) > 16).mean())
        assert shown > SHOWN, f"the splat covers {shown:.3f} of the canvas"
        assert np.abs(with_overlay - first).max(-1).astype(bool).mean() > 0.001  # the frustums were drawn
        # orbit with the mouse: the view changes; Reset brings the first view back
        box = page.locator("#view canvas").bounding_box()
        cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
        page.mouse.move(cx, cy)
        page.mouse.down()
        page.mouse.move(cx + 250, cy + 40, steps=8)
        page.mouse.up()
        orbited = settle(page)
        moved = float((np.abs(orbited - first).max(-1) > 24).mean())
        assert moved > MOVED, f"orbiting changed {moved:.3f} of the canvas"
        page.click("#reset")
        back = settle(page)
        assert float((np.abs(back - first).max(-1) > 24).mean()) < 0.01
        # zoom in with the wheel: the ball grows
        page.mouse.move(cx, cy)
        for _ in range(8):
            page.mouse.wheel(0, -200)
        zoomed = settle(page)
        assert float((zoomed.max(-1) > 16).mean()) > shown * 1.2
        # the figures: the training curve and the stage times from the run's files
        assert page.locator("#figures figcaption", has_text="training loss").count() == 1
        assert page.locator("#summary", has_text="21.5").count() == 1
    finally:
        server.close()
