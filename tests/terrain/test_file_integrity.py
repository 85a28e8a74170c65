"""Terrain files lose nothing and say when they disagree with themselves (issue 15).

- Every writer replaces its file atomically: a writer failing part-way leaves the previous file byte for byte.
- Declared and actual sizes are compared: PLY element counts, PCD ``POINTS`` / ``WIDTH × HEIGHT`` (ascii, binary,
  binary_compressed), the LAS header's point count, NPY shapes, NPZ metadata arrays, GeoTIFF data; a mismatch is
  a `TerrainFileError` naming the file.
- A map the project exported as a cloud reads back at its own resolution (the density estimate clips edge cells).
"""

from __future__ import annotations

import dataclasses
import errno
import struct
from pathlib import Path

import numpy as np
import pytest

from joulepath.errors import TerrainFileError
from joulepath.fileio import OutputError
from joulepath.terrain import HeightMap, PointCloud, auto_resolution, families, io, sample_cloud
from joulepath.terrain.formats import extensions, lookup, registry


def _cloud(n: int = 100) -> PointCloud:
    return PointCloud(np.random.default_rng(0).uniform(0.0, 5.0, (n, 3)))


def _map() -> HeightMap:
    xx, yy = np.meshgrid(np.arange(12) * 0.5, np.arange(9) * 0.5)
    return HeightMap(0.1 * xx + 0.05 * yy, 0.5, (0.0, 0.0))


def _damaged(path: Path) -> str:
    with pytest.raises(TerrainFileError) as exc:
        io.read(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg
    return msg


# --------------------------------------------------------------------------------------------------- atomic writes


@pytest.mark.parametrize("ext", extensions())
@pytest.mark.parametrize("fault", [OSError(errno.ENOSPC, "No space left on device"), RuntimeError("writer bug")])
def test_a_writer_failing_part_way_leaves_the_old_file(tmp_path, monkeypatch, ext, fault):
    path = tmp_path / f"terrain{ext}"
    io.write(_map(), path)
    before = path.read_bytes()
    fmt = lookup(path)
    seen = []

    def half_then_fail(obj, tmp, binary):
        seen.append(tmp)
        fmt.write(obj, tmp, binary)  # the whole file, under its temporary name …
        data = tmp.read_bytes()
        tmp.write_bytes(data[: len(data) // 2])  # … then the disk fills half-way through
        raise fault

    monkeypatch.setitem(registry._FORMATS, ext, dataclasses.replace(fmt, write=half_then_fail))
    other = HeightMap(_map().z + 1.0, 0.5, (0.0, 0.0))
    with pytest.raises(OutputError if isinstance(fault, OSError) else RuntimeError) as exc:
        io.write(other, path)
    if isinstance(fault, OSError):
        assert str(exc.value) == f"{path}: no space left on the device; nothing was overwritten"
    assert path.read_bytes() == before  # the previous terrain, byte for byte
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temporary left behind
    # the writer got a temporary beside the file that ends in the file's own suffix (np.save, laspy pick by it)
    assert seen[0].parent == tmp_path and seen[0].suffix == ext and seen[0] != path
    monkeypatch.undo()
    io.write(other, path)  # the same write without the fault replaces it
    assert path.read_bytes() != before and sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_writing_onto_a_directory_or_under_a_file_is_an_output_error(tmp_path):
    (tmp_path / "d.ply").mkdir()
    with pytest.raises(OutputError, match="is a directory"):
        io.write(_cloud(), tmp_path / "d.ply")
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="not a directory"):
        io.write(_cloud(), tmp_path / "f" / "x.ply")


# --------------------------------------------------------------------------------------------------- self-consistency


@pytest.mark.parametrize("binary", [True, False])
def test_ply_with_more_rows_than_its_header_declares(tmp_path, binary):
    path = tmp_path / "t.ply"
    io.write(_cloud(), path, binary=binary)
    raw = path.read_bytes()
    assert len(io.read(path)) == 100
    if binary:
        path.write_bytes(raw + raw[-24 * 5 :])  # five more float64 x y z rows
        assert "PLY holds more data than its header declares" in _damaged(path)
        assert "('vertex' 100)" not in _damaged(path) and "100 'vertex'" in _damaged(path)
        path.write_bytes(raw[:-7])
        assert "cannot read as PLY" in _damaged(path)  # too little: plyfile's own words
    else:
        path.write_bytes(raw.replace(b"element vertex 100", b"element vertex 60"))  # a hand-edited header
        assert "PLY header declares 60 rows (60 'vertex') but the file holds 100 data lines" in _damaged(path)


def test_binary_ply_with_faces_and_trailing_data(tmp_path):
    from plyfile import PlyData, PlyElement

    v = np.zeros(5, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    v["x"] = np.arange(5.0)
    faces = np.empty(2, dtype=[("vertex_indices", "O")])
    faces["vertex_indices"] = [np.array([0, 1, 2], dtype="i4"), np.array([1, 2, 3], dtype="i4")]
    path = tmp_path / "mesh.ply"
    PlyData([PlyElement.describe(v, "vertex"), PlyElement.describe(faces, "face")]).write(str(path))
    raw = path.read_bytes()
    np.testing.assert_array_equal(io.read(path).points[:, 0], np.arange(5.0))  # faces are ignored
    path.write_bytes(raw + bytes(7))
    assert f"PLY holds more data than its header declares: its elements end at byte {len(raw)}, the file at " \
           f"{len(raw) + 7}" in _damaged(path)


def test_pcd_points_and_width_height_must_agree(tmp_path):
    path = tmp_path / "t.pcd"
    io.write(_cloud(), path, binary=True)
    raw = path.read_bytes()
    path.write_bytes(raw.replace(b"WIDTH 100", b"WIDTH 90"))
    assert "PCD header says POINTS 100 but WIDTH × HEIGHT = 90 × 1 = 90" in _damaged(path)
    path.write_bytes(raw.replace(b"POINTS 100", b"POINTS 80").replace(b"WIDTH 100", b"WIDTH 80"))
    assert "PCD holds more data than its header declares: 80 points need 1920 bytes, found 2400" in _damaged(path)
    path.write_bytes(raw[:-24])
    assert "truncated PCD: 100 points need 2400 bytes of data, found 2376" in _damaged(path)


def test_pcd_ascii_line_count_must_match(tmp_path):
    path = tmp_path / "t.pcd"
    io.write(_cloud(), path, binary=False)
    raw = path.read_bytes()
    path.write_bytes(raw + b"1 2 3\n4 5 6\n")
    assert "PCD header says 100 points but the data holds 102 lines" in _damaged(path)
    path.write_bytes(raw.rsplit(b"\n", 3)[0] + b"\n")  # the last two points cut off
    assert "PCD header says 100 points but the data holds 98 lines" in _damaged(path)


def test_pcd_binary_compressed_with_trailing_bytes(tmp_path):
    # one point x y z float32, stored uncompressed as one LZF literal run (control byte 11 = 12 literal bytes)
    data = np.array([1.0, 2.0, 3.0], dtype="<f4").tobytes()
    block = bytes([len(data) - 1]) + data
    head = (b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n"
            b"DATA binary_compressed\n")
    body = struct.pack("<II", len(block), len(data)) + block
    path = tmp_path / "c.pcd"
    path.write_bytes(head + body)
    np.testing.assert_array_equal(io.read(path).points, [[1.0, 2.0, 3.0]])
    path.write_bytes(head + body + b"\x00" * 16)
    assert "PCD holds 16 bytes after its 13-byte compressed block" in _damaged(path)


def test_las_header_point_count_against_its_records(tmp_path):
    path = tmp_path / "t.las"
    io.write(_cloud(), path)
    raw = path.read_bytes()
    path.write_bytes(raw[:-30])  # the last 30-byte record cut off
    assert "LAS header declares 100 points but the file holds 99 records" in _damaged(path)
    path.write_bytes(raw[:-10])  # cut inside a record
    assert "cannot read as LAS" in _damaged(path)
    # a hand-edited header declaring 60 of the 100 records (LAS 1.4: legacy uint32 at 107, uint64 at 247)
    edited = bytearray(raw)
    edited[107:111] = struct.pack("<I", 60)
    edited[247:255] = struct.pack("<Q", 60)
    path.write_bytes(bytes(edited))
    msg = _damaged(path)
    assert "LAS header declares 60 points of 30 bytes ending at byte" in msg and f"{len(raw)} bytes" in msg


def test_npy_shape_against_its_data_and_npz_metadata(tmp_path):
    path = tmp_path / "t.npy"
    io.write(_cloud(), path)
    raw = path.read_bytes()
    path.write_bytes(raw + bytes(48))
    assert "NPY holds more data than its header declares: shape (100, 3) of float64 needs 2400 bytes, found " \
           "2448" in _damaged(path)
    path.write_bytes(raw[:-8])
    assert "truncated NPY: shape (100, 3) of float64 needs 2400 bytes, found 2392" in _damaged(path)
    hm = _map()
    npz = tmp_path / "m.npz"
    for key, value, words in [("origin", np.zeros(3), "'origin' must be 2 numbers, got an array of shape (3,)"),
                              ("resolution", np.array(-0.5), "'resolution' must be a positive cell size"),
                              ("resolution", np.array([0.5, 0.5]), "'resolution' must be a number"),
                              ("offset", np.array([0.0, np.nan, 0.0]), "'offset' holds a non-finite value")]:
        arrays = {"kind": np.array("heightmap"), "z": hm.z, "resolution": np.array(0.5), "origin": np.zeros(2),
                  "crs": np.array(""), "offset": np.zeros(3)}
        arrays[key] = value
        np.savez(npz, **arrays)
        assert words in _damaged(npz)


def _tiff_tag_edited(raw: bytes, tag: int, value: int) -> bytes:
    """``raw`` (little-endian classic TIFF) with the SHORT/LONG value of ``tag`` in the first directory set."""
    out = bytearray(raw)
    (ifd,) = struct.unpack_from("<I", out, 4)
    (n,) = struct.unpack_from("<H", out, ifd)
    for i in range(n):
        t, typ, _count = struct.unpack_from("<HHI", out, ifd + 2 + 12 * i)
        if t == tag:
            struct.pack_into("<H" if typ == 3 else "<I", out, ifd + 2 + 12 * i + 8, value)
            return bytes(out)
    raise AssertionError(f"no tag {tag}")


def test_geotiff_size_against_its_strips(tmp_path):
    path = tmp_path / "t.tif"
    hm = families.generate("met", size=4.0, resolution=0.0625, seed=0)
    io.write(hm, path)
    raw = path.read_bytes()
    np.testing.assert_array_equal(io.read(path).z, hm.z)
    # ImageLength edited down by 10 rows: GDAL alone reads 55 of the 65 rows and says nothing
    path.write_bytes(_tiff_tag_edited(raw, 257, hm.shape[0] - 10))
    assert "GeoTIFF declares 65 × 55 cells in 4 strips, but holds 5" in _damaged(path)
    for cut in (len(raw) // 2, len(raw) - 64):
        path.write_bytes(raw[:cut])
        assert "cannot read as GeoTIFF" in _damaged(path)  # GDAL's own error, as before
    path.write_bytes(_tiff_tag_edited(raw, 257, hm.shape[0] + 20))  # more rows than the strips hold: GDAL fails
    assert "cannot read as GeoTIFF" in _damaged(path)


# --------------------------------------------------------------------------------------------------- auto resolution


@pytest.mark.parametrize("size", [3.0, 10.0, 25.0])
def test_an_exported_map_reads_back_at_its_resolution(tmp_path, size):
    """``terrain generate … --out x.ply`` at 6.25 cm, read back: 6.25 cm (the edge cells once made it 12.5 cm)."""
    from joulepath.cli import run

    path = tmp_path / "x.ply"
    assert run(["terrain", "generate", "--family", "met", "--size", str(size), "--resolution", "0.0625",
                "--out", str(path)]) == 0
    cloud = io.read(path)
    assert auto_resolution(cloud.density()) == pytest.approx(0.0625, rel=0.05)
    back = io.load_terrain(path).heightmap
    want = families.generate("met", size=size, resolution=0.0625, seed=0)
    assert back.resolution == pytest.approx(0.0625, rel=0.05) and back.shape == want.shape
    np.testing.assert_allclose(back.z, want.z, atol=1e-9)  # cell centres land back on their cells


@pytest.mark.parametrize("resolution", [0.125, 0.25, 0.5])
@pytest.mark.parametrize("size", [4.0, 16.0])
def test_coarser_exports_and_sampled_clouds_keep_their_resolution(tmp_path, resolution, size):
    hm = families.generate("ramps", size=size, resolution=resolution, seed=2)
    path = io.write(hm, tmp_path / "x.pcd")
    assert io.load_terrain(path).heightmap.resolution == pytest.approx(resolution, rel=0.05)
    # a sensor-like cloud drawn at one point per cell, seeded: within the estimate's scatter of the same answer
    cloud = sample_cloud(families.generate("ramps", size=size, resolution=0.0625, seed=2),
                         density=1.0 / resolution**2, seed=7)
    assert auto_resolution(cloud.density()) == pytest.approx(resolution, rel=0.05)


# --------------------------------------------------------------------------------------------------- fuzz

FUZZ_EXAMPLES = 40
"""Damaged files tried per format by `test_damaged_files_are_read_whole_or_refused_in_one_line`."""

def _fuzz_originals(tmp: Path) -> dict[str, bytes]:
    """The same 60-point cloud (a 12 × 9 map for GeoTIFF) in every format, binary and ASCII where both exist."""
    out = {}
    for ext in extensions():
        for binary in (True, False) if ext in (".ply", ".pcd") else (True,):
            p = tmp / f"orig{'' if binary else '-ascii'}{ext}"
            io.write(_map() if lookup(p).holds == "map" else _cloud(60), p, binary=binary)
            out[p.name] = p.read_bytes()
    return out


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    return _fuzz_originals(tmp_path_factory.mktemp("fuzz-originals"))


def test_damaged_files_are_read_whole_or_refused_in_one_line(originals, tmp_path):
    """Hypothesis cuts, extends and overwrites bytes of every format's file: `io.read` either refuses with one
    `TerrainFileError` line naming the file, or returns finite data of a plausible size — never another
    exception, never a cloud longer than the file could hold."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    names = sorted(originals)
    tried = []

    @settings(max_examples=FUZZ_EXAMPLES * len(names), deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(name=st.sampled_from(names), op=st.sampled_from(["cut", "extend", "overwrite"]),
           where=st.floats(0.0, 1.0), junk=st.binary(min_size=1, max_size=64))
    def check(name, op, where, junk):
        raw = originals[name]
        at = int(where * len(raw))
        data = {"cut": raw[:at], "extend": raw + junk, "overwrite": raw[:at] + junk + raw[at + len(junk):]}[op]
        path = tmp_path / name.replace("orig", "damaged")
        path.write_bytes(data)
        tried.append(name)
        try:
            obj = io.read(path)
        except TerrainFileError as exc:
            msg = str(exc)
            assert msg.startswith(f"{path}: ") and "\n" not in msg
            return
        if isinstance(obj, PointCloud):
            assert np.all(np.isfinite(obj.points)) and 1 <= len(obj) <= max(60, len(data))
        else:
            assert obj.z.ndim == 2 and not np.isinf(obj.z).any()

    check()
    assert len(tried) >= FUZZ_EXAMPLES * len(names) // 2, len(tried)
