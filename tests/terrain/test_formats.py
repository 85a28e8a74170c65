"""The format registry behind `joulepath.terrain.io`: one module per format, looked up by extension."""

from pathlib import Path

import numpy as np
import pytest

from joulepath.errors import TerrainFileError
from joulepath.terrain import HeightMap, PointCloud, io
from joulepath.terrain.formats import Format, extensions, lookup, registry

# extension → (module, what it holds); the order is the registration order error messages list.
EXPECTED = {
    ".ply": ("ply", "cloud"), ".las": ("las", "cloud"), ".laz": ("las", "cloud"), ".xyz": ("text", "cloud"),
    ".csv": ("text", "cloud"), ".txt": ("text", "cloud"), ".pcd": ("pcd", "cloud"), ".tif": ("geotiff", "map"),
    ".tiff": ("geotiff", "map"), ".npy": ("npy", "either"), ".npz": ("npy", "either"),
    ".bag": ("rosbag", "cloud"), ".mcap": ("rosbag", "cloud"), ".db3": ("rosbag", "cloud"),
}
# Coordinate quantum [m] of each writer: LAS/LAZ store int32 millimetres, the rest are exact.
QUANTUM = {".las": 5e-4, ".laz": 5e-4}


def test_every_format_is_registered_by_its_own_module():
    assert extensions() == tuple(EXPECTED)
    for ext, (module, holds) in EXPECTED.items():
        fmt = lookup(Path(f"terrain{ext.upper()}"))  # extensions are case-insensitive
        assert fmt.extension == ext and fmt.holds == holds
        assert fmt.read.__module__ == fmt.write.__module__ == f"joulepath.terrain.formats.{module}"


@pytest.mark.parametrize("ext", list(EXPECTED))
def test_each_registered_writer_and_reader_round_trip(tmp_path, ext):
    """Through the registry entry itself: a ramp z = 0.1 x + 0.05 y on a 0.5 m grid comes back as written."""
    xx, yy = np.meshgrid(np.arange(7) * 0.5, np.arange(5) * 0.5)
    hm = HeightMap(0.1 * xx + 0.05 * yy, 0.5, (0.0, 0.0))
    fmt = lookup(tmp_path / f"t{ext}")
    obj = hm if fmt.holds in ("map", "either") else PointCloud(hm.cell_centres())
    path = tmp_path / f"t{ext}"
    fmt.write(obj, path, True)
    back = fmt.read(path, 0.5)
    if isinstance(obj, HeightMap):
        assert isinstance(back, HeightMap) and back.resolution == 0.5
        np.testing.assert_allclose(back.z, hm.z, rtol=0, atol=1e-15)
        assert back.origin == pytest.approx(hm.origin, abs=1e-12)
    else:
        assert isinstance(back, PointCloud)
        assert np.max(np.abs(back.points - obj.points)) <= QUANTUM.get(ext, 0.0)


@pytest.mark.parametrize("name", ["terrain.obj", "terrain", "terrain.PLY.bak"])
def test_unknown_extension_is_one_line_naming_file_and_formats(tmp_path, name):
    path = tmp_path / name
    path.write_text("v 0 0 0\n")
    for call in (lambda: io.read(path), lambda: io.write(HeightMap(np.zeros((2, 2)), 1.0), path)):
        with pytest.raises(TerrainFileError) as err:
            call()
        msg = str(err.value)
        assert msg.startswith(f"{path}: unknown terrain format ") and "\n" not in msg
        assert msg.endswith("(supported: " + " ".join(EXPECTED) + ")")


def test_a_registered_format_is_read_and_written_by_io(tmp_path, monkeypatch):
    """A new format needs only a `register` call: io.read/io.write validate, convert and dispatch to it."""

    def read_hgt(path, resolution):
        z = np.frombuffer(path.read_bytes(), dtype="<f4").reshape(3, 4)
        return HeightMap(z.astype(np.float64), resolution or 2.0)

    def write_hgt(hm, path, binary):
        path.write_bytes(np.ascontiguousarray(hm.z, dtype="<f4").tobytes())

    monkeypatch.setattr(registry, "_FORMATS", dict(registry._FORMATS))  # restored after the test
    registry.register(Format(".hgt", "HGT", "map", read_hgt, write_hgt))
    z = np.arange(12.0).reshape(3, 4) * 0.25
    # A re-centred map is written in world coordinates (io restores it before the writer sees it).
    local = HeightMap(z, 2.0).recentred()
    path = io.write(local, tmp_path / "a.hgt")
    back = io.read(path)
    np.testing.assert_array_equal(back.z, z)
    assert back.resolution == 2.0
    io.write(HeightMap(np.full((3, 4), np.inf), 2.0), tmp_path / "inf.hgt")
    with pytest.raises(TerrainFileError, match=r"inf\.hgt: 12 cells hold infinite elevations"):
        io.read(tmp_path / "inf.hgt")


def test_register_rejects_an_extension_without_dot():
    with pytest.raises(ValueError, match="must start with a dot"):
        registry.register(Format("hgt", "HGT", "map", None, None))  # type: ignore[arg-type]
