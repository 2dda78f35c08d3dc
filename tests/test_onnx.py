"""ONNX backend: a tiny network with DUSt3R's inputs and outputs, exported and run through the real session
code; DUSt3R's preprocessing arithmetic; wrong model files."""

from __future__ import annotations

import numpy as np
import pytest

from server.pointmaps.onnx import OnnxBackend, dust3r_crop_box, dust3r_preprocess, providers
from server.views import View
from shared.camera import Camera
from shared.errors import InputError

torch = pytest.importorskip("torch")
FOCAL = 50.0


class TinyPair(torch.nn.Module):
    """pts = pixel ray * (2 + mean channel); conf = 1 + exp(mean channel); view 2 shifted by +0.1 in x."""

    def forward(self, img1: torch.Tensor, img2: torch.Tensor):  # noqa: ANN201
        h, w = img1.shape[-2:]
        v, u = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                              indexing="ij")
        rays = torch.stack([(u - (w - 1) / 2) / FOCAL, (v - (h - 1) / 2) / FOCAL, torch.ones_like(u)], -1)
        m1, m2 = img1.mean(1)[0], img2.mean(1)[0]
        p1 = rays * (2 + m1)[..., None]
        p2 = rays * (2 + m2)[..., None] + torch.tensor([0.1, 0.0, 0.0])
        return p1[None], (1 + torch.exp(m1))[None], p2[None], (1 + torch.exp(m2))[None]


def _expected(img: np.ndarray, shift: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    h, w = img.shape[:2]
    x = (np.round(img * 255) / 255 - 0.5) / 0.5
    m = x.mean(-1)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    rays = np.stack([(u - (w - 1) / 2) / FOCAL, (v - (h - 1) / 2) / FOCAL, np.ones_like(u)], -1)
    return rays * (2 + m)[..., None] + [shift, 0, 0], 1 - 1 / (1 + np.exp(m))


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    from server.pointmaps.export import export_module

    return export_module(TinyPair(), 48, 64, tmp_path_factory.mktemp("onnx") / "tiny.onnx")


def _view(name: str, w: int, h: int, seed: int) -> View:
    img = np.random.default_rng(seed).random((h, w, 3)).astype(np.float32)
    return View(name, img, Camera(w, h, FOCAL, FOCAL, (w - 1) / 2, (h - 1) / 2), None, None)


def test_crop_box_matches_dust3r_arithmetic():
    # (W, H) -> resized (W, H), cropped (W, H) as DUSt3R's load_images(size=512) computes them
    cases = {(1080, 1920): ((288, 512), (288, 512)), (640, 480): ((512, 384), (512, 384)),
             (700, 500): ((512, 366), (512, 352)), (1000, 1000): ((512, 512), (512, 384)),
             (1024, 577): ((512, 288), (512, 288))}
    for (w, h), (resized, cropped) in cases.items():
        (rw, rh), (l_, t_, r_, b_) = dust3r_crop_box(w, h, 512)
        assert (rw, rh) == resized
        assert (r_ - l_, b_ - t_) == cropped
        assert (r_ - l_) % 16 == 0 and (b_ - t_) % 16 == 0


def test_preprocess_normalisation():
    img = np.full((48, 64, 3), 0.75, np.float32)
    x, scale, off = dust3r_preprocess(img, 64)
    assert x.shape == (1, 3, 48, 64) and x.dtype == np.float32
    assert scale == 1.0 and off == (0, 0)
    np.testing.assert_allclose(x, (round(0.75 * 255) / 255 - 0.5) / 0.5, atol=1e-6)


def test_onnx_round_trip(tiny_model):
    be = OnnxBackend(tiny_model, size=64, provider_list=providers())
    vi, vj = _view("a.png", 64, 48, 0), _view("b.png", 64, 48, 1)
    pm = be.infer(vi, vj, 0, 1)
    pi, ci = _expected(vi.image)
    pj, cj = _expected(vj.image, 0.1)
    np.testing.assert_allclose(pm.pts_i, pi, atol=1e-5)
    np.testing.assert_allclose(pm.pts_j, pj, atol=1e-5)
    np.testing.assert_allclose(pm.conf_i, ci, atol=1e-5)
    np.testing.assert_allclose(pm.conf_j, cj, atol=1e-5)
    assert "CPUExecutionProvider" in be.session.get_providers()


def test_onnx_crop_maps_back_to_view_grid(tiny_model):
    be = OnnxBackend(tiny_model, size=64)
    # 64x52 -> resized 64x52 -> crop 64x48 (2 rows off the top and bottom)
    vi, vj = _view("a.png", 64, 52, 2), _view("b.png", 64, 52, 3)
    pm = be.infer(vi, vj, 0, 1)
    assert pm.pts_i.shape == (52, 64, 3)
    assert np.all(pm.conf_i[:2] == 0) and np.all(pm.conf_i[-2:] == 0) and np.all(pm.conf_i[2:-2] > 0)
    pi, _ = _expected(vi.image[2:-2])
    np.testing.assert_allclose(pm.pts_i[2:-2], pi, atol=1e-5)


def test_onnx_wrong_shape_for_model(tiny_model):
    be = OnnxBackend(tiny_model, size=64)
    with pytest.raises(InputError, match="re-export"):
        be.infer(_view("a.png", 48, 64, 0), _view("b.png", 48, 64, 1), 0, 1)


def test_onnx_wrong_signature(tmp_path):
    class One(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return x * 2

    p = tmp_path / "wrong.onnx"
    torch.onnx.export(One(), (torch.zeros(1, 3, 16, 16),), str(p), input_names=["x"], output_names=["y"],
                      dynamo=False)
    with pytest.raises(InputError, match="wrong.onnx.*wrong signature"):
        OnnxBackend(p)
    bad = tmp_path / "garbage.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(InputError, match="garbage.onnx"):
        OnnxBackend(bad)
    with pytest.raises(InputError, match="not found"):
        OnnxBackend(tmp_path / "missing.onnx")


def test_onnx_nan_output(tmp_path):
    from server.pointmaps.export import export_module

    class NanPair(TinyPair):
        def forward(self, img1, img2):  # noqa: ANN001, ANN201
            p1, c1, p2, c2 = super().forward(img1, img2)
            return p1 * torch.tensor(float("nan")), c1, p2, c2

    p = export_module(NanPair(), 48, 64, tmp_path / "nan.onnx")
    with pytest.raises(InputError, match="pts3d_1 has NaN"):
        OnnxBackend(p, size=64).infer(_view("a.png", 64, 48, 0), _view("b.png", 64, 48, 1), 0, 1)


def test_export_without_model_code(tmp_path):
    from server.pointmaps.export import export_onnx

    ck = tmp_path / "model.pth"
    ck.write_bytes(b"x")
    with pytest.raises(InputError, match="dust3r"):
        export_onnx(ck, "dust3r")
    with pytest.raises(InputError, match="not found"):
        export_onnx(tmp_path / "none.pth", "mast3r")


class RopeLike(torch.nn.Module):
    """The two ops of DUSt3R's code torch's exporter has no symbolic for: CroCo's patch positions
    (``cartesian_prod``) and the ``exp`` depth mode (``expm1``)."""

    def forward(self, img1: torch.Tensor, img2: torch.Tensor):  # noqa: ANN201
        h, w = img1.shape[-2:]
        pos = torch.cartesian_prod(torch.arange(h), torch.arange(w)).to(img1.dtype).reshape(h, w, 2)
        d1, d2 = torch.expm1(img1.mean(1)[0]), torch.expm1(img2.mean(1)[0])
        p1 = torch.cat([pos, d1[..., None]], -1)
        p2 = torch.cat([pos.flip(-1), d2[..., None]], -1)
        return p1[None], (1 + d1.abs())[None], p2[None], (1 + d2.abs())[None]


def test_export_writes_the_ops_dust3r_needs(tmp_path):
    from server.pointmaps.export import export_module

    path = export_module(RopeLike(), 32, 48, tmp_path / "rope.onnx")
    be = OnnxBackend(path, size=48)
    rng = np.random.default_rng(1)
    x1, x2 = (rng.uniform(-1, 1, (1, 3, 32, 48)).astype(np.float32) for _ in range(2))
    got = be.run(x1, x2)
    with torch.no_grad():
        ref = RopeLike()(torch.from_numpy(x1), torch.from_numpy(x2))
    for name, r in zip(("pts3d_1", "conf_1", "pts3d_2", "conf_2"), ref, strict=True):
        np.testing.assert_allclose(got[name], r.numpy(), rtol=1e-5, atol=1e-6, err_msg=name)
    assert got["pts3d_1"][0, 2, 5, :2].tolist() == [2.0, 5.0]  # row-major positions: (y, x) for every patch
