"""``exploregs export-onnx``: DUSt3R / MASt3R (the user's own install of that model code and checkpoint) to an
ONNX file with the signature :mod:`server.pointmaps.onnx` runs. The model code is imported lazily; a clear
InputError says what to install when it is missing."""

from __future__ import annotations

import sys
from pathlib import Path

from server.config import EXPORT_SIZE
from server.pointmaps.onnx import INPUTS, OUTPUTS, dust3r_crop_box
from shared.errors import InputError


def _load_model(checkpoint: Path, arch: str):  # noqa: ANN202
    try:
        if arch == "dust3r":
            from dust3r.model import AsymmetricCroCo3DStereo as Model  # type: ignore[import-not-found]
        elif arch == "mast3r":
            from mast3r.model import AsymmetricMASt3R as Model  # type: ignore[import-not-found]
        else:
            raise InputError(f"--arch {arch!r}: expected dust3r or mast3r")
    except ImportError as e:
        repo = "naver/dust3r" if arch == "dust3r" else "naver/mast3r"
        raise InputError(f"--arch {arch}: cannot import the {arch} model code ({e}); install it from {repo} "
                         f"(with its croco submodule) and put it on PYTHONPATH") from e
    try:
        model = Model.from_pretrained(str(checkpoint))
    except Exception as e:  # noqa: BLE001 - whatever the model code raises on a bad checkpoint
        raise InputError(f"--checkpoint {checkpoint}: cannot load a {arch} model from it ({e})") from e
    return model.eval()


def wrap_model(model):  # noqa: ANN001, ANN201
    """A module ``(img1, img2) -> (pts3d_1, conf_1, pts3d_2, conf_2)`` around DUSt3R's two-view forward."""
    import torch

    class PairModel(torch.nn.Module):
        def __init__(self, m) -> None:  # noqa: ANN001
            super().__init__()
            self.m = m

        def forward(self, img1: torch.Tensor, img2: torch.Tensor):  # noqa: ANN201
            shape1 = torch.tensor([list(img1.shape[-2:])], dtype=torch.int64)
            shape2 = torch.tensor([list(img2.shape[-2:])], dtype=torch.int64)
            v1 = {"img": img1, "true_shape": shape1, "idx": [0], "instance": ["0"]}
            v2 = {"img": img2, "true_shape": shape2, "idx": [1], "instance": ["1"]}
            r1, r2 = self.m(v1, v2)
            return r1["pts3d"], r1["conf"], r2["pts3d_in_other_view"], r2["conf"]

    return PairModel(model).eval()


def _cartesian_prod(g, tensors):  # noqa: ANN001, ANN202
    """ONNX for ``torch.cartesian_prod(a, b)`` of two 1D tensors (CroCo's RoPE patch positions; torch's exporter
    has no symbolic for it): ``(len(a) * len(b), 2)``, ``a`` repeated per element, ``b`` tiled."""
    import torch
    from torch.onnx import symbolic_helper

    parts = symbolic_helper._unpack_list(tensors)
    if len(parts) != 2:
        raise InputError(f"export: cartesian_prod of {len(parts)} tensors is not supported (two only)")
    a, b = parts
    zero, one, flat = (g.op("Constant", value_t=torch.tensor([v])) for v in (0, 1, -1))
    grid = g.op("Concat", g.op("Shape", a), g.op("Shape", b), axis_i=0)
    cols = [g.op("Unsqueeze", g.op("Reshape", g.op("Expand", g.op("Unsqueeze", t, ax), grid), flat), one)
            for t, ax in ((a, one), (b, zero))]
    return g.op("Concat", *cols, axis_i=1)


def _expm1(g, x):  # noqa: ANN001, ANN202
    """ONNX for ``torch.expm1`` (DUSt3R's ``exp`` depth mode; no symbolic in torch's exporter): ``exp(x) - 1``."""
    import torch

    return g.op("Sub", g.op("Exp", x), g.op("Constant", value_t=torch.tensor(1.0)))


# ops DUSt3R's code uses that torch's TorchScript exporter cannot write (found by exporting the public model code)
SYMBOLICS = {"aten::cartesian_prod": _cartesian_prod, "aten::expm1": _expm1}


def export_module(module, height: int, width: int, out: str | Path, opset: int = 17) -> Path:  # noqa: ANN001
    """Export a ``(img1, img2) -> (pts3d_1, conf_1, pts3d_2, conf_2)`` module to ONNX at ``height`` x ``width``."""
    import torch

    if height % 16 or width % 16:
        raise InputError(f"--shape {height}x{width}: both sides must be multiples of 16 (DUSt3R's patch grid)")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    x = torch.zeros(1, 3, height, width)
    for name, fn in SYMBOLICS.items():
        torch.onnx.register_custom_op_symbolic(name, fn, opset)
    with torch.no_grad():
        torch.onnx.export(module, (x, x.clone()), str(out), input_names=list(INPUTS), output_names=list(OUTPUTS),
                          opset_version=opset, dynamo=False)
    return out


def export_onnx(checkpoint: str | Path, arch: str, size: int = EXPORT_SIZE, out: str | Path | None = None,
                shape: tuple[int, int] | None = None) -> Path:
    """Export ``checkpoint`` to ONNX. ``shape`` (H, W) of the exported input defaults to DUSt3R's crop of a
    4:3 landscape image at long side ``size`` (512 -> 384x512); export once per image aspect you use."""
    ck = Path(checkpoint)
    if not ck.exists():
        raise InputError(f"--checkpoint {ck}: file not found")
    if shape is None:
        (_, _), (l_, t_, r_, b_) = dust3r_crop_box(4 * size, 3 * size, size)
        shape = (b_ - t_, r_ - l_)
    model = _load_model(ck, arch)
    target = Path(out) if out else ck.with_suffix(f".{arch}_{shape[0]}x{shape[1]}.onnx")
    print(f"exporting {arch} {ck} at {shape[1]}x{shape[0]} (WxH) to {target}", file=sys.stderr)
    return export_module(wrap_model(model), shape[0], shape[1], target)
