"""Several dogs: config, physics, the sheep's multi-dog repulsion, the centralised env, the
multi-dog heuristic, rendering, teleop; and the one-dog case bit for bit as before."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import shepherd_phys  # noqa: F401  (registers the env)
from agents.bc import BCConfig, save_bc, train_bc
from agents.data.demonstrations import Demonstrations, record_demonstrations
from agents.data.teleop import TeleopConfig, team_action
from agents.evaluation.metrics import evaluate
from agents.irl.al_irl import ALIRLConfig, train_al_irl
from agents.rl.ddpg import DDPG, DDPGConfig, load_actor
from agents.rl.networks import ActorPolicy
from shepherd_phys.builtin import builtin_policy
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.layout import ObservationLayout
from shepherd_phys.planner import PlannerShepherd
from shepherd_phys.policies import RandomPolicy, StrombomShepherd
from shepherd_phys.render import DOG_COLOURS, Renderer
from shepherd_phys.strombom import Neighbours, sheep_rule
from shepherd_phys.team import MultiShepherd

# Digests of one-dog episodes recorded from the code before several dogs existed (same
# machine and library versions as the suite): spaces, then every step's observation,
# reward, end flags, body positions and velocities and info (contacts included). The seven
# episodes in which two bodies overlap deeply were recorded again when the world began pulling
# such pairs apart (session 10); the five without one are still the original digests.
ONE_DOG_TRACES = {
    "open-10-0": "33880c772d6d892c",
    "open-10-7": "e3b36a400338a9f6",
    "open-50-0": "bc9bc1debf1f94d8",
    "open-50-7": "9b488d3dd3e9aa0b",
    "gate-10-0": "11e23a8301883330",
    "gate-10-7": "02ce020760f67bd3",
    "gate-50-0": "e0a811ec28dba070",
    "gate-50-7": "3f70d16a3c2b8714",
    "planner-open-10": "98a588119af1350f",
    "planner-open-100": "cabdf5b7e4ee7657",
    "planner-gate-10": "8c648afa23aa8ce7",
    "planner-gate-100": "337d7a3887dfc238",
}
ONE_DOG_FRAME = "b8dbf69ddad9d9af"
"""Digest of a one-dog gate frame (N = 20, seed 4, 60 planner steps) drawn before dogs had colours."""


def trace_digest(preset: str, n_sheep: int, seed: int, steps: int = 300, planner: bool = False, **overrides) -> str:
    env = ShepherdEnv(preset=preset, n_sheep=n_sheep, **overrides)
    h = hashlib.sha256()
    h.update(repr((env.action_space, env.observation_space)).encode())
    obs, info = env.reset(seed=seed)
    h.update(obs.tobytes())
    h.update(env.world.positions().tobytes())
    h.update(json.dumps(info, sort_keys=True).encode())
    policy = (PlannerShepherd if planner else StrombomShepherd)(env.config)
    policy.reset(seed)
    rng = np.random.default_rng(seed + 99)
    for t in range(steps):
        action = policy.act(obs, env) if planner or t % 2 else rng.uniform(-1.2, 1.2, 2)
        obs, reward, term, trunc, info = env.step(action)
        h.update(obs.tobytes())
        h.update(np.float64(reward).tobytes())
        h.update(bytes([term, trunc]))
        h.update(env.world.positions().tobytes())
        h.update(env.world.velocities().tobytes())
        h.update(json.dumps(info, sort_keys=True).encode())
        if term or trunc:
            break
    return h.hexdigest()[:16]


@pytest.mark.parametrize("key", sorted(ONE_DOG_TRACES))
def test_one_dog_episodes_are_bitwise_unchanged(key):
    parts = key.split("-")
    if parts[0] == "planner":
        digest = trace_digest(parts[1], int(parts[2]), 3, steps=1000, planner=True)
    else:
        digest = trace_digest(parts[0], int(parts[1]), int(parts[2]))
    assert digest == ONE_DOG_TRACES[key]


def test_n_dogs_1_given_explicitly_is_the_default():
    assert trace_digest("open", 10, 0, n_dogs=1) == ONE_DOG_TRACES["open-10-0"]


def test_one_dog_frame_is_unchanged():
    env = ShepherdEnv(n_sheep=20, preset="gate")
    policy = PlannerShepherd(env.config)
    obs, _ = env.reset(seed=4)
    for _ in range(60):
        obs, *_ = env.step(policy.act(obs, env))
    frame = Renderer(env.config).draw(env)
    assert hashlib.sha256(frame.tobytes()).hexdigest()[:16] == ONE_DOG_FRAME


# -- config -------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", None])
def test_n_dogs_must_be_a_positive_integer(bad):
    with pytest.raises(ValueError, match="n_dogs"):
        make_config(n_dogs=bad)


def test_start_area_must_hold_sheep_and_every_dog():
    area = (100.0, 100.0, 104.2, 104.2)  # 4 x 4 cells of 1.05 body diameters
    make_config(n_sheep=15, start_area=area)  # 15 sheep + 1 dog fit
    with pytest.raises(ValueError, match="n_dogs=2 needs 17 non-overlapping start places"):
        make_config(n_sheep=15, n_dogs=2, start_area=area)


def test_config_round_trips_n_dogs():
    cfg = make_config(n_dogs=3, n_sheep=20)
    assert type(cfg).from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert cfg.dog.n_dogs == 3


# -- the sheep's repulsion from several dogs ----------------------------------------------


def lone_sheep_heading(dogs: list[complex], r_s: float = 65.0) -> complex:
    """The heading of one sheep at the origin with no inertia, noise or neighbours."""
    cfg = make_config(n_sheep=1, sheep_h=0.0, sheep_e=0.0, r_s=r_s)
    draws = np.array([[0.0], [1.0]])  # no noise angle, no grazing
    heading, moving = sheep_rule(
        np.zeros(1, complex), np.zeros(1, complex), np.array(dogs), cfg, Neighbours(cfg), draws
    )
    assert moving[0] == (min(abs(d) for d in dogs) <= r_s)
    return complex(heading[0])


def test_sheep_flee_the_sum_of_unit_repulsions_of_dogs_in_range():
    # Dogs 1 and 10 away on the -x and -y axes push equally: the sum of unit vectors is (1, 1).
    assert lone_sheep_heading([-1.0, -10j]) == pytest.approx((1 + 1j) / math.sqrt(2))
    # A dog beyond r_s adds nothing; two dogs on one side count twice, not renormalised.
    assert lone_sheep_heading([-1.0, 100j], r_s=65.0) == pytest.approx(1.0)
    three = lone_sheep_heading([-1.0, -2.0, -5j])
    assert three == pytest.approx((2 + 1j) / math.sqrt(5))
    # Opposite dogs cancel: nothing but the (zero) other terms remain.
    assert abs(lone_sheep_heading([-3.0, 3.0])) == pytest.approx(0.0)


def test_one_dog_per_flock_and_d_dogs_agree_batched():
    cfg = make_config(n_sheep=6)
    rng = np.random.default_rng(0)
    z = rng.uniform(0, 40, (3, 6)) + 1j * rng.uniform(0, 40, (3, 6))
    prev = np.exp(2j * np.pi * rng.random((3, 6)))
    dog = rng.uniform(0, 40, 3) + 1j * rng.uniform(0, 40, 3)
    draws = rng.random((3, 2, 6))
    one = sheep_rule(z, prev, dog, cfg, Neighbours(cfg), draws)
    column = sheep_rule(z, prev, dog[:, None], cfg, Neighbours(cfg), draws)
    for a, b in zip(one, column):
        np.testing.assert_array_equal(a, b)


# -- the centralised env ------------------------------------------------------------------


def test_gym_make_three_dogs_passes_the_env_checker():
    env = gym.make("ShepherdPhys-v0", n_dogs=3, n_sheep=50)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.shape == (3, 2)
    assert env.observation_space.shape == (3, 10)


def test_observation_rows_follow_the_layout():
    env = ShepherdEnv(n_dogs=3, n_sheep=12)
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
    layout, dogs = env.layout, env.dog_positions
    sheep, gcm = env.sheep_positions, env.gcm
    furthest = sheep[np.argmax(np.linalg.norm(sheep - sheep.mean(axis=0), axis=1))]
    for k in range(3):
        np.testing.assert_allclose(obs[layout.slice("dog_to_gcm", k)], dogs[k] - gcm, atol=1e-4)
        np.testing.assert_allclose(obs[layout.slice("dog_to_furthest", k)], dogs[k] - furthest, atol=1e-4)
        np.testing.assert_allclose(obs[layout.slice("gcm_to_target", k)], gcm - env.target, atol=1e-4)
        others = np.delete(dogs, k, axis=0) - dogs[k]
        np.testing.assert_allclose(obs[layout.slice("other_dogs", k)], others.reshape(-1), atol=1e-4)
    np.testing.assert_array_equal(env.dog_position, dogs[0])


def test_layout_of_one_dog_is_the_papers_vector():
    layout = ObservationLayout(1)
    assert layout.shape == (6,) and layout.slice("gcm_to_target") == slice(4, 6)
    assert layout.columns("other_dogs") == slice(6, 6)
    with pytest.raises(ValueError, match="unknown observation part"):
        layout.columns("sheep")
    assert ObservationLayout(4).shape == (4, 12)


def test_actions_of_several_dogs_are_checked_and_scaled_per_row():
    env = ShepherdEnv(n_dogs=2, n_sheep=5, contacts=False)
    env.reset(seed=0)
    for bad in (np.zeros(2), np.zeros((2, 3)), np.array([[0.0, np.nan], [0.0, 0.0]])):
        with pytest.raises(ValueError, match="action must be"):
            env.step(bad)
    start = env.dog_positions.copy()
    env.step(np.array([[10.0, 0.0], [0.0, -0.5]]))
    moved = env.dog_positions - start
    np.testing.assert_allclose(moved, [[1.5, 0.0], [0.0, -0.75]], atol=1e-6)


def test_dog_dog_contacts_are_counted_only_with_several_dogs():
    one = ShepherdEnv(n_sheep=5)
    _, info = one.reset(seed=0)
    assert "dog_dog" not in info["contacts"]
    env = ShepherdEnv(n_dogs=2, n_sheep=5)
    env.reset(seed=0)
    state = env.get_state()
    state["positions"][-2:] = [[60.0, 60.0], [64.0, 60.0]]  # far from the sheep, 4 apart
    env.set_state(state)
    touched = 0
    for _ in range(5):
        _, _, _, _, info = env.step(np.array([[1.0, 0.0], [-1.0, 0.0]]))
        touched += info["contacts"]["dog_dog"]
    assert touched >= 1
    gap = np.linalg.norm(env.dog_positions[0] - env.dog_positions[1])
    assert gap >= 2 * env.config.dog.radius - 0.2  # bodies, not ghosts


def test_state_round_trip_with_several_dogs():
    env = ShepherdEnv(n_dogs=3, n_sheep=8)
    env.reset(seed=1)
    state = env.get_state()
    assert state["positions"].shape == (11, 2)
    actions = [env.action_space.sample() for _ in range(20)]
    first = [env.step(a)[0] for a in actions]
    env.set_state(state)
    np.testing.assert_array_equal(np.stack(first), np.stack([env.step(a)[0] for a in actions]))


# -- policies -----------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [StrombomShepherd, PlannerShepherd])
def test_single_dog_policies_refuse_several_dogs(cls):
    with pytest.raises(ValueError, match="drives one dog.*n_dogs=2"):
        cls(make_config(n_dogs=2))


def test_random_policy_acts_for_every_dog():
    env = ShepherdEnv(n_dogs=3)
    policy = RandomPolicy()
    policy.reset(0)
    assert env.action_space.contains(policy.act(None, env))


def test_multi_with_one_dog_is_the_planner():
    env = ShepherdEnv(n_sheep=10)
    multi, planner = builtin_policy("multi", env.config), PlannerShepherd(env.config)
    obs, _ = env.reset(seed=3)
    for _ in range(200):
        action = planner.act(obs, env)
        np.testing.assert_array_equal(multi.act(obs, env), action)
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break


def test_three_dogs_herd_a_flock_home():
    env = ShepherdEnv(n_dogs=3, n_sheep=10)
    policy = MultiShepherd(env.config)
    obs, _ = env.reset(seed=5000)
    policy.reset(5000)
    for _ in range(env.config.task.max_steps):
        action = policy.act(obs, env)
        assert action.shape == (3, 2) and env.action_space.contains(action)
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
    assert term and env.success


# -- rendering and teleop ------------------------------------------------------------------


def test_each_dog_is_drawn_in_its_own_colour():
    env = ShepherdEnv(n_dogs=3, n_sheep=5, render_mode="rgb_array")
    env.reset(seed=0)
    state = env.get_state()
    state["positions"][-3:] = [[30.0, 30.0], [60.0, 30.0], [90.0, 30.0]]
    env.set_state(state)
    renderer = Renderer(env.config)
    frame = renderer.draw(env)
    for k, position in enumerate(env.dog_positions):
        x, y = np.round(renderer.world_to_frame(position)).astype(int)
        assert tuple(frame[y, x]) == DOG_COLOURS[k]


def test_teleop_person_steers_dog_0_the_heuristic_the_rest():
    cfg = TeleopConfig(out="unused.npz", n_dogs=3)
    env = ShepherdEnv(cfg.env_config())
    obs, _ = env.reset(seed=0)
    helpers = MultiShepherd(env.config)
    person = np.array([0.25, -0.5], np.float32)
    action = team_action(person, helpers, obs, env)
    np.testing.assert_array_equal(action[0], person)
    np.testing.assert_array_equal(action[1:], helpers.act(obs, env)[1:])
    assert team_action(person, None, obs, ShepherdEnv()) is person


def test_bc_and_ddpg_train_on_a_two_dog_centralised_task(tmp_path):
    """The learning stack reads its sizes from the env and the data: (2, 8) observations, (2, 2) actions."""
    cfg = make_config(n_dogs=2, n_sheep=5, max_steps=60)
    demos = record_demonstrations(cfg, builtin_policy("multi", cfg), n_episodes=2, seed=0, progress=False)
    assert demos.observations.shape[1:] == (2, 8) and demos.actions.shape[1:] == (2, 2)
    demos.save(tmp_path / "d.npz")
    demos = Demonstrations.load(tmp_path / "d.npz")
    bc = train_bc(demos, BCConfig(epochs=3), progress=False)
    assert (bc.actor.obs_dim, bc.actor.act_dim) == (16, 4)
    save_bc(tmp_path / "bc", bc, BCConfig(epochs=3), demos)
    result = evaluate(ActorPolicy(load_actor(tmp_path / "bc", "bc")), cfg, episodes=2, seed=5000, progress=False)
    assert result.episodes[0].actions.shape[1:] == (2, 2)

    agent = DDPG(cfg, DDPGConfig(learning_starts=50, buffer_size=500, seed=3, n_envs=1))
    agent.learn(120, progress=False)
    assert (agent.obs_dim, agent.act_dim) == (16, 4) and agent.global_step == 120
    assert all(torch.isfinite(p).all() for p in agent.actor.module.parameters())
    env = ShepherdEnv(cfg)
    obs, _ = env.reset(seed=1)
    action = agent.policy().act(obs, env)
    assert action.shape == (2, 2) and np.isfinite(action).all()
    env.step(action)


@pytest.mark.parametrize("pure", [False, True])
def test_al_irl_trains_on_a_two_dog_centralised_task(tmp_path, pure):
    """AL-IRL takes any observation size: its features, demonstrations in replay (pure) and
    absorbing-goal test read (2, 8) observations; the returned policy acts for both dogs."""
    cfg = make_config(n_dogs=2, n_sheep=5, max_steps=60)
    demos = record_demonstrations(cfg, builtin_policy("multi", cfg), n_episodes=2, seed=0, progress=False)
    base = ALIRLConfig.pure() if pure else ALIRLConfig()
    al_cfg = dataclasses.replace(
        base,
        k=6,
        kmeans_n_init=1,
        max_iterations=1,
        ddpg_steps=300,
        critic_warmup_steps=0 if pure else 100,
        snapshot_every=100,
        mc_episodes=2,
        bc=dataclasses.replace(base.bc, epochs=2),
        ddpg=dataclasses.replace(base.ddpg, learning_starts=50, buffer_size=1_000),
    )
    result = train_al_irl(demos, al_cfg, tmp_path / "al", progress=False)
    assert len(result.t) == 2 and np.isfinite(result.t).all()
    env = ShepherdEnv(cfg)
    obs, _ = env.reset(seed=1)
    action = result.policy().act(obs, env)
    assert action.shape == (2, 2) and np.isfinite(action).all()
