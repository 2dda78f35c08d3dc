"""The streaming Match Selector and ``exploregs select`` on real sequences, with ground truth on fox."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from edge.select import parse_strategy, select_pairs
from edge.selector import Decision, MatchSelector, SelectorConfig
from exploregs.cli import main
from shared.covisibility import fundamental_from_poses, sift_features, sift_pair_strength
from shared.datasets import open_dataset
from shared.errors import InputError
from shared.pairs import PairSet
from tests.contract import check_contract

TUM_K = "535.4,539.2,320.1,247.6"


@pytest.fixture(scope="module")
def tum(tum_dir):
    return open_dataset(tum_dir, TUM_K)


def _state(s: MatchSelector) -> tuple:
    return (list(s.keyframes), list(s.pairs), s.frames_seen, len(s._recent), s.keyframe_frames,
            len(s._db), dict(s.mean_timings_ms()))


def test_repeated_frame_is_discarded(tum) -> None:
    s = MatchSelector()
    img = tum.image(0, 640)
    decisions = [s.add_frame(img, f"f{k}") for k in range(5)]
    assert decisions[0].admitted and decisions[0].keyframe_index == 0
    assert not any(d.admitted for d in decisions[1:])
    assert s.keyframes == ["f0"] and s.pairs == []
    assert all(d.eta_keyframe == pytest.approx(1.0) for d in decisions[1:])
    assert set(decisions[0].timings_ms) >= {"fast", "brief", "bow", "total"}


def test_bad_input_leaves_state_unchanged(tum) -> None:
    s = MatchSelector()
    for i in range(3):
        s.add_frame(tum.image(i, 640), tum.names[i])
    before = _state(s)
    good = tum.image(3, 640)
    nan = good.copy()
    nan[5, 5, 1] = np.nan
    bad = {
        "empty": np.zeros((0, 0, 3), np.float32),
        "one-pixel": np.zeros((1, 1, 3), np.float32),
        "int32": (good * 255).astype(np.int32),
        "gray": good[..., 0],
        "rgba": np.dstack([good, good[..., :1]]),
        "nan": nan,
    }
    for name, img in bad.items():
        with pytest.raises(InputError, match=name):
            s.add_frame(img, name)
        assert _state(s) == before, name
    d = s.add_frame((good * 255).astype(np.uint8), "ok")  # uint8 is accepted too
    assert isinstance(d, Decision) and s.frames_seen == 4


def test_tum_sequence_counts(tum) -> None:
    s = MatchSelector()
    for i in range(len(tum)):
        d = s.add_frame(tum.image(i, 640), tum.names[i])
        assert all(a < b == d.keyframe_index for a, b in d.pairs)  # new pairs end at the new keyframe
        assert d.frame_index in (i, i - 1) and d.name == tum.names[d.frame_index]  # Eq. 5 may admit k-1
        if d.admitted:
            assert s.keyframes[d.keyframe_index] == d.name
    ps = s.pair_set()
    assert isinstance(ps, PairSet) and ps.strategy == "bow" and ps.ms_per_frame > 0
    assert 2 <= len(ps.keyframes) < len(tum)
    assert len(ps.pairs) <= 3 * len(ps.keyframes) and ps.is_connected()
    assert ps.keyframes == [tum.names[i] for i in ps.extra["keyframe_frames"]]
    lit = MatchSelector(SelectorConfig(reading="literal"))
    for i in range(len(tum)):
        lit.add_frame(tum.image(i, 640), tum.names[i])
    # the literal reading (raw thr_in on frame k-1) keeps far fewer keyframes on the same frames
    assert len(lit.keyframes) < len(ps.keyframes)


def test_fox_selected_pairs_are_covisible(fox_dir) -> None:
    """Frames 0..35 of fox (one unbroken sweep): the selected pairs agree with the ground-truth poses."""
    ds = open_dataset(fox_dir).subset(list(range(36)))
    ps = select_pairs(ds, "bow", 640, progress=False)
    assert ps.is_connected() and 4 <= len(ps.keyframes) < 36
    assert len(ps.pairs) / len(ps.keyframes) <= 3
    idx = [ds.names.index(n) for n in ps.keyframes]
    feats = {i: sift_features(ds, i, 512) for i in set(idx)}
    cams = {i: ds.camera(i, 512).undistorted() for i in set(idx)}
    good = 0
    for a, b in ps.pairs:
        i, j = idx[a], idx[b]
        f = fundamental_from_poses(cams[i], ds.frames[i].c2w, cams[j], ds.frames[j].c2w)
        good += sift_pair_strength(*feats[i], *feats[j], f) >= 30
    precision = good / len(ps.pairs)
    print(f"fox 0..35: {len(ps.keyframes)} keyframes, {len(ps.pairs)} pairs, precision {precision:.3f}")
    assert precision >= 0.95


def test_strategies_and_errors(tum, tmp_path) -> None:
    n = len(tum)
    assert len(select_pairs(tum, "complete").pairs) == n * (n - 1) // 2
    sw = select_pairs(tum, "swin-5")
    assert len(sw.pairs) == sum(min(5, n - 1 - i) for i in range(n)) and sw.keyframes == tum.names
    assert parse_strategy("SWIN-3") == ("swin", 3)
    for bad in ("swin-0", "swin", "nope"):
        with pytest.raises(InputError, match="strategy"):
            parse_strategy(bad)
    folder = tmp_path / "seq"
    folder.mkdir()
    for name in tum.names[:3]:
        shutil.copy(tum.root / name, folder / Path(name).name)
    ds = open_dataset(folder, TUM_K)
    (folder / Path(tum.names[1]).name).unlink()
    with pytest.raises(InputError, match=Path(tum.names[1]).name):
        select_pairs(ds, "bow", progress=False)


def test_cli_select_writes_pairs_json(tum_dir, tmp_path, capsys) -> None:
    out = tmp_path / "sel"
    assert main(["select", str(tum_dir), "--intrinsics", TUM_K, "--out", str(out), "--quiet"]) == 0
    ps = PairSet.load(out)
    assert ps.strategy == "bow" and ps.params["tau"] == 0.03 and ps.params["thr_in"] == 0.04
    check_contract("select", out)
    folder = tmp_path / "noint"
    folder.mkdir()
    shutil.copy(next(Path(tum_dir, "rgb").iterdir()), folder / "a.png")
    assert main(["select", str(folder), "--out", str(tmp_path / "x")]) == 2
    assert "intrinsics" in capsys.readouterr().err
    assert main(["select", str(tum_dir), "--intrinsics", TUM_K, "--out", str(tmp_path / "y"),
                 "--strategy", "swin-x"]) == 2


def test_cli_vocab_train_is_deterministic(tum_dir, tmp_path) -> None:
    from edge.vocabulary import Vocabulary

    imgs = sorted(Path(tum_dir, "rgb").iterdir())[:2]
    outs = []
    for k in range(2):
        p = tmp_path / f"v{k}.npz"
        assert main(["vocab", "train", *map(str, imgs), "--out", str(p), "--k", "4", "--levels", "3",
                     "--views", "1", "--quiet"]) == 0
        outs.append(Vocabulary.load(p))
    assert np.array_equal(outs[0].centers, outs[1].centers) and np.array_equal(outs[0].idf, outs[1].idf)
    assert outs[0].meta["n_images"] == 4  # two images, each with one extra view
    assert main(["vocab", "train", str(tmp_path / "none.png"), "--out", str(tmp_path / "z.npz")]) == 2


def test_textureless_frames_are_skipped(tum) -> None:
    s = MatchSelector()
    blank = np.full((480, 640, 3), 0.5, np.float32)
    d = s.add_frame(blank, "blank")
    assert not d.admitted and s.keyframes == [] and s.frames_seen == 1
    s.add_frame(tum.image(0, 640), "a")
    for k in range(3):
        assert not s.add_frame(blank, f"blank{k}").admitted
    assert s.keyframes == ["a"] and s.keyframe_frames == [1]


@pytest.mark.slow
def test_fox_targets_against_full_ground_truth(fox_dir) -> None:
    """The issue's targets on all 67 fox frames (SIFT ground truth for all 2211 pairs: about a minute)."""
    from shared.covisibility import evaluate_pairs, sift_covisibility

    ds = open_dataset(fox_dir)
    cov = sift_covisibility(ds, progress=False)
    ps = select_pairs(ds, "bow", 640, progress=False)
    m = evaluate_pairs(ps.keyframes, ps.pairs, cov)
    assert m["precision"] >= 0.95 and m["neighbour_recall"] >= 0.9
    assert m["connected"] and m["pairs_per_keyframe"] <= 3


FLIGHT = Path(__file__).resolve().parents[1] / "exploregs" / "data" / "warehouse_flight"


def test_view_share_of_a_frame_with_itself_and_turned_away() -> None:
    from edge.selector import FrameGeometry, view_share

    ds = open_dataset(FLIGHT)
    cam, depth, c2w = ds.camera(0, 160), ds.depth(0, 160), ds.poses()[0]
    a = FrameGeometry(cam, c2w, depth)
    assert view_share(a, a) > 0.99
    turn = np.diag([-1.0, 1.0, -1.0, 1.0])  # the camera turned 180 degrees about its y axis
    assert view_share(a, FrameGeometry(cam, c2w @ turn, depth)) == 0.0


def test_hold_share_keeps_fewer_keyframes_on_a_flight_with_depth() -> None:
    """On the demo flight (depth, odometry) holding frames while they still overlap the last keyframe keeps fewer
    keyframes, the graph stays connected, and consecutive keyframes see each other (depth with the true poses) no
    less than the weakest consecutive pair of the plain selector's."""
    from edge.selector import FrameGeometry, view_share

    ds = open_dataset(FLIGHT)
    true = ds.true_poses()

    def chain(ps: PairSet) -> list[float]:
        idx = [ds.index_of(n) for n in ps.keyframes]
        geo = [FrameGeometry(ds.camera(i, 160), true[i], ds.depth(i, 160)) for i in idx]
        return [view_share(geo[k], geo[k + 1]) for k in range(len(idx) - 1)]

    plain = select_pairs(ds, max_size=160, config=SelectorConfig(hold_share=0.0), progress=False)
    held = select_pairs(ds, max_size=160, config=SelectorConfig(hold_share=0.4), progress=False)
    assert len(held.keyframes) < 0.8 * len(plain.keyframes), (len(held.keyframes), len(plain.keyframes))
    assert held.is_connected()
    assert held.params["hold_share"] == 0.4
    assert held.params["frames_with_geometry"] == len(ds) and plain.params["frames_with_geometry"] == 0
    assert min(chain(held)) >= min(chain(plain)) - 0.01
    with pytest.raises(InputError):
        SelectorConfig(hold_share=1.0)
