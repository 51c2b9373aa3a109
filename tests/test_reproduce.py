"""``reproduce``: Table III over training seeds, end to end (``--quick``), resuming, and the report
writer on hand-made results."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from agents.evaluation import seed_stats
from agents.evaluation.report import PAPER_TABLE_III, bar_checks, render_report
from agents.evaluation.rows import (
    DEFAULT_ROWS,
    LEARNED,
    ROWS,
    ReproduceConfig,
    checkpoint_dir,
    demonstrator_label,
    row_config,
)
from shepherd_cli.main import main
from shepherd_phys.config import make_config

pytestmark = pytest.mark.xdist_group("ray")  # starts an embedded Ray (tests/conftest.py)


@pytest.fixture(autouse=True)
def _fewer_bootstrap_draws(monkeypatch):
    """The report's statistics with 200 bootstrap draws instead of 2,000 (seconds, not tens of seconds)."""
    monkeypatch.setattr(seed_stats, "BOOTSTRAP_REPS", 200)


def _test(steps: float, success: float = 1.0, rpa: float = 0.14) -> dict:
    return {
        "episodes": 5,
        "first_seed": 5000,
        "success_rate": success,
        "mean_steps": steps,
        "std_steps": 3.0,
        "reward_per_action": rpa,
        "std_reward_per_action": 0.01,
        "per_episode": {"steps": [steps] * 5, "success": [success == 1.0] * 5},
    }


def _training(t: list[float], herd: float = 1.0) -> dict:
    history = [{"distance": v + 0.2, "success_rate": herd if i else 0.0, "mean_steps": 200.0} for i, v in enumerate(t)]
    return {
        "text": "ok",
        "t": t,
        "epsilon": 2.0,
        "chosen": len(t) - 1,
        "history": history,
        "losses": [1.0, 0.5],
        "val_losses": None,
    }


def _fake_results(hybrid_steps=(210.0, 212.0, 214.0), pure_t=(40.0, 20.0, 7.0)) -> dict:
    """Three training seeds; the demonstrator takes 220 steps; BC 230; hybrid and pure as given."""
    steps = {
        "demonstrator": [220.0],
        "strombom": [230.0],
        "bc": [230.0, 231.0, 232.0],
        "bc-library": [280.0, 281.0, 282.0],
        "ddpg": [225.0, 226.0, 227.0],
        "ddpg-paper": [400.0, 410.0, 420.0],
        "al-irl": list(hybrid_steps),
        "al-irl-pure": [225.0, 226.0, 227.0],
    }
    rows = []
    for row in (r for r in ROWS if r.key in steps):  # a default run: no opt-in row
        floor = {"expert_vs_mc": 2.5, "mc_vs_mc": 2.4}
        t = list(pure_t) if row.key == "al-irl-pure" else [40.0, 9.0, 3.0]
        runs = [
            {
                "seed": s,
                "test": _test(v),
                "training": _training(t) if row.kind else None,
                "noise_floor": floor if row.kind == "al-irl" else None,
                "checkpoint": f"checkpoints/{row.key}/seed{s}" if row.kind else None,
            }
            for s, v in enumerate(steps[row.key])
        ]
        rows.append(
            {
                "key": row.key,
                "label": row.label,
                "kind": row.kind,
                "exact": row.kind is None,
                "video": f"videos/{row.key}.mp4",
                "seeds": [run["seed"] for run in runs],
                "runs": runs,
                "stats": seed_stats.row_statistics([run["test"] for run in runs]),
            }
        )
    speeds = {r["key"]: seed_stats.speed(steps[r["key"]], 220.0) for r in rows}
    return {
        "command": "shepherd-phys reproduce --quick",
        "quick": True,
        "env_config": make_config("open").to_dict(),
        "demonstrations": {"source": "recorded", "policy": "planner", "episodes": 3, "samples": 650, "first_seed": 0},
        "test": {"episodes": 5, "first_seed": 5000},
        "training_seeds": [0, 1, 2],
        "rows": rows,
        "improvement": {
            "al-irl over bc": seed_stats.probability_of_improvement(speeds["al-irl"], speeds["bc"]),
            "al-irl over demonstrator": seed_stats.probability_of_improvement(speeds["al-irl"], speeds["demonstrator"]),
        },
        "figures": {"t_curve": "fig3.png", "performance_profile": "pp.png", "trajectories": "fig4.png"},
        "task_seconds": {"al-irl seed 0": 1.0},
        "workers": 2,
        "wall_seconds": 3.5,
    }


def test_report_has_the_paper_table_ours_over_seeds_the_per_seed_table_and_every_file() -> None:
    text = render_report(_fake_results())
    for row in PAPER_TABLE_III:
        assert f"| {row['label']} | {row['reward_per_action']:.3f} ± {row['std_reward_per_action']:.3f}" in text
    assert "| Demonstrator | exact | 100 % | 220.0 ± 3.0 (over episodes) |" in text
    assert re.search(r"\| Hybrid AL-IRL \| 3 \| 100 \[100, 100\] % \| 212\.0 \[210\.\d, 214\.0\] \|", text)
    assert "| Hybrid AL-IRL | 210.0 (100 %) | 212.0 (100 %) | 214.0 (100 %) |" in text
    assert "- al-irl over bc: 1.00 [1.00, 1.00]" in text
    for name in ("fig3.png", "pp.png", "fig4.png", "videos/al-irl.mp4", "al-irl:checkpoints/al-irl/seed2"):
        assert name in text
    assert "bit for bit the same on every machine" in text


def _met(results: dict, prefix: str) -> bool:
    (met,) = [m for claim, m, _ in bar_checks(results) if claim.startswith(prefix)]
    return met


def test_targets_are_judged_on_the_seed_distribution() -> None:
    good = _fake_results()
    assert _met(good, "hybrid AL-IRL: 100 %")  # IQM 212 <= 0.97 x 220 = 213.4
    assert _met(good, "hybrid AL-IRL: the returned policy is faster")  # 3 of 3 seeds
    assert _met(good, "hybrid AL-IRL: probability of improvement over BC")
    assert _met(good, "DDPG (env reward)")  # every seed 100 %, IQM 226 <= 230
    assert _met(good, "Fig. 3 (pure): t falls")  # 7 <= 40 / 5 in every seed
    assert _met(good, "pure AL-IRL: 100 %")  # IQM 226 <= 1.05 x 220 = 231
    slow = _fake_results(hybrid_steps=(210.0, 240.0, 250.0), pure_t=(40.0, 30.0, 20.0))
    assert not _met(slow, "hybrid AL-IRL: 100 %")  # IQM 240 > 213.4
    assert not _met(slow, "hybrid AL-IRL: the returned policy is faster")  # 1 of 3 seeds
    assert not _met(slow, "Fig. 3 (pure): t falls")


def test_with_seed_zero_is_the_row_config_and_every_seed_moves_the_training():
    cfg = ReproduceConfig()
    for key in LEARNED:
        base = row_config(key, cfg)
        assert base.with_seed(0) == base
        assert base.with_seed(1) != base
    with pytest.raises(ValueError, match="no learned row"):
        row_config("strombom", cfg)
    for bad in ({"seeds": 0}, {"seeds": True}, {"test_episodes": 0}, {"workers": -1}, {"seeds": 5000}):
        with pytest.raises(ValueError, match="ReproduceConfig"):
            ReproduceConfig(**bad)


def test_demonstrator_labels() -> None:
    assert demonstrator_label("planner") == "Demonstrator (planner)"
    assert demonstrator_label("strombom") == "Demonstrator (Strömbom heuristic)"
    assert demonstrator_label("human") == "Human"


@pytest.mark.slow
def test_reproduce_quick_writes_every_file_and_resumes_without_retraining(tmp_path: Path) -> None:
    out = tmp_path / "run"
    learned = [key for key in LEARNED if key in DEFAULT_ROWS]  # a default run: no opt-in row
    args = ["reproduce", "--quick", "--seeds", "1", "--out", str(out), "--no-progress"]  # 2 seeds: the gate run's test
    assert main(args) == 0
    report = (out / "report.md").read_text(encoding="utf-8")
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    linked = re.findall(r"\]\(([^)]+)\)", report)
    for name in (
        "fig2_bc_loss.png",
        "fig3_t_curve.png",
        "fig3_t_curve_pure.png",
        "fig4_trajectories.png",
        "fig_performance_profile.png",
    ):
        assert name in linked
    for rel in linked:
        assert (out / rel).stat().st_size > 0, rel
    assert [row["key"] for row in results["rows"]] == list(DEFAULT_ROWS)
    for row in results["rows"]:
        assert (out / "videos" / f"{row['key']}.mp4").stat().st_size > 0
        assert row["seeds"] == [0]
        for run in row["runs"]:
            assert run["test"]["per_episode"]["seeds"] == [5000, 5001, 5002, 5003, 5004]
    for key in learned:
        assert (checkpoint_dir(out, key, 0) / "checkpoint.json").is_file()
        assert (out / "logs" / key / "seed0" / "scalars.csv").stat().st_size > 0
    # a second run trains only the task whose file was forged: every other file matches its fingerprint
    forged = out / "tasks" / "bc" / "seed0.json"
    data = json.loads(forged.read_text())
    data["test"]["mean_steps"] = 1.0
    data["fingerprint"] = "0" * 64
    forged.write_text(json.dumps(data))
    stamps = {p: p.stat().st_mtime_ns for p in (out / "tasks").rglob("*.json") if p != forged}
    assert main(args) == 0
    assert {p: p.stat().st_mtime_ns for p in (out / "tasks").rglob("*.json") if p != forged} == stamps
    resumed = json.loads((out / "results.json").read_text())
    assert results["resumed_tasks"] == 0
    assert resumed["resumed_tasks"] == len(learned) + 2 - 1  # so its wall time is not judged
    assert _met(resumed, "reproduce within") is False
    tests = lambda res: [[run["test"] for run in row["runs"]] for row in res["rows"]]  # noqa: E731
    assert tests(resumed) == tests(results)  # the forged task retrained bit for bit (only its timing differs)
    assert json.loads(forged.read_text())["fingerprint"] != "0" * 64
