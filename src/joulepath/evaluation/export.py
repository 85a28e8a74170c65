"""Plans out to robot stacks and maps: a ROS 2 bag of ``nav_msgs/msg/Path`` and GeoJSON LineStrings.

`path_samples` places poses along each planned arc (every ``spacing`` m, not only at edge ends), so a path
follower sees the curvature the plan was costed on. `write_ros_paths` writes one ``nav_msgs/msg/Path`` per found
plan on ``/joulepath/<model>/path`` (yaw as a z-axis quaternion, ``header.frame_id`` the terrain's frame).
`geojson_paths` writes one LineString per plan and one per edge with the edge's energies as properties, in WGS-84
longitude/latitude (RFC 7946) reprojected with pyproj from the terrain's CRS, in the native CRS on request, or —
for a local frame without a CRS (a ROS map, a procedural terrain) — in metres of that frame, saying so in the
``crs`` member.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from joulepath.errors import JoulepathError
from joulepath.lattice import Lattice, wrap_angle
from joulepath.planning.result import PlanResult
from joulepath.terrain.heightmap import HeightMap

PATH_SPACING = 0.1
"""Default arc-length spacing [m] of exported poses (1.375 m arcs → 14 intervals per edge)."""
WGS84 = "EPSG:4326"
CRS84 = "urn:ogc:def:crs:OGC::CRS84"
"""The name RFC 7946 gives GeoJSON's one CRS (WGS-84 longitude, latitude)."""


class ExportError(JoulepathError):
    """A plan cannot be written where or how it was asked (unknown CRS, existing bag directory, ...)."""


def path_samples(result: PlanResult, *, spacing: float = PATH_SPACING, lattice: Lattice | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Poses along a found plan's arcs, about every ``spacing`` m.

    Parameters
    ----------
    result : PlanResult
        Edge i is primitive ``primitives[i]`` driven from ``poses[i]``.
    spacing : float
        Largest arc-length step [m]; each edge is cut into ``ceil(length / spacing)`` equal steps.
    lattice : Lattice or None
        The primitives' geometry (default `Lattice()`).

    Returns
    -------
    poses : (m, 3) float
        x [m], y [m], yaw [rad] wrapped to (−π, π]; the start pose first, each edge's end exactly once.
    edge : (m,) int
        Index of the edge each pose lies on (the start pose: edge 0; an edge's end: that edge).
    """
    if not spacing > 0:
        raise ExportError(f"pose spacing must be > 0 m, got {spacing}")
    lattice = lattice or Lattice()
    k = len(result.primitives)
    if not result.found or k == 0:
        return np.asarray(result.poses, dtype=np.float64).reshape(-1, 3)[:1], np.zeros(min(1, len(result.poses)), int)
    steps = max(1, int(np.ceil(lattice.length / spacing - 1e-9)))
    s = np.linspace(0.0, lattice.length, steps + 1)
    starts = np.asarray(result.poses, dtype=np.float64)[:k]
    along = lattice.sample(starts, np.asarray(result.primitives), s)  # (k, steps + 1, 3)
    poses = np.concatenate([along[:1, 0], along[:, 1:].reshape(-1, 3)])
    edge = np.concatenate([[0], np.repeat(np.arange(k), steps)])
    poses[:, 2] = wrap_angle(poses[:, 2])
    return poses, edge


def yaw_quaternions(yaw: np.ndarray) -> np.ndarray:
    """(m, 4) unit quaternions (x, y, z, w) of rotations by ``yaw`` (m,) [rad] about +z."""
    yaw = np.asarray(yaw, dtype=np.float64)
    zeros = np.zeros_like(yaw)
    return np.stack([zeros, zeros, np.sin(yaw / 2), np.cos(yaw / 2)], axis=1)


def topic_name(model: str) -> str:
    """``/joulepath/<model>/path`` with ``model`` made a valid ROS 2 name token (``conv1d+`` → ``conv1d_plus``;
    a file path → its stem)."""
    token = Path(model).stem if ("/" in model or "." in model) else model
    token = token.replace("+", "_plus")
    token = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", token)).strip("_") or "model"
    if token[0].isdigit():
        token = "m" + token
    return f"/joulepath/{token}/path"


def _heights(hm: HeightMap | None, xy: np.ndarray) -> np.ndarray:
    if hm is None:
        return np.zeros(len(xy))
    z = hm.height(xy[:, 0], xy[:, 1])
    return np.where(np.isfinite(z), z, 0.0)


def write_ros_paths(results: Sequence[PlanResult], out: str | Path, *, frame_id: str = "map",
                    heightmap: HeightMap | None = None, offset: Sequence[float] = (0.0, 0.0, 0.0),
                    spacing: float = PATH_SPACING, storage: Literal["mcap", "sqlite3"] = "mcap",
                    stamp_ns: int = 0) -> dict[str, str]:
    """Write a ROS 2 bag directory ``out`` with one ``nav_msgs/msg/Path`` per found plan.

    Parameters
    ----------
    results : sequence of PlanResult
        Plans not found are skipped.
    out : path
        Bag directory to create; it must not exist (ROS 2 bags are never overwritten).
    frame_id : str
        ``header.frame_id`` of the Path and of every pose.
    heightmap : HeightMap or None
        Gives each pose its terrain height z [m] (bilinear); None: z = 0.
    offset : (3,) float
        Added to x, y, z [m] (a re-centred terrain's offset, to write world coordinates).
    spacing : float
        Pose spacing along the arcs [m] (`path_samples`).
    storage : {"mcap", "sqlite3"}
    stamp_ns : int
        Header stamp [ns] of the Path and its poses, and the bag timestamp.

    Returns
    -------
    dict
        Model name → topic written.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from joulepath.terrain.formats.rosbag import header

    out = Path(out)
    if out.exists():
        raise ExportError(f"--ros-out {out} exists; a ROS 2 bag is written to a new directory")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    t = ts.types
    off = np.asarray(offset, dtype=np.float64)
    written: dict[str, str] = {}
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    out.parent.mkdir(parents=True, exist_ok=True)
    with Writer(out, version=9, storage_plugin=plugin) as writer:
        for res in results:
            if not res.found:
                continue
            topic = topic_name(res.model)
            if topic in written.values():
                raise ExportError(f"two models map to the ROS topic {topic}; give them distinct names")
            poses, _ = path_samples(res, spacing=spacing)
            z = _heights(heightmap, poses[:, :2]) + off[2]
            quats = yaw_quaternions(poses[:, 2])
            hdr = header(frame_id, stamp_ns, ts)
            stamped = [
                t["geometry_msgs/msg/PoseStamped"](
                    header=hdr,
                    pose=t["geometry_msgs/msg/Pose"](
                        position=t["geometry_msgs/msg/Point"](x=float(p[0] + off[0]), y=float(p[1] + off[1]),
                                                              z=float(zz)),
                        orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=float(q[2]), w=float(q[3]))))
                for p, zz, q in zip(poses, z, quats, strict=True)
            ]
            msg = t["nav_msgs/msg/Path"](header=hdr, poses=stamped)
            conn = writer.add_connection(topic, "nav_msgs/msg/Path", typestore=ts)
            writer.write(conn, stamp_ns, ts.serialize_cdr(msg, "nav_msgs/msg/Path"))
            written[res.model] = topic
    return written


def _transformer(crs: str | None, target: Literal["wgs84", "native"]) -> tuple[Any, dict[str, Any]]:
    """(function (x, y) → (X, Y), the GeoJSON ``crs`` member) for the terrain's ``crs``."""
    if crs is None:
        return None, {"type": "name", "properties": {"name": "local", "units": "m",
                                                     "note": "a local metric frame without a CRS: x, y in metres"}}
    if target == "native":
        return None, {"type": "name", "properties": {"name": crs}}
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        tr = Transformer.from_crs(CRS.from_user_input(crs), WGS84, always_xy=True)
    except CRSError as exc:
        raise ExportError(f"cannot reproject from the terrain's CRS {crs!r} ({exc})") from None
    return tr.transform, {"type": "name", "properties": {"name": CRS84}}


def geojson_paths(results: Sequence[PlanResult], *, crs: str | None = None,
                  target: Literal["wgs84", "native"] = "wgs84", frame_id: str | None = None,
                  heightmap: HeightMap | None = None, offset: Sequence[float] = (0.0, 0.0, 0.0),
                  spacing: float = PATH_SPACING) -> dict[str, Any]:
    """A GeoJSON FeatureCollection of the found plans.

    Per plan, one ``"kind": "path"`` Feature (the whole LineString; ``model``, ``predicted_energy`` [J], ``real_energy``
    [J] when verified, ``length_m``) and one ``"kind": "edge"`` Feature per edge (its arc's LineString;
    ``edge``, ``primitive``, ``energy_consumed``, ``energy_recovered``, ``energy_net`` [J] predicted, and the
    simulator's ``real_energy_*`` when verified). Coordinates are ``[X, Y, z]`` with z [m] from ``heightmap`` when
    given: WGS-84 longitude, latitude [deg] reprojected from ``crs`` (``target="wgs84"``), ``crs``'s own
    coordinates (``"native"``), or metres of the local frame ``frame_id`` when ``crs`` is None. The top-level
    ``crs`` member names which (RFC 7946 has no such member; it is kept as a foreign member, read by GDAL).
    ``offset`` (3,) [m] is added before reprojecting (a re-centred terrain's world offset).
    """
    transform, crs_member = _transformer(crs, target)
    if crs is None and frame_id:
        crs_member["properties"]["frame_id"] = frame_id
    off = np.asarray(offset, dtype=np.float64)

    def coords(poses: np.ndarray) -> list[list[float]]:
        x, y = poses[:, 0] + off[0], poses[:, 1] + off[1]
        z = _heights(heightmap, poses[:, :2]) + off[2]
        if transform is not None:
            x, y = transform(x, y)
        digits = 9 if transform is not None else 4  # 1e-9 deg ≈ 0.1 mm; 0.1 mm in metres
        return np.column_stack([np.round(x, digits), np.round(y, digits), np.round(z, 4)]).tolist()

    features = []
    for res in results:
        if not res.found:
            continue
        poses, edge = path_samples(res, spacing=spacing)
        props: dict[str, Any] = {"kind": "path", "model": res.model, "predicted_energy": res.predicted_energy,
                                 "length_m": float(len(res.primitives) * Lattice().length)}
        v = res.verification
        if v is not None:
            props["real_energy"] = _finite(v.real_energy)
        features.append({"type": "Feature", "properties": props,
                         "geometry": {"type": "LineString", "coordinates": coords(poses)}})
        for i, prim in enumerate(res.primitives):
            sel = edge == i
            sel[np.flatnonzero(sel)[0] - 1 if i > 0 else 0] = True  # the edge's start pose (the previous end)
            eprops: dict[str, Any] = {
                "kind": "edge", "model": res.model, "edge": i, "primitive": int(prim),
                "energy_consumed": float(res.energy_consumed[i]), "energy_recovered": float(res.energy_recovered[i]),
                "energy_net": float(res.energy_net[i]),
            }
            if v is not None:
                eprops.update(real_energy_consumed=_finite(v.energy_consumed[i]),
                              real_energy_recovered=_finite(v.energy_recovered[i]), real_status=str(v.status[i]))
            features.append({"type": "Feature", "properties": eprops,
                             "geometry": {"type": "LineString", "coordinates": coords(poses[sel])}})
    return {"type": "FeatureCollection", "crs": crs_member, "features": features}


def _finite(v: float) -> float | None:
    """JSON has no NaN: a faulted or missing energy is null."""
    return float(v) if np.isfinite(v) else None


def write_geojson(doc: dict[str, Any], path: str | Path) -> Path:
    """Write a GeoJSON document (`geojson_paths`) to ``path``; parent directories are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, allow_nan=False) + "\n")
    return path
