"""``reproduce --rows`` and ``--preset gate``: which tasks a run holds, and the bar behind the fence."""

from __future__ import annotations

import json

import pytest

from agents.data.demonstrations import Demonstrations, record_demonstrations
from agents.evaluation import seed_stats
from agents.evaluation.report import GATE_TARGETS, bar_checks
from agents.evaluation.rows import LEARNED, OPT_IN, QUICK, ROW, ReproduceConfig, row_config, task_seeds
from agents.rl.es import ESConfig
from shepherd_cli.main import main
from shepherd_phys.config import make_config
from tests.test_reproduce import _fake_results

pytestmark = pytest.mark.xdist_group("ray")  # starts an embedded Ray (tests/conftest.py)


@pytest.fixture(autouse=True)
def _fewer_bootstrap_draws(monkeypatch):
    """The made-up results' statistics with 200 bootstrap draws instead of 2,000."""
    monkeypatch.setattr(seed_stats, "BOOTSTRAP_REPS", 200)


def test_a_run_of_some_rows_holds_their_tasks_and_always_the_demonstrator() -> None:
    cfg = ReproduceConfig(seeds=3, rows=("bc", "al-irl"))
    assert cfg.rows == ("demonstrator", "bc", "al-irl")
    assert task_seeds("al-irl", cfg) == [0, 1, 2]
    assert task_seeds("demonstrator", cfg) == [0]
    assert all(task_seeds(key, cfg) == [] for key in ROW if key not in cfg.rows)
    default = ReproduceConfig(seeds=2)
    assert all(task_seeds(key, default) == ([] if key in OPT_IN else [0, 1]) for key in LEARNED)  # all but opt-in


@pytest.mark.parametrize("rows", [("bogus",), ("bc", "BC"), (), ("al_irl",)])
def test_unknown_rows_are_refused_by_name(rows: tuple[str, ...]) -> None:
    with pytest.raises(ValueError, match="ReproduceConfig.rows"):
        ReproduceConfig(rows=rows)


def test_the_command_refuses_an_unknown_row_in_one_line(tmp_path, capsys) -> None:
    assert main(["reproduce", "--rows", "bc", "dqn", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "dqn" in err and "al-irl-pure" in err
    assert not (tmp_path / "r" / "tasks").exists()


def _gate(results: dict, demo_success: float, hybrid_success: float, hybrid_steps: float) -> dict:
    results["env_config"] = make_config("gate").to_dict()
    for row in results["rows"]:
        if row["key"] == "demonstrator":
            row["runs"][0]["test"]["success_rate"] = demo_success
        if row["key"] == "al-irl":
            row["stats"]["success_rate"]["iqm"] = [hybrid_success, hybrid_success, hybrid_success]
            row["stats"]["mean_steps"]["iqm"] = [hybrid_steps, hybrid_steps, hybrid_steps]
    return results


def test_behind_the_gate_the_bar_is_the_gate_targets() -> None:
    checks = {claim: met for claim, met, _ in bar_checks(_gate(_fake_results(), 0.96, 0.96, 219.0))}
    assert checks["demonstrator: success ≥ 95 %"]
    assert checks["hybrid AL-IRL: IQM success ≥ 95 %"]
    assert checks["hybrid AL-IRL: IQM steps ≤ the demonstrator's (220.0)"]
    assert checks[f"DDPG (env reward): IQM success ≥ {100 * GATE_TARGETS['ddpg_success']:.0f} %"]
    assert not any("library BC" in claim or "t falls" in claim for claim in checks)  # open-paddock targets


@pytest.mark.parametrize(
    ("demo", "success", "steps", "failed"),
    [
        (0.94, 1.0, 200.0, "demonstrator: success ≥ 95 %"),
        (1.0, 0.94, 200.0, "hybrid AL-IRL: IQM success ≥ 95 %"),
        (1.0, 1.0, 220.5, "hybrid AL-IRL: IQM steps ≤ the demonstrator's (220.0)"),
    ],
)
def test_each_gate_target_can_fail(demo: float, success: float, steps: float, failed: str) -> None:
    checks = {claim: met for claim, met, _ in bar_checks(_gate(_fake_results(), demo, success, steps))}
    assert not checks[failed]
    assert sum(not met for claim, met in checks.items() if not claim.startswith("reproduce within")) == 1


def test_dagger_is_a_row_only_when_asked_and_refuses_a_persons_demonstrations(tmp_path, capsys) -> None:
    assert "dagger" not in ReproduceConfig().rows and "dagger" in ReproduceConfig(rows=("dagger",)).rows
    world = make_config(n_sheep=3, max_steps=30)
    demos = record_demonstrations(world, n_episodes=2, seed=0, progress=False)
    type(demos).from_episodes(demos.episodes(), world, "human").save(tmp_path / "human.npz")
    args = ["reproduce", "--quick", "--rows", "dagger", "--demos", str(tmp_path / "human.npz"), "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "from 'human'" in err
    assert not (tmp_path / "r" / "tasks").exists()


@pytest.mark.slow
def test_a_quick_gate_run_with_dagger_reports_its_success_target(tmp_path, capsys) -> None:
    out = tmp_path / "r"
    args = ["reproduce", "--quick", "--rows", "dagger", "--preset", "gate", "--demo-episodes", "2"]
    assert main([*args, "--out", str(out), "--no-progress"]) == 0
    assert Demonstrations.load(out / "demos.npz").n_episodes == 2  # --demo-episodes, not QUICK's 3
    results = json.loads((out / "results.json").read_text())
    assert [row["key"] for row in results["rows"]] == ["demonstrator", "dagger"]
    assert results["rows"][1]["seeds"] == [0, 1]  # QUICK's two seeds: statistics with a spread, end to end
    run = results["rows"][1]["runs"][0]
    assert run["training"]["chosen"] in (0, 1) and len(run["training"]["rounds"]) == 2  # QUICK: one round
    claims = [claim for claim, _, _ in bar_checks(results)]
    assert f"DAgger: IQM success ≥ {100 * GATE_TARGETS['learned_success']:.0f} %" in claims


def test_demo_episodes_and_given_demonstrations_are_refused_together_in_one_line(tmp_path, capsys) -> None:
    (tmp_path / "d.npz").write_bytes(b"")
    args = ["reproduce", "--quick", "--demos", str(tmp_path / "d.npz"), "--demo-episodes", "4", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--demo-episodes" in err and "--demos" in err
    assert not (tmp_path / "r").exists()


def test_the_es_hybrid_is_opt_in_and_judged_on_its_own_row() -> None:
    assert "al-irl-es" in OPT_IN and "al-irl-es" not in ReproduceConfig().rows
    assert task_seeds("al-irl-es", ReproduceConfig(rows=("al-irl-es",), seeds=3)) == [0, 1, 2]
    results = _fake_results()
    hybrid = next(row for row in results["rows"] if row["key"] == "al-irl")
    slow = [{**run, "test": {**run["test"], "mean_steps": run["test"]["mean_steps"] + 30.0}} for run in hybrid["runs"]]
    es_row = {
        **hybrid,
        "key": "al-irl-es",
        "label": ROW["al-irl-es"].label,
        "runs": slow,
        "stats": seed_stats.row_statistics([run["test"] for run in slow]),
    }
    results["rows"].append(es_row)
    checks = {claim: met for claim, met, _ in bar_checks(results)}
    assert checks["hybrid AL-IRL: the returned policy is faster than that seed's BC start in ≥ 80 % of seeds"]
    assert not checks[
        "hybrid AL-IRL, ES step: the returned policy is faster than that seed's BC start in ≥ 80 % of seeds"
    ]
    assert any(claim.startswith("Fig. 3 (hybrid, ES)") for claim in checks)
    gate = {claim: met for claim, met, _ in bar_checks(_gate(results, 1.0, 1.0, 200.0))}
    assert "hybrid AL-IRL, ES step: IQM success ≥ 95 %" in gate


def test_the_es_rows_budget_reaches_its_config_and_bad_budgets_are_refused() -> None:
    cfg = row_config("al-irl-es", QUICK)
    assert cfg.rl_step == "es" and cfg.goal_feature and cfg.bc.epochs == QUICK.bc_epochs
    assert cfg.es == ESConfig(iterations=2, pairs=1, episodes=2, snapshot_every=1)  # the smoke run's tiny search
    with pytest.raises(ValueError, match="ESConfig.iterations must be an integer >= 1"):
        row_config("al-irl-es", ReproduceConfig(al_irl_es={"es": {"iterations": 0}}))
    with pytest.raises(TypeError):
        row_config("al-irl-es", ReproduceConfig(al_irl_es={"es": {"no_such_field": 1}}))
