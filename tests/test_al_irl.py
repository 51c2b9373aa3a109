"""AL-IRL end to end on tiny budgets, its absorbing-goal reward, checkpoint and resume."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest

from agents.al_irl import AbsorbingGoalReward, ALIRLConfig, train_al_irl
from agents.bc import BCConfig
from agents.demonstrations import record_demonstrations
from agents.policies import load_policy
from shepherd_phys.config import make_config


def test_absorbing_goal_reward_pays_the_discounted_tail() -> None:
    base = lambda obs, next_obs, env_reward: np.full(len(obs), 0.5, np.float32)  # noqa: E731
    reward = AbsorbingGoalReward(base, gamma=0.9, success_radius=10.0)
    next_obs = np.zeros((2, 6), np.float32)
    next_obs[0, 4:6] = [30.0, 0.0]  # GCM far from the target
    next_obs[1, 4:6] = [3.0, 4.0]  # within the success radius: absorbing
    np.testing.assert_allclose(reward(next_obs, next_obs, np.zeros(2)), [0.5, 5.0], rtol=1e-6)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    env_config = make_config("open", n_sheep=3, max_steps=40)
    demos = record_demonstrations(env_config, n_episodes=3, seed=0, progress=False)
    base = ALIRLConfig()
    cfg = dataclasses.replace(
        base, k=8, kmeans_n_init=1, max_iterations=2, ddpg_steps=150, critic_warmup_steps=50, mc_episodes=2,
        bc=BCConfig(epochs=3),
        ddpg=dataclasses.replace(base.ddpg, learning_starts=64, buffer_size=2_000),
    )
    out = tmp_path_factory.mktemp("al_irl")
    result = train_al_irl(demos, cfg, out / "ckpt", progress=False, log_path=out / "log.json")
    return demos, cfg, out, result, env_config


def test_two_iterations_end_to_end(tiny_run) -> None:
    demos, cfg, out, result, env_config = tiny_run
    assert len(result.t) == 3 and np.all(np.isfinite(result.t))
    assert all(b <= a + 1e-9 for a, b in zip(result.t, result.t[1:]))  # the projection never moves away
    assert result.mus.shape == (3, 8) and result.thetas.shape == (3, 8)
    assert result.chosen == 1 + int(np.argmin(result.distances[1:]))
    log = json.loads((out / "log.json").read_text())
    assert log["t"] == pytest.approx(result.t) and len(log["history"]) == 3
    policy = load_policy(f"al-irl:{out / 'ckpt'}", env_config)
    obs = demos.observations[:1][0]
    np.testing.assert_allclose(policy.act(obs, None), result.policy().act(obs, None), rtol=1e-6)


def test_resume_continues_from_the_checkpoint(tiny_run) -> None:
    demos, cfg, out, result, _ = tiny_run
    again = train_al_irl(demos, cfg, out / "ckpt", progress=False)  # already finished: nothing to redo
    assert again.t == pytest.approx(result.t)
    shutil.copytree(out / "ckpt", out / "ckpt2")
    more = train_al_irl(demos, dataclasses.replace(cfg, max_iterations=3), out / "ckpt2", progress=False)
    assert len(more.t) == 4 and more.t[:3] == pytest.approx(result.t)
    with pytest.raises(ValueError, match="different config"):
        train_al_irl(demos, dataclasses.replace(cfg, k=9), out / "ckpt", progress=False)
