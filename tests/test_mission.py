"""Whole-mission defaults (issue 15): ``--poses auto``, the bounded held-out set, the view cache of the pointmap
backends, the vectorised depth covisibility, a degenerate geometric check, and a report that scales."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from shared.camera import Camera, look_at
from shared.errors import InputError
from shared.pairs import held_out

REPO = Path(__file__).resolve().parents[1]
FLIGHT = REPO / "exploregs" / "data" / "warehouse_flight"


def test_held_out_is_capped_and_spread_over_the_flight() -> None:
    assert held_out(49, 8) == held_out(49, 8, 24) == [0, 8, 16, 24, 32, 40, 48]  # small sets: unchanged
    big = held_out(722, 8, 24)
    assert len(big) == 24 and big[0] == 0 and big[-1] == 720 and all(i % 8 == 0 for i in big)
    gaps = np.diff(big)
    assert gaps.min() >= 24 and gaps.max() <= 40, gaps  # evenly over the flight, not bunched at the start
    assert held_out(722, 8, 0) == list(range(0, 722, 8)) and held_out(722, 8, 1) == [360]
    assert held_out(9, 8, 24) == [0, 8] and held_out(3, 2, 24) == [] and held_out(100, 0, 24) == []


def test_poses_auto_reads_what_the_dataset_says() -> None:
    from server.align.api import resolve_poses
    from shared.datasets import Dataset, Frame
    from shared.errors import InputError

    cam = Camera(8, 6, 5.0, 5.0, 4.0, 3.0)
    frames = [Frame(f"{k}.png", Path(f"{k}.png"), cam, np.eye(4)) for k in range(3)]
    mission = Dataset(Path("m"), frames, "transforms", {"poses": "vehicle odometry (estimated)"})
    photos = Dataset(Path("p"), frames, "transforms", {})
    bare = Dataset(Path("b"), [Frame("0.png", Path("0.png"), cam)], "images", {})
    assert resolve_poses("auto", mission)[0] == "prior" and "odometry" in resolve_poses("auto", mission)[1]
    assert resolve_poses("auto", photos)[0] == "none" and resolve_poses("auto", bare)[0] == "none"
    assert resolve_poses("given", photos) == ("given", "--poses given")
    with pytest.raises(InputError, match="--poses 'odo'"):
        resolve_poses("odo", mission)


def test_view_cache_reuses_and_stays_bounded() -> None:
    from server.pointmaps.base import ViewCache

    made: list[str] = []
    c = ViewCache(size=2)

    def make(k: str):  # noqa: ANN202
        return lambda: made.append(k) or k.upper()

    assert [c.get(k, make(k)) for k in ("a", "b", "a", "c", "b")] == ["A", "B", "A", "C", "B"]
    assert made == ["a", "b", "c", "b"] and len(c) == 2  # "a" served from the cache once; "b" dropped, made again


def test_depth_share_row_matches_the_pairwise_reference() -> None:
    from shared.covisibility import depth_share, depth_share_row

    cam = Camera(32, 24, 25.0, 25.0, 15.5, 11.5)
    rng = np.random.default_rng(0)
    poses = [look_at(np.array([x, 0.2 * k, -4.0]), np.zeros(3)) for k, x in enumerate((-1.0, -0.3, 0.4, 1.2, 6.0))]
    depths = [np.where(rng.random((24, 32)) < 0.1, 0.0, 4.0 + rng.random((24, 32))) for _ in poses]
    for stride in (1, 2):
        for i in range(len(poses)):
            row = depth_share_row(depths, [cam] * len(poses), np.stack(poses), i, stride=stride, chunk=2)
            ref = [0.0 if j == i else depth_share(depths[i], cam, poses[i], depths[j], cam, poses[j], stride=stride)
                   for j in range(len(poses))]
            np.testing.assert_allclose(row, ref, atol=1e-12)


def test_geometric_check_of_degenerate_matches_is_zero_not_a_crash() -> None:
    from edge.features import Features
    from edge.selector import epipolar_inliers

    n = 40
    desc = np.random.default_rng(1).integers(0, 256, (n, 32), dtype=np.uint8)
    xy = np.stack([np.linspace(10, 200, n), np.full(n, 50.0)], 1).astype(np.float32)  # every point on one line
    a = Features(xy, np.ones(n, np.float32), desc)
    b = Features(xy + np.float32([3.0, 0.0]), np.ones(n, np.float32), desc.copy())
    assert epipolar_inliers(a, b) >= 0  # OpenCV's USAC asserts on such input; the check says "no geometry"


def test_report_samples_keyframes_and_links_a_contact_sheet(tmp_path: Path) -> None:
    from flows.report import HELD_OUT_SHOWN, THUMBS, write_report
    from shared.images import save_image

    names = [f"images/{k:04d}.png" for k in range(60)]
    for k, n in enumerate(names):
        save_image(tmp_path / "data" / n, np.full((12, 16, 3), k / 60, np.float32))
    out = tmp_path / "run"
    (out / "renders" / "test").mkdir(parents=True)
    (out / "renders" / "gt").mkdir(parents=True)
    for k in range(20):
        for sub in ("test", "gt"):
            save_image(out / "renders" / sub / f"{k:04d}.png", np.zeros((12, 16, 3), np.float32))
    (out / "pairs.json").write_text(json.dumps({"keyframes": names, "pairs": [[k, k + 1] for k in range(59)],
                                                "strategy": "bow", "selector": {"keyframes": names[::2]}}))
    page = write_report(out, {"dataset": "d"}, tmp_path / "data", None).read_text()
    assert page.count('<img title="images/') == THUMBS and "<h3>Keyframes (30)</h3>" in page
    assert 'href="keyframes.jpg"' in page and (out / "keyframes.jpg").stat().st_size > 0
    assert page.count("<div class=pair>") == HELD_OUT_SHOWN and len(re.findall(r'href="renders/test/', page)) == 8
    for h in ("<h2>Select</h2>", "<h2>Evaluate</h2>"):
        assert page.count(h) == 1


def test_attach_frames_to_the_nearer_neighbour() -> None:
    from shared.pairs import PairSet, attach_frames

    order = [f"f{k}" for k in range(7)]
    ps = PairSet(["f0", "f3", "f6"], [(0, 1), (1, 2)])
    two = attach_frames(ps, order, order)
    one = attach_frames(ps, order, order, neighbours=1)
    assert two.keyframes == one.keyframes == order and one.is_connected()
    assert len(one.pairs) == 2 + 4 and len(two.pairs) == 2 + 8
    assert len(one.pairs) == len(set(one.pairs)) and all(i < j for i, j in one.pairs)


def test_schedule_follows_the_number_of_views() -> None:
    from server.splat.api import schedule
    from server.splat.config import TrainConfig

    # defaults: the demo (~43 training views) and fox (~59) keep what was measured on them
    assert schedule(TrainConfig(), 43) == (400, 50_000, 1.0) and schedule(TrainConfig(), 59) == (400, 50_000, 1.0)
    # a whole mission: 3 iterations a view, the budget grown in proportion past 390 views (a smaller max_gaussians,
    # for a quicker model, stays smaller)
    assert schedule(TrainConfig(), 784) == (2352, 100_513, (100 / 784) ** 0.5)
    assert schedule(TrainConfig(), 390).budget == 50_000 and schedule(TrainConfig(), 391).budget == 50_129
    assert schedule(TrainConfig(max_gaussians=30_000), 784).budget == 60_308
    assert schedule(TrainConfig(budget_views=0), 784).budget == 50_000
    assert schedule(TrainConfig(), 133).iterations == 400 and schedule(TrainConfig(), 134).iterations == 402
    # the budget follows the training pixels: 8 photos at 512x341 (entry) get 14k a megapixel, a mission's 784
    # views of 320x240 (60 Mpx) are not bounded by it
    assert schedule(TrainConfig(), 8, 8 * 512 * 341).budget == 19_555
    assert schedule(TrainConfig(), 784, 784 * 320 * 240).budget == 100_513
    assert schedule(TrainConfig(gaussians_per_megapixel=0), 8, 8 * 512 * 341).budget == 50_000
    cfg = TrainConfig(iterations_per_view=1.5, gaussians_per_view=400, max_gaussians_cap=200_000, lr_views=0,
                      budget_views=0)
    assert schedule(cfg, 40) == (400, 50_000, 1.0) and schedule(cfg, 300) == (450, 120_000, 1.0)
    assert schedule(cfg, 700) == (1050, 200_000, 1.0)
    for name in ("gaussians_per_megapixel", "iterations_per_view", "max_gaussians", "budget_views"):  # refused
        with pytest.raises(InputError, match=f"train: {name} -1 must not be negative"):
            schedule(TrainConfig(**{name: -1}), 40)


def test_keep_inliers_holds_keyframes_back_on_a_dense_stream() -> None:
    from edge.selector import MatchSelector
    from shared.datasets import open_dataset
    from shared.selection import SelectorConfig

    ds = open_dataset(FLIGHT)
    frames = [(ds.image(i), ds.names[i]) for i in range(len(ds))]
    counts = {}
    for keep in (0, 150):
        s = MatchSelector(SelectorConfig(keep_inliers=keep))
        for img, n in frames:
            s.add_frame(img, n)
        counts[keep] = (len(s.keyframes), s.pair_set().is_connected())
    assert counts[150][0] < counts[0][0] and counts[150][1], counts
