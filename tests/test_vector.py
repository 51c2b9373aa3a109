"""The batched env against the single env: bit for bit, and Gymnasium's vector conventions."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_action_space, check_observation_space, data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from shepherd_phys import ENV_ID
from shepherd_phys.config import gate_obstacles, make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.policies import StrombomShepherd
from shepherd_phys.vector import ShepherdVectorEnv


def make_pair(num_envs, **kwargs):
    """The batched env from ``make_vec`` and Gymnasium's SyncVectorEnv of single envs."""
    vec = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
    ref = SyncVectorEnv([lambda: ShepherdEnv(**kwargs) for _ in range(num_envs)])
    return vec, ref


def bodies(ref):
    return np.stack([np.vstack((e.sheep_positions, e.dog_position)) for e in ref.envs])


def assert_same_episodes(vec, ref, seed, steps, act):
    """Step both with the same actions; every returned value and every body must be identical."""
    first = vec.reset(seed=seed), ref.reset(seed=seed)
    assert data_equivalence(*first), first
    ended = np.zeros(2, dtype=int)
    for t in range(steps):
        actions = act(t)
        out_vec, out_ref = vec.step(actions), ref.step(actions)
        for name, a, b in zip(("obs", "reward", "terminated", "truncated", "info"), out_vec, out_ref):
            assert data_equivalence(a, b), f"step {t}: {name} differs\n{a}\n{b}"
        np.testing.assert_array_equal(vec.unwrapped.positions, bodies(ref), err_msg=f"step {t}")
        ended += out_vec[2].sum(), out_vec[3].sum()
    return ended  # (terminations, truncations)


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(n_sheep=1, max_steps=40),
        dict(n_sheep=10, max_steps=70),
        dict(n_sheep=10, preset="gate", contacts=False, max_steps=70),
        dict(n_sheep=10, n_neighbours=3, max_steps=70),
        dict(n_sheep=100, preset="gate", max_steps=60),
        dict(n_sheep=100, contacts=False, max_steps=60),
    ],
)
def test_random_actions_play_the_single_env_episodes_bit_for_bit(kwargs):
    # Actions beyond [-1, 1] too (they are rescaled); short episodes so every sub-env autoresets.
    vec, ref = make_pair(3, **kwargs)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1.3, 1.3, (200, 3, 2)).astype(np.float32)
    _, truncations = assert_same_episodes(vec, ref, seed=11, steps=200, act=lambda t: actions[t])
    assert truncations >= 6


def test_a_body_put_back_inside_is_put_back_alike_in_the_batch():
    """A crowd that one solver iteration lets through a thin gate fence: the batched env's put-back
    puts bodies back exactly as the single env's does."""
    seed = 0
    vec, ref = make_pair(1, n_sheep=200, preset="gate", iterations=1, obstacles=gate_obstacles(radius=0.05))
    rng = np.random.default_rng(seed)
    actions = [rng.uniform(-1.0, 1.0, (1, 2)) for _ in range(80)]
    assert_same_episodes(vec, ref, seed=seed, steps=80, act=lambda t: actions[t])
    assert sum(env.unwrapped.world.put_back for env in ref.envs) > 0


@pytest.mark.parametrize("kwargs", [dict(n_sheep=10), dict(n_sheep=10, preset="gate", contacts=False)])
def test_herded_episodes_end_in_success_bit_for_bit(kwargs):
    # The heuristic dog drives each flock to a near target: episodes terminate (and truncate)
    # at different steps in different sub-envs, then autoreset.
    kwargs = dict(kwargs, target=(90.0, 90.0), success_radius=15.0, max_steps=150)
    vec, ref = make_pair(4, **kwargs)
    dogs = [StrombomShepherd(e.config) for e in ref.envs]
    for i, dog in enumerate(dogs):
        dog.reset(i)

    def act(t):
        return np.stack([dog.act(None, e) for dog, e in zip(dogs, ref.envs)])

    terminations, _ = assert_same_episodes(vec, ref, seed=[5, 17, 3, 8], steps=400, act=act)
    assert terminations >= 4


def test_unseeded_reset_continues_each_sub_envs_generator():
    vec, ref = make_pair(2, n_sheep=10, max_steps=30)
    assert_same_episodes(vec, ref, seed=4, steps=10, act=lambda t: np.full((2, 2), 0.5, np.float32))
    assert data_equivalence(vec.reset(), ref.reset())
    obs, _ = vec.reset(seed=4)
    again, _ = vec.reset(seed=4)
    assert data_equivalence(obs, again) and not np.array_equal(obs[0], obs[1])


def test_spaces_metadata_and_returned_arrays_follow_gymnasium():
    vec = gym.make_vec(ENV_ID, num_envs=5, vectorization_mode="vector_entry_point")
    assert isinstance(vec, ShepherdVectorEnv) and vec.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    single = ShepherdEnv()
    assert vec.single_observation_space == single.observation_space and vec.single_action_space == single.action_space
    check_observation_space(vec.observation_space)
    check_action_space(vec.action_space)
    assert vec.action_space.shape == (5, 2) and vec.observation_space.shape == (5, 6)
    obs, info = vec.reset(seed=0)
    assert obs in vec.observation_space and set(info) >= {"success", "_success", "contacts", "_contacts"}
    vec.action_space.seed(0)
    first = vec.step(vec.action_space.sample())
    kept = [np.copy(x) for x in first[:4]]
    vec.step(vec.action_space.sample())
    for before, now in zip(kept, first[:4]):  # a step does not overwrite what an earlier one returned
        np.testing.assert_array_equal(before, now)
    assert first[0] in vec.observation_space and first[1].dtype == np.float64 and first[2].dtype == np.bool_


def test_every_single_env_override_is_accepted():
    overrides = dict(
        preset="gate", n_sheep=7, dog_speed=1.55, sheep_e=0.1, contacts=False, max_steps=9, target=(20, 30)
    )
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", **overrides)
    assert vec.unwrapped.config == make_config(**overrides) == ShepherdEnv(**overrides).config
    cfg = make_config(n_sheep=3)
    assert ShepherdVectorEnv(2, config=cfg).config is cfg
    with pytest.raises(ValueError, match="unknown config field"):
        ShepherdVectorEnv(2, n_sheeps=3)
    with pytest.raises(ValueError, match="num_envs"):
        ShepherdVectorEnv(0)


@pytest.mark.parametrize("bad", [np.zeros((3, 2)), np.zeros(4), np.array([[0.0, np.nan], [0.0, 0.0]])])
def test_malformed_actions_are_refused(bad):
    vec = ShepherdVectorEnv(2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        vec.step(bad)


def test_renders_sub_env_0_as_the_single_env_draws_it():
    vec = ShepherdVectorEnv(3, render_mode="rgb_array", n_sheep=10, max_steps=20)
    single = ShepherdEnv(render_mode="rgb_array", n_sheep=10, max_steps=20)
    vec.reset(seed=2)
    single.reset(seed=2)
    actions = np.random.default_rng(0).uniform(-1, 1, (25, 3, 2)).astype(np.float32)
    for t, a in enumerate(actions):  # across sub-env 0's autoreset at step 21
        vec.step(a)
        if t == 20:
            single.reset()
        else:
            single.step(a[0])
        if t in (5, 19, 24):
            np.testing.assert_array_equal(vec.render(), single.render())
    with pytest.warns(UserWarning, match="render_mode"):
        assert ShepherdVectorEnv(2).render() is None


def test_record_episode_statistics_wrapper_sees_the_single_env_returns():
    vec = gym.wrappers.vector.RecordEpisodeStatistics(ShepherdVectorEnv(2, n_sheep=5, max_steps=12))
    single = ShepherdEnv(n_sheep=5, max_steps=12)
    vec.reset(seed=[7, 8])
    single.reset(seed=8)
    action = np.array([[0.3, -0.8], [0.3, -0.8]], np.float32)
    expected = sum(single.step(action[1])[1] for _ in range(12))
    for _ in range(12):
        *_, info = vec.step(action)
    assert info["_episode"].all() and info["episode"]["r"][1] == expected and info["episode"]["l"][1] == 12


def test_masked_reset_restarts_only_the_selected_sub_envs():
    vec, ref = make_pair(3, n_sheep=10, max_steps=30)
    act = np.full((3, 2), 0.4, np.float32)
    assert_same_episodes(vec, ref, seed=[1, 2, 3], steps=8, act=lambda t: act)
    mask = np.array([False, True, False])
    obs, _ = vec.reset(seed=[None, 9, None], options={"reset_mask": mask})
    single = ShepherdEnv(n_sheep=10, max_steps=30)
    np.testing.assert_array_equal(obs[1], single.reset(seed=9)[0])
    ref_obs = [e._observation() for e in ref.envs]
    np.testing.assert_array_equal(obs[[0, 2]], np.stack(ref_obs)[[0, 2]])  # the others carry on
    for _ in range(5):
        out, ref_out = vec.step(act), ref.step(act)
        single_out = single.step(act[1])
        np.testing.assert_array_equal(out[0][[0, 2]], ref_out[0][[0, 2]])
        np.testing.assert_array_equal(out[0][1], single_out[0])
        assert out[1][1] == single_out[1]
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.zeros(3, dtype=bool)})


def test_paused_sub_envs_keep_their_state_until_reset():
    vec, ref = make_pair(3, n_sheep=10, max_steps=12)
    act = np.full((3, 2), -0.6, np.float32)
    assert_same_episodes(vec, ref, seed=[4, 5, 6], steps=5, act=lambda t: act)
    vec.pause(np.array([False, True, False]))
    frozen, rng_state = vec.unwrapped.positions[1], ref.envs[1].np_random.bit_generator.state
    for _ in range(10):  # sub-env 1 would truncate at step 12 and autoreset at 13
        obs, reward, terminated, truncated, _ = vec.step(act)
        ref_out = ref.step(act)
        np.testing.assert_array_equal(obs[[0, 2]], ref_out[0][[0, 2]])
        np.testing.assert_array_equal(vec.unwrapped.positions[1], frozen)
        assert reward[1] == 0.0 and not terminated[1] and not truncated[1]
    assert vec.unwrapped._envs[1].np_random.bit_generator.state == rng_state  # drew nothing
    obs, _ = vec.reset(seed=[None, 8, None], options={"reset_mask": np.array([False, True, False])})
    single = ShepherdEnv(n_sheep=10, max_steps=12)
    np.testing.assert_array_equal(obs[1], single.reset(seed=8)[0])
    np.testing.assert_array_equal(vec.step(act)[0][1], single.step(act[1])[0])  # stepping again
