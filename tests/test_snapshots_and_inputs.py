"""Snapshots leave no trace, and every input is checked where it enters (issue 16, parts 5 and 6).

``get_state`` is a pure read, ``copy.deepcopy`` leaves its source's future alone, and a state
restored into another env continues bit for bit (positions and velocities) as its source does,
pymunk's contact caches included; states, seeds, configs and actions that the env cannot take
are refused with a ``ValueError`` naming what is wrong, in the single, batched and PettingZoo envs.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import shepherd_phys
from shepherd_phys.config import gate_obstacles, make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.vector import ShepherdVectorEnv

# An accepted config in which a crowd pushes bodies through a thin fence and the put-back acts
# (one solver iteration), with bouncing bodies: contacts that carry the most state.
PUT_BACK = dict(iterations=1, elasticity=0.9, substeps=8, obstacles=gate_obstacles(radius=0.05))
WORLDS = {
    "default": make_config(),
    "gate": make_config("gate"),
    "put-back crowd": make_config("gate", n_sheep=200, **PUT_BACK),
}
SNAPSHOT, STEPS = 60, 200


def future(env: ShepherdEnv, actions: np.ndarray) -> bytes:
    """Every position and velocity (and the observations, rewards, ends, contacts) over ``actions``, as bytes."""
    out = []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        ends = np.array([reward, terminated, truncated, *info["contacts"].values()])
        out += [env.world.positions(), env.world.velocities(), obs, ends]
    return b"".join(a.tobytes() for a in out)


def same_state(a: dict, b: dict) -> bool:
    return json.dumps(a, default=np.ndarray.tolist) == json.dumps(b, default=np.ndarray.tolist)


@pytest.mark.parametrize("world", WORLDS)
def test_snapshots_leave_no_trace_and_restore_the_same_future(world):
    cfg = WORLDS[world]
    put_back = 0
    for seed in range(5):
        actions = np.random.default_rng(seed).uniform(-1, 1, (STEPS, 2))
        untouched = ShepherdEnv(cfg)
        untouched.reset(seed=seed)
        future(untouched, actions[:SNAPSHOT])
        expected = future(untouched, actions[SNAPSHOT:])

        env = ShepherdEnv(cfg)
        env.reset(seed=seed)
        future(env, actions[:SNAPSHOT])
        state = env.get_state()
        assert same_state(env.get_state(), state)  # twice in a row: identical
        clone = copy.deepcopy(env)
        other = ShepherdEnv(cfg)
        other.reset(seed=seed + 100)
        future(other, actions[:7])  # another history first
        other.set_state(state)
        assert same_state(other.get_state(), state)
        assert future(env, actions[SNAPSHOT:]) == expected, f"seed {seed}: the snapshots changed the source"
        assert future(clone, actions[SNAPSHOT:]) == expected, f"seed {seed}: the copy diverged"
        assert future(other, actions[SNAPSHOT:]) == expected, f"seed {seed}: the restored env diverged"
        put_back += untouched.world.put_back
    assert (put_back > 0) == (world == "put-back crowd")  # the crowd's put-backs replay too


def test_a_state_survives_json_and_a_copy_survives_before_reset():
    env = ShepherdEnv(n_dogs=2, n_sheep=8)
    env.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, (60, 2, 2))
    future(env, actions[:30])
    state = json.loads(json.dumps(env.get_state(), default=np.ndarray.tolist))
    restored = ShepherdEnv(n_dogs=2, n_sheep=8)
    restored.set_state(state)  # before any reset
    assert future(restored, actions[30:]) == future(env, actions[30:])
    fresh = copy.deepcopy(ShepherdEnv())
    with pytest.raises(RuntimeError, match="before reset"):
        fresh.step(np.zeros(2))


def test_an_edited_state_is_a_new_start_built_from_its_fields():
    env = ShepherdEnv(n_sheep=5)
    env.reset(seed=0)
    future(env, np.zeros((10, 2)))
    state = env.get_state()
    state["positions"][-1] = [75.0, 75.0]  # the dog moved: the history no longer reproduces the state
    env.set_state(state)
    start = env.get_state()["history"]["start"]
    np.testing.assert_array_equal(start["positions"], state["positions"])
    assert env.get_state()["history"]["dog_velocities"].shape == (0, 1, 2)
    again = ShepherdEnv(n_sheep=5)
    again.set_state({k: v for k, v in state.items() if k != "history"})  # the same start, built alike
    actions = np.random.default_rng(1).uniform(-1, 1, (40, 2))
    assert future(again, actions) == future(env, actions)


def _edits(env: ShepherdEnv) -> list[tuple[str, dict]]:
    """Bad states from a good one: (field named in the refusal, state)."""
    state = env.get_state()
    n_bodies = len(state["positions"])
    far = state["positions"].copy()
    far[0] = [-500.0, 40.0]
    pile = np.full_like(state["positions"], 75.0)
    bad = [
        ("success", {"success": "False"}),
        ("step_count", {"step_count": -5}),
        ("step_count", {"step_count": 2.0}),
        ("gcm_distance", {"gcm_distance": float("nan")}),
        ("gcm_distance", {"gcm_distance": -1.0}),
        ("episode_return", {"episode_return": float("inf")}),
        ("episode_return", {"episode_return": 1e9}),
        ("last_reward", {"last_reward": 0.3}),
        ("rng_state", {"rng_state": "garbage"}),
        ("rng_state", {"rng_state": {"bit_generator": "PCG64", "state": {"state": -1, "inc": 1}}}),
        ("rng_state", {"rng_state": {**state["rng_state"], "bit_generator": "MT19937"}}),
        ("positions", {"positions": far}),
        ("positions", {"positions": pile}),
        ("positions", {"positions": np.zeros((n_bodies, 3))}),
        ("positions", {"positions": [["a", "b"]] * n_bodies}),
        ("velocities", {"velocities": np.full((n_bodies, 2), 1e6)}),
        ("velocities", {"velocities": np.full((n_bodies, 2), np.nan)}),
        ("headings", {"headings": 2.0 * state["headings"]}),
        ("unknown keys", {"velocity": 0.0}),
        ("history", {"history": "garbage"}),
        ("dog_velocities", {"history": {**state["history"], "dog_velocities": np.zeros((3, 1, 2))}}),
        ("dog_velocities", {"history": {**state["history"], "dog_velocities": np.full((20, 1, 2), 9.0)}}),
        ("start", {"history": {**state["history"], "start": {**state["history"]["start"], "success": 1}}}),
    ]
    return [(field, {**state, **change}) for field, change in bad] + [("lacks", {"positions": state["positions"]})]


def test_set_state_refuses_every_bad_field_naming_it_and_changes_nothing():
    env, reference = ShepherdEnv(preset="gate", n_sheep=10), ShepherdEnv(preset="gate", n_sheep=10)
    actions = np.random.default_rng(2).uniform(-1, 1, (60, 2))
    for e in (env, reference):
        e.reset(seed=5)
        future(e, actions[:20])
    for field, state in _edits(env):
        for form in (state, {k: v for k, v in state.items() if k != "history"}):
            if field in ("history", "dog_velocities", "start") and form is not state:
                continue
            with pytest.raises(ValueError, match=field) as refused:
                env.set_state(form)
            assert "\n" not in str(refused.value)
    with pytest.raises(ValueError, match="dict"):
        env.set_state([1, 2])
    assert future(env, actions[20:]) == future(reference, actions[20:])


def test_configs_seeds_and_steps_before_reset_are_refused_clearly():
    with pytest.raises(ValueError, match="config must be a ShepherdConfig"):
        ShepherdEnv(config="abc")
    env = ShepherdEnv()
    for call in (lambda: env.step(np.zeros(2)), env.get_state):
        with pytest.raises(RuntimeError, match="before reset"):
            call()
    with pytest.raises(ValueError, match=r"^seed must be an integer >= 0, got -1$"):
        env.reset(seed=-1)
    for seed in (True, 1.5, "3", [3]):
        with pytest.raises(ValueError, match="seed must be an integer >= 0 or None"):
            env.reset(seed=seed)
    assert np.array_equal(env.reset(seed=np.int64(3))[0], ShepherdEnv().reset(seed=3)[0])

    vec = ShepherdVectorEnv(2)
    with pytest.raises(RuntimeError, match="before reset"):
        vec.step(np.zeros((2, 2)))
    for seed in (-1, [0, -1], "ab", 2.0):
        with pytest.raises(ValueError, match="seed must be an integer >= 0"):
            vec.reset(seed=seed)
    par = shepherd_phys.parallel_env(n_dogs=2)
    with pytest.raises(RuntimeError, match="before reset"):
        par.step({"dog_0": np.zeros(2), "dog_1": np.zeros(2)})
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        par.reset(seed=-1)


BAD_ACTIONS = [["1.0", "0.0"], [True, False], [1 + 2j, 0.0], None, "ab", [1.0], [np.nan, 0.0], [[1.0, 0.0]], object()]


@pytest.mark.parametrize("action", BAD_ACTIONS, ids=lambda a: "object" if type(a) is object else repr(a))
def test_every_env_refuses_what_the_single_env_refuses_with_the_same_message(action):
    single = ShepherdEnv()
    single.reset(seed=0)
    with pytest.raises(ValueError) as refused:
        single.step(action)
    message = str(refused.value).removeprefix("action must be ")
    assert message != str(refused.value)

    vec = ShepherdVectorEnv(2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="^actions must be "):
        vec.step([action, action])
    with pytest.raises(ValueError, match="^actions must be "):
        vec.step(action)

    par = shepherd_phys.parallel_env()
    par.reset(seed=0)
    with pytest.raises(ValueError) as refused:
        par.step({"dog_0": action})
    assert str(refused.value) == f"actions['dog_0'] must be {message}"


def test_the_batched_and_pettingzoo_envs_take_what_the_single_env_takes():
    single, vec, par = ShepherdEnv(), ShepherdVectorEnv(2), shepherd_phys.parallel_env()
    for env in (single, vec, par):
        env.reset(seed=0)
    for action in ([1, 0], np.array([0.5, -0.25], np.float32), (0.1, 0.2), [1e308, -1e308]):
        obs, *_ = single.step(action)
        assert np.array_equal(vec.step([action, action])[0][0], obs)
        assert np.array_equal(par.step({"dog_0": action})[0]["dog_0"], obs)
    for bad in (None, [0.0, 0.0], {"dog_0": np.zeros(2), "dog_9": np.zeros(2)}):
        with pytest.raises(ValueError, match="actions"):
            par.step(bad)


def test_pause_takes_only_a_bool_mask_or_sub_env_indices():
    vec = ShepherdVectorEnv(3)
    vec.reset(seed=0)
    for bad in ("x", True, 1.5, [0, 3], -1, np.ones(2, dtype=bool), [[0]], None):
        with pytest.raises(ValueError, match="pause"):
            vec.pause(bad)
        assert not vec.paused.any()
    vec.pause([])
    vec.pause(np.int64(2))
    assert vec.paused.tolist() == [False, False, True]
    vec.pause(np.array([True, False, False]))
    assert vec.paused.tolist() == [True, False, True]
