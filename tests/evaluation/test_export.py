"""Plans out: a ROS 2 bag of nav_msgs/Path read back with rosbags, and GeoJSON checked against pyproj."""

from pathlib import Path

import numpy as np
import pytest
from pyproj import Transformer
from rosbags.highlevel import AnyReader

from joulepath.evaluation.export import ExportError, geojson_paths, path_samples, topic_name, write_ros_paths
from joulepath.lattice import Lattice
from joulepath.planning.result import PlanResult
from joulepath.terrain import HeightMap, io

SURVEY = Path("/work/shared/data/real/Pozo_USGS_UTM11_NAD83_cat17_clg_cl2_1m.tif")
LAT = Lattice()


def make_plan(start, primitives, model="ramp") -> PlanResult:
    """A found plan driving ``primitives`` from ``start``: edge energies 1 + 0.5 i J consumed, 0.1 J recovered."""
    poses = [np.asarray(start, dtype=np.float64)]
    for p in primitives:
        poses.append(LAT.end_poses(poses[-1][None], np.array([p]))[0])
    k = len(primitives)
    return PlanResult(model=model, found=True, reason="found", start=poses[0], goal=poses[-1][:2], tolerance=0.5,
                      poses=np.array(poses), primitives=np.array(primitives), energy_consumed=1.0 + 0.5 * np.arange(k),
                      energy_recovered=np.full(k, 0.1), search_cost=0.0, nodes_expanded=1, nodes_generated=9,
                      reopened=0, reopen_skipped=0, total_time_s=0.0, expand_time_s=0.0)


def read_paths(bag: Path) -> dict[str, object]:
    with AnyReader([bag]) as reader:
        return {c.topic: reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()}


def test_ros_paths_follow_the_arcs_with_yaw_quaternions(tmp_path):
    plan = make_plan((1.0, 2.0, 0.3), [0, 4, 8, 6])  # hard right, straight, hard left, gentle left
    other = make_plan((0.0, 0.0, 0.0), [4, 4], model="conv1d+")
    lost = make_plan((0.0, 0.0, 0.0), [4])
    lost.found = False
    hm = HeightMap(np.fromfunction(lambda i, j: 0.05 * j * 0.25, (40, 40)), 0.25, (-2.0, -2.0))  # z = 0.05 (x + 2)
    topics = write_ros_paths([plan, other, lost], tmp_path / "paths", frame_id="odom", heightmap=hm)
    assert topics == {"ramp": "/joulepath/ramp/path", "conv1d+": "/joulepath/conv1d_plus/path"}
    msgs = read_paths(tmp_path / "paths")
    assert set(msgs) == set(topics.values())
    path = msgs["/joulepath/ramp/path"]
    assert path.header.frame_id == "odom" and all(p.header.frame_id == "odom" for p in path.poses)
    xyz = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in path.poses])
    q = np.array([[p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w]
                  for p in path.poses])
    yaw = 2 * np.arctan2(q[:, 2], q[:, 3])
    assert len(xyz) == 1 + 4 * 14  # poses along the arcs, every ≤ 0.1 m, not only the 5 edge ends
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.all(q[:, :2] == 0.0)
    np.testing.assert_allclose(xyz[:, 2], 0.05 * (xyz[:, 0] + 2.0), atol=1e-9)  # terrain heights
    steps = np.hypot(*np.diff(xyz[:, :2], axis=0).T)
    assert steps.max() <= 0.1 + 1e-9
    # each edge's poses lie on its circle (straight line) and face along it
    for i, prim in enumerate(plan.primitives):
        sel = slice(14 * i, 14 * i + 15)
        p0, th0, k = plan.poses[i, :2], plan.poses[i, 2], LAT.curvatures[prim]
        pts, th = xyz[sel, :2], yaw[sel]
        np.testing.assert_allclose(pts[0], p0, atol=1e-12)
        np.testing.assert_allclose(pts[-1], plan.poses[i + 1, :2], atol=1e-9)
        if abs(k) < 1e-9:
            cross = -(pts[:, 0] - p0[0]) * np.sin(th0) + (pts[:, 1] - p0[1]) * np.cos(th0)
            np.testing.assert_allclose(cross, 0.0, atol=1e-12)
            np.testing.assert_allclose(np.angle(np.exp(1j * (th - th0))), 0.0, atol=1e-12)
        else:
            c = p0 + np.array([-np.sin(th0), np.cos(th0)]) / k
            np.testing.assert_allclose(np.hypot(*(pts - c).T), 1 / abs(k), rtol=1e-9)
            tangent = np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]) + np.sign(k) * np.pi / 2
            np.testing.assert_allclose(np.angle(np.exp(1j * (th - tangent))), 0.0, atol=1e-9)
    with pytest.raises(ExportError, match="exists"):
        write_ros_paths([plan], tmp_path / "paths")


def test_topic_names_are_valid_ros_names():
    assert topic_name("sim") == "/joulepath/sim/path"
    assert topic_name("models/my-net.pt") == "/joulepath/my_net/path"
    assert topic_name("3d model") == "/joulepath/m3d_model/path"


def test_geojson_of_a_survey_window_lands_at_its_longitude_latitude():
    hm = io.read(SURVEY)
    assert hm.crs == "EPSG:26911"  # NAD83 / UTM 11N, Santa Cruz Island
    x0, y0 = 236400.0, 3763800.0
    plan = make_plan((x0, y0, 1.0), [2, 4, 6])
    doc = geojson_paths([plan], crs=hm.crs, heightmap=hm)
    assert doc["crs"]["properties"]["name"] == "urn:ogc:def:crs:OGC::CRS84"
    path, edges = doc["features"][0], doc["features"][1:]
    assert path["properties"]["kind"] == "path" and len(edges) == 3
    poses, _ = path_samples(plan)
    lon, lat = Transformer.from_crs("EPSG:26911", "EPSG:4326", always_xy=True).transform(poses[:, 0], poses[:, 1])
    got = np.array(path["geometry"]["coordinates"])
    np.testing.assert_allclose(got[:, 0], lon, atol=1e-8)
    np.testing.assert_allclose(got[:, 1], lat, atol=1e-8)
    assert -119.95 < got[0, 0] < -119.8 and 33.95 < got[0, 1] < 34.05  # the island, not the UTM numbers
    z0 = float(hm.height(np.array([x0]), np.array([y0]))[0])  # the survey's own elevation [m] there
    assert np.isfinite(z0) and got[0, 2] == pytest.approx(z0, abs=1e-4) and np.nanmin(hm.z) <= z0 <= np.nanmax(hm.z)
    # one LineString per edge, its energies as properties; consecutive edges share their joint
    assert [e["properties"]["energy_net"] for e in edges] == pytest.approx([0.9, 1.4, 1.9])
    assert [e["properties"]["primitive"] for e in edges] == [2, 4, 6]
    assert edges[0]["geometry"]["coordinates"][-1] == edges[1]["geometry"]["coordinates"][0]
    native = geojson_paths([plan], crs=hm.crs, target="native")
    assert native["crs"]["properties"]["name"] == "EPSG:26911"
    np.testing.assert_allclose(np.array(native["features"][0]["geometry"]["coordinates"])[:, :2], poses[:, :2],
                               atol=1e-4)


def test_local_frames_stay_in_metres_and_say_so():
    plan = make_plan((1.0, 1.0, 0.0), [4, 5])
    doc = geojson_paths([plan], crs=None, frame_id="map")
    assert doc["crs"]["properties"]["name"] == "local" and doc["crs"]["properties"]["units"] == "m"
    assert doc["crs"]["properties"]["frame_id"] == "map"
    got = np.array(doc["features"][0]["geometry"]["coordinates"])
    np.testing.assert_allclose(got[:, :2], path_samples(plan)[0][:, :2], atol=1e-4)
    with pytest.raises(ExportError, match="CRS"):
        geojson_paths([plan], crs="EPSG:not-a-crs")


def _ramp_model(path: Path) -> Path:
    from joulepath.models.ramp import Heuristic, RampCoefficients, RampModel

    model = RampModel()
    model.coef_ = RampCoefficients(a_g=245.25, a_rr=4.905, a_k=0.5, s=2.0)
    model.heuristic_ = Heuristic(G_up=6.13, G_down=1.18, beta=1.90)
    return model.save(path)


def test_plan_on_a_rosbags_cloud_bag_writes_a_path_that_reaches_the_goal(tmp_path):
    """Done means (issue 14): a ROS 2 bag of PointCloud2 written by rosbags plans; the Path read back ends within
    the goal tolerance, in the cloud's frame; the GeoJSON of a frame without CRS says it is in local metres."""
    import json

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from joulepath.cli import run

    ts = get_typestore(Stores.ROS2_HUMBLE)
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(0, 10, size=(40_000, 2)), np.zeros(40_000)]
    pts[:, 2] = 0.03 * pts[:, 0]
    field = ts.types["sensor_msgs/msg/PointField"]
    bag = tmp_path / "lidar_bag"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/velodyne_points", "sensor_msgs/msg/PointCloud2", typestore=ts)
        for i, chunk in enumerate(np.array_split(pts.astype("<f4"), 4)):  # four scans of one map, float32
            hdr = ts.types["std_msgs/msg/Header"](stamp=ts.types["builtin_interfaces/msg/Time"](sec=i, nanosec=0),
                                                  frame_id="odom")
            msg = ts.types["sensor_msgs/msg/PointCloud2"](
                header=hdr, height=1, width=len(chunk), is_bigendian=False, point_step=12, row_step=12 * len(chunk),
                fields=[field(name=c, offset=4 * k, datatype=7, count=1) for k, c in enumerate("xyz")],
                data=np.ascontiguousarray(chunk).view(np.uint8).reshape(-1), is_dense=True)
            w.write(conn, i * 10**9, ts.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))
    ramp = _ramp_model(tmp_path / "ramp.json")
    goal = np.array([7.0, 6.0])
    rc = run(["plan", "--terrain", str(bag), "--start", "2,4,0", "--goal", "7,6", "--model", str(ramp),
              "--heuristic-constants", str(ramp), "--tolerance", "0.5", "--ros-out", str(tmp_path / "out_bag"),
              "--geojson", str(tmp_path / "paths.geojson")])
    assert rc == 0
    msgs = read_paths(tmp_path / "out_bag")
    (path,) = msgs.values()
    assert list(msgs) == [topic_name("ramp")] and path.header.frame_id == "odom"
    end = np.array([path.poses[-1].pose.position.x, path.poses[-1].pose.position.y])
    start = np.array([path.poses[0].pose.position.x, path.poses[0].pose.position.y])
    assert np.hypot(*(end - goal)) <= 0.5 and np.hypot(*(start - [2.0, 4.0])) < 1e-9
    z = np.array([p.pose.position.z for p in path.poses])
    xs = np.array([p.pose.position.x for p in path.poses])
    np.testing.assert_allclose(z, 0.03 * xs, atol=0.01)  # poses on the recorded ground
    doc = json.loads((tmp_path / "paths.geojson").read_text())
    assert doc["crs"]["properties"] == {"name": "local", "units": "m", "frame_id": "odom",
                                        "note": "a local metric frame without a CRS: x, y in metres"}
    assert doc["features"][0]["geometry"]["coordinates"][-1][:2] == pytest.approx(end, abs=1e-4)


def test_plan_geojson_on_a_geotiff_survey_window_is_in_wgs84(tmp_path):
    """`plan --geojson` on a 16 m window of the Pozo survey (UTM 11N, resampled to 0.25 m, written with its CRS):
    the path's vertices are pyproj's longitude/latitude of the plan's UTM poses; ``native`` keeps the UTM metres."""
    import json

    from joulepath.cli import run

    x0, y0 = 236671.5, 3763769.5  # a fully covered, gentle window of the survey
    window = io.read(SURVEY).crop(x0, y0, x0 + 16, y0 + 16).resample(0.25)
    tif = io.write(window, tmp_path / "pozo_window.tif")
    ramp = _ramp_model(tmp_path / "ramp.json")
    args = ["plan", "--terrain", str(tif), "--start", f"{x0 + 4},{y0 + 4},0", "--goal", f"{x0 + 9},{y0 + 6}",
            "--model", str(ramp), "--heuristic-constants", str(ramp), "--out", str(tmp_path / "plan.json")]
    assert run([*args, "--geojson", str(tmp_path / "wgs84.geojson")]) == 0
    assert run([*args, "--geojson", str(tmp_path / "utm.geojson"), "--geojson-crs", "native"]) == 0
    plan = PlanResult.from_json(json.loads((tmp_path / "plan.json").read_text())["plans"][0])
    poses, _ = path_samples(plan)
    lon, lat = Transformer.from_crs("EPSG:26911", "EPSG:4326", always_xy=True).transform(poses[:, 0], poses[:, 1])
    wgs = np.array(json.loads((tmp_path / "wgs84.geojson").read_text())["features"][0]["geometry"]["coordinates"])
    np.testing.assert_allclose(wgs[:, 0], lon, atol=2e-8)
    np.testing.assert_allclose(wgs[:, 1], lat, atol=2e-8)
    utm = json.loads((tmp_path / "utm.geojson").read_text())
    assert utm["crs"]["properties"]["name"] == "EPSG:26911"
    np.testing.assert_allclose(np.array(utm["features"][0]["geometry"]["coordinates"])[:, :2], poses[:, :2],
                               atol=2e-4)
