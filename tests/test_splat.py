"""Splat model, training, evaluation and export on synthetic scenes with known answers."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from server.splat.api import TrainConfig, prepare_scene, train_dataset
from server.splat.export import load_ply, load_splat, save_ply, save_splat
from server.splat.model import Gaussians, downsample, init_from_points
from server.splat.rasterize import rasterize
from server.splat.train import (
    DensifyStrategy,
    View,
    contributions,
    downscaled,
    fit,
    make_optimizer,
    prune_to_mass,
    refine_c2w,
    refine_pose,
    render_view,
    viewmat_of,
)
from shared.camera import Camera, look_at
from shared.config import override
from shared.datasets import open_dataset, write_points_ply, write_transforms
from shared.errors import InputError
from shared.images import save_image
from shared.metrics import psnr

torch.set_num_threads(2)
REPO = Path(__file__).resolve().parents[1]


def _three_gaussians(dtype=torch.float32) -> Gaussians:
    return Gaussians(
        means=torch.tensor([[-0.5, -0.2, 3.0], [0.4, 0.1, 3.5], [0.0, 0.4, 2.8]], dtype=dtype),
        scales=torch.log(torch.tensor([[0.3, 0.15, 0.2], [0.25, 0.35, 0.2], [0.4, 0.1, 0.2]], dtype=dtype)),
        quats=torch.tensor([[1.0, 0.0, 0.0, 0.3], [0.9, 0.2, 0.0, -0.4], [1.0, 0.0, 0.3, 0.0]], dtype=dtype),
        opacities=torch.tensor([2.0, 1.5, 1.0], dtype=dtype),
        sh0=((torch.tensor([[0.9, 0.1, 0.1], [0.1, 0.8, 0.2], [0.1, 0.2, 0.9]], dtype=dtype) - 0.5)
             / 0.28209479177387814)[:, None],
        shN=torch.zeros(3, 0, 3, dtype=dtype))


def test_three_gaussians_fit_target_image() -> None:
    target_g = _three_gaussians()
    K = torch.tensor([[60.0, 0, 32], [0, 60.0, 24], [0, 0, 1]])
    view = View("t", torch.zeros(48, 64, 3), K, torch.eye(4, dtype=torch.float64))
    with torch.no_grad():
        target = render_view(target_g, view, background=torch.full((3,), 0.1)).image
    view.image = target.contiguous()
    g = _three_gaussians()
    gen = torch.Generator().manual_seed(0)
    g.means = g.means + 0.08 * torch.randn(3, 3, generator=gen)
    g.scales = g.scales + 0.2 * torch.randn(3, 3, generator=gen)
    g.sh0 = torch.zeros_like(g.sh0)
    g.opacities = torch.zeros(3)
    before = psnr(render_view(g, view, background=torch.full((3,), 0.1)).image.detach().numpy(), target.numpy())
    lrs = {"means": 5e-3, "scales": 2e-2, "quats": 1e-2, "opacities": 5e-2, "sh0": 2e-2}
    fit(g, [view], 400, lrs, 1.0, ssim_lambda=0.0, background=torch.full((3,), 0.1), backend="cpu",
        progress=False, means_lr_final=0.1)
    after = psnr(render_view(g, view, background=torch.full((3,), 0.1)).image.numpy(), target.numpy())
    assert before < 25 and after > 35, (before, after)


def test_coarse_to_fine_trains_the_first_steps_on_filtered_views(monkeypatch) -> None:
    import server.splat.train as train_mod

    target_g = _three_gaussians()
    K = torch.tensor([[60.0, 0, 32], [0, 60.0, 24], [0, 0, 1]])
    view = View("t", torch.zeros(48, 64, 3), K, torch.eye(4, dtype=torch.float64))
    with torch.no_grad():
        view.image = render_view(target_g, view, background=torch.full((3,), 0.1)).image.contiguous()
    sizes = []

    def recorded(g, v, *a, **k):  # noqa: ANN001, ANN002, ANN003, ANN202
        sizes.append((v.width, v.height))
        return render_view(g, v, *a, **k)

    monkeypatch.setattr(train_mod, "render_view", recorded)
    g = _three_gaussians()
    gen = torch.Generator().manual_seed(0)
    g.means = g.means + 0.08 * torch.randn(3, 3, generator=gen)
    g.sh0 = torch.zeros_like(g.sh0)
    lrs = {"means": 5e-3, "scales": 2e-2, "quats": 1e-2, "opacities": 5e-2, "sh0": 2e-2}
    out = fit(g, [view], 300, lrs, 1.0, ssim_lambda=0.0, background=torch.full((3,), 0.1), backend="cpu",
              progress=False, means_lr_final=0.1, coarse_fraction=0.5)
    assert sizes[:150] == [(32, 24)] * 150 and sizes[150:] == [(64, 48)] * 150
    assert out["coarse_steps"] == 150
    monkeypatch.undo()
    after = psnr(render_view(g, view, background=torch.full((3,), 0.1)).image.numpy(), view.image.numpy())
    assert after > 35, after
    # a warm start past the coarse steps trains at full resolution only
    sizes.clear()
    monkeypatch.setattr(train_mod, "render_view", recorded)
    out = fit(g, [view], 10, lrs, 1.0, backend="cpu", progress=False, coarse_fraction=0.5, step0=300, schedule=310)
    assert sizes == [(64, 48)] * 10 and out["coarse_steps"] == 0
    # a view too small to filter keeps its resolution (SSIM needs 11x11 pixels)
    sizes.clear()
    tiny = View("s", view.image[:20, :30].contiguous(), K, view.c2w)
    out = fit(g, [tiny], 4, lrs, 1.0, backend="cpu", progress=False, coarse_fraction=1.0)
    assert sizes == [(30, 20)] * 4 and out["coarse_steps"] == 0


def test_ply_and_splat_round_trip(tmp_path: Path) -> None:
    gen = torch.Generator().manual_seed(0)
    n = 50
    g = Gaussians(torch.randn(n, 3, generator=gen), torch.randn(n, 3, generator=gen) * 0.3 - 3,
                  torch.randn(n, 4, generator=gen), torch.randn(n, generator=gen),
                  torch.randn(n, 1, 3, generator=gen) * 0.5, torch.randn(n, 15, 3, generator=gen) * 0.1)
    save_ply(g, tmp_path / "s.ply")
    h = load_ply(tmp_path / "s.ply")
    for k, v in g.params().items():
        assert torch.equal(getattr(h, k), v), k
    head = (tmp_path / "s.ply").read_bytes()[:3000].split(b"end_header")[0].decode()
    props = [ln.split()[-1] for ln in head.splitlines() if ln.startswith("property")]
    assert props[:9] == ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    assert props[9:54] == [f"f_rest_{i}" for i in range(45)] and props[-8:] == [
        "opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"]
    # INRIA order: f_rest channel-major (all red, then green, then blue)
    v = np.frombuffer((tmp_path / "s.ply").read_bytes()[len(head) + len("end_header\n"):], "<f4").reshape(n, -1)
    assert v[7, 9 + 15] == pytest.approx(float(g.shN[7, 0, 1]))

    save_splat(g, tmp_path / "s.splat")
    s = load_splat(tmp_path / "s.splat")
    assert (tmp_path / "s.splat").stat().st_size == 32 * n
    order = np.argsort(-np.exp(g.scales.sum(1).numpy()) * torch.sigmoid(g.opacities).numpy(), kind="stable")
    torch.testing.assert_close(s.means, g.means[order])
    torch.testing.assert_close(s.scales, g.scales[order], rtol=1e-5, atol=1e-5)
    qa = g.quats[order] / g.quats[order].norm(dim=1, keepdim=True)
    qb = s.quats / s.quats.norm(dim=1, keepdim=True)
    assert float((qa - qb).abs().max()) < 0.02
    assert float((torch.sigmoid(s.opacities) - torch.sigmoid(g.opacities[order])).abs().max()) <= 0.5 / 255 + 1e-6
    rgb = lambda x: np.clip(x[:, 0].numpy() * 0.28209479177387814 + 0.5, 0, 1)  # noqa: E731
    assert np.abs(rgb(s.sh0) - rgb(g.sh0[order])).max() <= 0.5 / 255 + 1e-6


def test_init_bad_input_is_named() -> None:
    pts = np.random.default_rng(0).random((10, 3))
    bad = pts.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InputError, match="points.*NaN"):
        init_from_points(bad)
    with pytest.raises(InputError, match="empty"):
        init_from_points(np.zeros((0, 3)))
    with pytest.raises(InputError, match="colours"):
        init_from_points(pts, np.ones((9, 3)))


def test_init_scales_and_confidence_downsampling() -> None:
    # a regular grid of spacing 0.1: nearest-neighbour scales are 0.1
    ax = np.arange(10) * 0.1
    pts = np.stack(np.meshgrid(ax, ax, ax), -1).reshape(-1, 3)
    g = init_from_points(pts, np.full((len(pts), 3), 0.25), sh_degree=2)
    assert len(g) == 1000 and g.shN.shape == (1000, 8, 3)
    assert np.allclose(np.exp(g.scales.numpy()), 0.1, rtol=1e-4)
    assert np.allclose(g.sh0[:, 0].numpy() * 0.28209479177387814 + 0.5, 0.25, atol=1e-6)
    conf = np.zeros(len(pts))
    conf[::2] = 1.0
    keep = downsample(pts, 200, conf)
    assert len(keep) == 200 and conf[keep].mean() > 0.8
    spread = pts[keep].max(0) - pts[keep].min(0)
    assert np.all(spread > 0.7)  # spread out over the cloud, not a corner


def test_downsampling_by_spacing_keeps_near_surfaces_denser() -> None:
    # two equal walls of points, one 1 m from the camera and one 8 m: one world grid thins both alike, cells
    # that grow with the distance to the camera keep the near wall ~8x denser per area (3 octaves apart)
    ax = np.linspace(0.0, 1.0, 60)
    wall = np.stack(np.meshgrid(ax, ax), -1).reshape(-1, 2)
    pts = np.concatenate([np.c_[wall, np.full(len(wall), 1.0)], np.c_[wall + 5.0, np.full(len(wall), 8.0)]])
    near = np.arange(len(pts)) < len(wall)
    world = downsample(pts, 400)
    assert 0.4 < near[world].mean() < 0.6
    views = downsample(pts, 400, spacing=pts[:, 2])
    assert len(views) == 400 and near[views].sum() > 8 * (~near[views]).sum()
    assert np.array_equal(downsample(pts, 400, spacing=np.ones(len(pts))), world)  # one octave: the world grid
    with pytest.raises(InputError, match="spacing"):
        downsample(pts, 400, spacing=np.zeros(len(pts)))


def test_densify_strategy_grows_and_prunes() -> None:
    g = init_from_points(np.random.default_rng(1).random((20, 3)) + [0, 0, 3], sh_degree=0)
    g.opacities[:5] = -10.0  # nearly transparent: pruned
    for k in g.params():
        setattr(g, k, torch.nn.Parameter(getattr(g, k).detach().clone()))
    opt = make_optimizer(g, {"means": 1e-3, "scales": 1e-3, "quats": 1e-3, "opacities": 1e-3, "sh0": 1e-3})
    st = DensifyStrategy(refine_start=1, refine_every=1, grow_grad2d=0.0, grow_scale3d=0.1, reset_every=0)
    m2d = torch.ones(20, 2, requires_grad=True)
    (m2d.sum() * 1e-3).backward()
    for t in g.params().values():
        t.grad = torch.ones_like(t)
    opt.step()  # Adam moments exist and must follow the new rows
    ev = st.step_post_backward(1, g, opt, {"means2d": m2d, "ids": torch.arange(20)}, 64, 48, 1.0,
                               torch.Generator().manual_seed(0))
    assert ev["pruned"] >= 5 and ev["cloned"] + ev["split"] == 20
    assert len(g) == 40 - ev["pruned"]
    assert all(opt.state[p]["exp_avg"].shape == p.shape for grp in opt.param_groups for p in grp["params"])


def test_densify_keeps_large_gaussians_until_an_opacity_reset() -> None:
    """The coverage fill's Gaussians are large on purpose: pruning by size before any opacity reset dropped them
    (the demo at 1600 iterations with densification 22.90 -> 23.68 dB once kept; README)."""

    def run(step: int, reset_every: int) -> dict:
        g = init_from_points(np.random.default_rng(2).random((10, 3)) + [0, 0, 3], sh_degree=0)
        g.scales[:] = float(np.log(0.01))
        g.scales[:3] = float(np.log(5.0))  # 5x the scene scale of 1: "too large" by prune_scale3d 0.1
        for k in g.params():
            setattr(g, k, torch.nn.Parameter(getattr(g, k).detach().clone()))
        opt = make_optimizer(g, {"means": 1e-3, "scales": 1e-3, "quats": 1e-3, "opacities": 1e-3, "sh0": 1e-3})
        st = DensifyStrategy(refine_start=1, refine_every=1, grow_grad2d=1e9, reset_every=reset_every)
        return st.step_post_backward(step, g, opt, {}, 64, 48, 1.0, torch.Generator().manual_seed(0))

    assert run(5, 0)["pruned"] == 0  # never reset: the large ones stay
    assert run(5, 10)["pruned"] == 0  # before the first reset
    assert run(15, 10)["pruned"] == 3  # after it: pruned as gsplat does


def test_contributions_are_each_gaussians_blending_weight_and_pruning_keeps_the_heaviest() -> None:
    g = _three_gaussians()
    K = torch.tensor([[60.0, 0, 32], [0, 60.0, 24], [0, 0, 1]])
    views = [View("a", torch.zeros(48, 64, 3), K, torch.eye(4, dtype=torch.float64)),
             View("b", torch.zeros(48, 64, 3), K, refine_c2w(torch.eye(4, dtype=torch.float64),
                                                            torch.tensor([0.0, 0.1, 0.0, 0.3, 0.0, 0.0],
                                                                         dtype=torch.float64)))]
    w = contributions(g, views, backend="cpu")
    # compositing is linear in the colours: Gaussian j's weight is the image sum with only j coloured (bg black)
    means, quats, scales, opac, _ = g.render_args(0)
    for j in range(3):
        col = torch.zeros(3, 3)
        col[j, 0] = 1.0
        expect = sum(float(rasterize(means, quats, scales, opac, col, viewmat_of(v.c2w).float(), K, 64, 48,
                                     backend="reference").image[..., 0].sum()) for v in views)
        assert w[j].item() == pytest.approx(expect, rel=1e-4)
    assert (w > 0).all()
    # the CPU kernels' forward-only twin (the path above) against the gradient route of another backend
    assert torch.allclose(contributions(g, views, backend="torch"), w, rtol=1e-4)
    assert torch.allclose(contributions(g, views, backend="cpu", gradient=True), w, rtol=1e-4)
    # prune to the mass the heaviest two carry: the lightest goes, from the parameters and Adam's moments alike
    for k in g.params():
        setattr(g, k, torch.nn.Parameter(getattr(g, k).detach().clone()))
    opt = make_optimizer(g, {"means": 1e-3, "scales": 1e-3, "quats": 1e-3, "opacities": 1e-3, "sh0": 1e-3})
    for t in g.params().values():
        t.grad = torch.ones_like(t)
    opt.step()
    heavy = torch.argsort(w, descending=True)[:2]
    kept_means = g.means.detach()[torch.sort(heavy).values].clone()
    ev = prune_to_mass(g, opt, w, float(w[heavy].sum() / w.sum()) - 1e-6)
    assert ev == {"pruned": 1, "gaussians": 2, "mass": pytest.approx(float(w[heavy].sum() / w.sum()) - 1e-6)}
    assert torch.equal(g.means.detach(), kept_means)
    assert all(opt.state[p]["exp_avg"].shape == p.shape for grp in opt.param_groups for p in grp["params"])
    assert prune_to_mass(g, opt, w[torch.sort(heavy).values], 1.0)["pruned"] == 0


def test_fit_prunes_what_no_view_sees_at_the_step_asked() -> None:
    target_g = _three_gaussians()
    K = torch.tensor([[60.0, 0, 32], [0, 60.0, 24], [0, 0, 1]])
    view = View("t", torch.zeros(48, 64, 3), K, torch.eye(4, dtype=torch.float64))
    with torch.no_grad():
        view.image = render_view(target_g, view).image.contiguous()
    g = _three_gaussians()
    behind = _three_gaussians()
    behind.means = behind.means * torch.tensor([1.0, 1.0, -1.0])  # behind the camera: no weight in any view
    g = Gaussians(**{k: torch.cat([getattr(g, k), getattr(behind, k)]) for k in g.params()})
    lrs = {"means": 5e-3, "scales": 2e-2, "quats": 1e-2, "opacities": 5e-2, "sh0": 2e-2}
    out = fit(g, [view], 40, lrs, 1.0, ssim_lambda=0.0, backend="cpu", progress=False, prune_mass=0.999,
              prune_at=0.25)
    ev = out["events"]
    assert out["pruning"] == ev[0]
    assert len(ev) == 1 and ev[0]["step"] == 10 and ev[0]["pruned"] >= 3 and ev[0]["gaussians"] == len(g) <= 3
    assert psnr(render_view(g, view).image.detach().numpy(), view.image.numpy()) > 30
    assert fit(g, [view], 5, lrs, 1.0, backend="cpu", progress=False)["events"] == []  # off by default
    # more views than steps before pruning (a mission): no pass over them, and the event says why
    ev = fit(g, [view] * 12, 40, lrs, 1.0, backend="cpu", progress=False, prune_mass=0.5, prune_at=0.25)["events"]
    assert ev[0]["pruned"] == 0 and "12 training views" in ev[0]["skipped"] and len(g) <= 3


def _synthetic_dataset(root: Path, n_views: int = 12, size: tuple[int, int] = (64, 48)) -> tuple:
    """A textured blob of Gaussians seen from a ring of cameras; images rendered with the reference rules."""
    rng = np.random.default_rng(0)
    n = 400
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = d * 0.6 * (1 + 0.1 * rng.random((n, 1)))
    cols = 0.5 + 0.4 * np.sign(np.sin(4 * pts))  # colour stripes
    gt = init_from_points(pts, np.clip(cols, 0, 1), sh_degree=0, init_opacity=0.8)
    w, h = size
    cam = Camera(w, h, 55.0, 55.0, w / 2, h / 2)
    poses = []
    (root / "images").mkdir(parents=True)
    names = []
    for i in range(n_views):
        a = 2 * np.pi * i / n_views
        c2w = look_at(np.array([2.5 * np.cos(a), 2.5 * np.sin(a), 0.6 + 0.2 * np.sin(3 * a)]), np.zeros(3))
        v = View(f"images/{i:03d}.png", torch.zeros(h, w, 3), torch.tensor(cam.K, dtype=torch.float32),
                 torch.tensor(c2w))
        with torch.no_grad():
            img = render_view(gt, v, backend="cpu").image.clamp(0, 1).numpy()
        save_image(root / v.name, img)
        poses.append(c2w)
        names.append(v.name)
    write_transforms(root / "transforms.json", names, np.stack(poses), [cam] * n_views)
    return pts, np.clip(cols, 0, 1), np.stack(poses), cam, names


def _align_dir(d: Path, pts, cols, poses, cam, names, keep: list[int], sim=None,
               poses_kind: str = "given") -> Path:
    s, r, t = sim if sim is not None else (1.0, np.eye(3), np.zeros(3))
    c2w = poses[keep].copy()
    c2w[:, :3, :3] = r @ c2w[:, :3, :3]
    c2w[:, :3, 3] = s * c2w[:, :3, 3] @ r.T + t
    noisy = pts + np.random.default_rng(2).normal(scale=0.03, size=pts.shape)
    write_points_ply(d / "points.ply", s * noisy @ r.T + t, cols)
    write_transforms(d / "transforms.json", [names[i] for i in keep], c2w, [cam] * len(keep))
    (d / "align.json").write_text(json.dumps({"poses": poses_kind}))
    return d


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("synthetic")
    return root, _synthetic_dataset(root / "data")


def test_train_dataset_end_to_end(synthetic, tmp_path: Path) -> None:
    root, (pts, cols, poses, cam, names) = synthetic
    ds = open_dataset(root / "data")
    train_ids = [i for i in range(len(names)) if i % 8]
    align = _align_dir(tmp_path / "align", pts, cols, poses, cam, names, train_ids)
    cfg = TrainConfig(iterations=150, max_size=None, sh_degree=0, max_gaussians=1000, refine_steps=0,
                      gaussians_per_megapixel=0)  # the budget max_gaussians alone (the bound by pixels: below)
    out = train_dataset(ds, align, tmp_path / "out", cfg, progress=False)
    check = subprocess.run([sys.executable, str(REPO.parent / "shared" / "checks" / "outputs.py"), "train",
                            str(tmp_path / "out")], capture_output=True, text=True)
    if (REPO.parent / "shared" / "checks" / "outputs.py").is_file():
        assert check.returncode == 0, check.stdout
    assert out["test_images"] == [names[0], names[8]]
    assert (tmp_path / "out" / "renders" / "test" / "000.png").is_file()
    assert (tmp_path / "out" / "renders" / "gt" / "008.png").is_file()
    assert out["registration"][names[0]].startswith("sim3 from ground truth")
    assert out["test_view_registration"].startswith("poses were given") and "no test-time pose refinement" in \
        out["test_view_registration"]
    assert out["psnr"] > 22, out["psnr"]
    assert out["coarse_steps"] == 75  # the default coarse half of the 150 steps, said in train.json
    # every cloud point and the cells of the views it leaves empty (fill_cell), nothing else, less what the pruning
    # at the end of the coarse half took away (train.json says how many)
    assert out["initial_gaussians"] == len(pts) + out["fill"]["gaussians"]
    assert out["pruning"]["step"] == 75 and out["pruning"]["mass"] == cfg.prune_mass
    assert load_ply(tmp_path / "out" / "splat.ply").means.shape == (out["initial_gaussians"]
                                                                     - out["pruning"]["pruned"], 3)
    for bad in ({"prune_mass": 1.5}, {"prune_mass": -0.1}, {"prune_at": 1.0}):  # named, nothing trained
        with pytest.raises(InputError, match="prune_mass .* prune_at"):
            train_dataset(ds, align, tmp_path / "bad", override(cfg, bad), progress=False)
    # by default the budget is bound by the training views' pixels too: cloud and fill share what it gives
    from server.splat.api import schedule

    small = override(cfg, {"gaussians_per_megapixel": 14_000, "iterations": 4})
    bound = schedule(small, len(train_ids), len(train_ids) * cam.width * cam.height).budget
    assert bound < len(pts) + out["fill"]["gaussians"]
    assert train_dataset(ds, align, tmp_path / "small", small, progress=False)["initial_gaussians"] == bound
    # the same run again with the same seed gives the same numbers (repeatable)
    again = train_dataset(ds, align, tmp_path / "out2", cfg, progress=False)
    assert again["psnr"] == out["psnr"] and again["loss_curve"] == out["loss_curve"]


def test_estimated_frame_is_registered_and_refined(synthetic, tmp_path: Path) -> None:
    """Poses up to a similarity (scale 2, rotated, shifted): test views go through Sim(3) and pose refinement."""
    root, (pts, cols, poses, cam, names) = synthetic
    ds = open_dataset(root / "data")
    train_ids = [i for i in range(len(names)) if i % 8]
    ang = 0.7
    r = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1]])
    align = _align_dir(tmp_path / "align", pts, cols, poses, cam, names, train_ids, (2.0, r, np.array([1.0, 2, 3])),
                       poses_kind="none")
    cfg = TrainConfig(iterations=150, max_size=None, sh_degree=0, max_gaussians=1000, refine_steps=30)
    out = train_dataset(ds, align, tmp_path / "out", cfg, progress=False)
    assert "test-time pose refinement" in out["registration"][names[8]]
    said = out["test_view_registration"]
    assert said.startswith("poses were estimated") and "Sim(3)" in said and "2 by" in said, said
    assert "test-time pose refinement with the Gaussians frozen (30 Adam steps" in said, said
    assert out["pose_source"] == "estimated" and out["psnr"] > 22, out["psnr"]


@pytest.mark.parametrize(("coarse_factor", "patience"), [(1, 0), (2, 0), (2, 20)])
def test_pose_refinement_recovers_offset(synthetic, coarse_factor: int, patience: int) -> None:
    """A pushed pose comes back to within half its error, every step run (with patience 20 too: its loss never
    stalls that long here; 5 or 10 stop it on a plateau at 27 or 72 steps, 6 and 4 cm off)."""
    root, (pts, cols, poses, cam, names) = synthetic
    g = init_from_points(pts, cols, sh_degree=0, init_opacity=0.8)
    ds = open_dataset(root / "data")
    v = View(names[3], torch.from_numpy(ds.image(3)), torch.tensor(cam.K, dtype=torch.float32),
             torch.tensor(poses[3]))
    off = refine_c2w(v.c2w, torch.tensor([0.02, -0.03, 0.01, 0.05, -0.04, 0.03], dtype=torch.float64))
    ref, note = refine_pose(g, v, off, steps=150, lr=3e-3, coarse_factor=coarse_factor, patience=patience)
    assert note["coarse_steps"] == (90 if coarse_factor == 2 else 0)
    assert note["steps_run"] == 150, note["steps_run"]
    if patience:  # the same view already at its pose: the loss stalls at once and the stages end early
        _, still = refine_pose(g, v, ref, steps=150, lr=3e-3, coarse_factor=coarse_factor, patience=5)
        assert still["steps_run"] < 150, still["steps_run"]
    err0 = float((off[:3, 3] - v.c2w[:3, 3]).norm())
    err1 = float((ref[:3, 3] - v.c2w[:3, 3]).norm())
    assert note["loss_after"] < note["loss_before"] and err1 < 0.5 * err0, (err0, err1)


def test_downscaled_view_matches_camera_scaling() -> None:
    cam = Camera(64, 48, 50.0, 52.0, 31.0, 23.5)
    img = torch.rand(48, 64, 3)
    v = View("a.png", img, torch.tensor(cam.K, dtype=torch.float32), torch.eye(4, dtype=torch.float64))
    d = downscaled(v, 2)
    assert (d.width, d.height) == (32, 24)
    assert torch.allclose(d.K, torch.tensor(cam.scaled_to(32, 24).K, dtype=torch.float32))
    assert torch.allclose(d.image[0, 0], img[:2, :2].reshape(-1, 3).mean(0))


def test_camera_and_image_sizes_that_disagree(synthetic, tmp_path: Path) -> None:
    root, (pts, cols, poses, cam, names) = synthetic
    ds = open_dataset(root / "data")
    wrong = Camera(64, 64, 55.0, 55.0, 32, 32)  # square camera for 64x48 images
    align = _align_dir(tmp_path / "align", pts, cols, poses, wrong, names, [1, 2, 3])
    with pytest.raises(InputError, match="aspect"):
        prepare_scene(ds, align, TrainConfig(max_size=None))
    with pytest.raises(InputError, match="points"):
        prepare_scene(ds, tmp_path / "missing", TrainConfig())


def test_bad_cloud_in_align_dir_is_named(synthetic, tmp_path: Path) -> None:
    root, (pts, cols, poses, cam, names) = synthetic
    ds = open_dataset(root / "data")
    align = _align_dir(tmp_path / "align", pts, cols, poses, cam, names, [1, 2, 3])
    bad = pts.copy()
    bad[5, 2] = np.nan
    write_points_ply(align / "points.ply", bad, cols)
    with pytest.raises(InputError, match=r"points\.ply: 1 of 400 points contain NaN"):
        prepare_scene(ds, align, TrainConfig(max_size=None))
    write_points_ply(align / "points.ply", pts[:0], cols[:0])
    with pytest.raises(InputError, match=r"points\.ply: the point cloud is empty"):
        prepare_scene(ds, align, TrainConfig(max_size=None))


def test_rasterize_checks_colour_shape() -> None:
    g = _three_gaussians()
    m, q, s, o, sh = g.render_args()
    with pytest.raises(InputError, match="SH colors"):
        rasterize(m, q, s, o, sh, torch.eye(4), torch.eye(3), 8, 8, sh_degree=2)


def _scene_of(train: list[View], test: list[View]):
    from server.splat.api import SplatScene

    return SplatScene(train, test, [False] * len(test), np.zeros((0, 3)), np.zeros((0, 3)), None, 1.0)


def test_test_views_take_the_correction_interpolated_at_their_place_in_the_flight() -> None:
    """Corrections are world-frame (a turn about the camera centre, a shift of it), linear between knots: a
    held-out view halfway between two training views moves by the mean of their shifts, one past the ends by the
    end's; a turn leaves the centre where it was. Without camera refinement nothing moves."""
    from server.splat.api import TrainOutcome, corrected_test_views, refined_train_views

    def view(i: int, x: float) -> View:
        c2w = torch.tensor(look_at(np.array([x, 2.0, 0.5]), np.zeros(3)))
        return View(f"{i:03d}.png", torch.zeros(4, 4, 3), torch.eye(3), c2w, i)

    train, test = [view(1, 0.0), view(3, 1.0), view(6, 2.0)], [view(0, -0.5), view(2, 0.5), view(7, 2.5)]
    deltas = [[0.0, 0.0, 0.0, 0.1, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, -0.2], [0.0, 0.0, 0.3, 0.0, 0.0, 0.0]]
    out = TrainOutcome(None, 0, 0.0, 0.0, {"camera_deltas": deltas, "camera_knots": [1, 3, 6]}, 0, "cpu")
    scene = _scene_of(train, test)
    refined, moved = refined_train_views(scene, out), corrected_test_views(scene, out)
    shift = [m.c2w[:3, 3] - t.c2w[:3, 3] for m, t in zip(moved, test, strict=True)]
    assert torch.allclose(shift[0], torch.tensor([0.1, 0.0, 0.0], dtype=torch.float64))  # before the first knot
    assert torch.allclose(shift[1], torch.tensor([0.05, 0.0, -0.1], dtype=torch.float64))  # halfway
    assert torch.allclose(shift[2], torch.zeros(3, dtype=torch.float64))  # a turn past the last knot: centre kept
    turned = moved[2].c2w[:3, :3] @ test[2].c2w[:3, :3].T
    assert torch.isclose(turned[0, 0], torch.cos(torch.tensor(0.3, dtype=torch.float64)))  # 0.3 rad about z
    assert torch.allclose(moved[2].c2w[:3, :3].T @ moved[2].c2w[:3, :3], torch.eye(3, dtype=torch.float64))
    assert torch.allclose(refined[1].c2w[:3, 3] - train[1].c2w[:3, 3], torch.tensor([0.0, 0.0, -0.2],
                                                                                  dtype=torch.float64))
    none = TrainOutcome(None, 0, 0.0, 0.0, {"camera_deltas": None}, 0, "cpu")
    assert corrected_test_views(scene, none) is test


def test_correction_knots_span_the_flight() -> None:
    from server.splat.train import correction_knots

    assert correction_knots([5, 1, 9, 3], 0).tolist() == [1, 3, 5, 9]
    assert correction_knots([5, 1, 9, 3], 4).tolist() == [1, 5, 9]
    assert correction_knots([1, 10], 4).tolist() == [1, 5, 9, 13]
    with pytest.raises(ValueError, match="dataset index"):
        correction_knots([-1, 2], 0)


def test_camera_lr_reaches_the_training_poses(synthetic, tmp_path: Path) -> None:
    """refine_cameras moves the training cameras at camera_lr (0: not at all), on knots or per view, and
    evaluation says so."""
    from server.splat.api import prepare_scene, refined_train_views, train

    root, (pts, cols, poses, cam, names) = synthetic
    ds = open_dataset(root / "data")
    align = _align_dir(tmp_path / "align", pts, cols, poses, cam, names, [i for i in range(len(names)) if i % 8])
    shifts, turns = [], []
    for lr, span, rot_lr in ((0.0, 0, None), (1e-4, 0, None), (1e-3, 0, None), (1e-3, 4, None), (1e-3, 4, 0.0)):
        cfg = TrainConfig(iterations=30, max_size=None, sh_degree=0, max_gaussians=1000, refine_steps=0,
                          refine_cameras="on", camera_lr=lr, camera_span=span, camera_rot_lr=rot_lr)
        scene = prepare_scene(ds, align, cfg)
        outcome = train(scene, cfg, progress=False)
        pairs = list(zip(refined_train_views(scene, outcome), scene.train_views, strict=True))
        shifts.append(max(float((a.c2w[:3, 3] - b.c2w[:3, 3]).abs().max()) for a, b in pairs))
        turns.append(max(float((a.c2w[:3, :3] - b.c2w[:3, :3]).abs().max()) for a, b in pairs))
    assert shifts[0] == 0.0 and 0 < shifts[1] < shifts[2] and shifts[3] > 0, shifts
    assert turns[0] == 0.0 and turns[3] > 0 and turns[4] == 0.0 and shifts[4] > 0, turns  # camera_rot_lr 0: no turn
    out = train_dataset(ds, align, tmp_path / "out", cfg, progress=False)
    assert "each test view moved with the training views' corrections around it" in out["test_view_registration"]


def test_camera_refinement_auto_follows_the_poses(synthetic, tmp_path: Path) -> None:
    """refine_cameras auto refines where the poses rest on odometry priors, not where they were estimated from the
    images or given; train.json's note says what ran; a config that wrote the old boolean still reads."""
    from server.splat.api import camera_refinement_note, prepare_scene, refines_cameras, train
    from shared.config import from_dict, to_dict

    root, (pts, cols, poses, cam, names) = synthetic
    ds = open_dataset(root / "data")
    keep = [i for i in range(len(names)) if i % 8]
    cfg = TrainConfig(iterations=20, max_size=None, sh_degree=0, max_gaussians=500, refine_steps=0)
    ran = {}
    for kind in ("prior", "none", "given"):
        scene = prepare_scene(ds, _align_dir(tmp_path / kind, pts, cols, poses, cam, names, keep, poses_kind=kind),
                              cfg)
        ran[kind] = refines_cameras(cfg, scene)
        assert not refines_cameras(replace(cfg, refine_cameras="off"), scene)
        assert refines_cameras(replace(cfg, refine_cameras="on"), scene)
    assert ran == {"prior": True, "none": False, "given": False}
    note = camera_refinement_note(cfg, train(scene, replace(cfg, refine_cameras="on"), progress=False))
    assert note["ran"] and note["knots"] >= 2 and note["max_shift"] > 0
    assert camera_refinement_note(cfg, train(scene, cfg, progress=False)) == {"setting": "auto", "ran": False}
    old = to_dict(cfg)
    old["refine_cameras"] = True  # written before the setting took auto|on|off
    assert from_dict(TrainConfig, old).refine_cameras == "on"
    with pytest.raises(InputError, match="refine_cameras 'maybe'"):
        refines_cameras(replace(cfg, refine_cameras="maybe"), scene)
    with pytest.raises(InputError, match="refine_steps -1 must not be negative"):
        prepare_scene(ds, tmp_path / "given", replace(cfg, refine_steps=-1))


def test_fill_points_cover_what_the_cloud_misses() -> None:
    """A camera at the origin looking down +z at a cloud over the left half of its view (depths 2 and 4 m): every
    16-pixel cell of the right half gets one point on its centre ray at the 95th-percentile depth with the
    image's colour there, the covered left half none; a view the cloud covers entirely gets none."""
    from server.splat.api import fill_points

    w, h, f, cell = 64, 48, 50.0, 16
    K = torch.tensor([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])
    img = torch.zeros(h, w, 3)
    img[:, w // 2:] = torch.tensor([0.2, 0.4, 0.6])
    view = View("v", img, K, torch.eye(4, dtype=torch.float64))
    u, v = np.meshgrid(np.arange(0, w // 2) + 0.5, np.arange(h) + 0.5)
    z = np.where(u < w // 4, 2.0, 4.0)
    cloud = np.stack([(u - w / 2) / f * z, (v - h / 2) / f * z, z], -1).reshape(-1, 3)
    pts, cols, sizes = fill_points([view], cloud, cell)
    assert len(pts) == (w // 2 // cell) * (h // cell)
    np.testing.assert_allclose(pts[:, 2], np.percentile(cloud[:, 2], 95))
    np.testing.assert_allclose(sizes, cell * pts[:, 2] / f)
    px = f * pts[:, 0] / pts[:, 2] + w / 2
    py = f * pts[:, 1] / pts[:, 2] + h / 2
    assert np.all(px > w / 2) and np.allclose((px - w / 2) % cell, cell / 2) and np.allclose(py % cell, cell / 2)
    np.testing.assert_allclose(cols, np.tile([0.2, 0.4, 0.6], (len(cols), 1)), atol=1e-6)
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    full = np.stack([(u - w / 2) / f * 3, (v - h / 2) / f * 3, np.full_like(u, 3.0)], -1).reshape(-1, 3)
    assert len(fill_points([view], full, cell)[0]) == 0


@pytest.mark.parametrize("depth", ["far", "local"])
def test_fill_levels_fill_holes_inside_covered_cells(depth: str) -> None:
    """Two levels (16 then 8 px): the cloud covers the left half but for one 8-pixel hole inside a covered
    16-pixel cell; the empty 16-pixel cells of the right half get one point each at the far depth, the hole one
    8-pixel point (at the far depth, or with ``local`` at the depth of the surface around it), nothing else."""
    from server.splat.api import fill_points

    w, h, f = 64, 48, 50.0
    K = torch.tensor([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])
    view = View("v", torch.full((h, w, 3), 0.5), K, torch.eye(4, dtype=torch.float64))
    u, v = np.meshgrid(np.arange(0, w // 2) + 0.5, np.arange(h) + 0.5)
    keep = ~((u > 8) & (u < 16) & (v > 8) & (v < 16))
    u, v = u[keep], v[keep]
    z = np.where(u < w // 4, 2.0, 4.0)
    cloud = np.stack([(u - w / 2) / f * z, (v - h / 2) / f * z, z], -1).reshape(-1, 3)
    far = np.percentile(z, 95)
    pts, _, sizes = fill_points([view], cloud, 16, levels=2, depth=depth)
    assert len(pts) == 6 + 1
    px, py = f * pts[:, 0] / pts[:, 2] + w / 2, f * pts[:, 1] / pts[:, 2] + h / 2
    hole = np.flatnonzero(px < w / 2)
    assert len(hole) == 1 and np.allclose([px[hole[0]], py[hole[0]]], [12, 12])
    np.testing.assert_allclose(pts[hole, 2], 2.0 if depth == "local" else far)
    np.testing.assert_allclose(sizes[hole], 8 * pts[hole, 2] / f)
    np.testing.assert_allclose(np.delete(pts[:, 2], hole), far)
    np.testing.assert_allclose(np.delete(sizes, hole), 16 * far / f)
    # the first level further off (far_factor) and one level as before: the hole is not filled
    pts3, _, _ = fill_points([view], cloud, 16, levels=1, far_factor=3.0)
    assert len(pts3) == 6 and np.allclose(pts3[:, 2], 3 * far)
    with pytest.raises(InputError, match="cannot be halved"):
        fill_points([view], cloud, 12, levels=4)


def test_fill_keeps_the_budget_and_says_how_many(synthetic, tmp_path: Path) -> None:
    """``fill_cell`` on a run whose cloud lost half the scene: Gaussians are added, the initial ones stay within
    the budget, and train.json says how many filled."""
    root, (pts, cols, poses, cam, names) = synthetic
    ds = open_dataset(root / "data")
    half = pts[:, 0] < np.median(pts[:, 0])
    align = _align_dir(tmp_path / "align", pts[half], cols[half], poses, cam, names,
                       [i for i in range(len(names)) if i % 8])
    cfg = TrainConfig(iterations=3, max_size=None, sh_degree=0, max_gaussians=300, fill_cell=8, refine_steps=0)
    train_dataset(ds, align, tmp_path / "t", cfg, progress=False)
    t = json.loads((tmp_path / "t" / "train.json").read_text())
    assert t["fill"]["cell"] == 8 and t["fill"]["gaussians"] > 0
    assert t["initial_gaussians"] <= 300


def test_fill_gaussians_take_their_cells_size_and_opacity(synthetic, tmp_path: Path) -> None:
    """The fill's Gaussians (the model's last ones before training) sit at :func:`fill_points`' points, each as wide
    as ``fill_scale`` times its cell at its depth, at ``fill_opacity``; the cloud's keep ``init_opacity``."""
    from server.splat.api import fill_points, train
    from server.splat.model import init_from_points

    root, (pts, cols, poses, cam, names) = synthetic
    ds = open_dataset(root / "data")
    half = pts[:, 0] < np.median(pts[:, 0])
    align = _align_dir(tmp_path / "align", pts[half], cols[half], poses, cam, names,
                       [i for i in range(len(names)) if i % 8])
    cfg = TrainConfig(max_size=None, sh_degree=0, max_gaussians=100_000, fill_cell=16, fill_levels=2,
                      fill_depth="local", fill_scale=0.5, fill_opacity=0.4, refine_steps=0)
    scene = prepare_scene(ds, align, cfg)
    out = train(scene, cfg, progress=False, iterations=0)
    cloud = init_from_points(scene.points, scene.colors, None, cfg.max_gaussians, 0).means.numpy()
    want, _, sizes = fill_points(scene.train_views, cloud, 16, 2, "local")
    n = out.fill["gaussians"]
    assert n == len(want) > 0 and out.fill["levels"] == 2 and len(out.gaussians) == len(cloud) + n
    g = out.gaussians
    np.testing.assert_allclose(g.means[-n:].numpy(), want, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(torch.exp(g.scales[-n:]).numpy(), np.repeat(0.5 * sizes[:, None], 3, 1), rtol=1e-5)
    np.testing.assert_allclose(torch.sigmoid(g.opacities[-n:]).numpy(), 0.4, rtol=1e-5)
    np.testing.assert_allclose(torch.sigmoid(g.opacities[:-n]).numpy(), cfg.init_opacity, rtol=1e-5)
