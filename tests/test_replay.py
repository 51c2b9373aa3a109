"""An episode is a function of its seed: any env replays seed s bit for bit, whatever it ran
before, in this process and in another; states save and restore exactly."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np
import pytest

from agents.evaluation.metrics import evaluate
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.policies import StrombomShepherd
from shepherd_phys.rollout import run_episode


def trace(env: ShepherdEnv, seed: int, steps: int) -> np.ndarray:
    """Positions after reset and after each step of a fixed action sequence (bits, not values)."""
    rng = np.random.default_rng(seed + 1)
    env.reset(seed=seed)
    out = [env.world.positions()]
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
        out.append(env.world.positions())
        if terminated or truncated:
            break
    return np.array(out)


@pytest.mark.parametrize("preset, n_sheep", [("open", 10), ("open", 50), ("gate", 10), ("open", 120)])
def test_reused_env_replays_every_seed_like_a_fresh_one(preset, n_sheep):
    cfg = make_config(preset, n_sheep=n_sheep, max_steps=150)
    reused = ShepherdEnv(cfg)
    for seed in range(5000, 5006):
        a = trace(reused, seed, 150)
        b = trace(ShepherdEnv(cfg), seed, 150)
        assert a.tobytes() == b.tobytes(), f"seed {seed} differs in a reused env"


def test_heuristic_episodes_do_not_depend_on_what_ran_before():
    cfg = make_config(n_sheep=50)
    env, policy = ShepherdEnv(cfg), StrombomShepherd(cfg)
    reused = [run_episode(env, policy, seed).observations for seed in range(5000, 5004)]
    for seed, obs in zip(range(5000, 5004), reused):
        fresh = ShepherdEnv(cfg)
        assert np.array_equal(run_episode(fresh, StrombomShepherd(cfg), seed).observations, obs)


def test_another_process_replays_the_same_episode():
    code = (
        "import json, numpy as np\n"
        "from shepherd_phys.env import ShepherdEnv\n"
        "from shepherd_phys.policies import StrombomShepherd\n"
        "from shepherd_phys.rollout import run_episode\n"
        "env = ShepherdEnv(n_sheep=20, preset='gate', max_steps=200)\n"
        "ep = run_episode(env, StrombomShepherd(env.config), 7)\n"
        "print(json.dumps(ep.observations.astype(float).tolist()))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    env = ShepherdEnv(n_sheep=20, preset="gate", max_steps=200)
    run_episode(env, StrombomShepherd(env.config), 3)  # some history first
    here = run_episode(env, StrombomShepherd(env.config), 7).observations
    assert np.array_equal(np.array(json.loads(out), dtype=np.float32), here)


def _continue(env: ShepherdEnv, actions: np.ndarray) -> list:
    out = []
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs.tobytes(), reward, terminated, truncated, env.world.positions().tobytes(), info["contacts"]))
    return out


@pytest.mark.parametrize("preset, n_sheep", [("open", 10), ("gate", 40)])
def test_set_state_replays_the_following_steps_bit_for_bit(preset, n_sheep):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (120, 2))
    env = ShepherdEnv(make_config(preset, n_sheep=n_sheep))
    env.reset(seed=11)
    _continue(env, actions[:60])
    state = env.get_state()
    assert set(state) >= {"positions", "velocities", "headings", "rng_state", "step_count"}
    assert state["positions"].shape == (n_sheep + 1, 2) and state["headings"].shape == (n_sheep, 2)
    original = _continue(env, actions[60:])

    other = ShepherdEnv(make_config(preset, n_sheep=n_sheep))
    other.reset(seed=99)
    _continue(other, actions[:30])  # a different history
    other.set_state(state)
    assert _continue(other, actions[60:]) == original
    env.set_state(state)  # and back in the first env, after it moved on
    assert _continue(env, actions[60:]) == original


def test_deepcopy_gives_an_independent_env_that_continues_identically():
    env = ShepherdEnv(n_sheep=15)
    env.reset(seed=4)
    actions = np.random.default_rng(1).uniform(-1, 1, (80, 2))
    _continue(env, actions[:40])
    clone = copy.deepcopy(env)
    assert _continue(clone, actions[40:]) == _continue(env, actions[40:])
    assert clone.world is not env.world


def test_set_state_refuses_malformed_states():
    env = ShepherdEnv(n_sheep=5)
    env.reset(seed=0)
    state = env.get_state()
    with pytest.raises(ValueError, match="lacks"):
        env.set_state({k: v for k, v in state.items() if k != "headings"})
    with pytest.raises(ValueError, match="positions"):
        env.set_state({**state, "positions": np.zeros((3, 2))})
    with pytest.raises(ValueError, match="positions"):
        env.set_state({**state, "positions": np.full((6, 2), np.nan)})


def test_evaluate_episode_k_does_not_depend_on_the_first_seed_or_the_count():
    cfg = make_config("gate", n_sheep=10, max_steps=400)
    policy = StrombomShepherd(cfg)
    long = evaluate(policy, cfg, episodes=3, seed=5000, progress=False)
    short = evaluate(policy, cfg, episodes=1, seed=5002, progress=False)
    assert np.array_equal(long.episodes[2].observations, short.episodes[0].observations)
    assert long.episodes[2].steps == short.episodes[0].steps
