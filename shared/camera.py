"""Camera model and pose conventions: the one place where they are defined.

Inside ExploreGS every pose is a **camera-to-world** 4x4 matrix in **OpenCV camera axes** (x right,
y down, z forward). Everything else is converted at the edges, here:

- NeRF / OpenGL / nerfstudio ``transforms.json``: camera x right, y up, looking along -z
  (:func:`opengl_to_opencv`, :func:`opencv_to_opengl`; the same flip both ways).
- COLMAP: world-to-camera, rotation as a unit quaternion ``(qw, qx, qy, qz)`` and a translation
  (:func:`c2w_to_colmap`, :func:`colmap_to_c2w`).

The camera is a pinhole with OpenCV radial-tangential distortion ``(k1, k2, p1, p2, k3)``.

Pixels (one convention for the whole chain: camera rays, simulator, pointmaps, fusion, rasterizer): the
intrinsics live in the frame whose origin is the **top-left corner of the image**, so the pixel with integer
column/row ``(u, v)`` covers ``[u, u + 1) x [v, v + 1)`` and has its **centre at (u + 0.5, v + 0.5)**
(:data:`PIXEL_CENTRE`); a continuous coordinate ``x`` falls in pixel ``floor(x)`` (:func:`pixel_index`). Why this
one: it is the frame of the intrinsics we read and of what consumes them. COLMAP states it (the upper-left
pixel's centre is (0.5, 0.5); its SIFT keypoints are shifted by +0.5, and our SfM runs in pycolmap);
instant-ngp and nerfstudio cast their rays through ``pixel + 0.5`` with ``cx`` from ``transforms.json`` (fox);
gsplat and the INRIA rasterizer composite at pixel centres ``+ 0.5`` (ours: :mod:`server.splat.rasterize`). In
it a centred principal point is ``cx = w / 2`` (the dataset readers' default) and resizing scales ``cx``, ``cy``
by the same factor as the size (:meth:`Camera.scaled_to`), which is exact only in this frame. OpenCV's image
functions (``undistort``, ``remap`` maps, ``stereoRectify``, SIFT keypoints) put pixel centres at integers:
they get :attr:`Camera.K_opencv` (``cx``, ``cy`` less 0.5) with pixel indices, and keypoints from OpenCV are
shifted by +0.5. Intrinsics given by hand (``--intrinsics``, ``camera.json``) are read in this frame too (an
OpenCV calibration's ``cx`` is 0.5 less).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import numpy as np

from shared.errors import InputError

PIXEL_CENTRE = 0.5  # pixel (u, v) has its centre at (u + 0.5, v + 0.5) in the frame of K (see the module docs)


def pixel_index(xy: np.ndarray) -> np.ndarray:
    """Integer pixel ``(u, v)`` containing each continuous image coordinate (``floor``, the module's frame)."""
    return np.floor(np.asarray(xy, np.float64)).astype(np.int64)


# Flip of camera y and z axes: OpenGL <-> OpenCV (its own inverse).
GL_CV_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class Camera:
    """Pinhole camera with OpenCV distortion; ``width``/``height`` in pixels."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))

    def __post_init__(self) -> None:
        vals = [self.fx, self.fy, self.cx, self.cy, *self.dist]
        if self.width <= 0 or self.height <= 0:
            raise InputError(f"camera size must be positive, got {self.width}x{self.height}")
        if not np.all(np.isfinite(vals)) or self.fx <= 0 or self.fy <= 0:
            raise InputError(f"camera intrinsics must be finite with positive focal length, got {vals}")
        d = tuple(float(x) for x in self.dist) + (0.0,) * max(0, 5 - len(self.dist))
        object.__setattr__(self, "dist", d[:5] if len(d) <= 5 else d)

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def K_opencv(self) -> np.ndarray:
        """K in OpenCV's pixel frame (centres at integers): what OpenCV's image functions expect."""
        k = self.K
        k[0, 2] -= PIXEL_CENTRE
        k[1, 2] -= PIXEL_CENTRE
        return k

    @property
    def has_distortion(self) -> bool:
        return any(abs(x) > 0 for x in self.dist)

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)``."""
        return (self.width, self.height)

    def scaled_to(self, width: int, height: int) -> Camera:
        """The same camera for an image resized to ``width`` x ``height``."""
        sx, sy = width / self.width, height / self.height
        return replace(self, width=int(width), height=int(height), fx=self.fx * sx, fy=self.fy * sy,
                       cx=self.cx * sx, cy=self.cy * sy)

    def undistorted(self) -> Camera:
        """The ideal pinhole camera that :func:`undistort_image` produces (same K, no distortion)."""
        return replace(self, dist=(0.0, 0.0, 0.0, 0.0, 0.0))

    def fov(self) -> tuple[float, float]:
        """Horizontal and vertical field of view in radians."""
        return 2 * np.arctan(self.width / (2 * self.fx)), 2 * np.arctan(self.height / (2 * self.fy))

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project Nx3 camera-frame points (no distortion); returns Nx2 pixels and N depths."""
        p = np.asarray(points_cam, dtype=np.float64)
        z = p[..., 2]
        zs = np.where(np.abs(z) < 1e-12, 1e-12, z)
        u = self.fx * p[..., 0] / zs + self.cx
        v = self.fy * p[..., 1] / zs + self.cy
        return np.stack([u, v], axis=-1), z

    def pixel_rays(self) -> np.ndarray:
        """HxWx3 camera-frame rays with z = 1 through pixel centres ``(u + 0.5, v + 0.5)`` (no distortion);
        read-only, shared by the calls on equal cameras (a mission's views share one)."""
        return _pixel_rays(self)

    def backproject(self, depth: np.ndarray, stride: int = 1) -> np.ndarray:
        """HxW z-depth to an HxWx3 pointmap in the camera frame (at every ``stride``-th pixel of each axis: the
        full pointmap strided, only those pixels computed)."""
        depth = np.asarray(depth)
        if depth.shape != (self.height, self.width):
            raise InputError(f"depth shape {depth.shape} does not match camera {self.height}x{self.width}")
        d = depth[::stride, ::stride].astype(np.float64)
        return self.pixel_rays()[::stride, ::stride] * d[..., None]

    def to_dict(self) -> dict:
        return {"w": self.width, "h": self.height, "fl_x": self.fx, "fl_y": self.fy, "cx": self.cx,
                "cy": self.cy, "k1": self.dist[0], "k2": self.dist[1], "p1": self.dist[2], "p2": self.dist[3],
                "k3": self.dist[4]}


@functools.lru_cache(maxsize=4)
def _pixel_rays(camera: Camera) -> np.ndarray:
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64) + PIXEL_CENTRE,
                       np.arange(camera.height, dtype=np.float64) + PIXEL_CENTRE)
    rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], axis=-1)
    rays.setflags(write=False)
    return rays


def undistort_image(image: np.ndarray, camera: Camera) -> np.ndarray:
    """Remove lens distortion; the result follows ``camera.undistorted()``."""
    import cv2

    if not camera.has_distortion:
        return image
    if image.shape[:2] != (camera.height, camera.width):
        raise InputError(f"image shape {image.shape[:2]} does not match camera {camera.height}x{camera.width}")
    return cv2.undistort(image, camera.K_opencv, np.asarray(camera.dist, dtype=np.float64))


# --------------------------------------------------------------------------------------------- poses


def check_pose(m: np.ndarray, name: str = "pose") -> np.ndarray:
    """Validate a 4x4 rigid transform (finite, rotation orthonormal); returns it as float64."""
    a = np.asarray(m, dtype=np.float64)
    if a.shape == (3, 4):
        a = np.vstack([a, [0, 0, 0, 1]])
    if a.shape != (4, 4):
        raise InputError(f"{name}: expected a 4x4 matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: pose contains NaN or infinite values")
    r = a[:3, :3]
    s = np.cbrt(np.linalg.det(r)) if np.linalg.det(r) > 0 else 0.0
    if s <= 0 or not np.allclose((r / s) @ (r / s).T, np.eye(3), atol=1e-3):
        raise InputError(f"{name}: rotation part is not a proper rotation")
    return a


def opengl_to_opencv(c2w: np.ndarray) -> np.ndarray:
    """Camera-to-world with OpenGL camera axes (y up, -z forward) to OpenCV axes (y down, z forward)."""
    return np.asarray(c2w, dtype=np.float64) @ GL_CV_FLIP


def opencv_to_opengl(c2w: np.ndarray) -> np.ndarray:
    """Inverse of :func:`opengl_to_opencv` (the flip is its own inverse)."""
    return np.asarray(c2w, dtype=np.float64) @ GL_CV_FLIP


def invert_pose(m: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform (c2w <-> w2c)."""
    m = np.asarray(m, dtype=np.float64)
    out = np.eye(4)
    r = m[:3, :3]
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ m[:3, 3]
    return out


c2w_to_w2c = invert_pose
w2c_to_c2w = invert_pose


def qvec_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` to a 3x3 rotation matrix."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotmat_to_qvec(r: np.ndarray) -> np.ndarray:
    """3x3 rotation to a unit quaternion ``(w, x, y, z)`` with ``w >= 0``."""
    r = np.asarray(r, dtype=np.float64)
    k = np.array([
        [r[0, 0] - r[1, 1] - r[2, 2], 0, 0, 0],
        [r[1, 0] + r[0, 1], r[1, 1] - r[0, 0] - r[2, 2], 0, 0],
        [r[2, 0] + r[0, 2], r[2, 1] + r[1, 2], r[2, 2] - r[0, 0] - r[1, 1], 0],
        [r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1], r[0, 0] + r[1, 1] + r[2, 2]],
    ]) / 3.0
    vals, vecs = np.linalg.eigh(k)
    x, y, z, w = vecs[:, np.argmax(vals)]
    q = np.array([w, x, y, z])
    return q if q[0] >= 0 else -q


def c2w_to_colmap(c2w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV camera-to-world to COLMAP's ``(qvec (w,x,y,z), tvec)`` of world-to-camera."""
    w2c = invert_pose(c2w)
    return rotmat_to_qvec(w2c[:3, :3]), w2c[:3, 3].copy()


def colmap_to_c2w(qvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """COLMAP world-to-camera ``(qvec, tvec)`` to an OpenCV camera-to-world 4x4."""
    w2c = np.eye(4)
    w2c[:3, :3] = qvec_to_rotmat(qvec)
    w2c[:3, 3] = np.asarray(tvec, dtype=np.float64)
    return invert_pose(w2c)


def rotation_angle_deg(r: np.ndarray) -> float:
    """Angle of a 3x3 rotation in degrees."""
    c = (np.trace(r) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """OpenCV camera-to-world looking from ``eye`` at ``target`` with world ``up`` pointing up in the image."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m
