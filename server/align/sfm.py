"""The "sfm" route: pycolmap SIFT features, matching on the selected pairs only (never exhaustive unless asked,
for the peer), incremental or global mapping with the intrinsics held fixed, optional position priors
(pycolmap's pose-prior bundle adjustment). Dense geometry is added afterwards by stereo on the same pairs
with these poses (see :func:`server.align.api.align_dataset`)."""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from server.views import View
from shared.camera import colmap_to_c2w
from shared.errors import InputError
from shared.images import save_image


@dataclass
class SfmResult:
    c2w: np.ndarray  # (N,4,4) OpenCV c2w (identity where not registered)
    registered: np.ndarray  # (N,) bool
    points: np.ndarray  # sparse points (M,3)
    colors: np.ndarray  # (M,3) in [0, 1]
    tracks: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]  # pair -> pixels in i, pixels in j
    seconds: dict = field(default_factory=dict)  # features, matching, mapping
    n_models: int = 0
    n_bridge_pairs: int = 0


def bridge_pairs(views: list[View], pairs: list[tuple[int, int]], unreg: list[int], k: int) -> list[tuple[int, int]]:
    """Retrieval pairs for views the mapper could not register: each one with its ``k`` most similar other
    views by a global thumbnail descriptor (32x32 grey, zero-mean, unit-norm; cosine), skipping known pairs."""
    import cv2

    from shared.images import to_gray_u8

    desc = []
    for v in views:
        t = cv2.resize(to_gray_u8(v.image), (32, 32), interpolation=cv2.INTER_AREA).astype(np.float64).ravel()
        t -= t.mean()
        desc.append(t / (np.linalg.norm(t) or 1.0))
    d = np.array(desc)
    sim = d @ d.T
    have = {tuple(sorted(q)) for q in pairs}
    out: set[tuple[int, int]] = set()
    for u in unreg:
        order = [int(x) for x in np.argsort(-sim[u]) if int(x) != u]
        added = 0
        for x in order:
            q = (min(u, x), max(u, x))
            if q in have or q in out:
                continue
            out.add(q)
            added += 1
            if added >= k:
                break
    return sorted(out)


def _log(msg: str, progress: bool) -> None:
    if progress:
        print(f"[sfm] {msg}", file=sys.stderr, flush=True)


def run_sfm(views: list[View], pairs: list[tuple[int, int]] | None, mapper: str = "incremental",
            priors: np.ndarray | None = None, prior_std: float | None = None, num_threads: int = -1,
            progress: bool = True, workdir: str | Path | None = None, verbose: bool = False,
            max_features: int = 4096, first_octave: int = -1, bridge: int = 0) -> SfmResult:
    """Poses of ``views`` with pycolmap. ``pairs=None`` matches exhaustively (the classic peer). SIFT keeps at
    most ``max_features`` per image, from octave ``first_octave`` (-1 upsamples the image first, COLMAP's default).
    ``priors`` (N,4,4) c2w add position priors with standard deviation ``prior_std`` (world units).
    ``bridge > 0``: views left unregistered are matched with their ``bridge`` most similar views (retrieval by
    thumbnails, :func:`bridge_pairs`) and the mapping runs once more."""
    import pycolmap

    pycolmap.logging.minloglevel = 0 if verbose else 2
    if mapper not in ("incremental", "global"):
        raise InputError(f"unknown mapper {mapper!r} (incremental, global)")
    if len({v.image.shape for v in views}) != 1:
        raise InputError("sfm route: all views must have the same image size")
    tmp = tempfile.TemporaryDirectory(prefix="exploregs-sfm-") if workdir is None else None
    root = Path(workdir or tmp.name)
    img_dir = root / "images"
    names = [f"{k:05d}.png" for k in range(len(views))]
    for n, v in zip(names, views, strict=True):
        save_image(img_dir / n, v.image)
    db_path = root / "database.db"
    if db_path.exists():
        db_path.unlink()
    sec: dict = {}
    t0 = time.perf_counter()
    cams = {(v.camera.fx, v.camera.fy, v.camera.cx, v.camera.cy) for v in views}
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = "PINHOLE"
    mode = pycolmap.CameraMode.SINGLE if len(cams) == 1 else pycolmap.CameraMode.PER_IMAGE
    if len(cams) == 1:
        reader.camera_params = ",".join(repr(float(x)) for x in next(iter(cams)))
    ext = pycolmap.FeatureExtractionOptions()
    ext.num_threads = num_threads
    ext.sift.max_num_features = max_features
    ext.sift.first_octave = first_octave
    pycolmap.extract_features(db_path, img_dir, image_names=names, camera_mode=mode, reader_options=reader,
                              extraction_options=ext, device=pycolmap.Device.cpu)
    db = pycolmap.Database.open(db_path)
    if len(cams) > 1:  # per-image intrinsics are known: write them instead of the guessed ones
        for im in db.read_all_images():
            c = views[names.index(im.name)].camera
            cam = db.read_camera(im.camera_id)
            cam.params = [c.fx, c.fy, c.cx, c.cy]
            db.update_camera(cam)
    if priors is not None:
        std = float(prior_std or 1.0)
        for im in db.read_all_images():
            k = names.index(im.name)
            pp = pycolmap.PosePrior(position=np.asarray(priors[k][:3, 3], np.float64),
                                    position_covariance=np.eye(3) * std * std,
                                    coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN,
                                    corr_data_id=im.data_id)
            db.write_pose_prior(pp)
    db.close()
    sec["features"] = time.perf_counter() - t0
    _log(f"features {sec['features']:.2f}s", progress)
    t0 = time.perf_counter()
    mopt = pycolmap.FeatureMatchingOptions()
    mopt.num_threads = num_threads

    def match(pp: list[tuple[int, int]], tag: str) -> None:
        lst = root / f"pairs_{tag}.txt"
        lst.write_text("".join(f"{names[i]} {names[j]}\n" for i, j in pp))
        popt = pycolmap.ImportedPairingOptions()
        popt.match_list_path = str(lst)
        pycolmap.match_image_pairs(db_path, matching_options=mopt, pairing_options=popt, device=pycolmap.Device.cpu)

    if pairs is None:
        pycolmap.match_exhaustive(db_path, matching_options=mopt, device=pycolmap.Device.cpu)
    else:
        match(pairs, "selected")
    sec["matching"] = time.perf_counter() - t0
    _log(f"matching {sec['matching']:.2f}s ({'exhaustive' if pairs is None else f'{len(pairs)} pairs'})", progress)
    t0 = time.perf_counter()
    out = root / "sparse"
    out.mkdir(exist_ok=True)

    def mapping() -> dict:
        if mapper == "incremental":
            opt = pycolmap.IncrementalPipelineOptions()
            opt.ba_refine_focal_length = False
            opt.ba_refine_principal_point = False
            opt.ba_refine_extra_params = False
            opt.num_threads = num_threads
            if priors is not None:
                opt.use_prior_position = True
                opt.use_robust_loss_on_prior_position = True
            return pycolmap.incremental_mapping(db_path, img_dir, out, opt)
        opt = pycolmap.GlobalPipelineOptions()
        opt.num_threads = num_threads
        return pycolmap.global_mapping(db_path, img_dir, out, opt)

    recs = mapping()
    sec["mapping"] = time.perf_counter() - t0
    _log(f"mapping {sec['mapping']:.2f}s, {len(recs)} model(s)", progress)
    n_bridge = 0
    if bridge > 0 and pairs is not None:
        best = max(recs.values(), key=lambda r: r.num_reg_images()) if recs else None
        reg_names = {im.name for im in best.images.values() if im.has_pose} if best is not None else set()
        unreg = [k for k, nm in enumerate(names) if nm not in reg_names]
        if unreg and len(unreg) < len(names):
            extra = bridge_pairs(views, pairs, unreg, bridge)
            n_bridge = len(extra)
            t0 = time.perf_counter()
            match(extra, "bridge")
            sec["matching"] += time.perf_counter() - t0
            t0 = time.perf_counter()
            recs = mapping()
            sec["mapping"] += time.perf_counter() - t0
            _log(f"bridged {len(unreg)} unregistered view(s) with {n_bridge} retrieval pairs", progress)
    n = len(views)
    c2w = np.tile(np.eye(4), (n, 1, 1))
    reg = np.zeros(n, bool)
    pts, cols = np.zeros((0, 3)), np.zeros((0, 3))
    tracks: dict[tuple[int, int], tuple[list, list]] = {}
    if recs:
        rec = max(recs.values(), key=lambda r: r.num_reg_images())
        obs: dict[int, dict[int, np.ndarray]] = {}
        for im in rec.images.values():
            if not im.has_pose:
                continue
            k = names.index(im.name)
            m = im.cam_from_world().matrix() if callable(im.cam_from_world) else im.cam_from_world.matrix()
            q = pycolmap.Rotation3d(m[:3, :3]).quat  # xyzw
            c2w[k] = colmap_to_c2w(np.array([q[3], q[0], q[1], q[2]]), m[:3, 3])
            reg[k] = True
            for p2 in im.points2D:
                if p2.has_point3D():
                    obs.setdefault(int(p2.point3D_id), {})[k] = np.asarray(p2.xy, np.float64)
        ids = list(rec.point3D_ids())
        if ids:
            pts = np.array([rec.points3D[i].xyz for i in ids])
            cols = np.array([rec.points3D[i].color for i in ids], np.float64) / 255.0
        want = set(pairs or [])
        for seen in obs.values():
            ks = sorted(seen)
            for a in range(len(ks)):
                for b in range(a + 1, len(ks)):
                    key = (ks[a], ks[b])
                    if key in want or pairs is None:
                        tr = tracks.setdefault(key, ([], []))
                        tr[0].append(seen[ks[a]])
                        tr[1].append(seen[ks[b]])
    if tmp is not None:
        tmp.cleanup()
    tr_np = {k: (np.array(a), np.array(b)) for k, (a, b) in tracks.items()}
    return SfmResult(c2w, reg, pts, cols, tr_np, sec, len(recs), n_bridge)
