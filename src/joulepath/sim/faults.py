"""Fault detection for simulated drives. A faulty sample keeps its flag and is never averaged in.

Checks, in order of precedence (the first that fires names the sample's status):

* ``diverged``: any NaN/inf in state or sensors, simulated time not strictly increasing (MuJoCo resets a
  diverged simulation), or any joint speed above `MAX_SPEED`.
* ``off_map``: a wheel centre outside the map bounds or over a no-data cell at any step (run-in included).
* ``tipover``: either axle body tilted more than `MAX_TILT` from vertical at any step.
* ``stall``: the pivot did not cross the arc's end line within the simulated time (``Protocol.time_margin``
  × nominal), or covered less than `MIN_PROGRESS` of the nominal chord.
* ``off_path``: the end pivot position is farther than `PATH_TOLERANCE` from the nominal arc end, or its
  heading differs by more than `YAW_TOLERANCE`.
"""

from __future__ import annotations

import numpy as np

from joulepath.lattice import wrap_angle
from joulepath.sim.terrain import on_map
from joulepath.terrain.heightmap import HeightMap

OK = "ok"
TIPOVER = "tipover"
STALL = "stall"
OFF_MAP = "off_map"
DIVERGED = "diverged"
OFF_PATH = "off_path"
STATUSES = (OK, TIPOVER, STALL, OFF_MAP, DIVERGED, OFF_PATH)

MAX_SPEED = 50.0
"""Joint speed [m/s or rad/s] above which the physics counts as diverged (nominal wheel speed is 2 rad/s)."""
MAX_TILT = np.deg2rad(45.0)
"""Axle-body tilt [rad] from vertical beyond which the rover has tipped over (traversable ground ≤ 25°+20°)."""
MIN_PROGRESS = 0.5
"""Fraction of the nominal chord the pivot must cover during the arc, else ``stall``."""
PATH_TOLERANCE = 0.25
"""Largest distance [m] between achieved and nominal arc end (18 % of the arc length)."""
YAW_TOLERANCE = np.deg2rad(25.0)
"""Largest heading error [rad] at the arc end."""
MAP_CHECK_STRIDE = 10
"""Check wheel positions against the map every this many steps."""


def _tilt_cos(q: np.ndarray) -> np.ndarray:
    return 1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2)


def classify(
    *,
    state: np.ndarray,
    sens: np.ndarray,
    slices: dict[str, slice],
    heightmap: HeightMap,
    start: np.ndarray,
    end: np.ndarray,
    nominal_start: np.ndarray,
    nominal_end: np.ndarray,
    completed: np.ndarray,
    valid: np.ndarray | None = None,
    until: np.ndarray | None = None,
) -> np.ndarray:
    """(b,) object array of status strings.

    Parameters
    ----------
    state : (b, steps, nstate) float
        MuJoCo full-physics states after each step (time first, then qpos, qvel, …).
    sens : (b, steps, nsensordata) float
        Sensor rows (layout `joulepath.rover.mjcf.SENSORS`).
    start, end : (b, 3) float
        Achieved pivot poses where the pivot crossed the arc's start and end lines.
    nominal_start, nominal_end : (b, 3) float
        Nominal arc start and end poses.
    completed : (b,) bool
        Whether the pivot crossed the arc's end line within the simulated time.
    valid : (b,) int, optional
        Simulated steps of each drive (rows past it repeat the last one); default all.
    until : (b,) int, optional
        Last row of the drive proper (the end-line crossing): ``off_map`` and ``tipover`` ignore later rows, when
        the rover has already finished the arc; default all rows.
    """
    b = state.shape[0]
    status = np.full(b, OK, dtype=object)

    finite = np.isfinite(state).all(axis=(1, 2)) & np.isfinite(sens).all(axis=(1, 2))
    t = state[:, :, 0]
    steps = state.shape[1]
    n_valid = np.full(b, steps) if valid is None else np.asarray(valid)
    later = np.arange(1, steps)[None, :] >= n_valid[:, None]
    monotonic = ((np.diff(t, axis=1) > 0) | later).all(axis=1)
    speed_ok = np.ones(b, dtype=bool)
    om = sens[:, :, slices["omega"]]
    with np.errstate(invalid="ignore"):
        speed_ok &= ~(np.abs(om) > MAX_SPEED).any(axis=(1, 2))
    diverged = ~(finite & monotonic & speed_ok)

    last = np.full(b, steps - 1) if until is None else np.asarray(until)
    rows = np.arange(steps)
    wp = sens[:, ::MAP_CHECK_STRIDE, slices["wheel_pos"]].reshape(b, -1, 4, 3)
    inside = on_map(heightmap, wp[..., 0], wp[..., 1]).all(axis=2)  # (b, rows checked)
    inside |= rows[None, ::MAP_CHECK_STRIDE] > last[:, None]
    off_map = ~inside.all(axis=1)

    cos_f = _tilt_cos(sens[:, :, slices["front_quat"]])
    cos_r = _tilt_cos(sens[:, :, slices["rear_quat"]])
    with np.errstate(invalid="ignore"):
        tilted = np.minimum(cos_f, cos_r) < np.cos(MAX_TILT)
    tipped = (tilted & (rows[None, :] <= last[:, None])).any(axis=1)

    chord = np.linalg.norm(nominal_end[:, :2] - nominal_start[:, :2], axis=1)
    progress = np.linalg.norm(end[:, :2] - start[:, :2], axis=1)
    stalled = ~(progress >= MIN_PROGRESS * chord) | ~np.asarray(completed, dtype=bool)

    dist = np.linalg.norm(end[:, :2] - nominal_end[:, :2], axis=1)
    dyaw = np.abs(wrap_angle(end[:, 2] - nominal_end[:, 2]))
    off_path = ~((dist <= PATH_TOLERANCE) & (dyaw <= YAW_TOLERANCE))

    for flag, name in ((off_path, OFF_PATH), (stalled, STALL), (tipped, TIPOVER), (off_map, OFF_MAP),
                       (diverged, DIVERGED)):
        status[flag] = name
    return status


def classify_rows(
    *,
    sens: np.ndarray,
    qstate: np.ndarray,
    slices: dict[str, slice],
    heightmap: HeightMap,
    cross_track: np.ndarray,
    heading_error: np.ndarray,
    overdue: bool,
) -> str:
    """Status of a stretch of one closed-loop drive (`Simulator.drive_path`): the first fault in the order above.

    Parameters
    ----------
    sens : (steps, nsensordata) float
        Sensor rows of the stretch.
    qstate : (n,) float
        The physics state at its end (qpos, qvel, act: any non-finite value is ``diverged``).
    cross_track, heading_error : (m,) float
        Distance [m] and heading error [rad] from the reference path of the rows that count (run-in on): beyond
        `PATH_TOLERANCE` or `YAW_TOLERANCE` is ``off_path``, the tracker has lost the path.
    overdue : bool
        The current edge's time is up (``Protocol.time_margin`` × nominal): ``stall``.
    """
    with np.errstate(invalid="ignore"):
        if (not np.isfinite(sens).all() or not np.isfinite(qstate).all()
                or (np.abs(sens[:, slices["omega"]]) > MAX_SPEED).any()):
            return DIVERGED
        wp = sens[::MAP_CHECK_STRIDE, slices["wheel_pos"]].reshape(-1, 4, 3)
        wp = np.concatenate([wp, sens[-1:, slices["wheel_pos"]].reshape(1, 4, 3)])
        if not on_map(heightmap, wp[..., 0], wp[..., 1]).all():
            return OFF_MAP
        cos = np.minimum(_tilt_cos(sens[:, slices["front_quat"]]), _tilt_cos(sens[:, slices["rear_quat"]]))
        if (cos < np.cos(MAX_TILT)).any():
            return TIPOVER
        if overdue:
            return STALL
        if (np.abs(cross_track) > PATH_TOLERANCE).any() or (np.abs(heading_error) > YAW_TOLERANCE).any():
            return OFF_PATH
    return OK
