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
from shared.pairs import retrieval_pairs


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


def retrieval_similarity(descriptors: list[np.ndarray], queries: list[int], n_top: int = 300,
                         ratio: float = 0.8, candidates: list[int] | None = None) -> np.ndarray:
    """(len(queries), N) similarity: ratio-test SIFT matches between each query's first ``n_top`` descriptors and
    every view's (COLMAP stores features strongest first), or only the ``candidates``' (0 elsewhere). Cheap, and
    far more telling than a thumbnail.

    One matrix product per query against all views' descriptors at once (squared L2 distances, the two nearest
    per view); :func:`retrieval_similarity_reference` is the obvious twin with OpenCV's brute-force matcher
    (fox, 30 queries x 67 views: 11.6 s there)."""
    d = [np.asarray(x[:n_top], np.float32) for x in descriptors]
    sizes = np.array([len(x) for x in d])
    sim = np.zeros((len(queries), len(d)))
    ok = [x for x in (range(len(d)) if candidates is None else sorted(set(candidates))) if sizes[x] >= 2]
    if not ok:
        return sim
    bank = np.vstack([d[x] for x in ok])
    bank_sq = (bank * bank).sum(1)
    offs = np.concatenate([[0], np.cumsum(sizes[ok])])
    r2 = ratio * ratio
    for a, u in enumerate(queries):
        if sizes[u] < 2:
            continue
        q = d[u]
        d2 = np.maximum((q * q).sum(1)[:, None] + bank_sq[None, :] - 2.0 * (q @ bank.T), 0.0)
        for k, x in enumerate(ok):
            if x == u:
                continue
            two = np.partition(d2[:, offs[k]:offs[k + 1]], 1, axis=1)[:, :2]
            sim[a, x] = int(np.count_nonzero(two[:, 0] < r2 * two[:, 1]))
    return sim


def retrieval_similarity_reference(descriptors: list[np.ndarray], queries: list[int], n_top: int = 300,
                                   ratio: float = 0.8) -> np.ndarray:
    """:func:`retrieval_similarity` with OpenCV's brute-force k-NN matcher, pair by pair (slow, obvious)."""
    import cv2

    d = [np.asarray(x[:n_top], np.float32) for x in descriptors]
    bf = cv2.BFMatcher(cv2.NORM_L2)
    sim = np.zeros((len(queries), len(d)))
    for a, u in enumerate(queries):
        for x in range(len(d)):
            if x == u or len(d[u]) < 2 or len(d[x]) < 2:
                continue
            knn = bf.knnMatch(d[u], d[x], k=2)
            sim[a, x] = sum(1 for m in knn if len(m) == 2 and m[0].distance < ratio * m[1].distance)
    return sim


def _log(msg: str, progress: bool) -> None:
    if progress:
        print(f"[sfm] {msg}", file=sys.stderr, flush=True)


def _prior_reconstruction(db_path: Path, img_dir: Path, out: Path, names: list[str], priors: np.ndarray,
                          prior_std: float, rounds: int = 3, num_threads: int = -1):  # noqa: ANN202
    """Pose-prior route: every image at its prior pose, points triangulated from the matches, then bundle
    adjustment with the position priors (pycolmap's pose-prior BA; intrinsics fixed), ``rounds`` times."""
    import pycolmap

    from shared.camera import c2w_to_colmap

    db = pycolmap.Database.open(db_path)
    rec = pycolmap.Reconstruction()
    for cam in db.read_all_cameras():
        rec.add_camera_with_trivial_rig(cam)
    pose_priors = []
    for im in db.read_all_images():
        k = names.index(im.name)
        kp = np.asarray(db.read_keypoints(im.image_id), np.float64)[:, :2]
        q, t = c2w_to_colmap(priors[k])
        r = pycolmap.Rigid3d(pycolmap.Rotation3d(np.array([q[1], q[2], q[3], q[0]])), t.reshape(3, 1))
        img = pycolmap.Image(name=im.name, keypoints=kp, camera_id=im.camera_id, image_id=im.image_id)
        rec.add_image_with_trivial_frame(img, r)
        pose_priors.append(pycolmap.PosePrior(position=np.asarray(priors[k][:3, 3], np.float64),
                                              position_covariance=np.eye(3) * prior_std ** 2,
                                              coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN,
                                              corr_data_id=rec.images[im.image_id].data_id))
    db.close()
    for rnd in range(rounds):
        # first round loose (the priors are off by a few pixels), then COLMAP's thresholds; two-view tracks count
        # (low overlap leaves few longer ones)
        loose = 3.0 if rnd == 0 else 1.0
        opt = pycolmap.IncrementalPipelineOptions()
        opt.num_threads = num_threads
        opt.triangulation.ignore_two_view_tracks = False
        opt.triangulation.create_max_angle_error = 2.0 * loose
        opt.triangulation.continue_max_angle_error = 2.0 * loose
        opt.triangulation.merge_max_reproj_error = 4.0 * loose
        opt.triangulation.complete_max_reproj_error = 4.0 * loose
        opt.mapper.filter_max_reproj_error = 4.0 * loose
        rec = pycolmap.triangulate_points(rec, db_path, img_dir, out, clear_points=True, options=opt)
        ba = pycolmap.BundleAdjustmentOptions()
        ba.refine_focal_length = False
        ba.refine_principal_point = False
        ba.refine_extra_params = False
        cfg = pycolmap.BundleAdjustmentConfig()
        for iid in rec.reg_image_ids():
            cfg.add_image(iid)
        for cid in rec.cameras:
            cfg.set_constant_cam_intrinsics(cid)
        pycolmap.create_pose_prior_bundle_adjuster(ba, pycolmap.PosePriorBundleAdjustmentOptions(), cfg,
                                                   pose_priors, rec).solve()
    return rec


def run_sfm(views: list[View], pairs: list[tuple[int, int]] | None, mapper: str = "incremental",
            priors: np.ndarray | None = None, prior_std: float | None = None, num_threads: int = -1,
            progress: bool = True, workdir: str | Path | None = None, verbose: bool = False,
            max_features: int = 4096, first_octave: int = -1, bridge: int = 0,
            prior_mode: str = "triangulate", min_obs: int = 20, repeatable: bool = True) -> SfmResult:
    """Poses of ``views`` with pycolmap. ``pairs=None`` matches exhaustively (the classic peer). SIFT keeps at
    most ``max_features`` per image, from octave ``first_octave`` (-1 upsamples the image first, COLMAP's default).
    ``priors`` (N,4,4) c2w add position priors with standard deviation ``prior_std`` (world units).
    ``bridge > 0``: views left unregistered are matched with their ``bridge`` most similar views (retrieval by
    quick SIFT matching, :func:`retrieval_similarity`) and the mapping runs once more. With priors, ``prior_mode`` is
    ``triangulate`` (start every image at its prior, triangulate, pose-prior BA) or ``mapper`` (incremental
    mapping with position priors, which still needs an initial pair with enough overlap). ``repeatable``: the
    random seed fixed and extraction, matching and mapping on one thread (threaded, their results depend on the
    threads' timing), so two runs give the same poses."""
    import pycolmap

    pycolmap.logging.minloglevel = 0 if verbose else 2
    threads = 1 if repeatable else num_threads
    if repeatable:
        pycolmap.set_random_seed(0)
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
    ext.num_threads = threads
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
    mopt.num_threads = threads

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
            opt.num_threads = threads
            if priors is not None:
                opt.use_prior_position = True
                opt.use_robust_loss_on_prior_position = True
            return pycolmap.incremental_mapping(db_path, img_dir, out, opt)
        opt = pycolmap.GlobalPipelineOptions()
        opt.num_threads = threads
        return pycolmap.global_mapping(db_path, img_dir, out, opt)

    if priors is not None and prior_mode == "triangulate":
        recs = {0: _prior_reconstruction(db_path, img_dir, out, names, priors, float(prior_std or 1.0),
                                         num_threads=threads)}
    else:
        recs = mapping()
    sec["mapping"] = time.perf_counter() - t0
    _log(f"mapping {sec['mapping']:.2f}s, {len(recs)} model(s)", progress)
    n_bridge = 0
    if bridge > 0 and pairs is not None and not (priors is not None and prior_mode == "triangulate"):
        best = max(recs.values(), key=lambda r: r.num_reg_images()) if recs else None
        reg_names = {im.name for im in best.images.values() if im.has_pose} if best is not None else set()
        unreg = [k for k, nm in enumerate(names) if nm not in reg_names]
        if unreg and len(unreg) < len(names):
            db = pycolmap.Database.open(db_path)
            by_name = {im.name: im.image_id for im in db.read_all_images()}
            desc = [np.asarray(db.read_descriptors(by_name[nm]).data) for nm in names]
            db.close()
            # only the registered views are candidates: a bridge between two unregistered views joins nothing
            sim = retrieval_similarity(desc, unreg, candidates=[k for k in range(len(names)) if k not in unreg])
            extra = retrieval_pairs(sim, unreg, pairs, bridge)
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
            # with the prior route every image has a pose; count it registered when images constrain it
            reg[k] = not (priors is not None and prior_mode == "triangulate") or im.num_points3D >= min_obs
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
