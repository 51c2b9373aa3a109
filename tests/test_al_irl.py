"""AL-IRL end to end on tiny budgets, its absorbing-goal reward, checkpoint and resume."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest
import torch

import agents.irl.al_irl as al_irl
import agents.registry as registry
from agents.bc import BCConfig
from agents.data.demonstrations import record_demonstrations
from agents.irl.al_irl import AbsorbingGoalReward, ALIRLConfig, _learn, _State, _stop_reason, noise_floor, train_al_irl
from agents.irl.feature_expectations import discounted_feature_sum, feature_expectations
from agents.policies import load_policy
from agents.rl.ddpg import load_actor
from agents.rl.networks import ActorPolicy
from agents.rl.rewards import LinearFeatureReward
from shepherd_cli.main import main
from shepherd_phys.config import make_config
from shepherd_phys.planner import PlannerShepherd
from shepherd_phys.policies import StrombomShepherd


def test_absorbing_goal_reward_pays_the_discounted_tail() -> None:
    base = lambda obs, next_obs, env_reward: np.full(len(obs), 0.5, np.float32)  # noqa: E731
    reward = AbsorbingGoalReward(base, gamma=0.9, success_radius=10.0)
    next_obs = np.zeros((2, 6), np.float32)
    next_obs[0, 4:6] = [30.0, 0.0]  # GCM far from the target
    next_obs[1, 4:6] = [3.0, 4.0]  # within the success radius: absorbing
    np.testing.assert_allclose(reward(next_obs, next_obs, np.zeros(2)), [0.5, 5.0], rtol=1e-6)
    # with a goal feature: R(s') now, then the goal state's weight 2 from the next step on forever
    with_goal = AbsorbingGoalReward(base, gamma=0.9, success_radius=10.0, goal_weight=2.0)
    np.testing.assert_allclose(with_goal(next_obs, next_obs, np.zeros(2)), [0.5, 0.5 + 0.9 / 0.1 * 2.0], rtol=1e-6)


def test_goal_reward_return_matches_theta_dot_mu() -> None:
    """The DDPG return of an episode under the goal-feature reward is (w . mu - w . phi(s_0)) / gamma."""
    gamma = 0.9

    def fmap(s):
        return np.asarray(s, dtype=np.float64)[:, :2] / 100.0

    obs = np.zeros((4, 6), np.float32)
    obs[:, 0:2] = [[10, 20], [30, 5], [7, 7], [1, 2]]
    obs[:, 4:6] = [[90, 90], [60, 60], [30, 30], [3, 4]]  # the last state is in the goal
    w = np.array([0.3, -0.5, 0.8])
    reward = AbsorbingGoalReward(LinearFeatureReward(fmap, w[:2]), gamma, 10.0, goal_weight=float(w[2]))
    r = reward(obs[:-1], obs[1:], np.zeros(3))
    ddpg_return = float((gamma ** np.arange(3)) @ r)
    mu = discounted_feature_sum(fmap, obs, gamma, terminated=True, goal_feature=True)
    assert ddpg_return == pytest.approx((w @ mu - w[:2] @ fmap(obs[:1])[0]) / gamma, rel=1e-5)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    env_config = make_config("open", n_sheep=3, max_steps=40)
    demos = record_demonstrations(env_config, n_episodes=3, seed=0, progress=False)
    base = ALIRLConfig()
    cfg = dataclasses.replace(
        base,
        k=8,
        kmeans_n_init=1,
        max_iterations=2,
        ddpg_steps=150,
        critic_warmup_steps=50,
        mc_episodes=2,
        stop_when_stalled=False,  # tiny budgets often keep the previous policy; run every iteration
        bc=BCConfig(epochs=3),
        ddpg=dataclasses.replace(base.ddpg, learning_starts=64, buffer_size=2_000),
    )
    out = tmp_path_factory.mktemp("al_irl")
    result = train_al_irl(demos, cfg, out / "ckpt", progress=False, log_path=out / "log.json")
    return demos, cfg, out, result, env_config


def test_two_iterations_end_to_end(tiny_run) -> None:
    demos, _cfg, out, result, env_config = tiny_run
    assert len(result.t) == 3 and np.all(np.isfinite(result.t))
    assert all(b <= a + 1e-9 for a, b in zip(result.t, result.t[1:]))  # the projection never moves away
    assert result.mus.shape == (3, 8) and result.thetas.shape == (3, 8)
    assert result.chosen == 1 + int(np.argmin(result.distances[1:]))
    log = json.loads((out / "log.json").read_text())
    assert log["t"] == pytest.approx(result.t) and len(log["history"]) == 3
    for i in (1, 2):  # each iteration's reward, applied to its policy and to the demonstrations
        w = result.thetas[i - 1] / np.linalg.norm(result.thetas[i - 1])
        h = log["history"][i]
        assert h["reward_policy"] == pytest.approx(w @ result.mus[i])
        assert h["reward_demonstrator"] == pytest.approx(w @ result.mu_expert)
    policy = load_policy(f"al-irl:{out / 'ckpt'}", env_config)
    obs = demos.observations[:1][0]
    np.testing.assert_allclose(policy.act(obs, None), result.policy().act(obs, None), rtol=1e-6)


def test_every_iterations_actor_loads_from_the_checkpoint(tiny_run) -> None:
    demos, _cfg, out, result, _ = tiny_run
    obs = demos.observations[:5]
    for i in (1, 2):
        actor = load_actor(out / "ckpt", "al-irl", tensor=f"actor_{i}")
        again = ActorPolicy(actor).act_batch(obs)
        chosen = ActorPolicy(load_actor(out / "ckpt", "al-irl")).act_batch(obs)
        assert (np.array_equal(again, chosen)) == (i == result.chosen)
    with pytest.raises(ValueError, match="actor_9.pt"):
        load_actor(out / "ckpt", "al-irl", tensor="actor_9")


def test_stop_reasons() -> None:
    assert _stop_reason([40.0], 2.0, 0, 4) is None  # only pi_0 so far
    assert _stop_reason([40.0, 1.5], 2.0, 1, 4).startswith("t <= epsilon")
    assert _stop_reason([40.0, 20.0, 20.0], 2.0, 2, 4).startswith("no progress")
    assert _stop_reason([40.0, 20.0, 20.0], 2.0, 2, 4, stop_when_stalled=False) is None
    assert _stop_reason([40.0, 20.0, 10.0, 9.0], 2.0, 3, 3) == "the maximum of 3 iterations"


def test_resume_continues_from_the_checkpoint(tiny_run) -> None:
    demos, cfg, out, result, _ = tiny_run
    again = train_al_irl(demos, cfg, out / "ckpt", progress=False)  # already finished: nothing to redo
    assert again.t == pytest.approx(result.t)
    shutil.copytree(out / "ckpt", out / "ckpt2")
    more = train_al_irl(demos, dataclasses.replace(cfg, max_iterations=3), out / "ckpt2", progress=False)
    assert len(more.t) == 4 and more.t[:3] == pytest.approx(result.t)
    with pytest.raises(ValueError, match="different config"):
        train_al_irl(demos, dataclasses.replace(cfg, k=9), out / "ckpt", progress=False)


def test_resume_reads_a_checkpoint_saved_before_newer_config_fields(tiny_run) -> None:
    demos, cfg, out, result, _ = tiny_run
    old = out / "ckpt_old"
    shutil.copytree(out / "ckpt", old)
    header = json.loads((old / "checkpoint.json").read_text())
    del header["config"]["success_guard"], header["config"]["ddpg"]["pre_activation_weight"]  # added later
    del header["config"]["background_radius"], header["config"]["background_feature"]
    del header["config"]["rl_step"], header["config"]["es"]
    (old / "checkpoint.json").write_text(json.dumps(header))
    again = train_al_irl(demos, cfg, old, progress=False)
    assert again.t == pytest.approx(result.t)
    header["config"]["ddpg"]["pre_activation_weight"] = 0.5  # a run with another setting is not resumed
    (old / "checkpoint.json").write_text(json.dumps(header))
    with pytest.raises(ValueError, match="different config"):
        train_al_irl(demos, cfg, old, progress=False)
    header["config"]["no_such_field"] = 1
    (old / "checkpoint.json").write_text(json.dumps(header))
    with pytest.raises(ValueError, match="unreadable config"):
        train_al_irl(demos, cfg, old, progress=False)


def test_noise_floor_is_zero_when_the_demos_are_the_mc_episodes(tiny_run) -> None:
    _, cfg, _, result, env_config = tiny_run
    # demonstrations recorded on exactly the MC seeds: mu_E and the demonstrator's MC estimate coincide
    demos = record_demonstrations(env_config, n_episodes=cfg.mc_episodes, seed=cfg.mc_seed, progress=False)
    mu_e = feature_expectations(result.feature_map, demos.episodes(), cfg.gamma, cfg.absorbing_goal)
    floor = noise_floor(demos, PlannerShepherd(env_config), result.feature_map, mu_e, cfg)
    assert floor["expert_vs_mc"] == pytest.approx(0.0, abs=1e-9)
    assert floor["mc_vs_mc"] > 0.0  # other seeds, other episodes
    assert floor["seeds"] == [
        [cfg.mc_seed, cfg.mc_seed + cfg.mc_episodes - 1],
        [cfg.mc_seed + 10_000, cfg.mc_seed + 10_000 + cfg.mc_episodes - 1],
    ]


@pytest.mark.parametrize("success_guard", [True, False])
def test_snapshot_selection_keeps_the_start_when_nothing_beats_it(success_guard: bool) -> None:
    """With the success guard a snapshot that loses success is never chosen over the starting actor,
    however high its w . mu; without it (the pure variant) the largest w . mu wins."""

    class FakeAgent:
        def __init__(self) -> None:
            self.actor_opt = type("Opt", (), {"lr": 1.0})()
            self.n = 0
            self.loaded: list[str] = []
            self.actor = self.actor_target = type("Net", (), {"module": self})()

        def learn(self, steps, progress=False):
            self.n += steps

        def policy(self, name):
            return type(
                "P", (), {"actor": type("A", (), {"state_dict": lambda _s, n=self.n: {"n": torch.tensor(n)}})()}
            )()

        def load_state_dict(self, sd):
            self.loaded.append(int(sd["n"]))

    cfg = dataclasses.replace(
        ALIRLConfig(), ddpg_steps=30, critic_warmup_steps=10, snapshot_every=10, success_guard=success_guard
    )
    # snapshot after n env steps: n=10 start (success 1), n=20 better w.mu but success 0, n=30 worse w.mu
    table = {10: (1.0, 1.0), 20: (5.0, 0.0), 30: (0.5, 1.0)}

    def estimate(policy):
        n = int(policy.actor.state_dict()["n"])
        value, success = table[n]
        return np.array([value]), {"success_rate": success, "n": n}

    agent = FakeAgent()
    _, mu, stats = _learn(agent, cfg, np.array([1.0]), estimate, progress=False)
    chosen = 10 if success_guard else 20
    assert stats["n"] == chosen and mu[0] == table[chosen][0]
    assert agent.loaded == [chosen, chosen]  # actor and its target reset to the chosen snapshot
    assert agent.actor_opt.lr == cfg.ddpg.actor_lr


def test_short_pure_run_brings_t_down(tmp_path) -> None:
    """The paper's variant (random pi_0, a fresh random-actor DDPG per iteration) on a small task:
    the first RL step's policy is closer to mu_E than the random policy, so t falls."""
    env_config = make_config("open", n_sheep=3, max_steps=80)  # the demonstrator this check was measured with
    demos = record_demonstrations(env_config, StrombomShepherd(env_config), n_episodes=4, seed=0, progress=False)
    base = ALIRLConfig.pure()
    cfg = dataclasses.replace(
        base,
        k=12,
        kmeans_n_init=1,
        max_iterations=1,
        ddpg_steps=2_000,
        mc_episodes=3,
        ddpg=dataclasses.replace(base.ddpg, learning_starts=200, buffer_size=5_000),
    )
    result = train_al_irl(demos, cfg, tmp_path / "pure", progress=False)
    assert result.t[1] < 0.8 * result.t[0]
    assert result.distances[1] < result.distances[0]  # pi_1 itself is nearer mu_E than pi_0


def test_selection_margin_picks_the_most_successful_then_fastest_policy_near_the_closest_mu() -> None:
    def state(margin: float, success: list[float]) -> _State:
        distances, steps = [28.0, 4.48, 8.13, 9.52, 3.905], [1000.0, 231.3, 346.9, 639.8, 269.6]
        stats = [{"distance": d, "success_rate": s, "mean_steps": n} for d, s, n in zip(distances, success, steps)]
        return _State(
            mus=[],
            thetas=[],
            t=[],
            mu_bar=np.zeros(1),
            stats=stats,
            margin=margin,
            actors=[None, {"i": 1}, {"i": 2}, {"i": 3}, {"i": 4}],
        )

    every = [0.0, 1.0, 1.0, 1.0, 1.0]
    assert state(0.0, every).chosen == 4  # the closest mu (the paper's pick)
    assert state(2.0, every).chosen == 1  # within 2 of 3.905: iterations 1 and 4; 1 is faster
    assert state(2.0, [0.0, 0.9, 1.0, 1.0, 1.0]).chosen == 4  # success first
    assert state(10.0, every).chosen == 1 and state(2.0, every).best_actor == {"i": 1}


def test_cli_passes_the_pure_and_es_variants_and_their_settings(tiny_run, tmp_path, monkeypatch, capsys) -> None:
    demos, *_ = tiny_run
    demos.save(tmp_path / "demos.npz")
    seen = {}

    def fake_train(demonstrations, cfg, out, **kwargs):
        seen["cfg"] = cfg
        return dataclasses.make_dataclass("Result", ["chosen", "wall_time"])(1, 0.0)

    monkeypatch.setattr(al_irl, "train_al_irl", fake_train)
    monkeypatch.setattr(registry, "al_irl_summary", lambda result, cfg: {"text": "summary"})
    argv = ["train", "al-irl", "--demos", str(tmp_path / "demos.npz"), "--out", str(tmp_path / "ck"), "--pure"]
    flags = ["--seed", "2", "--pre-activation-weight", "0.25", "--iterations", "6", "--background-radius", "1.5"]
    assert main([*argv, *flags, "--no-background-feature"]) == 0
    cfg, pure = seen["cfg"], ALIRLConfig.pure()
    assert cfg.ddpg.pre_activation_weight == 0.25 and cfg.ddpg.seed == pure.ddpg.seed + 2
    assert cfg.max_iterations == 6 and cfg.seed == 2 and cfg.background_radius == 1.5 and not cfg.background_feature
    assert cfg.mc_seed == pure.mc_seed + 2_000  # --seed moves the Monte-Carlo seeds too
    assert cfg.es.seed == pure.es.seed + 20_000  # and the ES episodes
    same = dataclasses.replace(
        cfg,
        seed=0,
        mc_seed=pure.mc_seed,
        es=pure.es,
        max_iterations=pure.max_iterations,
        ddpg=pure.ddpg,
        bc=pure.bc,
        background_radius=pure.background_radius,
        background_feature=pure.background_feature,
    )
    assert same == pure
    assert main([*argv[:-1], "--out", str(tmp_path / "ck2")]) == 0  # without the flag: the default, off
    assert seen["cfg"].ddpg.pre_activation_weight == 0.0 and not seen["cfg"].goal_feature
    assert main([*argv[:-1], "--out", str(tmp_path / "ck3"), "--es", "--seed", "1"]) == 0  # ES as the RL step
    assert seen["cfg"] == ALIRLConfig.evolution().with_seed(1)
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--es"])
    assert exc.value.code == 2 and "not allowed with" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"background_radius": -1.0}, "background_radius must be finite"),
        ({"background_radius": float("nan")}, "background_radius must be finite"),
        ({"background_radius": 2.0, "normalised_features": False}, "needs normalised_features"),
        ({"background_feature": False}, "needs a background_radius"),
        ({"sigma_scale": 0.0}, "sigma_scale must be finite"),
    ],
)
def test_config_refuses_feature_settings_that_cannot_work(overrides, message) -> None:
    with pytest.raises(ValueError, match=message):
        ALIRLConfig(**overrides)


class RecordingLogger:
    """The lines and scalars a trainer reports."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.scalars: list[tuple[str, float, int]] = []

    def scalar(self, tag: str, value: float, step: int) -> None:
        self.scalars.append((tag, value, step))

    def info(self, text: str) -> None:
        self.lines.append(text)

    def at(self, step: int) -> dict[str, float]:
        return {tag: value for tag, value, s in self.scalars if s == step}


def test_progress_goes_to_the_logger_and_nothing_is_printed(tiny_run, tmp_path, capsys) -> None:
    demos, cfg, *_ = tiny_run
    first = dataclasses.replace(cfg, max_iterations=1)
    logger = RecordingLogger()
    result = train_al_irl(demos, first, tmp_path / "ckpt", progress=False, logger=logger)
    assert capsys.readouterr().out == ""
    base = {f"al_irl/{tag}" for tag in ("t", "distance", "mc_success", "mc_steps", "mc_reward_per_action")}
    extra = {f"al_irl/{tag}" for tag in ("w_mu_policy", "w_mu_demonstrator", "actor_saturation", "ddpg_seconds")}
    assert set(logger.at(0)) == base  # pi_0: no RL step
    assert set(logger.at(1)) == base | extra
    assert {step for _, _, step in logger.scalars} == {0, 1}
    for i in (0, 1):
        s = result.stats[i]
        assert logger.at(i)["al_irl/t"] == result.t[i] and logger.at(i)["al_irl/distance"] == result.distances[i]
        assert logger.at(i)["al_irl/mc_success"] == s["success_rate"]
        assert logger.at(i)["al_irl/mc_steps"] == s["mean_steps"]
        assert logger.at(i)["al_irl/mc_reward_per_action"] == s["reward_per_action"]
    assert logger.at(1)["al_irl/w_mu_policy"] == result.stats[1]["reward_policy"]
    assert [line.split(":")[0] for line in logger.lines] == ["al-irl iteration 0", "al-irl iteration 1", "al-irl"]
    assert logger.lines[-1].startswith(f"al-irl: chose iteration {result.chosen}")

    resumed = RecordingLogger()  # a resumed run reports only its new iterations
    train_al_irl(demos, cfg, tmp_path / "ckpt", progress=False, logger=resumed)
    assert capsys.readouterr().out == ""
    assert {step for _, _, step in resumed.scalars} == {2} and resumed.lines[0].startswith("al-irl iteration 2:")


@pytest.mark.parametrize(
    "base", [ALIRLConfig(), ALIRLConfig.pure(), ALIRLConfig.evolution()], ids=["hybrid", "pure", "es"]
)
def test_with_seed_moves_every_seed_and_zero_changes_nothing(base: ALIRLConfig) -> None:
    assert base.with_seed(0) == base
    moved = base.with_seed(3)
    assert moved.seed == base.seed + 3 and moved.mc_seed == base.mc_seed + 3_000
    assert moved.bc.seed == base.bc.seed + 3 and moved.ddpg.seed == base.ddpg.seed + 3
    assert moved.es.seed == base.es.seed + 30_000
    back = dataclasses.replace(moved, seed=base.seed, mc_seed=base.mc_seed, bc=base.bc, ddpg=base.ddpg, es=base.es)
    assert back == base  # nothing but the seeds moves
    assert dataclasses.replace(moved.ddpg, seed=base.ddpg.seed) == base.ddpg
    assert dataclasses.replace(moved.bc, seed=base.bc.seed) == base.bc
    assert base.with_seed(np.int64(3)) == moved
    last = base.with_seed(1_000)  # the Monte-Carlo seeds stay clear of the demonstration and test seeds
    for cfg in (base, last):
        mc = set(range(cfg.mc_seed, cfg.mc_seed + cfg.mc_episodes))
        assert not mc & set(range(20)) and not mc & set(range(5_000, 5_050))


@pytest.mark.parametrize("s", [-1, 1.5, True, "2", None, 1_001])
def test_with_seed_refuses_what_is_not_a_seed(s) -> None:
    with pytest.raises(ValueError, match="training seed must be an integer in"):
        ALIRLConfig().with_seed(s)
