"""`AdaptiveEnergyModel`: the closed-form Bayesian update is exact, and with no data it is the prior."""

from __future__ import annotations

import numpy as np
import pytest

from joulepath.features.edges import EdgeBatch
from joulepath.models.adaptive import AdaptiveEnergyModel, default_basis, net_basis
from joulepath.models.base import EnergyPrediction


class PoseModel:
    """Predicts E_c = 2·x + 5 [J], E_r = 0.5·|y| [J] from the start pose (no features needed)."""

    name = "pose"

    def predict(self, edges: EdgeBatch) -> EnergyPrediction:
        x, y = edges.poses[:, 0], edges.poses[:, 1]
        return EnergyPrediction(2.0 * x + 5.0, 0.5 * np.abs(y))


def _edges(rng: np.random.Generator, n: int) -> EdgeBatch:
    poses = np.column_stack([rng.uniform(0, 10, n), rng.uniform(-5, 5, n), rng.uniform(-np.pi, np.pi, n)])
    return EdgeBatch(poses, rng.integers(0, 9, n), terrain=None)  # type: ignore[arg-type]


def _pose_basis(edges: EdgeBatch, prediction: EnergyPrediction) -> np.ndarray:
    return np.column_stack([np.ones(len(edges)), edges.poses[:, 0], edges.poses[:, 1]])


def test_update_matches_closed_form_posterior_on_linear_gaussian_toy():
    rng = np.random.default_rng(0)
    base = PoseModel()
    w_true = np.array([3.0, -0.7, 0.4])
    sigma, prior_std = 2.0, np.array([5.0, 1.0, 0.5])
    edges = _edges(rng, 40)
    phi = _pose_basis(edges, base.predict(edges))
    y = base.predict(edges).net + phi @ w_true + sigma * rng.standard_normal(40)
    # closed form (Bishop PRML 3.50-3.51), written independently of the implementation
    s0_inv = np.diag(1.0 / prior_std**2)
    s_n = np.linalg.inv(s0_inv + phi.T @ phi / sigma**2)
    m_n = s_n @ (phi.T @ (y - base.predict(edges).net) / sigma**2)

    batch = AdaptiveEnergyModel(base, noise_std=sigma, prior_std=prior_std, basis=_pose_basis).update(edges, y)
    np.testing.assert_allclose(batch.mean_, m_n, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(batch.cov_, s_n, rtol=1e-9, atol=1e-14)
    # edge by edge (in two uneven chunks and singly) is the same posterior
    seq = AdaptiveEnergyModel(base, noise_std=sigma, prior_std=prior_std, basis=_pose_basis)
    for i in range(40):
        seq.update(edges.subset(np.array([i])), y[i : i + 1])
    np.testing.assert_allclose(seq.mean_, m_n, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(seq.cov_, s_n, rtol=1e-8, atol=1e-12)
    assert seq.n_updates_ == 40
    # predictive distribution of new edges: N(net + φ m_n, σ² + φ S_n φᵀ)
    new = _edges(rng, 7)
    p_new = _pose_basis(new, base.predict(new))
    mean, var, _ = batch.predict_net(new)
    np.testing.assert_allclose(mean, base.predict(new).net + p_new @ m_n, rtol=1e-10)
    np.testing.assert_allclose(var, sigma**2 + np.einsum("ij,jk,ik->i", p_new, s_n, p_new), rtol=1e-10)
    # and the posterior concentrates on the truth with enough data
    many = _edges(rng, 4000)
    pm = _pose_basis(many, base.predict(many))
    ym = base.predict(many).net + pm @ w_true + sigma * rng.standard_normal(4000)
    big = AdaptiveEnergyModel(base, noise_std=sigma, prior_std=prior_std, basis=_pose_basis).update(many, ym)
    np.testing.assert_allclose(big.mean_, w_true, atol=0.15)


@pytest.mark.parametrize("basis", [default_basis, net_basis, _pose_basis])
def test_update_with_relative_noise_matches_the_heteroscedastic_closed_form(basis):
    """With the relative noise κ·|net| the measurement noise is D = diag(σ² + τ² + κ²·net²): the posterior is the
    weighted closed form, for the default basis, `net_basis` and a custom one."""
    rng = np.random.default_rng(5)
    base = PoseModel()
    edges = _edges(rng, 25)
    p = base.predict(edges)
    phi = basis(edges, p)
    y = 1.3 * p.net + 2.0 + rng.normal(0, 2.0, 25)
    sigma, tau, kappa = 2.0, 1.5, 0.3
    prior_std = np.full(phi.shape[1], 4.0)
    d_inv = 1.0 / (sigma**2 + tau**2 + (kappa * p.net) ** 2)
    s_n = np.linalg.inv(np.diag(1.0 / prior_std**2) + (phi * d_inv[:, None]).T @ phi)
    m_n = s_n @ (phi.T @ (d_inv * (y - p.net)))
    ad = AdaptiveEnergyModel(base, noise_std=sigma, extra_std=tau, relative_std=kappa, prior_std=prior_std,
                             basis=basis, k=phi.shape[1]).update(edges, y)
    np.testing.assert_allclose(ad.mean_, m_n, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ad.cov_, s_n, rtol=1e-9, atol=1e-14)
    new = _edges(rng, 6)
    pn = base.predict(new)
    qn = basis(new, pn)
    mean, var, _ = ad.predict_net(new)
    np.testing.assert_allclose(mean, pn.net + qn @ m_n, rtol=1e-10)
    np.testing.assert_allclose(var, sigma**2 + tau**2 + (kappa * pn.net) ** 2
                               + np.einsum("ij,jk,ik->i", qn, s_n, qn), rtol=1e-10)
    # and with no data it is the prior, whatever the basis
    prior = AdaptiveEnergyModel(base, noise_std=sigma, extra_std=tau, relative_std=kappa, prior_std=prior_std,
                                basis=basis, k=phi.shape[1])
    np.testing.assert_array_equal(prior.predict(new).net, pn.net)
    np.testing.assert_allclose(prior.predict_net(new)[1], sigma**2 + tau**2 + (kappa * pn.net) ** 2
                               + qn**2 @ prior_std**2, rtol=1e-12)


def test_no_data_is_the_prior_and_reset_returns_to_it():
    rng = np.random.default_rng(1)
    base = PoseModel()
    edges = _edges(rng, 12)
    ad = AdaptiveEnergyModel(base, noise_std=3.0, prior_std=0.5)
    p, q = base.predict(edges), ad.predict(edges)
    np.testing.assert_array_equal(q.energy_consumed, p.energy_consumed)
    np.testing.assert_array_equal(q.energy_recovered, p.energy_recovered)
    _, var, _ = ad.predict_net(edges)
    phi = default_basis(edges, p)
    np.testing.assert_allclose(var, 9.0 + 0.25 * np.sum(phi**2, axis=1), rtol=1e-12)
    ad.update(edges, p.net + 4.0)
    assert not np.allclose(ad.predict(edges).net, p.net)
    ad.reset()
    np.testing.assert_array_equal(ad.predict(edges).net, p.net)
    assert ad.n_updates_ == 0


def test_payload_like_scaling_is_learned_and_energies_stay_non_negative():
    """A rover 50 % heavier consumes about 1.5× what the prior model predicts: the default basis learns it."""
    rng = np.random.default_rng(2)
    base = PoseModel()
    train = _edges(rng, 20)
    p = base.predict(train)
    measured = 1.5 * p.energy_consumed - p.energy_recovered + rng.normal(0, 1.0, 20)
    ad = AdaptiveEnergyModel(base, noise_std=1.0).update(train, measured)
    test = _edges(rng, 50)
    pt = base.predict(test)
    truth = 1.5 * pt.energy_consumed - pt.energy_recovered
    err_prior = np.mean(np.abs(pt.net - truth))
    err_adapted = np.mean(np.abs(ad.predict(test).net - truth))
    assert err_adapted < 0.2 * err_prior
    q = ad.predict(test)
    assert np.all(q.energy_consumed >= 0) and np.all(q.energy_recovered >= 0)
    mean, _, _ = ad.predict_net(test)
    np.testing.assert_allclose(q.net, mean, rtol=1e-12)


@pytest.mark.parametrize(("scale", "offset"), [(1.48, 0.0), (1.0, 16.0)])
def test_net_basis_learns_a_payload_scale_and_a_rolling_offset(scale, offset):
    """A 12 kg payload scales the whole net energy (gravity and rolling work ∝ mass: ×1.48 for 25 → 37 kg); three
    times the rolling resistance adds 2·Crr·m·g·L/η ≈ 16 J to every 1.375 m edge. `net_basis` with its prior
    (k = 2) learns either from 20 edges to within a fifth of the unadapted error."""
    rng = np.random.default_rng(6)
    base = PoseModel()
    train, test = _edges(rng, 20), _edges(rng, 50)
    p, pt = base.predict(train), base.predict(test)
    ad = AdaptiveEnergyModel(base, noise_std=3.0, basis=net_basis, relative_std=0.3)
    assert ad.mean_.shape == (2,)
    ad.update(train, scale * p.net + offset + rng.normal(0, 3.0, 20))
    truth = scale * pt.net + offset
    assert np.mean(np.abs(ad.predict(test).net - truth)) < 0.2 * np.mean(np.abs(pt.net - truth))


def test_faulted_measurements_are_skipped_and_shapes_checked():
    rng = np.random.default_rng(3)
    base = PoseModel()
    edges = _edges(rng, 5)
    ad = AdaptiveEnergyModel(base).update(edges, np.full(5, np.nan))
    assert ad.n_updates_ == 0
    ad.update(edges, np.array([1.0, np.nan, 2.0, 3.0, 4.0]))
    assert ad.n_updates_ == 4
    with pytest.raises(ValueError, match="measurements"):
        ad.update(edges, np.ones(3))


def test_default_prior_with_extra_noise_and_a_stored_posterior_round_trips():
    """With no data the default model is the wrapped one with variance σ² + τ² + φ S₀ φᵀ (S₀ = diag(10², 5², 5²));
    `load_state` of `state` continues from the same posterior."""
    from joulepath.models.adaptive import DEFAULT_PRIOR_STD

    rng = np.random.default_rng(4)
    base = PoseModel()
    edges = _edges(rng, 9)
    ad = AdaptiveEnergyModel(base, noise_std=3.0, extra_std=4.0)
    p = base.predict(edges)
    np.testing.assert_array_equal(ad.predict(edges).net, p.net)
    _, var, _ = ad.predict_net(edges)
    phi = default_basis(edges, p)
    np.testing.assert_allclose(var, 25.0 + phi**2 @ DEFAULT_PRIOR_STD**2, rtol=1e-12)
    ad.update(edges, 1.4 * p.energy_consumed - p.energy_recovered)
    again = AdaptiveEnergyModel(base, noise_std=3.0, extra_std=4.0).load_state(ad.state())
    new = _edges(rng, 4)
    np.testing.assert_allclose(again.predict_net(new)[0], ad.predict_net(new)[0], rtol=1e-10)
    np.testing.assert_allclose(again.predict_net(new)[1], ad.predict_net(new)[1], rtol=1e-10)
    assert again.n_updates_ == 9


def test_a_large_negative_correction_never_takes_the_net_energy_below_the_physics_floor():
    """Measured energies far below the prediction pull the posterior mean down; uphill on a 10 % plane the corrected
    prediction stops at the floor (≈ 35 J) instead of going below it, and passes `check_energy_model`."""
    from models_synth import plane_terrain

    from joulepath.models import check_energy_model
    from joulepath.models.base import net_floor

    terrain = plane_terrain(size=8.0, slope=0.1)
    up = EdgeBatch(np.tile([3.0, 4.0, 0.0], (9, 1)), np.arange(9), terrain)

    class Constant:
        name = "constant"

        def predict(self, edges: EdgeBatch) -> EnergyPrediction:
            return EnergyPrediction(np.full(len(edges), 60.0), np.zeros(len(edges)))

    model = AdaptiveEnergyModel(Constant(), noise_std=1.0, prior_std=np.array([100.0]),
                                basis=lambda e, p: np.ones((len(e), 1)), k=1)
    model.update(up, np.full(9, -40.0))
    mean, _, _ = model.predict_net(up)
    floor = net_floor(up)
    assert (mean < floor - 20.0).all()  # the unclamped posterior mean is far below the floor
    np.testing.assert_allclose(model.predict(up).net, floor, rtol=1e-9)
    np.testing.assert_allclose(model.predict_distribution(up)[0].net, floor, rtol=1e-9)
    check_energy_model(model, up)
