"""ROS bags of ``sensor_msgs/PointCloud2``: a terrain cloud from a recording, via rosbags (no ROS install).

Reads a ROS 2 bag directory (``metadata.yaml`` with sqlite3 ``.db3`` or ``.mcap`` storage), a bare ``.mcap`` or
``.db3`` storage file, or a ROS 1 ``.bag``. Every message of one PointCloud2 topic is merged into one cloud, in the
messages' frame (`BagCloud.frame_id`; messages in different frames are refused, since joulepath has no tf tree).
The topic is the one named (``topic=``), else the bag's only PointCloud2 topic. Fields ``x``, ``y``, ``z`` may be
float32 or float64, at any offset, point step, row step and byte order; points with a non-finite coordinate (NaN
marks "no return" in organised clouds) are dropped and counted (`BagCloud.n_dropped`).

Writing (``.bag`` ROS 1, ``.mcap`` or ``.db3`` ROS 2 storage file) stores a cloud as one float64 PointCloud2 message
on `CLOUD_TOPIC` in frame `DEFAULT_FRAME`; rosbags can read what it writes.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from joulepath.errors import TerrainFileError
from joulepath.terrain.formats.registry import Format, fail, one_line, register, register_directory
from joulepath.terrain.pointcloud import PointCloud

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
"""The message type read (rosbags normalises ROS 1 ``sensor_msgs/PointCloud2`` to this name)."""
CLOUD_TOPIC = "/joulepath/terrain"
"""Topic `write_bag` writes a cloud on."""
DEFAULT_FRAME = "map"
"""``header.frame_id`` of written clouds, and the frame of a terrain that carries none."""
BAG_MARKER = "metadata.yaml"
"""The file that makes a directory a ROS 2 bag."""

# sensor_msgs/PointField datatype → numpy kind and size; joulepath reads float coordinates only.
_FLOAT_TYPES = {7: "f4", 8: "f8"}
_TYPE_NAMES = {1: "int8", 2: "uint8", 3: "int16", 4: "uint16", 5: "int32", 6: "uint32", 7: "float32", 8: "float64"}


@dataclass(frozen=True)
class BagCloud:
    """The merged cloud of one PointCloud2 topic and what was learnt reading it.

    Attributes
    ----------
    cloud : PointCloud
        (n, 3) float64 points [m] in ``frame_id`` (no CRS: a ROS frame is a local metric frame).
    topic : str
    frame_id : str
        ``header.frame_id`` shared by the messages (`DEFAULT_FRAME` where they leave it empty).
    n_messages : int
        Messages merged.
    n_dropped : int
        Points dropped for a non-finite x, y or z.
    """

    cloud: PointCloud
    topic: str
    frame_id: str
    n_messages: int
    n_dropped: int


def is_bag(path: str | Path) -> bool:
    """True when ``path`` is a ROS bag joulepath reads: a directory holding `BAG_MARKER`, or a ``.bag``, ``.mcap``
    or ``.db3`` file (by extension; the content is checked on reading)."""
    path = Path(path)
    if path.is_dir():
        return (path / BAG_MARKER).is_file()
    return path.suffix.lower() in (".bag", ".mcap", ".db3")


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def open_bag(path: str | Path) -> Any:
    """An unopened ``rosbags.highlevel.AnyReader`` over ``path`` (messages without embedded definitions decode with
    the ROS 2 Humble typestore); use it as a context manager. `TerrainFileError` when ``path`` is missing."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not path.exists():
        raise fail(path, "no such file or directory")
    return AnyReader([path], default_typestore=_typestore())


def topics(reader: Any) -> dict[str, str]:
    """``{topic: message type}`` of an open reader, in sorted topic order."""
    return {t: info.msgtype for t, info in sorted(reader.topics.items())}


def pick_topic(path: Path, found: dict[str, str], msgtype: str, topic: str | None, what: str) -> str:
    """The topic to read: ``topic`` checked against ``found`` (``{topic: type}``), else the only one of ``msgtype``.

    Raises `TerrainFileError` (one line) when the named topic is missing or of another type, or when ``topic`` is
    None and the bag holds no or several topics of ``msgtype`` (listing them).
    """
    if topic is not None:
        if topic not in found:
            listed = ", ".join(f"{t} ({m})" for t, m in found.items()) or "none"
            raise fail(path, f"no topic {topic!r} in the bag (topics: {listed})")
        if found[topic] != msgtype:
            raise fail(path, f"topic {topic!r} holds {found[topic]}, expected {msgtype}")
        return topic
    matches = [t for t, m in found.items() if m == msgtype]
    if len(matches) == 1:
        return matches[0]
    if not matches:
        listed = ", ".join(f"{t} ({m})" for t, m in found.items()) or "none"
        raise fail(path, f"no {msgtype} topic for the {what} (topics: {listed})")
    raise fail(path, f"{len(matches)} {msgtype} topics ({', '.join(matches)}); choose one with --topic")


def cloud_points(msg: Any) -> np.ndarray:
    """(n, 3) float64 x, y, z [m] of one PointCloud2 message, NaN rows kept.

    Honours ``point_step``, ``row_step`` (row padding), ``is_bigendian`` and float32/float64 fields at any offset.
    Raises `ValueError` (one line) for missing fields, non-float coordinates or a data buffer shorter than declared.
    """
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in fields]
    if missing:
        raise ValueError(f"PointCloud2 lacks field(s) {', '.join(missing)} (has {', '.join(fields) or 'none'})")
    order = ">" if msg.is_bigendian else "<"
    formats = []
    for n in "xyz":
        kind = _FLOAT_TYPES.get(int(fields[n].datatype))
        if kind is None:
            name = _TYPE_NAMES.get(int(fields[n].datatype), str(fields[n].datatype))
            raise ValueError(f"PointCloud2 field {n} is {name}, expected float32 or float64")
        formats.append(order + kind)
    step, width, height = int(msg.point_step), int(msg.width), int(msg.height)
    n = width * height
    if n == 0:
        return np.empty((0, 3))
    dtype = np.dtype({"names": list("xyz"), "formats": formats, "offsets": [int(fields[c].offset) for c in "xyz"],
                      "itemsize": step})
    data = np.asarray(msg.data, dtype=np.uint8)
    row = max(int(msg.row_step), width * step)
    if data.size < (height - 1) * row + width * step:
        raise ValueError(f"PointCloud2 data holds {data.size} bytes, its {height} × {width} points at step {step} "
                         f"need {(height - 1) * row + width * step}")
    if height > 1:
        data = np.ascontiguousarray(np.pad(data[: height * row], (0, max(0, height * row - data.size)))
                                    .reshape(height, row)[:, : width * step]).reshape(-1)
    rec = np.frombuffer(data[: n * step].tobytes(), dtype=dtype, count=n)
    return np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float64)


def read_bag_cloud(path: str | Path, topic: str | None = None) -> BagCloud:
    """Merge every PointCloud2 message of ``topic`` (default: the only PointCloud2 topic) in the bag at ``path``.

    Raises
    ------
    TerrainFileError
        One line naming the bag: no such topic, wrong message type, no or several candidate topics, no messages,
        messages in different frames, no finite point, a corrupt or truncated bag.
    """
    path = Path(path)
    try:
        return _read_bag_cloud(path, topic)
    except (TerrainFileError, MemoryError):
        raise
    except Exception as exc:  # rosbags' errors for corrupt, truncated or foreign files
        raise fail(path, f"cannot read as a ROS bag ({type(exc).__name__}: {one_line(exc)})") from None


def _read_bag_cloud(path: Path, topic: str | None) -> BagCloud:
    with open_bag(path) as reader:
        name = pick_topic(path, topics(reader), POINTCLOUD2, topic, "terrain")
        conns = [c for c in reader.connections if c.topic == name]
        parts, frames, n_msgs = [], set(), 0
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            try:
                parts.append(cloud_points(msg))
            except ValueError as exc:
                raise fail(path, f"{name} message {n_msgs}: {exc}") from None
            frames.add(msg.header.frame_id or DEFAULT_FRAME)
            n_msgs += 1
    if n_msgs == 0:
        raise fail(path, f"topic {name!r} holds no messages")
    if len(frames) > 1:
        raise fail(path, f"{name} messages lie in {len(frames)} frames ({', '.join(sorted(frames))}); joulepath "
                         "merges clouds of one frame only (transform them into one frame first)")
    pts = np.concatenate(parts)
    ok = np.all(np.isfinite(pts), axis=1)
    if not ok.any():
        raise fail(path, f"{name}: none of its {len(pts)} points has finite x, y, z")
    return BagCloud(PointCloud(pts[ok]), name, frames.pop(), n_msgs, int((~ok).sum()))


def bag_frame_id(path: str | Path, topic: str | None = None) -> str:
    """``header.frame_id`` of the first PointCloud2 message of ``topic`` (the terrain topic, chosen as
    `read_bag_cloud` does), `DEFAULT_FRAME` when empty."""
    path = Path(path)
    with open_bag(path) as reader:
        name = pick_topic(path, topics(reader), POINTCLOUD2, topic, "terrain")
        conns = [c for c in reader.connections if c.topic == name]
        for conn, _, raw in reader.messages(connections=conns):
            return reader.deserialize(raw, conn.msgtype).header.frame_id or DEFAULT_FRAME
    raise fail(path, f"topic {name!r} holds no messages")


def as_cloud_file(path: str | Path, topic: str | None = None, directory: str | Path | None = None) -> Path:
    """A terrain file for commands that hash, copy or re-read their terrain file (``collect``, ``demo``).

    A ROS bag directory, or any bag given a ``topic``, is read with `read_bag_cloud` and written as joulepath's
    ``.npz`` cloud (identical bytes for an identical cloud, so ``collect --resume`` recognises it) named after the
    bag, in ``directory`` (default: a new temporary directory); a bag file without ``topic`` and any other file
    are returned as given. ``topic`` with a file that is no bag raises `TerrainFileError`.
    """
    path = Path(path)
    if not is_bag(path):
        if topic is not None:
            raise fail(path, f"a topic ({topic!r}) selects data in ROS bags only")
        return path
    if topic is None and not path.is_dir():
        return path
    from joulepath.terrain.formats.npy import write_npz

    cloud = read_bag_cloud(path, topic).cloud
    folder = Path(directory) if directory is not None else Path(tempfile.mkdtemp(prefix="joulepath-bag-"))
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / f"{path.name if path.is_dir() else path.stem}.npz"
    write_npz(cloud, out)
    return out


def read_bag(path: Path, resolution: float | None = None, *, topic: str | None = None) -> PointCloud:
    """The registry reader: `read_bag_cloud` ``.cloud``; ``resolution`` is ignored."""
    return read_bag_cloud(path, topic).cloud


def pointcloud2(points: np.ndarray, frame_id: str = DEFAULT_FRAME, stamp_ns: int = 0, *,
                dtype: str = "f4", typestore: Any = None) -> Any:
    """A ``sensor_msgs/msg/PointCloud2`` (rosbags message object) of ``points`` (n, 3) [m], unorganised
    (height 1), little-endian, fields x, y, z of ``dtype`` (``"f4"`` or ``"f8"``), dense point step."""
    ts = typestore or _typestore()
    cls, field_cls = ts.types[POINTCLOUD2], ts.types["sensor_msgs/msg/PointField"]
    size, code = (4, 7) if dtype == "f4" else (8, 8)
    pts = np.ascontiguousarray(np.asarray(points, dtype="<" + dtype).reshape(-1, 3))
    fields = [field_cls(name=c, offset=i * size, datatype=code, count=1) for i, c in enumerate("xyz")]
    return cls(header=header(frame_id, stamp_ns, ts), height=1, width=len(pts), fields=fields, is_bigendian=False,
               point_step=3 * size, row_step=3 * size * len(pts), data=pts.view(np.uint8).reshape(-1),
               is_dense=bool(np.isfinite(pts).all()))


def header(frame_id: str, stamp_ns: int, typestore: Any = None) -> Any:
    """A ``std_msgs/msg/Header`` at ``stamp_ns`` [ns] in ``frame_id``."""
    ts = typestore or _typestore()
    stamp = ts.types["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 1_000_000_000),
                                                   nanosec=int(stamp_ns % 1_000_000_000))
    return ts.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def write_bag(cloud: PointCloud, path: Path, binary: bool = True) -> None:
    """Write ``cloud`` as one float64 PointCloud2 on `CLOUD_TOPIC`: a ROS 1 bag for ``.bag``, a bare ROS 2
    storage file for ``.mcap`` / ``.db3``. ``binary`` is ignored; an existing file is replaced."""
    ts = _typestore()
    msg = pointcloud2(cloud.points, dtype="f8", typestore=ts)
    if path.exists():
        path.unlink()
    if path.suffix.lower() == ".bag":
        from rosbags.rosbag1 import Writer as Writer1

        with Writer1(path) as writer:
            conn = writer.add_connection(CLOUD_TOPIC, POINTCLOUD2, typestore=ts)
            writer.write(conn, 0, ts.serialize_ros1(msg, POINTCLOUD2))
        return
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if path.suffix.lower() == ".mcap" else StoragePlugin.SQLITE3
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        bag = Path(tmp) / "bag"
        with Writer(bag, version=9, storage_plugin=plugin) as writer:
            conn = writer.add_connection(CLOUD_TOPIC, POINTCLOUD2, typestore=ts)
            writer.write(conn, 0, ts.serialize_cdr(msg, POINTCLOUD2))
        (storage,) = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
        shutil.move(storage, path)


def write_bag_directory(cloud: PointCloud, path: Path, binary: bool = True) -> None:
    """Writing a ROS 2 bag directory as a terrain is not supported (its name has no extension to choose it by)."""
    raise TerrainFileError(f"{path}: write a .bag, .mcap or .db3 file instead of a bag directory")


register(Format(".bag", "ROS 1 bag", "cloud", read_bag, write_bag, takes_topic=True))
register(Format(".mcap", "ROS 2 bag (MCAP)", "cloud", read_bag, write_bag, takes_topic=True))
register(Format(".db3", "ROS 2 bag (sqlite3)", "cloud", read_bag, write_bag, takes_topic=True))
register_directory(BAG_MARKER, Format("/", "ROS 2 bag", "cloud", read_bag, write_bag_directory, takes_topic=True))
