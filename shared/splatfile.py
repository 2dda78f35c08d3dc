"""The antimatter15 ``.splat`` record layout, in numpy: what the trainer exports, the wire's ``result/splat``
carries and the viewer reads.

32 bytes per Gaussian, sorted by ``exp(sum of log-scales) * opacity`` descending: position 3 x float32, scale
3 x float32 (linear), RGBA 4 x uint8 (DC colour, sigmoid opacity), rotation 4 x uint8 (``q / |q| * 128 + 128``,
``q = (w, x, y, z)``). A 3DGS PLY (the INRIA layout) converts with :func:`ply_to_splat`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shared.datasets import read_ply_vertices
from shared.errors import InputError

SPLAT_RECORD = np.dtype([("pos", "<f4", 3), ("scale", "<f4", 3), ("rgba", "u1", 4), ("rot", "u1", 4)])
SH_C0 = 0.28209479177387814
PLY_NEEDS = ("x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
             "rot_0", "rot_1", "rot_2", "rot_3")


def encode_splat(means: np.ndarray, log_scales: np.ndarray, quats: np.ndarray, opacity_logits: np.ndarray,
                 rgb: np.ndarray) -> bytes:
    """Gaussians (N x 3 means, N x 3 log-scales, N x 4 wxyz quaternions, N opacity logits, N x 3 RGB in [0, 1])
    to ``.splat`` bytes."""
    scales = np.asarray(log_scales, np.float64).reshape(-1, 3)
    n = len(scales)
    opac = 1 / (1 + np.exp(-np.asarray(opacity_logits, np.float64).reshape(n)))
    order = np.argsort(-np.exp(scales.sum(1)) * opac, kind="stable")
    rec = np.zeros(n, dtype=SPLAT_RECORD)
    rec["pos"] = np.asarray(means, np.float32).reshape(n, 3)[order]
    rec["scale"] = np.exp(scales[order])
    rec["rgba"][:, :3] = np.clip(np.round(np.asarray(rgb, np.float64).reshape(n, 3)[order] * 255), 0, 255)
    rec["rgba"][:, 3] = np.clip(np.round(opac[order] * 255), 0, 255)
    q = np.asarray(quats, np.float64).reshape(n, 4)[order]
    q = q / np.linalg.norm(q, axis=1, keepdims=True).clip(1e-12)
    rec["rot"] = np.clip(np.round(q * 128 + 128), 0, 255)
    return rec.tobytes()


def decode_splat(data: bytes, name: str = ".splat data") -> np.ndarray:
    """``.splat`` bytes -> structured records (:data:`SPLAT_RECORD`); a size that is not 32 x N, an empty file or
    non-finite positions raise InputError naming ``name``."""
    if len(data) == 0 or len(data) % SPLAT_RECORD.itemsize:
        raise InputError(f"{name}: size {len(data)} bytes is not a positive multiple of 32 (not a .splat file)")
    rec = np.frombuffer(data, dtype=SPLAT_RECORD)
    if not np.isfinite(rec["pos"]).all() or not np.isfinite(rec["scale"]).all():
        raise InputError(f"{name}: non-finite positions or scales (corrupt .splat file)")
    return rec


def ply_to_splat(path: str | Path) -> bytes:
    """A 3DGS PLY (INRIA layout, any SH degree; the DC colour is kept) to ``.splat`` bytes."""
    v = read_ply_vertices(path)
    missing = [nm for nm in PLY_NEEDS if nm not in (v.dtype.names or ())]
    if missing:
        raise InputError(f"{path}: not a 3DGS PLY, lacks {missing}")
    if len(v) == 0:
        raise InputError(f"{path}: no Gaussians")

    def cols(keys: tuple[str, ...]) -> np.ndarray:
        return np.stack([v[k].astype(np.float64) for k in keys], 1)

    data = encode_splat(cols(("x", "y", "z")), cols(("scale_0", "scale_1", "scale_2")),
                        cols(("rot_0", "rot_1", "rot_2", "rot_3")), v["opacity"].astype(np.float64),
                        cols(("f_dc_0", "f_dc_1", "f_dc_2")) * SH_C0 + 0.5)
    decode_splat(data, str(path))
    return data
