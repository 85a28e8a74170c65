"""Recorded drives to datasets: a ROS bag of a robot's drive → the Parquet samples `collect` writes.

A drive log holds the pivot's odometry (``nav_msgs/msg/Odometry``), the wheel motors' telemetry
(``sensor_msgs/msg/JointState`` velocity [rad/s] and effort [N·m] at the wheel, or a ``sensor_msgs/msg/BatteryState``
voltage × current) and the terrain (``sensor_msgs/msg/PointCloud2``: one map cloud or per-scan clouds, all in the
odometry frame). `ingest` cuts the drive into lattice-length segments, each matched to the nearest primitive, and
meters each segment's motors as the simulator does (paper eq. 3, `joulepath.sim.energy.motor_power`), writing
``source: "log"`` datasets that training and evaluation read unchanged.

Cutting mirrors the simulator's own: a segment starts at an odometry sample (the first one moving at
``min_speed`` or faster, then where the previous one ended); its primitive is the one whose end pose, driven from
the segment's start pose, lies nearest the pose after one arc length of travel; it ends at the first sample past
that primitive's end line (`joulepath.sim.simulator.arc_progress` ≥ length). Telemetry samples are held until the
next one (zero-order hold) and their energy is split at the segment boundaries.

`record_drive` and `write_drive_bag` make such a log from the simulator (`Simulator.drive_path`'s metered
windows, at the physics rate or decimated), which is how the ingest is checked against the simulator's meter.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.dataset import DEFAULT_SHARD_SIZE, file_sha256, shard_path, shard_table, write_manifest
from joulepath.dataset.shards import plan_shards, write_shard
from joulepath.errors import DatasetError, JoulepathError
from joulepath.lattice import Lattice, wrap_angle
from joulepath.rover import RoverSpec, default_spec
from joulepath.rover.mjcf import WHEELS
from joulepath.sim.energy import motor_power
from joulepath.sim.faults import OFF_PATH, OK, PATH_TOLERANCE
from joulepath.sim.simulator import PathDriveResult, Simulator, arc_progress
from joulepath.terrain.formats.rosbag import (
    POINTCLOUD2,
    header,
    open_bag,
    pick_topic,
    pointcloud2,
    read_bag_cloud,
    topics,
)

ODOMETRY = "nav_msgs/msg/Odometry"
JOINT_STATE = "sensor_msgs/msg/JointState"
BATTERY_STATE = "sensor_msgs/msg/BatteryState"
PATH = "nav_msgs/msg/Path"
MIN_SPEED = 0.05
"""Speed [m/s] the robot must reach before the first segment starts (standing still is not a primitive)."""
WHEEL_JOINTS = tuple(f"wheel_{w}" for w in WHEELS)
"""Joint names `write_drive_bag` writes and `ingest` looks for first (the MJCF's)."""


class IngestError(JoulepathError):
    """A drive log lacks what ingesting needs (topics, wheel joints, motion) or holds inconsistent data."""


@dataclass(frozen=True)
class DriveLog:
    """A drive sampled at times ``t`` (n,) [s].

    Attributes
    ----------
    t : (n,) float
        Sample times [s], increasing.
    poses : (n, 3) float
        Pivot pose x [m], y [m], yaw [rad] (odometry).
    z : (n,) float
        Pivot height [m].
    omega, tau : (n, w) float
        Wheel speeds [rad/s] and wheel-side torques [N·m] of the ``w`` wheel motors.
    """

    t: np.ndarray
    poses: np.ndarray
    z: np.ndarray
    omega: np.ndarray
    tau: np.ndarray


# ================================================================================ simulator → bag
def record_drive(sim: Simulator, poses: np.ndarray, primitives: np.ndarray) -> tuple[DriveLog, PathDriveResult]:
    """Drive a lattice path with `Simulator.drive_path` and keep every physics step of its metered stretch (from
    crossing edge 0's start line to crossing the last end line reached).

    Parameters
    ----------
    sim : Simulator
    poses : (k, 3) float
        Nominal start pose of each edge (edge j+1 starts where edge j ends).
    primitives : (k,) int

    Returns
    -------
    log : DriveLog
        One sample per physics step, ``t`` from 0 in steps of ``sim.timestep``; the last sample is the first one
        past the last end line.
    result : PathDriveResult
        The simulator's own meter of the same drive (``wheel_consumed``, ``wheel_recovered`` per edge).
    """
    chunks: list[np.ndarray] = []
    result = sim.drive_path(poses, primitives, record=chunks)
    sens = np.concatenate(chunks)
    ss = sim._sens
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    k = sim.lattice.curvature(np.asarray(primitives).reshape(-1)[:1])
    with np.errstate(invalid="ignore"):
        s = arc_progress(poses[:1], k, sens[None, :, ss["pivot"]][..., :2])[0]
    s[: sim._n_settle] = -np.inf
    t0 = int(np.argmax(s >= 0.0))
    t_end = min(t0 + int(round(result.duration_s / sim.timestep)), len(sens) - 1)
    rows = sens[t0:t_end + 1]
    log = DriveLog(np.arange(len(rows)) * sim.timestep, sim._pose_at(rows), rows[:, ss["pivot"]][:, 2],
                   rows[:, ss["omega"]], rows[:, ss["tau"]])
    return log, result


def write_drive_bag(log: DriveLog, path: str | Path, *, cloud: np.ndarray | None = None,
                    plan: np.ndarray | None = None, frame_id: str = "odom", every: int = 1, storage: str = "mcap",
                    t0: float = 1.0) -> Path:
    """Write ``log`` as a ROS 2 bag directory: ``/odom`` (Odometry), ``/joint_states`` (JointState of
    `WHEEL_JOINTS`: velocity, effort), with ``cloud`` (m, 3) [m] one ``/map_cloud`` PointCloud2 (float32), and
    with ``plan`` (p+1, 3) the followed lattice poses as one ``/plan`` ``nav_msgs/msg/Path``.

    ``every`` keeps every ``every``-th sample of both streams (a lower telemetry rate), and the last; stamps are
    ``t0 + t`` [s].
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    if every < 1:
        raise ValueError(f"every must be ≥ 1, got {every}")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    path = Path(path)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    stamps = np.round((t0 + log.t) * 1e9).astype(np.int64)
    with Writer(path, version=9, storage_plugin=plugin) as w:
        if cloud is not None:
            c = w.add_connection("/map_cloud", POINTCLOUD2, typestore=ts)
            w.write(c, int(stamps[0]) if len(stamps) else 0,
                    ts.serialize_cdr(pointcloud2(cloud, frame_id, int(stamps[0]) if len(stamps) else 0,
                                                 typestore=ts), POINTCLOUD2))
        if plan is not None:
            cp = w.add_connection("/plan", PATH, typestore=ts)
            ns0 = int(stamps[0]) if len(stamps) else 0
            stamped = [T["geometry_msgs/msg/PoseStamped"](header=header(frame_id, ns0, ts), pose=_pose(T, p, 0.0))
                       for p in np.asarray(plan, dtype=np.float64).reshape(-1, 3)]
            w.write(cp, ns0, ts.serialize_cdr(T[PATH](header=header(frame_id, ns0, ts), poses=stamped), PATH))
        co = w.add_connection("/odom", ODOMETRY, typestore=ts)
        cj = w.add_connection("/joint_states", JOINT_STATE, typestore=ts)
        cov = np.zeros(36)
        keep = np.unique(np.r_[np.arange(0, len(stamps), every), len(stamps) - 1]) if len(stamps) else []
        for i in keep:
            ns = int(stamps[i])
            pose = _pose(T, log.poses[i], float(log.z[i]))
            zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
            odom = T[ODOMETRY](header=header(frame_id, ns, ts), child_frame_id="base_link",
                               pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                               twist=T["geometry_msgs/msg/TwistWithCovariance"](
                                   twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=cov))
            w.write(co, ns, ts.serialize_cdr(odom, ODOMETRY))
            js = T[JOINT_STATE](header=header("", ns, ts), name=list(WHEEL_JOINTS),
                                position=np.zeros(len(WHEEL_JOINTS)), velocity=np.asarray(log.omega[i], float),
                                effort=np.asarray(log.tau[i], float))
            w.write(cj, ns, ts.serialize_cdr(js, JOINT_STATE))
    return path


def _pose(T: Any, pose: np.ndarray, z: float) -> Any:
    """A ``geometry_msgs/msg/Pose`` at (x, y, yaw) ``pose`` and height ``z`` [m]."""
    yaw = float(pose[2])
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(pose[0]), y=float(pose[1]), z=float(z)),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(yaw / 2), w=np.cos(yaw / 2)))


# ================================================================================ bag → dataset
@dataclass(frozen=True)
class Segments:
    """Lattice-length pieces of a drive.

    Attributes
    ----------
    start, end : (s,) int
        Odometry sample index where each segment starts and the first one past its end line.
    t_start, t_end : (s,) float
        When each segment starts and ends [s]: the end line's crossing, interpolated between odometry samples (the
        next segment starts there).
    poses : (s, 3) float
        Start pose of each segment's arc: the lattice pose the drive is following (the previous arc's nominal end)
        while the drive stays within `ANCHOR_TOLERANCE` of it, else the achieved pose — as `collect` records the
        nominal start pose of each sample.
    end_poses : (s, 3) float
        Achieved pose at the end line.
    primitives : (s,) int
        The nearest primitive of each.
    status : (s,) object
        ``"ok"``, or ``"off_path"`` where the achieved end lies farther than `PATH_TOLERANCE` from the primitive's.
    """

    start: np.ndarray
    end: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray
    poses: np.ndarray
    end_poses: np.ndarray
    primitives: np.ndarray
    status: np.ndarray

    def __len__(self) -> int:
        return len(self.start)


ANCHOR_TOLERANCE = 0.1
"""Distance [m] from the nominal arc end within which the next segment starts from that nominal pose (a drive
following a lattice path is cut on its lattice poses) rather than re-anchoring on the achieved pose."""


def cut_segments(t: np.ndarray, poses: np.ndarray, lattice: Lattice | None = None, *,
                 min_speed: float = MIN_SPEED, plan: np.ndarray | None = None) -> Segments:
    """Cut a drive (odometry ``t`` (n,) [s], ``poses`` (n, 3)) into lattice-length segments.

    Without ``plan`` (a free drive): the first segment starts at the first sample moving at ``min_speed`` or
    faster, each next one where the previous crossed its end line, from the anchor described in `Segments.poses`.
    With ``plan`` (p+1, 3), the lattice poses of the path the robot followed (edge ends, start first): segment j
    runs from crossing the start line through ``plan[j]`` to crossing the end line of the primitive that takes
    ``plan[j]`` nearest to ``plan[j+1]`` — the simulator's own cut. A last piece that never crosses its end line
    is dropped.
    """
    lattice = lattice or Lattice()
    t = np.asarray(t, dtype=np.float64)
    xy = poses[:, :2]
    step = np.r_[0.0, np.hypot(*np.diff(xy, axis=0).T)]
    travel = np.cumsum(step)
    out: dict[str, list] = {k: [] for k in ("start", "end", "t_start", "t_end", "poses", "end_poses", "primitives",
                                            "status")}
    ks = lattice.curvatures

    def crossing(anchor: np.ndarray, k: float, a: int, line: float) -> tuple[int, float] | None:
        """First sample index ≥ a + 1 at or past arc length ``line`` from ``anchor``, and the interpolated time."""
        with np.errstate(invalid="ignore"):
            s = arc_progress(anchor[None], np.array([k]), xy[None, a:])[0]
        hit = np.flatnonzero(s[1:] >= line)
        if not len(hit):
            return None
        b = a + 1 + int(hit[0])
        s0, s1 = s[b - 1 - a], s[b - a]
        frac = float(np.clip((line - s0) / (s1 - s0), 0.0, 1.0)) if s1 > s0 else 1.0
        return b, float(t[b - 1] + frac * (t[b] - t[b - 1]))

    if plan is not None:
        plan = np.asarray(plan, dtype=np.float64).reshape(-1, 3)
        first = crossing(plan[0], 0.0, 0, 0.0) if len(plan) > 1 else None
        if first is None:
            a, t_a = len(t), 0.0
        else:
            a, t_a = first[0] - 1, first[1]
    else:
        speed = step[1:] / np.maximum(np.diff(t), 1e-12)
        moving = np.flatnonzero(speed >= min_speed)
        a = int(moving[0]) if len(moving) else len(t)
        t_a = t[a] if a < len(t) else 0.0
    anchor = plan[0].copy() if plan is not None and len(plan) > 1 else (poses[a].copy() if a < len(t) else None)
    j = 0
    while a < len(t) - 1 and (plan is None or j < len(plan) - 1):
        ends = lattice.end_poses(np.repeat(anchor[None], lattice.n, axis=0), np.arange(lattice.n))
        if plan is not None:
            target = plan[j + 1]
        else:
            b_len = int(np.searchsorted(travel, travel[a] + lattice.length))
            if b_len >= len(t):
                break
            target = poses[b_len]
        miss = np.hypot(*(ends[:, :2] - target[:2]).T) + 0.5 * np.abs(wrap_angle(ends[:, 2] - target[2]))
        prim = int(np.argmin(miss))
        cut = crossing(anchor, ks[prim], a, lattice.length)
        if cut is None:
            break
        b, t_b = cut
        miss_end = float(np.hypot(*(ends[prim, :2] - xy[b])))
        out["start"].append(a)
        out["end"].append(b)
        out["t_start"].append(t_a)
        out["t_end"].append(t_b)
        out["poses"].append(anchor)
        out["end_poses"].append(poses[b])
        out["primitives"].append(prim)
        out["status"].append(OFF_PATH if miss_end > PATH_TOLERANCE else OK)
        j += 1
        if plan is not None:
            anchor = plan[j].copy() if j < len(plan) else anchor
        else:
            anchor = ends[prim].copy() if miss_end <= ANCHOR_TOLERANCE else poses[b].copy()
        a, t_a = b - 1, t_b  # the sample before the crossing starts the next segment's search
    return Segments(np.array(out["start"], dtype=np.int64), np.array(out["end"], dtype=np.int64),
                    np.array(out["t_start"], dtype=np.float64), np.array(out["t_end"], dtype=np.float64),
                    np.array(out["poses"]).reshape(-1, 3), np.array(out["end_poses"]).reshape(-1, 3),
                    np.array(out["primitives"], dtype=np.int64), np.array(out["status"], dtype=object))


def held_energy(t: np.ndarray, power: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Consumed and recovered energy [J] between consecutive times ``edges`` (s+1,) [s].

    ``power`` (n, w) [W] of ``w`` motors sampled at ``t`` (n,) [s] is held from each sample to the next (the last
    one for the median interval); per motor and sample, positive energy counts as consumed, negative as recovered
    (as `joulepath.sim.energy.meter` does). Returns two (s,) arrays.
    """
    t = np.asarray(t, dtype=np.float64)
    dt_last = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    t_end = np.r_[t[1:], t[-1] + dt_last]
    pos = np.where(power > 0.0, power, 0.0).sum(axis=1)
    neg = -np.where(power < 0.0, power, 0.0).sum(axis=1)
    # cumulative energy at each sample start, so E(τ) for any τ follows by linear interpolation within a sample
    knots = np.r_[t, t_end[-1:]]
    cum_c = np.r_[0.0, np.cumsum(pos * (t_end - t))]
    cum_r = np.r_[0.0, np.cumsum(neg * (t_end - t))]
    ec = np.diff(np.interp(edges, knots, cum_c))
    er = np.diff(np.interp(edges, knots, cum_r))
    return ec, er


def _stamp(msg: Any, fallback: int) -> float:
    st = msg.header.stamp
    ns = int(st.sec) * 1_000_000_000 + int(st.nanosec)
    return (ns if ns else fallback) * 1e-9


@dataclass(frozen=True)
class DriveData:
    """What `read_drive` takes from a drive bag.

    Attributes
    ----------
    t_odom : (n,) float
        Odometry stamps [s].
    poses : (n, 3) float
        x, y [m], yaw [rad] from ``pose.pose``.
    t_power : (m,) float
        Telemetry stamps [s].
    power : (m, w) float
        Electrical power [W] of each wheel motor (`motor_power` of velocity × effort), or of the battery
        (−voltage × current, ROS's current being negative while discharging) as one column.
    frame_id : str
        The odometry's frame.
    plan : (p+1, 3) float or None
        Poses of the ``nav_msgs/msg/Path`` the robot followed (its last message), None when the bag has none.
    topics : dict
        Role (``odometry``, ``telemetry``, ``plan``) → topic used.
    """

    t_odom: np.ndarray
    poses: np.ndarray
    t_power: np.ndarray
    power: np.ndarray
    frame_id: str
    plan: np.ndarray | None
    topics: dict[str, str]


def _yaw(q: Any) -> float:
    return float(np.arctan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z)))


def read_drive(path: str | Path, *, odom_topic: str | None = None, joint_topic: str | None = None,
               battery_topic: str | None = None, plan_topic: str | None = None,
               wheels: Sequence[str] | None = None, spec: RoverSpec | None = None) -> DriveData:
    """The odometry, motor power and followed plan of a drive bag (topics as in docs/ros.md; each defaults to the
    bag's only topic of its type; wheel telemetry is preferred to a battery when both are there).

    Raises
    ------
    TerrainFileError
        A named topic is missing or of another type, or a type is missing or ambiguous.
    IngestError
        Fewer than two odometry or telemetry messages, or no wheel joints in the joint states.
    """
    path = Path(path)
    spec = spec or default_spec()
    with open_bag(path) as reader:
        found = topics(reader)
        odom = pick_topic(path, found, ODOMETRY, odom_topic, "odometry")
        use_battery = battery_topic is not None or (
            joint_topic is None and not any(m == JOINT_STATE for m in found.values()))
        tele = (pick_topic(path, found, BATTERY_STATE, battery_topic, "battery telemetry") if use_battery
                else pick_topic(path, found, JOINT_STATE, joint_topic, "wheel telemetry"))
        has_plan = plan_topic is not None or sum(m == PATH for m in found.values()) == 1
        plan_name = pick_topic(path, found, PATH, plan_topic, "plan") if has_plan else None
        conns = [c for c in reader.connections if c.topic in (odom, tele, plan_name)]
        t_o, p_o, t_p, p_p = [], [], [], []
        names: list[str] | None = None
        frame = ""
        plan = None
        for conn, stamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == odom:
                frame = frame or msg.header.frame_id
                t_o.append(_stamp(msg, stamp))
                p_o.append((msg.pose.pose.position.x, msg.pose.pose.position.y, _yaw(msg.pose.pose.orientation)))
            elif conn.topic == plan_name:
                plan = np.array([(p.pose.position.x, p.pose.position.y, _yaw(p.pose.orientation))
                                 for p in msg.poses]).reshape(-1, 3)
            elif use_battery:
                t_p.append(_stamp(msg, stamp))
                p_p.append([-float(msg.voltage) * float(msg.current)])
            else:
                if names is None:
                    names = _wheel_joints(path, list(msg.name), wheels)
                idx = [list(msg.name).index(n) if n in msg.name else -1 for n in names]
                vel, eff = np.asarray(msg.velocity, float), np.asarray(msg.effort, float)
                if min(idx) < 0 or max(idx) >= min(len(vel), len(eff)):
                    continue  # a message without all wheel joints' velocity and effort
                t_p.append(_stamp(msg, stamp))
                p_p.append(motor_power(vel[idx], eff[idx], spec))
    if len(t_o) < 2:
        raise IngestError(f"{path}: topic {odom!r} holds {len(t_o)} odometry messages, need a drive")
    if len(t_p) < 2:
        raise IngestError(f"{path}: topic {tele!r} holds {len(t_p)} usable telemetry messages, need a drive")
    to, po = np.asarray(t_o), np.asarray(p_o)
    tp, pp = np.asarray(t_p), np.asarray(p_p, dtype=np.float64)
    oo, op = np.argsort(to, kind="stable"), np.argsort(tp, kind="stable")
    used = {"odometry": odom, "telemetry": tele} | ({"plan": plan_name} if plan_name else {})
    return DriveData(to[oo], po[oo], tp[op], pp[op], frame, plan, used)


def _wheel_joints(path: Path, names: list[str], wheels: Sequence[str] | None) -> list[str]:
    if wheels:
        missing = [w for w in wheels if w not in names]
        if missing:
            raise IngestError(f"{path}: joint states lack wheel joint(s) {', '.join(missing)} (have: "
                              f"{', '.join(names)})")
        return list(wheels)
    if all(w in names for w in WHEEL_JOINTS):
        return list(WHEEL_JOINTS)
    found = [n for n in names if "wheel" in n.lower()]
    if not found:
        raise IngestError(f"{path}: no joint named like a wheel in the joint states ({', '.join(names)}); "
                          "name them with --wheels")
    return found


@dataclass(frozen=True)
class IngestSummary:
    """What `ingest` wrote: ``out``, ``n_segments``, ``status_counts``, the topics used and the terrain copy."""

    out: Path
    n_segments: int
    status_counts: dict[str, int]
    terrain: str
    cloud_topic: str
    n_points: int
    energy_consumed: np.ndarray
    energy_recovered: np.ndarray


def ingest(bag: str | Path, out: str | Path, *, cloud_topic: str | None = None, odom_topic: str | None = None,
           joint_topic: str | None = None, battery_topic: str | None = None, plan_topic: str | None = None,
           wheels: Sequence[str] | None = None, min_speed: float = MIN_SPEED, shard_size: int = DEFAULT_SHARD_SIZE,
           lattice: Lattice | None = None, spec: RoverSpec | None = None) -> IngestSummary:
    """Turn a recorded drive into a dataset in ``out`` (absent or empty): segments as samples (schema
    `joulepath.dataset.SCHEMA`), the merged cloud as the terrain copy (``<bag name>.npz``), ``source: "log"``.

    Raises
    ------
    TerrainFileError
        The bag is missing, corrupt, or lacks a usable PointCloud2 topic.
    IngestError
        No odometry or telemetry, no wheel joints, no complete segment.
    DatasetError
        ``out`` exists and is not empty.
    """
    from joulepath.terrain import io

    bag, out = Path(bag), Path(out)
    lattice = lattice or Lattice()
    spec = spec or default_spec()
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise DatasetError(f"--out {out} exists and is not an empty directory")
    clouds = read_bag_cloud(bag, cloud_topic)
    drive = read_drive(bag, odom_topic=odom_topic, joint_topic=joint_topic, battery_topic=battery_topic,
                       plan_topic=plan_topic, wheels=wheels, spec=spec)
    if drive.frame_id and clouds.frame_id != drive.frame_id:
        raise IngestError(f"{bag}: the clouds lie in frame {clouds.frame_id!r}, the odometry in {drive.frame_id!r}; "
                          "ingest needs clouds in the odometry frame (transform them first)")
    t_o, poses, t_p, power = drive.t_odom, drive.poses, drive.t_power, drive.power
    seg = cut_segments(t_o, poses, lattice, min_speed=min_speed, plan=drive.plan)
    if len(seg) == 0:
        raise IngestError(f"{bag}: the drive holds no complete {lattice.length:g} m segment")
    ec, er = held_energy(t_p, power, np.r_[seg.t_start, seg.t_end[-1]])
    duration = seg.t_end - seg.t_start
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))]
    speed = (arc[seg.end] - arc[seg.start]) / np.maximum(duration, 1e-12)
    out.mkdir(parents=True, exist_ok=True)
    name = f"{bag.name if bag.is_dir() else bag.stem}.npz"
    terrain_file = io.write(clouds.cloud, out / name)
    n = len(seg)
    ranges = plan_shards(n, shard_size)
    for k, (lo, hi) in enumerate(ranges):
        table = shard_table(k, np.arange(lo, hi), seg.poses[lo:hi], seg.primitives[lo:hi], ec[lo:hi], er[lo:hi],
                            list(seg.status[lo:hi]), seg.end_poses[lo:hi], terrain=name, seed=0,
                            curvature=lattice.curvature(seg.primitives[lo:hi]), speed=0.0)
        i = table.schema.get_field_index("speed")  # measured mean speed, where collect records the commanded one
        table = table.set_column(i, table.schema.field(i), _f64(speed[lo:hi]))
        write_shard(table, shard_path(out, k))
    config = {
        "source": "log",
        "terrain": name,
        "terrain_sha256": file_sha256(terrain_file),
        "resolution": None,
        "n_trajectories": n,
        "seed": 0,
        "shard_size": int(shard_size),
        "spec_name": spec.name,
        "spec_hash": spec.hash,
        "lattice": {"length": lattice.length, "max_curvature": lattice.max_curvature, "n": lattice.n},
    }
    counts = {s: int(np.sum(seg.status == s)) for s in (OK, OFF_PATH)}
    write_manifest(out, config, complete=True, log={
        "bag": str(bag), "cloud_topic": clouds.topic, "frame_id": clouds.frame_id, "points": len(clouds.cloud),
        "dropped_points": clouds.n_dropped, "odometry_samples": int(len(t_o)), "telemetry_samples": int(len(t_p)),
        "topics": drive.topics, "telemetry": "battery" if power.shape[1] == 1 else "joint_states",
        "cut_on": "plan" if drive.plan is not None else "free drive", "min_speed": float(min_speed),
        "duration_s": float(np.sum(duration)),
    })
    return IngestSummary(out, n, counts, name, clouds.topic, len(clouds.cloud), ec, er)


def _f64(values: np.ndarray) -> Any:
    import pyarrow as pa

    return pa.array(np.asarray(values, dtype=np.float64), pa.float64())
