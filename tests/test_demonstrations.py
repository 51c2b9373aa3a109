"""Demonstrations: round trip, append, and refusal of malformed or pickled files."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from agents.data.demonstrations import Demonstrations, append_episode, record_demonstrations
from shepherd_phys.builtin import builtin_policy
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.rollout import Episode, run_episodes

CONFIG = {"task": {"max_steps": 50}, "sheep": {"n_sheep": 3}}


def _episode(t: int, seed: int, success: bool = True) -> SimpleNamespace:
    rng = np.random.default_rng(seed)
    return SimpleNamespace(
        observations=rng.normal(size=(t + 1, 6)).astype(np.float32),
        actions=rng.uniform(-1, 1, size=(t, 2)).astype(np.float32),
        rewards=rng.normal(size=t).astype(np.float32),
        seed=seed,
        success=success,
    )


def test_round_trip(tmp_path) -> None:
    eps = [_episode(5, 0), _episode(3, 1, success=False)]
    demos = Demonstrations.from_episodes(eps, CONFIG, "strombom")
    path = tmp_path / "demos.npz"
    demos.save(path)
    raw = np.load(path, allow_pickle=False)
    assert raw["metadata"].dtype.kind == "U"
    loaded = Demonstrations.load(path)
    assert loaded.n_episodes == 2 and loaded.n_samples == 8 and len(loaded.observations) == 10
    assert loaded.metadata["policy"] == "strombom" and loaded.metadata["env_config"] == CONFIG
    for a, b in zip(loaded.episodes(), eps):
        np.testing.assert_array_equal(a.observations, b.observations)
        np.testing.assert_array_equal(a.actions, b.actions)
        assert a.seed == b.seed and a.success == b.success and a.terminated == b.success
    states, _actions = loaded.state_action_pairs()
    assert states.shape == (8, 6)
    np.testing.assert_array_equal(states[5:], eps[1].observations[:-1])


def test_append_extends_and_checks_config(tmp_path) -> None:
    path = tmp_path / "human.npz"
    assert append_episode(path, _episode(4, 0), CONFIG, "human") == 1
    assert append_episode(path, _episode(2, 1), CONFIG, "human") == 2
    assert Demonstrations.load(path).n_samples == 6
    with pytest.raises(ValueError, match="env config"):
        append_episode(path, _episode(2, 2), {"task": {"max_steps": 51}}, "human")
    assert append_episode(path, _episode(2, 2), {"task": {"max_steps": 52}}, "human", overwrite=True) == 1


def _write(path, **arrays) -> None:
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _arrays(tmp_path) -> dict:
    Demonstrations.from_episodes([_episode(3, 0)], CONFIG, "strombom").save(tmp_path / "ok.npz")
    return dict(np.load(tmp_path / "ok.npz", allow_pickle=False))


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: a.update(observations=a["observations"][:-1]), "one more observation"),
        (lambda a: a.update(actions=a["actions"].astype(np.float64)), "actions must be float32"),
        (lambda a: a.update(episode_lengths=np.array([2], dtype=np.int64)), "sum to"),
        (lambda a: a.pop("seeds"), "missing"),
        (lambda a: a.update(metadata=np.array("not json")), "not valid JSON"),
        (lambda a: a.update(metadata=np.array(json.dumps({"format": "x", "version": 1}))), "format"),
        (lambda a: a.update(rewards=np.full(3, np.nan, dtype=np.float32)), "non-finite"),
    ],
)
def test_malformed_files_are_refused(tmp_path, change, message) -> None:
    arrays = _arrays(tmp_path)
    change(arrays)
    _write(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ValueError, match=message):
        Demonstrations.load(tmp_path / "bad.npz")


def test_pickled_file_is_refused(tmp_path) -> None:
    arrays = _arrays(tmp_path)
    arrays["metadata"] = np.array([{"format": "shepherd-phys-demos"}], dtype=object)
    _write(tmp_path / "pickled.npz", **arrays)
    with pytest.raises(ValueError, match="pickled"):
        Demonstrations.load(tmp_path / "pickled.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError):
        Demonstrations.load(tmp_path / "junk.npz")


def test_record_from_the_heuristic_round_trips(tmp_path) -> None:
    config = make_config("open", n_sheep=3, max_steps=20)
    demos = record_demonstrations(config, n_episodes=2, seed=7, progress=False)
    assert demos.policy_name == "planner" and list(demos.seeds) == [7, 8]
    demos.save(tmp_path / "d.npz")
    loaded = Demonstrations.load(tmp_path / "d.npz")
    assert loaded.env_config() == config
    np.testing.assert_array_equal(loaded.observations, demos.observations)


@pytest.mark.parametrize(("n_dogs", "policy"), [(1, "strombom"), (2, "multi")])
def test_episodes_are_the_recorded_episodes(tmp_path, n_dogs: int, policy: str) -> None:
    config = make_config(n_sheep=5, n_dogs=n_dogs, max_steps=60)
    recorded = run_episodes(ShepherdEnv(config), builtin_policy(policy, config), 2, seed=11, progress=False)
    path = tmp_path / "demos.npz"
    Demonstrations.from_episodes(recorded, config, policy).save(path)
    loaded = Demonstrations.load(path).episodes()
    assert len(loaded) == len(recorded)
    for got, want in zip(loaded, recorded):
        assert type(got) is Episode
        for name in ("observations", "actions", "rewards"):
            a, b = getattr(got, name), getattr(want, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name
        assert (got.seed, got.success, got.terminated, got.truncated, got.steps) == (
            want.seed,
            want.success,
            want.terminated,
            want.truncated,
            want.steps,
        )
        assert got.reward_per_action == want.reward_per_action
        # positions are not stored: they come back from the observations, to float32 rounding
        np.testing.assert_allclose(got.dog_positions, want.dog_positions, atol=1e-4)
        np.testing.assert_allclose(got.gcm_positions, want.gcm_positions, atol=1e-4)
        assert got.contacts == {} and want.contacts


def test_an_episode_from_observations_of_the_wrong_shape_is_refused() -> None:
    with pytest.raises(ValueError, match=r"observations must be \(n, 6\)"):
        Episode.from_observations(
            np.zeros((3, 4), np.float32), np.zeros((2, 2), np.float32), np.zeros(2, np.float32), 0, True, make_config()
        )
