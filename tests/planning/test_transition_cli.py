"""`joulepath plan` prices curvature changes by default; `--per-edge` is the paper's settled-start protocol."""

from __future__ import annotations

import json

import numpy as np
import pytest
from planning_support import grid_map

from joulepath.cli import _register, run
from joulepath.lattice import Lattice
from joulepath.models.ramp import Heuristic, RampCoefficients, RampModel
from joulepath.models.transition import TransitionParams
from joulepath.terrain import io


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("transcli")
    terrain = d / "bumps.npz"
    io.write(grid_map(8.0, fn=lambda x, y: 0.08 * np.sin(1.3 * x) * np.cos(0.9 * y)), terrain)
    model = RampModel()
    model.coef_ = RampCoefficients(a_g=245.25, a_rr=4.905, a_k=0.5, s=2.0)
    model.heuristic_ = Heuristic(G_up=6.13, G_down=1.18, beta=1.90)
    ramp = model.save(d / "ramp.json")
    _register()
    return terrain, ramp


def _plan(files, tmp_path, *extra):
    terrain, ramp = files
    out = tmp_path / f"plan{len(extra)}.json"
    rc = run(["plan", "--terrain", str(terrain), "--start", "1.5,1.5,0", "--goal", "6,5.5", "--model", str(ramp),
              "--heuristic-constants", str(ramp), "--out", str(out), *extra])
    assert rc == 0
    return json.loads(out.read_text())["plans"][0]


def test_default_plan_pays_for_its_curvature_changes_per_edge_does_not(files, tmp_path):
    aware, paper = _plan(files, tmp_path), _plan(files, tmp_path, "--per-edge")
    assert aware["found"] and paper["found"]
    assert aware["transition_aware"] and not paper["transition_aware"]
    assert paper["transition_energy_j"] == 0.0
    k = Lattice().curvature(np.array(aware["primitives"]))
    expect = TransitionParams.load().energy(k[:-1], k[1:]).sum()
    assert aware["transition_energy_j"] == pytest.approx(expect, abs=1e-9)
    net = sum(e["energy_consumed"] - e["energy_recovered"] for e in aware["edges"])
    assert aware["predicted_energy"] == pytest.approx(net, rel=1e-12)  # the edges carry their transitions
