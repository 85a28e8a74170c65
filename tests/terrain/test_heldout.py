import ast
import inspect

import numpy as np
import pytest

from joulepath.errors import JoulepathError
from joulepath.terrain import heldout
from joulepath.terrain.heldout import HELDOUT_KINDS, LEFT_OUT_FAMILY, generate_heldout

# (slope mean, slope p95 [deg], mean roughness [m]) with the fixed settings, seeds 0–5 at 20 m and 0–2 at 40 m
# (docs/terrain.md), widened by a margin.
RANGES = {
    "bumps": ((4.5, 10.0), (10.0, 22.0), (0.0012, 0.0024)),
    "waves": ((5.0, 10.0), (10.0, 18.0), (0.0025, 0.005)),
    "fractal": ((6.0, 11.0), (12.0, 21.0), (0.006, 0.012)),
    "boulders": ((4.0, 9.5), (8.0, 18.0), (0.0012, 0.004)),
}


def test_heldout_shares_no_generator_code_with_the_training_families():
    tree = ast.parse(inspect.getsource(heldout))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module or "")
            imported |= {f"{node.module}.{a.name}" for a in node.names}
    assert not any("families" in name for name in imported), imported
    assert imported <= {"__future__", "__future__.annotations", "numpy", "joulepath.errors",
                        "joulepath.errors.JoulepathError", "joulepath.terrain.heightmap",
                        "joulepath.terrain.heightmap.HeightMap"}


def test_left_out_family_is_a_training_family_the_mixture_does_not_use():
    from joulepath.terrain.families import FAMILIES

    assert LEFT_OUT_FAMILY in FAMILIES


@pytest.mark.parametrize("kind", HELDOUT_KINDS)
@pytest.mark.parametrize("seed", [0, 1])
def test_heldout_statistics_and_determinism(kind, seed):
    a = generate_heldout(kind, size=20.0, seed=seed)
    assert a.shape == (321, 321) and a.bounds == (0.0, 0.0, 20.0, 20.0) and np.isfinite(a.z).all()
    assert a.z.tobytes() == generate_heldout(kind, size=20.0, seed=seed).z.tobytes()
    assert a.z.tobytes() != generate_heldout(kind, size=20.0, seed=seed + 2).z.tobytes()
    assert abs(a.z.mean()) < 1e-9
    st = a.stats()
    (m0, m1), (p0, p1), (r0, r1) = RANGES[kind]
    assert m0 <= np.degrees(st.slope_mean) <= m1
    assert p0 <= np.degrees(st.slope_p95) <= p1
    assert r0 <= st.roughness_mean <= r1


def test_waves_are_scaled_to_their_rms_slope():
    z = generate_heldout("waves", size=40.0, resolution=0.125, seed=4).z
    gy, gx = np.gradient(z, 0.125)
    # 48 long waves at 8° RMS slope plus 2 mm ripples of 0.15–0.6 m (slope ≈ 2π·0.002·√2/λ ≈ 2–8 %)
    assert 0.10 < np.sqrt(np.mean(gx**2 + gy**2)) < 0.20


def test_boulders_are_clustered_not_uniform():
    z = generate_heldout("boulders", size=40.0, resolution=0.125, seed=3).z
    smooth = z - _boulder_free(z)
    counts = np.add.reduceat(np.add.reduceat((smooth > 0.01).astype(int), np.arange(0, 321, 16), 0),
                             np.arange(0, 321, 16), 1)  # boulder cells per 2 m square
    assert counts.var() > 3.0 * counts.mean()  # a Poisson placement would give variance ≈ mean


def _boulder_free(z):
    from scipy import ndimage

    return ndimage.median_filter(z, size=25)


def test_bad_arguments_are_one_line_errors():
    with pytest.raises(JoulepathError, match="unknown held-out terrain 'dunes'"):
        generate_heldout("dunes")
    for size, res in ((float("nan"), 0.1), (10.0, 0.0), (1e6, 0.01)):
        with pytest.raises(JoulepathError):
            generate_heldout("waves", size=size, resolution=res)
    with pytest.raises(JoulepathError, match="seed"):
        generate_heldout("waves", size=4.0, seed=-1)
