"""Global alignment (Eq. 10): known answers on synthetic pointmaps, priors, pair-graph errors, the output
contract, and both routes on fox."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from benchmarks.priors import noisy_priors, with_noisy_odometry
from server.align.api import (
    align_dataset,
    align_pointmaps,
    check_pair_graph,
    read_alignment,
    write_alignment,
)
from server.align.config import AlignConfig
from server.align.global_align import global_align, weighted_umeyama
from server.views import View
from shared.camera import Camera
from shared.config import override
from shared.errors import InputError
from shared.metrics import ate, umeyama_sim3
from shared.pairs import PairSet, sliding_window_pairs
from tests.contract import check_contract
from tests.synthetic_scene import exact_pointmaps, render, ring_cameras

CAM = Camera(32, 24, 30.0, 30.0, 15.5, 11.5)


def _rand_rot(rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_weighted_umeyama_against_references():
    rng = np.random.default_rng(0)
    src = rng.normal(size=(50, 3))
    r, s, t = _rand_rot(rng), 2.5, rng.normal(size=3)
    dst = s * src @ r.T + t + rng.normal(0, 0.01, (50, 3))
    s1, r1, t1 = weighted_umeyama(src, dst, np.ones(50))
    s2, r2, t2 = umeyama_sim3(src, dst)
    assert abs(s1 - s2) < 1e-12 and np.abs(r1 - r2).max() < 1e-12 and np.abs(t1 - t2).max() < 1e-12
    w = rng.integers(1, 4, 50)
    s3, r3, t3 = weighted_umeyama(src, dst, w.astype(float))
    s4, r4, t4 = umeyama_sim3(np.repeat(src, w, 0), np.repeat(dst, w, 0))  # brute force: duplicated points
    assert abs(s3 - s4) < 1e-10 and np.abs(r3 - r4).max() < 1e-10 and np.abs(t3 - t4).max() < 1e-10


def _pose_errors(est: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    m = ate(est, gt)
    return m["ate"], m["rre_deg"]


def test_eq10_recovers_random_poses_and_scales():
    rng = np.random.default_rng(3)
    gt = ring_cameras(8, seed=3)
    pairs = sliding_window_pairs(8, 2) + [(0, 7)]
    scales = np.exp(rng.normal(0, 0.7, len(pairs)))
    pms = exact_pointmaps(CAM, gt, pairs, scales)
    al = global_align(8, pms, [CAM] * 8, config=override(AlignConfig(), {"solver.stride": 2}), progress=False)
    assert al.registered.all()
    a, r = _pose_errors(al.c2w, gt)
    assert a < 1e-3 and np.radians(r) < 1e-3
    # the pair scales undo the random ones up to one global factor
    prod = np.array([s for s, _, _ in al.sim3]) * scales
    assert np.std(np.log(prod)) < 1e-3


def _noisy(pms, rng, sigma=0.01, outliers=0.02):  # noqa: ANN001, ANN202
    for p in pms:
        for pts in (p.pts_i, p.pts_j):
            pts *= 1 + rng.normal(0, sigma, pts.shape[:2])[..., None]
            out = rng.random(pts.shape[:2]) < outliers
            pts[out] *= 3.0
    return pms


def test_eq10_noisy_pointmaps_robust():
    rng = np.random.default_rng(4)
    gt = ring_cameras(8, seed=4)
    pairs = sliding_window_pairs(8, 3)
    pms = _noisy(exact_pointmaps(CAM, gt, pairs, np.exp(rng.normal(0, 0.5, len(pairs)))), rng)
    for p in pms:  # drop the exact relative poses: the aligner finds them by PnP
        p.T_ij = None
    al = global_align(8, pms, [CAM] * 8, config=override(AlignConfig(), {"solver.stride": 1}), progress=False)
    a, r = _pose_errors(al.c2w, gt)
    assert a < 0.01 and r < 0.5
    assert al.cost[-1] <= al.cost[0] * (1 + 1e-9)


def test_closed_form_and_adam_agree():
    """Reference beside fast: DUSt3R's Adam (300 steps, cosine, lr 0.01) and the closed-form sweeps reach the same
    poses on a small noisy problem, and the closed form reaches an Eq. 10 cost no higher than Adam's."""
    rng = np.random.default_rng(5)
    gt = ring_cameras(4, seed=5)
    pairs = sliding_window_pairs(4, 2)
    cam = Camera(16, 12, 15.0, 15.0, 7.5, 5.5)
    pms = _noisy(exact_pointmaps(cam, gt, pairs, np.exp(rng.normal(0, 0.3, len(pairs)))), rng, 0.01, 0.0)
    closed = global_align(4, pms, [cam] * 4, config=override(AlignConfig(), {"solver.stride": 1}), progress=False)
    adam = global_align(4, pms, [cam] * 4, progress=False,
                        config=override(AlignConfig(), {"solver.stride": 1, "solver.method": "adam"}))
    a1, _ = _pose_errors(closed.c2w, gt)
    a2, _ = _pose_errors(adam.c2w, gt)
    assert a1 < 0.01 and a2 < 0.01
    c1 = ate(closed.c2w, adam.c2w)["ate"]
    assert c1 < 0.01
    assert closed.cost[-1] <= adam.cost[-1] * 1.05


def test_priors_pull_a_perturbed_reconstruction_back():
    import cv2

    rng = np.random.default_rng(6)
    gt = ring_cameras(10, arc=3.0, seed=6)
    pms = exact_pointmaps(CAM, gt, sliding_window_pairs(10, 1))
    # perturb: each pair's relative pose is off by ~2 deg (view j's points and pose rotate about camera i), so the
    # chain drifts
    for p in pms:
        r = np.eye(4)
        r[:3, :3] = cv2.Rodrigues(rng.normal(0, np.radians(2.0), 3))[0]
        p.pts_j[:] = p.pts_j @ r[:3, :3].T
        p.T_ij = r @ p.T_ij
    cfg = override(AlignConfig(), {"solver.stride": 1, "priors.noise_pos": 0.002, "priors.drift_pos": 0.0,
                                   "priors.noise_rot_deg": 0.2, "priors.drift_rot_deg": 0.0})
    free = global_align(10, pms, [CAM] * 10, config=cfg, progress=False)
    pri = noisy_priors(gt, cfg)
    held = global_align(10, pms, [CAM] * 10, priors=pri, prior_weight=1.0, config=cfg, progress=False)
    a_free, r_free = _pose_errors(free.c2w, gt)
    a_held, r_held = _pose_errors(held.c2w, gt)
    assert a_held < 0.5 * a_free and r_held < 0.5 * r_free
    assert a_held < _pose_errors(pri, gt)[0]  # better than the priors alone
    # with priors the reconstruction is in the priors' (metric) frame: no Sim(3) needed
    assert np.abs(held.c2w[:, :3, 3] - gt[:, :3, 3]).max() < 0.1


def test_priors_register_a_disconnected_graph():
    gt = ring_cameras(6, seed=7)
    pms = exact_pointmaps(CAM, gt, [(0, 1), (1, 2), (3, 4), (4, 5)])
    free = global_align(6, pms, [CAM] * 6, config=override(AlignConfig(), {"solver.stride": 2}), progress=False)
    assert free.registered.sum() == 3 and len(free.components) == 2
    cfg = override(AlignConfig(), {"solver.stride": 2, "priors.noise_pos": 0.001, "priors.drift_pos": 0.0,
                                   "priors.noise_rot_deg": 0.1, "priors.drift_rot_deg": 0.0})
    held = global_align(6, pms, [CAM] * 6, priors=noisy_priors(gt, cfg), config=cfg, progress=False)
    assert held.registered.all()
    assert _pose_errors(held.c2w, gt)[0] < 0.01


def test_priors_gate_an_aliased_pair():
    """A self-consistent but wrong metric pair (view j's points and pose shifted 'one shelf bay' along x) is dropped
    with priors, not averaged in; without the gate it drags the views off."""
    gt = ring_cameras(8, seed=11)
    pairs = sliding_window_pairs(8, 2)
    pms = exact_pointmaps(CAM, gt, pairs)
    for p in pms:
        p.metric = True
    k = pairs.index((2, 4))
    shift = np.array([1.5, 0.0, 0.0])  # in camera 2's frame, ~25% of the ring's extent
    pms[k].pts_j[:] = pms[k].pts_j + shift
    pms[k].T_ij = pms[k].T_ij.copy()
    pms[k].T_ij[:3, 3] += shift
    # from the spanning tree the wrong pair drags the views off (from the priors, the default here, much less)
    cfg = override(AlignConfig(), {"solver.stride": 2, "priors.noise_pos": 0.001, "priors.drift_pos": 0.0,
                                   "priors.noise_rot_deg": 0.1, "priors.drift_rot_deg": 0.0, "solver.init": "tree"})
    pri = noisy_priors(gt, cfg)
    held = global_align(8, pms, [CAM] * 8, priors=pri, config=cfg, progress=False)
    assert (2, 4) in held.dropped and len(held.dropped) == 1
    loose = global_align(8, pms, [CAM] * 8, priors=pri, config=override(cfg, {"gates.prior": False}),
                         progress=False)
    assert (2, 4) not in loose.dropped
    assert _pose_errors(held.c2w, gt)[0] < 0.5 * _pose_errors(loose.c2w, gt)[0]
    assert _pose_errors(held.c2w, gt)[0] < 0.005


def test_metric_pairs_with_priors_start_at_the_priors():
    """The depth route with odometry starts the sweeps at the priors, not a spanning tree (warehouse:0: the Eq. 10
    cost 0.00307 against 0.00313 in 39 sweeps instead of 60; README "Whole missions")."""
    gt = ring_cameras(10, arc=3.0, seed=9)
    pms = exact_pointmaps(CAM, gt, sliding_window_pairs(10, 2))
    for p in pms:
        p.metric = True
    cfg = override(AlignConfig(), {"solver.stride": 2, "priors.noise_pos": 0.002, "priors.drift_pos": 0.0,
                                   "priors.noise_rot_deg": 0.2, "priors.drift_rot_deg": 0.0})
    pri = noisy_priors(gt, cfg)
    tree = global_align(10, pms, [CAM] * 10, priors=pri, config=override(cfg, {"solver.init": "tree"}),
                        progress=False)
    auto = global_align(10, pms, [CAM] * 10, priors=pri, config=cfg, progress=False)
    assert auto.cost[-1] <= tree.cost[-1] and len(auto.cost) <= len(tree.cost)
    assert (auto.init, tree.init) == ("priors", "tree")  # what ran, not what was asked for
    assert _pose_errors(auto.c2w, gt)[0] < _pose_errors(pri, gt)[0]
    assert _pose_errors(auto.c2w, gt)[0] <= 1.1 * _pose_errors(tree.c2w, gt)[0]
    with pytest.raises(InputError, match="init priors needs pose priors"):
        global_align(10, pms, [CAM] * 10, config=override(cfg, {"solver.init": "priors"}), progress=False)
    for p in pms:
        p.metric = False
    with pytest.raises(InputError, match="metric pairs"):
        global_align(10, pms, [CAM] * 10, priors=pri, config=override(cfg, {"solver.init": "priors"}),
                     progress=False)
    with pytest.raises(InputError, match="solver.init 'sphere'"):
        global_align(10, pms, [CAM] * 10, priors=pri, config=override(cfg, {"solver.init": "sphere"}),
                     progress=False)


def test_noisy_priors_seeded():
    gt = ring_cameras(20, seed=8)
    a, b = noisy_priors(gt), noisy_priors(gt)
    assert np.array_equal(a, b)
    c = gt[:, :3, 3]
    diag = np.linalg.norm(c.max(0) - c.min(0))
    err = np.linalg.norm(a[:, :3, 3] - c, axis=1) / diag
    assert 0 < err.mean() < 0.1
    assert not np.array_equal(noisy_priors(gt, override(AlignConfig(), {"priors.seed": 1})), a)


def test_pair_graph_errors():
    with pytest.raises(InputError, match="pair graph is empty"):
        check_pair_graph(PairSet(["a.png", "b.png"], []))
    with pytest.raises(InputError, match=r"disconnected: 2 components \[a.png, b.png\]; \[c.png, d.png\]"):
        check_pair_graph(PairSet(["a.png", "b.png", "c.png", "d.png"], [(0, 1), (2, 3)]))
    gt = ring_cameras(4, seed=9)
    views = [View(f"{k}.png", np.zeros((24, 32, 3), np.float32), CAM, None, gt[k]) for k in range(4)]
    with pytest.raises(InputError, match="disconnected"):
        align_pointmaps(views, exact_pointmaps(CAM, gt, [(0, 1), (2, 3)]), progress=False)
    with pytest.raises(InputError, match="empty"):
        align_pointmaps(views, [], progress=False)
    bad = exact_pointmaps(CAM, gt, [(0, 1), (1, 2), (2, 3)])
    bad[1].pts_j[3, 4, 1] = np.nan
    with pytest.raises(InputError, match=r"pair \(1.png, 2.png\): pts_j contains NaN"):
        align_pointmaps(views, bad, progress=False)
    with pytest.raises(InputError, match="--poses 'maybe'"):
        align_pointmaps(views, exact_pointmaps(CAM, gt, [(0, 1), (1, 2), (2, 3)]), poses="maybe", progress=False)
    with pytest.raises(InputError, match=r"align.solver.tol_deg -1.0 must not be negative"):
        align_pointmaps(views, exact_pointmaps(CAM, gt, [(0, 1), (1, 2), (2, 3)]),
                        config=override(AlignConfig(), {"solver.tol_deg": -1.0}), progress=False)


def test_align_pointmaps_output_contract(tmp_path):
    cam = Camera(48, 36, 45.0, 45.0, 23.5, 17.5)
    gt = ring_cameras(5, seed=10)
    views = [View(f"img/{k:04d}.png", render(cam, gt[k])[0], cam, None, gt[k]) for k in range(5)]
    pms = exact_pointmaps(cam, gt, sliding_window_pairs(5, 2), np.linspace(0.5, 2.0, 7))
    res = align_pointmaps(views, pms, "none", override(AlignConfig(), {"solver.stride": 2, "fusion.voxel": 0.01}),
                          progress=False)
    assert res.stats["n_registered"] == 5 and res.stats["ate"] < 1e-3
    assert len(res.points) > 100 and res.colors.shape == res.points.shape
    write_alignment(res, tmp_path)
    check_contract("align", tmp_path)
    back = read_alignment(tmp_path)
    assert back.names == res.names
    np.testing.assert_allclose(back.c2w, res.c2w, atol=1e-9)
    assert back.cameras[0] == res.cameras[0]
    np.testing.assert_allclose(back.points, res.points, atol=1e-4)
    assert back.stats["route"] == "pointmaps"


def test_sfm_route_on_fox(fox_dir, tmp_path):
    from shared.datasets import open_dataset

    ds = open_dataset(fox_dir)
    names = ds.names[:24:3]
    res = align_dataset(ds, PairSet(names, sliding_window_pairs(len(names), 3)),
                        AlignConfig(route="sfm", max_size=384), progress=False)
    s = res.stats
    assert s["n_registered"] == len(names) and s["ate"] < 0.01, s
    assert len(res.points) > 1000
    write_alignment(res, tmp_path)
    check_contract("align", tmp_path)


def test_sfm_is_repeatable(fox_dir):
    """Two SfM runs on the same views give the same poses and points, bit for bit (``repeatable``: seeded, one
    thread; threaded mapping moved entry's poses by up to 0.76 between runs)."""
    from server.align.sfm import run_sfm
    from server.views import load_views
    from shared.datasets import open_dataset

    ds = open_dataset(fox_dir)
    views = load_views(ds, ds.names[:24:3], 384, progress=False)
    a, b = (run_sfm(views, sliding_window_pairs(len(views), 3), progress=False) for _ in range(2))
    assert a.registered.all() and np.array_equal(a.registered, b.registered)
    assert np.array_equal(a.c2w, b.c2w) and np.array_equal(a.points, b.points)


def test_cli_align_sfm(fox_dir, tmp_path):
    from shared.datasets import open_dataset

    names = open_dataset(fox_dir).names[:10:2]
    PairSet(names, sliding_window_pairs(len(names), 2)).save(tmp_path / "pairs.json")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "exploregs", "align", str(fox_dir), "--out", str(out), "--pairs",
                        str(tmp_path / "pairs.json"), "--route", "sfm", "--max-size", "320", "--views", "keyframes",
                        "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    check_contract("align", out)
    assert len(json.loads((out / "transforms.json").read_text())["frames"]) == len(names)
    bad = subprocess.run([sys.executable, "-m", "exploregs", "align", str(fox_dir), "--out", str(out), "--pairs",
                          str(tmp_path / "missing.json")], capture_output=True, text=True)
    assert bad.returncode == 2 and "missing.json" in bad.stderr


def test_cli_align_plain_folder_poses_every_image(fox_dir, tmp_path):
    """A plain image folder (no poses, no pairs.json): ``align`` poses every image by default, not only the
    selector's keyframes; whatever got no pose is named in align.json and on stderr."""
    import shutil

    src = sorted((fox_dir / "images").iterdir())[:16:2]
    folder = tmp_path / "photos"
    folder.mkdir()
    for f in src:
        shutil.copy(f, folder / f.name)
    meta = json.loads((fox_dir / "transforms.json").read_text())
    (folder / "camera.json").write_text(json.dumps({k: meta[k] for k in ("fl_x", "fl_y", "cx", "cy", "w", "h")}))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "exploregs", "align", str(folder), "--out", str(out), "--max-size",
                        "320", "--quiet"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    check_contract("align", out)
    s = json.loads((out / "align.json").read_text())
    posed = [fr["file_path"] for fr in json.loads((out / "transforms.json").read_text())["frames"]]
    assert s["views"] == "all" and s["n_views"] == len(src), s
    assert sorted(posed + s["views_unposed"]) == sorted(f.name for f in src), (posed, s["views_unposed"])
    assert all(n in r.stderr for n in s["views_unposed"])
    assert len(posed) == len(src) and s["n_registered"] == len(src), s  # consecutive fox frames all register


def test_sfm_priors_register_low_overlap_fox(fox_dir):
    """Every 10th fox frame (7 views, low overlap) with noisy drifting priors: every view constrained by the
    images (not just placed at its prior) and the ATE well under the priors' own."""
    from shared.datasets import open_dataset

    ds = with_noisy_odometry(open_dataset(fox_dir).subset(list(range(0, 67, 10))))
    res = align_dataset(ds, PairSet(ds.names, sliding_window_pairs(len(ds), 5)),
                        AlignConfig(route="sfm", poses="prior"), progress=False)
    s = res.stats
    assert s["n_registered"] == 7 and s["n_placed_by_prior"] == 0, s
    # the issue's target (<= 1%) and well under the priors' own 0.82% (multithreaded pycolmap runs differed, before
    # the SfM was made repeatable: usually 0.17-0.18%, once 0.47% in about ten runs under load)
    assert s["ate"] < 0.01 and s["ate"] < 0.75 * s["prior_metrics"]["ate"], s


def test_sfm_priors_unregistered_views_are_placed_not_registered(fox_dir, tmp_path):
    """Two of 7 fox views replaced by noise: SfM cannot register them, the priors place them, and the counts and
    the two ATEs say so (the noise views are not among the registered)."""
    import dataclasses

    from shared.datasets import open_dataset
    from shared.images import save_image

    ds = with_noisy_odometry(open_dataset(fox_dir).subset(list(range(0, 67, 10))))
    rng = np.random.default_rng(0)
    frames = list(ds.frames)
    for k in (2, 5):
        cam = frames[k].camera
        path = tmp_path / f"noise{k}.png"
        save_image(path, rng.random((cam.height, cam.width, 3)).astype(np.float32))
        frames[k] = dataclasses.replace(frames[k], path=path)
    ds = dataclasses.replace(ds, frames=frames)
    res = align_dataset(ds, PairSet(ds.names, sliding_window_pairs(len(ds), 5)),
                        AlignConfig(route="sfm", poses="prior"), progress=False)
    s = res.stats
    assert s["n_views"] == 7 and s["n_registered"] + s["n_placed_by_prior"] == 7, s
    assert {ds.names[2], ds.names[5]} <= set(s["views_placed_by_prior"]), s
    assert s["n_registered"] <= 5 and len(res.names) == 7, s  # every view keeps a pose, not every one registered
    assert s["ate"] == s["ate_all"] and s["ate_estimated"] is not None and s["ate_estimated"] != s["ate_all"], s


def test_retrieval_pairs_and_similarity():
    from server.align.sfm import retrieval_similarity, retrieval_similarity_reference
    from shared.pairs import retrieval_pairs

    rng = np.random.default_rng(0)
    base = rng.normal(size=(400, 128)).astype(np.float32)
    other = rng.normal(size=(400, 128)).astype(np.float32)
    noisy = base + rng.normal(0, 0.05, base.shape).astype(np.float32)
    sim = retrieval_similarity([base, other, noisy, other + 1], [0], n_top=300)
    assert sim[0, 2] > 250 and sim[0, 1] < 30 and sim[0, 0] == 0
    assert retrieval_pairs(sim, [0], [(0, 3)], 2) == [(0, 1), (0, 2)]
    # the one-product-per-query form against OpenCV's brute-force matcher, on descriptors with near-duplicates
    descs = [base, other, noisy, other + 1, base[:1], np.zeros((0, 128), np.float32),
             np.vstack([noisy[:150], other[:150]]),
             np.roll(base, -100, 0) + rng.normal(0, 0.2, base.shape).astype(np.float32)]
    q = [0, 2, 4, 6]
    fast = retrieval_similarity(descs, q, n_top=200)
    np.testing.assert_array_equal(fast, retrieval_similarity_reference(descs, q, n_top=200))
    assert fast[0, 2] > 150 and fast[0, 6] > 100 and fast[1, 7] > 50
    only = retrieval_similarity(descs, q, n_top=200, candidates=[2, 7])
    np.testing.assert_array_equal(only[:, [2, 7]], fast[:, [2, 7]])
    assert not only[:, [0, 1, 3, 4, 5, 6]].any()


def test_fusion_cleans_the_cloud():
    from server.align.fusion import clean_cloud, clean_cloud_open3d, fuse_pointmaps
    from server.pointmaps.base import PairPointmap

    rng = np.random.default_rng(1)
    pts = rng.uniform(-1, 1, (5000, 3))
    pts = np.vstack([pts, [[50.0, 50.0, 50.0]]])  # one far outlier
    p, c, conf = clean_cloud(pts, np.full(pts.shape, 0.5), np.ones(len(pts)), voxel=0.02, neighbors=20)
    assert np.abs(p).max() < 2 and len(p) < len(pts) and np.allclose(c, 0.5) and np.allclose(conf, 1.0)
    # the same cloud as open3d's voxel grid and outlier removal (its voxels in hash order), on a cloud with
    # clusters and stragglers so that both steps remove something
    blob = np.vstack([rng.normal(0, 0.05, (3000, 3)), rng.normal(1, 0.2, (3000, 3)), rng.uniform(-3, 3, (60, 3))])
    col, cf = rng.uniform(0, 1, blob.shape), rng.uniform(0.3, 1, len(blob))
    ours = clean_cloud(blob, col, cf, voxel=0.01, neighbors=20, std_ratio=1.0)
    ref = clean_cloud_open3d(blob, col, cf, voxel=0.01, neighbors=20, std_ratio=1.0)
    assert 1000 < len(ours[0]) < 6060 and len(ours[0]) == len(ref[0])
    order = [np.lexsort(x[0].T) for x in (ours, ref)]
    for a, b in zip(ours, ref, strict=True):
        np.testing.assert_allclose(a[order[0]], b[order[1]], atol=1e-12)
    # confidence threshold: only the confident half of a pointmap survives, transformed by its pair's Sim(3)
    gx, gy = np.meshgrid(np.linspace(-1, 1, 20), np.linspace(-1, 1, 20), indexing="ij")
    x = np.stack([gx, gy, np.full((20, 20), 3.0)], -1)
    cf = np.zeros((20, 20))
    cf[:10] = 1.0
    pm = PairPointmap(0, 1, x, x.copy(), cf, np.zeros((20, 20)))
    img = np.full((20, 20, 3), 0.25, np.float32)
    out, col, _ = fuse_pointmaps([img, img], [pm], [(2.0, np.eye(3), np.array([0.0, 0.0, 1.0]))], 0.5, 0.0, 1, 0,
                                 progress=False)
    assert len(out) == 200 and np.allclose(out[:, 2], 7.0) and np.allclose(col, 0.25)


def _irls_per_side(prob, m: int) -> dict:  # noqa: ANN001 - a _Problem
    """The solver's flat IRLS weights as the per-pair, per-side arrays they stand for (0 where no confidence)."""
    out, k = {}, 0
    for e in prob.edges:
        for side, c in (("i", e.ci), ("j", e.cj)):
            out[id(e), side] = np.zeros(m)
            out[id(e), side][c > 0] = prob.irls[k:k + int((c > 0).sum())]
            k += int((c > 0).sum())
    return out


def test_batched_sweeps_match_per_pair_fits():
    """The closed solver's sweeps run on all pairs at once: each view's chi is the confidence x IRLS-weighted mean
    of its pairs' moved points, the cost is Eq. 10's, and each pair's new Sim(3) is :func:`weighted_umeyama` of its
    points to chi (points of zero confidence, and pixels no pair sees, weigh nothing), with and without priors."""
    from server.align.global_align import _apply, _Edge, _Problem

    rng = np.random.default_rng(7)
    n, m = 5, 40
    pairs = [(0, 1), (1, 2), (2, 3), (3, 4), (0, 2), (1, 4)]
    priors = np.stack([np.eye(4)] * n)
    for p in priors:
        p[:3, :3], p[:3, 3] = _rand_rot(rng), rng.normal(size=3)
    for pri in (None, priors):
        edges = []
        for i, j in pairs:
            ci, cj = rng.random(m) * (rng.random(m) > 0.3), rng.random(m) * (rng.random(m) > 0.3)
            ci[:3] = 0.0  # pixels 0-2 of every view: no pair sees them
            cj[:3] = 0.0
            t_ij = np.eye(4)
            t_ij[:3, :3], t_ij[:3, 3] = _rand_rot(rng), rng.normal(size=3)
            e = _Edge(i, j, rng.normal(size=(m, 3)), rng.normal(size=(m, 3)), ci, cj, t_ij, 1.0, 5.0,
                      float(np.exp(rng.normal(0, 0.3))), _rand_rot(rng), rng.normal(size=3))
            edges.append(e)
        prob = _Problem(n, edges, [m] * n, pri, 0.7, AlignConfig())
        prob.irls = rng.random(len(prob.flat.c)) + 0.5

        irls = _irls_per_side(prob, m)
        prob.update_chi()
        for v in range(n):
            num, den = np.zeros((m, 3)), np.zeros(m)
            for e in edges:
                for vv, x, c, side in ((e.i, e.xi, e.ci, "i"), (e.j, e.xj, e.cj, "j")):
                    if vv == v:
                        num += (c * irls[id(e), side])[:, None] * _apply(e.s, e.r, e.t, x)
                        den += c * irls[id(e), side]
            ok = den > 0
            assert np.allclose(prob.chi[v][ok], num[ok] / den[ok, None], atol=1e-12)
            assert np.allclose(prob.chi_w[v], den) and not ok[:3].any()
        cost = prob.residuals()
        tot = sum(float((c * np.linalg.norm(prob.chi[v] - _apply(e.s, e.r, e.t, x), axis=1)).sum())
                  for e in edges for v, x, c in ((e.i, e.xi, e.ci), (e.j, e.xj, e.cj)))
        assert abs(cost - tot / sum(float(e.ci.sum() + e.cj.sum()) for e in edges)) < 1e-12
        irls = _irls_per_side(prob, m)  # refreshed by the cost: 1 / max(r, delta)
        r0 = np.linalg.norm(prob.chi[edges[0].i] - _apply(edges[0].s, edges[0].r, edges[0].t, edges[0].xi), axis=1)
        assert np.allclose(irls[id(edges[0]), "i"][edges[0].ci > 0], 1 / np.maximum(r0, prob.delta)[edges[0].ci > 0])
        want = []
        for e in edges:
            src = np.vstack([e.xi[e.ci > 0], e.xj[e.cj > 0]])
            dst = np.vstack([prob.chi[e.i][e.ci > 0], prob.chi[e.j][e.cj > 0]])
            w = np.concatenate([(e.ci * irls[id(e), "i"])[e.ci > 0], (e.cj * irls[id(e), "j"])[e.cj > 0]])
            if pri is not None:  # the priors' pseudo-points: both centres and a point along each axis
                length = float(np.median(np.linalg.norm(e.xi[e.ci > 0], axis=1)))
                mass = float(w.sum())
                for cam_r, cam_t, p in ((np.eye(3), np.zeros(3), pri[e.i]), (e.t_ij[:3, :3], e.t_ij[:3, 3], pri[e.j])):
                    src = np.vstack([src, cam_t, cam_t + length * cam_r.T])
                    dst = np.vstack([dst, p[:3, 3], p[:3, 3] + e.s * length * p[:3, :3].T])
                    w = np.concatenate([w, [0.7 * mass / 2], [0.7 * AlignConfig().priors.rot_share * mass / 6] * 3])
            want.append(weighted_umeyama(src, dst, w))
        prob.update_edges()
        for e, (s, r, t) in zip(edges, want, strict=True):
            assert abs(e.s - s) < 1e-9 and np.abs(e.r - r).max() < 1e-9 and np.abs(e.t - t).max() < 1e-9
