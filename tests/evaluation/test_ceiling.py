import numpy as np
import pytest

from joulepath.errors import JoulepathError
from joulepath.evaluation.ceiling import Perturbation, ceiling_r2, measure_ceiling, perturbed_starts, repeatability
from joulepath.metrics import r2


def _groups(m, k, sd_edge, sd_noise, seed=0):
    rng = np.random.default_rng(seed)
    mu = 10.0 + sd_edge * rng.standard_normal(m)
    return mu, mu[:, None] + sd_noise * rng.standard_normal((m, k))


def test_ceiling_is_the_variance_share_of_the_edges():
    # y_ij = μ_i + ε_ij: a perfect model (predicting μ_i) explains σ²_μ / (σ²_μ + σ²_ε) of the variance.
    mu, y = _groups(4000, 5, 3.0, 1.0)
    expect = 9.0 / 10.0
    assert ceiling_r2(y) == pytest.approx(expect, abs=0.01)
    # ... and that is the R² such a model scores on the drives (unbiased: k = 5 does not inflate it)
    perfect = np.broadcast_to(mu[:, None], y.shape)
    assert r2(y.ravel(), perfect.ravel()) == pytest.approx(ceiling_r2(y), abs=0.01)
    f = repeatability(y)
    assert f["sd_within"] == pytest.approx(1.0, rel=0.02) and f["sd_total"] == pytest.approx(np.sqrt(10.0), rel=0.03)
    assert f["mae_floor"] == pytest.approx(np.sqrt(2.0 / np.pi), rel=0.03)  # E|N(0, 1)|


def test_ceiling_edge_cases():
    assert ceiling_r2(np.ones((3, 4))) == 1.0
    assert np.isnan(ceiling_r2(np.ones((1, 4)))) and np.isnan(ceiling_r2(np.ones((5, 1))))
    noise_only = np.random.default_rng(1).standard_normal((3000, 5))
    assert abs(ceiling_r2(noise_only)) < 0.02  # nothing edge-specific: a perfect model explains nothing
    with pytest.raises(ValueError):
        ceiling_r2(np.ones(4))


def test_perturbed_starts_have_the_stated_spread_and_are_per_edge():
    poses = np.tile([[1.0, 2.0, 3.1]], (2000, 1))
    p = Perturbation(position_sigma=0.003, yaw_sigma=np.radians(0.5))
    s = perturbed_starts(poses, 5, p, seed=7)
    assert s.shape == (2000, 5, 3)
    d = s - poses[:, None, :]
    d[..., 2] = (d[..., 2] + np.pi) % (2 * np.pi) - np.pi
    assert np.std(d[..., 0]) == pytest.approx(0.003, rel=0.03) and np.std(d[..., 1]) == pytest.approx(0.003, rel=0.03)
    assert np.std(d[..., 2]) == pytest.approx(np.radians(0.5), rel=0.03)
    assert np.all((s[..., 2] >= -np.pi) & (s[..., 2] < np.pi))  # wrapped past ±π
    np.testing.assert_array_equal(perturbed_starts(poses[:3], 5, p, seed=7), s[:3])  # independent of the others
    with pytest.raises(JoulepathError):
        perturbed_starts(poses, 1, p, seed=0)
    with pytest.raises(JoulepathError):
        Perturbation(position_sigma=float("nan"))


def test_on_a_plane_the_ground_truth_repeats_to_a_small_fraction_of_a_joule():
    from joulepath.sim.analytic import plane_heightmap

    hm = plane_heightmap(np.radians(6.0), half=3.0, resolution=0.0625)
    res = measure_ceiling(hm, "plane6", n_edges=3, n_perturbations=2, seed=3)
    assert res.energy_consumed.shape[1] == 2 and res.energy_consumed.shape[0] >= 2
    f = res.figures()
    # a 3 mm / 0.5° start shift on a plane changes the climb by < 1 mm: the net energy repeats to well under 1 J,
    # against tens of joules between edges of different heading on a 6° slope
    assert f["total"]["sd_within"] < 0.5 and f["total"]["sd_total"] > 5.0 and f["total"]["r2_ceiling"] > 0.99
    doc = res.to_json()
    assert doc["drives"] == 2 * doc["edges"] and set(doc["targets"]) == {"consumption", "recovery", "total"}
