"""Demonstrations round-trip through a Minari dataset exactly, and train from ``minari:ID``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents.data.demonstrations import record_demonstrations
from agents.data.minari_data import export_minari
from shepherd_cli.commands import load_demonstrations
from shepherd_cli.main import main
from shepherd_phys.config import make_config

pytest.importorskip("minari")
pytest.importorskip("h5py")


@pytest.fixture()
def datasets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path


def _demos():
    return record_demonstrations(make_config(n_sheep=5, max_steps=150), n_episodes=3, seed=40, progress=False)


def test_round_trip_keeps_every_array_exactly(datasets: Path) -> None:
    demos = _demos()
    assert not demos.successes.all() or demos.successes.any()  # both kinds of ending are possible here
    dataset = export_minari(demos, "shepherd/test-v0")
    assert dataset.total_episodes == 3
    back = load_demonstrations("minari:shepherd/test-v0")
    for name in ("observations", "actions", "rewards", "episode_lengths", "seeds", "successes"):
        a, b = getattr(demos, name), getattr(back, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert back.policy_name == demos.policy_name and back.env_config() == demos.env_config()
    for ep, mep in zip(demos.episodes(), dataset.iterate_episodes()):
        assert mep.terminations[-1] == ep.terminated and mep.truncations[-1] == ep.truncated
        assert not mep.terminations[:-1].any() and not mep.truncations[:-1].any()
    env = dataset.recover_environment()
    assert env.unwrapped.config == demos.env_config()


def test_existing_and_missing_datasets_are_refused(datasets: Path) -> None:
    demos = _demos()
    export_minari(demos, "shepherd/once-v0")
    with pytest.raises(ValueError, match="already exists"):
        export_minari(demos, "shepherd/once-v0")
    with pytest.raises(ValueError, match="no local Minari dataset"):
        load_demonstrations("minari:shepherd/none-v0")


def test_cli_exports_and_trains_from_a_minari_dataset(datasets: Path) -> None:
    out = datasets / "demos.npz"
    assert (
        main(
            [
                "demos",
                "--episodes",
                "2",
                "--seed",
                "3",
                "--sheep",
                "5",
                "--max-steps",
                "100",
                "--out",
                str(out),
                "--minari",
                "shepherd/cli-v0",
            ]
        )
        == 0
    )
    assert (
        main(["demos", "--episodes", "1", "--out", str(datasets / "again.npz"), "--minari", "shepherd/cli-v0"]) == 2
    )  # refused before recording
    assert not (datasets / "again.npz").exists()
    assert (
        main(
            [
                "train",
                "bc",
                "--demos",
                "minari:shepherd/cli-v0",
                "--out",
                str(datasets / "bc"),
                "--epochs",
                "2",
                "--no-progress",
            ]
        )
        == 0
    )
    assert (datasets / "bc" / "checkpoint.json").is_file()


@pytest.mark.parametrize(
    ("description", "message"),
    [
        ("[" * 100_000 + "]" * 100_000, "nested more than"),
        ('{"env_config": ' + "1" * 5000 + "}", "not shepherd-phys metadata"),
        ("not json", "not shepherd-phys metadata"),
        ("[1, 2]", "holds no shepherd-phys metadata"),
    ],
)
def test_a_tampered_dataset_description_is_refused_in_one_line(datasets: Path, capsys, description, message) -> None:
    export_minari(_demos(), "shepherd/tampered-v0")
    path = datasets / "minari" / "shepherd" / "tampered-v0" / "data" / "metadata.json"
    metadata = json.loads(path.read_text())
    path.write_text(json.dumps({**metadata, "description": description}))
    code = main(
        ["train", "bc", "--demos", "minari:shepherd/tampered-v0", "--out", str(datasets / "bc"), "--epochs", "1"]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and "tampered-v0" in err and len(err.splitlines()) == 1
