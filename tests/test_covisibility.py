"""Ground-truth covisibility: depth reprojection on a synthetic scene with known overlap, the epipolar
check on synthetic geometry and on fox, and the pair-graph measures on a hand-made case."""

from __future__ import annotations

import numpy as np
import pytest

import shared.covisibility as covis
from shared.camera import Camera, look_at
from shared.covisibility import (
    Covisibility,
    depth_covisibility,
    depth_share,
    evaluate_pairs,
    fundamental_from_poses,
    sampson_distance,
    sift_covisibility,
)
from shared.datasets import open_dataset, write_transforms
from shared.errors import InputError
from shared.images import save_depth, save_image

W, H, F, Z = 64, 48, 50.0, 4.0
CAM = Camera(W, H, F, F, (W - 1) / 2, (H - 1) / 2)


def _pose(tx: float) -> np.ndarray:
    m = np.eye(4)
    m[0, 3] = tx
    return m


def test_depth_share_fronto_parallel_shift() -> None:
    plane = np.full((H, W), Z)
    shift = 16  # pixels: tx = shift * Z / f
    a, b = _pose(0.0), _pose(shift * Z / F)
    assert depth_share(plane, CAM, a, plane, CAM, b) == pytest.approx((W - shift) / W)
    assert depth_share(plane, CAM, b, plane, CAM, a) == pytest.approx((W - shift) / W)
    assert depth_share(plane, CAM, a, plane, CAM, a) == pytest.approx(1.0)
    # an occluder in front of the plane in view b, columns 40..55: A's columns 56..63 land on it
    occ = plane.copy()
    occ[:, 40:56] = 2.0
    assert depth_share(plane, CAM, a, occ, CAM, b) == pytest.approx((W - shift - 8) / W)
    # invalid depth in a (zeros) does not count in the denominator
    holes = plane.copy()
    holes[:, :16] = 0.0
    assert depth_share(holes, CAM, a, plane, CAM, b) == pytest.approx(1.0)
    # looking away: nothing in front of camera b
    away = look_at([0, 0, 0], [0, 0, -1], up=[0, -1, 0])
    assert depth_share(plane, CAM, a, plane, CAM, away) == 0.0


def test_depth_covisibility_on_a_synthetic_dataset(tmp_path) -> None:
    shifts = [0, 8, 24, 56]  # pixels of image shift against frame 0
    names, depths, poses = [], [], []
    rng = np.random.default_rng(0)
    for k, s in enumerate(shifts):
        save_image(tmp_path / f"images/{k}.png", rng.random((H, W, 3)).astype(np.float32))
        save_depth(tmp_path / f"depth/{k}.png", np.full((H, W), Z))
        names.append(f"images/{k}.png")
        depths.append(f"depth/{k}.png")
        poses.append(_pose(s * Z / F))
    write_transforms(tmp_path / "transforms.json", names, np.stack(poses), [CAM] * 4, depth_names=depths)
    ds = open_dataset(tmp_path)
    cov = depth_covisibility(ds, max_size=None, progress=False)
    expect = np.array([[0 if i == j else max(0, W - abs(si - sj)) / W for j, sj in enumerate(shifts)]
                       for i, si in enumerate(shifts)])
    assert np.allclose(cov.strength, expect, atol=1e-9)
    assert cov.kind == "depth" and cov.threshold == 0.3
    assert cov.covisible[0, 2] and not cov.covisible[0, 3]  # 40/64 vs 8/64
    no_depth = open_dataset(tmp_path)
    for fr in no_depth.frames:
        fr.depth_path = None
    with pytest.raises(InputError, match="depth"):
        depth_covisibility(no_depth, progress=False)


def test_sampson_zero_on_true_correspondences() -> None:
    rng = np.random.default_rng(2)
    pts = rng.uniform([-1, -1, 3], [1, 1, 6], (50, 3))
    ca, cb = look_at([0, 0, 0], [0, 0, 4]), look_at([1.0, 0.2, 0.3], [0, 0, 4])
    cam = Camera(640, 480, 500, 500, 320, 240)

    def proj(c2w: np.ndarray) -> np.ndarray:
        w2c = np.linalg.inv(c2w)
        return cam.project(pts @ w2c[:3, :3].T + w2c[:3, 3])[0]

    xa, xb = proj(ca), proj(cb)
    f = fundamental_from_poses(cam, ca, cam, cb)
    assert np.all(sampson_distance(f, xa, xb) < 1e-6)
    fx = np.c_[xa, np.ones(50)] @ f.T  # epipolar lines in b; move each point along its line's normal
    n = fx[:, :2] / np.linalg.norm(fx[:, :2], axis=1, keepdims=True)
    d = sampson_distance(f, xa, xb + 5.0 * n)
    assert np.all(d > 1.0) and np.all(d <= 5.0 + 1e-6)


def test_sift_covisibility_on_fox_agrees_with_poses(fox_dir, tmp_path) -> None:
    ds = open_dataset(fox_dir).subset([0, 1, 40])
    cov = sift_covisibility(ds, max_size=320, n_features=800, cache_dir=tmp_path, progress=False)
    s = cov.strength
    assert s[0, 1] >= 100  # neighbours in the flight, 0.2 degrees apart
    assert s[0, 2] < 30 and s[1, 2] < 30  # the far side of the fox
    assert np.array_equal(s, s.T) and np.all(np.diag(s) == 0)
    wrong = open_dataset(fox_dir).subset([0, 1, 40])
    wrong.frames[1].c2w = wrong.frames[2].c2w  # a wrong pose kills the epipolar agreement
    assert sift_covisibility(wrong, max_size=320, n_features=800, progress=False).strength[0, 1] < 30
    covis._MEMO.clear()  # the file cache gives the same answer
    again = sift_covisibility(ds, max_size=320, n_features=800, cache_dir=tmp_path, progress=False)
    assert np.array_equal(again.strength, s)


def test_evaluate_pairs_known_answer() -> None:
    names = ["a", "b", "c", "d", "e"]
    s = np.zeros((5, 5))
    for (i, j), v in {(0, 1): 100, (1, 2): 90, (0, 2): 40, (2, 3): 80, (3, 4): 70, (1, 3): 35, (0, 4): 5}.items():
        s[i, j] = s[j, i] = v
    cov = Covisibility(names, s, 30.0, "sift", {})
    # keyframes a..e; pairs: a-b, b-c, c-d, d-e (all covisible), a-e (not)
    m = evaluate_pairs(names, [(0, 1), (1, 2), (2, 3), (3, 4), (0, 4)], cov)
    assert m["precision"] == pytest.approx(4 / 5)
    # top-2 covisible partners: a{b,c} 1/2, b{a,c} 2/2, c{b,d} 2/2, d{c,e} 2/2, e{d} 1/1
    assert m["neighbour_recall"] == pytest.approx((0.5 + 1 + 1 + 1 + 1) / 5)
    assert m["connected"] and m["pairs_per_keyframe"] == pytest.approx(1.0)
    sub = evaluate_pairs(["a", "b", "d", "e"], [(0, 1), (2, 3)], cov)
    assert not sub["connected"] and sub["components"] == 2 and sub["precision"] == 1.0
    with pytest.raises(InputError, match="zzz"):
        evaluate_pairs(["zzz"], [], cov)
