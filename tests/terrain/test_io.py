from pathlib import Path

import numpy as np
import pytest

from joulepath.errors import TerrainFileError
from joulepath.terrain import HeightMap, PointCloud, io, load_terrain
from joulepath.terrain.formats.pcd import lzf_decompress

REAL = Path("/work/shared/data/real")
LAZ = REAL / "Blanca_in_Pozo_USGS_UTM11_NAD83_all_color_cl2_SC12.laz"
TIF = REAL / "Pozo_USGS_UTM11_NAD83_cat17_clg_cl2_1m.tif"
HIRISE = REAL / "hirise_mars_crater_wall_1m.npy"
needs_real = pytest.mark.skipif(not REAL.is_dir(), reason="real terrain samples folder absent")


@pytest.fixture(scope="module")
def utm_cloud():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 20, (3000, 2))
    z = 240.0 + 0.1 * xy[:, 0] + rng.normal(0, 0.05, 3000)
    return PointCloud(np.c_[xy + [238900.0, 3765100.0], z], crs="EPSG:26911")


@pytest.fixture(scope="module")
def hmap():
    rng = np.random.default_rng(1)
    z = rng.normal(0, 0.1, (12, 17)).cumsum(axis=1)
    z[3, 4] = np.nan
    return HeightMap(z, 0.25, (500010.0, 4100020.0), crs="EPSG:32611")


# Coordinate quanta of each format's writer: LAS/LAZ 1 mm; text is written with 17 significant digits (exact).
CLOUD_TOL = {".ply": 0, ".pcd": 0, ".npy": 0, ".npz": 0, ".las": 5e-4, ".laz": 5e-4, ".xyz": 0, ".csv": 0,
             ".txt": 0}


@pytest.mark.parametrize("ext", sorted(CLOUD_TOL))
@pytest.mark.parametrize("binary", [True, False])
def test_cloud_round_trip(tmp_path, utm_cloud, ext, binary):
    path = io.write(utm_cloud, tmp_path / f"c{ext}", binary=binary)
    back = io.read(path)
    assert isinstance(back, PointCloud) and len(back) == len(utm_cloud)
    assert np.max(np.abs(back.points - utm_cloud.points)) <= CLOUD_TOL[ext]
    if ext in (".las", ".laz", ".npz", ".ply"):  # PLY: as a "crs …" header comment
        assert back.crs == "EPSG:26911"


@pytest.mark.parametrize("ext", [".tif", ".tiff", ".npz"])
def test_heightmap_round_trip(tmp_path, hmap, ext):
    back = io.read(io.write(hmap, tmp_path / f"h{ext}"))
    assert isinstance(back, HeightMap)
    assert back.resolution == hmap.resolution and back.origin == pytest.approx(hmap.origin, abs=1e-9)
    np.testing.assert_array_equal(np.isnan(back.z), np.isnan(hmap.z))
    np.testing.assert_array_equal(back.z[~np.isnan(back.z)], hmap.z[~np.isnan(hmap.z)])
    assert back.crs == "EPSG:32611"


def test_heightmap_npy_keeps_heights_and_takes_resolution(tmp_path, hmap):
    back = io.read(io.write(hmap, tmp_path / "h.npy"), resolution=0.25)
    assert back.resolution == 0.25 and back.origin == (0.0, 0.0)
    np.testing.assert_array_equal(np.nan_to_num(back.z), np.nan_to_num(hmap.z))


@pytest.mark.parametrize("ext", [".ply", ".laz", ".pcd", ".xyz"])
def test_heightmap_to_point_format_writes_cell_centres(tmp_path, hmap, ext):
    back = io.read(io.write(hmap, tmp_path / f"h{ext}"))
    assert len(back) == np.isfinite(hmap.z).sum()
    np.testing.assert_allclose(back.points[:, 2], hmap.height(back.points[:, 0], back.points[:, 1]), atol=1e-3)


def test_cloud_to_tif_is_rasterised(tmp_path, utm_cloud):
    back = io.read(io.write(utm_cloud, tmp_path / "c.tif", resolution=1.0))
    assert isinstance(back, HeightMap) and back.resolution == 1.0
    # z = 240 + 0.1 (x - 238900) + N(0, 0.05): cell means of ~7 points within ~4 cm of the plane.
    resid = back.z - (240.0 + 0.1 * (back.x[None, :] - 238900.0))
    assert np.sqrt(np.nanmean(resid**2)) < 0.05


def test_recentred_objects_are_written_in_world_coordinates(tmp_path, utm_cloud):
    local = utm_cloud.recentred()
    back = io.read(io.write(local, tmp_path / "c.ply"))
    np.testing.assert_array_equal(back.points, utm_cloud.points)
    npz = io.read(io.write(local, tmp_path / "c.npz"))
    assert npz.offset == local.offset
    np.testing.assert_array_equal(npz.points, local.points)


def test_npz_is_byte_identical_for_equal_maps(tmp_path, hmap):
    a = io.write(hmap, tmp_path / "a.npz").read_bytes()
    b = io.write(HeightMap(hmap.z.copy(), 0.25, hmap.origin, crs=hmap.crs), tmp_path / "b.npz").read_bytes()
    assert a == b


def test_text_reader_header_and_separators(tmp_path):
    p = tmp_path / "pts.csv"
    p.write_text("# exported by a scanner\nintensity,X,Y,Z\n7,1.0,2.0,3.0\n8,4.0,5.0,6.5\n")
    np.testing.assert_array_equal(io.read(p).points, [[1.0, 2.0, 3.0], [4.0, 5.0, 6.5]])
    p = tmp_path / "pts.txt"
    p.write_text("1 2 3 9\n4\t5\t6 9\n")
    np.testing.assert_array_equal(io.read(p).points, [[1, 2, 3], [4, 5, 6]])


def test_pcd_ascii_with_extra_fields_and_float32(tmp_path):
    p = tmp_path / "scan.pcd"
    p.write_text(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
        "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3 0.5\n4 5 6 0.7\n"
    )
    np.testing.assert_array_equal(io.read(p).points, [[1, 2, 3], [4, 5, 6]])
    # The same as PCL's binary layout (AoS, float32 + uint8 padding field).
    rec = np.array([(1.5, 2.5, 3.5, 9), (4.5, 5.5, 6.5, 9)], dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                                                    ("i", "u1")])
    q = tmp_path / "bin.pcd"
    q.write_bytes(
        b"VERSION 0.7\nFIELDS x y z i\nSIZE 4 4 4 1\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\n"
        b"POINTS 2\nDATA binary\n" + rec.tobytes()
    )
    np.testing.assert_array_equal(io.read(q).points, [[1.5, 2.5, 3.5], [4.5, 5.5, 6.5]])


def test_pcd_binary_compressed_lzf(tmp_path):
    # 2 points, fields x y z float32, stored SoA and LZF-compressed as one literal run (ctrl = len - 1).
    soa = np.array([1, 4, 2, 5, 3, 6], dtype="<f4").tobytes()
    comp = bytes([len(soa) - 1]) + soa
    p = tmp_path / "c.pcd"
    p.write_bytes(
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n"
        b"DATA binary_compressed\n" + np.array([len(comp), len(soa)], "<u4").tobytes() + comp
    )
    np.testing.assert_array_equal(io.read(p).points, [[1, 2, 3], [4, 5, 6]])


def test_lzf_back_references():
    # "abcabcabc": literal "abc" then a back reference of length 6 at distance 3 (ctrl = (6-2)<<5 | 0, off 2).
    data = bytes([2]) + b"abc" + bytes([(4 << 5) | 0, 2])
    assert lzf_decompress(data, 9) == b"abcabcabc"


@needs_real
def test_real_laz_in_utm():
    c = io.read(LAZ)
    assert len(c) == 574_092 and c.crs == "EPSG:26911"
    xmin, ymin, xmax, ymax = c.bounds
    assert 238_900 < xmin < xmax < 239_300 and 3_765_000 < ymin < ymax < 3_765_500
    assert 232.0 <= c.zrange[0] and c.zrange[1] <= 361.3
    assert c.density() == pytest.approx(11.0, rel=0.35)  # README: ~11 pts/m²
    local = c.recentred()
    assert np.all(np.abs(local.points[:, :2]) < 200)
    np.testing.assert_allclose(local.restored().points, c.points, atol=1e-6)


@needs_real
def test_real_geotiff_nodata_orientation_and_crs():
    import rasterio

    hm = io.read(TIF)
    assert hm.shape == (590, 654) and hm.resolution == 1.0 and hm.crs == "EPSG:26911"
    assert 0.25 < np.isnan(hm.z).mean() < 0.42  # "about a third" nodata
    assert np.nanmin(hm.z) > -100  # −9999 became NaN
    with rasterio.open(TIF) as src:
        rows, cols = np.nonzero(src.read(1) != src.nodata)
        pick = np.linspace(0, rows.size - 1, 50).astype(int)
        xs, ys = rasterio.transform.xy(src.transform, rows[pick], cols[pick])
        expected = src.read(1)[rows[pick], cols[pick]]
    np.testing.assert_allclose(hm.height(np.array(xs), np.array(ys)), expected, atol=1e-4)
    # Rows go +y: a row further north has a larger y.
    assert hm.y[1] > hm.y[0]
    st = hm.stats()  # no-data stays local: statistics over the surveyed third-less area are finite
    assert np.isfinite(st.roughness_mean) and 0.2 < st.nodata_fraction < 0.45


@needs_real
def test_real_hirise_npy_and_load_terrain():
    t = load_terrain(HIRISE, density=16.0)
    assert t.heightmap.shape == (120, 70) and t.heightmap.resolution == 1.0
    assert 753.0 < np.nanmin(t.heightmap.z) and np.nanmax(t.heightmap.z) < 793.0
    assert np.median(np.degrees(t.heightmap.slope())) == pytest.approx(21.0, abs=4.0)  # README: median 21°
    assert len(t.cloud) == round(16.0 * 69 * 119) and t.name == HIRISE.stem


@needs_real
def test_load_terrain_rasterises_real_laz():
    t = load_terrain(LAZ, recentre=True)
    assert t.heightmap.resolution == 0.5  # ~11 pts/m² ⇒ ≥ 1 point per 0.5 m cell
    assert np.isfinite(t.heightmap.z).all()
    x, y, z = t.cloud.points[::997].T
    assert np.median(np.abs(t.heightmap.height(x, y) - z)) < 0.15


# ---------------------------------------------------------------------- bad files
def _bad(tmp_path, name, content):
    p = tmp_path / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return p


BAD = {
    "missing": ("nothere.ply", None, "no such file"),
    "empty": ("empty.xyz", b"", "empty file"),
    "unknown extension": ("terrain.obj", "v 0 0 0\n", "unknown terrain format '.obj'"),
    "wrong columns": ("two.xyz", "1 2\n3 4\n", "expected at least 3 columns"),
    "nan": ("nan.csv", "x,y,z\n1,2,3\n4,nan,6\n", "1 of 2 points have non-finite"),
    "inf": ("inf.xyz", "1 2 inf\n", "non-finite coordinates"),
    "ragged text": ("ragged.xyz", "1 2 3\n4 5\n", "cannot read as XYZ"),
    "corrupt laz": ("bad.laz", b"LASF" + bytes(300), "cannot read as LAZ"),
    "corrupt tif": ("bad.tif", b"II*\x00garbage" * 3, "cannot read as GeoTIFF"),
    "corrupt ply": ("bad.ply", "ply\nformat ascii 1.0\nelement vertex 2\nend_header\n1 2\n", "cannot read as PLY"),
    "ply without z": ("noz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                      "end_header\n1 2\n", "PLY vertices lack z"),
    "pcd without z": ("noz.pcd", "VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\n"
                      "POINTS 1\nDATA ascii\n1 2\n", "PCD lacks field(s) z"),
    "truncated pcd": ("trunc.pcd", b"VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 10\n"
                      b"HEIGHT 1\nPOINTS 10\nDATA binary\n" + bytes(100), "truncated PCD"),
    "not a pcd": ("junk.pcd", b"\x00\x01\x02", "no DATA line"),
    "npy 3-d": ("cube.npy", None, "expected a 2-D array"),
    "npz wrong keys": ("x.npz", None, "lacks the 'z' array"),
    "all nodata npy": ("nodata.npy", None, "every cell is no-data"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_files_raise_one_line_naming_file(tmp_path, case):
    name, content, message = BAD[case]
    p = tmp_path / name
    if case == "npy 3-d":
        np.save(p, np.zeros((2, 2, 2)))
    elif case == "npz wrong keys":
        np.savez(p, kind=np.array("heightmap"), w=np.zeros((3, 3)))
    elif case == "all nodata npy":
        np.save(p, np.full((4, 5), np.nan))
    elif content is not None:
        p = _bad(tmp_path, name, content)
    with pytest.raises(TerrainFileError) as err:
        io.read(p)
    text = str(err.value)
    assert "\n" not in text and text.startswith(str(p)) and message in text


def test_truncated_laz(tmp_path, utm_cloud):
    full = io.write(utm_cloud, tmp_path / "full.laz").read_bytes()
    p = _bad(tmp_path, "cut.laz", full[: len(full) // 2])
    with pytest.raises(TerrainFileError, match="cut.laz: cannot read as LAZ"):
        io.read(p)


def test_load_terrain_bare_npy_resolution_is_its_cell_size(tmp_path):
    z = np.add.outer(np.arange(6.0), np.arange(8.0))  # z = row + col
    np.save(tmp_path / "m.npy", z)
    t = load_terrain(tmp_path / "m.npy", resolution=0.5, density=100.0)
    assert t.heightmap.resolution == 0.5 and t.heightmap.shape == (6, 8)
    assert t.heightmap.height(1.0, 0.5) == pytest.approx(2.0 + 1.0)  # col 2, row 1
    t = load_terrain(io.write(HeightMap(z, 1.0), tmp_path / "m.npz"), resolution=0.5, density=4.0)
    assert t.heightmap.resolution == 0.5 and t.heightmap.shape == (11, 15)  # other formats: resampled
