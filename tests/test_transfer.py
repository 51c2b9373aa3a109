"""The ``transfer`` sweep job and its policy store: a policy trained once in one world and tested
in another, a store that survives a killed training and distrusts what it did not write."""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import pytest

from agents.sweeps.jobs import get_job, run_cell
from agents.sweeps.policy_store import KEY_FILE, stored_policy
from agents.sweeps.sweep import SweepSpec, _record, check_spec, load_spec, write_outputs

STUDY = Path(__file__).resolve().parents[1] / "studies" / "contact_transfer.toml"


def _trainer(calls: list[Path]):
    def train(out: Path) -> None:
        calls.append(out)
        out.mkdir()
        (out / "weights").write_text("w")

    return train


def test_store_trains_once_per_description_and_again_when_it_changes(tmp_path):
    calls: list[Path] = []
    first, trained = stored_policy(tmp_path, "bc-seed0", {"seed": 0}, _trainer(calls))
    again, trained_again = stored_policy(tmp_path, "bc-seed0", {"seed": 0}, _trainer(calls))
    assert (trained, trained_again, len(calls)) == (True, False, 1)
    assert first == again == tmp_path / "bc-seed0" / "checkpoint" and (first / "weights").read_text() == "w"
    _, retrained = stored_policy(tmp_path, "bc-seed0", {"seed": 1}, _trainer(calls))  # same name, new description
    assert retrained and len(calls) == 2
    assert json.loads((tmp_path / "bc-seed0" / KEY_FILE).read_text()) == {"seed": 1}


def test_a_failed_training_leaves_no_entry_and_the_next_call_trains(tmp_path):
    def crash(out: Path) -> None:
        out.mkdir()
        (out / "half").write_text("x")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError, match="killed"):
        stored_policy(tmp_path, "ddpg-seed0", {"seed": 0}, crash)
    assert not (tmp_path / "ddpg-seed0").exists()
    calls: list[Path] = []
    checkpoint, trained = stored_policy(tmp_path, "ddpg-seed0", {"seed": 0}, _trainer(calls))
    assert trained and sorted(p.name for p in checkpoint.iterdir()) == ["weights"]
    assert not any(p.name.startswith(".partial") for p in tmp_path.iterdir())


@pytest.mark.parametrize("tamper", ["edited key", "garbage key", "no key", "symlinked entry", "symlinked key"])
def test_an_entry_the_store_did_not_write_is_trained_again(tmp_path, tamper):
    calls: list[Path] = []
    stored_policy(tmp_path, "bc-seed0", {"seed": 0}, _trainer(calls))
    entry, key = tmp_path / "bc-seed0", tmp_path / "bc-seed0" / KEY_FILE
    elsewhere = tmp_path / "elsewhere"
    if tamper == "edited key":
        key.write_text(json.dumps({"seed": 9}))
    elif tamper == "garbage key":
        key.write_text("[[[")
    elif tamper == "no key":
        key.unlink()
    elif tamper == "symlinked entry":
        entry.rename(elsewhere)
        entry.symlink_to(elsewhere)
    else:
        key.rename(elsewhere)
        key.symlink_to(elsewhere)
    _, trained = stored_policy(tmp_path, "bc-seed0", {"seed": 0}, _trainer(calls))
    assert trained and len(calls) == 2 and not entry.is_symlink()
    if tamper == "symlinked entry":
        assert elsewhere.is_dir()  # what the link pointed to is left alone


@pytest.mark.parametrize("name", ["", "../escape", "a/b", ".hidden"])
def test_store_refuses_entry_names_that_leave_it(tmp_path, name):
    with pytest.raises(ValueError, match="bad policy store entry name"):
        stored_policy(tmp_path, name, {}, _trainer([]))


def tiny_transfer(store: Path, **fields) -> dict:
    return {
        "row": "bc",
        "store": str(store),
        "bc_epochs": 2,
        "demo_episodes": 2,
        "episodes": 2,
        "n_sheep": 3,
        "max_steps": 60,
        **fields,
    }


def test_transfer_trains_in_its_world_once_and_tests_in_the_cells_world(tmp_path):
    store = tmp_path / "policies"
    on = run_cell("transfer", tiny_transfer(store, train_contacts=False, contacts=True), 0)
    off = run_cell("transfer", tiny_transfer(store, train_contacts=False, contacts=False), 0)
    assert on["status"] == off["status"] == "ok", (on["error"], off["error"])
    (entry,) = [p for p in store.iterdir() if p.is_dir()]  # one policy, trained without contacts, for both cells
    key = json.loads((entry / KEY_FILE).read_text())
    assert key["world"]["physics"]["contacts"] is False and key["row"] == "bc" and key["seed"] == 0
    assert on["contacts_sheep_sheep"] > 0 and off["contacts_sheep_sheep"] == 0  # each tested in its own world
    assert on["episodes"] == off["episodes"] == 2
    mtime = os.stat(entry / KEY_FILE).st_mtime_ns
    again = run_cell("transfer", tiny_transfer(store, train_contacts=False, contacts=True), 0)
    assert os.stat(entry / KEY_FILE).st_mtime_ns == mtime  # found, not trained again
    assert {k: again[k] for k in get_job("transfer").columns} == {k: on[k] for k in get_job("transfer").columns}


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"row": "strombom"}, "transfer row must be one of"),
        ({"row": 3}, "transfer row must be one of"),
        ({"train_contacts": "yes"}, "train_contacts must be true or false"),
        ({"store": ""}, "store must be a folder name"),
        ({"episodes": 0}, "episodes must be an integer >= 1"),
        ({"demo_episodes": True}, "demo_episodes must be an integer >= 1"),
        ({"test_seed": -1}, "test_seed must be an integer >= 0"),
        ({"demo_seed": "0"}, "demo_seed must be an integer >= 0"),
        ({"bc_epochs": -1}, "ReproduceConfig.bc_epochs must be an integer >= 1"),
        ({"al_irl.max_iterations": 0}, "max_iterations"),
        ({"n_sheep": 0}, "n_sheep"),
    ],
)
def test_transfer_refuses_bad_cells_before_anything_runs(tmp_path, fields, message):
    spec = SweepSpec.from_dict(
        {"job": "transfer", "seeds": [0], "fixed": {**tiny_transfer(tmp_path), **fields}, "grid": {"contacts": [True]}}
    )
    with pytest.raises(ValueError, match=message):
        check_spec(spec)
    assert not any(tmp_path.iterdir())


def test_transfer_needs_a_row_and_a_store():
    job = get_job("transfer")
    with pytest.raises(ValueError, match="needs the field 'row'"):
        job.split({"store": "x"})
    with pytest.raises(ValueError, match="needs the field 'store'"):
        job.split({"row": "bc"})


def test_shipped_contact_transfer_study_is_every_combination_over_five_seeds():
    spec = SweepSpec.from_dict(load_spec(STUDY))
    cells = check_spec(spec)
    assert len(cells) == 2 * 3 * 2 * 2 * 5 and spec.seeds == (0, 1, 2, 3, 4)
    assert set(spec.grid["row"]) == {"bc", "ddpg", "al-irl"} and set(spec.grid["preset"]) == {"open", "gate"}
    first_half = cells[: len(cells) // 2]  # every policy is trained by a cell of the first half, tested on again after
    assert {c.fields["contacts"] for c in first_half} == {True}
    assert len({(c.fields["row"], c.fields["preset"], c.fields["train_contacts"], c.seed) for c in first_half}) == 60


def test_the_studys_table_and_figure_come_from_the_sweeps_summary(tmp_path):
    spec = SweepSpec.from_dict(
        {
            "job": "transfer",
            "seeds": [0, 1],
            "fixed": {k: v for k, v in tiny_transfer(tmp_path / "policies").items() if k != "row"},
            "grid": {"contacts": [True, False], "row": ["bc"], "preset": ["open"], "train_contacts": [True]},
        }
    )
    out = tmp_path / "sweep"
    rows = [_record(out, cell, "transfer", run_cell("transfer", cell.fields, cell.seed)) for cell in check_spec(spec)]
    write_outputs(out, spec, rows, plots=False)
    loader = importlib.util.spec_from_file_location(
        "contact_transfer_plot", STUDY.with_name("contact_transfer_plot.py")
    )
    plot = importlib.util.module_from_spec(loader)
    loader.loader.exec_module(plot)
    summary = plot.read_summary(out)
    assert set(summary) == {("bc", "open", True, True), ("bc", "open", True, False)}
    assert all(cell["rows"] == 2 and cell["episodes"] == 4 for cell in summary.values())
    text = plot.table(summary)
    bc_open = next(line for line in text.splitlines() if line.startswith("| BC | open |"))
    assert bc_open.count(" % [") == 2 and bc_open.count("—") == 2  # trained on, tested both ways; trained off: not run
    assert plot.figure(summary, tmp_path / "fig.png").stat().st_size > 10_000
