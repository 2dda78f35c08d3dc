"""The lawn-mower baseline: rows across the space the simulator knows is reachable (it reads ground truth; the
explorer does not)."""

from __future__ import annotations

import numpy as np

from edge.explore.paths import BandConfig, GridGraph, nearest_free, shortcut
from edge.sim.coverage import CoverageModel


def sweep_legs(cov: CoverageModel, band: BandConfig, spacing: float, position: np.ndarray) -> list[np.ndarray]:
    """Rows ``spacing`` apart over the reachable ground-truth cells at mid-band altitude, joined by Dijkstra paths
    on the ground-truth free grid, as waypoint polylines from ``position``."""
    from scipy import ndimage

    cells = cov.reach_cells
    clear = ndimage.distance_transform_edt(cells) * cov.cell
    safe = cells & (clear > 0.3)
    nx, _ = cells.shape
    step = max(1, int(round(spacing / cov.cell)))
    z = 0.5 * (band.z_lo + band.z_hi)
    stops = []
    for r, i in enumerate(range(step // 2, nx, step)):
        js = np.nonzero(safe[i])[0]
        if len(js) == 0:
            continue
        a, b = (js[0], js[-1]) if r % 2 == 0 else (js[-1], js[0])
        stops += [(i, a), (i, b)]
    graph = GridGraph(safe, cov.cell)
    legs = []
    here = nearest_free(safe, tuple(np.floor((np.asarray(position)[:2] - cov.lo[:2]) / cov.cell).astype(int)))
    for stop in stops:
        if here is None:
            break
        _, pred = graph.dijkstra([graph.node(here)])
        cells_path = graph.path(pred[0], graph.node(here), graph.node(stop))
        if not cells_path:
            continue
        cells_path = shortcut(safe, cells_path)
        xy = cov.lo[:2] + (np.array(cells_path, float) + 0.5) * cov.cell
        legs.append(np.column_stack([xy, np.full(len(xy), z)]))
        here = stop
    return legs
