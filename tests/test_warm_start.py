"""Training before landing: the in-flight model, its extension by the final cloud, and the train stage that
starts from it (the streaming server's warm start)."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import torch

from server import pipeline
from server.config import RunConfig
from server.splat import api
from server.splat.api import TrainConfig, WarmStart, extend_model, prepare_scene, warm_start_drift
from server.splat.model import init_from_points
from shared.config import override
from shared.datasets import open_dataset
from tests.test_splat import _align_dir, _synthetic_dataset

torch.set_num_threads(2)
CFG = TrainConfig(iterations=120, max_size=None, sh_degree=0, max_gaussians=1000, refine_steps=0,
                  test_pose_refinement="off")


def test_extend_model_adds_only_where_the_prior_has_nothing() -> None:
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (2000, 3))
    left = pts[pts[:, 0] < 0]
    prior = init_from_points(left, None, None, 5000, 0, 0.1)
    cfg = TrainConfig(max_gaussians=5000, sh_degree=0)
    g, added = extend_model(prior, pts, None, None, cfg)
    assert len(g) == len(prior) + added
    new = g.means[len(prior):].numpy()
    assert added > 0.6 * (pts[:, 0] >= 0).sum(), added  # most of the uncovered half
    assert (new[:, 0] > -0.2).all(), new[:, 0].min()  # nothing where the prior already is
    torch.testing.assert_close(g.means[:len(prior)], prior.means)
    # the budget holds: with the prior at the budget already, the newly seen half still gets its share
    full = TrainConfig(max_gaussians=len(prior), sh_degree=0)
    g2, added2 = extend_model(prior, pts, None, None, full)
    assert len(g2) <= len(prior) and 0.3 * len(prior) < added2 < 0.7 * len(prior), (added2, len(prior))
    assert (g2.means[len(g2) - added2:, 0] > -0.2).all()
    # a cloud the prior covers adds nothing
    assert extend_model(prior, left, None, None, cfg)[1] == 0


def test_in_flight_model_carries_over_to_the_final_training(tmp_path: Path) -> None:
    pts, cols, poses, cam, names = _synthetic_dataset(tmp_path / "data")
    ds = open_dataset(tmp_path / "data")
    cfg = override(RunConfig(dataset=str(tmp_path / "data")), {"train": CFG, "align.poses": "given"})
    train_ids = [i for i in range(len(names)) if i % 8]
    assert pipeline.anchored(cfg, ds)
    # in flight: the first half of the views and of the cloud, two passes of 30 steps
    run = tmp_path / "run"
    half = train_ids[:len(train_ids) // 2]
    _align_dir(run, pts[pts[:, 0] < 0.2], cols[pts[:, 0] < 0.2], poses, cam, names, half)
    first, scene = pipeline.train_in_flight(cfg, run, 30)
    second, _ = pipeline.train_in_flight(cfg, run, 30, scene)
    assert (first["iterations"], second["iterations"], second["views"]) == (30, 60, len(half))
    warm = pickle.loads(pipeline.in_flight_path(run).read_bytes())
    assert isinstance(warm, WarmStart) and warm.iterations == 60 and set(warm.centres) == {names[i] for i in half}
    # landed: every view and the whole cloud; the train stage starts from the in-flight model
    _align_dir(run, pts, cols, poses, cam, names, train_ids)
    out = pipeline.train(cfg, run)
    w = out["warm_start"]
    assert w["from_iterations"] == 60 and w["kept"] == first["gaussians"] and w["added"] > 0, w
    assert w["schedule_step"] == 60 and out["iterations"] == CFG.iterations - 60
    scene = prepare_scene(ds, run, CFG)
    warm_outcome = pickle.loads(pipeline.trained_path(run).read_bytes())
    cold = api.train(scene, CFG, progress=False)
    psnr = [api.evaluate(scene, o, tmp_path / k, CFG, progress=False)["psnr"]
            for k, o in (("warm", warm_outcome), ("cold", cold))]
    # the views and the part of the cloud added at landing are learnt: on this scene, whose cloud is the true one
    # (so that 60 steps from it already give 34.8 dB), the warm start ends ~2.4 dB below training from the cloud;
    # on a mission it is measured in benchmarks/streaming.py
    assert psnr[0] > 28.0 and psnr[1] > 32.0, psnr
    ev = pipeline.evaluate(cfg, run)
    assert ev["warm_start"] == w
    # without warm_start, or once the final alignment moved the cameras, the stage trains from the cloud
    assert pipeline.train(override(cfg, {"train.warm_start": False}), run)["warm_start"] is None
    moved = poses.copy()
    moved[:, :3, 3] += 0.5
    _align_dir(run, pts, cols, moved, cam, names, train_ids)
    assert warm_start_drift(warm, prepare_scene(ds, run, CFG)) > pipeline.WARM_START_MAX_DRIFT
    assert pipeline.train(cfg, run)["warm_start"] is None
