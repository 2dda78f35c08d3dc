"""A simulated flight of a few seconds through ``exploregs simulate``: frames, poses, pairs and mission on disk."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from exploregs.cli import main
from tests.contract import check_contract

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("flight")
    rc = main(["simulate", "--world", "warehouse", "--out", str(out), "--max-time", "12", "--seed", "1", "--quiet"])
    assert rc == 0
    return out


def test_flight_writes_a_mission_dataset(flight: Path):
    m = json.loads((flight / "mission.json").read_text())
    for k in ("coverage", "path_length_m", "flight_time_s", "n_frames", "n_keyframes", "collisions", "replan_ms_p95"):
        assert k in m
    assert m["collisions"] == 0
    assert m["n_frames"] >= 20 and 0.05 < m["coverage"] <= 1.0
    assert m["flight_time_s"] >= 12.0 - 1e-6
    assert len(list((flight / "images").glob("*.png"))) == m["n_frames"]
    assert len(list((flight / "depth").glob("*.png"))) == m["n_frames"]
    assert (flight / "map.png").stat().st_size > 1000
    check_contract("simulate", flight)


def test_flight_records_its_settings_for_a_rerun(flight: Path, tmp_path: Path):
    """config.json holds the full MissionConfig the flags made (mission.json no copy of it), and
    ``--config OUT/config.json`` builds that same tree again."""
    from edge.sim.config import MissionConfig
    from exploregs.cli import build_parser
    from shared.config import from_args, override, read_config

    cfg = read_config(flight, MissionConfig)
    assert cfg == override(MissionConfig(), {"world": "warehouse", "max_time": 12.0, "seed": 1})
    args = build_parser().parse_args(["simulate", "--config", str(flight / "config.json"), "--out", str(tmp_path)])
    assert from_args(MissionConfig, args) == cfg
    m = json.loads((flight / "mission.json").read_text())
    assert not {"camera", "odometry", "band", "limits", "frame_period", "seed"} & set(m)


@pytest.mark.slow
def test_config_json_flies_the_same_mission_again(flight: Path, tmp_path: Path):
    """The rerun from config.json is the same flight: the same poses, frames and pairs (the lock-step simulator
    is deterministic for a seed)."""
    again = tmp_path / "again"
    assert main(["simulate", "--config", str(flight / "config.json"), "--out", str(again), "--quiet"]) == 0
    assert (again / "config.json").read_text() == (flight / "config.json").read_text()
    assert (again / "transforms.json").read_text() == (flight / "transforms.json").read_text()
    p1, p2 = (json.loads((d / "pairs.json").read_text()) for d in (flight, again))
    assert (p1["keyframes"], p1["pairs"]) == (p2["keyframes"], p2["pairs"])


def test_dataset_poses_reproduce_the_images(flight: Path):
    """Re-render at the true pose read back from ground_truth.json: same image, same depth (pose convention round
    trip); transforms.json holds the vehicle's estimate, near the truth but not it."""
    from edge.sim.camera import RGBDCamera
    from edge.sim.world import load_world
    from shared.datasets import read_transforms

    ds = read_transforms(flight)
    assert ds.has_poses and ds.has_depth and ds.has_ground_truth
    est, true = ds.poses(), ds.true_poses()
    off = np.linalg.norm(est[:, :3, 3] - true[:, :3, 3], axis=1)
    assert 0 < off.max() < 0.2  # odometry noise and drift (edge.sim.vehicle.OdometryConfig)
    cam = RGBDCamera(load_world("warehouse"))
    assert ds.camera(0) == cam.camera
    for i in (0, len(ds) // 2, len(ds) - 1):
        rgb, depth = cam.render(ds.frames[i].c2w_true)
        img = ds.image(i)
        assert np.abs(img - rgb).mean() < 0.01
        d = ds.depth(i)
        both = (d > 0) & (depth > 0)
        assert both.mean() > 0.2
        np.testing.assert_allclose(d[both], depth[both], atol=1.5e-3)  # 16-bit millimetres
        # the camera looks level (world z up) and sits in the flight band
        c2w = ds.frames[i].c2w_true
        assert abs(c2w[2, 2]) < 1e-6 and c2w[2, 1] == pytest.approx(-1.0)
        assert 0.0 <= c2w[2, 3] <= 2.6


def test_pairs_name_recorded_frames(flight: Path):
    from shared.datasets import read_transforms
    from shared.pairs import PairSet

    names = set(read_transforms(flight).names)
    ps = PairSet.load(flight)
    assert ps.keyframes and set(ps.keyframes) <= names
    assert all(k.startswith("images/") for k in ps.keyframes)


def test_pairs_graph_is_connected(flight: Path):
    from shared.pairs import PairSet

    ps = PairSet.load(flight)
    assert ps.is_connected()
    m = json.loads((flight / "mission.json").read_text())
    assert m["n_pairs"] == len(ps.pairs) and m["bridged_pairs"] == len(ps.extra.get("bridged_pairs", []))


def test_bridge_components_joins_along_the_flight():
    from shared.pairs import PairSet, bridge_components

    ps = PairSet([f"k{i}" for i in range(6)], [(0, 1), (2, 3), (0, 3)], "bow", {})
    assert len(ps.components()) == 3  # {0, 1, 2, 3}, {4}, {5}
    out = bridge_components(ps)
    assert out.is_connected() and out.extra["bridged_pairs"] == [[3, 4], [4, 5]]
    assert set(ps.pairs) < set(out.pairs) and len(out.pairs) == len(ps.pairs) + 2
    joined = PairSet(["a", "b", "c"], [(0, 1), (1, 2)], "bow", {})
    assert bridge_components(joined) is joined  # already connected: unchanged


def test_bad_world_exits_2(tmp_path: Path, capsys):
    assert main(["simulate", "--world", str(tmp_path / "none.world"), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "none.world" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
