"""Dataset readers and writers: transforms.json, COLMAP text, image folders; bad input is named."""

import json

import numpy as np
import pytest

from shared.camera import Camera, look_at
from shared.datasets import (
    open_dataset,
    read_colmap_text,
    read_points_ply,
    read_transforms,
    write_colmap_text,
    write_points_ply,
    write_transforms,
)
from shared.errors import InputError
from shared.images import load_image, save_depth, save_image
from shared.pairs import PairSet


def make_scene(tmp_path, n=4, with_depth=False):
    rng = np.random.default_rng(1)
    names, poses = [], []
    cam = Camera(32, 24, 30.0, 30.0, 16.0, 12.0)
    for i in range(n):
        img = rng.random((24, 32, 3)).astype(np.float32)
        save_image(tmp_path / "images" / f"{i:03d}.png", img)
        if with_depth:
            save_depth(tmp_path / "depth" / f"{i:03d}.png", np.full((24, 32), 1.5))
        names.append(f"images/{i:03d}.png")
        poses.append(look_at([np.cos(i), np.sin(i), 0.5], [0, 0, 0]))
    return names, np.stack(poses), [cam] * n


def test_transforms_round_trip(tmp_path):
    names, poses, cams = make_scene(tmp_path, with_depth=True)
    write_transforms(tmp_path / "transforms.json", names, poses, cams,
                     extra={"depth_unit_scale_factor": 0.001},
                     depth_names=[n.replace("images", "depth") for n in names])
    ds = open_dataset(tmp_path)
    assert ds.kind == "transforms" and ds.names == names
    assert np.allclose(ds.poses(), poses)
    assert ds.camera(0) == cams[0]
    assert ds.has_depth and np.allclose(ds.depth(1), 1.5, atol=1e-3)
    assert ds.image(2).shape == (24, 32, 3)
    assert ds.camera(0, max_size=16).width == 16


def test_colmap_round_trip(tmp_path):
    names, poses, cams = make_scene(tmp_path)
    pts = np.random.default_rng(0).normal(size=(10, 3))
    write_colmap_text(tmp_path / "sparse" / "0", names, poses, cams, pts)
    ds = read_colmap_text(tmp_path)
    assert ds.kind == "colmap"
    assert sorted(ds.names) == sorted(names)
    order = [names.index(n) for n in ds.names]
    assert np.allclose(ds.poses(), poses[order], atol=1e-9)
    assert ds.frames[0].camera.fx == pytest.approx(30.0)
    lines = [ln for ln in (tmp_path / "sparse/0/points3D.txt").read_text().splitlines() if not ln.startswith("#")]
    assert len(lines) == 10


def test_fox_reads_as_opencv(fox_dir):
    ds = read_transforms(fox_dir / "transforms.json")
    assert len(ds) == 67 and ds.has_poses and not ds.has_depth
    cam = ds.camera(0, 512)
    assert (cam.width, cam.height) == (288, 512) and cam.has_distortion
    # OpenCV +z axes of all cameras point at the object near the origin (README: ~6.3 units ahead).
    c2w = ds.poses()
    to_origin = -c2w[:, :3, 3] / np.linalg.norm(c2w[:, :3, 3], axis=1, keepdims=True)
    assert np.mean(np.sum(c2w[:, :3, 2] * to_origin, axis=1)) > 0.95


def test_image_folder_needs_intrinsics(tmp_path, tum_dir):
    with pytest.raises(InputError, match="intrinsics"):
        open_dataset(tum_dir)
    ds = open_dataset(tum_dir, "535.4,539.2,320.1,247.6")
    assert len(ds) == 17 and not ds.has_poses
    assert ds.names == sorted(ds.names)
    with pytest.raises(InputError, match="expected"):
        open_dataset(tum_dir, "1,2,3")


def test_bad_inputs_are_named(tmp_path):
    with pytest.raises(InputError, match="not found"):
        open_dataset(tmp_path / "nope")
    (tmp_path / "transforms.json").write_text("{not json")
    with pytest.raises(InputError, match="transforms.json"):
        open_dataset(tmp_path)
    (tmp_path / "transforms.json").write_text(json.dumps({"frames": [{"file_path": "a.png"}]}))
    with pytest.raises(InputError, match="a.png"):
        open_dataset(tmp_path)
    (tmp_path / "broken.png").write_bytes(b"\x89PNG garbage")
    with pytest.raises(InputError, match="broken.png"):
        load_image(tmp_path / "broken.png")
    with pytest.raises(InputError, match="missing.png"):
        load_image(tmp_path / "missing.png")


def test_ply_and_pairs_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    pts, cols = rng.normal(size=(50, 3)), rng.random((50, 3))
    write_points_ply(tmp_path / "p.ply", pts, cols)
    p2, c2 = read_points_ply(tmp_path / "p.ply")
    assert np.allclose(p2, pts, atol=1e-6) and np.allclose(c2, cols, atol=1 / 255)
    ps = PairSet(["a", "b", "c", "d"], [(1, 0), (1, 2), (0, 1)], "bow", {"tau": 0.03}, 1.5)
    assert ps.pairs == [(0, 1), (1, 2)]
    assert ps.components() == [[0, 1, 2], [3]] and not ps.is_connected()
    ps.save(tmp_path / "pairs.json")
    back = PairSet.load(tmp_path)
    assert back.pairs == ps.pairs and back.keyframes == ps.keyframes and back.params == {"tau": 0.03}
    with pytest.raises(InputError, match="out of range"):
        PairSet(["a"], [(0, 3)])


def test_pose_graph_attaches_frames_then_bridges():
    """The one policy of run's select stage and ``align --align.views all``: frames attached to the keyframes
    beside them in flight order, then the components joined along the flight (the bridging pairs counted)."""
    from shared.pairs import pose_graph, strategy_pairs

    order = [f"f{i}" for i in range(7)]
    ps = PairSet(["f0", "f2", "f5", "f6"], [(0, 1), (2, 3)], "bow", {})  # two components: f0-f2, f5-f6
    out, bridged = pose_graph(ps, order)
    assert bridged == 1 and out.keyframes == ps.keyframes and out.pairs == [(0, 1), (1, 2), (2, 3)]
    out, bridged = pose_graph(ps, order, ["f1", "f3"])  # f1 between f0 and f2; f3 between f2 and f5: joins them
    assert out.keyframes == ["f0", "f1", "f2", "f3", "f5", "f6"] and bridged == 0 and out.is_connected()
    assert out.pairs == [(0, 1), (0, 2), (1, 2), (2, 3), (3, 4), (4, 5)] and out.extra["registered_test_views"]
    swin = strategy_pairs(order, "swin-2")
    assert pose_graph(swin, order) == (swin, 0)
