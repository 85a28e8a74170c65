"""`joulepath terrain …`: the console script in subprocesses where the real entry point matters (exit status,
no traceback), `joulepath.cli.run` in-process elsewhere (the same code path minus interpreter start-up)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import joulepath.cli.terrain  # noqa: F401  (registers the commands for in-process runs)
from joulepath.cli import run as cli_run
from joulepath.terrain import HeightMap, io

EXE = Path(sys.executable).with_name("joulepath")
REAL_LAZ = Path("/work/shared/data/real/Blanca_in_Pozo_USGS_UTM11_NAD83_all_color_cl2_SC12.laz")


def run(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=120)


def test_generate_subprocess_show_in_process(tmp_path, capsys):
    out = tmp_path / "q.npz"
    r = run("terrain", "generate", "--family", "quarry", "--size", "10", "--seed", "3", "--out", out)
    assert r.returncode == 0, r.stderr
    hm = io.read(out)
    assert isinstance(hm, HeightMap) and hm.shape == (161, 161) and hm.resolution == 0.0625
    from joulepath.terrain.families import generate

    assert hm.z.tobytes() == generate("quarry", size=10.0, seed=3).z.tobytes()
    png = tmp_path / "q.png"
    assert cli_run(["terrain", "show", str(out), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_same_seed_identical_file_and_info(tmp_path, capsys):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    for out in (a, b):
        assert cli_run(["terrain", "generate", "-f", "gravelpit", "--size", "6", "--seed", "5", "-o", str(out)]) == 0
    assert a.read_bytes() == b.read_bytes()
    capsys.readouterr()
    assert cli_run(["terrain", "info", str(a), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    st = io.read(a).stats()
    assert info["kind"] == "heightmap" and info["n_cells"] == 97 * 97 and info["resolution"] == 0.0625
    assert info["extent"]["width"] == pytest.approx(6.0)
    assert info["slope_mean_deg"] == pytest.approx(np.degrees(st.slope_mean))
    assert info["roughness_mean"] == pytest.approx(st.roughness_mean)
    assert cli_run(["terrain", "info", str(a)]) == 0
    assert "97 × 97" in capsys.readouterr().out


def test_generate_cloud_format_and_params(tmp_path, capsys):
    out = tmp_path / "r.laz"
    argv = ["terrain", "generate", "-f", "ramps", "--size", "4", "--resolution", "0.25", "-o", str(out),
            "--param", "pitch=0.2", "--param", "roll=0"]
    assert cli_run(argv) == 0
    cloud = io.read(out)
    assert len(cloud) == 17 * 17
    # z = tan(0.2) (x − 2) on the cell centres, to the LAS millimetre.
    np.testing.assert_allclose(cloud.points[:, 2], np.tan(0.2) * (cloud.points[:, 0] - 2.0), atol=6e-4)
    capsys.readouterr()
    assert cli_run(["terrain", "info", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_points"] == 289


def _make(tmp_path, name, content):
    p = tmp_path / name
    if isinstance(content, np.ndarray):
        np.save(p, content)
    elif isinstance(content, bytes):
        p.write_bytes(content)
    elif content is not None:
        p.write_text(content)
    return p


BAD_FILES = {
    "missing.ply": (None, "no such file"),
    "empty.xyz": ("", "empty file"),
    "terrain.obj": ("v 0 0 0\n", "unknown terrain format '.obj'"),
    "cols.csv": ("x,y\n1,2\n3,4\n", "expected at least 3 columns"),
    "nan.xyz": ("1 2 3\nnan 2 3\n", "non-finite"),
    "inf.npy": (np.array([[0.0, 1.0], [np.inf, 2.0]]), "infinite"),
    "corrupt.laz": (b"LASF" + bytes(200), "cannot read as LAZ"),
    "corrupt.tif": (b"II*\x00" + bytes(50), "cannot read as GeoTIFF"),
    "trunc.pcd": (b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 9\nHEIGHT 1\n"
                  b"POINTS 9\nDATA binary\n" + bytes(20), "truncated PCD"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
@pytest.mark.parametrize("command", ["info", "show"])
def test_bad_files_exit_2_with_one_line(tmp_path, capsys, name, command):
    content, message = BAD_FILES[name]
    p = _make(tmp_path, name, content)
    extra = ["--out", str(tmp_path / "x.png")] if command == "show" else []
    assert cli_run(["terrain", command, str(p), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(p) in err[0] and message in err[0], err


def test_bad_files_console_script(tmp_path):
    """The installed `joulepath` exits 2 with one line on stderr and no traceback (run concurrently)."""
    cases = {name: BAD_FILES[name] for name in ("missing.ply", "nan.xyz", "corrupt.laz")}
    procs = {}
    for name, (content, _) in cases.items():
        p = _make(tmp_path, name, content)
        procs[name] = subprocess.Popen([str(EXE), "terrain", "info", str(p)], stdout=subprocess.PIPE,
                                       stderr=subprocess.PIPE, text=True)
    out = tmp_path / "t.stl"
    procs["t.stl"] = subprocess.Popen([str(EXE), "terrain", "generate", "-f", "met", "--size", "2", "-o", str(out)],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for name, proc in procs.items():
        _, err = proc.communicate(timeout=120)
        message = cases[name][1] if name in cases else "unknown terrain format '.stl'"
        lines = err.strip().splitlines()
        assert proc.returncode == 2, (name, err)
        assert len(lines) == 1 and "Traceback" not in err, (name, err)
        assert name in lines[0] and message in lines[0], (name, err)


def test_bad_family_and_param_exit_2(capsys, tmp_path):
    assert cli_run(["terrain", "generate", "-f", "moon", "-o", str(tmp_path / "m.npz")]) == 2
    assert "unknown terrain family 'moon'" in capsys.readouterr().err
    assert cli_run(["terrain", "generate", "-f", "met", "-p", "slope", "-o", str(tmp_path / "m.npz")]) == 2
    assert "expected KEY=VALUE" in capsys.readouterr().err


@pytest.mark.skipif(not REAL_LAZ.exists(), reason="real terrain samples folder absent")
def test_info_real_laz_text(capsys):
    assert cli_run(["terrain", "info", str(REAL_LAZ)]) == 0
    out = capsys.readouterr().out
    assert "574,092" in out and "EPSG:26911" in out


def test_generate_help_names_every_family(capsys):
    from joulepath.terrain.families import FAMILIES

    assert cli_run(["terrain", "generate", "--help"]) == 0
    said = " ".join(capsys.readouterr().out.split())
    assert [f for f in FAMILIES if f not in said] == []
