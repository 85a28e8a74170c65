"""Fixtures shared by the Table II tests."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def ramp_bench(tmp_path_factory):
    """A 10 m map rising 5° towards +x and a hand-made RampModel (a 25 kg rover, the paper's constants)."""
    from joulepath.models.ramp import Heuristic, RampCoefficients, RampModel
    from joulepath.terrain import HeightMap, io

    d = tmp_path_factory.mktemp("table2")
    x = np.arange(81) * 0.125
    hm = HeightMap(np.tan(np.radians(5.0)) * np.meshgrid(x, x)[0], 0.125, (0.0, 0.0))
    terrain = io.write(hm, d / "ramp5.npz")
    model = RampModel()
    model.coef_ = RampCoefficients(a_g=245.25, a_rr=4.905, a_k=0.5, s=2.0)
    model.heuristic_ = Heuristic(G_up=6.13, G_down=1.18, beta=1.90)
    return terrain, model, model.save(d / "ramp.json")
