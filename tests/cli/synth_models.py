"""Energy models trained on the fly for the CLI/demo tests (until the shipped ones are installed).

The data are synthetic but physical: wheel-trace grids of tilted planes (pitch ±12°, roll ±8°) and the
steady-state energy of climbing them, E_net = m·g·Δz + C_rr·m·g·L (Δz = L·tan(pitch)); consumption is the positive
part over η = 0.83, recovery the magnitude of the negative part times η_r = 1/3.33.
"""

from __future__ import annotations

import numpy as np

from joulepath.lattice import Lattice

MG = 25.0 * 9.81
L = 1.375
CRR = 0.03
ROW_S = -0.3125 + (np.arange(32) + 0.5) * 0.0625
COL_LAT = np.array([0.34375, 0.28125, 0.21875, 0.15625, -0.15625, -0.21875, -0.28125, -0.34375])


def planar_samples(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    pitch = rng.uniform(-0.21, 0.21, n)
    roll = rng.uniform(-0.14, 0.14, n)
    curvature = Lattice().curvatures[rng.integers(0, 9, n)]
    grids = (np.tan(pitch)[:, None, None] * ROW_S[None, :, None]
             + np.tan(roll)[:, None, None] * COL_LAT[None, None, :]).astype(np.float32)
    w = MG * (L * np.tan(pitch) + CRR * L)
    ec = np.maximum(w, 0.0) / 0.83
    er = np.maximum(-w, 0.0) / 3.33
    return {"grids": grids, "pitch": pitch, "roll": roll, "curvature": curvature, "ec": ec, "er": er}


def trained_models(seed: int = 0):
    """(conv1d, ramp): a Conv1D trained 3 epochs on 500 planar samples and a RampModel fitted on 200."""
    from joulepath.models import Conv1DEnergyModel, RampModel

    d = planar_samples(500, seed)
    conv = Conv1DEnergyModel(epochs=3, learning_rate=1e-3, seed=seed).fit(d["grids"], d["ec"], d["er"])
    ramp = RampModel().fit(d["pitch"][:200], d["roll"][:200], d["curvature"][:200], d["ec"][:200], d["er"][:200])
    return conv, ramp
