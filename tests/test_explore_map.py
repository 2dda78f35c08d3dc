"""Occupancy map, frontiers (hand-made grids), clusters, viewpoints, traversability and grid paths."""

from __future__ import annotations

import numpy as np
import pytest

from edge.explore.frontiers import cluster_frontiers, fill_holes, frontier_mask, frontier_mask_reference
from edge.explore.occupancy import FREE, OCCUPIED, UNKNOWN, MapConfig, OccupancyMap
from edge.explore.paths import BandConfig, GridGraph, segment_clear, shortcut, traversable_grid
from edge.explore.viewpoints import ViewpointConfig, best_viewpoint, known_free_at, visible_counts
from shared.camera import Camera
from shared.errors import InputError

# ------------------------------------------------------------------------------------ frontiers


def test_frontier_of_a_free_cube_is_its_shell():
    s = np.full((9, 9, 9), UNKNOWN, np.int8)
    s[2:7, 2:7, 2:7] = FREE
    m = frontier_mask(s)
    expect = np.zeros_like(m)
    expect[2:7, 2:7, 2:7] = True
    expect[3:6, 3:6, 3:6] = False  # the interior has no unknown 6-neighbour
    assert (m == expect).all()


def test_frontier_ignores_occupied_and_diagonal_unknown():
    s = np.full((3, 3, 3), FREE, np.int8)
    s[0, 0, 0] = UNKNOWN  # only diagonal to the centre
    s[2, 1, 1] = OCCUPIED
    m = frontier_mask(s)
    assert not m[1, 1, 1]
    assert m[1, 0, 0] and m[0, 1, 0] and m[0, 0, 1]
    assert m.sum() == 3


def test_frontier_matches_reference_on_random_grids():
    rng = np.random.default_rng(0)
    for _ in range(5):
        s = rng.choice(np.array([UNKNOWN, FREE, OCCUPIED], np.int8), size=(7, 6, 5), p=[0.3, 0.5, 0.2])
        assert (frontier_mask(s) == frontier_mask_reference(s)).all()


def test_fill_holes_closes_single_gaps_only():
    s = np.full((7, 7, 7), FREE, np.int8)
    s[3, 3, 3] = UNKNOWN  # a gap between rays
    s[:, :, 6] = UNKNOWN  # a real unknown layer
    f = fill_holes(s)
    assert f[3, 3, 3] == FREE
    assert (f[:, :, 6] == UNKNOWN)[1:-1, 1:-1].all()


def test_clusters_split_and_pca_normal():
    mask = np.zeros((60, 20, 20), bool)
    mask[:, 5, 2:12] = True  # a 6 m x 1 m sheet at y = 5 (normal along y)
    mask[10:14, 15, 10:14] = True  # a separate small patch
    cl = cluster_frontiers(mask, np.zeros(3), 0.1, min_size=8, block=2.0)
    sheet = [c for c in cl if np.allclose(c.points[:, 1], 0.55)]
    assert len(sheet) == 3  # 6 m cut into 2 m blocks
    assert sum(c.size for c in sheet) == 600
    for c in sheet:
        assert abs(abs(c.axes[2] @ [0, 1, 0]) - 1) < 1e-6  # least-spread axis = sheet normal
        np.testing.assert_allclose(c.mean, c.points.mean(axis=0))
    assert len(cl) == 4
    assert not cluster_frontiers(np.zeros((4, 4, 4), bool), np.zeros(3), 0.1)


# --------------------------------------------------------------------------------- occupancy


def test_depth_integration_wall_known_answer():
    """A camera 2 m in front of a wall: free voxels up to it, occupied at it, unknown behind."""
    cam = Camera(40, 30, 20.0, 20.0, 20.0, 15.0)
    omap = OccupancyMap(np.array([-1.0, -2.0, -2.0]), np.array([5.0, 2.0, 2.0]), MapConfig(voxel=0.2, stride=1))
    # camera at the origin looking along +x (OpenCV: z forward = world x, x right = -y, y down = -z)
    c2w = np.eye(4)
    c2w[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    rays = cam.pixel_rays()
    depth = np.full((30, 40), 2.1)  # z-depth of the plane x = 2.1 (inside voxel 15)
    for _ in range(3):
        omap.integrate_depth(depth, cam, c2w)
    st = omap.state()
    ix = lambda x: int(np.floor((x + 1.0) / 0.2))  # noqa: E731
    j, k = 10, 10  # the column through y = 0, z = 0
    assert all(st[ix(x), j, k] == FREE for x in (0.1, 0.5, 1.0, 1.5))
    assert st[ix(2.1), j, k] == OCCUPIED
    assert st[ix(3.0), j, k] == UNKNOWN
    assert rays.shape == (30, 40, 3)
    with pytest.raises(InputError):
        omap.integrate_depth(np.zeros((3, 3)), cam, c2w)
    before = omap.logodds.copy()
    bad = depth.copy()
    bad[0, 0] = np.nan
    omap.integrate_depth(bad, cam, c2w)  # a NaN pixel is a non-return, not a crash
    assert np.isfinite(omap.logodds).all() and not np.array_equal(before, omap.logodds)


def test_no_return_clears_to_max_range():
    cam = Camera(9, 7, 4.0, 4.0, 4.5, 3.5)  # the centre pixel (4, 3) looks along the axis
    omap = OccupancyMap(np.array([-1.0, -4.0, -4.0]), np.array([6.0, 4.0, 4.0]),
                        MapConfig(voxel=0.2, stride=1, max_range=3.0))
    c2w = np.eye(4)
    c2w[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    omap.integrate_depth(np.zeros((7, 9)), cam, c2w)
    st = omap.state()
    assert (st == OCCUPIED).sum() == 0
    assert st[tuple(omap.index(np.array([[2.5, 0.0, 0.0]]))[0])] == FREE
    assert st[tuple(omap.index(np.array([[4.0, 0.0, 0.0]]))[0])] == UNKNOWN


def _forward_cam() -> tuple[Camera, np.ndarray]:
    """A 40x30 camera at the origin looking along +x (OpenCV: z forward = world x, x right = -y, y down = -z)."""
    c2w = np.eye(4)
    c2w[:3, :3] = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    return Camera(40, 30, 20.0, 20.0, 20.0, 15.0), c2w


def test_sticky_occupied_survives_grazing_rays():
    """A voxel seen once as a surface is not erased by later rays that pass through it to a farther surface."""
    cam, c2w = _forward_cam()
    out = {}
    for sticky in (True, False):
        omap = OccupancyMap(np.array([-1.0, -2.0, -2.0]), np.array([5.0, 2.0, 2.0]),
                            MapConfig(voxel=0.2, stride=1, sticky=sticky))
        omap.integrate_depth(np.full((30, 40), 2.1), cam, c2w)  # a surface at x = 2.1 ...
        v = tuple(omap.index(np.array([[2.1, 0.0, 0.0]]))[0])
        assert omap.state()[v] == OCCUPIED
        for _ in range(3):  # ... then rays through it to x = 4.1 (as if it were a grazed box top)
            omap.integrate_depth(np.full((30, 40), 4.1), cam, c2w)
        out[sticky] = omap.state()[v]
    assert out[True] == OCCUPIED and out[False] == FREE


def test_dense_hits_map_a_thin_rod_between_sparse_rays():
    cam, c2w = _forward_cam()
    depth = np.full((30, 40), 3.05)
    depth[:, 20] = 1.5  # a rod one pixel wide, between the stride-4 rays (columns 2, 6, ..., 18, 22, ...)
    got = {}
    for hit_stride in (1, 4):
        omap = OccupancyMap(np.array([-1.0, -2.0, -2.0]), np.array([5.0, 2.0, 2.0]),
                            MapConfig(voxel=0.2, stride=4, hit_stride=hit_stride))
        omap.integrate_depth(depth, cam, c2w)
        rod = cam.backproject(depth)[15, 20] @ c2w[:3, :3].T
        got[hit_stride] = omap.state()[tuple(omap.index(rod[None])[0])]
    assert got[1] == OCCUPIED and got[4] != OCCUPIED


def test_clear_sphere_frees_only_unobserved_voxels():
    omap = OccupancyMap(np.zeros(3), np.full(3, 2.0), MapConfig(voxel=0.2))
    centre = np.array([1.0, 1.0, 1.0])
    wall = omap.index(np.array([[1.1, 1.1, 1.1]]))[0]
    omap.update(np.array([0.05, 1.1, 1.1]), omap.center(wall[None]), np.array([True]))  # a surface 0.17 m away
    omap.clear_sphere(centre, 0.5)
    st = omap.state()
    assert st[tuple(wall)] == OCCUPIED  # evidence kept: the vehicle must not creep into what it has seen
    assert st[tuple(omap.index(np.array([[0.9, 0.9, 0.9]]))[0])] == FREE  # unseen space it stands in is free
    assert st[tuple(omap.index(np.array([[1.9, 1.9, 1.9]]))[0])] == UNKNOWN  # beyond the radius


# ------------------------------------------------------------------------------ paths and grid


def test_dijkstra_around_a_wall():
    g = np.ones((20, 20), bool)
    g[10, 0:15] = False  # a wall with a gap at j >= 15
    graph = GridGraph(g, 1.0)
    src, dst = graph.node((5, 5)), graph.node((15, 5))
    d, pred = graph.dijkstra([src])
    cells = graph.path(pred[0], src, dst)
    assert cells[0] == (5, 5) and cells[-1] == (15, 5)
    assert all(g[c] for c in cells)
    assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1 for a, b in zip(cells, cells[1:], strict=False))
    length = sum(np.hypot(a[0] - b[0], a[1] - b[1]) for a, b in zip(cells, cells[1:], strict=False))
    assert d[0, dst] == pytest.approx(length)
    # known answer: (5,5) -> (9,15) is 4 diagonal + 6 straight steps, two straight steps through the gap
    # (no corner cutting past the wall's end), then (11,15) -> (15,5) mirrors the first leg
    assert d[0, dst] == pytest.approx(2 * (4 * np.sqrt(2) + 6) + 2, abs=1e-9)
    g2 = g.copy()
    g2[10, :] = False
    d2, p2 = GridGraph(g2, 1.0).dijkstra([src])
    assert np.isinf(d2[0, dst]) and GridGraph(g2, 1.0).path(p2[0], src, dst) == []
    short = shortcut(g, cells)
    assert short[0] == cells[0] and short[-1] == cells[-1] and len(short) < len(cells)
    assert all(segment_clear(g, np.array(a, float), np.array(b, float)) for a, b in zip(short, short[1:],
                                                                                          strict=False))


def test_dijkstra_matches_brute_force_on_random_grids():
    """Against a plain Bellman-Ford relaxation on the same 8-neighbour graph (no corner cutting)."""
    rng = np.random.default_rng(1)
    for _ in range(3):
        g = rng.random((9, 8)) > 0.25
        g[0, 0] = True
        graph = GridGraph(g, 0.5)
        d, _ = graph.dijkstra([0])
        ref = np.full(g.size, np.inf)
        ref[0] = 0
        m = graph.matrix.tocoo()
        for _ in range(g.size):
            for a, b, w in zip(m.row, m.col, m.data, strict=True):
                ref[b] = min(ref[b], ref[a] + w)
        np.testing.assert_allclose(d[0], ref)


def test_traversable_grid_needs_known_free_and_clearance():
    omap = OccupancyMap(np.zeros(3), np.array([4.0, 4.0, 3.0]), MapConfig(voxel=0.2))
    st = np.full(omap.shape, FREE, np.int8)
    st[10, 10, 8] = OCCUPIED  # an obstacle at (2.1, 2.1, 1.7) inside the band
    st[:, 15:, :] = UNKNOWN  # never seen
    trav = traversable_grid(st, omap, BandConfig(z_lo=1.0, z_hi=2.0, radius=0.45))
    # clearance 0.45 m = 2.25 cells: 2 cells from a blocked column is too close, 3 is fine
    assert not trav[10, 10] and not trav[10, 12] and not trav[8, 10] and trav[7, 10]
    assert not trav[5, 15] and not trav[5, 13] and trav[5, 12]  # unknown columns block like obstacles
    assert trav[3, 3]


# --------------------------------------------------------------------------------- viewpoints


def test_viewpoint_looks_at_cluster_and_occlusion_counts():
    omap = OccupancyMap(np.zeros(3), np.array([8.0, 8.0, 3.0]), MapConfig(voxel=0.2))
    st = np.full(omap.shape, FREE, np.int8)
    st[30:, :, :] = UNKNOWN  # unknown beyond x = 6
    cl = cluster_frontiers(frontier_mask(st) & (np.arange(omap.shape[1]) < 10)[None, :, None],
                           omap.lo, omap.voxel, min_size=8, block=8.0)
    c = max(cl, key=lambda q: q.size)
    cfg = ViewpointConfig()
    band = BandConfig(z_lo=1.0, z_hi=2.0)
    trav = traversable_grid(st, omap, band)
    vp = best_viewpoint(c, 0, st, omap, trav, band, cfg, np.random.default_rng(0))
    assert vp is not None and vp.utility > 0
    to = c.mean[:2] - vp.position[:2]
    assert abs(np.arctan2(to[1], to[0]) - vp.yaw) < 1e-9
    # an occupied wall between a candidate and the targets hides them
    cand = np.array([[3.0, 1.0, 1.5]])
    tgt = c.points[:20]
    yaw = np.array([np.arctan2(tgt[:, 1].mean() - 1.0, tgt[:, 0].mean() - 3.0)])
    n_open = visible_counts(cand, yaw, tgt, st, omap, cfg)[0]
    st2 = st.copy()
    st2[22, :, :] = OCCUPIED
    n_blocked = visible_counts(cand, yaw, tgt, st2, omap, cfg)[0]
    assert n_open > 0 and n_blocked == 0


def test_viewpoints_only_in_voxels_seen_free():
    """A traversable column may hold unseen voxels low in the band: no viewpoint is placed in them."""
    omap = OccupancyMap(np.zeros(3), np.array([8.0, 8.0, 3.0]), MapConfig(voxel=0.2))
    st = np.full(omap.shape, FREE, np.int8)
    st[30:, :, :] = UNKNOWN
    st[:, :, 4:7] = UNKNOWN  # z 0.8-1.4 never seen anywhere (still >= 60 % of the band known: traversable)
    band = BandConfig(z_lo=1.0, z_hi=2.5)
    trav = traversable_grid(st, omap, band)
    assert trav[10, 10]
    cand = np.array([[2.1, 2.1, 1.0], [2.1, 2.1, 2.0]])
    np.testing.assert_array_equal(known_free_at(cand, st == FREE, omap), [False, True])
    cl = cluster_frontiers(frontier_mask(st) & (np.arange(omap.shape[0]) >= 28)[:, None, None],
                           omap.lo, omap.voxel, min_size=8, block=8.0)
    c = max(cl, key=lambda q: q.size)
    for seed in range(6):  # without the check, seeds 2-5 pick the 1.0 m layer
        vp = best_viewpoint(c, 0, st, omap, trav, band, ViewpointConfig(), np.random.default_rng(seed), st == FREE)
        assert vp is not None and vp.position[2] > 1.5  # never at the 1.0 m layer, which nobody has seen
