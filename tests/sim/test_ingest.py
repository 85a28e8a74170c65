"""Drive logs to datasets, end to end on a bag made from a real simulator drive: the ingested energies are the
simulator's own meter, per segment."""

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from joulepath.cli import run
from joulepath.dataset import dataset_terrain, read_dataset, read_manifest
from joulepath.errors import JoulepathError
from joulepath.lattice import Lattice
from joulepath.sim import Simulator
from joulepath.sim.ingest import (
    IngestError,
    cut_segments,
    held_energy,
    ingest,
    record_drive,
    write_drive_bag,
)
from joulepath.terrain.convert import sample_cloud
from joulepath.terrain.families import generate

LAT = Lattice()
PRIMS = np.array([4, 6, 3, 4])  # straight, left, right, straight


@pytest.fixture(scope="module")
def drive():
    """A 4-edge lattice path over Atacama-like ground, driven by the simulator (physics rate, 1 ms)."""
    hm = generate("seeker", size=10.0, resolution=0.0625, seed=3)
    poses = [np.array([3.0, 3.0, 0.4])]
    for p in PRIMS:
        poses.append(LAT.end_poses(poses[-1][None], np.array([p]))[0])
    plan = np.array(poses)
    with Simulator(hm) as sim:
        log, res = record_drive(sim, plan[:-1], PRIMS)
    assert res.status == "ok" and res.edges_completed == 4
    cloud = sample_cloud(hm, density=64.0, seed=0).points
    return hm, plan, log, res, cloud


def test_log_holds_the_simulators_metered_windows(drive):
    _, _, log, res, _ = drive
    assert len(log.t) == int(round(res.duration_s / 1e-3)) + 1  # every metered step, plus the last crossing
    np.testing.assert_allclose(np.diff(log.t), 1e-3, atol=1e-12)


def test_ingested_segments_match_the_simulators_energy_within_1_percent(drive, tmp_path):
    hm, plan, log, res, cloud = drive
    bag = write_drive_bag(log, tmp_path / "drive", cloud=cloud, plan=plan)
    summary = ingest(bag, tmp_path / "ds")
    assert summary.n_segments == 4 and summary.status_counts == {"ok": 4, "off_path": 0}
    table = read_dataset(tmp_path / "ds").to_pydict()
    assert table["primitive"] == list(PRIMS)
    ec, er = np.array(table["energy_consumed"]), np.array(table["energy_recovered"])
    np.testing.assert_allclose(ec, res.wheel_consumed, rtol=0.01)
    np.testing.assert_allclose(ec - er, res.wheel_consumed - res.wheel_recovered, rtol=0.01)
    np.testing.assert_allclose(er, res.wheel_recovered, rtol=0.05, atol=0.05)  # E_r ≈ 1 J of ~50 J
    # the rows are the plan's edges, as collect records them: nominal start poses, achieved ends
    np.testing.assert_allclose(np.c_[table["x"], table["y"], table["yaw"]], plan[:-1], atol=1e-9)
    np.testing.assert_allclose(np.c_[table["end_x"], table["end_y"]], res.edge_end_poses[:, :2], atol=0.01)
    np.testing.assert_allclose(table["speed"], 0.2, rtol=0.1)
    manifest = read_manifest(tmp_path / "ds")
    assert manifest["config"]["source"] == "log" and manifest["log"]["cut_on"] == "plan"
    assert run(["ingest", str(bag), "--out", str(tmp_path / "ds_cli")]) == 0  # the command writes the same rows
    assert read_dataset(tmp_path / "ds_cli").to_pydict()["energy_consumed"] == table["energy_consumed"]
    terr = dataset_terrain(tmp_path / "ds")  # the merged cloud is the dataset's terrain
    xy = plan[:, :2]
    np.testing.assert_allclose(terr.heightmap.height(xy[:, 0], xy[:, 1]), hm.height(xy[:, 0], xy[:, 1]), atol=0.03)


def test_free_drive_and_low_rate_telemetry_stay_close(drive, tmp_path):
    """Without the plan, segments are cut on the odometry alone; at 100 Hz the held samples alias the wheel
    torque ripple. Both errors are measured in docs/ros.md; here they are bounded."""
    _, plan, log, res, cloud = drive
    free = ingest(write_drive_bag(log, tmp_path / "free", cloud=cloud), tmp_path / "ds_free")
    assert free.n_segments >= 3
    m = free.n_segments
    rel = np.abs(free.energy_consumed - res.wheel_consumed[:m]) / res.wheel_consumed[:m]
    assert rel.max() < 0.03
    slow = ingest(write_drive_bag(log, tmp_path / "slow", cloud=cloud, plan=plan, every=10), tmp_path / "ds_slow")
    rel = np.abs(slow.energy_consumed - res.wheel_consumed[:slow.n_segments]) / res.wheel_consumed[:slow.n_segments]
    assert slow.n_segments == 4 and rel.max() < 0.03


def test_held_energy_splits_samples_at_boundaries():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    power = np.array([[2.0, -1.0], [4.0, 0.0], [-3.0, 1.0], [1.0, 1.0]])  # two motors [W]
    ec, er = held_energy(t, power, np.array([0.5, 1.5, 4.0]))
    np.testing.assert_allclose(ec, [0.5 * 2 + 0.5 * 4, 0.5 * 4 + 1 * 1 + 1 * 2])
    np.testing.assert_allclose(er, [0.5 * 1, 1 * 3])


def test_a_straight_drive_is_cut_every_arc_length():
    t = np.arange(0.0, 30.0, 0.01)
    x = 0.2 * t
    seg = cut_segments(t, np.c_[x, np.zeros_like(x), np.zeros_like(x)])
    assert len(seg) == 4  # 6 m of travel: four 1.375 m arcs, the rest dropped
    np.testing.assert_array_equal(seg.primitives, 4)
    np.testing.assert_allclose(np.diff(seg.t_end), LAT.length / 0.2, atol=1e-9)


def test_bad_drive_bags_fail_in_one_line(drive, tmp_path):
    _, _, log, _, cloud = drive
    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(tmp_path / "odomless", version=9) as w:
        w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
    short = log.__class__(log.t[:1], log.poses[:1], log.z[:1], log.omega[:1], log.tau[:1])
    write_drive_bag(short, tmp_path / "one", cloud=cloud)
    (tmp_path / "garbage.bag").write_bytes(b"not a bag at all" * 10)
    cases = [(tmp_path / "odomless", JoulepathError, "PointCloud2"),
             (tmp_path / "one", IngestError, "1 odometry messages"),
             (tmp_path / "garbage.bag", JoulepathError, "cannot read")]
    for bag, kind, text in cases:
        with pytest.raises(kind) as err:
            ingest(bag, tmp_path / f"out-{bag.name}")
        assert text in str(err.value) and "\n" not in str(err.value)
    assert run(["ingest", str(tmp_path / "one"), "--out", str(tmp_path / "cli-out")]) == 2
