"""``--set FIELD=VALUE`` on every command: the setting reaches the command's world, bad settings are
refused in one line naming the field, and a checkpoint is evaluated in the world it was trained in."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

import shepherd_phys.env
from agents.checkpoint import load_checkpoint
from agents.data import teleop
from agents.data.demonstrations import Demonstrations
from agents.evaluation import metrics, reproduce
from agents.rl.ddpg import DDPG
from shepherd_cli.main import main
from shepherd_phys.config import PRESETS, make_config
from shepherd_phys.settings import parse_settings, parse_value, world_config

WORLD = ["--set", "elasticity=0.05", "--set", "friction=0.2"]
"""The non-default world the fixtures record and train in (elasticity 0.05 still passes the
substep check with the default 4 substeps)."""
SMALL = ["--sheep", "3", "--max-steps", "40"]


def _code(argv: list[str]) -> int:
    """``main(argv)``'s exit code, whether argparse exits or main returns."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


def _stderr_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return [line for line in err.strip().splitlines() if line.strip()]


def _in_world(config: Any) -> None:
    assert config.physics.elasticity == 0.05 and config.physics.friction == 0.2


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """120 observations of the planner (AL-IRL's 100 RBF centres need at least 100) in ``WORLD``."""
    path = tmp_path_factory.mktemp("demos") / "d.npz"
    assert main(["demos", "--episodes", "3", "--out", str(path), *SMALL, *WORLD]) == 0
    return path


@pytest.fixture(scope="module")
def ddpg_ck(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ddpg") / "ck"
    assert main(["train", "ddpg", "--out", str(out), "--steps", "64", "--seed", "1", *SMALL, *WORLD]) == 0
    return out


@pytest.fixture(scope="module")
def bc_ck(tmp_path_factory: pytest.TempPathFactory, demos: Path) -> Path:
    out = tmp_path_factory.mktemp("bc") / "ck"
    assert (
        main(["train", "bc", "--demos", str(demos), "--out", str(out), "--epochs", "1", "--no-progress", *WORLD]) == 0
    )
    return out


@pytest.fixture
def evaluated_in(monkeypatch) -> list[Any]:
    """The worlds ``evaluate`` runs its episodes in."""
    seen = []
    real = metrics.evaluate
    monkeypatch.setattr(
        metrics, "evaluate", lambda policy, env, *args, **kw: seen.append(env) or real(policy, env, *args, **kw)
    )
    return seen


# -- the parser ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, value",
    [
        ("10", 10),
        ("0.5", 0.5),
        ("true", True),
        ("false", False),
        ('"gate"', "gate"),
        ("gate", "gate"),
        ("maybe", "maybe"),
        ("[10, 20]", [10, 20]),
        ("1_000", 1000),
        ("", ""),
        ("3 4", "3 4"),
    ],
)
def test_values_read_as_sweep_reads_them_toml_with_bare_words_as_strings(text, value):
    assert parse_value(text) == value and type(parse_value(text)) is type(value)


def test_settings_take_each_fields_shortest_name_and_build_the_world():
    settings = parse_settings(["physics_elasticity=0.05", "dog_speed=1.2", "sheep_n_sheep=4", "preset=gate"])
    assert settings == {"elasticity": 0.05, "dog_speed": 1.2, "n_sheep": 4, "preset": "gate"}
    config = world_config(settings)
    assert (config.physics.elasticity, config.dog.speed, config.sheep.n_sheep) == (0.05, 1.2, 4)
    assert config.preset == "gate" and config.task.obstacles == PRESETS["gate"]
    moved = world_config({"preset": "open"}, base=config)  # another preset swaps the obstacles, keeps the rest
    assert moved.task.obstacles == () and moved.physics.elasticity == 0.05


# -- each command: the setting reaches its world ----------------------------------------------------


def test_simulate_runs_in_the_world_it_is_given(monkeypatch, capsys):
    seen = []

    class Spy(shepherd_phys.env.ShepherdEnv):
        def __init__(self, config, **kwargs):
            seen.append(config)
            super().__init__(config, **kwargs)

    monkeypatch.setattr(shepherd_phys.env, "ShepherdEnv", Spy)
    argv = ["simulate", "--episodes", "2", "--max-steps", "20", "--json", "--set", "friction=0.1"]
    assert main([*argv, "--set", "elasticity=0.9", "--set", "substeps=8"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 2
    assert [(c.physics.elasticity, c.physics.friction, c.physics.substeps) for c in seen] == [(0.9, 0.1, 8)]
    # elasticity 0.9 with the default 4 substeps lets a bounce outrun a body's radius: refused, saying why
    assert _code([*argv, "--set", "elasticity=0.9"]) == 2
    (line,) = _stderr_lines(capsys)
    assert "elasticity=0.9" in line and "substeps >= 8" in line


def test_demos_are_recorded_in_the_world_they_are_given(demos):
    config = Demonstrations.load(demos).env_config()
    _in_world(config)
    assert config.sheep.n_sheep == 3 and config.task.max_steps == 40


def test_train_ddpg_and_bc_store_their_world_in_the_checkpoint(ddpg_ck, bc_ck):
    for ck, kind in ((ddpg_ck, "ddpg"), (bc_ck, "bc")):
        _in_world(load_checkpoint(ck, expected_kind=kind).env_config())


def test_train_al_irl_learns_in_its_demonstrations_world(demos, bc_ck, tmp_path, capsys):
    out = tmp_path / "al"
    argv = ["train", "al-irl", "--demos", str(demos), "--out", str(out), "--bc", str(bc_ck), "--iterations", "1"]
    assert main([*argv, "--ddpg-steps", "64", "--mc-episodes", "1", "--no-progress", *WORLD]) == 0
    _in_world(load_checkpoint(out, expected_kind="al-irl").env_config())


@pytest.mark.parametrize("algo", ["bc", "al-irl"])
def test_learning_from_demonstrations_refuses_a_world_they_were_not_recorded_in(algo, demos, tmp_path, capsys):
    out = tmp_path / "ck"
    assert _code(["train", algo, "--demos", str(demos), "--out", str(out), "--set", "friction=0.5"]) == 2
    (line,) = _stderr_lines(capsys)
    assert "--set friction=0.5 (demonstrations: 0.2)" in line and "shepherd-phys demos --set" in line
    assert not out.exists()


def test_train_ddpg_resume_refuses_a_world_setting_that_differs(ddpg_ck, capsys):
    before = (ddpg_ck / "checkpoint.json").read_text()
    assert _code(["train", "ddpg", "--out", str(ddpg_ck), "--steps", "80", "--resume", "--set", "friction=0.3"]) == 2
    (line,) = _stderr_lines(capsys)
    assert "--set friction=0.3 (checkpoint: 0.2)" in line and "--resume" in line
    assert (ddpg_ck / "checkpoint.json").read_text() == before


def test_teleop_session_runs_in_the_world_it_is_given(tmp_path, monkeypatch):
    class Started(Exception):
        """Stops run_teleop where the window would open."""

    def session(out, env_config, n_episodes, seed, overwrite):
        _in_world(env_config)
        assert env_config.sheep.n_sheep == 3 and env_config.dog.n_dogs == 2
        raise Started

    monkeypatch.setattr(teleop, "_open_display", lambda: object())
    monkeypatch.setattr(teleop, "TeleopSession", session)
    with pytest.raises(Started):
        main(["teleop", "--out", str(tmp_path / "h.npz"), "--dogs", "2", *SMALL, *WORLD])


def test_reproduce_records_its_demonstrations_in_the_world_every_row_then_uses(tmp_path, monkeypatch, evaluated_in):
    class Started(Exception):
        """Stops the run once the command has built its config."""

    runs = []

    def start(out, cfg, demos_path, **kwargs):
        runs.append((out, cfg, demos_path))
        raise Started

    monkeypatch.setattr(reproduce, "reproduce", start)
    with pytest.raises(Started):
        main(["reproduce", "--quick", "--out", str(tmp_path / "run"), "--set", "max_steps=20", *WORLD])
    ((out, cfg, _),) = runs
    assert cfg.world == {"max_steps": 20, "elasticity": 0.05, "friction": 0.2}
    path, _ = reproduce._record_demos(out, cfg, progress=False)  # the demonstrations every task reads
    demos = Demonstrations.load(path)
    _in_world(demos.env_config())
    job = reproduce.JobInput(out, cfg, path, "unused")
    for key in ("strombom", "bc"):  # an exact row, and a learned one: trained, then tested
        reproduce.run_task(key, 0, job)
    assert evaluated_in == [demos.env_config()] * 2
    _in_world(load_checkpoint(reproduce.checkpoint_dir(out, "bc", 0), expected_kind="bc").env_config())


def test_reproduce_with_demonstrations_of_another_world_is_refused(demos, tmp_path, capsys):
    out = tmp_path / "run"
    assert _code(["reproduce", "--quick", "--out", str(out), "--demos", str(demos), "--set", "n_sheep=5"]) == 2
    (line,) = _stderr_lines(capsys)
    assert "--set n_sheep=5 (demonstrations: 3)" in line
    assert not out.exists()


# -- evaluate: the checkpoint's world by default, a warning in another -------------------------------


EVALUATE = ["evaluate", "--episodes", "1", "--json", "--no-progress"]


def test_evaluate_uses_the_checkpoints_world_without_a_warning(ddpg_ck, evaluated_in, capsys):
    assert main([*EVALUATE, "--policy", f"ddpg:{ddpg_ck}"]) == 0
    assert _stderr_lines(capsys) == []
    (config,) = evaluated_in
    _in_world(config)
    assert config.sheep.n_sheep == 3 and config.task.max_steps == 40


def test_evaluate_in_another_world_warns_in_one_line_naming_both_values(ddpg_ck, evaluated_in, capsys):
    assert main([*EVALUATE, "--policy", f"ddpg:{ddpg_ck}", "--set", "friction=0.3", "--preset", "gate"]) == 0
    (line,) = _stderr_lines(capsys)
    assert "warning" in line and "--preset gate (trained: open)" in line and "--set friction=0.3 (trained: 0.2)" in line
    (config,) = evaluated_in
    assert config.physics.friction == 0.3 and config.physics.elasticity == 0.05  # the rest stays the checkpoint's
    assert config.task.obstacles == PRESETS["gate"] and config.sheep.n_sheep == 3


def test_a_checkpoint_without_the_newer_world_fields_loads_with_its_presets_defaults(ddpg_ck, tmp_path, evaluated_in):
    old = tmp_path / "old"
    shutil.copytree(ddpg_ck, old)
    header = json.loads((old / "checkpoint.json").read_text())
    world = header["env_config"]
    for group, field in (
        ("physics", "elasticity"),
        ("physics", "wall_radius"),
        ("dog", "n_dogs"),
        ("task", "obstacles"),
    ):
        del world[group][field]
    world["preset"] = "gate"
    (old / "checkpoint.json").write_text(json.dumps(header))
    expected = make_config("gate", n_sheep=3, max_steps=40, friction=0.2)
    assert DDPG.load(old).env_config == expected
    assert main([*EVALUATE, "--policy", f"ddpg:{old}"]) == 0
    assert evaluated_in == [expected]


# -- bad settings: one line naming the field, exit code 2, nothing written ----------------------------

COMMANDS = {
    "simulate": ["simulate", "--episodes", "1"],
    "demos": ["demos", "--episodes", "1", "--out", "d.npz"],
    "evaluate": ["evaluate", "--policy", "strombom", "--episodes", "1"],
    "train ddpg": ["train", "ddpg", "--out", "ck", "--steps", "64"],
    "train bc": ["train", "bc", "--demos", "{demos}", "--out", "ck", "--epochs", "1"],
    "train al-irl": ["train", "al-irl", "--demos", "{demos}", "--out", "ck"],
    "reproduce": ["reproduce", "--quick", "--out", "run"],
    "teleop": ["teleop", "--out", "h.npz", "--episodes", "1"],
}
BAD = {
    "out of range": (["elasticity=7"], "elasticity"),
    "wrong type": (["contacts=maybe"], "contacts"),
    "unknown field": (["elastisity=0.05"], "elastisity"),
    "ambiguous field": (["speed=2"], "speed"),
    "no =": (["elasticity"], "FIELD=VALUE"),
    "repeated field": (["friction=0.1", "physics_friction=0.2"], "friction given twice"),
    "huge number": ([f"n_sheep={'9' * 400}"], "n_sheep"),
    "not finite": (["friction=1e400"], "friction"),
    "nan": (["friction=nan"], "friction"),
}


@pytest.mark.parametrize("bad", BAD, ids=str)
@pytest.mark.parametrize("command", COMMANDS, ids=str)
def test_bad_settings_are_refused_in_one_line_naming_the_field(command, bad, demos, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DISPLAY", ":12345")  # teleop: the settings are refused before any window
    items, named = BAD[bad]
    argv = [arg.format(demos=demos) for arg in COMMANDS[command]]
    assert _code([*argv, *(x for item in items for x in ("--set", item))]) == 2
    (line,) = _stderr_lines(capsys)
    assert line.startswith(f"shepherd-phys {command}: error: ") and named in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["simulate", "demos", "evaluate", "train ddpg", "teleop"])
def test_a_flag_contradicting_a_setting_of_the_same_field_is_refused(command, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _code([*COMMANDS[command], "--sheep", "5", "--set", "n_sheep=6"]) == 2
    (line,) = _stderr_lines(capsys)
    assert "--sheep 5 contradicts --set n_sheep=6" in line
    assert list(tmp_path.iterdir()) == []
    assert _code([*COMMANDS[command], "--preset", "gate", "--set", "preset=open"]) == 2
    assert "--preset gate contradicts --set preset=open" in _stderr_lines(capsys)[0]
