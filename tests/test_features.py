"""RBF feature map, sigma heuristic, feature expectations and the projection step."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from agents.data.demonstrations import record_demonstrations
from agents.irl.feature_expectations import discounted_feature_sum, feature_expectations
from agents.irl.features import RBFFeatureMap, rbf_sigma
from agents.irl.projection import projection_init, projection_step
from agents.rl.rewards import LinearFeatureReward
from shepherd_phys.builtin import builtin_policy
from shepherd_phys.config import make_config


def _states(n: int = 400, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(n, 6)) * [20, 20, 5, 5, 50, 50] + 30).astype(np.float32)


def test_sigma_heuristic_hand_computed() -> None:
    centres = np.array([[0.0, 0.0], [3.0, 4.0], [1.0, 0.0], [0.0, 1.0]])
    assert rbf_sigma(centres) == pytest.approx(5.0 / np.sqrt(8.0))


def test_rbf_values_shapes_and_dtype() -> None:
    fmap = RBFFeatureMap.fit(_states(), k=20, seed=0, n_init=1)
    assert fmap.k == 20 and fmap.centres.shape == (20, 6)
    assert fmap.sigma == pytest.approx(rbf_sigma(fmap.centres))
    s = _states(7, seed=1)
    phi = fmap(s)
    assert phi.shape == (7, 20) and phi.dtype == np.float32
    assert np.all((phi >= 0) & (phi <= 1))
    assert fmap(s.astype(np.float64)).dtype == np.float64
    assert fmap(s[0]).shape == (20,)
    # exact formula on one state
    z = (s[0].astype(np.float64) - fmap.mean) / fmap.std
    expected = np.exp(-((z - fmap.centres) ** 2).sum(1) / (2 * fmap.sigma**2))
    np.testing.assert_allclose(fmap(s[0].astype(np.float64)), expected, rtol=1e-10)
    # a centre maps to 1 on its own feature
    centre_state = fmap.centres[3] * fmap.std + fmap.mean
    assert fmap(centre_state)[3] == pytest.approx(1.0)


def test_rbf_fit_is_seeded_and_round_trips() -> None:
    a = RBFFeatureMap.fit(_states(), k=10, seed=3, n_init=1)
    b = RBFFeatureMap.fit(_states(), k=10, seed=3, n_init=1)
    np.testing.assert_array_equal(a.centres, b.centres)
    c = RBFFeatureMap.from_arrays(a.to_arrays())
    np.testing.assert_array_equal(c(_states(5)), a(_states(5)))
    bad = a.to_arrays()
    bad["mean"] = bad["mean"][:3]
    with pytest.raises(ValueError):
        RBFFeatureMap.from_arrays(bad)


def test_feature_expectations_hand_computed() -> None:
    fmap = lambda s: np.asarray(s, dtype=np.float64)[:, :2]  # noqa: E731 - identity "features"
    obs = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    g = 0.5
    plain = np.array([1 + 0.25, 0.5 + 0.25])
    np.testing.assert_allclose(discounted_feature_sum(fmap, obs, g, terminated=False), plain)
    # absorbing goal: s_T repeats forever, tail = g^3 / (1 - g) * s_T = 0.25 * [1, 1]
    np.testing.assert_allclose(discounted_feature_sum(fmap, obs, g, terminated=True), plain + 0.25)
    np.testing.assert_allclose(discounted_feature_sum(fmap, obs, g, terminated=True, absorbing=False), plain)
    # goal feature: the tail goes to an extra last entry instead of onto phi(s_T)
    np.testing.assert_allclose(discounted_feature_sum(fmap, obs, g, terminated=True, goal_feature=True), [*plain, 0.25])
    np.testing.assert_allclose(discounted_feature_sum(fmap, obs, g, terminated=False, goal_feature=True), [*plain, 0.0])
    eps = [SimpleNamespace(observations=obs, terminated=False), SimpleNamespace(observations=obs[:1], terminated=False)]
    np.testing.assert_allclose(feature_expectations(fmap, eps, g), (plain + [1.0, 0.0]) / 2)


def test_projection_step_hand_computed() -> None:
    mu_e = np.array([2.0, 2.0])
    mu_bar, theta, t = projection_init(mu_e, np.array([0.0, 0.0]))
    np.testing.assert_array_equal(theta, [2.0, 2.0])
    assert t == pytest.approx(np.sqrt(8.0))
    # a = [4, 0], b = [2, 2]: a.b / a.a = 8 / 16 -> mu_bar = [2, 0]
    mu_bar, theta, t = projection_step(mu_e, mu_bar, np.array([4.0, 0.0]))
    np.testing.assert_allclose(mu_bar, [2.0, 0.0])
    np.testing.assert_allclose(theta, [0.0, 2.0])
    assert t == pytest.approx(2.0)
    # a policy equal to mu_bar adds nothing
    same, _, t2 = projection_step(mu_e, mu_bar, mu_bar)
    np.testing.assert_array_equal(same, mu_bar)
    assert t2 == pytest.approx(2.0)


def test_normalised_rbf_sums_to_one_and_is_finite_far_away() -> None:
    plain = RBFFeatureMap.fit(_states(), k=20, seed=0, n_init=1)
    norm = RBFFeatureMap.fit(_states(), k=20, seed=0, n_init=1, normalised=True)
    s = _states(7, seed=1).astype(np.float64)
    expected = plain(s) / plain(s).sum(1, keepdims=True)
    np.testing.assert_allclose(norm(s), expected, rtol=1e-9)
    far = np.full((1, 6), 1e4)  # every Gaussian underflows to 0 here
    assert plain(far).max() == 0.0
    phi = norm(far)
    assert np.isfinite(phi).all() and phi.sum() == pytest.approx(1.0)
    nearest = np.argmin(((((far - norm.mean) / norm.std) - norm.centres) ** 2).sum(1))
    assert phi[0, nearest] == pytest.approx(1.0)  # far away, a state takes its nearest centre's feature
    assert RBFFeatureMap.from_arrays(norm.to_arrays()).normalised


def test_background_feature_hand_computed() -> None:
    """Two centres 10 sigma apart in one dimension, background radius 2: a state on centre 0 splits
    its mass between centre 0 and the background as 1 : exp(-2); 20 sigma away, all of it is background."""
    fmap = RBFFeatureMap(
        np.zeros(1), np.ones(1), np.array([[0.0], [10.0]]), 1.0, normalised=True, background_radius=2.0
    )
    assert fmap.k == 2 and fmap.n_features == 3
    b = np.exp(-2.0)
    np.testing.assert_allclose(fmap(np.array([0.0])), [1 / (1 + b), np.exp(-50) / (1 + b), b / (1 + b)], rtol=1e-12)
    np.testing.assert_allclose(fmap(np.array([[5.0]])), [[np.exp(-12.5), np.exp(-12.5), b]] / (2 * np.exp(-12.5) + b))
    far = fmap(np.array([[-20.0], [1e6]]))
    assert np.isfinite(far).all() and far[:, 2] == pytest.approx([1.0, 1.0])


def test_dropped_background_fades_far_states_to_zero_features() -> None:
    """The same map without the background's feature: two features, summing to 1 / (1 + b) on
    centre 0 and to ~0 twenty sigma away."""
    fmap = RBFFeatureMap(
        np.zeros(1),
        np.ones(1),
        np.array([[0.0], [10.0]]),
        1.0,
        normalised=True,
        background_radius=2.0,
        background_feature=False,
    )
    assert fmap.n_features == 2
    b = np.exp(-2.0)
    np.testing.assert_allclose(fmap(np.array([0.0])), [1 / (1 + b), np.exp(-50) / (1 + b)], rtol=1e-12)
    far = fmap(np.array([[-20.0], [1e6]]))
    assert far.shape == (2, 2) and np.isfinite(far).all() and far.max() < 1e-70
    again = RBFFeatureMap.from_arrays(fmap.to_arrays())
    assert not again.background_feature and again.n_features == 2
    with pytest.raises(ValueError, match="needs a background_radius"):
        RBFFeatureMap(np.zeros(1), np.ones(1), np.array([[0.0], [1.0]]), 1.0, normalised=True, background_feature=False)


def test_background_feature_is_small_on_the_centres_and_round_trips() -> None:
    fmap = RBFFeatureMap.fit(_states(), k=20, seed=0, n_init=1, normalised=True, background_radius=3.0)
    phi = fmap(_states().astype(np.float64))
    assert phi.shape == (400, 21)
    np.testing.assert_allclose(phi.sum(1), 1.0)
    on_centres = fmap(fmap.centres * fmap.std + fmap.mean)  # each centre's own Gaussian is 1 there
    b = np.exp(-4.5)
    assert on_centres[:, -1].max() <= b / (1 + b)
    again = RBFFeatureMap.from_arrays(fmap.to_arrays())
    assert again.background_radius == 3.0 and np.array_equal(again(_states(5, 1)), fmap(_states(5, 1)))
    old = {k: v for k, v in fmap.to_arrays().items() if not k.startswith("background")}  # saved before them
    assert RBFFeatureMap.from_arrays(old).n_features == 20


@pytest.mark.parametrize("radius", [-1.0, float("nan"), float("inf")])
def test_background_radius_must_be_finite_and_non_negative(radius) -> None:
    with pytest.raises(ValueError, match="background_radius"):
        RBFFeatureMap(np.zeros(1), np.ones(1), np.array([[0.0], [1.0]]), 1.0, normalised=True, background_radius=radius)


def test_background_needs_a_normalised_map() -> None:
    with pytest.raises(ValueError, match="normalised"):
        RBFFeatureMap(np.zeros(1), np.ones(1), np.array([[0.0], [1.0]]), 1.0, background_radius=2.0)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("sigma", np.array([1.0, 2.0]), "sigma must be one number"),
        ("sigma", np.array(np.inf), "sigma must be finite"),
        ("background_radius", np.array([3.0, 3.0]), "background_radius must be one number"),
        ("background_radius", np.array("wide"), "background_radius must hold numbers"),
        ("mean", np.full(6, np.nan), "mean must be finite"),
        ("centres", np.array([["a"] * 6] * 20), "centres must hold numbers"),
    ],
)
def test_tampered_feature_arrays_are_refused_by_name(key, value, message) -> None:
    arrays = RBFFeatureMap.fit(_states(), k=20, seed=0, n_init=1, normalised=True).to_arrays()
    arrays[key] = value
    with pytest.raises(ValueError, match=message):
        RBFFeatureMap.from_arrays(arrays)


def test_raw_units_leave_states_unscaled() -> None:
    fmap = RBFFeatureMap.fit(_states(), k=10, seed=0, n_init=1, standardise=False)
    np.testing.assert_array_equal(fmap.mean, np.zeros(6))
    np.testing.assert_array_equal(fmap.std, np.ones(6))
    centre = fmap.centres[2]
    assert fmap(centre)[2] == pytest.approx(1.0)


def test_features_and_mu_on_two_dog_centralised_observations() -> None:
    """Fitted on (2, 8) observations of the ``multi`` team, the map scores them in that shape and
    flattened (DDPG's replay), and feature expectations are the discounted sums of its features."""
    cfg = make_config(n_dogs=2, n_sheep=5, max_steps=60)
    demos = record_demonstrations(cfg, builtin_policy("multi", cfg), n_episodes=2, seed=0, progress=False)
    fmap = RBFFeatureMap.fit(demos.observations, k=10, seed=0, n_init=1, normalised=True)
    assert fmap.obs_shape == (2, 8) and fmap.centres.shape == (10, 16)
    obs = demos.observations
    flat = obs.reshape(len(obs), -1)
    np.testing.assert_array_equal(fmap(obs), fmap(flat))
    np.testing.assert_array_equal(fmap(obs[3]), fmap(flat)[3])
    assert fmap(obs[3]).shape == (10,)
    z = (flat[3].astype(np.float64) - fmap.mean) / fmap.std
    gauss = np.exp(-((z - fmap.centres) ** 2).sum(1) / (2 * fmap.sigma**2))
    np.testing.assert_allclose(fmap(obs[3].astype(np.float64)), gauss / gauss.sum(), rtol=1e-9)
    with pytest.raises(ValueError, match="neither"):
        fmap(obs[:, :, :6])

    g = 0.9
    episodes = demos.episodes()
    by_hand = [
        (g ** np.arange(len(e.observations))) @ fmap(e.observations).astype(np.float64)
        + (g ** len(e.observations) / (1 - g) * fmap(e.observations[-1]) if e.terminated else 0.0)
        for e in episodes
    ]
    mu = feature_expectations(fmap, episodes, g)
    assert mu.shape == (10,)
    np.testing.assert_allclose(mu, np.mean(by_hand, axis=0), rtol=1e-6)
    assert feature_expectations(fmap, episodes, g, goal_feature=True).shape == (11,)

    theta = np.linspace(-1.0, 1.0, 10)
    reward = LinearFeatureReward(fmap, theta)(flat[:-1], flat[1:], np.zeros(len(flat) - 1))
    np.testing.assert_allclose(reward, fmap(flat[1:]) @ theta.astype(np.float32), rtol=1e-5)

    again = RBFFeatureMap.from_arrays(fmap.to_arrays())
    assert again.obs_shape == (2, 8)
    np.testing.assert_array_equal(again(obs), fmap(obs))
    bad = fmap.to_arrays()
    bad["obs_shape"] = np.array([2, 9])
    with pytest.raises(ValueError, match="does not hold"):
        RBFFeatureMap.from_arrays(bad)
