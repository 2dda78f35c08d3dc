"""Export and load splats: the INRIA 3DGS PLY layout and the antimatter15 ``.splat`` format.

PLY (binary little-endian, float32): ``x y z nx ny nz f_dc_0..2 f_rest_0..(3K-1) opacity scale_0..2 rot_0..3``
with ``f_rest`` channel-major (all red coefficients, then green, then blue, as the INRIA code writes it),
``opacity`` a logit, ``scale_*`` logs, ``rot_*`` the quaternion ``(w, x, y, z)``. :func:`load_ply` gives the
exact parameters back.

``.splat``: the antimatter15 32-byte records of :mod:`shared.splatfile` (quantised: :func:`load_splat` round-trips
within its steps, no view-dependent colour).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from server.splat.model import Gaussians, rgb_to_sh, sh_to_rgb
from shared.datasets import read_ply_vertices
from shared.errors import InputError
from shared.files import write_bytes
from shared.splatfile import decode_splat, encode_splat


def ply_fields(n_rest: int) -> list[str]:
    return (["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
            + [f"f_rest_{i}" for i in range(3 * n_rest)] + ["opacity", "scale_0", "scale_1", "scale_2"]
            + ["rot_0", "rot_1", "rot_2", "rot_3"])


def save_ply(g: Gaussians, path: str | Path) -> None:
    """Write ``g`` in the INRIA 3DGS PLY layout."""
    n, k = len(g), g.shN.shape[1]
    cols = [g.means.numpy(), np.zeros((n, 3), np.float32), g.sh0[:, 0].numpy(),
            g.shN.detach().transpose(1, 2).reshape(n, 3 * k).numpy(), g.opacities[:, None].numpy(),
            g.scales.numpy(), g.quats.numpy()]
    data = np.ascontiguousarray(np.concatenate([np.asarray(c, np.float32).reshape(n, -1) for c in cols], 1))
    names = ply_fields(k)
    header = ("ply\nformat binary_little_endian 1.0\n" + f"element vertex {n}\n"
              + "".join(f"property float {nm}\n" for nm in names) + "end_header\n")
    write_bytes(path, header.encode("ascii") + data.astype("<f4").tobytes())


def load_ply(path: str | Path) -> Gaussians:
    """Read a 3DGS PLY (any SH degree) back into :class:`Gaussians`."""
    v = read_ply_vertices(path)
    names = set(v.dtype.names or ())
    need = ["x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1", "scale_2",
            "rot_0", "rot_1", "rot_2", "rot_3"]
    missing = [nm for nm in need if nm not in names]
    if missing:
        raise InputError(f"{path}: not a 3DGS PLY, lacks {missing}")
    n_rest3 = len([nm for nm in names if nm.startswith("f_rest_")])
    if n_rest3 % 3:
        raise InputError(f"{path}: {n_rest3} f_rest fields is not a multiple of 3")

    def cols(keys: list[str]) -> torch.Tensor:
        return torch.tensor(np.stack([v[k].astype(np.float32) for k in keys], 1))

    n = len(v)
    k = n_rest3 // 3
    shn = cols([f"f_rest_{i}" for i in range(n_rest3)]) if k else torch.zeros(n, 0)
    g = Gaussians(
        means=cols(["x", "y", "z"]), scales=cols(["scale_0", "scale_1", "scale_2"]),
        quats=cols(["rot_0", "rot_1", "rot_2", "rot_3"]), opacities=cols(["opacity"])[:, 0],
        sh0=cols(["f_dc_0", "f_dc_1", "f_dc_2"])[:, None, :],
        shN=shn.reshape(n, 3, k).transpose(1, 2).contiguous())
    g.check(str(path))
    return g


def save_splat(g: Gaussians, path: str | Path) -> None:
    """Write the ``.splat`` format (see the module docstring; the layout lives in :mod:`shared.splatfile`)."""
    write_bytes(path, encode_splat(g.means.numpy(), g.scales.numpy(), g.quats.numpy(), g.opacities.numpy(),
                                   sh_to_rgb(g.sh0[:, 0].numpy().astype(np.float64))))


def load_splat(path: str | Path) -> Gaussians:
    """Read a ``.splat`` file (degree-0 colour; quantised opacity, colour and rotation)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f".splat file not found: {p}")
    rec = decode_splat(p.read_bytes(), str(p))
    rgba = rec["rgba"].astype(np.float64) / 255.0
    a = np.clip(rgba[:, 3], 0.5 / 255, 1 - 0.5 / 255)
    q = (rec["rot"].astype(np.float64) - 128) / 128
    q = q / np.linalg.norm(q, axis=1, keepdims=True).clip(1e-12)
    g = Gaussians(
        means=torch.tensor(rec["pos"].astype(np.float32)),
        scales=torch.tensor(np.log(np.maximum(rec["scale"].astype(np.float64), 1e-30)), dtype=torch.float32),
        quats=torch.tensor(q, dtype=torch.float32),
        opacities=torch.tensor(np.log(a / (1 - a)), dtype=torch.float32),
        sh0=torch.tensor(rgb_to_sh(rgba[:, :3])[:, None, :], dtype=torch.float32),
        shN=torch.zeros(len(rec), 0, 3))
    g.check(str(p))
    return g
