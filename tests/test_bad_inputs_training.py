"""Bad inputs on the training and file side (issue 16, part 5): numbers too large for a float, deeply
nested JSON, tampered resume files (replay memory, ``irl.npz``, history), symbolic link loops, a full
disk, and networks that do not fit their data. Each is one ``ValueError``/``OSError`` naming the field
or the file, and one line with exit code 2 at the command line."""

from __future__ import annotations

import dataclasses
import errno
import json
import re
import shutil
import subprocess
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

import shepherd_phys  # noqa: F401 - registers ShepherdPhys-v0
from agents.bc import BCConfig
from agents.checkpoint import has_checkpoint, load_checkpoint, save_checkpoint
from agents.dagger import DAggerConfig
from agents.data.demonstrations import Demonstrations, record_demonstrations
from agents.evaluation.rows import ReproduceConfig
from agents.irl.al_irl import ALIRLConfig, _load_state, train_al_irl
from agents.irl.features import MAX_BACKGROUND_RADIUS, RBFFeatureMap
from agents.rl.ddpg import DDPG, DDPGConfig
from agents.rl.es import ESConfig
from agents.rl.networks import Actor
from agents.rl.replay import MAX_ABS_REWARD
from shepherd_cli.main import main
from shepherd_phys.config import MAX_INTEGER, MAX_PADDOCK_SIZE, check_dataclass_fields, check_real, make_config
from shepherd_phys.fileio import (
    MAX_JSON_DEPTH,
    atomic_path,
    parse_json,
    read_json,
    save_npz_atomic,
    write_json_atomic,
)
from shepherd_phys.vector import MAX_ENVS, ShepherdVectorEnv

HUGE = 10**400
"""An integer too large for a float."""
WORLD = make_config(n_sheep=2, max_steps=8)


def _one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str], *named: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for name in named:
        assert name in err, err
    return err


def _edit_json(path: Path, change: Callable[[dict[str, Any]], Any]) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def _nested(depth: int) -> str:
    return "[" * depth + "]" * depth


def _bc_checkpoint(directory: Path) -> Path:
    actor = Actor(6, 2)
    meta = {"env_config": WORLD.to_dict(), "network": actor.network_spec(), "config": {"epochs": 1}}
    save_checkpoint(directory, "bc", meta, {"actor": actor.state_dict()})
    return directory


# -- integers too large for a float, and the paddock's bound -------------------------------------------


@pytest.mark.parametrize(
    "field",
    [
        "n_sheep",
        "n_dogs",
        "n_neighbours",
        "substeps",
        "iterations",
        "kdtree_threshold",
        "max_steps",
        "dog_speed",
        "sheep_speed",
        "r_s",
        "r_a",
        "rho_a",
        "rho_s",
        "c",
        "h",
        "sheep_e",
        "dog_e",
        "p_graze",
        "sheep_radius",
        "dog_radius",
        "sheep_mass",
        "dog_mass",
        "friction",
        "elasticity",
        "wall_radius",
        "paddock_size",
        "success_radius",
    ],
)
def test_integers_too_large_for_a_float_are_refused_naming_the_field(field: str) -> None:
    with pytest.raises(ValueError, match=rf"^{field} must be .*got an integer of about 401 digits"):
        gym.make("ShepherdPhys-v0", **{field: HUGE})


@pytest.mark.parametrize("value", [(HUGE, 1.0), (1.0, -HUGE), (10**5000,)])
def test_points_holding_huge_integers_are_refused_naming_the_field(value: tuple) -> None:
    with pytest.raises(ValueError, match="^target must be"):
        make_config(target=value)


@pytest.mark.parametrize("value", [MAX_INTEGER + 1, 2**64])
def test_integer_fields_stop_at_the_stated_limit(value: int) -> None:
    with pytest.raises(ValueError, match=r"max_steps must be an integer >= 1 \(and <= 2\*\*53\)"):
        make_config(max_steps=value)
    assert make_config(max_steps=MAX_INTEGER).task.max_steps == MAX_INTEGER


def _learning_configs() -> dict[str, type]:
    return {
        "BCConfig": BCConfig,
        "DDPGConfig": DDPGConfig,
        "DAggerConfig": DAggerConfig,
        "ESConfig": ESConfig,
        "ALIRLConfig": ALIRLConfig,
        "ReproduceConfig": ReproduceConfig,
    }


def _fields_of(kinds: tuple[str, ...]) -> list[tuple[str, str, str]]:
    """(config, field, type) for every field of every learning config whose declared type is in ``kinds``."""
    configs = _learning_configs().items()
    return [(name, f.name, f.type) for name, cls in configs for f in dataclasses.fields(cls) if f.type in kinds]


INTEGERS = ("int", "int | None")
NOT_A_NUMBER = [HUGE, -HUGE, float("nan"), float("inf"), True, "1", None]
NOT_A_BOOL = [1, 0, "yes", "false", None, 1.0]


@pytest.mark.parametrize(
    ("config", "field", "value"),
    [
        *(
            (c, f, v)
            for c, f, kind in _fields_of(INTEGERS)
            for v in [*NOT_A_NUMBER, 2.5, -1]
            if v is not None or kind == "int"  # None means "the default budget" where a field may be None
        ),
        *((c, f, v) for c, f, _ in _fields_of(("float",)) for v in NOT_A_NUMBER),
        *((c, f, v) for c, f, _ in _fields_of(("bool",)) for v in NOT_A_BOOL),
    ],
)
def test_learning_configs_refuse_every_bad_value_naming_the_field(config: str, field: str, value) -> None:
    """Every number and flag of every learning config, found by its declared type, so a new field
    is covered as soon as it exists."""
    with pytest.raises(ValueError, match=rf"{config}[.:] ?{field} must"):
        _learning_configs()[config](**{field: value})


@pytest.mark.parametrize(
    "config", ["BCConfig", "DDPGConfig", "DAggerConfig", "ESConfig", "ALIRLConfig", "ReproduceConfig"]
)
def test_numpy_scalars_are_stored_as_python_numbers_so_the_config_saves(config: str) -> None:
    """A numpy int, float or bool passes the checks; stored as given it would fail the checkpoint's
    JSON only after training, so the config keeps the plain Python value."""
    cls = _learning_configs()[config]
    numpy_type = {"int": np.int64, "float": np.float32, "bool": np.bool_}
    default = cls()
    given = {
        f.name: numpy_type[f.type](getattr(default, f.name)) for f in dataclasses.fields(cls) if f.type in numpy_type
    }
    made = cls(**given)
    for name, value in given.items():
        assert type(getattr(made, name)) is type(value.item()), name
        assert getattr(made, name) == value.item()
    json.dumps(dataclasses.asdict(made))  # would raise on a numpy scalar


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"bc": None}, "ALIRLConfig.bc must be of type BCConfig"),
        ({"ddpg": {"seed": 1}}, "ALIRLConfig.ddpg must be of type DDPGConfig"),
        ({"es": 3}, "ALIRLConfig.es must be of type ESConfig"),
        ({"gamma": 1.0}, "ALIRLConfig.gamma must be < 1"),
        ({"k": 1}, "ALIRLConfig.k must be an integer >= 2"),
        ({"mc_episodes": 1_001}, "ALIRLConfig.mc_episodes must be an integer >= 1 and <= 1000"),
    ],
)
def test_al_irl_config_refuses_what_would_fail_later(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        ALIRLConfig(**kwargs)


def test_a_config_field_without_a_check_is_a_bug_not_a_user_error() -> None:
    @dataclasses.dataclass
    class Config:
        steps: int = 1
        label: str = "x"

        def __post_init__(self) -> None:
            check_dataclass_fields(self, "Config", ints={"steps": 1})

    with pytest.raises(TypeError, match="no check for config field Config.label"):
        Config()


def test_numpy_floats_are_checked_without_an_overflow_warning() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_real("x", np.float32(0.5), 0.0, 1.0) == 0.5
        with pytest.raises(ValueError, match="x must be finite"):
            check_real("x", np.float32("inf"))


@pytest.mark.parametrize("size", [1e308, MAX_PADDOCK_SIZE * 1.01, float("inf")])
def test_paddocks_beyond_the_stated_size_are_refused(size: float) -> None:
    with pytest.raises(ValueError, match=rf"paddock_size must be finite and in \(0, {MAX_PADDOCK_SIZE:g}\]"):
        make_config(paddock_size=size)
    assert make_config(paddock_size=MAX_PADDOCK_SIZE).task.paddock_size == MAX_PADDOCK_SIZE


# -- JSON: huge integers and deep nesting, wherever the project reads it -----------------------------------


def _demos_file(path: Path, change: Callable[[dict[str, Any]], Any] | None = None, text: str | None = None) -> Path:
    """A one-episode demonstrations file, its metadata changed by ``change`` or replaced by ``text``."""
    record_demonstrations(WORLD, n_episodes=1, seed=0, progress=False).save(path)
    if change is None and text is None:
        return path
    arrays = dict(np.load(path))
    if change is not None:
        meta = json.loads(str(arrays["metadata"]))
        change(meta)
        text = json.dumps(meta)
    arrays["metadata"] = np.array(text)
    save_npz_atomic(path, **arrays)
    return path


@pytest.mark.parametrize(
    "change, field",
    [
        (lambda m: m["env_config"]["sheep"].update(n_sheep=HUGE), "n_sheep"),
        (lambda m: m["env_config"]["dog"].update(speed=HUGE), "dog_speed"),
        (lambda m: m["env_config"]["task"].update(target=[HUGE, 1]), "target"),
    ],
)
def test_huge_integers_in_demonstrations_metadata_name_the_file_and_field(tmp_path, capsys, change, field) -> None:
    path = _demos_file(tmp_path / "d.npz", change)
    with pytest.raises(ValueError, match=rf"d\.npz.*{field} must be"):
        Demonstrations.load(path)
    _one_line_exit_2(["train", "bc", "--demos", str(path), "--out", str(tmp_path / "bc")], capsys, "d.npz", field)


@pytest.mark.parametrize("depth", [MAX_JSON_DEPTH + 1, 999, 100_000])
def test_deeply_nested_json_is_refused_naming_the_file(tmp_path, capsys, depth: int) -> None:
    path = _demos_file(tmp_path / "d.npz", text=_nested(depth))
    with pytest.raises(ValueError, match=rf"d\.npz: metadata: not valid JSON \(.*nested more than {MAX_JSON_DEPTH}"):
        Demonstrations.load(path)
    (tmp_path / "x.json").write_text(_nested(depth))
    with pytest.raises(ValueError, match=r"x\.json: not a valid JSON file \(.*nested"):
        read_json(tmp_path / "x.json")
    ck = _bc_checkpoint(tmp_path / "ck")
    (ck / "checkpoint.json").write_text('{"format": ' + _nested(depth) + "}")
    with pytest.raises(ValueError, match=r"checkpoint\.json: not a valid JSON file"):
        load_checkpoint(ck)
    _one_line_exit_2(["evaluate", "--policy", f"bc:{ck}", "--episodes", "1"], capsys, "checkpoint.json")


def test_json_nested_to_the_limit_and_integers_too_long_to_print() -> None:
    assert parse_json(_nested(MAX_JSON_DEPTH), "x") == json.loads(_nested(MAX_JSON_DEPTH))
    with pytest.raises(ValueError, match=r"^src: not valid JSON \(Exceeds the limit"):
        parse_json("1" * 5000, "src")


@pytest.mark.parametrize(
    "change, named",
    [
        (lambda h: h["env_config"]["sheep"].update(n_sheep=HUGE), "n_sheep"),
        (lambda h: h["network"].update(obs_scale=HUGE), "network.obs_scale"),
        (lambda h: h["env_config"]["task"].update(paddock_size=1e308), "paddock_size"),
    ],
)
def test_huge_numbers_in_checkpoint_json_name_the_file_and_field(tmp_path, capsys, change, named: str) -> None:
    ck = _bc_checkpoint(tmp_path / "ck")
    _edit_json(ck / "checkpoint.json", change)
    with pytest.raises(ValueError, match=rf"checkpoint\.json.*{named}"):
        load_checkpoint(ck).env_config()
    _one_line_exit_2(["evaluate", "--policy", f"bc:{ck}", "--episodes", "1"], capsys, "checkpoint.json", named)


# -- AL-IRL's background radius -------------------------------------------------------------------------


@pytest.mark.parametrize("radius", [1e308, HUGE, MAX_BACKGROUND_RADIUS + 0.5, -1.0])
def test_background_radius_is_bounded_where_its_gaussian_is_representable(tmp_path, capsys, radius) -> None:
    with pytest.raises(ValueError, match=r"ALIRLConfig\.background_radius must be finite and in \[0, 37\]"):
        ALIRLConfig(background_radius=radius)
    centres = np.eye(3)
    with pytest.raises(ValueError, match="background_radius must be"):
        RBFFeatureMap(np.zeros(3), np.ones(3), centres, 1.0, normalised=True, background_radius=radius)
    fmap = RBFFeatureMap(np.zeros(3), np.ones(3), centres, 1.0, normalised=True, background_radius=37)
    assert np.isfinite(fmap(np.full((1, 3), 1e3))).all()
    if isinstance(radius, float) and radius > 0:  # (argparse itself refuses negatives)
        argv = ["train", "al-irl", "--demos", "d.npz", "--out", str(tmp_path / "o"), "--background-radius", str(radius)]
        _one_line_exit_2(argv, capsys, "background_radius")


# -- train ddpg --resume: a tampered replay memory, counters, generators, log ---------------------------------


@pytest.fixture(scope="module")
def ddpg_checkpoint(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ddpg") / "ck"
    cfg = DDPGConfig(buffer_size=64, learning_starts=8, batch_size=8, n_envs=2)
    agent = DDPG(WORLD, cfg)
    agent.learn(30, progress=False)  # 30 steps: the ring holds 30 of 64, an episode of each paddock unfinished
    agent.save(out)
    return out


def _tampered_ddpg(source: Path, tmp_path: Path, replay: Callable | None = None, header: Callable | None = None):
    out = tmp_path / "ck"
    shutil.copytree(source, out)
    if replay is not None:
        arrays = dict(np.load(out / "replay.npz"))
        replay(arrays)
        save_npz_atomic(out / "replay.npz", **arrays)
    if header is not None:
        _edit_json(out / "checkpoint.json", header)
    return out


def _set(key: str, value: Any, index: Any = 0) -> Callable[[dict[str, np.ndarray]], None]:
    def change(arrays: dict[str, np.ndarray]) -> None:
        array = arrays[key].astype(np.float64) if isinstance(value, float) else arrays[key]
        array[index] = value
        arrays[key] = array

    return change


@pytest.mark.parametrize(
    "change, message",
    [
        (_set("actions", np.nan), "'actions' holds NaN or infinite"),
        (_set("actions", 1.5), r"'actions' holds actions outside \[-1, 1\]"),
        (_set("env_rewards", 1e30), re.escape(f"'env_rewards' holds rewards beyond +-{MAX_ABS_REWARD:g}")),
        (_set("env_rewards", 1e300), "'env_rewards' holds NaN or infinite"),  # past float32: inf
        (_set("obs", np.inf), "'obs' holds NaN or infinite"),
        (_set("next_obs", np.nan, (3, 2)), "'next_obs' holds NaN"),
        (_set("terminated", 0.5), "'terminated' must hold 0 or 1"),
        (_set("next_offset", 0), r"'next_offset' must hold offsets in 1\.\.64"),
        (_set("pointer", 64, 0), "pointer 64/30 does not fit capacity 64"),
        (_set("pointer", 3, 0), "pointer 3/30 does not fit capacity 64"),  # the ring is not yet full
        (_set("pointer", 65, 1), "pointer 30/65 does not fit"),
        (lambda a: a.update(obs=a["obs"][:, :3]), r"'obs' is float32 \(30, 3\), expected numbers of shape \(30, 6\)"),
        (lambda a: a.update(actions=a["actions"][:-1]), "'actions' is float32 \\(29, 2\\)"),
        (lambda a: a.update(actions=np.full((30, 2), "a")), "'actions' is <U1"),
        (lambda a: a.update(pointer=np.array([1.0, 2.0])), "'pointer' must be 2 integers"),
        (lambda a: a.pop("terminated"), r"missing \['terminated'\]"),
        (lambda a: a.update(extra=np.zeros(1)), r"unexpected \['extra'\]"),
    ],
)
def test_a_tampered_replay_memory_is_refused_naming_replay_npz(ddpg_checkpoint, tmp_path, change, message) -> None:
    out = _tampered_ddpg(ddpg_checkpoint, tmp_path, replay=change)
    with pytest.raises(ValueError, match=rf"replay\.npz: replay .*{message}"):
        DDPG.load(out)


@pytest.mark.parametrize(
    "change, named",
    [
        (lambda h: h["counters"].update(global_step="abc"), "counters.global_step"),
        (lambda h: h["counters"].update(updates=HUGE), "counters.updates"),
        (lambda h: h["counters"].update(episode_seeds=[-1, 2]), "counters.episode_seeds"),
        (lambda h: h["counters"].update(episode_lengths="x"), "counters.episode_lengths"),
        (lambda h: h.update(counters=[]), "counters must be a JSON object"),
        (lambda h: h["rng"].update(explore={"bit_generator": "PCG64", "state": "x"}), "rng.explore"),
        (lambda h: h["rng"].update(replay=7), "rng.replay"),
        (lambda h: h["train_log"].update(episode_returns=["x"]), "train_log.episode_returns"),
        (lambda h: h["train_log"].update(steps=-1), "train_log.steps"),
        (lambda h: h["train_log"].update(bogus=1), "train_log must be"),
        (lambda h: h["ddpg_config"].update(actor_lr=HUGE), "ddpg_config"),
    ],
)
def test_tampered_ddpg_counters_and_states_name_the_file_and_field(ddpg_checkpoint, tmp_path, change, named) -> None:
    out = _tampered_ddpg(ddpg_checkpoint, tmp_path, header=change)
    with pytest.raises(ValueError, match=rf"checkpoint\.json: .*{named}"):
        DDPG.load(out)


def test_tampered_optimizer_state_names_its_file(ddpg_checkpoint, tmp_path) -> None:
    out = _tampered_ddpg(ddpg_checkpoint, tmp_path)
    state = torch.load(out / "actor_optimizer.pt", weights_only=True)
    state["exp_avg"] = state["exp_avg"][:1]  # would broadcast silently into the moments
    torch.save(state, out / "actor_optimizer.pt")
    with pytest.raises(ValueError, match=r"actor_optimizer\.pt: exp_avg must be a tensor of shape"):
        DDPG.load(out)


def test_train_ddpg_resume_on_a_tampered_replay_is_one_line(ddpg_checkpoint, tmp_path, capsys) -> None:
    out = _tampered_ddpg(ddpg_checkpoint, tmp_path, replay=_set("env_rewards", 1e30))
    argv = ["train", "ddpg", "--out", str(out), "--resume", "--steps", "40"]
    _one_line_exit_2(argv, capsys, "replay.npz", "env_rewards")
    assert DDPG.load(ddpg_checkpoint).global_step == 30  # the untouched one still loads


# -- train al-irl --resume: a tampered irl.npz, history, features, actors -------------------------------------


@pytest.fixture(scope="module")
def al_irl_run(tmp_path_factory) -> tuple[Demonstrations, ALIRLConfig, Path]:
    demos = record_demonstrations(make_config(n_sheep=3, max_steps=25), n_episodes=2, seed=0, progress=False)
    base = ALIRLConfig()
    cfg = dataclasses.replace(
        base,
        k=6,
        kmeans_n_init=1,
        max_iterations=1,
        ddpg_steps=24,
        critic_warmup_steps=8,
        snapshot_every=0,
        mc_episodes=1,
        bc=BCConfig(epochs=1),
        ddpg=dataclasses.replace(base.ddpg, learning_starts=8, buffer_size=200, batch_size=8),
    )
    out = tmp_path_factory.mktemp("al_irl") / "ck"
    train_al_irl(demos, cfg, out, progress=False)
    return demos, cfg, out


def _tampered_irl(source: Path, tmp_path: Path, arrays: Callable | None = None, header: Callable | None = None):
    out = tmp_path / "ck"
    shutil.copytree(source, out)
    if arrays is not None:
        irl = dict(np.load(out / "irl.npz"))
        arrays(irl)
        save_npz_atomic(out / "irl.npz", **irl)
    if header is not None:
        _edit_json(out / "checkpoint.json", header)
    return out


@pytest.mark.parametrize(
    "arrays, header, message",
    [
        (lambda a: a.update(mus=a["mus"][:, :-1]), None, r"irl\.npz: mus is float64 \(2, 5\), expected .* \(2, 6\)"),
        (lambda a: a.update(mus=a["mus"][:1]), None, r"irl\.npz: mus is float64 \(1, 6\)"),
        (lambda a: a.update(thetas=a["thetas"] * np.nan), None, r"irl\.npz: thetas holds NaN"),
        (lambda a: a.update(t_history=a["t_history"][:1]), None, r"irl\.npz: t_history is float64 \(1,\)"),
        (lambda a: a.update(mu_bar=a["mu_bar"][None]), None, r"irl\.npz: mu_bar is float64 \(1, 6\)"),
        (lambda a: a.pop("mu_bar"), None, r"irl\.npz: no array 'mu_bar'"),
        (lambda a: a.update(mus=np.full((2, 6), "x")), None, r"irl\.npz: mus is <U1"),
        (None, lambda h: h["history"][1].pop("distance"), r"checkpoint\.json: history\[1\]\.distance must be"),
        (None, lambda h: h["history"][0].update(success_rate="1"), r"history\[0\]\.success_rate must be"),
        (None, lambda h: h["history"][1].update(ddpg_seconds=None), r"history\[1\]\.ddpg_seconds must be"),
        (None, lambda h: h.update(history={"a": 1}), "history must be a non-empty list"),
        (None, lambda h: h.update(history=[]), "history must be a non-empty list"),
        (None, lambda h: h["history"].append(h["history"][1]), r"mus is float64 \(2, 6\), expected .* \(3, 6\)"),
        (None, lambda h: h.update(wall_time="x"), r"checkpoint\.json: wall_time must be"),
        (None, lambda h: h.pop("wall_time"), r"checkpoint\.json: wall_time must be"),
    ],
)
def test_a_tampered_al_irl_resume_is_refused_naming_the_file(al_irl_run, tmp_path, arrays, header, message) -> None:
    _demos, cfg, source = al_irl_run
    out = _tampered_irl(source, tmp_path, arrays, header)
    with pytest.raises(ValueError, match=message):
        _load_state(out, cfg)


def test_tampered_al_irl_networks_and_features_name_their_files(al_irl_run, tmp_path) -> None:
    demos, cfg, source = al_irl_run
    out = _tampered_irl(source, tmp_path)
    assert _load_state(out, cfg) is not None  # the untouched copy loads
    torch.save(Actor(16, 4).state_dict(), out / "actor_1.pt")
    with pytest.raises(ValueError, match=r"actor_1\.pt: does not fit the checkpoint's network"):
        _load_state(out, cfg)
    (out / "last_critic.pt").unlink()
    _edit_json(out / "checkpoint.json", lambda h: h["files"]["tensors"].remove("last_critic"))
    with pytest.raises(ValueError, match=r"checkpoint\.json: the saved agent must be last_actor"):
        _load_state(out, cfg)
    out = _tampered_irl(source, tmp_path / "f")
    features = dict(np.load(out / "features.npz"))
    features["centres"] = features["centres"][:, :2]
    save_npz_atomic(out / "features.npz", **features)
    with pytest.raises(ValueError, match=r"features\.npz: inconsistent feature map shapes"):
        train_al_irl(demos, cfg, out, progress=False)


# -- output paths: symbolic link loops are refused before any work -------------------------------------------


@pytest.mark.parametrize("where", ["loop", "loop/inside", "a"])
def test_symlink_loops_are_refused_before_training(tmp_path, capsys, monkeypatch, where: str) -> None:
    monkeypatch.chdir(tmp_path)
    Path("loop").symlink_to("loop")
    Path("a").symlink_to("b")
    Path("b").symlink_to("a")
    argv = ["train", "ddpg", "--out", where, "--steps", "1000000", "--sheep", "2"]  # minutes, were it to start
    _one_line_exit_2(argv, capsys, where, "symbolic link loop")
    _one_line_exit_2(["demos", "--out", f"{where}/d.npz", "--episodes", "1"], capsys, "symbolic link loop")
    with pytest.raises(ValueError, match="symbolic link loop"):
        save_checkpoint(where, "bc", {"env_config": None, "network": Actor(6, 2).network_spec()}, {})
    with pytest.raises(ValueError, match="symbolic link loop"), atomic_path(f"{where}/x.json"):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "loop"]  # nothing written


def test_a_link_to_a_target_yet_to_be_written_still_takes_the_checkpoint(tmp_path) -> None:
    (tmp_path / "link").symlink_to(tmp_path / "missing" / "ck")
    _bc_checkpoint(tmp_path / "link")
    assert has_checkpoint(tmp_path / "missing" / "ck") and (tmp_path / "link").is_symlink()


# -- a full disk: one line naming the file, the previous file intact -----------------------------------------


def _no_space(*args: Any, **kwargs: Any) -> None:
    raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.parametrize("failing", ["torch", "npz", "json"])
def test_a_full_disk_during_a_save_keeps_the_previous_checkpoint(tmp_path, monkeypatch, failing: str) -> None:
    ck = tmp_path / "ck"
    meta = {"env_config": WORLD.to_dict(), "network": Actor(6, 2).network_spec()}
    first = Actor(6, 2).state_dict()
    save_checkpoint(ck, "bc", meta, {"actor": first}, {"curve": {"loss": np.zeros(3)}})
    target = {"torch": (Path, "write_bytes"), "npz": (np, "savez"), "json": (Path, "write_text")}[failing]
    monkeypatch.setattr(*target, _no_space)
    with pytest.raises(
        OSError, match=rf"^no space left on device writing checkpoint {ck}; the previous checkpoint is intact$"
    ) as info:
        save_checkpoint(ck, "bc", meta, {"actor": Actor(6, 2).state_dict()}, {"curve": {"loss": np.ones(3)}})
    assert info.value.errno == errno.ENOSPC
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck"]  # no temporary directory left
    assert torch.equal(load_checkpoint(ck).tensors["actor"]["net.0.weight"], first["net.0.weight"])


def test_a_full_disk_during_an_atomic_write_names_the_file(tmp_path, monkeypatch) -> None:
    write_json_atomic(tmp_path / "a.json", {"old": 1})
    monkeypatch.setattr(Path, "write_text", _no_space)
    with pytest.raises(OSError, match=r"no space left on device writing .*a\.json; the previous a\.json is intact"):
        write_json_atomic(tmp_path / "a.json", {"new": 2})
    with pytest.raises(OSError, match=r"writing .*b\.json; b\.json was not written"):
        write_json_atomic(tmp_path / "b.json", {"new": 2})
    monkeypatch.undo()
    assert read_json(tmp_path / "a.json") == {"old": 1} and sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


_SHORT_WRITE = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG) instead of killing
from shepherd_cli.main import main
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("command", ["bc", "ddpg"])
def test_a_real_short_write_over_a_checkpoint_is_one_line_and_keeps_it(tmp_path, ddpg_checkpoint, command) -> None:
    """A file size limit makes every library's write fail partway, as a full disk does (torch's own
    writer would end in "unexpected pos ..."): one line, exit 2, the previous checkpoint intact."""
    ck = tmp_path / "ck"
    if command == "bc":
        demos = _demos_file(tmp_path / "d.npz")
        assert main(["train", "bc", "--demos", str(demos), "--out", str(ck), "--epochs", "1", "--no-progress"]) == 0
        argv = ["train", "bc", "--demos", str(demos), "--out", str(ck), "--epochs", "2", "--no-progress"]
    else:
        shutil.copytree(ddpg_checkpoint, ck)
        argv = ["train", "ddpg", "--out", str(ck), "--resume", "--steps", "34"]
    before = {p.name: p.read_bytes() for p in ck.iterdir() if p.is_file()}
    run = subprocess.run([sys.executable, "-c", _SHORT_WRITE, *argv], capture_output=True, text=True, timeout=120)
    err = [line for line in run.stderr.splitlines() if "error" in line]  # (train ddpg's progress bar aside)
    assert run.returncode == 2 and len(err) == 1 and "Traceback" not in run.stderr, run.stderr
    assert f"file too large writing checkpoint {ck}; the previous checkpoint is intact" in err[0]
    assert {p.name: p.read_bytes() for p in ck.iterdir() if p.is_file()} == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


# -- networks that do not fit their data ------------------------------------------------------------------


def test_a_network_of_another_size_is_refused_naming_its_checkpoint(tmp_path) -> None:
    ck = load_checkpoint(_bc_checkpoint(tmp_path / "ck"))
    ck.check_sizes(6, 2, "these demonstrations")
    with pytest.raises(
        ValueError, match=r"checkpoint\.json: its network takes 6 .* gives 2 .* demonstrations d2\.npz has 16 and 4"
    ):
        ck.check_sizes(16, 4, "demonstrations d2.npz")


def test_configs_that_ask_for_more_paddocks_than_a_batched_env_holds_are_refused_by_name():
    """Millions of paddocks would fail on memory halfway through; they are refused when configured."""

    with pytest.raises(ValueError, match=rf"DDPGConfig\.n_envs must be an integer >= 1 and <= {MAX_ENVS}"):
        DDPGConfig(n_envs=MAX_ENVS + 1)
    with pytest.raises(ValueError, match=rf"ESConfig: .* = {17 * 1000} paddocks played at once, more than {MAX_ENVS}"):
        ESConfig(pairs=8, episodes=1000)
    with pytest.raises(ValueError, match=rf"num_envs must be an integer >= 1 and <= {MAX_ENVS}, got 10000000"):
        ShepherdVectorEnv(10_000_000)
    assert ESConfig(pairs=1, episodes=MAX_ENVS // 3).episodes == MAX_ENVS // 3  # 3 * 1365 paddocks: accepted
    assert ShepherdVectorEnv(np.int64(2)).num_envs == 2  # a numpy integer is a count too
