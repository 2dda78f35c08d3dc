"""Dataset readers and writers: nerfstudio / instant-ngp ``transforms.json``, COLMAP text models, and a
plain folder of images with intrinsics given by the user.

Every reader gives a :class:`Dataset`: frames in file order (a flight sequence), each with its camera and,
where known, an OpenCV camera-to-world pose (see :mod:`shared.camera`) and a depth file.

A frame's pose is what the dataset says: for a drone mission the vehicle's *estimated* odometry. A simulated
mission also has ``ground_truth.json`` beside ``transforms.json`` (the true poses, same layout: ``frames`` with
``file_path`` and an OpenGL ``transform_matrix``); it is read into ``Frame.c2w_true`` and used only by
evaluation (:meth:`Dataset.true_poses`: the true poses where known, else the dataset's own).
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shared.camera import (
    Camera,
    c2w_to_colmap,
    check_pose,
    colmap_to_c2w,
    opencv_to_opengl,
    opengl_to_opencv,
)
from shared.errors import InputError
from shared.files import atomic_path, write_json
from shared.images import (
    IMAGE_SUFFIXES,
    fit_size,
    image_file_problem,
    image_size,
    load_depth,
    load_image,
    undistort_image_if,
)

GROUND_TRUTH = "ground_truth.json"

__all__ = ["Frame", "Dataset", "open_dataset", "screen_frames", "read_transforms", "read_colmap_text",
           "read_image_folder", "write_transforms", "write_ground_truth", "GROUND_TRUTH", "write_colmap_text",
           "write_points_ply", "read_points_ply", "parse_intrinsics"]


@dataclass
class Frame:
    """One image of a dataset. ``name`` is the path relative to the dataset root, as the input spells it."""

    name: str
    path: Path
    camera: Camera
    c2w: np.ndarray | None = None  # OpenCV camera-to-world, 4x4
    depth_path: Path | None = None
    depth_scale: float = 1000.0  # depth PNG units per metre
    c2w_true: np.ndarray | None = None  # the true pose (ground_truth.json; evaluation only)


@dataclass
class Dataset:
    """An ordered set of frames; ``kind`` is the reader that made it. ``skipped`` lists the files the reader left
    out because they cannot be read (``name``, ``path``, ``reason``; see :func:`screen_frames`)."""

    root: Path
    frames: list[Frame]
    kind: str
    meta: dict = field(default_factory=dict)
    skipped: list[dict] = field(default_factory=list)
    _names: tuple | None = field(default=None, init=False, repr=False, compare=False)  # index_of's (frames, index)

    def __len__(self) -> int:
        return len(self.frames)

    @property
    def has_poses(self) -> bool:
        return bool(self.frames) and all(f.c2w is not None for f in self.frames)

    @property
    def has_depth(self) -> bool:
        return bool(self.frames) and all(f.depth_path is not None for f in self.frames)

    @property
    def names(self) -> list[str]:
        return [f.name for f in self.frames]

    def poses(self) -> np.ndarray:
        """Nx4x4 OpenCV camera-to-world poses (raises when some are missing)."""
        if not self.has_poses:
            raise InputError(f"dataset {self.root} has no poses for every frame")
        return np.stack([f.c2w for f in self.frames])

    @property
    def has_ground_truth(self) -> bool:
        """True when the poses are an estimate and the true ones are known apart (``ground_truth.json``)."""
        return bool(self.frames) and all(f.c2w_true is not None for f in self.frames)

    def true_pose(self, i: int) -> np.ndarray | None:
        """Frame ``i``'s true pose for evaluation: ``ground_truth.json`` where present, else the dataset pose."""
        f = self.frames[i]
        return f.c2w_true if f.c2w_true is not None else f.c2w

    def true_poses(self) -> np.ndarray:
        """Nx4x4 poses for evaluation (:meth:`true_pose` of every frame; raises when some are missing)."""
        out = [self.true_pose(i) for i in range(len(self.frames))]
        if not self.frames or any(m is None for m in out):
            raise InputError(f"dataset {self.root} has no ground-truth poses for every frame")
        return np.stack(out)

    def camera(self, i: int, max_size: int | None = None) -> Camera:
        """Camera of frame ``i`` at the size :meth:`image` returns."""
        cam = self.frames[i].camera
        w, h = fit_size(cam.width, cam.height, max_size)
        return cam.scaled_to(w, h)

    def image(self, i: int, max_size: int | None = None, undistort: bool = False) -> np.ndarray:
        """Frame ``i`` as float32 RGB, long side at most ``max_size``; optionally undistorted."""
        fr = self.frames[i]
        img = load_image(fr.path, max_size)
        cam = self.camera(i, max_size)
        if img.shape[:2] != (cam.height, cam.width):
            raise InputError(f"{fr.path}: image is {img.shape[1]}x{img.shape[0]} but its camera says "
                             f"{fr.camera.width}x{fr.camera.height} (scaled: {cam.width}x{cam.height})")
        return undistort_image_if(img, cam) if undistort else img

    def depth(self, i: int, max_size: int | None = None) -> np.ndarray:
        """Depth of frame ``i`` in metres (0 = invalid) at the size of :meth:`image`."""
        fr = self.frames[i]
        if fr.depth_path is None:
            raise InputError(f"frame {fr.name} of {self.root} has no depth")
        cam = self.camera(i, max_size)
        return load_depth(fr.depth_path, fr.depth_scale, size=(cam.width, cam.height))

    def subset(self, indices: list[int]) -> Dataset:
        return Dataset(self.root, [self.frames[i] for i in indices], self.kind, dict(self.meta), list(self.skipped))

    def index_of(self, name: str) -> int:
        """The first frame named ``name`` (its name or its file name), by an index of the names made on first
        use and checked on every hit, so a frame list changed since is scanned again (a mission's pointmaps
        looked up 808 names by a linear scan for each of their 1593 pairs)."""
        if self._names is None or self._names[0] is not self.frames:
            names: dict[str, int] = {}
            for i, f in enumerate(self.frames):
                names.setdefault(f.name, i)
                names.setdefault(Path(f.name).name, i)
            self._names = (self.frames, names)
        i = self._names[1].get(name)
        if i is not None and i < len(self.frames) and name in (self.frames[i].name, Path(self.frames[i].name).name):
            return i
        for i, f in enumerate(self.frames):  # the list changed in place since the index was made
            if f.name == name or Path(f.name).name == name:
                self._names = None
                return i
        raise InputError(f"no frame named {name!r} in {self.root}")


# ----------------------------------------------------------------------------------------- readers

_REPORTED: set[str] = set()


def _broken(name: str, path: Path) -> dict | None:
    """The skip record of a frame whose image file cannot be used, or None when it can."""
    why = image_file_problem(path)
    return None if why is None else {"name": name, "path": str(path), "reason": why}


def screen_frames(where: Path, frames: list, skipped: list[dict], strict: bool) -> list:
    """Every reader's verdict on its broken image files: ``frames`` are the readable ones, ``skipped`` the skip
    records of the others (:func:`_broken`). With ``strict`` any broken file is an InputError naming every one,
    before any work starts; otherwise each is reported once on stderr and ``frames`` come back (none readable is
    an error)."""
    if skipped:
        listing = "".join(f"\n  {s['path']}: {s['reason']}" for s in skipped)
        if strict:
            raise InputError(f"{where}: {len(skipped)} broken image file(s) (--strict; without it they are "
                             f"skipped):{listing}")
        if not frames:
            raise InputError(f"{where}: no readable image, {len(skipped)} broken file(s):{listing}")
        for s in skipped:
            if s["path"] not in _REPORTED:
                _REPORTED.add(s["path"])
                print(f"[exploregs] skipping {s['path']}: {s['reason']}", file=sys.stderr, flush=True)
    return frames


def parse_intrinsics(text: str) -> tuple[float, ...]:
    """``"fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]"`` to numbers (a clear error otherwise)."""
    try:
        vals = tuple(float(x) for x in text.replace(" ", "").split(",") if x)
    except ValueError as e:
        raise InputError(f"--intrinsics {text!r}: expected numbers fx,fy,cx,cy[,k1,k2,p1,p2]") from e
    if len(vals) not in (4, 8, 9):
        raise InputError(f"--intrinsics {text!r}: expected 4, 8 or 9 numbers, got {len(vals)}")
    return vals


def _camera_from_meta(meta: dict, fallback: dict, where: str, size: tuple[int, int] | None) -> Camera:
    g = {**fallback, **{k: v for k, v in meta.items() if v is not None}}
    w, h = g.get("w"), g.get("h")
    if (w is None or h is None) and size is not None:
        w, h = size
    if w is None or h is None:
        raise InputError(f"{where}: image width/height unknown")
    fx = g.get("fl_x")
    fy = g.get("fl_y")
    if fx is None and "camera_angle_x" in g:
        fx = 0.5 * float(w) / math.tan(0.5 * float(g["camera_angle_x"]))
    if fy is None and "camera_angle_y" in g:
        fy = 0.5 * float(h) / math.tan(0.5 * float(g["camera_angle_y"]))
    if fx is None and fy is None:
        raise InputError(f"{where}: no focal length (fl_x/fl_y or camera_angle_x)")
    fx = fy if fx is None else fx
    fy = fx if fy is None else fy
    cx = g.get("cx", float(w) / 2)
    cy = g.get("cy", float(h) / 2)
    dist = tuple(float(g.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2", "k3"))
    return Camera(int(w), int(h), float(fx), float(fy), float(cx), float(cy), dist)


_CAM_KEYS = ("w", "h", "fl_x", "fl_y", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "camera_angle_x",
             "camera_angle_y")


def read_transforms(path: str | Path, check_images: bool = False, strict: bool = False) -> Dataset:
    """Read a nerfstudio / instant-ngp ``transforms.json`` (poses converted to OpenCV camera-to-world). With
    ``check_images`` (or ``strict``) frames whose image is broken are skipped (see :func:`screen_frames`)."""
    p = Path(path)
    if p.is_dir():
        p = p / "transforms.json"
    if not p.is_file():
        raise InputError(f"transforms.json not found: {p}")
    try:
        meta = json.loads(p.read_text())
    except ValueError as e:
        raise InputError(f"{p}: not valid JSON ({e})") from e
    if not isinstance(meta, dict) or not isinstance(meta.get("frames"), list):
        raise InputError(f"{p}: no 'frames' list")
    root = p.parent
    glob_cam = {k: meta[k] for k in _CAM_KEYS if k in meta}
    depth_scale = 1.0 / float(meta.get("depth_unit_scale_factor", 1e-3))
    frames, skipped = [], []
    for k, fr in enumerate(meta["frames"]):
        if not isinstance(fr, dict) or not isinstance(fr.get("file_path"), str):
            raise InputError(f"{p}: frame {k} has no file_path")
        fp = root / fr["file_path"]
        if not fp.suffix and not fp.exists():
            for suf in IMAGE_SUFFIXES:
                if fp.with_suffix(suf).exists():
                    fp = fp.with_suffix(suf)
                    break
        name = str(Path(fr["file_path"]).with_suffix(fp.suffix)) if fp.suffix else fr["file_path"]
        bad = _broken(name, fp) if check_images or strict else None
        if bad is not None:
            skipped.append(bad)
            continue
        where = f"{p} frame {fr['file_path']}"
        need_size = "w" not in {**glob_cam, **fr} or "h" not in {**glob_cam, **fr}
        size = image_size(fp) if need_size else None
        cam = _camera_from_meta({k: fr[k] for k in _CAM_KEYS if k in fr}, glob_cam, where, size)
        c2w = None
        if "transform_matrix" in fr:
            c2w = opengl_to_opencv(check_pose(fr["transform_matrix"], where))
        dp = root / fr["depth_file_path"] if fr.get("depth_file_path") else None
        frames.append(Frame(name, fp, cam, c2w, dp, depth_scale))
    if not frames and not skipped:
        raise InputError(f"{p}: 'frames' is empty")
    frames = screen_frames(p, frames, skipped, strict)
    extra = {k: v for k, v in meta.items() if k != "frames"}
    _read_ground_truth(root / GROUND_TRUTH, frames)
    return Dataset(root, frames, "transforms", extra, skipped)


def _read_ground_truth(path: Path, frames: list[Frame]) -> None:
    """Fill ``Frame.c2w_true`` from ``ground_truth.json`` (matched by ``file_path``, suffix aside) when it exists."""
    if not path.is_file():
        return
    try:
        gt = json.loads(path.read_text())
        by_name = {str(Path(fr["file_path"]).with_suffix("")): fr["transform_matrix"] for fr in gt["frames"]}
    except (ValueError, KeyError, TypeError) as e:
        raise InputError(f"{path}: not a ground-truth file (frames with file_path and transform_matrix): {e}") from e
    for f in frames:
        m = by_name.get(str(Path(f.name).with_suffix("")))
        if m is not None:
            f.c2w_true = opengl_to_opencv(check_pose(m, f"{path} frame {f.name}"))


def _colmap_lines(p: Path) -> list[list[str]]:
    if not p.is_file():
        raise InputError(f"COLMAP model file not found: {p}")
    return [ln.split() for ln in p.read_text().splitlines() if ln.strip() and not ln.startswith("#")]


def _colmap_camera(tokens: list[str], where: str) -> Camera:
    model, w, h, prm = tokens[1], int(tokens[2]), int(tokens[3]), [float(x) for x in tokens[4:]]
    if model == "SIMPLE_PINHOLE":
        return Camera(w, h, prm[0], prm[0], prm[1], prm[2])
    if model == "PINHOLE":
        return Camera(w, h, prm[0], prm[1], prm[2], prm[3])
    if model == "SIMPLE_RADIAL":
        return Camera(w, h, prm[0], prm[0], prm[1], prm[2], (prm[3], 0, 0, 0))
    if model == "RADIAL":
        return Camera(w, h, prm[0], prm[0], prm[1], prm[2], (prm[3], prm[4], 0, 0))
    if model == "OPENCV":
        return Camera(w, h, prm[0], prm[1], prm[2], prm[3], tuple(prm[4:8]))
    raise InputError(f"{where}: camera model {model} is not supported (PINHOLE, SIMPLE_PINHOLE, "
                     "SIMPLE_RADIAL, RADIAL, OPENCV are)")


def read_colmap_text(path: str | Path, images_dir: str | Path | None = None, check_images: bool = False,
                     strict: bool = False) -> Dataset:
    """Read a COLMAP text model (``sparse/0/{cameras,images}.txt``); images from ``images/`` beside it (with
    ``check_images`` or ``strict``, broken ones skipped: see :func:`screen_frames`)."""
    p = Path(path)
    model = p
    for cand in (p / "sparse" / "0", p / "sparse", p):
        if (cand / "cameras.txt").is_file():
            model = cand
            break
    root = p if (p / "sparse").is_dir() else model.parent.parent if model.name == "0" else model.parent
    img_root = Path(images_dir) if images_dir else (root / "images" if (root / "images").is_dir() else root)
    cams = {}
    for t in _colmap_lines(model / "cameras.txt"):
        cams[int(t[0])] = _colmap_camera(t, str(model / "cameras.txt"))
    lines = _colmap_lines(model / "images.txt")
    frames, skipped = [], []
    # images.txt: two lines per image; the second (2D points) may be empty and then is skipped by the
    # blank-line filter, so detect image lines by their token count.
    for t in lines:
        if len(t) != 10:
            continue
        try:
            q = np.array([float(x) for x in t[1:5]])
            tv = np.array([float(x) for x in t[5:8]])
            cam_id = int(t[8])
        except ValueError:
            continue
        if cam_id not in cams:
            raise InputError(f"{model / 'images.txt'}: image {t[9]} refers to unknown camera {cam_id}")
        c2w = check_pose(colmap_to_c2w(q, tv), f"{model / 'images.txt'} image {t[9]}")
        bad = _broken(t[9], img_root / t[9]) if check_images or strict else None
        if bad is not None:
            skipped.append(bad)
            continue
        frames.append((t[9], Frame(t[9], img_root / t[9], cams[cam_id], c2w)))
    if not frames and not skipped:
        raise InputError(f"{model / 'images.txt'}: no images")
    frames.sort(key=lambda x: x[0])
    skipped.sort(key=lambda s: s["name"])
    good = screen_frames(model / "images.txt", [f for _, f in frames], skipped, strict)
    return Dataset(root, good, "colmap", {"model": str(model)}, skipped)


def _find_images(p: Path) -> tuple[Path, list[Path]]:
    for cand in (p, p / "images", p / "rgb"):
        if cand.is_dir():
            files = sorted(f for f in cand.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES and f.is_file())
            if files:
                return cand, files
    return p, []


def read_image_folder(path: str | Path, intrinsics: tuple[float, ...] | str | None = None,
                      strict: bool = False) -> Dataset:
    """A folder of images (or its ``images/`` / ``rgb/``), file order = flight order. Intrinsics come
    from ``intrinsics`` ("fx,fy,cx,cy[,k1,k2,p1,p2]") or a ``camera.json`` beside the images. Broken image
    files are skipped (see :func:`screen_frames`)."""
    p = Path(path)
    if not p.is_dir():
        raise InputError(f"dataset folder not found: {p}")
    img_dir, files = _find_images(p)
    if not files:
        raise InputError(f"no images in {p} (looked in ., images/, rgb/)")
    skipped = [s for s in (_broken(str(f.relative_to(p)), f) for f in files) if s is not None]
    bad = {s["path"] for s in skipped}
    files = screen_frames(img_dir, [f for f in files if str(f) not in bad], skipped, strict)
    w, h = image_size(files[0])
    if isinstance(intrinsics, str):
        intrinsics = parse_intrinsics(intrinsics)
    if intrinsics is None:
        cj = next((c / "camera.json" for c in (p, img_dir) if (c / "camera.json").is_file()), None)
        if cj is None:
            raise InputError(f"{p}: a plain image folder needs intrinsics: pass --intrinsics fx,fy,cx,cy "
                             "or put a camera.json ({\"fl_x\", \"fl_y\", \"cx\", \"cy\"}) beside the images")
        try:
            cam = _camera_from_meta(json.loads(cj.read_text()), {}, str(cj), (w, h))
        except ValueError as e:
            raise InputError(f"{cj}: not valid JSON ({e})") from e
    else:
        dist = tuple(intrinsics[4:]) if len(intrinsics) > 4 else (0.0,) * 5
        cam = Camera(w, h, *intrinsics[:4], dist=dist)
    frames = [Frame(str(f.relative_to(p)), f, cam) for f in files]
    depth_dir = p / "depth"
    if depth_dir.is_dir():
        for fr in frames:
            d = depth_dir / (Path(fr.name).stem + ".png")
            if d.is_file():
                fr.depth_path = d
    return Dataset(p, frames, "folder", {}, skipped)


def open_dataset(path: str | Path, intrinsics: tuple[float, ...] | str | None = None,
                 strict: bool = False) -> Dataset:
    """Open whichever dataset ``path`` holds: transforms.json, COLMAP text model, or image folder. Every image
    file is checked first: broken ones are skipped and listed in ``Dataset.skipped`` (with ``strict``, any
    broken file is an InputError naming every one)."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"dataset not found: {p}")
    if p.is_file():
        if p.suffix == ".json":
            return read_transforms(p, True, strict)
        raise InputError(f"{p}: a dataset is a folder or a transforms.json file")
    if (p / "transforms.json").is_file():
        return read_transforms(p / "transforms.json", True, strict)
    if any((c / "cameras.txt").is_file() for c in (p / "sparse" / "0", p / "sparse", p)):
        return read_colmap_text(p, check_images=True, strict=strict)
    return read_image_folder(p, intrinsics, strict)


# ----------------------------------------------------------------------------------------- writers


def write_transforms(path: str | Path, names: list[str], c2w: np.ndarray, cameras: list[Camera],
                     extra: dict | None = None, depth_names: list[str] | None = None) -> None:
    """Write a nerfstudio ``transforms.json``: OpenGL camera axes, per-frame intrinsics when they differ."""
    if not (len(names) == len(c2w) == len(cameras)):
        raise InputError("write_transforms: names, poses and cameras differ in length")
    shared_cam = all(c == cameras[0] for c in cameras)
    out: dict = {"camera_model": "OPENCV"}
    if shared_cam and cameras:
        out.update(cameras[0].to_dict())
    out.update(extra or {})
    frames = []
    for k, (n, m, c) in enumerate(zip(names, c2w, cameras, strict=True)):
        fr = {"file_path": n, "transform_matrix": opencv_to_opengl(check_pose(m, n)).tolist()}
        if not shared_cam:
            fr.update(c.to_dict())
        if depth_names is not None:
            fr["depth_file_path"] = depth_names[k]
        frames.append(fr)
    out["frames"] = frames
    write_json(path, out)


def write_ground_truth(path: str | Path, names: list[str], c2w: np.ndarray, extra: dict | None = None) -> None:
    """Write ``ground_truth.json`` (true OpenCV poses, stored in the OpenGL axes of transforms.json)."""
    frames = [{"file_path": n, "transform_matrix": opencv_to_opengl(check_pose(m, n)).tolist()}
              for n, m in zip(names, c2w, strict=True)]
    out = {"note": "true camera poses for evaluation only; transforms.json holds the vehicle's estimate",
           **(extra or {}), "frames": frames}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(out, indent=1))


def write_colmap_text(folder: str | Path, names: list[str], c2w: np.ndarray, cameras: list[Camera],
                      points: np.ndarray | None = None, colors: np.ndarray | None = None) -> None:
    """Write ``cameras.txt``, ``images.txt`` and ``points3D.txt`` (no 2D tracks) in COLMAP text form."""
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    uniq: list[Camera] = []
    cam_ids = []
    for c in cameras:
        if c not in uniq:
            uniq.append(c)
        cam_ids.append(uniq.index(c) + 1)
    with atomic_path(d / "cameras.txt") as tmp, open(tmp, "w") as f:
        f.write("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n")
        for i, c in enumerate(uniq, 1):
            k1, k2, p1, p2, _ = c.dist
            f.write(f"{i} OPENCV {c.width} {c.height} {c.fx!r} {c.fy!r} {c.cx!r} {c.cy!r} "
                    f"{k1!r} {k2!r} {p1!r} {p2!r}\n")
    with atomic_path(d / "images.txt") as tmp, open(tmp, "w") as f:
        f.write("# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n# POINTS2D[] as (X, Y, POINT3D_ID)\n")
        for i, (n, m, cid) in enumerate(zip(names, c2w, cam_ids, strict=True), 1):
            q, t = c2w_to_colmap(check_pose(m, n))
            f.write(f"{i} {' '.join(repr(float(x)) for x in q)} {' '.join(repr(float(x)) for x in t)} {cid} {n}\n\n")
    with atomic_path(d / "points3D.txt") as tmp, open(tmp, "w") as f:
        f.write("# POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[]\n")
        if points is not None and len(points):
            rgb = np.full((len(points), 3), 128, np.uint8) if colors is None else _to_u8(colors)
            lines = [f"{i} {x:.6f} {y:.6f} {z:.6f} {r} {g} {b} 0\n"
                     for i, ((x, y, z), (r, g, b)) in enumerate(zip(points, rgb, strict=True), 1)]
            f.writelines(lines)


def _to_u8(colors: np.ndarray) -> np.ndarray:
    c = np.asarray(colors)
    if c.dtype == np.uint8:
        return c
    return (np.clip(c, 0, 1) * 255 + 0.5).astype(np.uint8)


def write_points_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None,
                     normals: np.ndarray | None = None, confidence: np.ndarray | None = None) -> None:
    """Binary little-endian PLY of a point cloud (x y z [nx ny nz] [red green blue] [confidence])."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    fields = [("x", "f4"), ("y", "f4"), ("z", "f4")]
    cols = [pts[:, 0], pts[:, 1], pts[:, 2]]
    if normals is not None:
        nrm = np.asarray(normals, dtype=np.float32).reshape(-1, 3)
        fields += [("nx", "f4"), ("ny", "f4"), ("nz", "f4")]
        cols += [nrm[:, 0], nrm[:, 1], nrm[:, 2]]
    if colors is not None:
        rgb = _to_u8(colors).reshape(-1, 3)
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        cols += [rgb[:, 0], rgb[:, 1], rgb[:, 2]]
    if confidence is not None:
        fields += [("confidence", "f4")]
        cols += [np.asarray(confidence, dtype=np.float32).reshape(-1)]
    arr = np.empty(len(pts), dtype=[(n, "<" + t) for n, t in fields])
    for (n, _), c in zip(fields, cols, strict=True):
        arr[n] = c
    types = {"f4": "float", "u1": "uchar"}
    header = "ply\nformat binary_little_endian 1.0\n" + f"element vertex {len(pts)}\n" + "".join(
        f"property {types[t]} {n}\n" for n, t in fields) + "end_header\n"
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(arr.tobytes())


_PLY_TYPES = {"float": "f4", "float32": "f4", "double": "f8", "float64": "f8", "uchar": "u1", "uint8": "u1",
              "char": "i1", "int8": "i1", "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
              "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4"}


def read_ply_vertices(path: str | Path) -> np.ndarray:
    """Vertex element of a binary little-endian or ASCII PLY as a numpy structured array."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"PLY file not found: {p}")
    data = p.read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply") or end < 0:
        raise InputError(f"{p}: not a PLY file")
    header = data[:end].decode("ascii", "replace").splitlines()
    fmt = next((ln.split()[1] for ln in header if ln.startswith("format")), "")
    n, props, in_vertex = 0, [], False
    for ln in header:
        t = ln.split()
        if t and t[0] == "element":
            in_vertex = t[1] == "vertex"
            if in_vertex:
                n = int(t[2])
        elif t and t[0] == "property" and in_vertex:
            if t[1] == "list":
                raise InputError(f"{p}: list properties in the vertex element are not supported")
            props.append((t[2], _PLY_TYPES[t[1]]))
    body = data[end + len(b"end_header\n"):]
    if fmt == "binary_little_endian":
        dt = np.dtype([(nm, "<" + t) for nm, t in props])
        if len(body) < n * dt.itemsize:
            raise InputError(f"{p}: truncated ({len(body)} bytes for {n} vertices)")
        return np.frombuffer(body, dtype=dt, count=n).copy()
    if fmt == "ascii":
        vals = np.loadtxt(body.decode().splitlines()[:n], ndmin=2)
        arr = np.empty(n, dtype=[(nm, t) for nm, t in props])
        for k, (nm, _) in enumerate(props):
            arr[nm] = vals[:, k]
        return arr
    raise InputError(f"{p}: PLY format {fmt!r} is not supported")


def read_points_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Points (Nx3 float) and colours (Nx3 float in [0, 1], or None) of a PLY point cloud."""
    v = read_ply_vertices(path)
    names = v.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise InputError(f"{path}: PLY has no x/y/z")
    pts = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    cols = None
    if {"red", "green", "blue"} <= set(names):
        cols = np.stack([v["red"], v["green"], v["blue"]], axis=1).astype(np.float64) / 255.0
    return pts, cols


def summarize(ds: Dataset, max_size: int | None = None) -> dict:
    """What ``exploregs datasets inspect`` prints: count, resolution, intrinsics, poses, depth."""
    cams = {(f.camera.width, f.camera.height) for f in ds.frames}
    cam = ds.camera(0, max_size)
    return {
        "root": str(ds.root),
        "format": ds.kind,
        "images": len(ds),
        "resolution": sorted(f"{w}x{h}" for w, h in cams),
        "evaluated_at": f"{cam.width}x{cam.height}",
        "intrinsics": {"fx": round(cam.fx, 3), "fy": round(cam.fy, 3), "cx": round(cam.cx, 3),
                       "cy": round(cam.cy, 3), "dist": [round(x, 6) for x in cam.dist]},
        "shared_camera": len({f.camera for f in ds.frames}) == 1,
        "poses": ds.has_poses,
        "depth": ds.has_depth,
        "skipped_files": ds.skipped,
    }
