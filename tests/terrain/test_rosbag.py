"""Terrain from ROS bags: bags written here by rosbags' own writers (ROS 1, ROS 2 sqlite3 and MCAP) read back."""

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from joulepath.cli import run
from joulepath.errors import TerrainFileError
from joulepath.terrain import io, load_terrain
from joulepath.terrain.formats import lookup
from joulepath.terrain.formats.rosbag import POINTCLOUD2, bag_frame_id, is_bag, read_bag_cloud

TS = get_typestore(Stores.ROS2_HUMBLE)
PC2, FIELD = TS.types[POINTCLOUD2], TS.types["sensor_msgs/msg/PointField"]


def ramp_points(n: int = 400, seed: int = 0) -> np.ndarray:
    """(n, 3) points of the plane z = 0.1 x − 0.05 y over 4 × 3 m [m]."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform((0.0, 0.0), (4.0, 3.0), size=(n, 2))
    return np.column_stack([xy, 0.1 * xy[:, 0] - 0.05 * xy[:, 1]])


def cloud_msg(points: np.ndarray, *, kind: str = "f4", step: int | None = None, offsets=(0, None, None),
              big: bool = False, frame: str = "odom", width: int | None = None, row_pad: int = 0):
    """A PointCloud2 with x, y, z of ``kind`` at ``offsets`` (None: packed after the previous), ``step`` bytes per
    point (padding filled with 0xAB), optionally organised ``width`` wide with ``row_pad`` bytes after each row."""
    size = np.dtype(kind).itemsize
    offs = []
    for o in offsets:
        offs.append(o if o is not None else offs[-1] + size)
    step = step or offs[-1] + size
    n = len(points)
    width = width or n
    height = n // width
    order = ">" if big else "<"
    rows = []
    for r in range(height):
        buf = np.full((width, step), 0xAB, dtype=np.uint8)
        for c, o in enumerate(offs):
            col = np.ascontiguousarray(points[r * width:(r + 1) * width, c], dtype=order + kind)
            buf[:, o:o + size] = col.view(np.uint8).reshape(width, size)
        rows.append(np.concatenate([buf.reshape(-1), np.full(row_pad, 0xCD, dtype=np.uint8)]))
    code = 7 if kind == "f4" else 8
    fields = [FIELD(name=c, offset=o, datatype=code, count=1) for c, o in zip("xyz", offs, strict=True)]
    stamp = TS.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0)
    header = TS.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)
    return PC2(header=header, height=height, width=width, fields=fields, is_bigendian=big, point_step=step,
               row_step=width * step + row_pad, data=np.concatenate(rows), is_dense=False)


def write_ros2(path: Path, topics: dict[str, list], plugin=StoragePlugin.SQLITE3) -> Path:
    """A ROS 2 bag directory with ``{topic: [messages]}`` (message type from each message)."""
    with Writer(path, version=9, storage_plugin=plugin) as w:
        for topic, msgs in topics.items():
            mtype = msgs[0].__msgtype__ if msgs else POINTCLOUD2
            conn = w.add_connection(topic, mtype, typestore=TS)
            for i, m in enumerate(msgs):
                w.write(conn, (i + 1) * 10**8, TS.serialize_cdr(m, mtype))
    return path


def write_ros1(path: Path, topics: dict[str, list]) -> Path:
    with Writer1(path) as w:
        for topic, msgs in topics.items():
            mtype = msgs[0].__msgtype__
            conn = w.add_connection(topic, mtype, typestore=TS)
            for i, m in enumerate(msgs):
                w.write(conn, (i + 1) * 10**8, TS.serialize_ros1(m, mtype))
    return path


@pytest.mark.parametrize("store", ["sqlite3", "mcap", "ros1"])
@pytest.mark.parametrize("kind", ["f4", "f8"])
def test_messages_of_the_topic_merge_into_one_cloud_in_their_frame(tmp_path, store, kind):
    pts = ramp_points(600)
    msgs = [cloud_msg(pts[:250], kind=kind), cloud_msg(pts[250:], kind=kind)]
    if store == "ros1":
        path = write_ros1(tmp_path / "scan.bag", {"/points": msgs})
    else:
        plugin = StoragePlugin.MCAP if store == "mcap" else StoragePlugin.SQLITE3
        path = write_ros2(tmp_path / "scan", {"/points": msgs}, plugin)
    assert is_bag(path)
    bag = read_bag_cloud(path)
    assert (bag.topic, bag.frame_id, bag.n_messages, bag.n_dropped) == ("/points", "odom", 2, 0)
    tol = 1e-6 if kind == "f4" else 0.0  # float32 keeps ~7 digits of coordinates below 4 m
    np.testing.assert_allclose(bag.cloud.points, pts, rtol=0, atol=tol)
    terr = load_terrain(path)  # everywhere a terrain file is: rasterised for the physics
    # the raster of the ramp keeps its slope: z(3, 1) = 0.25 m, to a cell mean of its ~0.2 m auto-resolution cells
    assert float(terr.heightmap.height(np.array([3.0]), np.array([1.0]))[0]) == pytest.approx(0.25, abs=0.03)


def test_padded_step_big_endian_and_organised_rows_with_nan_returns(tmp_path):
    pts = ramp_points(300)
    pts[::7] = np.nan  # "no return" pixels of an organised cloud
    msgs = [cloud_msg(pts, kind="f8", step=40, offsets=(4, 16, 28), big=True, width=30, row_pad=12)]
    path = write_ros2(tmp_path / "organised", {"/camera/points": msgs})
    bag = read_bag_cloud(path)
    finite = np.all(np.isfinite(pts), axis=1)
    assert bag.n_dropped == int((~finite).sum()) == 43
    np.testing.assert_array_equal(bag.cloud.points, pts[finite])


def test_two_cloud_topics_need_a_topic_and_the_error_lists_them(tmp_path):
    a, b = ramp_points(100, seed=1), ramp_points(150, seed=2) + [0.0, 0.0, 5.0]
    path = write_ros2(tmp_path / "two", {"/lidar/front": [cloud_msg(a)], "/lidar/rear": [cloud_msg(b)]})
    with pytest.raises(TerrainFileError) as err:
        io.read(path)
    msg = str(err.value)
    assert "\n" not in msg and "/lidar/front" in msg and "/lidar/rear" in msg and "--topic" in msg
    rear = io.read(path, topic="/lidar/rear")
    assert len(rear) == 150 and rear.zrange[0] > 4.0
    assert bag_frame_id(path, "/lidar/front") == "odom"


def test_directory_is_recognised_by_its_metadata(tmp_path):
    path = write_ros2(tmp_path / "plain_dir_name", {"/points": [cloud_msg(ramp_points())]})
    assert lookup(path).name == "ROS 2 bag"
    (tmp_path / "not_a_bag").mkdir()
    with pytest.raises(TerrainFileError, match="unknown terrain format"):
        io.read(tmp_path / "not_a_bag")


def test_bad_bags_fail_in_one_line(tmp_path):
    odom = TS.types["std_msgs/msg/String"](data="not a cloud")
    cloud = write_ros2(tmp_path / "cloud", {"/points": [cloud_msg(ramp_points())]})
    cases = {
        "missing topic": (cloud, "/nope", "no topic '/nope'"),
        "wrong type": (write_ros2(tmp_path / "odom", {"/odom": [odom]}), "/odom", "holds std_msgs/msg/String"),
        "no cloud topic": (tmp_path / "odom", None, "no sensor_msgs/msg/PointCloud2 topic"),
        "empty topic": (write_ros2(tmp_path / "empty", {"/points": []}), None, "holds no messages"),
    }
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    cases["corrupt"] = (garbage, None, "cannot read as a ROS bag")
    mcap = tmp_path / "cut.mcap"
    io.write(io.read(cloud), tmp_path / "whole.mcap")
    mcap.write_bytes((tmp_path / "whole.mcap").read_bytes()[:300])
    cases["truncated"] = (mcap, None, "cannot read as a ROS bag")
    cases["topic on a PLY"] = (io.write(io.read(cloud), tmp_path / "t.ply"), "/points", "ROS bags only")
    for what, (path, topic, text) in cases.items():
        with pytest.raises(TerrainFileError) as err:
            io.read(path, topic=topic)
        assert text in str(err.value) and "\n" not in str(err.value), what
        assert str(err.value).startswith(str(path)), what


@pytest.mark.parametrize("ext", [".bag", ".mcap", ".db3"])
def test_written_storage_files_read_back_exactly(tmp_path, ext):
    pts = ramp_points(200)
    from joulepath.terrain import PointCloud

    path = io.write(PointCloud(pts), tmp_path / f"cloud{ext}")
    np.testing.assert_array_equal(io.read(path).points, pts)


def test_terrain_info_reads_a_bag_topic(tmp_path, capsys):
    pts = ramp_points(500)
    pts[:5] = np.nan
    path = write_ros2(tmp_path / "info", {"/a": [cloud_msg(pts)], "/b": [cloud_msg(ramp_points(50))]})
    assert run(["terrain", "info", str(path), "--topic", "/a", "--json"]) == 0
    import json

    doc = json.loads(capsys.readouterr().out)
    assert doc["n_points"] == 495 and doc["ros"] == {"topic": "/a", "frame_id": "odom", "messages": 1,
                                                       "dropped_points": 5}
    assert run(["terrain", "info", str(path)]) == 2
    assert "--topic" in capsys.readouterr().err


def test_collect_and_show_take_a_bag_directory_and_topic(tmp_path):
    from joulepath.dataset import dataset_terrain, read_dataset

    rng = np.random.default_rng(1)
    xy = rng.uniform(0.0, 6.0, size=(12_000, 2))
    pts = np.c_[xy, 0.05 * xy[:, 0]]
    noise = np.c_[xy + 50.0, np.zeros(len(xy))]  # another topic, elsewhere
    bag = write_ros2(tmp_path / "ros2_bag", {"/ground": [cloud_msg(pts, kind="f8")], "/other": [cloud_msg(noise)]})
    png = tmp_path / "show.png"
    assert run(["terrain", "show", str(bag), "--topic", "/ground", "--out", str(png)]) == 0
    assert png.stat().st_size > 5_000
    out = tmp_path / "ds"
    assert run(["collect", "--terrain", str(bag), "--topic", "/ground", "-n", "2", "-s", "0", "--out", str(out)]) == 0
    table = read_dataset(out, include_faults=True)
    assert table.num_rows == 2 and set(table.column("terrain").to_pylist()) == {"ros2_bag.npz"}
    hm = dataset_terrain(out).heightmap  # the copy is the /ground cloud: the 0.05 slope, inside 0..6 m
    xmin, ymin, xmax, ymax = hm.bounds
    assert -0.5 < xmin and xmax < 6.5
    z = hm.height(np.array([1.0, 5.0]), np.array([3.0, 3.0]))
    assert z[1] - z[0] == pytest.approx(0.2, abs=0.02)
    assert run(["collect", "--terrain", str(bag), "-n", "2", "-s", "0", "--out", str(tmp_path / "ds2")]) == 2
