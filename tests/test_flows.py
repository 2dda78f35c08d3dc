"""The pipeline end to end on a tiny RGB-D dataset: Prefect flow under its test harness, resume after an
injected failure without recomputing finished tasks, the local engine, the report and the CLI's fast errors."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from exploregs.cli import main
from server.config import RunConfig
from shared.config import override, read_config
from tests.contract import check_contract
from tests.synthetic import make_plane_dataset


@pytest.fixture(scope="module")
def harness():
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=120):
        yield


@pytest.fixture(scope="module")
def plane(tmp_path_factory) -> Path:
    return make_plane_dataset(tmp_path_factory.mktemp("plane"), n=9, width=64, height=48)


TINY = {"select.strategy": "swin-2", "align.backend": "depth", "align.route": "pointmaps", "align.poses": "given",
        "align.max_size": None, "train.max_size": None, "train.iterations": 40, "train.test_every": 4}


def tiny_config(dataset: Path, changes: dict | None = None) -> RunConfig:
    """A few seconds' run of the whole chain on the synthetic plane (``changes``: dotted settings paths)."""
    return override(RunConfig(dataset=str(dataset)), {**TINY, **(changes or {})})


def task_runs(expect: int, flow_name: str = "exploregs-reconstruct", timeout: float = 60.0) -> dict[str, list[str]]:
    """Prefect's own records of the latest run of ``flow_name``: final state names of its task runs, by task name.
    The server records task runs from events, a moment after they happen: wait for ``expect`` final ones."""
    import time

    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import FlowFilter, FlowFilterName, FlowRunFilter, FlowRunFilterId
    from prefect.client.schemas.sorting import FlowRunSort

    deadline = time.monotonic() + timeout
    with get_client(sync_client=True) as client:
        run = client.read_flow_runs(flow_filter=FlowFilter(name=FlowFilterName(any_=[flow_name])),
                                    sort=FlowRunSort.START_TIME_DESC, limit=1)[0]
        while True:
            tasks = client.read_task_runs(flow_run_filter=FlowRunFilter(id=FlowRunFilterId(any_=[run.id])))
            final = [t for t in tasks if t.state is not None and t.state.is_final()]
            if len(final) >= expect or time.monotonic() > deadline:
                break
            time.sleep(0.5)
    out: dict[str, list[str]] = {}
    for t in sorted(final, key=lambda t: t.name):
        out.setdefault(t.name.rsplit("-", 1)[0], []).append(t.state.name)
    return out


def check_outputs(out: Path) -> None:
    check_contract("run", out)
    summary = json.loads((out / "summary.json").read_text())
    for k in ("n_images", "n_keyframes", "n_views", "n_pairs", "backend", "poses", "psnr", "ssim", "ate", "seconds"):
        assert k in summary
    assert summary["n_images"] == 9 and summary["psnr"] > 15
    # honest counts: given poses and depth pointmaps register every view from the images, none only by its prior
    assert summary["n_registered"] == summary["n_views"] and summary["n_placed_by_prior"] == 0, summary
    assert summary["ate_estimated"] == summary["ate_all"] == summary["ate"] and summary["points_source"], summary
    html = (out / "report.html").read_text()
    assert "n_placed_by_prior" in html and "ate_estimated" in html
    assert not re.search(r"(src|href)\s*=\s*[\"']?https?:", html)
    for ref in re.findall(r"(?:src|href)=\"([^\"]+)\"", html):
        if not ref.startswith("data:"):
            assert (out / ref).is_file(), f"report references missing {ref}"
    assert html.count("<div class=pair>") == summary["test_images"] > 0
    assert "<h3>Training curves</h3>" in html and "training loss" in html and "train PSNR (dB)" in html
    assert f"<code>exploregs view {out.resolve()}</code>" in html  # how to open the interactive viewer


def test_flow_end_to_end_and_resume(harness, plane, tmp_path, monkeypatch):
    import server.splat.api
    from flows.pipeline import run_flow

    def broken(*a, **k):
        raise RuntimeError("injected failure in training")

    cfg, out = tiny_config(plane), tmp_path / "run"
    with monkeypatch.context() as m:
        m.setattr(server.splat.api, "train", broken)
        with pytest.raises(RuntimeError, match="injected"):
            run_flow(cfg, out)
    n_pm = len(json.loads((out / "pairs.json").read_text())["pairs"])
    first = task_runs(n_pm + 3)
    assert first["select"] == ["Completed"] and first["align"] == ["Completed"], first
    assert first["pointmap"] == ["Completed"] * n_pm and n_pm > 0
    assert first["train"] == ["Failed"] and "evaluate" not in first
    summary = run_flow(cfg, out)
    resumed = task_runs(4)
    # finished tasks came from the persisted cache: only train and evaluate ran again; the pairs' pointmap files,
    # made from the same images, are reused without a task
    assert resumed["select"] == ["Cached"] and resumed["align"] == ["Cached"], resumed
    assert "pointmap" not in resumed
    assert resumed["train"] == ["Completed"] and resumed["evaluate"] == ["Completed"]
    assert summary["ate"] is not None and summary["ate"] < 0.05
    check_outputs(out)
    assert read_config(out, RunConfig) == cfg


def test_cache_keys_carry_the_version_and_the_whole_config(harness, plane, monkeypatch):
    """A task's cache key: the project's version (new code never reuses old results), the dataset's files and
    every setting but the engine (where it runs, not what it computes)."""
    import flows.pipeline
    from exploregs import __version__

    cfg = tiny_config(plane)
    key = flows.pipeline.cache_key("train", cfg)
    assert f"-{__version__}-" in key
    assert flows.pipeline.cache_key("train", tiny_config(plane, {"align.solver.robust": False})) != key
    assert flows.pipeline.cache_key("train", tiny_config(plane, {"engine": "local"})) == key
    monkeypatch.setattr(flows.pipeline, "__version__", __version__ + ".next")
    assert flows.pipeline.cache_key("train", cfg) != key


def test_local_engine_writes_the_same_contract(plane, tmp_path):
    from flows.local import run_local

    cfg, out = tiny_config(plane, {"engine": "local"}), tmp_path / "local"
    summary = run_local(cfg, out)
    assert set(summary["seconds"]) >= {"select", "pointmaps", "align", "train", "eval", "total"}
    check_outputs(out)
    # the pair files between the pointmap and align tasks keep the backend's relative pose and score (a depth
    # pair its pose alone: its maps are rebuilt from the views' depth)
    from server.pipeline import open_run_dataset
    from server.pointmaps.base import PairPointmap
    from server.views import load_views
    from shared.pairs import PairSet

    ps = PairSet.load(out / "pairs.json")
    views = load_views(open_run_dataset(cfg), ps.keyframes, cfg.align.max_size, progress=False)
    pms = [PairPointmap.load(f, views) for f in sorted((out / ".cache" / "pointmaps").glob("*.npz"))]
    assert pms and any(p.T_ij is not None and p.score for p in pms)
    assert all(p.from_depth and p.pts_j.shape[:2] == views[p.j].depth.shape for p in pms)


def test_run_fails_at_once_on_missing_or_empty_dataset(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
    assert "nope" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["run", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    assert "empty" in capsys.readouterr().err
    assert not (tmp_path / "o" / "summary.json").exists()


def test_views_all_poses_every_frame_through_the_alignment(plane, tmp_path):
    from server import pipeline
    from shared.datasets import open_dataset
    from shared.pairs import PairSet

    cfg, out = tiny_config(plane, {"select.strategy": "swin-1", "align.views": "all"}), tmp_path / "all"
    keyframes_only = tiny_config(plane, {"select.strategy": "swin-1", "align.views": "keyframes"})
    names = [f.name for f in open_dataset(plane).frames]
    pipeline.select(keyframes_only, tmp_path / "kf")
    kf = PairSet.load(tmp_path / "kf" / "pairs.json")
    assert set(kf.keyframes) < set(names)  # the test views are left out ...
    sel = pipeline.select(cfg, out)
    ps = PairSet.load(out / "pairs.json")
    assert ps.keyframes == names and ps.is_connected()  # ... and with views="all" every frame is in the graph
    assert (sel["n_keyframes"], sel["n_views"]) == (len(kf.keyframes), len(names))  # the selector's count stays
    assert ps.extra["selector"]["keyframes"] == kf.keyframes
    from flows.report import write_report

    html = write_report(out, {"dataset": str(plane)}, plane, None).read_text()
    assert f"<h3>Keyframes ({len(kf.keyframes)})</h3>" in html and f"({len(names)} views in the pair graph)" in html
    assert all(i < j for i, j in ps.pairs) and len(set(ps.pairs)) == len(ps.pairs)


def test_reprocessing_runs_only_stale_missions(harness, plane, tmp_path):
    import os
    import shutil

    from flows.deployments import reprocess_missions, stale_missions
    from shared.errors import InputError

    store, results = tmp_path / "store", tmp_path / "results"
    for name in ("m1", "m2"):
        shutil.copytree(plane, store / name)
    (store / "notes").mkdir()  # not a mission: no transforms.json, no images/
    assert [m.name for m in stale_missions(store, results)] == ["m1", "m2"]
    (results / "m1").mkdir(parents=True)
    (results / "m1" / "summary.json").write_text("{}")
    assert [m.name for m in stale_missions(store, results)] == ["m2"]
    newer = (results / "m1" / "summary.json").stat().st_mtime + 10
    os.utime(store / "m1" / "transforms.json", (newer, newer))  # new input data: m1 is stale again
    assert [m.name for m in stale_missions(store, results)] == ["m1", "m2"]
    os.utime(store / "m1" / "transforms.json", (newer - 20, newer - 20))
    done = reprocess_missions(str(store), str(results), tiny_config(plane))
    assert list(done) == ["m2"] and done["m2"] > 15
    assert (results / "m2" / "summary.json").is_file() and stale_missions(store, results) == []
    with pytest.raises(InputError, match="nope"):
        stale_missions(tmp_path / "nope", results)


def test_profile_api_url_and_a_configured_server_keeps_the_users_home(tmp_path, monkeypatch):
    from flows.env import configure_prefect, profile_api_url

    for k in ("PREFECT_SERVER_ANALYTICS_ENABLED", "DO_NOT_TRACK", "PREFECT_LOCAL_STORAGE_PATH",
              "PREFECT_RESULTS_PERSIST_BY_DEFAULT", "PREFECT_LOGGING_LEVEL", "PREFECT_SERVER_API_HOST",
              "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS"):
        monkeypatch.setenv(k, os.environ.get(k, ""))  # configure_prefect writes them: restore after the test
    for k in ("PREFECT_API_URL", "PREFECT_PROFILE", "PREFECT_PROFILES_PATH"):
        monkeypatch.delenv(k, raising=False)
    home = tmp_path / "home"
    monkeypatch.setenv("PREFECT_HOME", str(home))
    assert profile_api_url() is None
    home.mkdir()
    (home / "profiles.toml").write_text('active = "srv"\n[profiles.srv]\nPREFECT_API_URL = "http://127.0.0.1:1/api"\n'
                                        '[profiles.other]\n')
    assert profile_api_url() == "http://127.0.0.1:1/api"
    monkeypatch.setenv("PREFECT_PROFILE", "other")
    assert profile_api_url() is None
    monkeypatch.delenv("PREFECT_PROFILE")
    configure_prefect(tmp_path / "c1")  # the profile's server: its home (where the profile lives) is kept
    assert os.environ["PREFECT_API_URL"] == "http://127.0.0.1:1/api" and os.environ["PREFECT_HOME"] == str(home)
    assert not (tmp_path / "c1" / "prefect-home").exists()
    monkeypatch.setenv("PREFECT_API_URL", "http://127.0.0.1:2/api")
    monkeypatch.delenv("PREFECT_HOME")
    configure_prefect(tmp_path / "c2")  # a server in the environment: no home of ours either
    assert os.environ["PREFECT_API_URL"] == "http://127.0.0.1:2/api" and "PREFECT_HOME" not in os.environ
    assert not (tmp_path / "c2" / "prefect-home").exists()


def _post(url: str, body: dict | None = None):
    import urllib.request

    req = urllib.request.Request(url, data=json.dumps(body or {}).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read())


@pytest.mark.slow
def test_runs_and_deployment_are_recorded_on_a_prefect_server(prefect_server, plane, tmp_path):
    import time

    from shared.procs import start_exploregs, stop

    api = prefect_server
    base = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    base.update(HOME=str(tmp_path / "home"), PREFECT_LOGGING_LEVEL="WARNING")
    args = ["--select.strategy", "swin-2", "--align.backend", "depth", "--align.route", "pointmaps",
            "--align.poses", "given", "--train.iterations", "40", "--train.test-every", "4"]
    # the server in the environment, then in the user's profile (`prefect config set PREFECT_API_URL=...`)
    for k, env in enumerate([dict(base, PREFECT_API_URL=api), dict(base)]):
        if k == 1:
            (tmp_path / "home" / ".prefect").mkdir(parents=True)
            (tmp_path / "home" / ".prefect" / "profiles.toml").write_text(
                f'active = "srv"\n[profiles.srv]\nPREFECT_API_URL = "{api}"\n')
        r = subprocess.run([sys.executable, "-m", "exploregs", "run", str(plane), "--out", str(tmp_path / f"r{k}"),
                            *args], env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-3000:]
    flows = {f["id"]: f["name"] for f in _post(f"{api}/flows/filter")}
    runs = [fr for fr in _post(f"{api}/flow_runs/filter") if flows[fr["flow_id"]] == "exploregs-reconstruct"]
    assert len(runs) == 2 and all(fr["state"]["type"] == "COMPLETED" for fr in runs), runs
    n_pairs = len(json.loads((tmp_path / "r0" / "pairs.json").read_text())["pairs"])
    for fr in runs:
        tasks = _post(f"{api}/task_runs/filter", {"flow_runs": {"id": {"any_": [fr["id"]]}}})
        names = sorted(t["name"].rsplit("-", 1)[0] for t in tasks)
        assert names == sorted(["select", "align", "train", "evaluate"] + ["pointmap"] * n_pairs), names
        assert all(t["state"]["type"] == "COMPLETED" for t in tasks)
    # the scheduled reprocessing registers its deployment, with its cron schedule
    (tmp_path / "store").mkdir()
    serve = start_exploregs(["reprocess", str(tmp_path / "store"), "--results", str(tmp_path / "results"), "--serve",
                             "--cron", "30 2 * * *"], tmp_path / "serve.log", dict(base, PREFECT_API_URL=api))
    try:
        deadline, deps = time.monotonic() + 60, []
        while not deps and time.monotonic() < deadline and serve.poll() is None:
            time.sleep(1)
            deps = _post(f"{api}/deployments/filter")
    finally:
        stop(serve)
    assert [d["name"] for d in deps] == ["reprocess-missions"], deps
    assert [s["schedule"].get("cron") for s in deps[0]["schedules"]] == ["30 2 * * *"]
    assert deps[0]["parameters"]["store"] == str(tmp_path / "store")


def test_selection_without_keyframes_fails_at_select(plane, tmp_path):
    from flows.summary import selector
    from server import pipeline
    from shared.errors import InputError

    cfg = tiny_config(plane, {"select.strategy": "bow"})  # 64x48 images: too small for FAST corners
    with pytest.raises(InputError, match="keyframe") as e:
        pipeline.select(cfg, tmp_path / "bow", selector=selector)
    assert not (tmp_path / "bow" / "pairs.json").exists()
    assert str(plane) in str(e.value)


def test_reprocess_passes_its_options_to_every_run(tmp_path, monkeypatch):
    import flows.deployments
    import flows.env

    seen = {}
    monkeypatch.setattr(flows.env, "configure_prefect", lambda cache: {})
    monkeypatch.setattr(flows.deployments, "reprocess_missions",
                        lambda store, results, template: seen.setdefault("template", template) and [])
    (tmp_path / "store").mkdir()
    assert main(["reprocess", str(tmp_path / "store"), "--results", str(tmp_path / "res"), "--select.strategy",
                 "swin-3", "--align.poses", "prior", "--align.views", "keyframes", "--align.backend", "depth",
                 "--train.iterations", "7"]) == 0
    t = seen["template"]
    assert (t.select.strategy, t.align.poses, t.align.views, t.align.backend, t.train.iterations) == (
        "swin-3", "prior", "keyframes", "depth", 7)


def test_alignment_with_too_few_views_fails_at_align(plane, tmp_path, monkeypatch):
    import numpy as np

    import server.align.api as align_api
    from server import pipeline
    from shared.errors import InputError

    cfg = tiny_config(plane, {"align.route": "sfm", "align.backend": "stereo", "align.poses": "none"})
    out = tmp_path / "one"
    pipeline.select(cfg, out)
    one = align_api.AlignResult(["f.png"], np.eye(4)[None], [], np.zeros((0, 3)), np.zeros((0, 3)), None, {})
    monkeypatch.setattr(align_api, "align_dataset", lambda *a, **k: one)
    with pytest.raises(InputError, match="registered 1 of"):
        pipeline.align(cfg, out)
    assert not (out / "points.ply").exists()
