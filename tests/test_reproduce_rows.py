"""``reproduce --rows`` and ``--preset gate``: which tasks a run holds, and the bar behind the fence."""

from __future__ import annotations

import pytest

from agents.evaluation import seed_stats
from agents.evaluation.report import GATE_TARGETS, bar_checks
from agents.evaluation.rows import LEARNED, ROW, ReproduceConfig, task_seeds
from shepherd_cli.main import main
from shepherd_phys.config import make_config
from tests.test_reproduce import _fake_results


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
    assert all(task_seeds(key, ReproduceConfig(seeds=2)) == [0, 1] for key in LEARNED)  # default: every row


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
