"""DUSt3R/MASt3R exported to ONNX (``exploregs export-onnx``), run with ONNX Runtime (CUDA provider when
present, else CPU).

Model signature (what :mod:`server.pointmaps.export` writes): inputs ``img1``, ``img2`` float32
``(1, 3, H, W)``; outputs ``pts3d_1`` ``(1, H, W, 3)`` (view 1 in its own frame), ``conf_1`` ``(1, H, W)``,
``pts3d_2`` ``(1, H, W, 3)`` (view 2 in view 1's frame, DUSt3R's ``pts3d_in_other_view``), ``conf_2``.

Preprocessing is DUSt3R's ``load_images`` exactly: long side resized to ``size`` with PIL (LANCZOS when
shrinking, BICUBIC otherwise, sides rounded), centre crop to multiples of 16 (``halfw = ((2*cx)//16)*8``),
then ``(x - 0.5) / 0.5``; applied here to the view's image (undistorted, at the evaluated size). Outputs
are mapped back to the view's pixel grid (nearest), pixels outside the crop get confidence 0, and DUSt3R's
confidence (``1 + exp(x)`` >= 1) becomes ``1 - 1/conf`` in [0, 1).

Quality with real DUSt3R/MASt3R weights is unmeasured here (the weights are CC BY-NC-SA and cannot be
fetched on this machine); the tests check the session code with a tiny exported network."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from server.pointmaps.base import PairPointmap, PointmapBackend, check_pair_views
from shared.errors import InputError

INPUTS = ("img1", "img2")
OUTPUTS = ("pts3d_1", "conf_1", "pts3d_2", "conf_2")


def dust3r_crop_box(width: int, height: int, size: int = 512) -> tuple[tuple[int, int], tuple[int, int, int, int]]:
    """DUSt3R's resized size ``(W, H)`` and crop box ``(left, top, right, bottom)`` for long side ``size``."""
    s = max(width, height)
    new = tuple(int(round(x * size / s)) for x in (width, height))
    w, h = new
    cx, cy = w // 2, h // 2
    halfw, halfh = ((2 * cx) // 16) * 8, ((2 * cy) // 16) * 8
    if w == h:  # DUSt3R: a square image is cropped to 4:3 unless square_ok
        halfh = 3 * halfw // 4
    return (w, h), (cx - halfw, cy - halfh, cx + halfw, cy + halfh)


def dust3r_preprocess(image: np.ndarray, size: int = 512) -> tuple[np.ndarray, float, tuple[int, int]]:
    """Float RGB HxWx3 in [0, 1] -> ``(1, 3, H', W')`` float32 in [-1, 1], the resize factor and the crop
    offset ``(left, top)`` (DUSt3R's ``load_images`` + ``ImgNorm``)."""
    from PIL import Image

    from shared.images import to_uint8

    h0, w0 = image.shape[:2]
    pil = Image.fromarray(to_uint8(image))
    (w, h), box = dust3r_crop_box(w0, h0, size)
    interp = Image.LANCZOS if max(w0, h0) > size else Image.BICUBIC
    pil = pil.resize((w, h), interp).crop(box)
    a = np.asarray(pil, dtype=np.float32) / 255.0
    x = ((a - 0.5) / 0.5).transpose(2, 0, 1)[None]
    return np.ascontiguousarray(x, dtype=np.float32), w / w0, (box[0], box[1])


def _to_view_grid(arr: np.ndarray, shape: tuple[int, int], scale: float, offset: tuple[int, int]) -> np.ndarray:
    """Nearest sample of a model-grid array (h, w[, c]) at every pixel of the view grid; NaN outside."""
    h, w = shape
    hm, wm = arr.shape[:2]
    u = np.floor((np.arange(w) + 0.5) * scale - offset[0]).astype(int)
    v = np.floor((np.arange(h) + 0.5) * scale - offset[1]).astype(int)
    inside = (u[None, :] >= 0) & (u[None, :] < wm) & (v[:, None] >= 0) & (v[:, None] < hm)
    out = arr[np.clip(v, 0, hm - 1)][:, np.clip(u, 0, wm - 1)].astype(np.float64)
    out[~inside] = np.nan
    return out


def providers() -> list[str]:
    """CUDA first when onnxruntime has it, then CPU."""
    import onnxruntime as ort

    avail = ort.get_available_providers()
    return [p for p in ("CUDAExecutionProvider", "CPUExecutionProvider") if p in avail]


class OnnxBackend(PointmapBackend):
    """Pointmaps from an exported DUSt3R/MASt3R model."""

    name = "onnx"

    def __init__(self, model: str | Path, size: int = 512, provider_list: list[str] | None = None) -> None:
        import onnxruntime as ort

        self.path = Path(model)
        if not self.path.is_file():
            raise InputError(f"ONNX model not found: {self.path}")
        try:
            self.session = ort.InferenceSession(str(self.path), providers=provider_list or providers())
        except Exception as e:  # noqa: BLE001 - onnxruntime raises its own types
            raise InputError(f"{self.path}: cannot load as an ONNX model ({e})") from e
        ins = {i.name: i for i in self.session.get_inputs()}
        outs = {o.name: o for o in self.session.get_outputs()}
        if set(INPUTS) - set(ins) or set(OUTPUTS) - set(outs):
            raise InputError(f"{self.path}: wrong signature: inputs {sorted(ins)} outputs {sorted(outs)}; expected "
                             f"inputs {list(INPUTS)} and outputs {list(OUTPUTS)} (made by `exploregs export-onnx`)")
        shp = ins["img1"].shape
        if len(shp) != 4 or shp[1] not in (3, "3"):
            raise InputError(f"{self.path}: input img1 must be (1, 3, H, W), got {shp}")
        self.fixed_hw = tuple(shp[2:]) if all(isinstance(s, int) for s in shp[2:]) else None
        self.size = size

    def run(self, x1: np.ndarray, x2: np.ndarray) -> dict[str, np.ndarray]:
        """Raw model outputs for two preprocessed images."""
        if self.fixed_hw is not None and x1.shape[2:] != self.fixed_hw:
            raise InputError(f"{self.path}: the model was exported for {self.fixed_hw[1]}x{self.fixed_hw[0]} "
                             f"(WxH) but the views preprocess to {x1.shape[3]}x{x1.shape[2]}; re-export with "
                             f"--shape {x1.shape[2]}x{x1.shape[3]}")
        res = self.session.run(list(OUTPUTS), {"img1": x1, "img2": x2})
        return dict(zip(OUTPUTS, res, strict=True))

    def infer(self, vi, vj, i: int, j: int, seed: np.ndarray | None = None) -> PairPointmap:  # noqa: ANN001
        check_pair_views(vi, vj)
        x1, s1, o1 = dust3r_preprocess(vi.image, self.size)
        x2, s2, o2 = dust3r_preprocess(vj.image, self.size)
        r = self.run(x1, x2)
        for k, v in r.items():
            if not np.all(np.isfinite(v)):
                raise InputError(f"{self.path}: output {k} has NaN or infinite values for views "
                                 f"{vi.name!r}, {vj.name!r}")
        shape = vi.image.shape[:2]
        maps = []
        for pts, conf, sc, off in ((r["pts3d_1"], r["conf_1"], s1, o1), (r["pts3d_2"], r["conf_2"], s2, o2)):
            p = _to_view_grid(np.asarray(pts)[0], shape, sc, off)
            c = _to_view_grid(np.asarray(conf)[0], shape, sc, off)
            ok = np.isfinite(c) & np.isfinite(p).all(-1)
            c = np.where(ok, 1.0 - 1.0 / np.maximum(np.nan_to_num(c, nan=1.0), 1.0), 0.0)
            p = np.where(ok[..., None], np.nan_to_num(p), 0.0)
            maps.append((p, c))
        return PairPointmap(i, j, maps[0][0], maps[1][0], maps[0][1], maps[1][1], None,
                            float(maps[0][1].sum() + maps[1][1].sum())).validate()
