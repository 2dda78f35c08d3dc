"""Bad input in files and on the command line, tried as a user would: photo sets with broken files among good ones
(skipped and listed, or with --strict refused at once naming every one), --out naming a file, a missing mission
store; each a real ``python -m exploregs`` process: exit code, the message, and never a traceback. Result files
are written whole or not at all."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from shared.datasets import open_dataset, read_colmap_text, write_colmap_text, write_transforms
from shared.errors import InputError
from shared.files import atomic_path, out_dir, write_json
from shared.images import image_file_problem
from tests.synthetic import make_plane_dataset

REPO = Path(__file__).resolve().parents[1]


def cli(*args: str | Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_WAIT_POLICY="PASSIVE")
    return subprocess.run([sys.executable, "-m", "exploregs", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=REPO)


def truncate(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def flip_a_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.fixture(scope="module")
def plane(tmp_path_factory) -> Path:
    return make_plane_dataset(tmp_path_factory.mktemp("plane"), n=9, width=64, height=48)


@pytest.fixture()
def photos(plane, tmp_path) -> Path:
    """A plain folder of 9 JPEG photos and a PNG, the 4th JPEG truncated (power cut) and the PNG bit-flipped."""
    d = tmp_path / "photos"
    d.mkdir()
    for k, f in enumerate(sorted((plane / "images").glob("*.png"))):
        img = cv2.imread(str(f))
        cv2.imwrite(str(d / f"{k:04d}.jpg"), img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    cv2.imwrite(str(d / "0004b.png"), cv2.imread(str(d / "0004.jpg")))
    truncate(d / "0003.jpg")
    flip_a_byte(d / "0004b.png")
    return d


INTR = ("--intrinsics", "58,58,32,24")


def no_traceback(r: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in r.stderr + r.stdout, r.stderr[-3000:]


# ------------------------------------------------------------------------------------------- image checks


def test_image_problems_are_named(photos, plane, tmp_path):
    assert image_file_problem(photos / "0000.jpg") is None
    assert image_file_problem(photos / "0003.jpg").startswith("truncated")
    assert image_file_problem(photos / "0004b.png").startswith("corrupt")
    png = tmp_path / "t.png"
    shutil.copy(plane / "images" / "0000.png", png)
    assert image_file_problem(png) is None
    truncate(png, 0.9)  # the checker remembers by size and mtime: a changed file is checked again
    assert image_file_problem(png).startswith("truncated")
    (tmp_path / "empty.jpg").write_bytes(b"")
    (tmp_path / "text.jpg").write_text("not a photo")
    assert image_file_problem(tmp_path / "empty.jpg") == "empty file"
    assert image_file_problem(tmp_path / "text.jpg").startswith("not an image")
    assert image_file_problem(tmp_path / "missing.jpg") == "file not found"


def test_every_reader_skips_broken_frames_and_lists_them(plane, tmp_path):
    ds = open_dataset(plane)
    root = tmp_path / "tf"
    shutil.copytree(plane, root)
    truncate(root / ds.frames[2].path.relative_to(plane))
    (root / ds.frames[5].path.relative_to(plane)).unlink()
    got = open_dataset(root)
    assert len(got) == len(ds) - 2 and ds.names[2] not in got.names and ds.names[5] not in got.names
    assert [(s["name"], s["reason"].split(":")[0]) for s in got.skipped] == [(ds.names[2], "truncated"),
                                                                            (ds.names[5], "file not found")]
    with pytest.raises(InputError) as e:
        open_dataset(root, strict=True)
    assert ds.names[2] in str(e.value) and ds.names[5] in str(e.value) and "--strict" in str(e.value)
    # COLMAP text model: the same
    col = tmp_path / "col"
    shutil.copytree(plane / "images", col / "images")
    names = [Path(n).name for n in ds.names]
    write_colmap_text(col / "sparse" / "0", names, ds.poses(), [f.camera for f in ds.frames])
    truncate(col / "images" / names[1])
    got = read_colmap_text(col, check_images=True)
    assert names[1] not in got.names and got.skipped[0]["name"] == names[1] and len(got) == len(ds) - 1
    assert len(read_colmap_text(col)) == len(ds)  # a pose file read without its images is not checked
    # nothing readable at all: an error listing them, not an empty dataset
    for f in (col / "images").iterdir():
        truncate(f)
    with pytest.raises(InputError, match="no readable image"):
        open_dataset(col)


def test_the_run_dataset_is_read_again_once_a_file_under_it_changes(plane, tmp_path):
    """Each stage and pair opens the run's dataset; it is remembered only while nothing under it changes: a frame
    broken since is skipped, frames added to transforms.json appear, and a caller's copy is its own."""
    from server.config import RunConfig
    from server.pipeline import open_run_dataset

    root = tmp_path / "tf"
    shutil.copytree(plane, root)
    cfg = RunConfig(dataset=str(root))
    first = open_run_dataset(cfg)
    names = first.names
    first.frames.pop()
    assert open_run_dataset(cfg).names == names
    truncate(root / "images" / Path(names[3]).name)
    got = open_run_dataset(cfg)
    assert got.names == names[:3] + names[4:] and got.skipped[0]["name"] == names[3]
    make_plane_dataset(root, n=11, width=64, height=48)
    assert len(open_run_dataset(cfg)) == 11


def test_a_pointmap_view_is_loaded_again_once_its_files_change(plane, tmp_path):
    from server import pipeline
    from server.config import RunConfig

    root = tmp_path / "tf"
    shutil.copytree(plane, root)
    cfg = RunConfig(dataset=str(root))
    ds = pipeline.open_run_dataset(cfg)
    name = ds.names[1]
    first = pipeline._pair_view(cfg, ds, name)
    assert pipeline._pair_view(cfg, ds, name) is first
    img = cv2.imread(str(root / name))
    cv2.imwrite(str(root / name), 255 - img)
    again = pipeline._pair_view(cfg, ds, name)
    assert again is not first and np.abs(again.image - (1 - first.image)).max() < 0.01


def test_select_goes_on_without_broken_photos_and_lists_each(photos, tmp_path):
    r = cli("select", photos, *INTR, "--strategy", "swin-2", "--out", tmp_path / "sel")
    no_traceback(r)
    assert r.returncode == 0, r.stderr
    assert "0003.jpg" in r.stderr and "0004b.png" in r.stderr and "2 broken file(s) skipped" in r.stdout
    ps = json.loads((tmp_path / "sel" / "pairs.json").read_text())
    assert len(ps["keyframes"]) == 8 and "0003.jpg" not in ps["keyframes"]
    skipped = {s["name"]: s["reason"] for s in ps["skipped_files"]}
    assert set(skipped) == {"0003.jpg", "0004b.png"}
    assert skipped["0003.jpg"].startswith("truncated") and skipped["0004b.png"].startswith("corrupt")


@pytest.mark.parametrize("command", ["select", "align", "run"])
def test_strict_fails_at_once_naming_every_broken_file(command, photos, tmp_path):
    out = tmp_path / "out"
    r = cli(command, photos, *INTR, "--out", out, "--strict")
    no_traceback(r)
    assert r.returncode == 2
    err = r.stderr
    assert f"exploregs {command}: error:" in err and "0003.jpg" in err and "0004b.png" in err and "--strict" in err
    assert not out.exists()  # before any work: not even the output folder


@pytest.mark.parametrize("command", ["select", "align", "train", "run"])
def test_out_naming_a_file_is_a_clear_error(command, plane, tmp_path):
    f = tmp_path / "result.txt"
    f.write_text("keep me")
    extra = {"select": ("--strategy", "swin-2"), "run": ("--select.strategy", "swin-2"), "align": (),
             "train": ("--points", tmp_path)}[command]
    for out in (f, f / "sub"):
        r = cli(command, plane, "--out", out, *extra)
        no_traceback(r)
        assert r.returncode == 2 and f"--out {out}" in r.stderr and "not a folder" in r.stderr, r.stderr
    assert f.read_text() == "keep me"


def test_reprocess_of_a_missing_store_stops_before_prefect(tmp_path):
    r = cli("reprocess", tmp_path / "no-store", "--results", tmp_path / "res", timeout=120)
    no_traceback(r)
    assert r.returncode == 2 and f"mission store not found: {tmp_path / 'no-store'}" in r.stderr
    assert "prefect" not in r.stderr.lower() and not (tmp_path / "res").exists()


def test_bad_input_inside_a_prefect_flow_shows_no_traceback(plane, tmp_path):
    """A stage that refuses its input inside the flow (bow keeps no keyframe of 64x48 images): Prefect's own log
    lines stay, the CLI's message names the dataset, and the terminal shows no traceback."""
    data = tmp_path / "plane"
    shutil.copytree(plane, data)
    truncate(data / "images" / "0005.png")
    r = cli("run", data, "--out", tmp_path / "run", "--select.strategy", "bow", "--train.iterations", "5")
    no_traceback(r)
    assert r.returncode == 2 and f"exploregs run: error: dataset {data}" in r.stderr and "keyframe" in r.stderr
    assert "skipping" in r.stderr and "0005.png" in r.stderr
    assert not (tmp_path / "run" / "summary.json").exists()


def test_a_run_lists_its_skipped_files_in_every_output(plane, tmp_path):
    from flows.local import run_local
    from server.config import RunConfig
    from shared.config import override

    data = tmp_path / "plane"
    shutil.copytree(plane, data)
    truncate(data / "images" / "0003.png")
    cfg = override(RunConfig(dataset=str(data), engine="local"), {
        "select.strategy": "swin-2", "align.backend": "depth", "align.route": "pointmaps", "align.poses": "given",
        "align.max_size": None, "train.max_size": None, "train.iterations": 10, "train.test_every": 4})
    summary = run_local(cfg, tmp_path / "run")
    assert summary["n_images"] == 8
    for name in ("summary.json", "pairs.json", "align.json", "train.json"):
        doc = json.loads((tmp_path / "run" / name).read_text())
        assert [s["name"] for s in doc["skipped_files"]] == ["images/0003.png"], name
        assert doc["skipped_files"][0]["reason"].startswith("truncated")
    assert "images/0003.png" not in json.loads((tmp_path / "run" / "pairs.json").read_text())["keyframes"]
    assert not list((tmp_path / "run").glob(".*.tmp*"))  # no temporary file left behind


def test_mission_pairs_lose_the_keyframes_whose_files_are_broken(plane, tmp_path):
    """A mission dataset carries the onboard selector's pairs.json; a broken keyframe leaves it with its pairs."""
    from server import pipeline
    from server.config import RunConfig
    from shared.config import override
    from shared.pairs import PairSet, sliding_window_pairs

    data = tmp_path / "mission"
    shutil.copytree(plane, data)
    names = open_dataset(plane).names
    PairSet(names, sliding_window_pairs(len(names), 2), "bow").save(data / "pairs.json")
    truncate(data / names[3])
    cfg = override(RunConfig(dataset=str(data)), {"select.strategy": "bow", "align.views": "keyframes",
                                                  "train.test_every": 0})
    sel = pipeline.select(cfg, tmp_path / "o")
    ps = PairSet.load(tmp_path / "o" / "pairs.json")
    assert ps.keyframes == names[:3] + names[4:] and sel["skipped_files"][0]["name"] == names[3]
    kept = {(ps.keyframes[i], ps.keyframes[j]) for i, j in ps.pairs}
    assert kept == {(names[i], names[j]) for i, j in sliding_window_pairs(len(names), 2) if 3 not in (i, j)}
    # the pairs came from the dataset, not from the selector asked for: said in pairs.json and the stage's result
    assert sel["pairs_source"] == ps.extra["source"] == "onboard selector (dataset pairs.json)"


# ------------------------------------------------------------------------------------------- atomic writes


def test_result_files_are_written_whole_or_not_at_all(tmp_path):
    target = tmp_path / "summary.json"
    write_json(target, {"psnr": 20.0})
    with pytest.raises(TypeError):
        write_json(target, {"psnr": object()})  # refused while serialising: the old result stays
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text('{"psnr": ')  # a writer that dies half-way
            raise RuntimeError("killed")
    assert json.loads(target.read_text()) == {"psnr": 20.0}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]
    # writers that go by the suffix (cv2, numpy) see the real one
    with atomic_path(tmp_path / "img.png") as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path
        assert cv2.imwrite(str(tmp), np.zeros((4, 4, 3), np.uint8))
    assert (tmp_path / "img.png").is_file()


def test_writers_of_result_files_go_through_the_atomic_helper(tmp_path, monkeypatch):
    """transforms.json, COLMAP text and pairs.json: a failure inside the write leaves the previous file."""
    import shared.files
    from shared.camera import Camera
    from shared.pairs import PairSet

    cam = Camera(8, 6, 5.0, 5.0, 4.0, 3.0)
    write_transforms(tmp_path / "transforms.json", ["a.png"], np.eye(4)[None], [cam])
    PairSet(["a", "b"], [(0, 1)]).save(tmp_path / "pairs.json")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(shared.files.os, "replace", boom)
    with pytest.raises(OSError):
        write_transforms(tmp_path / "transforms.json", ["b.png"], np.eye(4)[None], [cam])
    with pytest.raises(OSError):
        PairSet(["c", "d"], [(0, 1)]).save(tmp_path / "pairs.json")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_out_dir_names_the_option(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="--results .*is a file"):
        out_dir(tmp_path / "f", "--results")
    assert out_dir(tmp_path / "new" / "deep").is_dir()
