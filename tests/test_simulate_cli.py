"""`shepherd-phys simulate` and the episode record it is built on."""

import json
import subprocess
import sys

import numpy as np
import pytest

from shepherd_cli.commands import evaluate as cli_evaluate
from shepherd_cli.main import build_parser, main
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.policies import RandomPolicy, StrombomShepherd
from shepherd_phys.rollout import CONTACT_NAMES, Episode, run_episode


def test_simulate_json_summary(capsys):
    assert main(["simulate", "--episodes", "3", "--seed", "1000", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    env = ShepherdEnv()
    direct = [run_episode(env, StrombomShepherd(env.config), seed) for seed in (1000, 1001, 1002)]
    assert out["episodes"] == 3
    assert out["success_rate"] == pytest.approx(np.mean([e.success for e in direct]))
    assert out["mean_steps"] == pytest.approx(np.mean([e.steps for e in direct]))
    assert out["std_steps"] == pytest.approx(np.std([e.steps for e in direct]))
    assert out["reward_per_action"] == pytest.approx(np.mean([e.reward_per_action for e in direct]))


def test_simulate_refuses_unknown_policy(capsys):
    assert main(["simulate", "--policy", "telepathy", "--episodes", "1"]) == 2
    assert "unknown policy" in capsys.readouterr().err


def test_simulate_without_cv2_or_torch_imports():
    code = (
        "import sys; from shepherd_cli.main import main; main(['simulate','--episodes','1','--max-steps','20']); "
        "assert 'torch' not in sys.modules and 'cv2' not in sys.modules, [m for m in ('torch','cv2') if m in sys.modules]"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


def test_episode_record_is_consistent():
    env = ShepherdEnv(max_steps=40)
    ep = run_episode(env, RandomPolicy(), seed=5)
    assert ep.steps == 40 and ep.truncated and not ep.success
    assert ep.observations.shape == (41, 6) and ep.actions.shape == (40, 2) and ep.rewards.shape == (40,)
    assert ep.dog_positions.shape == (41, 2) and ep.gcm_positions.shape == (41, 2)
    assert ep.reward_per_action == pytest.approx(ep.rewards.sum() / 40, rel=1e-6)
    again = run_episode(env, RandomPolicy(), seed=5)
    assert np.array_equal(ep.observations, again.observations) and np.array_equal(ep.actions, again.actions)
    with pytest.raises(ValueError, match="T \\+ 1"):
        Episode(ep.observations[:-1], ep.actions, ep.rewards, 5, False, False, True, ep.dog_positions, ep.gcm_positions)


def test_heuristic_episode_succeeds_and_earns_the_bonus():
    env = ShepherdEnv()
    ep = run_episode(env, StrombomShepherd(env.config), seed=1000)
    assert ep.success and ep.terminated and ep.rewards[-1] > 9.0
    assert np.hypot(*(ep.gcm_positions[-1] - env.target)) < env.config.task.success_radius


def test_simulate_records_a_video_that_reads_back(tmp_path, capsys):
    cv2 = pytest.importorskip("cv2")
    path = tmp_path / "sim.mp4"
    assert main(["simulate", "--episodes", "1", "--max-steps", "12", "--video", str(path), "--json"]) == 0
    capture = cv2.VideoCapture(str(path))
    frames = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    capture.release()
    assert frames == 13  # one after reset, one per step
    assert json.loads(capsys.readouterr().out)["episodes"] == 1


def test_episode_counts_contacts_per_kind_and_the_summaries_report_their_means(capsys):
    env = ShepherdEnv(n_sheep=20, max_steps=60)
    policy = StrombomShepherd(env.config)
    episodes = []
    for seed in (7, 8):
        obs, _ = env.reset(seed=seed)
        policy.reset(seed)
        totals = dict.fromkeys(CONTACT_NAMES, 0)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(policy.act(obs, env))
            for kind in CONTACT_NAMES:
                totals[kind] += info["contacts"][kind]
            done = terminated or truncated
        episodes.append(run_episode(env, policy, seed))
        assert episodes[-1].contacts == totals
    assert sum(episodes[0].contacts.values()) > 0  # 20 sheep in a 60-step episode touch
    expected = {kind: np.mean([e.contacts[kind] for e in episodes]) for kind in CONTACT_NAMES}

    assert main(["simulate", "--episodes", "2", "--seed", "7", "--sheep", "20", "--max-steps", "60", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["contacts"] == pytest.approx(expected)
    args = build_parser().parse_args(
        [
            "evaluate",
            "--policy",
            "strombom",
            "--episodes",
            "2",
            "--seed",
            "7",
            "--sheep",
            "20",
            "--max-steps",
            "60",
            "--json",
            "--no-progress",
        ]
    )
    assert cli_evaluate(args) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["contacts"] == pytest.approx(expected)
    assert result["per_episode"]["contacts"] == [e.contacts for e in episodes]
