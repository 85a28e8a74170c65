"""PCD v0.7 (``.pcd``): a cloud from fields x, y, z; DATA ascii, binary or binary_compressed (LZF). Own code.

Written as float64 x y z, DATA binary or ascii.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from joulepath.terrain.formats.registry import Format, as_cloud, fail, register
from joulepath.terrain.pointcloud import PointCloud

_PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8",
              ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8"}


def read_pcd(path: Path, resolution: float | None = None) -> PointCloud:
    """The x, y, z fields of a PCD file as a cloud (n, 3) [m]; ``resolution`` is ignored."""
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise fail(path, "PCD header has no DATA line (not a PCD file, or truncated)")
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            break
    for key in ("FIELDS", "SIZE", "TYPE"):
        if key not in header:
            raise fail(path, f"PCD header lacks {key}")
    fields = [f.lower() for f in header["FIELDS"]]
    sizes = [int(v) for v in header["SIZE"]]
    types = [v.upper() for v in header["TYPE"]]
    counts = [int(v) for v in header.get("COUNT", ["1"] * len(fields))]
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise fail(path, "PCD header FIELDS, SIZE, TYPE and COUNT differ in length")
    missing = [c for c in "xyz" if c not in fields]
    if missing:
        raise fail(path, f"PCD lacks field(s) {', '.join(missing)} (has: {' '.join(fields)})")
    n = _point_count(path, header)
    kind = header["DATA"][0].lower() if header["DATA"] else ""
    names = [f if f not in fields[:i] else f"{f}_{i}" for i, f in enumerate(fields)]
    try:
        dtype = np.dtype([(nm, _PCD_TYPES[(t, s)], (c,)) if c > 1 else (nm, _PCD_TYPES[(t, s)])
                          for nm, t, s, c in zip(names, types, sizes, counts, strict=True)])
    except KeyError as exc:
        raise fail(path, f"unsupported PCD TYPE/SIZE {exc.args[0]}") from None
    body = raw[pos:]
    if kind == "ascii":
        cols = [sum(counts[:fields.index(c)]) for c in "xyz"]
        text = body.decode("ascii", errors="replace")
        lines = sum(1 for line in text.splitlines() if line.strip())
        if lines != n:
            raise fail(path, f"PCD header says {n} points but the data holds {lines} lines")
        pts = np.loadtxt(io.StringIO(text), usecols=cols, ndmin=2, dtype=np.float64)
        if pts.shape[0] != n:
            raise fail(path, f"PCD header says {n} points but the data holds {pts.shape[0]}")
    elif kind == "binary":
        need = n * dtype.itemsize
        if len(body) < need:
            raise fail(path, f"truncated PCD: {n} points need {need} bytes of data, found {len(body)}")
        if len(body) > need:
            raise fail(path, f"PCD holds more data than its header declares: {n} points need {need} bytes, "
                             f"found {len(body)}")
        rec = np.frombuffer(body[:need], dtype=dtype, count=n)
        pts = np.stack([rec[c].astype(np.float64) for c in "xyz"], axis=1)
    elif kind == "binary_compressed":
        if len(body) < 8:
            raise fail(path, "truncated PCD: binary_compressed data lacks its size words")
        csize, usize = (int(v) for v in np.frombuffer(body[:8], dtype="<u4"))
        if len(body) < 8 + csize:
            raise fail(path, f"truncated PCD: compressed block of {csize} bytes, found {len(body) - 8}")
        if len(body) > 8 + csize:
            raise fail(path, f"PCD holds {len(body) - 8 - csize} bytes after its {csize}-byte compressed block")
        data = lzf_decompress(body[8 : 8 + csize], usize)
        if len(data) != n * dtype.itemsize:
            raise fail(path, f"PCD compressed block decompresses to {len(data)} bytes, expected {n * dtype.itemsize}")
        # Fields are stored one after another (structure of arrays).
        out, off = {}, 0
        for nm, t, s, c in zip(names, types, sizes, counts, strict=True):
            size = n * s * c
            out[nm] = np.frombuffer(data[off : off + size], dtype=_PCD_TYPES[(t, s)])
            off += size
        pts = np.stack([out[names[fields.index(c)]][:: counts[fields.index(c)]].astype(np.float64) for c in "xyz"], 1)
    else:
        raise fail(path, f"unknown PCD DATA kind {kind!r} (expected ascii, binary or binary_compressed)")
    return as_cloud(path, pts)


def _point_count(path: Path, header: dict[str, list[str]]) -> int:
    """The number of points a PCD header declares: ``POINTS``, which must equal ``WIDTH × HEIGHT`` when both are
    given (`TerrainFileError` naming the file otherwise)."""
    def count(key: str) -> int | None:
        if key not in header:
            return None
        try:
            v = int(header[key][0])
        except (IndexError, ValueError):
            raise fail(path, f"PCD header {key} {' '.join(header[key])!r} is not a count") from None
        if v < 0:
            raise fail(path, f"PCD header {key} {v} is negative")
        return v

    points, width, height = count("POINTS"), count("WIDTH"), count("HEIGHT")
    organised = None if width is None else width * (1 if height is None else height)
    if points is not None and organised is not None and points != organised:
        raise fail(path, f"PCD header says POINTS {points} but WIDTH × HEIGHT = {width} × {height or 1} = "
                         f"{organised}")
    n = points if points is not None else organised
    if n is None:
        raise fail(path, "PCD header lacks POINTS (and WIDTH)")
    return n


def lzf_decompress(src: bytes, size: int) -> bytes:
    """LZF decompression (liblzf format, as PCL's binary_compressed uses) of ``src`` into ``size`` bytes."""
    out = bytearray(size)
    i = o = 0
    n = len(src)
    while i < n:
        ctrl = src[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            ln = ctrl + 1
            if i + ln > n or o + ln > size:
                raise ValueError("corrupt LZF data (literal run overflows)")
            out[o : o + ln] = src[i : i + ln]
            i += ln
            o += ln
        else:  # back reference
            ln = ctrl >> 5
            if ln == 7:
                ln += src[i]
                i += 1
            ref = o - ((ctrl & 0x1F) << 8) - src[i] - 1
            i += 1
            ln += 2
            if ref < 0 or o + ln > size:
                raise ValueError("corrupt LZF data (bad back reference)")
            for _ in range(ln):  # may overlap: copy byte by byte
                out[o] = out[ref]
                o += 1
                ref += 1
    if o != size:
        raise ValueError(f"LZF data decompressed to {o} bytes, expected {size}")
    return bytes(out)


def write_pcd(cloud: PointCloud, path: Path, binary: bool = True) -> None:
    """Write ``cloud`` as PCD v0.7 float64 x y z, DATA binary or ascii."""
    n = len(cloud)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {'binary' if binary else 'ascii'}\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        if binary:
            f.write(np.ascontiguousarray(cloud.points, dtype="<f8").tobytes())
        else:
            np.savetxt(f, cloud.points, fmt="%.17g")


register(Format(".pcd", "PCD", "cloud", read_pcd, write_pcd))
