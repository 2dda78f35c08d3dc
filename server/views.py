"""Views the server reconstructs from: undistorted images at the evaluated size, with camera, depth and
(for the metrics or the priors only) the dataset pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.camera import Camera
from shared.datasets import Dataset
from shared.errors import InputError


@dataclass
class View:
    """One keyframe as the pointmap backends see it."""

    name: str
    image: np.ndarray  # HxWx3 float32, undistorted, at the evaluated size
    camera: Camera  # camera of that image (no distortion)
    depth: np.ndarray | None  # HxW metres (0 = invalid) or None
    c2w_gt: np.ndarray | None  # true pose for the metrics (OpenCV c2w): ground_truth.json, else the dataset pose
    c2w_prior: np.ndarray | None = None  # the dataset's pose (a drone's recorded odometry) for --poses prior|given


def load_views(dataset: Dataset, names: list[str], max_size: int | None = 512, progress: bool = True) -> list[View]:
    """Load ``names`` (dataset frame names, in that order) undistorted at long side ``max_size``.

    Depth is loaded when the frame has one; a depth map on a distorted camera is undistorted with the same
    map (nearest neighbour) so that it stays aligned with the image."""
    import cv2

    if not names:
        raise InputError(f"no views to load from {dataset.root}")
    idx = [dataset.index_of(n) for n in names]
    out: list[View] = []
    it = enumerate(zip(names, idx, strict=True))
    if progress:
        from shared.progress import progress as bar

        it = bar(it, total=len(idx), desc="load views", unit="view")
    for _, (name, i) in it:
        cam = dataset.camera(i, max_size)
        img = dataset.image(i, max_size, undistort=True)
        depth = None
        if dataset.frames[i].depth_path is not None:
            depth = dataset.depth(i, max_size)
            if cam.has_distortion:
                m1, m2 = cv2.initUndistortRectifyMap(cam.K_opencv, np.asarray(cam.dist), None, cam.K_opencv,
                                                     (cam.width, cam.height), cv2.CV_32FC1)
                depth = cv2.remap(depth, m1, m2, cv2.INTER_NEAREST)
        c2w, true = dataset.frames[i].c2w, dataset.true_pose(i)
        out.append(View(name, img, cam.undistorted(), depth, None if true is None else np.array(true, np.float64),
                        None if c2w is None else np.array(c2w, np.float64)))
    return out
