"""Two dogs that learn: BC on 2-dog demonstrations, centralised (Gymnasium) and shared per dog (PettingZoo)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from agents.bc import BCConfig, _pairs, save_bc, train_bc
from agents.data.demonstrations import record_demonstrations
from agents.evaluation.metrics import evaluate
from agents.multi_dog import SharedActorPolicy
from agents.policies import load_policy
from shepherd_cli.main import main
from shepherd_phys.builtin import builtin_policy
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.parallel import ShepherdParallelEnv
from shepherd_phys.parallel_rollout import run_parallel_episode
from shepherd_phys.rollout import run_episode

WORLD = make_config(n_dogs=2, n_sheep=6, max_steps=40)
CFG = BCConfig(epochs=3)


@pytest.fixture(scope="module")
def demos():
    return record_demonstrations(WORLD, builtin_policy("multi", WORLD), n_episodes=2, seed=0, progress=False)


@pytest.fixture(scope="module")
def checkpoints(demos, tmp_path_factory):
    """``{"centralised": DIR, "shared": DIR}``: 2-dog BC checkpoints of each kind."""
    root = tmp_path_factory.mktemp("two_dogs")
    out = {}
    for name, cfg in (("centralised", CFG), ("shared", BCConfig(epochs=3, per_dog=True))):
        save_bc(root / name, train_bc(demos, cfg, progress=False), cfg, demos)
        out[name] = root / name
    return out


def _evaluate(directory, capsys, *extra):
    assert main(["evaluate", "--policy", f"bc:{directory}", "--episodes", "2", "--json", "--no-progress", *extra]) == 0
    return json.loads(capsys.readouterr().out)


def test_centralised_bc_maps_the_whole_observation_to_every_dogs_action(demos, checkpoints, capsys):
    assert train_bc(demos, CFG, progress=False).actor.network_spec()["obs_dim"] == 16
    policy = load_policy(f"bc:{checkpoints['centralised']}", WORLD)
    assert not isinstance(policy, SharedActorPolicy) and policy.actor.act_dim == 4
    summary = _evaluate(checkpoints["centralised"], capsys)
    assert summary["interface"] == "gymnasium" and summary["episodes"] == 2


def test_shared_bc_is_fitted_on_every_dogs_row_and_plays_in_the_parallel_env(demos, checkpoints, capsys):
    x, y = _pairs(demos, list(range(demos.n_episodes)), per_dog=True)
    assert x.shape == (2 * demos.n_samples, 8) and y.shape == (2 * demos.n_samples, 2)
    torch.testing.assert_close(x[1], torch.as_tensor(demos.observations[0, 1]))  # step 0, dog 1
    policy = load_policy(f"bc:{checkpoints['shared']}", WORLD)
    assert isinstance(policy, SharedActorPolicy) and (policy.actor.obs_dim, policy.actor.act_dim) == (8, 2)
    summary = _evaluate(checkpoints["shared"], capsys)
    assert summary["interface"] == "pettingzoo" and summary["episodes"] == 2
    result = evaluate(policy, WORLD, episodes=2, seed=5000, progress=False, parallel=True)
    assert summary["per_episode"]["steps"] == result.steps.tolist()


def test_shared_policy_acts_per_row_and_the_parallel_rollout_is_the_gymnasium_one(checkpoints):
    policy = load_policy(f"bc:{checkpoints['shared']}", WORLD)
    env = ShepherdEnv(WORLD)
    obs, _ = env.reset(seed=3)
    joint = policy.act(obs, env)
    assert joint.shape == (2, 2) and joint.dtype == np.float32
    np.testing.assert_array_equal(joint, np.stack([policy.act(obs[0]), policy.act(obs[1])]))
    gym_ep = run_episode(env, policy, seed=7)
    par_ep = run_parallel_episode(ShepherdParallelEnv(ShepherdEnv(WORLD)), policy, seed=7)
    assert (par_ep.steps, par_ep.success, par_ep.terminated, par_ep.truncated) == (
        gym_ep.steps,
        gym_ep.success,
        gym_ep.terminated,
        gym_ep.truncated,
    )
    for field in ("observations", "actions", "rewards", "dog_positions", "gcm_positions"):
        np.testing.assert_array_equal(getattr(par_ep, field), getattr(gym_ep, field))
    assert par_ep.contacts == gym_ep.contacts


def test_a_winning_parallel_episode_ends_with_the_envs_success():
    """The team heuristic's own actions, fed to each agent: the parallel rollout's success and steps
    are the Gymnasium env's."""

    class Replay:
        name = "replay"

        def __init__(self, actions):
            self.rows = iter(actions.reshape(-1, 2))

        def reset(self, seed=None):
            pass

        def act(self, obs):
            return next(self.rows)

    world = make_config(n_dogs=2, n_sheep=10, max_steps=300)
    expert = run_episode(ShepherdEnv(world), builtin_policy("multi", world), seed=5001)
    assert expert.success
    replay = run_parallel_episode(ShepherdParallelEnv(ShepherdEnv(world)), Replay(expert.actions), seed=5001)
    assert (replay.success, replay.steps) == (True, expert.steps)
    np.testing.assert_array_equal(replay.observations, expert.observations)


@pytest.mark.parametrize("name", ["centralised", "shared"])
def test_evaluate_records_a_video_of_a_two_dog_checkpoint(checkpoints, tmp_path, capsys, name):
    pytest.importorskip("cv2")
    video = tmp_path / f"{name}.mp4"
    assert _evaluate(checkpoints[name], capsys, "--video", str(video))["episodes"] == 2
    assert video.stat().st_size > 0


def test_one_dog_per_dog_bc_is_the_centralised_one():
    world = make_config(n_sheep=5, max_steps=30)
    one = record_demonstrations(world, builtin_policy("planner", world), n_episodes=2, seed=0, progress=False)
    a = train_bc(one, CFG, progress=False).actor.state_dict()
    b = train_bc(one, BCConfig(epochs=3, per_dog=True), progress=False).actor.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize(
    ("name", "dogs", "trained", "world"),
    [
        ("one_dog", 2, "1 dog (observation (6,), action (2,))", "2 dogs (observation (2, 8), action (2, 2))"),
        ("shared", 3, "2 dogs (each dog's row (8,), its action (2,))", "3 dogs (each dog's row (10,)"),
        ("shared", 1, "2 dogs (each dog's row (8,)", "1 dog (each dog's row (6,)"),
    ],
)
def test_a_checkpoint_for_other_dogs_is_refused_in_one_line(checkpoints, tmp_path, capsys, name, dogs, trained, world):
    if name == "one_dog":
        cfg = make_config(n_sheep=5, max_steps=30)
        one = record_demonstrations(cfg, builtin_policy("planner", cfg), n_episodes=2, seed=0, progress=False)
        save_bc(tmp_path / "one", train_bc(one, CFG, progress=False), CFG, one)
        directory = tmp_path / "one"
    else:
        directory = checkpoints[name]
    assert main(["evaluate", "--policy", f"bc:{directory}", "--set", f"n_dogs={dogs}", "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and trained in err and world in err, err
