"""A uniform cubic B-spline trajectory in (x, y, z, yaw) within the velocity and yaw-rate limits.

Control points are spaced one knot interval ``dt`` apart in time. A uniform B-spline's derivative is again a
B-spline whose control points are ``(Q[i+1] - Q[i]) / dt`` and it stays inside their convex hull, so the
speed never exceeds ``max |Q[i+1] - Q[i]| / dt`` and the yaw rate never exceeds ``max |dyaw| / dt``. Control
points are therefore laid along the path with steps of at most ``v_max * dt`` (speed ramped by ``a_max``)
while yaw moves towards its goal by at most ``yaw_max * dt`` per step; the spline starts exactly at the given
position and velocity (``Q0 = p - v dt``, ``Q1 = p``, ``Q2 = p + v dt``) and ends at rest at the goal.
"""

from __future__ import annotations

import numpy as np

from edge.explore.config import TrajectoryLimits
from shared.errors import InputError

_M = np.array([[1, 4, 1, 0], [-3, 0, 3, 0], [3, -6, 3, 0], [-1, 3, -3, 1]], dtype=np.float64) / 6.0


class BSpline:
    """Uniform cubic B-spline over control points ``Q`` (N, D) with knot interval ``dt``; t in [0, duration]."""

    def __init__(self, control: np.ndarray, dt: float):
        q = np.asarray(control, dtype=np.float64)
        if q.ndim != 2 or len(q) < 4:
            raise InputError(f"B-spline needs at least 4 control points, got shape {q.shape}")
        if not np.all(np.isfinite(q)) or dt <= 0:
            raise InputError("B-spline control points must be finite and dt positive")
        self.control = q
        self.dt = float(dt)

    @property
    def duration(self) -> float:
        return (len(self.control) - 3) * self.dt

    def _seg(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration)
        i = np.minimum((t / self.dt).astype(np.int64), len(self.control) - 4)
        return i, t / self.dt - i

    def evaluate(self, t: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        """Position (0), velocity (1) or acceleration (2) at times ``t``; shape (len(t), D) or (D,)."""
        scalar = np.ndim(t) == 0
        i, s = self._seg(np.atleast_1d(t))
        if derivative == 0:
            basis = np.stack([np.ones_like(s), s, s * s, s ** 3], 1)
        elif derivative == 1:
            basis = np.stack([np.zeros_like(s), np.ones_like(s), 2 * s, 3 * s * s], 1) / self.dt
        elif derivative == 2:
            basis = np.stack([np.zeros_like(s), np.zeros_like(s), 2 * np.ones_like(s), 6 * s], 1) / self.dt ** 2
        else:
            raise InputError(f"derivative {derivative} not supported")
        w = basis @ _M  # (n, 4)
        idx = i[:, None] + np.arange(4)[None]
        out = np.einsum("nk,nkd->nd", w, self.control[idx])
        return out[0] if scalar else out


def plan_trajectory(waypoints: np.ndarray, yaw_start: float, yaw_goal: float, limits: TrajectoryLimits,
                    v_start: np.ndarray | None = None) -> BSpline:
    """B-spline in (x, y, z, yaw) along the polyline ``waypoints`` (M, 3) from rest (or ``v_start``) to rest."""
    wp = np.asarray(waypoints, dtype=np.float64)
    if wp.ndim != 2 or wp.shape[1] != 3 or len(wp) < 1 or not np.all(np.isfinite(wp)):
        raise InputError(f"waypoints must be a finite (M, 3) array, got shape {wp.shape}")
    dt = limits.dt
    vmax = limits.v_max * limits.margin
    ymax = limits.yaw_max * limits.margin
    v0 = np.zeros(3) if v_start is None else np.asarray(v_start, dtype=np.float64)
    sp0 = float(np.linalg.norm(v0))
    if sp0 > vmax:
        v0 = v0 * (vmax / sp0)
        sp0 = vmax
    seg = np.diff(wp, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    keep = seg_len > 1e-9
    wp = np.vstack([wp[:1], wp[1:][keep]])
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
    total = float(cum[-1])
    if sp0 > 0 and total > 1e-6:  # a replan in motion keeps its velocity only when it points along the path
        d0 = (wp[1] - wp[0]) / max(cum[1], 1e-12)
        if float(v0 @ d0) < 0.85 * sp0:
            v0, sp0 = np.zeros(3), 0.0
    # speed limit at each waypoint: full speed straight on, slower through sharp turns, 0 at the end
    vlim = np.full(len(wp), vmax)
    if len(wp) > 2:
        a_in = np.diff(wp, axis=0)[:-1]
        a_out = np.diff(wp, axis=0)[1:]
        cos = np.sum(a_in * a_out, 1) / np.maximum(np.linalg.norm(a_in, axis=1) * np.linalg.norm(a_out, axis=1),
                                                   1e-12)
        vlim[1:-1] = vmax * np.maximum(0.25, (1 + cos) / 2)
    vlim[-1] = 0.0
    yaw_goal_u = yaw_start + float((yaw_goal - yaw_start + np.pi) % (2 * np.pi) - np.pi)

    def at(s: float) -> np.ndarray:
        if len(wp) == 1:
            return wp[0].copy()
        k = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(wp) - 2))
        f = (s - cum[k]) / max(cum[k + 1] - cum[k], 1e-12)
        return wp[k] + np.clip(f, 0.0, 1.0) * (wp[k + 1] - wp[k])

    p0 = wp[0]
    # Q1 = p0, Q0 = p0 - v0 dt, Q2 = p0 + v0 dt: start exactly at p0 with velocity v0; arc length starts at
    # the projection of v0 dt on the path (a small offset for a replan in motion).
    s = min(total, sp0 * dt)
    pts = [p0 - v0 * dt, p0.copy(), p0 + v0 * dt]
    yaws = [yaw_start, yaw_start, yaw_start]
    speed = sp0
    amax = limits.a_max * limits.margin
    while True:
        remaining = total - s
        y = yaws[-1]
        dy = yaw_goal_u - y
        if remaining <= 1e-6 and abs(dy) <= 1e-6:
            break
        ahead = cum > s + 1e-9
        gap = np.maximum(cum[ahead] - s - speed * dt, 0.0)
        brake = float(np.min(np.sqrt(vlim[ahead] ** 2 + 2 * amax * gap))) if ahead.any() else 0.0
        speed = min(vmax, speed + amax * dt, max(brake, amax * dt), remaining / dt)
        s = min(total, s + speed * dt)
        pts.append(at(s))
        yaws.append(y + float(np.clip(dy, -ymax * dt, ymax * dt)))
        if len(pts) > 100000:
            raise InputError("trajectory too long to plan")
    # Q2 (the start-velocity point) must not run past the end of a very short path
    end = pts[-1].copy()
    pts += [end, end]
    yaws += [yaws[-1], yaws[-1]]
    q = np.hstack([np.array(pts), np.array(yaws)[:, None]])
    return BSpline(q, dt)
