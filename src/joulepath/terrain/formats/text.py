"""XYZ / CSV / text (``.xyz``, ``.csv``, ``.txt``): a cloud of 3+ numeric columns, via numpy.

Columns are separated by ``,``, ``;`` or blanks; comment lines (``#``, ``//``, ``%``) and a header line are skipped,
and a header naming ``x``, ``y`` and ``z`` picks those columns (else the first three). Written with 17 significant
digits (exact round trip), comma-separated for ``.csv``, blank-separated otherwise, under an ``x y z`` header.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from joulepath.terrain.formats.registry import Format, as_cloud, fail, register
from joulepath.terrain.pointcloud import PointCloud

_NUM = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?(nan|inf|infinity)$", re.IGNORECASE)


def read_text(path: Path, resolution: float | None = None) -> PointCloud:
    """The x, y, z columns of a delimited text file as a cloud (n, 3) [m]; ``resolution`` is ignored."""
    head: list[str] = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for _ in range(200):
            line = f.readline()
            if not line:
                break
            head.append(line)
    n_header, names, delim = 0, None, None
    for line in head:
        s = line.strip()
        if not s or s.startswith(("#", "//", "%")):
            n_header += 1
            continue
        delim = "," if "," in s else (";" if ";" in s else None)
        tokens = [t.strip() for t in (s.split(delim) if delim else s.split())]
        if _NUM.match(tokens[0]):
            break
        names = [t.strip("\"' ").lower() for t in tokens]
        n_header += 1
    else:
        raise fail(path, "no numeric data line found")
    if names and all(c in names for c in "xyz"):
        cols: tuple[int, ...] = tuple(names.index(c) for c in "xyz")
    else:
        cols = (0, 1, 2)
    first = [t for t in (s.split(delim) if delim else s.split()) if t.strip()]
    if len(first) < 3:
        raise fail(path, f"expected at least 3 columns (x y z), found {len(first)} in the first data line")
    data = np.loadtxt(path, delimiter=delim, skiprows=n_header, usecols=cols, comments=("#", "//"), ndmin=2,
                      dtype=np.float64)
    return as_cloud(path, data)


def write_text(cloud: PointCloud, path: Path, binary: bool = True) -> None:
    """Write ``cloud`` as ``x y z`` text lines (``binary`` is ignored: text is always ASCII)."""
    delim = "," if path.suffix.lower() == ".csv" else " "
    np.savetxt(path, cloud.points, fmt="%.17g", delimiter=delim, header=delim.join("xyz"), comments="")


register(Format(".xyz", "XYZ", "cloud", read_text, write_text))
register(Format(".csv", "CSV", "cloud", read_text, write_text))
register(Format(".txt", "text", "cloud", read_text, write_text))
