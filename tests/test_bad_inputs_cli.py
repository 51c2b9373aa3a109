"""Bad command-line input: one line on stderr and exit code 2, before any work; bugs still raise."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

import shepherd_cli.commands as commands
from agents.rl.ddpg import DDPG
from shepherd_cli.main import MAX_SEED, main
from shepherd_phys.rollout import summarise
from shepherd_phys.video import VideoRecorder


def _exit_code(argv: list[str]) -> int:
    """``main(argv)``'s exit code, whether argparse exits or main returns."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


def _error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.strip().splitlines() if not line.startswith(("usage:", " "))]
    assert len(lines) == 1, err
    return lines[0]


COUNTS = [
    ["simulate", "--episodes"],
    ["simulate", "--max-steps"],
    ["simulate", "--sheep"],
    ["demos", "--out", "d.npz", "--episodes"],
    ["evaluate", "--policy", "strombom", "--episodes"],
    ["train", "ddpg", "--out", "ck", "--steps"],
    ["train", "bc", "--demos", "d.npz", "--out", "ck", "--epochs"],
    ["train", "al-irl", "--demos", "d.npz", "--out", "ck", "--iterations"],
    ["train", "al-irl", "--demos", "d.npz", "--out", "ck", "--mc-episodes"],
    ["teleop", "--out", "h.npz", "--episodes"],
    ["reproduce", "--demo-episodes"],
]


@pytest.mark.parametrize("value", ["0", "-3", "2.5", "many"])
@pytest.mark.parametrize("prefix", COUNTS, ids=lambda p: " ".join(p))
def test_counts_must_be_integers_of_at_least_one(prefix, value, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _exit_code([*prefix, value]) == 2
    line = _error_line(capsys)
    assert prefix[-1] in line and value in line and ">= 1" in line
    assert list(tmp_path.iterdir()) == []


SEEDS = [
    ["simulate"],
    ["demos", "--out", "d.npz"],
    ["evaluate", "--policy", "strombom"],
    ["train", "ddpg", "--out", "ck"],
    ["train", "bc", "--demos", "d.npz", "--out", "ck"],
    ["teleop", "--out", "h.npz"],
]


@pytest.mark.parametrize("value", ["-1", str(MAX_SEED + 1), "1e3", "seven"])
@pytest.mark.parametrize("prefix", SEEDS, ids=lambda p: " ".join(p))
def test_seeds_must_be_non_negative_integers(prefix, value, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _exit_code([*prefix, "--seed", value]) == 2
    line = _error_line(capsys)
    assert "--seed" in line and value in line and f"0..{MAX_SEED}" in line


@pytest.mark.parametrize("flag", ["--pre-activation-weight", "--background-radius"])
@pytest.mark.parametrize("value", ["-1", "-0.5", "nan", "inf", "strong"])
def test_al_irl_weights_must_be_finite_and_non_negative(flag, value, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["train", "al-irl", "--demos", "d.npz", "--out", "ck", flag, value]
    assert _exit_code(argv) == 2
    line = _error_line(capsys)
    assert flag in line and value in line and ">= 0" in line
    assert list(tmp_path.iterdir()) == []


def test_dropping_a_background_that_is_not_there_is_refused(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "d.npz").write_bytes(b"")
    argv = ["train", "al-irl", "--demos", "d.npz", "--out", "ck", "--pure", "--no-background-feature"]
    assert _exit_code(argv) == 2
    assert "needs a background_radius > 0" in _error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "fast"])
@pytest.mark.parametrize(
    "prefix",
    [["train", "bc", "--demos", "d.npz", "--out", "ck", "--lr"], ["teleop", "--out", "h.npz", "--hz"]],
    ids=lambda p: p[-1],
)
def test_rates_must_be_finite_and_positive(prefix, value, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _exit_code([*prefix, value]) == 2
    line = _error_line(capsys)
    assert prefix[-1] in line and value in line


@pytest.mark.parametrize("hz", ["1e-300", "0.01", "1e6"])
def test_teleop_hz_outside_a_playable_range_is_refused_before_any_window(hz, capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("DISPLAY", ":12345")  # would fail later; the hz check must come first
    assert _exit_code(["teleop", "--out", str(tmp_path / "h.npz"), "--hz", hz]) == 2
    line = _error_line(capsys)
    assert "hz" in line and repr(float(hz)) in line and "0.1 and 100" in line


@pytest.mark.parametrize("name", ["noext", "clip.avi", "folder", "/dev/null", "afile/clip.mp4", "dev.mp4"])
@pytest.mark.parametrize("command", [["simulate"], ["evaluate", "--policy", "strombom"]], ids=lambda c: c[0])
def test_video_paths_are_checked_before_any_episode(command, name, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "folder").mkdir()
    (tmp_path / "afile").write_text("not a folder")
    os.symlink("/dev/null", tmp_path / "dev.mp4")  # a device behind an .mp4 name
    assert _exit_code([*command, "--episodes", "1", "--video", name]) == 2
    line = _error_line(capsys)
    assert name in line and "video" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "dev.mp4", "folder"]


def test_video_recorder_itself_refuses_a_bad_path(tmp_path):
    for path in (tmp_path / "noext", Path("/dev/null"), tmp_path):
        with pytest.raises(ValueError, match="video"):
            VideoRecorder(path)


def _unrelated_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "notes"
    folder.mkdir()
    (folder / "thesis.tex").write_text("precious")
    return folder


@pytest.mark.parametrize(
    "command",
    [
        ["train", "bc", "--demos", "missing.npz"],
        ["train", "ddpg", "--steps", "10"],
        ["train", "al-irl", "--demos", "missing.npz"],
    ],
)
@pytest.mark.parametrize("out", ["afile", "notes", "afile/ck"])
def test_train_out_that_cannot_hold_a_checkpoint_is_refused_up_front(command, out, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    _unrelated_folder(tmp_path)
    assert _exit_code([*command, "--out", out]) == 2
    line = _error_line(capsys)
    assert out in line and "missing.npz" not in line  # refused before the demonstrations are read
    assert (tmp_path / "notes" / "thesis.tex").read_text() == "precious"
    assert (tmp_path / "afile").read_text() == "x"


@pytest.mark.parametrize("command", [["demos", "--episodes", "1"], ["teleop", "--episodes", "1"]], ids=lambda c: c[0])
@pytest.mark.parametrize("out", ["demos.txt", "notes", "afile/demos.npz", "/dev/null"])
def test_demonstration_out_must_be_a_writable_npz_path(command, out, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    _unrelated_folder(tmp_path)
    assert _exit_code([*command, "--out", out]) == 2
    assert out in _error_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "notes"]


def test_reproduce_out_that_is_a_file_is_refused_up_front(capsys, tmp_path):
    (tmp_path / "afile").write_text("x")
    assert _exit_code(["reproduce", "--quick", "--out", str(tmp_path / "afile")]) == 2
    assert "not a folder" in _error_line(capsys)


def test_reproduce_refuses_unrelated_checkpoint_folders_up_front(capsys, tmp_path):
    (tmp_path / "checkpoints" / "ddpg").mkdir(parents=True)
    _unrelated_folder(tmp_path / "checkpoints").rename(tmp_path / "checkpoints" / "ddpg" / "seed1")
    assert _exit_code(["reproduce", "--quick", "--out", str(tmp_path)]) == 2
    assert "not a shepherd-phys checkpoint" in _error_line(capsys)
    assert not (tmp_path / "demos.npz").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_out_is_refused_up_front(capsys, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        assert _exit_code(["demos", "--episodes", "1", "--out", str(locked / "d.npz")]) == 2
        assert "not writable" in _error_line(capsys)
    finally:
        locked.chmod(0o755)


def test_simulate_with_no_episodes_has_no_summary():
    with pytest.raises(ValueError, match="no episodes"):
        summarise([])


def test_main_turns_expected_errors_into_one_line_but_lets_bugs_raise(capsys, monkeypatch):
    def bad_input(args):
        raise ValueError("first line\nsecond line")

    monkeypatch.setattr(commands, "simulate", bad_input)
    assert main(["simulate"]) == 2
    assert _error_line(capsys) == "shepherd-phys simulate: error: first line second line"

    def missing_file(args):
        raise FileNotFoundError("nothing.npz: no such file")

    monkeypatch.setattr(commands, "simulate", missing_file)
    assert main(["simulate"]) == 2
    assert "nothing.npz" in _error_line(capsys)

    def bug(args):
        raise ZeroDivisionError("a genuine bug")

    monkeypatch.setattr(commands, "simulate", bug)
    with pytest.raises(ZeroDivisionError):
        main(["simulate"])


# -- train ddpg --resume ------------------------------------------------------------------


@pytest.fixture(scope="module")
def ddpg_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ddpg") / "ck"
    assert (
        main(["train", "ddpg", "--out", str(out), "--steps", "64", "--sheep", "3", "--max-steps", "20", "--seed", "2"])
        == 0
    )
    return out


@pytest.mark.parametrize(
    "flags, named",
    [
        (["--sheep", "4"], "--sheep 4 (checkpoint: 3)"),
        (["--max-steps", "30"], "--max-steps 30 (checkpoint: 20)"),
        (["--preset", "gate"], "--preset gate (checkpoint: open)"),
        (["--seed", "0"], "--seed 0 (checkpoint: 2)"),
    ],
)
def test_resume_refuses_flags_that_differ_from_the_checkpoint(ddpg_run, flags, named, capsys):
    before = (ddpg_run / "checkpoint.json").read_text()
    assert main(["train", "ddpg", "--out", str(ddpg_run), "--steps", "80", "--resume", *flags]) == 2
    line = _error_line(capsys)
    assert named in line and "--resume" in line
    assert (ddpg_run / "checkpoint.json").read_text() == before


def test_resume_refuses_a_total_already_reached(ddpg_run, capsys):
    assert main(["train", "ddpg", "--out", str(ddpg_run), "--steps", "64", "--resume"]) == 2
    assert "already trained 64 steps" in _error_line(capsys)


def test_resume_with_matching_or_no_flags_continues(ddpg_run, capsys, tmp_path):
    copy = tmp_path / "ck"
    shutil.copytree(ddpg_run, copy)
    assert main(["train", "ddpg", "--out", str(copy), "--steps", "80", "--resume", "--sheep", "3", "--seed", "2"]) == 0
    assert main(["train", "ddpg", "--out", str(copy), "--steps", "104", "--resume"]) == 0  # 13 steps of 8 paddocks
    agent = DDPG.load(copy)
    assert agent.global_step == 104 and agent.cfg.seed == 2 and agent.env_config.sheep.n_sheep == 3
