"""The algorithm registry: it names every checkpoint kind the rest of the code accepts, and each
kind trains, saves and loads back through it."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from agents.bc import BCConfig
from agents.checkpoint import load_checkpoint, save_checkpoint
from agents.data.demonstrations import record_demonstrations
from agents.policies import parse_spec
from agents.registry import ALGORITHMS, KINDS, algorithm
from shepherd_cli.main import build_parser
from shepherd_phys.config import make_config

ENV = make_config("open", n_sheep=3, max_steps=40)


def test_the_registry_lists_every_kind_that_checkpoints_policy_specs_and_the_cli_accept(tmp_path) -> None:
    assert KINDS == ("bc", "dagger", "ddpg", "al-irl") and set(KINDS) == set(ALGORITHMS)
    state = {"w": torch.zeros(2)}
    meta = {"env_config": ENV.to_dict(), "network": {"obs_dim": 6, "act_dim": 2, "hidden": [4], "obs_scale": 1.0}}
    for kind in KINDS:
        save_checkpoint(tmp_path / kind, kind, meta, {"w": state})
        assert load_checkpoint(tmp_path / kind, expected_kind=kind).kind == kind
        assert parse_spec(f"{kind}:{tmp_path / kind}") == (kind, tmp_path / kind)
    for bad in ("", "X", "../x", "a b", 3, None):  # the checkpoint module checks a kind's form, not the registry
        with pytest.raises(ValueError, match="malformed checkpoint kind"):
            save_checkpoint(tmp_path / "x", bad, meta, {"w": state})
    header = tmp_path / "bc" / "checkpoint.json"
    header.write_text(json.dumps({**json.loads(header.read_text()), "kind": "x"}))
    with pytest.raises(ValueError, match="checkpoint kind is 'x', expected 'bc'"):
        load_checkpoint(tmp_path / "bc", expected_kind="bc")
    with pytest.raises(ValueError, match="checkpoint kind is 'x'"):
        algorithm("bc").policy(tmp_path / "bc")
    with pytest.raises(ValueError, match="bad policy spec"):
        parse_spec(f"x:{tmp_path}")
    with pytest.raises(ValueError, match="unknown algorithm 'x'; known: bc, dagger, ddpg, al-irl"):
        algorithm("x")
    train = next(a for a in build_parser()._actions if a.dest == "command").choices["train"]
    subcommands = next(a for a in train._actions if a.dest == "algo").choices
    assert tuple(subcommands) == KINDS
    for kind, parser in subcommands.items():
        demos_flag = any(a.dest == "demos" for a in parser._actions)
        assert demos_flag == ALGORITHMS[kind].needs_demos, kind


@pytest.fixture(scope="module")
def demos():
    return record_demonstrations(ENV, n_episodes=3, seed=0, progress=False)


def _tiny_config(kind: str):
    config = algorithm(kind).config()
    if kind == "bc":
        return config(epochs=3)
    if kind == "dagger":
        return config(bc=BCConfig(epochs=2), rounds=1, episodes=1, mc_episodes=1)
    ddpg = algorithm("ddpg").config()(learning_starts=64, buffer_size=2_000)
    if kind == "ddpg":
        return ddpg
    return dataclasses.replace(
        config(),
        k=8,
        kmeans_n_init=1,
        max_iterations=1,
        ddpg_steps=100,
        critic_warmup_steps=20,
        mc_episodes=1,
        bc=BCConfig(epochs=2),
        ddpg=ddpg,
    )


def _actor_state(loaded) -> dict[str, torch.Tensor]:
    """The actor weights of what ``Algorithm.load`` returns (an actor, or a DDPG agent)."""
    module = loaded.actor.module if hasattr(loaded, "actor_snapshot") else loaded
    return module.state_dict()


@pytest.mark.parametrize("kind", KINDS)
def test_each_kind_trains_saves_and_loads_back_through_the_registry(tmp_path, demos, kind: str) -> None:
    entry = algorithm(kind)
    cfg = _tiny_config(kind)
    assert isinstance(cfg, entry.config())
    out = tmp_path / kind
    data, options = (demos, {}) if entry.needs_demos else (ENV, {"steps": 400})  # 50 steps of 8 paddocks
    logger = RecordingLogger()
    result = entry.train(cfg, data, out, logger, **options)

    assert result.kind == kind and result.checkpoint == out and result.seconds > 0
    assert isinstance(result.summary["text"], str) and json.loads(json.dumps(result.summary)) == result.summary
    assert logger.scalars, "training reports its learning curve to the logger"
    ckpt = load_checkpoint(out)
    assert ckpt.kind == kind and ckpt.env_config() == ENV
    trained = result.policy()
    stored = entry.policy(out)
    assert stored.name == kind
    loaded = _actor_state(entry.load(out))
    for name, tensor in trained.actor.state_dict().items():
        assert torch.equal(loaded[name], tensor), name
    obs = np.random.default_rng(0).uniform(-100, 100, (20, 6)).astype(np.float32)
    for o in obs:
        np.testing.assert_array_equal(stored.act(o), trained.act(o))
    if kind == "ddpg":
        agent = entry.load(out)
        assert agent.global_step == result.native.global_step == 400 and agent.episodes == result.native.episodes


class RecordingLogger:
    def __init__(self) -> None:
        self.scalars: list[tuple[str, float, int]] = []
        self.lines: list[str] = []

    def scalar(self, tag: str, value: float, step: int) -> None:
        self.scalars.append((tag, value, step))

    def info(self, text: str) -> None:
        self.lines.append(text)


@pytest.mark.parametrize("kind", KINDS)
def test_train_refuses_another_algorithms_config(tmp_path, kind: str) -> None:
    other = next(k for k in KINDS if algorithm(k).config() is not algorithm(kind).config())
    with pytest.raises(ValueError, match=f"{kind}: expected a"):
        algorithm(kind).train(_tiny_config(other), ENV, tmp_path / "x")


@pytest.mark.parametrize("kind", KINDS)
def test_with_seed_moves_the_seed_and_zero_changes_nothing(kind: str) -> None:
    cfg = _tiny_config(kind)
    assert cfg.with_seed(0) == cfg
    assert cfg.with_seed(2).seed == cfg.seed + 2
    for bad in (-1, True, 0.5, "1", 10**6):
        with pytest.raises(ValueError, match="training seed"):
            cfg.with_seed(bad)
