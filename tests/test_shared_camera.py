"""Camera model and pose conventions: conversions round-trip and agree with each other."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.camera import (
    Camera,
    c2w_to_colmap,
    check_pose,
    colmap_to_c2w,
    invert_pose,
    look_at,
    opencv_to_opengl,
    opengl_to_opencv,
    qvec_to_rotmat,
    rotmat_to_qvec,
)
from shared.errors import InputError


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return qvec_to_rotmat(q / np.linalg.norm(q))


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 10_000))
def test_quaternion_round_trip(seed):
    rng = np.random.default_rng(seed)
    r = random_rotation(rng)
    assert np.allclose(qvec_to_rotmat(rotmat_to_qvec(r)), r, atol=1e-9)
    assert rotmat_to_qvec(r)[0] >= 0


def test_colmap_round_trip_and_projection_agree():
    rng = np.random.default_rng(0)
    c2w = np.eye(4)
    c2w[:3, :3] = random_rotation(rng)
    c2w[:3, 3] = rng.normal(size=3)
    q, t = c2w_to_colmap(c2w)
    assert np.allclose(colmap_to_c2w(q, t), c2w, atol=1e-9)
    # A world point in front of the camera projects the same way through both representations.
    cam = Camera(64, 48, 50.0, 50.0, 32.0, 24.0)
    x_cam = np.array([0.1, -0.2, 3.0])
    x_world = c2w[:3, :3] @ x_cam + c2w[:3, 3]
    x_back = qvec_to_rotmat(q) @ x_world + t
    assert np.allclose(x_back, x_cam)
    uv, z = cam.project(x_back[None])
    assert z[0] == pytest.approx(3.0)
    assert np.allclose(uv[0], [32 + 50 * 0.1 / 3, 24 - 50 * 0.2 / 3])


def test_opengl_opencv_flip_is_involution_and_flips_view_direction():
    m = look_at([1, 2, 3], [0, 0, 0])
    gl = opencv_to_opengl(m)
    assert np.allclose(opengl_to_opencv(gl), m)
    # OpenCV looks along +z, OpenGL along -z: the same world direction.
    assert np.allclose(m[:3, 2], -gl[:3, 2])
    forward = -np.array([1, 2, 3]) / np.linalg.norm([1, 2, 3])
    assert np.allclose(m[:3, 2], forward)
    assert np.allclose(invert_pose(invert_pose(m)), m)


def test_camera_scaling_and_backprojection():
    cam = Camera(1080, 1920, 1375.5, 1374.5, 554.6, 965.3, (0.05, -0.08, 0.0, 0.0))
    s = cam.scaled_to(288, 512)
    assert s.fx == pytest.approx(1375.5 * 288 / 1080) and s.cy == pytest.approx(965.3 * 512 / 1920)
    assert s.dist == cam.dist
    small = Camera(8, 6, 4.0, 4.0, 4.0, 3.0)
    pm = small.backproject(np.full((6, 8), 2.0))
    uv, z = small.project(pm.reshape(-1, 3))
    u, v = np.meshgrid(np.arange(8), np.arange(6))  # pixel centres at (u + 0.5, v + 0.5) (shared.camera)
    assert np.allclose(uv[:, 0], u.ravel() + 0.5) and np.allclose(uv[:, 1], v.ravel() + 0.5) and np.allclose(z, 2.0)


def test_bad_camera_and_pose_are_named():
    with pytest.raises(InputError, match="focal"):
        Camera(10, 10, float("nan"), 1.0, 5.0, 5.0)
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(InputError, match="frame 7"):
        check_pose(bad, "frame 7")
    with pytest.raises(InputError, match="4x4"):
        check_pose(np.eye(3), "p")
