"""Evolution strategies (``agents.rl.es``) and AL-IRL with ES as its RL step, on tiny budgets."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import numpy as np
import pytest
import torch

from agents.bc import BCConfig
from agents.data.demonstrations import record_demonstrations
from agents.irl.al_irl import ALIRLConfig, LearnedReturn, train_al_irl
from agents.irl.feature_expectations import discounted_feature_sum
from agents.irl.features import RBFFeatureMap
from agents.policies import load_policy
from agents.rl.es import ESConfig, EvolutionStrategy, Population, minus_steps, play, rank_gradient
from agents.rl.networks import Actor
from agents.sweeps.jobs import JOBS, _al_irl_config
from shepherd_phys.config import make_config
from shepherd_phys.vector import ShepherdVectorEnv
from tests.test_al_irl import RecordingLogger

TINY_WORLD = make_config("open", n_sheep=3, max_steps=30)


def paddocks(n: int) -> ShepherdVectorEnv:
    """A vector env of ``n`` TINY_WORLD paddocks for ``play``."""
    return ShepherdVectorEnv(n, config=TINY_WORLD)


def right_of_the_flock(episodes) -> np.ndarray:
    """A strong, smooth objective for a learning test: the dog's mean x offset from the flock's centre."""
    return np.array([obs[: n + 1, 0].mean() for obs, n in zip(episodes.observations, episodes.lengths)])


def test_population_acts_as_the_actor_and_round_trips_its_weights() -> None:
    torch.manual_seed(1)
    actor = Actor(6, 2, hidden=(5, 4), obs_scale=0.02)
    pop = Population(actor)
    theta = pop.flatten(actor)
    assert theta.shape == (6 * 5 + 5 + 5 * 4 + 4 + 4 * 2 + 2,)
    obs = np.random.default_rng(0).normal(scale=50.0, size=(3, 7, 6)).astype(np.float32)
    thetas = np.stack([theta, theta + 0.1, theta - 0.2])
    acts = pop.act(pop.layers(thetas), obs)
    for p in range(3):
        with torch.no_grad():
            expected = pop.actor(thetas[p])(torch.from_numpy(obs[p])).numpy()
        np.testing.assert_allclose(acts[p], expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(pop.flatten(pop.actor(theta)), theta, rtol=1e-6)


def test_rank_gradient_by_hand() -> None:
    eps = np.array([[1.0, 0.0], [0.0, 1.0]])
    # fitness of theta + sigma eps_1, + eps_2, - eps_1, - eps_2: ranks 3, 0, 1, 2 -> 0.5, -0.5, -1/6, 1/6
    grad = rank_gradient(eps, np.array([3.0, 0.0, 1.0, 2.0]), sigma=0.5)
    np.testing.assert_allclose(grad, [(0.5 + 1 / 6) / 2, (-0.5 - 1 / 6) / 2])
    # ranks: any increasing transform of the fitness gives the same step
    np.testing.assert_allclose(rank_gradient(eps, np.exp(np.array([3.0, 0.0, 1.0, 2.0]) * 9), 0.5), grad)


def test_es_climbs_an_objective_in_five_iterations() -> None:
    torch.manual_seed(0)
    start = Actor(6, 2)
    cfg = ESConfig(iterations=5, pairs=4, sigma=0.05, lr=0.05, episodes=2)
    es = EvolutionStrategy(start, cfg, TINY_WORLD, np.random.default_rng(0), first_seed=1_000)
    for _ in range(cfg.iterations):
        es.step(right_of_the_flock)
    pop, seeds = Population(start), list(range(900, 904))  # held-out starts
    before = right_of_the_flock(play(pop, pop.flatten(start)[None], seeds, paddocks(4))).mean()
    after = right_of_the_flock(play(pop, es.theta[None], seeds, paddocks(4))).mean()
    assert after > before + 5.0  # measured: -14.6 -> 0.4 paddock units


def test_es_is_deterministic_and_takes_fresh_seeds_each_iteration() -> None:
    torch.manual_seed(0)
    start = Actor(6, 2)
    cfg = ESConfig(iterations=2, pairs=2, episodes=2)
    runs = []
    for _ in range(2):
        es = EvolutionStrategy(start, cfg, TINY_WORLD, np.random.default_rng(7), first_seed=500)
        traces = [es.step(minus_steps) for _ in range(2)]
        runs.append((es.theta.copy(), traces, es.next_seed))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1] and runs[0][2] == 504
    assert not np.array_equal(runs[0][0], Population(start).flatten(start))


def test_play_scores_every_candidate_on_the_same_starts() -> None:
    torch.manual_seed(0)
    start = Actor(6, 2)
    pop = Population(start)
    theta = pop.flatten(start)
    episodes = play(pop, np.stack([theta, theta]), [3, 4, 5], paddocks(6))
    assert episodes.observations.shape[0] == 6 and episodes.lengths.shape == (6,)
    np.testing.assert_array_equal(episodes.observations[:3], episodes.observations[3:])  # same weights, same seeds
    assert np.all(episodes.steps[~episodes.arrived] == 1000.0)
    np.testing.assert_array_equal(minus_steps(episodes), -episodes.steps)


def test_play_replays_its_seeds_in_a_reused_env() -> None:
    """One env serves a whole search: after other weights and other seeds, a call gives what a
    fresh env gives, bit for bit (the reset rebuilds every paddock)."""
    torch.manual_seed(0)
    pop = Population(Actor(6, 2))
    theta = pop.flatten(pop.template)
    thetas = np.stack([theta, theta + 0.05])
    fresh = play(pop, thetas, [8, 9], paddocks(4))
    env = paddocks(4)
    play(pop, np.stack([theta - 0.05, theta]), [1, 2], env)
    reused = play(pop, thetas, [8, 9], env)
    np.testing.assert_array_equal(reused.observations, fresh.observations)
    np.testing.assert_array_equal(reused.lengths, fresh.lengths)
    np.testing.assert_array_equal(reused.arrived, fresh.arrived)


def test_play_refuses_an_env_of_the_wrong_size() -> None:
    pop = Population(Actor(6, 2))
    with pytest.raises(ValueError, match="2 actors x 3 seeds = 6 paddocks, got 4"):
        play(pop, np.stack([pop.flatten(pop.template)] * 2), [1, 2, 3], paddocks(4))


@pytest.mark.parametrize("name", ["iterations", "pairs", "episodes", "snapshot_every"])
@pytest.mark.parametrize("bad", [0, -3, 1.5, True, "4", None])
def test_es_config_refuses_counts_that_are_not_positive_integers(name, bad) -> None:
    with pytest.raises(ValueError, match=f"ESConfig.{name} must be an integer >= 1"):
        ESConfig(**{name: bad})


@pytest.mark.parametrize("name", ["sigma", "lr"])
@pytest.mark.parametrize("bad", [0.0, -0.1, math.nan, math.inf, True, "0.1", None, 10**400])
def test_es_config_refuses_step_sizes_that_are_not_positive_reals(name, bad) -> None:
    with pytest.raises(ValueError, match=f"ESConfig.{name}"):
        ESConfig(**{name: bad})


@pytest.mark.parametrize("bad", [-1, 2.0, False, "200000"])
def test_es_config_refuses_bad_seeds(bad) -> None:
    with pytest.raises(ValueError, match="ESConfig.seed must be an integer >= 0"):
        ESConfig(seed=bad)
    with pytest.raises(ValueError, match="training seed must be an integer"):
        ESConfig().with_seed(bad if bad != 2.0 else 1_001)


def test_learned_return_is_w_dot_the_discounted_feature_sum() -> None:
    rng = np.random.default_rng(0)
    fmap = RBFFeatureMap.fit(rng.normal(size=(40, 6)) * 30, k=4, seed=0)
    cfg = ALIRLConfig(goal_feature=True)
    w = rng.normal(size=5)
    torch.manual_seed(0)
    pop = Population(Actor(6, 2))
    episodes = play(pop, pop.flatten(pop.template)[None], [1, 2], paddocks(2))
    values = LearnedReturn(fmap, w, cfg)(episodes)
    for i in range(2):
        n = episodes.lengths[i]
        mu = discounted_feature_sum(
            fmap, episodes.observations[i, : n + 1], 0.99, bool(episodes.arrived[i]), True, True
        )
        assert values[i] == pytest.approx(w @ mu)


@pytest.fixture(scope="module")
def es_run(tmp_path_factory):
    env_config = make_config("open", n_sheep=3, max_steps=40)
    demos = record_demonstrations(env_config, n_episodes=3, seed=0, progress=False)
    cfg = ALIRLConfig.evolution(
        k=8,
        kmeans_n_init=1,
        max_iterations=2,
        mc_episodes=2,
        stop_when_stalled=False,
        bc=BCConfig(epochs=3),
        es=ESConfig(iterations=2, pairs=1, episodes=2, snapshot_every=1),
    )
    out = tmp_path_factory.mktemp("al_irl_es")
    result = train_al_irl(demos, cfg, out / "ckpt", progress=False, log_path=out / "log.json")
    return demos, cfg, out, result, env_config


def test_es_step_runs_algorithm_1_end_to_end(es_run) -> None:
    demos, cfg, out, result, env_config = es_run
    assert cfg.rl_step == "es" and cfg.goal_feature
    assert len(result.t) == 3 and all(b <= a + 1e-9 for a, b in zip(result.t, result.t[1:]))
    assert result.mus.shape == (3, 9)  # K + the goal feature
    log = json.loads((out / "log.json").read_text())
    for i in (1, 2):
        h = log["history"][i]
        assert h["es_seconds"] > 0 and "ddpg_seconds" not in h
        w = result.thetas[i - 1] / np.linalg.norm(result.thetas[i - 1])
        assert h["reward_policy"] == pytest.approx(w @ result.mus[i])
    policy = load_policy(f"al-irl:{out / 'ckpt'}", env_config)
    obs = demos.observations[:3]
    np.testing.assert_allclose(policy.act_batch(obs), result.policy().act_batch(obs), rtol=1e-6)
    header = json.loads((out / "ckpt" / "checkpoint.json").read_text())
    assert not any(name.startswith("last_") for name in header.get("tensors", {}))  # no DDPG agent to keep


def test_es_step_resumes_to_the_same_result(es_run, tmp_path) -> None:
    demos, cfg, out, result, _ = es_run
    shutil.copytree(out / "ckpt", tmp_path / "ckpt")
    longer = dataclasses.replace(cfg, max_iterations=3)
    resumed = train_al_irl(demos, longer, tmp_path / "ckpt", progress=False)
    assert resumed.t[:3] == pytest.approx(result.t, rel=0, abs=0)
    fresh = train_al_irl(demos, longer, tmp_path / "fresh", progress=False)
    assert fresh.t == resumed.t  # the third ES step repeats exactly after a resume


def test_es_step_logs_its_centre_every_iteration(es_run, tmp_path) -> None:
    demos, cfg, *_ = es_run
    logger = RecordingLogger()
    train_al_irl(demos, cfg, tmp_path / "ckpt", progress=False, logger=logger)
    steps = sorted(step for tag, _, step in logger.scalars if tag == "es/centre_w_mu")
    assert steps == [1, 2, 3, 4]  # 2 ES iterations in each of 2 AL-IRL iterations
    assert {tag for tag, _, step in logger.scalars if step == 1} >= {"al_irl/es_seconds", "es/centre_steps"}


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"rl_step": "sgd"}, "rl_step must be one of ddpg, es"),
        ({"rl_step": None}, "rl_step must be one of"),
        ({"rl_step": "es", "bc_init": False}, 'rl_step="es" needs bc_init'),
    ],
)
def test_config_refuses_an_rl_step_that_cannot_run(overrides, message) -> None:
    with pytest.raises(ValueError, match=message):
        ALIRLConfig(**overrides)


def test_es_config_round_trips_through_the_checkpoint_dict() -> None:
    cfg = ALIRLConfig.evolution(es=ESConfig(iterations=7, sigma=0.03)).with_seed(2)
    again = ALIRLConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg and again.es.seed == 220_000


def test_a_sweep_cell_sets_the_es_step_and_its_budget() -> None:
    job = JOBS["al_irl"]
    cell = job.split({"rl_step": "es", "goal_feature": True, "es.iterations": 3, "es.sigma": 0.05})
    job.check(cell)
    cfg = _al_irl_config(cell, 2)
    assert cfg.rl_step == "es" and cfg.es == dataclasses.replace(ESConfig(iterations=3, sigma=0.05), seed=220_000)
    with pytest.raises(ValueError, match="ESConfig.iterations must be an integer"):
        job.check(job.split({"rl_step": "es", "es.iterations": 0}))
    assert "es.seed" not in job.learning_fields()  # the sweep seed moves it
