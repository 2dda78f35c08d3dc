"""World loading (SDF + COLLADA, units, poses, model:// resolution) and the ray-cast RGB-D camera."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from edge.sim.camera import CameraConfig, RGBDCamera, vehicle_camera_pose
from edge.sim.world import default_world_path, load_dae, load_world, pose_matrix, sample_surface
from shared.errors import InputError

# A 2x2 texture: top-left red, top-right green, bottom-left blue, bottom-right white (image rows, top first)
QUADS = {"tl": (255, 0, 0), "tr": (0, 255, 0), "bl": (0, 0, 255), "br": (255, 255, 255)}


def _write_wall_model(models: Path, name: str = "testwall") -> None:
    """A textured 4 m x 4 m wall in the local x = 0 plane: raw cm vertices scaled x2 by its node matrix."""
    import collada
    import cv2
    from collada import geometry, material, scene, source

    d = models / name
    (d / "meshes").mkdir(parents=True)
    (d / "materials" / "textures").mkdir(parents=True)
    tex = np.zeros((64, 64, 3), np.uint8)
    tex[:32, :32], tex[:32, 32:], tex[32:, :32], tex[32:, 32:] = QUADS["tl"], QUADS["tr"], QUADS["bl"], QUADS["br"]
    cv2.imwrite(str(d / "materials" / "textures" / "quads.png"), cv2.cvtColor(tex, cv2.COLOR_RGB2BGR))
    dae = collada.Collada()
    dae.assetInfo.unitmeter = 0.01
    dae.assetInfo.unitname = "centimeter"
    dae.assetInfo.upaxis = "Z_UP"
    img = material.CImage("img0", "../materials/textures/quads.png")
    surf = material.Surface("surf0", img)
    samp = material.Sampler2D("samp0", surf)
    eff = material.Effect("eff0", [surf, samp], "lambert", diffuse=material.Map(samp, "UVSET0"))
    mat = material.Material("mat0", "quads", eff)
    dae.images.append(img)
    dae.effects.append(eff)
    dae.materials.append(mat)
    # y in [-100, 100] cm, z in [0, 200] cm; s follows y, t follows z
    verts = np.array([[0, -100, 0], [0, 100, 0], [0, 100, 200], [0, -100, 200]], np.float32)
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    geom = geometry.Geometry(dae, "geom0", "wall", [source.FloatSource("v0", verts.ravel(), ("X", "Y", "Z")),
                                                     source.FloatSource("t0", uvs.ravel(), ("S", "T"))])
    il = source.InputList()
    il.addInput(0, "VERTEX", "#v0")
    il.addInput(1, "TEXCOORD", "#t0", set="0")
    idx = np.array([0, 0, 1, 1, 2, 2, 0, 0, 2, 2, 3, 3])
    geom.primitives.append(geom.createTriangleSet(idx, il, "matref"))
    dae.geometries.append(geom)
    node = scene.Node("n0", children=[scene.GeometryNode(geom, [scene.MaterialNode("matref", mat, inputs=[])])],
                      transforms=[scene.MatrixTransform(np.diag([2.0, 2.0, 2.0, 1.0]).astype(np.float32).ravel())])
    sc = scene.Scene("s0", [node])
    dae.scenes.append(sc)
    dae.scene = sc
    dae.write(str(d / "meshes" / "wall.DAE"))
    (d / "model.sdf").write_text(f"""<?xml version="1.0"?><sdf version="1.6"><model name="{name}"><link name="l">
<visual name="v"><geometry><mesh><uri>model://{name}/meshes/wall.DAE</uri><scale>1 1 1</scale></mesh></geometry>
</visual></link><static>1</static></model></sdf>""")


def _write_world(root: Path, poses: list[str], name: str = "testwall") -> Path:
    (root / "worlds").mkdir(parents=True, exist_ok=True)
    models = "".join(f'<model name="w{i}"><include><uri>model://{name}</uri></include><pose>{p}</pose></model>'
                     for i, p in enumerate(poses))
    w = root / "worlds" / "test.world"
    w.write_text(f'<?xml version="1.0"?><sdf version="1.6"><world name="t">{models}</world></sdf>')
    return w


@pytest.fixture()
def wall_world(tmp_path: Path) -> Path:
    _write_wall_model(tmp_path / "models")
    return _write_world(tmp_path, ["3 0 0 0 0 0", "0 3 0 0 0 1.5707963267948966"])


def test_synthetic_world_units_and_poses(wall_world: Path):
    w = load_world(wall_world)
    assert len(w.instances) == 2 and w.mesh.n_triangles == 4
    v = w.mesh.vertices
    a, b = v[:4], v[4:]  # first instance: plane x = 3, y in [-2, 2], z in [0, 4] (cm x node scale 2 x 0.01)
    np.testing.assert_allclose(a[:, 0], 3.0, atol=1e-6)
    np.testing.assert_allclose([a[:, 1].min(), a[:, 1].max(), a[:, 2].min(), a[:, 2].max()], [-2, 2, 0, 4], atol=1e-5)
    np.testing.assert_allclose(b[:, 1], 3.0, atol=1e-6)  # yaw 90 deg turns the local x = 0 plane into y = 3
    np.testing.assert_allclose([b[:, 0].min(), b[:, 0].max()], [-2, 2], atol=1e-5)


def test_pose_matrix_is_fixed_axis_rpy():
    m = pose_matrix(1, 2, 3, 0.1, 0.2, 0.3)
    rz = pose_matrix(0, 0, 0, 0, 0, 0.3)[:3, :3]
    ry = pose_matrix(0, 0, 0, 0, 0.2, 0)[:3, :3]
    rx = pose_matrix(0, 0, 0, 0.1, 0, 0)[:3, :3]
    np.testing.assert_allclose(m[:3, :3], rz @ ry @ rx, atol=1e-12)
    np.testing.assert_allclose(pose_matrix(0, 0, 0, 0, 0, np.pi / 2)[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(m[:3, 3], [1, 2, 3])


def test_model_path_from_environment(wall_world: Path, tmp_path: Path, monkeypatch):
    lone = tmp_path / "a" / "b" / "lone.world"  # no models/ beside it or its parent
    lone.parent.mkdir(parents=True)
    shutil.copy(wall_world, lone)
    monkeypatch.delenv("GAZEBO_MODEL_PATH", raising=False)
    with pytest.raises(InputError, match="GAZEBO_MODEL_PATH"):
        load_world(lone)
    monkeypatch.setenv("GAZEBO_MODEL_PATH", str(tmp_path / "models"))
    assert load_world(lone).mesh.n_triangles == 4


def test_missing_texture_falls_back_to_flat_colour(tmp_path: Path, capsys):
    _write_wall_model(tmp_path / "models", "notex")
    (tmp_path / "models" / "notex" / "materials" / "textures" / "quads.png").unlink()
    w = load_world(_write_world(tmp_path, ["3 0 0 0 0 0"], "notex"))
    assert "warning" in capsys.readouterr().err
    assert all(m.texture is None for m in w.materials)
    cam = RGBDCamera(w, CameraConfig(width=64, height=48, fx=40, fy=40))
    rgb, depth = cam.render(vehicle_camera_pose([0, 0, 1.5], 0.0))
    hit = depth > 0
    assert hit.any() and np.ptp(rgb[hit].max(axis=1)) < 0.5  # one flat colour (only shading varies)


@pytest.mark.parametrize("text", ["<sdf><world>", "<sdf version='1.6'><nothing/></sdf>",
                                  "<sdf><world><model name='m'><include><uri>model://nope</uri></include></model>"
                                  "</world></sdf>",
                                  "<sdf><world><model name='m'><pose>1 2 x</pose></model></world></sdf>"])
def test_bad_world_files_raise_input_error(tmp_path: Path, text: str):
    p = tmp_path / "bad.world"
    p.write_text(text)
    with pytest.raises(InputError):
        load_world(p)


def test_missing_world_raises(tmp_path: Path):
    with pytest.raises(InputError, match="not found"):
        load_world(tmp_path / "none.world")


# ------------------------------------------------------------------------------------ the warehouse


def test_warehouse_sizes():
    """Interior 13.98 x 20.9 m, walls 9.02 m; ClutteringA's 79x node scale applied; 26 instances."""
    models = default_world_path().parents[1] / "models"
    wall, _ = load_dae(models / "aws_robomaker_warehouse_WallB_01" / "meshes"
                       / "aws_robomaker_warehouse_WallB_01_visual.DAE")
    ext = wall.vertices.max(0) - wall.vertices.min(0)
    np.testing.assert_allclose(ext, [13.98, 20.9, 9.02], atol=0.03)
    clut, _ = load_dae(models / "aws_robomaker_warehouse_ClutteringA_01" / "meshes"
                       / "aws_robomaker_warehouse_ClutteringA_01_visual.DAE")
    np.testing.assert_allclose(clut.vertices.max(0) - clut.vertices.min(0), [2.1, 2.0, 1.1], atol=0.06)
    w = load_world("warehouse")
    assert len(w.instances) == 26
    lo, hi = w.bounds
    np.testing.assert_allclose(hi[2], 10.12, atol=0.02)  # roof slab top
    names = w.instance_names()
    assert sum("ShelfD" in n for n in names) == 3 and not any("DeskC" in n for n in names)
    assert sum(m.texture is not None for m in w.materials) >= 20


def test_vendored_world_matches_upstream_geometry(warehouse_dir: Path):
    ours = load_world("warehouse")
    theirs = load_world(warehouse_dir / "worlds" / "small_warehouse.world")
    assert ours.mesh.n_triangles == theirs.mesh.n_triangles
    np.testing.assert_allclose(ours.mesh.vertices, theirs.mesh.vertices, atol=1e-9)


def test_sample_surface_is_area_uniform(wall_world: Path):
    w = load_world(wall_world)
    pts, nrm, _ = sample_surface(w, 4000, seed=1)
    on_first = np.abs(pts[:, 0] - 3.0) < 1e-6
    assert 0.45 < on_first.mean() < 0.55  # two walls of equal area
    np.testing.assert_allclose(np.abs(nrm[on_first, 0]), 1.0, atol=1e-6)


# ---------------------------------------------------------------------------------------- camera


def test_depth_matches_analytic_plane(wall_world: Path):
    w = load_world(wall_world)
    cam = RGBDCamera(w, CameraConfig(width=64, height=48, fx=40, fy=40))
    for yaw in (0.0, 0.25, -0.3):
        c2w = vehicle_camera_pose([0.0, 0.0, 1.5], yaw)
        _, depth = cam.render(c2w)
        rays = cam.camera.pixel_rays() @ c2w[:3, :3].T  # world directions with camera z = 1
        t = 3.0 / rays[..., 0]  # the wall x = 3, origin x = 0
        hit_pt = c2w[:3, 3] + rays * t[..., None]
        on_wall = (np.abs(hit_pt[..., 1]) < 1.95) & (hit_pt[..., 2] > 0.05) & (hit_pt[..., 2] < 3.95) & (t > 0)
        assert on_wall.sum() > 500
        np.testing.assert_allclose(depth[on_wall], t[on_wall], atol=2e-4)


def test_texture_convention(wall_world: Path):
    """Texel column s * W, row (1 - t) * H: the wall's top-left (seen from the front) is the image's top-left."""
    w = load_world(wall_world)
    cam = RGBDCamera(w, CameraConfig(width=160, height=120, fx=60, fy=60))
    c2w = vehicle_camera_pose([0.0, 0.0, 2.0], 0.0)
    rgb, _ = cam.render(c2w)
    w2c = np.linalg.inv(c2w)
    # looking along +x, image right is world -y, so s = 0 (y = -2) is on the right of the image
    cases = {(-1.0, 3.0): "tl", (1.0, 3.0): "tr", (-1.0, 1.0): "bl", (1.0, 1.0): "br"}
    for (y, z), quad in cases.items():
        pc = w2c[:3, :3] @ np.array([3.0, y, z]) + w2c[:3, 3]
        u, v = cam.camera.project(pc[None])[0][0]
        col = rgb[int(round(v)), int(round(u))]
        ref = np.array(QUADS[quad], float) / 255
        ref = ref / max(ref.max(), 1e-9)
        got = col / max(col.max(), 1e-9)
        np.testing.assert_allclose(got, ref, atol=0.05, err_msg=f"quad {quad} at y={y}, z={z}")


def test_fast_shading_matches_reference(wall_world: Path):
    """The table-driven :meth:`shade` against the obvious :meth:`shade_reference`, with misses and without."""
    for world, pos in ((load_world(wall_world), [0.0, 0.0, 1.5]), (load_world("warehouse"), [0.0, -2.0, 1.5])):
        cam = RGBDCamera(world, CameraConfig(width=80, height=60, fx=40, fy=40))
        for yaw in (0.2, 2.5):
            c2w = vehicle_camera_pose(pos, yaw)
            dirs = (cam.camera.pixel_rays().reshape(-1, 3) @ c2w[:3, :3].T).astype(np.float32)
            hits = cam.cast(np.broadcast_to(c2w[:3, 3], dirs.shape), dirs)
            args = (hits["primitive_ids"], hits["primitive_uvs"], hits["primitive_normals"], dirs)
            fast, ref = cam.shade(*args), cam.shade_reference(*args)
            assert fast.dtype == np.float32 and fast.shape == ref.shape
            np.testing.assert_allclose(fast, ref, atol=1e-4)
            rgb, _ = cam.render(c2w)
            np.testing.assert_allclose(rgb.reshape(-1, 3), ref, atol=1e-4)  # render's own ray set-up agrees
    miss = hits["primitive_ids"] == np.iinfo(np.uint32).max
    assert not miss.any()  # the warehouse is closed; the wall world (first) had misses:
    cam = RGBDCamera(load_world(wall_world), CameraConfig(width=80, height=60, fx=40, fy=40))
    rgb, depth = cam.render(vehicle_camera_pose([0.0, 0.0, 1.5], 2.5))  # facing away from both walls
    assert (depth == 0).any() and (rgb[depth == 0] == 0).all()


def test_depth_noise_and_range(wall_world: Path):
    w = load_world(wall_world)
    cfg = CameraConfig(width=64, height=48, fx=40, fy=40, noise=True)
    cam = RGBDCamera(w, cfg, seed=3)
    _, d = cam.render(vehicle_camera_pose([-1.0, 0.0, 1.5], 0.0))  # the wall 4 m ahead: sigma = 0.005 * 16
    clean = cam.last_clean_depth
    m = clean > 0
    err = d[m] - clean[m]
    assert 0.04 < err.std() < 0.16 and abs(err.mean()) < 0.03
    far = RGBDCamera(w, CameraConfig(width=64, height=48, fx=40, fy=40, max_depth=3.5))
    _, d2 = far.render(vehicle_camera_pose([-1.0, 0.0, 1.5], 0.0))
    assert not (d2 > 0).any()  # the wall is beyond max_depth


def test_bad_pose_raises(wall_world: Path):
    cam = RGBDCamera(load_world(wall_world), CameraConfig(width=32, height=24, fx=20, fy=20))
    bad = np.eye(4)
    bad[0, 3] = np.nan
    with pytest.raises(InputError):
        cam.render(bad)


def test_warehouse_render_default_camera():
    """The default 320x240 camera inside the warehouse: every ray hits (closed building), depth in range, RGB in
    [0, 1] and textured. (Its rate, >= 20 frames/s, is measured by ``benchmarks/explore.py``, not asserted.)"""
    w = load_world("warehouse")
    cam = RGBDCamera(w)
    for k in range(4):
        rgb, depth = cam.render(vehicle_camera_pose([0.0, -2.0, 1.5], 1.6 * k))
        assert rgb.shape == (240, 320, 3) and rgb.dtype == np.float32 and depth.shape == (240, 320)
        assert (depth > 0).mean() > 0.5 and depth.max() <= cam.config.max_depth
        assert 0.0 <= rgb.min() and rgb.max() <= 1.0 and rgb.std() > 0.02
