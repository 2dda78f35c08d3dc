"""One pixel-centre convention along the chain (``shared.camera``: pixel (u, v) has its centre at (u + 0.5, v + 0.5)
in the frame of K): the simulator's depth, back-projected, lands on pixel centres in the rasterizer's projection,
splats put there render centred on their pixel, and dense stereo's points lie on their pixels' rays."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from edge.sim.camera import CameraConfig, RGBDCamera, vehicle_camera_pose
from edge.sim.world import load_world
from server.splat.rasterize import project, rasterize
from shared.camera import PIXEL_CENTRE, Camera, invert_pose, pixel_index

TOL_PX = 0.05


@pytest.fixture(scope="module")
def sim():
    cam = RGBDCamera(load_world("warehouse"), CameraConfig(width=160, height=120, fx=110.0, fy=110.0))
    c2w = vehicle_camera_pose([-3.0, 3.0, 1.5], 3.0)  # shelves at ~3 m, every ray returns
    rgb, depth = cam.render(c2w)
    assert (depth > 0).mean() > 0.99
    return cam, c2w, rgb, depth


def _world_points(cam: Camera, c2w: np.ndarray, depth: np.ndarray) -> np.ndarray:
    pc = cam.backproject(depth)
    return pc @ c2w[:3, :3].T + c2w[:3, 3]


def test_camera_module_states_the_convention():
    cam = Camera(4, 2, 1.0, 1.0, 2.0, 1.0)  # centred principal point: cx = w / 2
    rays = cam.pixel_rays()
    np.testing.assert_allclose(rays[0, 0, :2], [-1.5, -0.5])  # pixel (0, 0) centre at (0.5, 0.5)
    np.testing.assert_allclose(rays[1, 3, :2], [1.5, 0.5])
    assert PIXEL_CENTRE == 0.5
    assert list(pixel_index(np.array([0.0, 0.99, 1.0, -0.01]))) == [0, 0, 1, -1]
    np.testing.assert_allclose(cam.K_opencv[:2, 2], [1.5, 0.5])
    assert CameraConfig().camera().cx == CameraConfig().width / 2  # the simulator's centred default


def test_simulator_backprojection_lands_on_rasterizer_pixel_centres(sim):
    cam_sim, c2w, _, depth = sim
    cam = cam_sim.camera
    pts = _world_points(cam, c2w, depth)
    ok = depth > 0
    view = torch.tensor(invert_pose(c2w), dtype=torch.float64)
    K = torch.tensor(cam.K, dtype=torch.float64)
    n = int(ok.sum())
    m2d, _, _, _, valid = project(torch.tensor(pts[ok], dtype=torch.float64),
                                  torch.tensor([[1.0, 0, 0, 0]], dtype=torch.float64).expand(n, 4),
                                  torch.full((n, 3), 0.01, dtype=torch.float64), view, K, cam.width, cam.height)
    vs, us = np.nonzero(ok)
    want = np.stack([us, vs], 1) + PIXEL_CENTRE
    err = np.abs(m2d.numpy() - want).max()
    assert bool(valid.all()) and err < TOL_PX, err


@pytest.mark.parametrize("backend", ["cpu", "reference"])
def test_splats_at_backprojected_points_render_centred_on_their_pixels(sim, backend):
    cam_sim, c2w, _, depth = sim
    cam = cam_sim.camera
    pts = _world_points(cam, c2w, depth)
    pix = [(30, 25), (81, 40), (120, 90), (55, 100)]  # (u, v), far apart
    sel = np.array([pts[v, u] for u, v in pix])
    z = np.array([depth[v, u] for u, v in pix])
    n = len(pix)
    # isotropic Gaussians of ~1.2 px on screen, half opaque (no alpha clamp), on a black background
    scales = torch.tensor((1.2 * z / cam.fx)[:, None].repeat(3, 1), dtype=torch.float64)
    r = rasterize(torch.tensor(sel, dtype=torch.float64), torch.tensor([[1.0, 0, 0, 0]] * n, dtype=torch.float64),
                  scales, torch.full((n,), 0.5, dtype=torch.float64), torch.ones(n, 3, dtype=torch.float64),
                  torch.tensor(invert_pose(c2w), dtype=torch.float64), torch.tensor(cam.K, dtype=torch.float64),
                  cam.width, cam.height, backend=backend)
    a = r.alpha.detach().numpy()
    for u, v in pix:
        win = a[v - 8:v + 9, u - 8:u + 9]
        ys, xs = np.mgrid[v - 8:v + 9, u - 8:u + 9]
        cu, cv = float((win * xs).sum() / win.sum()), float((win * ys).sum() / win.sum())
        assert abs(cu - u) < TOL_PX and abs(cv - v) < TOL_PX, (backend, u, v, cu, cv)


def test_dense_stereo_points_lie_on_their_pixel_rays(sim):
    """Whatever depth SGBM finds, the point of pixel (u, v) must reproject to (u + 0.5, v + 0.5); with a wrong
    convention inside the rectification it is off by half a pixel."""
    from server.pointmaps.stereo import stereo_pointmaps

    cam_sim, c2w_i, rgb_i, depth_i = sim
    cam = cam_sim.camera
    c2w_j = c2w_i.copy()
    c2w_j[:3, 3] += 0.2 * c2w_i[:3, 0]  # 20 cm to the camera's right
    rgb_j, _ = cam_sim.render(c2w_j)
    t_ji = invert_pose(c2w_j) @ c2w_i
    # sparse matches (ours: continuous coordinates in K's frame) from the true geometry, for the disparity range
    rng = np.random.default_rng(0)
    vs, us = rng.integers(10, cam.height - 10, 200), rng.integers(10, cam.width - 10, 200)
    pc = cam.backproject(depth_i)[vs, us]
    xi = np.stack([us, vs], 1) + PIXEL_CENTRE
    xj, _ = cam.project(pc @ t_ji[:3, :3].T + t_ji[:3, 3])
    out = stereo_pointmaps(rgb_i, rgb_j, cam, cam, t_ji[:3, :3], t_ji[:3, 3], sparse=(xi, xj))
    assert out is not None
    pts_i, _, conf_i, _, dense = out
    assert dense and (conf_i > 0).sum() > 2000
    vv, uu = np.nonzero(conf_i > 0)
    proj, _ = cam.project(pts_i[vv, uu])
    err = np.abs(proj - (np.stack([uu, vv], 1) + PIXEL_CENTRE))
    assert float(np.median(err)) < TOL_PX and float(err.max()) < 0.1, (np.median(err), err.max())
