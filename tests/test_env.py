"""The Gymnasium env: API, spaces, reward, determinism, vectorisation, bad input."""

import copy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.seeding import np_random

import shepherd_phys
from shepherd_phys.config import make_config
from shepherd_phys.env import TRAIL_LENGTH, ShepherdEnv, observation, progress_reward, sample_start
from shepherd_phys.policies import StrombomShepherd, policy_rng
from shepherd_phys.rollout import run_episodes
from shepherd_phys.strombom import Neighbours, as_complex, as_xy, pure_step


def test_registered_and_passes_env_checker():
    env = gym.make("ShepherdPhys-v0", n_sheep=10, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (6,) and obs.dtype == np.float32
    assert env.action_space == gym.spaces.Box(-1, 1, (2,), np.float32)
    assert set(info["contacts"]) == {"sheep_sheep", "sheep_dog", "sheep_wall", "dog_wall"}
    u = env.unwrapped
    assert u.sheep_positions.shape == (10, 2) and u.dog_position.shape == (2,) and u.target.tolist() == [10, 10]


def test_observation_is_table_ii():
    sheep = as_complex(np.array([[0.0, 0.0], [2.0, 0.0], [10.0, 0.0]]))
    obs = observation(sheep, complex(4, 3), complex(1, 1))
    # GCM (4, 0); furthest from it: (10, 0); target (1, 1)
    np.testing.assert_allclose(obs, [0, 3, -6, 3, 3, -1])


def test_reward_is_algorithm_2():
    assert progress_reward(50.0, 51.0, 10.0) == pytest.approx(0.1)
    assert progress_reward(51.0, 50.0, 10.0) == pytest.approx(-0.1)
    assert progress_reward(50.0, 50.0, 10.0) == pytest.approx(-0.1)  # no progress is not progress
    assert progress_reward(9.0, 10.5, 10.0) == pytest.approx(10.1)
    assert progress_reward(9.5, 9.0, 10.0) == pytest.approx(9.9)


def test_same_seed_same_episode_bit_for_bit():
    def trace(seed):
        env = ShepherdEnv(max_steps=150)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(7)
        out = [obs]
        for _ in range(150):
            obs, r, term, trunc, _info = env.step(rng.uniform(-1, 1, 2))
            out.append(np.concatenate([obs, [r], env.sheep_positions.ravel()]))
            if term or trunc:
                break
        return np.concatenate(out)

    a, b = trace(3), trace(3)
    assert a.tobytes() == b.tobytes()
    assert trace(4).tobytes() != a.tobytes()


def test_contact_free_displacement_equals_pure_strombom_update():
    # Contacts off, flock mid-paddock far from walls: physics must reproduce P' = P + delta H.
    cfg = make_config(n_sheep=10, contacts=False, start_area=(60.0, 60.0, 90.0, 90.0))
    env = ShepherdEnv(cfg)
    env.reset(seed=11)
    for _ in range(30):
        before = as_complex(env.sheep_positions.copy())
        heading_before = env._heading.copy()
        dog = complex(*env.dog_position)
        rng = copy.deepcopy(env.np_random)
        expected, _ = pure_step(before, heading_before, dog, cfg, Neighbours(cfg), rng)
        env.step(np.array([0.3, -0.2], dtype=np.float32))
        np.testing.assert_allclose(env.sheep_positions, as_xy(expected), atol=1e-9)


def test_action_is_dog_velocity_scaled_to_norm_one():
    cfg = make_config(n_sheep=1, contacts=False, start_area=(60.0, 60.0, 90.0, 90.0))
    env = ShepherdEnv(cfg)
    env.reset(seed=0)
    start = env.dog_position.copy()
    env.step(np.array([3.0, 4.0]))
    np.testing.assert_allclose(env.dog_position - start, [0.9, 1.2], atol=1e-9)  # (0.6, 0.8) * 1.5
    start = env.dog_position.copy()
    env.step(np.array([0.2, 0.0]))
    np.testing.assert_allclose(env.dog_position - start, [0.3, 0.0], atol=1e-9)


@pytest.mark.parametrize("bad", [np.array([np.nan, 0.0]), np.array([np.inf, 1.0]), np.zeros(3), np.zeros((1, 2))])
def test_malformed_actions_are_refused(bad):
    env = ShepherdEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_huge_finite_action_is_scaled_not_overflowed():
    env = ShepherdEnv()
    env.reset(seed=0)
    obs, *_ = env.step(np.array([1e308, -1e308]))
    assert np.isfinite(obs).all()


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"n_sheep": 0}, "n_sheep"),
        ({"sheep_radius": -1.0}, "radius"),
        ({"dog_speed": -1.5}, "speed"),
        ({"r_s": float("nan")}, "r_s"),
        ({"target": (200.0, 10.0)}, "target"),
        ({"start_area": (100.0, 100.0, 160.0, 140.0)}, "start_area"),
        ({"start_area": (100.0, 100.0, 103.0, 103.0), "n_sheep": 20}, "n_sheep=20 needs 21"),
        ({"max_steps": 0}, "max_steps"),
        ({"speed": 1.0}, "ambiguous"),
        ({"sheepz": 1}, "unknown"),
    ],
)
def test_impossible_configs_are_refused_naming_the_field(overrides, field):
    with pytest.raises(ValueError, match=field):
        make_config(**overrides)


def test_start_positions_do_not_overlap_and_area_scales_with_n():
    for n in (10, 1000):
        cfg = make_config(n_sheep=n)
        pos = sample_start(cfg, np.random.default_rng(0))
        xmin, ymin, xmax, ymax = cfg.start_area
        assert pos.shape == (n + 1, 2)
        assert (pos >= [xmin, ymin]).all() and (pos <= [xmax, ymax]).all()
        d = np.abs(as_complex(pos)[:, None] - as_complex(pos)[None, :]) + np.eye(n + 1) * 1e9
        assert d.min() >= 2 * cfg.sheep.radius
    assert make_config(n_sheep=10).start_area == (100.0, 100.0, 140.0, 140.0)
    assert make_config(n_sheep=1000).start_area[0] < 100.0


def test_config_round_trips_through_dict():
    cfg = make_config("gate", n_sheep=7, contacts=False)
    back = shepherd_phys.ShepherdConfig.from_dict(cfg.to_dict())
    assert back == cfg
    with pytest.raises(ValueError):
        shepherd_phys.ShepherdConfig.from_dict({"sheep": {"bogus": 1}})


def test_truncation_at_step_limit():
    env = ShepherdEnv(max_steps=5)
    env.reset(seed=0)
    for _k in range(5):
        _, _, term, trunc, info = env.step(np.zeros(2))
    assert trunc and not term and info["steps"] == 5


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vectorised(mode):
    envs = gym.make_vec("ShepherdPhys-v0", num_envs=2, vectorization_mode=mode, n_sheep=5)
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 6)
    obs, rew, _term, _trunc, _ = envs.step(np.zeros((2, 2), np.float32))
    assert obs.shape == (2, 6) and rew.shape == (2,)
    envs.close()


def test_heuristic_shepherd_herds_ten_sheep():
    env = ShepherdEnv()
    episodes = run_episodes(env, StrombomShepherd(env.config), 20, seed=1000, progress=False)
    success = np.mean([e.success for e in episodes])
    assert success >= 0.95, f"heuristic success {success:.0%}"


def test_policy_noise_is_independent_of_the_env_stream():
    env_draws = np_random(7)[0].random(200)
    assert not np.intersect1d(env_draws, policy_rng(7).random(200)).size
    assert np.array_equal(policy_rng(7).random(5), policy_rng(7).random(5))


def test_trails_are_bounded_so_long_episodes_do_not_grow_memory():
    env = ShepherdEnv(n_sheep=2, max_steps=TRAIL_LENGTH + 50)
    env.reset(seed=0)
    for _ in range(TRAIL_LENGTH + 50):
        env.step(np.zeros(2))
    assert len(env.dog_trail) == len(env.gcm_trail) == TRAIL_LENGTH
    np.testing.assert_array_equal(env.dog_trail[-1], env.dog_position)


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"dog_speed": "fast"}, "dog_speed"),
        ({"target": None}, "target"),
        ({"obstacles": None}, "obstacles"),
        ({"n_sheep": True}, "n_sheep"),
        ({"max_steps": True}, "max_steps"),
        ({"max_steps": 2.0}, "max_steps"),
        ({"contacts": "no"}, "contacts"),
        ({"contacts": 0}, "contacts"),
        ({"target": (10,)}, "target"),
        ({"target": (10, 10, 10)}, "target"),
        ({"n_neighbours": 2.5}, "n_neighbours"),
        ({"r_a": None}, "r_a"),
        ({"substeps": "4"}, "substeps"),
        ({"friction": float("inf")}, "friction"),
        ({"start_area": "abcd"}, "start_area"),
        ({"obstacles": ({"kind": "segment"},)}, "obstacles"),
    ],
)
def test_config_values_of_the_wrong_type_are_refused_naming_the_field(overrides, field):
    with pytest.raises(ValueError, match=field):
        make_config(**overrides)


def test_config_accepts_numpy_scalars_and_ints_for_floats():
    cfg = make_config(n_sheep=np.int64(5), dog_speed=np.float32(1.25), sheep_speed=1, contacts=np.bool_(False))
    assert cfg.sheep.n_sheep == 5 and type(cfg.sheep.n_sheep) is int
    assert type(cfg.sheep.speed) is float and cfg.physics.contacts is False


def test_config_dicts_from_files_are_checked_like_overrides():
    good = make_config("gate").to_dict()
    bad_obstacle = {**good, "task": {**good["task"], "obstacles": [{"kind": "segment", "a": [0, 0]}]}}
    for data in (
        [1],
        {"sheep": []},
        {"sheep": {"n_sheep": "10"}},
        {"bogus": {}},
        bad_obstacle,
        {"task": {"obstacles": [{"kind": "polygon", "vertices": [[0, 0], [1, 1], [2, 2]]}]}},
    ):
        with pytest.raises(ValueError):
            shepherd_phys.ShepherdConfig.from_dict(data)


@pytest.mark.parametrize(
    "action",
    [
        [10**400, 0],
        [1 + 2j, 0],
        ["1", "0"],
        [True, False],
        None,
        "ab",
        [[1.0, 2.0]],
        [1.0, float("nan")],
        [float("-inf"), 0.0],
        object(),
    ],
)
def test_actions_that_are_not_two_finite_reals_are_refused(action):
    env = ShepherdEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)
