"""DAgger: the learner drives, the demonstrator labels; rounds add data; the chosen round is the best
on validation seeds; checkpoints play in both multi-dog interfaces; what it cannot learn from is refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents.bc import BCConfig
from agents.dagger import DAggerConfig, demonstrator_of, labelled_rollouts, train_dagger
from agents.data.demonstrations import Demonstrations, record_demonstrations
from agents.multi_dog import SharedActorPolicy
from agents.policies import load_policy
from agents.registry import algorithm
from shepherd_cli.main import main
from shepherd_phys.builtin import builtin_policy
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.policies import RandomPolicy
from shepherd_phys.rollout import run_episode

ONE_DOG = make_config(n_sheep=4, max_steps=50)
TWO_DOGS = make_config(n_dogs=2, n_sheep=6, max_steps=40)
TINY = DAggerConfig(bc=BCConfig(epochs=3), rounds=2, episodes=2, mc_episodes=2)


@pytest.fixture(scope="module")
def planner_demos():
    return record_demonstrations(ONE_DOG, n_episodes=2, seed=0, progress=False)


def test_the_learner_drives_and_the_demonstrator_labels_every_state_it_visits():
    learner, demonstrator = RandomPolicy(), builtin_policy("planner", ONE_DOG)
    (labelled,), success = labelled_rollouts(learner, demonstrator, ONE_DOG, 1, seed=7)
    env = ShepherdEnv(ONE_DOG)
    alone = run_episode(env, RandomPolicy(), 7)  # the same learner, unlabelled: the same states
    np.testing.assert_array_equal(labelled.observations, alone.observations)
    assert success == float(alone.success)
    replay = builtin_policy("planner", ONE_DOG)  # what the planner says at each of those states
    obs, _ = env.reset(seed=7)
    replay.reset(7)
    expected = []
    for action in alone.actions:
        expected.append(replay.act(obs, env))
        obs, *_ = env.step(action)
    np.testing.assert_array_equal(labelled.actions, np.stack(expected).astype(np.float32))
    assert not np.array_equal(labelled.actions, alone.actions)


def test_a_demonstrator_as_learner_labels_its_own_actions():
    planner = builtin_policy("planner", ONE_DOG)
    (labelled,), _ = labelled_rollouts(planner, builtin_policy("planner", ONE_DOG), ONE_DOG, 1, seed=3)
    alone = run_episode(ShepherdEnv(ONE_DOG), builtin_policy("planner", ONE_DOG), 3)
    np.testing.assert_array_equal(labelled.actions, alone.actions)


def test_rounds_add_the_rollouts_and_the_best_validated_round_is_returned(planner_demos):
    result = train_dagger(planner_demos, TINY, progress=False)
    pairs = [r["pairs"] for r in result.rounds]
    assert [r["round"] for r in result.rounds] == [0, 1, 2] and pairs[0] == planner_demos.n_samples
    assert pairs[0] < pairs[1] < pairs[2] == result.demos.n_samples
    assert result.demos.n_episodes == planner_demos.n_episodes + 2 * TINY.episodes
    scores = [(r["validation_success"], -r["validation_steps"]) for r in result.rounds]
    assert scores[result.chosen] == max(scores)
    again = train_dagger(planner_demos, TINY, progress=False)  # deterministic under the seed
    for a, b in zip(result.bc.actor.state_dict().values(), again.bc.actor.state_dict().values()):
        assert torch.equal(a, b)
    other = train_dagger(planner_demos, TINY.with_seed(1), progress=False)
    assert not np.array_equal(other.demos.seeds, result.demos.seeds)  # another training seed, other rollouts


@pytest.mark.parametrize("per_dog", [False, True])
def test_a_two_dog_checkpoint_plays_in_its_interface(tmp_path, per_dog):
    demos = record_demonstrations(TWO_DOGS, builtin_policy("multi", TWO_DOGS), n_episodes=2, seed=0, progress=False)
    cfg = DAggerConfig(bc=BCConfig(epochs=2, per_dog=per_dog), rounds=1, episodes=1, mc_episodes=1)
    trained = algorithm("dagger").train(cfg, demos, tmp_path / "ck")
    policy = load_policy(f"dagger:{tmp_path / 'ck'}", TWO_DOGS)
    assert isinstance(policy, SharedActorPolicy) == per_dog
    assert trained.summary["chosen"] in (0, 1) and len(trained.summary["rounds"]) == 2
    with pytest.raises(ValueError, match="play it with n_dogs=2"):
        load_policy(f"dagger:{tmp_path / 'ck'}", make_config(n_dogs=3, n_sheep=6))


@pytest.mark.parametrize("source", ["human", "random"])
def test_demonstrations_dagger_cannot_ask_are_refused(planner_demos, source):
    demos = Demonstrations.from_episodes(planner_demos.episodes(), ONE_DOG, source)
    with pytest.raises(ValueError, match=f"built-in policy.*from '{source}'"):
        demonstrator_of(demos)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"rounds": -1}, "rounds must be an integer >= 0"),
        ({"episodes": 0}, "episodes must be an integer >= 1"),
        ({"mc_episodes": True}, "mc_episodes must be an integer >= 1"),
        ({"rounds": 11, "episodes": 100}, "at most 1000"),
        ({"mc_episodes": 1001}, "at most 1000"),
        ({"bc": {"epochs": 3}}, "must be a BCConfig"),
        ({"seed": 1.5}, "seed must be an integer"),
    ],
)
def test_bad_configs_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        DAggerConfig(**fields)


def test_cli_trains_dagger_and_refuses_a_persons_demonstrations(planner_demos, tmp_path, capsys):
    planner_demos.save(tmp_path / "planner.npz")
    Demonstrations.from_episodes(planner_demos.episodes(), ONE_DOG, "human").save(tmp_path / "human.npz")
    flags = ["--epochs", "2", "--rounds", "1", "--episodes", "1", "--mc-episodes", "1", "--no-progress"]
    assert (
        main(["train", "dagger", "--demos", str(tmp_path / "planner.npz"), "--out", str(tmp_path / "ck"), *flags]) == 0
    )
    assert "dagger: 1 rounds of 1 labelled rollouts" in capsys.readouterr().out
    assert main(["evaluate", "--policy", f"dagger:{tmp_path / 'ck'}", "--episodes", "1"]) == 0
    assert "dagger:" in capsys.readouterr().out
    code = main(["train", "dagger", "--demos", str(tmp_path / "human.npz"), "--out", str(tmp_path / "h"), *flags])
    err = capsys.readouterr().err
    assert code == 2 and "from 'human'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "h").exists()


def test_train_bc_per_dog_flag_saves_a_shared_checkpoint(tmp_path):
    demos = record_demonstrations(TWO_DOGS, builtin_policy("multi", TWO_DOGS), n_episodes=2, seed=0, progress=False)
    demos.save(tmp_path / "d.npz")
    args = ["train", "bc", "--demos", str(tmp_path / "d.npz"), "--out", str(tmp_path / "ck"), "--epochs", "2"]
    assert main([*args, "--per-dog", "--no-progress"]) == 0
    assert isinstance(load_policy(f"bc:{tmp_path / 'ck'}", TWO_DOGS), SharedActorPolicy)
