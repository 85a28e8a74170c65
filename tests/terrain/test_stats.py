"""`terrain_info`: the statistics behind ``joulepath terrain info``, on analytic planes."""

import json

import numpy as np
import pytest

import joulepath.cli.terrain  # noqa: F401  (registers the commands for in-process runs)
from joulepath.cli import run as cli_run
from joulepath.terrain import HeightMap, PointCloud, io
from joulepath.terrain.stats import stats_map, terrain_info

A, B, C = 0.12, -0.05, 3.0  # plane z = A x + B y + C: slope arctan(hypot(A, B)) = 7.40°, no roughness
SLOPE = np.arctan(np.hypot(A, B))


def plane(shape=(33, 49), res=0.25, origin=(10.0, -4.0)) -> HeightMap:
    x = origin[0] + res * np.arange(shape[1])
    y = origin[1] + res * np.arange(shape[0])
    xx, yy = np.meshgrid(x, y)
    return HeightMap(A * xx + B * yy + C, res, origin, crs="EPSG:32611")


def test_plane_map_statistics_are_analytic():
    info = terrain_info(plane())
    d = info.to_dict()
    assert d["kind"] == "heightmap" and d["file"] == "" and d["crs"] == "EPSG:32611"
    assert d["extent"] == {"xmin": 10.0, "ymin": -4.0, "xmax": 22.0, "ymax": 4.0, "width": 12.0, "height": 8.0}
    assert d["resolution"] == 0.25 and d["shape"] == [33, 49] and d["n_cells"] == 33 * 49
    assert d["nodata_fraction"] == 0.0
    # Extremes at the corners: (10, 4) lowest, (22, −4) highest.
    assert d["zmin"] == pytest.approx(A * 10 + B * 4 + C, abs=1e-12)
    assert d["zmax"] == pytest.approx(A * 22 - B * 4 + C, abs=1e-12)
    for key in ("slope_mean_deg", "slope_p95_deg", "slope_max_deg"):  # central and one-sided differences: exact
        assert d[key] == pytest.approx(np.degrees(SLOPE), abs=1e-9)
    assert d["roughness_mean"] < 1e-9 and d["roughness_p95"] < 1e-9
    assert d["roughness_window"] == pytest.approx(0.75)  # 0.5 m → the nearest odd number of cells: 3 × 0.25 m
    assert json.loads(info.to_json()) == d


def test_nodata_fraction_counts_the_holes():
    hm = plane()
    z = hm.z.copy()
    z[5:10, 7:11] = np.nan  # 20 cells
    d = terrain_info(HeightMap(z, hm.resolution, hm.origin)).to_dict()
    assert d["nodata_fraction"] == pytest.approx(20 / (33 * 49), abs=1e-15)
    assert d["slope_mean_deg"] == pytest.approx(np.degrees(SLOPE), abs=1e-9)  # holes leave the plane's slope


def test_plane_cloud_statistics_on_its_raster():
    # 16 points per 0.25 m cell, symmetric about each cell centre: cell means are the plane at the centres.
    hm = plane()
    fine = np.arange(-1.5, 1.5 + 1e-9) * 0.0625  # 4 offsets per axis
    ox, oy = np.meshgrid(fine, fine)
    xy = (hm.cell_centres()[:, None, :2] + np.c_[ox.ravel(), oy.ravel()][None]).reshape(-1, 2)
    cloud = PointCloud(np.c_[xy, A * xy[:, 0] + B * xy[:, 1] + C])
    info = terrain_info(cloud, file="plane.xyz")
    d = info.to_dict()
    assert d["kind"] == "pointcloud" and d["file"] == "plane.xyz" and d["n_points"] == len(cloud)
    # Points over the occupied 1 m squares clipped to the 12.19 × 8.19 m bounding box (counting the 13 × 9
    # squares whole gave 221 pts/m² and a 0.125 m raster, issue 15): 256.5 pts/m², one point per 0.0625 m cell, so
    # the raster is the finest 0.0625 · 2^k m cell holding ≥ 1 point on average: 0.0625 m. The lattice sits half a
    # cell off those cell centres, on the rounding ties: rounding half up puts one point in every cell.
    assert d["density"] == pytest.approx(len(cloud) / (12.1875 * 8.1875), rel=1e-12)
    assert d["stats_resolution"] == stats_map(cloud).resolution == 0.0625
    assert np.isfinite(stats_map(cloud).z).all() and stats_map(cloud).shape == (132, 196)
    assert d["zmin"] == pytest.approx(cloud.points[:, 2].min()) and d["extent"]["width"] == pytest.approx(12.1875)
    # Interior raster cells hold the plane exactly; only border cells (interpolated) pull the mean down a little.
    assert d["slope_p95_deg"] == pytest.approx(np.degrees(SLOPE), abs=1e-9)
    assert d["slope_mean_deg"] == pytest.approx(np.degrees(SLOPE), abs=0.1)
    assert d["roughness_mean"] < 2e-4


def test_cli_json_is_the_library_json(tmp_path, capsys):
    path = io.write(plane(), tmp_path / "p.npz")
    capsys.readouterr()
    assert cli_run(["terrain", "info", str(path), "--json"]) == 0
    assert capsys.readouterr().out == terrain_info(path).to_json() + "\n"
    assert terrain_info(path).file == str(path)
