"""Pointmap backends on a synthetic two-view scene with known geometry, and their bad-input errors."""

from __future__ import annotations

import numpy as np
import pytest

from server.pointmaps import PairPointmap, get_backend
from server.pointmaps.base import DepthPairPointmap
from server.pointmaps.stereo import StereoBackend, StereoConfig
from server.views import View, load_views
from shared.camera import Camera, invert_pose, look_at
from shared.errors import InputError
from tests.synthetic_scene import render

CAM = Camera(320, 240, 260.0, 260.0, 159.5, 119.5)


def _rot_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1))))


@pytest.fixture(scope="module")
def two_views() -> list[View]:
    poses = [look_at(np.array([4.0, 0.3, 0.8]), np.zeros(3)), look_at(np.array([3.9, 0.9, 0.9]), np.zeros(3))]
    out = []
    for k, m in enumerate(poses):
        img, d = render(CAM, m)
        out.append(View(f"v{k}.png", img, CAM, d, m))
    return out


def _truth(views: list[View]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = invert_pose(views[0].c2w_gt) @ views[1].c2w_gt
    gi = CAM.backproject(views[0].depth)
    gj = CAM.backproject(views[1].depth) @ t[:3, :3].T + t[:3, 3]
    return t, gi, gj


def test_stereo_pointmaps_known_geometry(two_views):
    """Stated error: relative pose within 0.1 deg; after the pair's unknown scale, median point error below 1%
    of the depth and 90th percentile below 5%, on more than 35% of each view's pixels."""
    pm = StereoBackend().infer(two_views[0], two_views[1], 0, 1)
    t, gi, gj = _truth(two_views)
    assert _rot_deg(pm.T_ij[:3, :3], t[:3, :3]) < 0.1
    cos = t[:3, 3] @ pm.T_ij[:3, 3] / np.linalg.norm(t[:3, 3]) / np.linalg.norm(pm.T_ij[:3, 3])
    assert cos > 0.9999
    s = np.linalg.norm(t[:3, 3]) / np.linalg.norm(pm.T_ij[:3, 3])
    for p, c, g in ((pm.pts_i, pm.conf_i, gi), (pm.pts_j, pm.conf_j, gj)):
        m = c > 0
        assert m.mean() > 0.35
        err = np.linalg.norm(p[m] * s - g[m], axis=1) / g[m][:, 2]
        assert np.median(err) < 0.01 and np.percentile(err, 90) < 0.05


def test_stereo_failed_pair_has_zero_score(two_views):
    flat = View("flat.png", np.full_like(two_views[1].image, 0.5), CAM, None, None)
    pm = StereoBackend().infer(two_views[0], flat, 0, 1)
    assert pm.score == 0 and not pm.conf_i.any() and pm.T_ij is None


def test_depth_backend_known_geometry(two_views):
    pm = get_backend("depth").infer(two_views[0], two_views[1], 0, 1)
    t, gi, gj = _truth(two_views)
    assert np.abs(pm.T_ij - t).max() < 2e-3
    m = pm.conf_j > 0
    assert m.mean() > 0.99
    np.testing.assert_allclose(pm.pts_i[pm.conf_i > 0], gi[pm.conf_i > 0], rtol=1e-6, atol=1e-6)  # float32
    assert np.median(np.linalg.norm(pm.pts_j[m] - gj[m], axis=1)) < 5e-3


@pytest.mark.parametrize("icp", ["projective", "open3d"])
def test_depth_backend_makes_each_cloud_once(two_views, icp):
    """The ICP's inputs are made once per view and reused by the view's other pairs: projective ICP keeps the
    target's organised points and normals and the source's strided points; open3d's voxel clouds, normals only on
    a target, the voxel the median depth's share rounded to a quarter octave (within 9 %)."""
    be = get_backend("depth", icp=icp)
    v0, v1 = two_views
    first = be.infer(v0, v1, 0, 1)
    vox = be.voxel(v0)
    exact = be.icp_voxel * float(np.median(v0.depth[v0.depth > 0]))
    assert abs(np.log2(vox / exact)) <= 0.125 + 1e-12 and vox != exact
    made = sorted(k for k in be._cache._d if k[0] != "sift")
    assert made == ([("source", "v1.png", be.icp_stride), ("target", "v0.png")] if icp == "projective" else
                    [("cloud", "v0.png", vox), ("cloud", "v1.png", vox), ("cloud+normals", "v0.png", vox)])
    again = be.infer(v0, v1, 0, 1)
    assert sorted(k for k in be._cache._d if k[0] != "sift") == made
    np.testing.assert_array_equal(again.T_ij, first.T_ij)


def test_projective_icp_against_the_nearest_neighbour_reference(two_views):
    """From a pose pushed 2 cm and 1 deg off, onto view 1's depth (view 0's is near-planar, where no ICP runs),
    projective ICP lands within 2 mm and 0.05 deg of the true relative pose (1.6 mm, 0.014 deg), closer than
    open3d's nearest-neighbour ICP (10.9 mm, 0.031 deg); an unknown ICP name is an error naming the setting."""
    t = invert_pose(_truth(two_views)[0])
    v0, v1 = two_views
    err = {}
    for icp in ("projective", "open3d"):
        pose, fitness = get_backend("depth", icp=icp).refine(v1, v0, 1, 0, _nudge(t, 0.02, 1.0))
        assert fitness > 0.5
        err[icp] = np.linalg.norm(pose[:3, 3] - t[:3, 3]), _rot_deg(pose[:3, :3], t[:3, :3])
    assert err["projective"][0] < 2e-3 and err["projective"][1] < 0.05
    assert err["projective"][0] <= err["open3d"][0] and err["projective"][1] <= err["open3d"][1]
    with pytest.raises(InputError, match="icp must be projective, open3d or off"):
        get_backend("depth", icp="kdtree")


def test_images_of_different_sizes(two_views):
    small = View("small.png", two_views[1].image[:200], Camera(320, 200, 260, 260, 159.5, 99.5), None, None)
    for be in ("stereo", "depth"):
        with pytest.raises(InputError, match="'v0.png' and 'small.png' have images of different sizes"):
            get_backend(be).infer(two_views[0], small, 0, 1)


def test_depth_backend_needs_depth(two_views):
    nodepth = View("nodepth.png", two_views[1].image, CAM, None, None)
    with pytest.raises(InputError, match="nodepth.png.*no depth"):
        get_backend("depth").infer(two_views[0], nodepth, 0, 1)


def test_nan_in_pointmap():
    z = np.zeros((4, 5, 3))
    bad = z.copy()
    bad[1, 2, 0] = np.nan
    c = np.ones((4, 5))
    with pytest.raises(InputError, match="pts_j contains NaN"):
        PairPointmap(0, 1, z, bad, c, c).validate()
    with pytest.raises(InputError, match="conf_i shape"):
        PairPointmap(0, 1, z, z, np.ones((4, 4)), c).validate()


def test_unknown_backend():
    with pytest.raises(InputError, match="unknown pointmap backend 'magic'"):
        get_backend("magic")


def test_load_views_undistorts_fox(fox_dir):
    from shared.datasets import open_dataset

    ds = open_dataset(fox_dir)
    v = load_views(ds, ds.names[:2], 256, progress=False)
    assert v[0].image.shape == (256, 144, 3) and not v[0].camera.has_distortion
    assert v[0].c2w_gt is not None and v[0].camera.width == 144
    # undistortion moved pixels: the image differs from the raw resized one
    assert np.abs(v[0].image - ds.image(0, 256)).mean() > 1e-3
    with pytest.raises(InputError, match="no frame named 'nope.jpg'"):
        load_views(ds, ["nope.jpg"], 256, progress=False)


def test_stereo_on_fox_pair(fox_dir):
    """Real data: relative rotation of a fox pair within 1 deg of the dataset's."""
    from shared.datasets import open_dataset

    ds = open_dataset(fox_dir)
    v = load_views(ds, [ds.names[0], ds.names[7]], 512, progress=False)
    pm = StereoBackend(StereoConfig()).infer(v[0], v[1], 0, 1)
    t = invert_pose(v[0].c2w_gt) @ v[1].c2w_gt
    assert pm.score > 100
    assert _rot_deg(pm.T_ij[:3, :3], t[:3, :3]) < 1.0
    assert (pm.conf_i > 0).mean() > 0.3


def test_depth_pair_keeps_no_maps_and_makes_them_from_the_views(two_views):
    vi, vj = two_views
    pm = get_backend("depth").infer(vi, vj, 0, 1)
    # a mission's pairs held 3.7 GB as arrays: the pair keeps its views (held anyway) and its pose, no map
    assert isinstance(pm, DepthPairPointmap) and pm.T_ij is not None
    assert not [k for k, x in vars(pm).items() if isinstance(x, np.ndarray) and x.size > 16]
    t = pm.T_ij
    for v, pts, conf, move in ((vi, pm.pts_i, pm.conf_i, np.eye(4)), (vj, pm.pts_j, pm.conf_j, t)):
        ok = v.depth > 0
        assert ok.mean() > 0.5 and np.array_equal(conf, ok.astype(np.float32))
        expect = v.camera.backproject(v.depth) @ move[:3, :3].T + move[:3, 3]
        np.testing.assert_allclose(pts[ok], expect[ok], rtol=1e-5, atol=1e-5)
        assert not pts[~ok].any()
    for s in (2, 8):  # what the aligner and fusion read: the full maps strided, made alone
        for a, b in zip(pm.strided(s), (pm.pts_i, pm.pts_j, pm.conf_i, pm.conf_j), strict=True):
            np.testing.assert_array_equal(a, b[::s, ::s])
    failed = DepthPairPointmap(0, 1, vi, vj, None, 0.0, metric=False)
    assert failed.weight == 0 and not failed.conf_i.any() and not failed.pts_j.any()
    holed = View(vj.name, vj.image, vj.camera, np.where(vj.depth > 0, np.nan, 0.0), None)
    with pytest.raises(InputError, match="finite depth"):
        DepthPairPointmap(0, 1, vi, holed, t, 1.0).validate()


def test_pointmap_file_round_trip(tmp_path, two_views):
    pm = get_backend("depth").infer(two_views[0], two_views[1], 0, 1)
    pm.save(tmp_path / "p.npz")
    # a depth pair's file keeps its pose alone (the maps are the views' depth moved by it), not ~2 x 4 bytes x
    # 4 channels a pixel
    assert pm.from_depth and (tmp_path / "p.npz").stat().st_size < 4000 < 16 * pm.conf_i.size
    back = PairPointmap.load(tmp_path / "p.npz", two_views)
    assert (back.i, back.j, back.score, back.metric, back.from_depth) == (0, 1, pm.score, True, True)
    np.testing.assert_allclose(back.T_ij, pm.T_ij)
    for a, b in ((back.pts_i, pm.pts_i), (back.pts_j, pm.pts_j), (back.conf_i, pm.conf_i), (back.conf_j, pm.conf_j)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(InputError, match="p.npz.*needs the views"):
        PairPointmap.load(tmp_path / "p.npz")
    small = [View(v.name, v.image[::2, ::2], v.camera, v.depth[::2, ::2], None) for v in two_views]
    with pytest.raises(InputError, match="p.npz.*depth map of the pair's size"):
        PairPointmap.load(tmp_path / "p.npz", small)
    with pytest.raises(InputError, match="p.npz.*not given"):
        PairPointmap.load(tmp_path / "p.npz", two_views[:1])
    assert PairPointmap.indices(tmp_path / "p.npz") == (0, 1)
    PairPointmap.reindex(tmp_path / "p.npz", 1, 0)  # the graph grew: the same views at other indices
    assert PairPointmap.indices(tmp_path / "p.npz") == (1, 0)
    flipped = PairPointmap.load(tmp_path / "p.npz", two_views[::-1])
    np.testing.assert_array_equal(flipped.pts_j, pm.pts_j)
    z = np.zeros((2, 2, 3))
    PairPointmap(0, 1, z, z, np.zeros((2, 2)), np.zeros((2, 2))).save(tmp_path / "q.npz")
    q = PairPointmap.load(tmp_path / "q.npz")  # other backends' maps are in the file
    assert q.T_ij is None and q.score is None and not q.metric and not q.from_depth
    (tmp_path / "bad.npz").write_bytes(b"junk")
    with pytest.raises(InputError, match="bad.npz"):
        PairPointmap.load(tmp_path / "bad.npz")
    with pytest.raises(InputError, match="bad.npz"):
        PairPointmap.indices(tmp_path / "bad.npz")


def _textureless(v: View) -> View:
    """``v`` with its image blanked (no SIFT features) and its depth kept: image matching fails, ICP need not."""
    return View(v.name, np.full_like(v.image, 0.5), v.camera, v.depth, v.c2w_gt)


def _nudge(t: np.ndarray, shift: float, deg: float) -> np.ndarray:
    a = np.radians(deg)
    r = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    out = t.copy()
    out[:3, :3] = r @ t[:3, :3]
    out[:3, 3] += shift
    return out


def _demo_pair(a: int, b: int) -> tuple[View, View, np.ndarray, np.ndarray]:
    """Frames ``a`` and ``b`` of the demo flight at the run's size, with the pose of b's camera in a's by the
    odometry and by the truth."""
    from server.config import RunConfig
    from shared.datasets import open_dataset
    from tests.procs import WAREHOUSE

    ds = open_dataset(WAREHOUSE)
    names = [f"images/{a:06d}.jpg", f"images/{b:06d}.jpg"]
    vi, vj = load_views(ds, names, RunConfig().align.max_size, progress=False)
    ia, ib = (ds.index_of(n) for n in names)
    odo = invert_pose(ds.frames[ia].c2w) @ ds.frames[ib].c2w
    return vi, vj, odo, invert_pose(ds.true_pose(ia)) @ ds.true_pose(ib)


def test_depth_backend_poses_from_the_odometry_seed_where_matching_fails():
    """A pair of the demo flight that SIFT + PnP cannot pose (frames 13 and 25, a turn): it fails without a seed
    (score 0); from the odometry's relative pose the ICP poses it closer to the truth than the odometry, and the
    file says it was seeded; a seed past ``seed_max_baseline`` is refused, not kept."""
    vi, vj, odo, truth = _demo_pair(13, 25)
    failed = get_backend("depth").infer(vi, vj, 0, 1)
    assert failed.weight == 0 and failed.T_ij is None and not failed.seeded
    pm = get_backend("depth").infer(vi, vj, 0, 1, seed=odo)
    assert pm.seeded and pm.weight > 0 and pm.metric
    err = np.linalg.norm(pm.T_ij[:3, 3] - truth[:3, 3])
    assert err < 0.01 and err < 0.5 * np.linalg.norm(odo[:3, 3] - truth[:3, 3])
    assert _rot_deg(pm.T_ij[:3, :3], truth[:3, :3]) < 0.1
    far = get_backend("depth", seed_max_baseline=0.3).infer(vi, vj, 0, 1, seed=odo)  # the pair is 0.64 m apart
    assert far.T_ij is None and not far.seeded


def test_depth_backend_starts_from_the_seed_and_matches_only_where_it_fails(two_views):
    """seed_first: a neighbouring pair of the demo flight is posed by the ICP from the odometry
    without computing a feature, as close to the truth as matching + ICP poses it; on near-planar depth the
    seeded ICP is refused and SIFT + PnP pose the pair instead (not seeded)."""
    vi, vj, odo, truth = _demo_pair(10, 11)
    first = get_backend("depth", seed_first=True)
    pm = first.infer(vi, vj, 0, 1, seed=odo)
    matched = get_backend("depth").infer(vi, vj, 0, 1, seed=odo)
    assert pm.seeded and first.seconds["features"] == 0.0 and not matched.seeded
    for p in (pm, matched):
        assert np.linalg.norm(p.T_ij[:3, 3] - truth[:3, 3]) < 0.005 and _rot_deg(p.T_ij[:3, :3], truth[:3, :3]) < 0.1
    t, _, _ = _truth(two_views)
    planar = get_backend("depth", seed_first=True).infer(two_views[0], two_views[1], 0, 1, seed=_nudge(t, 0.02, 1.0))
    assert planar.T_ij is not None and not planar.seeded and planar.weight > get_backend("depth").min_inliers


def test_depth_backend_refuses_a_seed_on_planar_depth(two_views):
    """ICP would slide along near-planar depth (this scene's, by the normals' spread), ending wherever the seed
    put it: a seeded pair there fails instead of keeping the seed as a measurement."""
    t, _, _ = _truth(two_views)
    pm = get_backend("depth").infer(two_views[0], _textureless(two_views[1]), 0, 1, seed=_nudge(t, 0.02, 1.0))
    assert pm.T_ij is None and not pm.seeded and pm.weight == 0


def test_seeded_flag_round_trips(tmp_path, two_views):
    pm = get_backend("depth").infer(two_views[0], two_views[1], 0, 1)
    pm.seeded = True
    pm.save(tmp_path / "p.npz")
    assert PairPointmap.load(tmp_path / "p.npz", two_views).seeded is True


def test_the_run_seeds_pairs_only_with_odometry_priors(tmp_path):
    """``server.pipeline.odometry_seed``: the odometry's relative pose where the run uses it as priors (the demo
    flight, ``--align.poses auto``), none with ``--align.poses none``; and the pair's cache file differs, so a
    pair that failed before seeding existed is inferred again."""
    from dataclasses import replace

    from server import pipeline
    from server.config import RunConfig
    from tests.procs import WAREHOUSE

    cfg = RunConfig(dataset=str(WAREHOUSE))
    ds = pipeline.open_run_dataset(cfg)
    a, b = "images/000013.jpg", "images/000025.jpg"
    seed = pipeline.odometry_seed(cfg, ds, a, b)
    want = invert_pose(ds.frames[ds.index_of(a)].c2w) @ ds.frames[ds.index_of(b)].c2w
    np.testing.assert_allclose(seed, want)
    plain = replace(cfg, align=replace(cfg.align, poses="none"))
    assert pipeline.odometry_seed(plain, ds, a, b) is None
    assert pipeline.pointmap_path(cfg, tmp_path, ds, a, b) != pipeline.pointmap_path(plain, tmp_path, ds, a, b)


def test_a_pairs_cache_file_follows_its_depth_files(tmp_path):
    """A depth pair's maps are rebuilt from the views' depth on load, so its cache key covers the depth files: a
    changed depth map is a new pair file, an unchanged one the same."""
    import shutil

    from server import pipeline
    from server.config import RunConfig
    from tests.procs import WAREHOUSE

    data = tmp_path / "flight"
    shutil.copytree(WAREHOUSE, data)
    cfg = RunConfig(dataset=str(data))
    ds = pipeline.open_run_dataset(cfg)
    a, b = ds.names[0], ds.names[1]
    before = pipeline.pointmap_path(cfg, tmp_path, ds, a, b)
    assert pipeline.pointmap_path(cfg, tmp_path, pipeline.open_run_dataset(cfg), a, b) == before
    depth = ds.frames[ds.index_of(b)].depth_path
    depth.write_bytes(depth.read_bytes() + b"\0")  # same image, another depth file
    assert pipeline.pointmap_path(cfg, tmp_path, pipeline.open_run_dataset(cfg), a, b) != before
