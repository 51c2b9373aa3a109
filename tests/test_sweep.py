"""``shepherd-phys sweep``: tiny sweeps on a local Ray (started once for the module), resume,
failing cells, bad specs and the tables."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import pytest
import ray

from agents.irl.al_irl import ALIRLConfig
from agents.ray_runtime import init_ray
from agents.sweeps.jobs import CONTACT_COLUMNS, _al_irl_config, get_job, run_cell
from agents.sweeps.sweep import (
    SweepSpec,
    aggregate,
    apply_flags,
    check_spec,
    expand,
    load_spec,
    run_sweep,
    table_rows,
    wilson,
)
from shepherd_cli.main import main

pytestmark = pytest.mark.xdist_group("ray")  # starts an embedded Ray (tests/conftest.py)


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray for the module; ``run_sweep`` uses it and leaves it running."""
    init_ray(None, workers=2)  # the embedded, loopback-only Ray
    yield
    ray.shutdown()


def tiny_spec(**grid) -> SweepSpec:
    return SweepSpec.from_dict(
        {
            "job": "simulate",
            "seeds": [0, 1, 2],
            "fixed": {"max_steps": 40},
            "grid": grid or {"n_sheep": [3, 4]},
        }
    )


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_sweep_rows_match_sequential_runs_and_resume_runs_only_missing_cells(local_ray, tmp_path):
    spec = tiny_spec()
    out = tmp_path / "sweep"
    first = run_sweep(spec, out, max_cells=2, progress=False)  # an interrupted sweep: 2 of 6 done
    assert (first.ran, len(first.rows), first.missing) == (2, 2, 4)
    kept, damaged = sorted((out / "cells").glob("*.json"))
    kept_mtime = kept.stat().st_mtime_ns
    (out / "cells" / ".partial.json").write_text("{")  # a temp file a kill -9 mid-write would leave: ignored
    damaged.write_text('{"cell": ')  # an unreadable row: its cell runs again

    second = run_sweep(spec, out, progress=False)
    assert (second.ran, len(second.rows), second.missing, second.failed) == (5, 6, 0, 0)
    assert kept.stat().st_mtime_ns == kept_mtime

    for cell, row in zip(expand(spec), second.rows):  # Ray workers compute what a plain call computes
        assert (row["cell"], row["seed"]) == (cell.id, cell.seed)
        direct = run_cell("simulate", cell.fields, cell.seed)
        for key in ("success_rate", "mean_steps", "reward_per_action", *CONTACT_COLUMNS):
            assert row[key] == direct[key], key

    table = read_csv(out / "results.csv")
    assert [(r["n_sheep"], r["seed"]) for r in table] == [(n, s) for n in ("3", "4") for s in ("0", "1", "2")]
    assert all(r["status"] == "ok" and float(r["mean_steps"]) <= 40 for r in table)
    summary = read_csv(out / "summary.csv")
    assert [(r["n_sheep"], r["rows"]) for r in summary] == [("3", "3"), ("4", "3")]
    for name in ("success_steps_vs_n_sheep.png", "contacts_vs_n_sheep.png"):
        assert (out / "plots" / name).read_bytes()[:4] == b"\x89PNG"

    third = run_sweep(spec, out, progress=False)
    assert third.ran == 0 and len(third.rows) == 6


def test_contacts_off_records_no_body_contacts(local_ray, tmp_path):
    spec = SweepSpec.from_dict(
        {
            "job": "simulate",
            "seeds": [0],
            "fixed": {"max_steps": 60, "n_sheep": 12},
            "grid": {"contacts": [True, False]},
        }
    )
    rows = {r["fields"]["contacts"]: r for r in run_sweep(spec, tmp_path / "s", progress=False, plots=False).rows}
    assert rows[False]["contacts_sheep_sheep"] == rows[False]["contacts_sheep_dog"] == 0
    assert rows[True]["contacts_sheep_sheep"] > 0  # 12 sheep packed in the start area touch


def test_failing_cell_is_recorded_and_the_sweep_carries_on(local_ray, tmp_path, capsys):
    spec = SweepSpec.from_dict(
        {
            "job": "evaluate",
            "seeds": [0, 1],
            "fixed": {"max_steps": 30},
            "grid": {"policy": ["strombom", f"bc:{tmp_path / 'missing'}"]},
        }
    )
    out = tmp_path / "sweep"
    outcome = run_sweep(spec, out, progress=False)
    assert (outcome.ran, outcome.failed, outcome.missing) == (4, 2, 0)
    rows = read_csv(out / "results.csv")
    assert [r["status"] for r in rows] == ["ok", "ok", "error", "error"]
    assert all("no such checkpoint directory" in r["error"] for r in rows[2:])
    assert rows[0]["error"] == "" and float(rows[0]["mean_steps"]) > 0
    assert capsys.readouterr().err.count("failed: ValueError") == 2

    again = run_sweep(spec, out, progress=False)  # a rerun retries failed cells only
    assert (again.ran, again.failed) == (2, 2)


@pytest.mark.parametrize(
    "data, message",
    [
        ({"job": "simulate", "seeds": [0], "grid": {"n_sheeep": [3]}}, "unknown config field 'n_sheeep'"),
        ({"job": "simulate", "seeds": [0], "grid": {}}, "empty grid"),
        ({"job": "simulate", "seeds": [0]}, "empty grid"),
        ({"job": "simulate", "seeds": [0], "grid": {"n_sheep": []}}, "non-empty list"),
        ({"job": "simulat", "seeds": [0], "grid": {"n_sheep": [3]}}, "unknown job 'simulat'"),
        ({"job": "simulate", "seeds": [], "grid": {"n_sheep": [3]}}, "seeds must be"),
        ({"job": "simulate", "seeds": [0], "grid": {"n_sheep": [3, 0]}}, "n_sheep must be an integer >= 1"),
        ({"job": "simulate", "seeds": [0], "grid": {"policy": ["nope"]}}, "unknown policy 'nope'"),
        ({"job": "simulate", "seeds": [0], "grid": {"n_sheep": [3]}, "fixed": {"n_sheep": 4}}, "both varied and fixed"),
        ({"job": "simulate", "seeds": [0], "grid": {"n_sheep": [3]}, "gird": {}}, "unknown spec keys"),
        ({"job": "al_irl", "seeds": [0], "grid": {"k": [0]}}, "ALIRLConfig.k must be an integer >= 2"),
        ({"job": "al_irl", "seeds": [0], "grid": {"bc.epoch": [1]}}, "unknown config field 'bc.epoch'"),
    ],
)
def test_bad_specs_are_refused_with_a_clear_message(data, message):
    with pytest.raises(ValueError, match=message.replace(".", r"\.")):
        check_spec(SweepSpec.from_dict(data))


def test_cli_refuses_a_bad_spec_and_a_foreign_folder_before_starting_ray(tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_text('job = "simulate"\nseeds = [0]\n[grid]\nsheep = [3]\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert "unknown config field 'sheep'" in capsys.readouterr().err
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main(["sweep", "--job", "simulate", "--grid", "n_sheep=3", "--seeds", "0", "--out", str(foreign)]) == 2
    assert "not a sweep folder" in capsys.readouterr().err
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]


def test_flags_build_and_override_a_spec(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'job = "simulate"\nseeds = {first = 5, count = 2}\n[fixed]\nmax_steps = 50\n'
        '[grid]\nn_sheep = [3, 4]\npreset = ["open", "gate"]\n'
    )
    assert (
        main(
            [
                "sweep",
                str(spec),
                "--out",
                str(tmp_path / "o"),
                "--set",
                "preset=gate",
                "--grid",
                "contacts=true,false",
                "--dry-run",
            ]
        )
        == 0
    )
    assert "4 grid points x 2 seeds = 8 runs; 0 finished, 8 to run" in capsys.readouterr().out
    data = apply_flags({}, "al_irl", ["k=25,50"], ["bc.epochs=3", "sigma_tag=wide"], "0-2")
    assert data == {
        "job": "al_irl",
        "seeds": {"first": 0, "count": 3},
        "grid": {"k": [25, 50]},
        "fixed": {"bc.epochs": 3, "sigma_tag": "wide"},
    }


def test_toml_dotted_keys_reach_nested_al_irl_settings(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('job = "al_irl"\nseeds = [3]\n[fixed]\nbc.epochs = 2\nddpg.actor_lr = 1e-5\n[grid]\nk = [8]\n')
    spec = SweepSpec.from_dict(load_spec(path))
    (cell,) = check_spec(spec)
    cfg = _al_irl_config(get_job("al_irl").split(cell.fields), cell.seed)
    assert (cfg.k, cfg.bc.epochs, cfg.ddpg.actor_lr, cfg.seed) == (8, 2, 1e-5, 3)
    assert cfg.ddpg.seed == type(cfg)().ddpg.seed + 3  # the sweep seed moves every seed, as --seed does


def test_al_irl_job_trains_and_evaluates_with_tiny_budgets():
    fields = {
        "n_sheep": 3,
        "max_steps": 60,
        "demo_episodes": 3,
        "episodes": 2,
        "k": 6,
        "kmeans_n_init": 1,
        "max_iterations": 1,
        "ddpg_steps": 60,
        "critic_warmup_steps": 20,
        "snapshot_every": 20,
        "mc_episodes": 2,
        "bc.epochs": 2,
    }
    row = run_cell("al_irl", fields, 0)
    assert row["status"] == "ok", row["error"]
    assert row["episodes"] == 2 and 0.0 <= row["success_rate"] <= 1.0 and 1 <= row["mean_steps"] <= 60
    assert row["chosen_iteration"] == 1


def test_wilson_interval():
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    lo, hi = wilson(0, 40)
    assert lo == pytest.approx(0.0, abs=1e-12) and 0.08 < hi < 0.09
    for n in range(1, 60):  # all-fail and all-success cells keep 0 <= lo <= rate <= hi <= 1 despite rounding
        assert wilson(0, n)[0] == 0.0 < wilson(0, n)[1] and wilson(n, n)[0] < 1.0 == wilson(n, n)[1]


@pytest.mark.parametrize("name", ["contact_walls", "future_work"])
def test_shipped_study_specs_are_valid(name):
    if name == "future_work" and "sigma_scale" not in {f.name for f in dataclasses.fields(ALIRLConfig)}:
        pytest.skip("studies/future_work.toml varies ALIRLConfig.sigma_scale, which AL-IRL does not have yet")
    spec = SweepSpec.from_dict(load_spec(Path(__file__).resolve().parents[1] / "studies" / f"{name}.toml"))
    assert len(check_spec(spec)) == {"contact_walls": 6 * 2 * 2 * 40, "future_work": 4 * 3 * 3}[name]


def test_success_interval_of_multi_episode_rows_covers_episodes_and_seed_spread():
    def row(rate, steps):
        return {"status": "ok", "success_rate": rate, "mean_steps": steps, "episodes": 50}

    same = aggregate([row(1.0, 300.0), row(1.0, 310.0)])  # no spread between seeds: 100 episodes' Wilson
    assert same["success_rate"] == 1.0 and same["success_lo"] == pytest.approx(wilson(100, 100)[0])
    spread = aggregate([row(0.2, 300.0), row(0.8, 310.0)])  # t interval across 2 seeds: half-width 3.8
    assert (spread["success_lo"], spread["success_hi"]) == (0.0, 1.0)
    assert spread["mean_steps"] == 305.0 and spread["steps_ci"] == pytest.approx(12.706 * 5.0, rel=1e-3)


def test_results_columns_are_unique_when_a_fixed_field_shares_a_metrics_name():
    """``al_irl`` fixes ``episodes`` (test episodes) and reports ``episodes``: one column."""
    spec = SweepSpec.from_dict({"job": "al_irl", "seeds": [0], "fixed": {"episodes": 5}, "grid": {"k": [4, 8]}})
    row = {"cell": "c", "seed": 0, "fields": {"k": 4, "episodes": 5}, "job": "al_irl", "status": "ok", "episodes": 5}
    columns, flat = table_rows(spec, [row])
    assert len(columns) == len(set(columns)) and columns.count("episodes") == 1
    assert flat[0]["episodes"] == 5
