"""Constant-curvature arc geometry in the plane: poses along arcs, and arc coordinates of points.

Poses are ``(x, y, yaw)`` [m, m, rad], ``yaw`` counter-clockwise from +x; positive curvature turns left. Terrain
queries along arcs (`PointCloud.query_band`) need this, and so does the lattice above (its motion primitives are
these arcs), so it lives here, at the bottom.
"""

from __future__ import annotations

import numpy as np

_STRAIGHT = 1e-12  # |curvature| [1/m] below which `arc_coordinates` treats an arc as a straight segment


def arc_poses(poses: np.ndarray, curvatures: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses reached after driving arc length ``s`` along constant-curvature arcs.

    Parameters
    ----------
    poses : (n, 3) float
        Start poses (x [m], y [m], yaw [rad]).
    curvatures : (n,) float
        Signed curvature of each arc [1/m].
    s : (m,) or (n, m) float
        Arc lengths [m]; negative values extend the arc backwards.

    Returns
    -------
    (n, m, 3) float
        Poses along each arc.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    k = np.asarray(curvatures, dtype=np.float64).reshape(-1, 1)
    s = np.asarray(s, dtype=np.float64)
    s = np.broadcast_to(s, (poses.shape[0], s.shape[-1]))
    x0, y0, th0 = poses[:, 0:1], poses[:, 1:2], poses[:, 2:3]
    dth = k * s
    # sin(ks)/k and (1-cos(ks))/k, with their straight-line limits where k → 0.
    small = np.abs(k) < 1e-9
    safe_k = np.where(small, 1.0, k)
    a = np.where(small, s, np.sin(dth) / safe_k)
    b = np.where(small, 0.5 * k * s**2, (1.0 - np.cos(dth)) / safe_k)
    c, sn = np.cos(th0), np.sin(th0)
    x = x0 + a * c - b * sn
    y = y0 + a * sn + b * c
    yaw = th0 + dth
    return np.stack([x, y, yaw], axis=-1)


def arc_coordinates(
    xy: np.ndarray,
    poses: np.ndarray,
    curvature: np.ndarray,
    s_ref: float | np.ndarray = 0.0,
    which: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Arc coordinates of points relative to constant-curvature arcs.

    Parameters
    ----------
    xy : (k, 2) float, or a tuple of (k,) x and (k,) y
        Points [m].
    poses : (m, 3) float
        Arc pose at s = 0 (x, y, yaw).
    curvature : (m,) float
        Signed curvature [1/m].
    s_ref : float or (m,) float
        Arc length [m] the angle is measured from; results are exact for points within ±π/|k| of arc length
        around it (use the middle of the stretch of interest).
    which : (k,) int or None
        The arc of each point; None means one arc per point (m = k).

    Returns
    -------
    s : (k,) float
        Arc length [m] of the foot point (nearest point of the extended arc, i.e. of its circle).
    lateral : (k,) float
        Signed distance [m] from the circle, positive to the left of the direction of travel.
    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    k = np.broadcast_to(np.asarray(curvature, dtype=np.float64).reshape(-1), (poses.shape[0],))
    s_ref = np.broadcast_to(np.asarray(s_ref, dtype=np.float64), k.shape)
    ref = arc_poses(poses, k, s_ref[:, None])[:, 0]  # (m, 3) pose at s_ref, computed once per arc
    # Per-arc frames as separate contiguous columns, gathered per point (strided arithmetic is ~10× slower).
    cols = [np.ascontiguousarray(v) for v in (ref[:, 0], ref[:, 1], np.cos(ref[:, 2]), np.sin(ref[:, 2]), k, s_ref)]
    if which is not None:
        cols = [np.take(v, which) for v in cols]
    x0, y0, c, sn, k, s0 = cols
    px, py = (xy[0], xy[1]) if isinstance(xy, tuple) else (xy[:, 0], xy[:, 1])
    dx = px - x0
    dy = py - y0
    a = c * dx + sn * dy  # along the tangent at s_ref
    b = c * dy - sn * dx  # to the left
    # Circle of centre (0, 1/k) in this frame. Lateral offset d solves k d² − 2d − C = 0, C = k(a²+b²) − 2b;
    # the root that stays finite as k → 0 is −C / (1 + sqrt(1 + kC)), and 1 + kC = (1 − kb)² + (ka)² ≥ 0.
    cc = k * (a * a + b * b) - 2 * b
    lateral = -cc / (1 + np.sqrt(np.maximum(1 + k * cc, 0.0)))
    small = np.abs(k) < _STRAIGHT
    s_local = np.where(small, a, np.arctan2(k * a, 1 - k * b) / np.where(small, 1.0, k))
    return s0 + s_local, lateral
