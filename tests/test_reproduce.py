"""``reproduce --quick`` end to end, and the report writer on fake results."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from agents.report import PAPER_TABLE_III, bar_checks, render_report


def _fake_results() -> dict:
    from shepherd_phys.config import make_config

    def row(key: str, label: str, rpa: float, steps: float, success: float) -> dict:
        return {"key": key, "label": label, "video": f"videos/{key}.mp4", "episodes": 5, "first_seed": 5000,
                "success_rate": success, "mean_steps": steps, "std_steps": 3.0,
                "reward_per_action": rpa, "std_reward_per_action": 0.01}

    return {
        "command": "shepherd-phys reproduce --quick", "quick": True,
        "env_config": make_config("open").to_dict(),
        "demonstrations": {"source": "recorded", "policy": "strombom", "episodes": 3, "samples": 650,
                           "first_seed": 0},
        "test": {"episodes": 5, "first_seed": 5000},
        "setups": [row("demonstrator", "Demonstrator (Strömbom heuristic)", 0.145, 215.0, 1.0),
                   row("bc", "DNN (BC)", 0.05, 600.0, 0.6),
                   row("al-irl", "Hybrid AL-IRL", 0.146, 210.0, 1.0)],
        "bc": {"summary": "bc ok"}, "ddpg": {"summary": "ddpg ok"},
        "al_irl": {"summary": "al-irl ok", "t": [40.0, 9.0, 3.0], "mc_seeds": [20000, 20009], "chosen": 2, "epsilon": 2.0,
                   "history": [{"distance": d, "success_rate": 1.0, "mean_steps": 200.0} for d in (40.0, 9.5, 3.2)]},
        "figures": {"bc_loss": "fig2.png", "t_curve": "fig3.png", "trajectories": "fig4.png"},
        "checkpoints": {"bc": "checkpoints/bc"},
        "stage_seconds": {"bc": 1.0, "evaluation": 2.0}, "wall_seconds": 3.5,
    }


def test_report_has_both_tables_the_bar_and_every_file() -> None:
    results = _fake_results()
    text = render_report(results)
    for row in PAPER_TABLE_III:
        assert f"| {row['label']} | {row['reward_per_action']:.3f} ± {row['std_reward_per_action']:.3f}" in text
    assert "| Hybrid AL-IRL | 0.146 ± 0.010 | 210.0 ± 3.0 | 100 % |" in text
    assert "| DNN (BC) | 0.050 ± 0.010 | 600.0 ± 3.0 | 60 % |" in text
    for name in ("fig2.png", "fig3.png", "fig4.png", "videos/bc.mp4", "checkpoints/bc"):
        assert name in text
    assert "| **total** | **3.5** |" in text
    assert "| 2 ← returned | 3.000 | 3.200 | 100 % | 200.0 |" in text
    assert [met for _, met, _ in bar_checks(results)] == [True, True, True, True, False]  # t = 3 > ε = 2
    results["setups"][2]["mean_steps"] = 300.0
    results["al_irl"]["t"][-1] = 1.5
    assert [met for _, met, _ in bar_checks(results)] == [True, False, True, True, True]


def test_human_demonstrations_relabel_the_demonstrator_row() -> None:
    from agents.reproduce import DEMONSTRATOR_LABEL, demonstrator_label, table_setups

    ckpt = {name: Path("ck") / name for name in ("bc", "ddpg", "al-irl")}
    assert demonstrator_label("strombom") == DEMONSTRATOR_LABEL
    assert demonstrator_label("human") == "Human"
    heuristic_run = table_setups("strombom", ckpt)
    assert [s.key for s in heuristic_run] == ["demonstrator", "bc", "ddpg", "al-irl"]
    assert heuristic_run[0].label == DEMONSTRATOR_LABEL and heuristic_run[0].spec == "strombom"
    human_run = table_setups("human", ckpt)
    assert [s.key for s in human_run] == ["strombom", "bc", "ddpg", "al-irl"]  # "demonstrator" = the human row
    assert human_run[3].spec == f"al-irl:{Path('ck') / 'al-irl'}"


@pytest.mark.slow
def test_reproduce_quick_writes_every_file(tmp_path: Path) -> None:
    from shepherd_phys.cli import main

    out = tmp_path / "run"
    assert main(["reproduce", "--quick", "--out", str(out)]) == 0
    report = (out / "report.md").read_text(encoding="utf-8")
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    linked = re.findall(r"\]\(([^)]+)\)", report)
    assert {"fig2_bc_loss.png", "fig3_t_per_iteration.png", "fig4_trajectories.png"} <= set(linked)
    for rel in linked:
        assert (out / rel).stat().st_size > 0, rel
    assert {row["key"] for row in results["setups"]} == {"demonstrator", "bc", "ddpg", "al-irl"}
    for key in ("demonstrator", "bc", "ddpg", "al-irl"):
        assert (out / "videos" / f"{key}.mp4").stat().st_size > 0
    for name in ("bc", "ddpg", "al-irl"):
        assert (out / "checkpoints" / name / "checkpoint.json").is_file()
    for row in results["setups"]:
        assert row["episodes"] == 5 and row["per_episode"]["seeds"] == [5000, 5001, 5002, 5003, 5004]
    assert len(results["al_irl"]["t"]) >= 2  # pi_0 and at least one trained policy
    assert results["wall_seconds"] > 0 and set(results["stage_seconds"]) >= {"bc", "ddpg", "al-irl", "evaluation"}
