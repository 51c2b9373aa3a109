"""Evaluation metrics (Table III columns), policy specs, the figures and the evaluate CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.checkpoint import save_checkpoint
from agents.evaluation.metrics import EvalResult, format_row
from agents.evaluation.plots import (
    plot_bc_loss,
    plot_performance_profiles,
    plot_reward_sources,
    plot_saturation,
    plot_t_over_seeds,
    plot_trajectories,
)
from agents.policies import load_policy, parse_spec
from agents.rl.networks import Actor
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.policies import StrombomShepherd
from shepherd_phys.rollout import Episode, run_episodes


def _episode(rewards: list[float], success: bool, seed: int) -> Episode:
    """A hand-made episode with the given per-step rewards and a straight dog/GCM path."""
    t = len(rewards)
    path = np.linspace([120.0, 120.0], [10.0, 10.0], t + 1)
    return Episode(
        observations=np.zeros((t + 1, 6), np.float32),
        actions=np.zeros((t, 2), np.float32),
        rewards=np.asarray(rewards, np.float32),
        seed=seed,
        success=success,
        terminated=success,
        truncated=not success,
        dog_positions=path + 5.0,
        gcm_positions=path,
    )


def test_metrics_match_hand_computed_episodes() -> None:
    # Episode A: 3 steps, total 0.1+0.1+10 = 10.2 -> 3.4 per action, success.
    # Episode B: 2 steps, total -0.1-0.1 = -0.2 -> -0.1 per action, failure.
    episodes = [_episode([0.1, 0.1, 10.0], True, 5000), _episode([-0.1, -0.1], False, 5001)]
    s = EvalResult("hand", episodes).summary()
    assert s["episodes"] == 2 and s["first_seed"] == 5000
    assert s["success_rate"] == 0.5
    assert s["mean_steps"] == pytest.approx(2.5)
    assert s["std_steps"] == pytest.approx(0.5)  # population std of (3, 2)
    assert s["reward_per_action"] == pytest.approx(1.65, abs=1e-6)  # mean of (3.4, -0.1)
    assert s["std_reward_per_action"] == pytest.approx(1.75, abs=1e-6)
    assert s["per_episode"]["steps"] == [3, 2]
    assert s["per_episode"]["success"] == [True, False]
    assert format_row("hand", s) == "| hand | 1.650 ± 1.750 | 2.5 ± 0.5 | 50 % |"
    json.dumps(s)  # JSON-able


def test_single_episode_std_is_zero_and_empty_is_refused() -> None:
    s = EvalResult("one", [_episode([0.1, -0.1, 0.1], True, 7)]).summary()
    assert s["std_steps"] == 0.0 and s["std_reward_per_action"] == 0.0
    assert s["reward_per_action"] == pytest.approx(0.1 / 3, abs=1e-6)
    with pytest.raises(ValueError):
        EvalResult("none", [])


@pytest.mark.parametrize("spec", ["foo", "bc", "bc:", "ppo:somewhere", ":dir", "Strombom"])
def test_bad_spec_is_refused(spec: str) -> None:
    with pytest.raises(ValueError, match="bad policy spec"):
        parse_spec(spec)


def test_missing_and_wrong_kind_checkpoints_are_refused(tmp_path: Path) -> None:
    cfg = make_config("open")
    with pytest.raises(ValueError, match="no such checkpoint"):
        load_policy(f"bc:{tmp_path / 'absent'}", cfg)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="checkpoint"):
        load_policy(f"ddpg:{tmp_path / 'empty'}", cfg)
    actor = Actor(6, 2)
    save_checkpoint(
        tmp_path / "ddpg",
        "ddpg",
        {"env_config": cfg.to_dict(), "network": actor.network_spec()},
        {"actor": actor.state_dict()},
    )
    with pytest.raises(ValueError, match="kind"):
        load_policy(f"bc:{tmp_path / 'ddpg'}", cfg)
    policy = load_policy(f"ddpg:{tmp_path / 'ddpg'}", cfg)
    action = policy.act(np.array([10, -5, 3, 4, 100, 90], np.float32), None)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)


def test_builtin_policies_load() -> None:
    cfg = make_config("open")
    assert load_policy("strombom", cfg).name == "strombom"
    assert load_policy("random", cfg).name == "random"


def test_figures_are_written(tmp_path: Path) -> None:
    cfg = make_config("gate")
    ep = _episode([0.1] * 30, True, 5000)
    paths = [
        plot_bc_loss({"train": np.exp(-np.arange(50) / 10) + 0.1}, tmp_path / "fig2.png"),
        plot_t_over_seeds([[40.0, 12.0, 5.0, 2.5], [41.0, 9.0]], tmp_path / "fig3.png", floor=2.4, chosen=[3, 1]),
        plot_performance_profiles(
            {"A": np.linspace(1, 0, 11)},
            {"A": np.stack([np.linspace(1, 0, 11)] * 2)},
            np.linspace(0, 1, 11),
            tmp_path / "pp.png",
        ),
        plot_trajectories({"A": ep, "B": ep}, cfg, tmp_path / "fig4.png"),
        plot_saturation(
            {
                "seed 0": [
                    {"success_rate": 0.0, "mean_steps": 1000.0},  # pi_0: no actor, skipped
                    {"success_rate": 1.0, "mean_steps": 232.8, "actor_saturation": 0.29},
                    {"success_rate": 0.0, "mean_steps": 1000.0, "actor_saturation": 0.74},
                ]
            },
            tmp_path / "saturation.png",
        ),
        plot_reward_sources(
            {
                "seed 0": [
                    {"distance": 1.5, "reward_ratio": 1.02, "success_rate": 1.0},
                    {"distance": 13.9, "reward_ratio": 4.7, "success_rate": 0.0},
                ]
            },
            1.0,
            tmp_path / "sources.png",
        ),
    ]
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    names = ["fig2.png", "fig3.png", "fig4.png", "pp.png", "saturation.png", "sources.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == names  # no temp files


def test_evaluate_cli_json_on_three_strombom_episodes(tmp_path: Path) -> None:
    video = tmp_path / "first.mp4"
    out = subprocess.run(
        [
            str(Path(sys.executable).parent / "shepherd-phys"),
            "evaluate",
            "--policy",
            "strombom",
            "--episodes",
            "3",
            "--seed",
            "5000",
            "--json",
            "--video",
            str(video),
        ],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    )
    result = json.loads(out.stdout)  # exactly one JSON object on stdout
    for key in ("episodes", "success_rate", "mean_steps", "std_steps", "reward_per_action", "std_reward_per_action"):
        assert key in result
    assert result["episodes"] == 3
    assert result["per_episode"]["seeds"] == [5000, 5001, 5002]
    env = ShepherdEnv()
    direct = run_episodes(env, StrombomShepherd(env.config), 3, 5000, progress=False)
    assert result["success_rate"] == pytest.approx(np.mean([e.success for e in direct]))
    assert result["mean_steps"] == pytest.approx(np.mean([e.steps for e in direct]))
    assert video.stat().st_size > 0
