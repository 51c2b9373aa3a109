"""A reproduce run's results: its finished tasks gathered per row, the statistics over training seeds,
the figures, and the files ``results.json`` and ``report.md``.

``assemble`` is a function of the task results on disk (plus the seed-0 checkpoints, replayed for
Fig. 4), so a finished run's report can be rebuilt without training anything.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from agents.data.demonstrations import Demonstrations
from agents.data.demonstrations import summary as demo_summary
from agents.evaluation import seed_stats
from agents.evaluation.metrics import evaluate
from agents.evaluation.plots import plot_bc_loss, plot_performance_profiles, plot_t_over_seeds, plot_trajectories
from agents.evaluation.report import render_report
from agents.evaluation.rows import ROW, ROWS, checkpoint_dir, demonstrator_label, exact_policy
from agents.policies import load_policy
from shepherd_phys.builtin import BUILTIN_POLICIES
from shepherd_phys.fileio import atomic_path, write_json_atomic

IMPROVEMENTS = (
    ("al-irl", "bc"),
    ("al-irl", "demonstrator"),
    ("al-irl-es", "bc"),
    ("al-irl-es", "al-irl"),
    ("al-irl-es", "demonstrator"),
    ("al-irl-pure", "demonstrator"),
    ("ddpg", "ddpg-paper"),
    ("dagger", "bc"),
)
"""The pairs (X, Y) whose probability of improvement P(X faster than Y) the report gives."""
PROFILE_TAUS = np.linspace(0.0, 1.25, 126)
"""Thresholds of the performance profiles, in demonstrator-normalised speed."""


def _row_label(key: str, demos: Demonstrations) -> str:
    if key == "demonstrator":
        label = demonstrator_label(demos.policy_name)
        return label if demos.policy_name != "human" else f"{label}: its {demos.n_episodes} demonstration episodes"
    return ROW[key].label


def assemble(
    out: Path,
    job: Any,
    demos: Demonstrations,
    source: str,
    results: dict[tuple[str, int], dict[str, Any]],
    command: str,
    quick: bool,
) -> dict[str, Any]:
    """The results of a run whose every task has finished (``results``: (row, seed) -> task result)."""
    cfg = job.cfg
    rows = []
    for row in ROWS:
        runs = [results[(row.key, s)] for s in sorted(s for k, s in results if k == row.key)]
        if not runs:
            continue
        rows.append(
            {
                "key": row.key,
                "label": _row_label(row.key, demos),
                "kind": row.kind,
                "exact": row.kind is None,
                "video": runs[0].get("video"),
                "seeds": [run["seed"] for run in runs],
                "runs": [
                    {
                        **{
                            k: run.get(k)
                            for k in ("seed", "test", "training", "noise_floor", "reward_maps", "seconds", "config")
                        },
                        "checkpoint": None
                        if row.kind is None
                        else checkpoint_dir(out, row.key, run["seed"]).relative_to(out).as_posix(),
                    }
                    for run in runs
                ],
                "stats": seed_stats.row_statistics([run["test"] for run in runs]),
            }
        )
    by_key = {row["key"]: row for row in rows}
    demo_steps = by_key["demonstrator"]["stats"]["mean_steps"]["mean"][0]
    speeds = {key: seed_stats.speed(row["stats"]["mean_steps"]["per_seed"], demo_steps) for key, row in by_key.items()}
    improvements = {
        f"{x} over {y}": seed_stats.probability_of_improvement(speeds[x], speeds[y])
        for x, y in IMPROVEMENTS
        if x in speeds and y in speeds
    }
    figures = _figures(out, demos, by_key, speeds, cfg)
    return {
        "command": command,
        "quick": quick,
        "config": asdict(cfg),
        "env_config": demos.env_config().to_dict(),
        "demonstrations": {
            "source": source,
            "policy": demos.policy_name,
            "path": str(job.demos_path),
            "first_seed": int(demos.seeds.min()),
            **demo_summary(demos),
        },
        "test": {"episodes": cfg.test_episodes, "first_seed": cfg.test_seed},
        "training_seeds": list(range(cfg.seeds)),
        "rows": rows,
        "improvement": improvements,
        "figures": figures,
        "task_seconds": {f"{k} seed {s}": r["seconds"] for (k, s), r in sorted(results.items())},
    }


def _figures(
    out: Path, demos: Demonstrations, rows: dict[str, dict[str, Any]], speeds: dict[str, np.ndarray], cfg: Any
) -> dict[str, str]:
    """Fig. 2 (BC loss, training seed 0), Fig. 3 (t over seeds), Fig. 4 (trajectories, seed 0), the
    performance profiles, and the reward maps the AL-IRL tasks drew."""
    figures: dict[str, str] = {}

    def rel(path: Path) -> str:
        return path.relative_to(out).as_posix()

    curves = {}
    for key in ("bc", "bc-library"):
        if key in rows:
            training = rows[key]["runs"][0]["training"]
            curves[f"{rows[key]['label']}: training"] = training["losses"]
            if training["val_losses"] is not None:
                curves[f"{rows[key]['label']}: held-out episodes"] = training["val_losses"]
    if curves:
        figures["bc_loss"] = rel(plot_bc_loss(curves, out / "fig2_bc_loss.png"))
    for key, name in (("al-irl", "t_curve"), ("al-irl-pure", "t_curve_pure")):
        if key in rows:
            runs = rows[key]["runs"]
            floors = [run["noise_floor"]["expert_vs_mc"] for run in runs if run.get("noise_floor")]
            path = plot_t_over_seeds(
                [run["training"]["t"] for run in runs],
                out / f"fig3_{name}.png",
                title=rows[key]["label"],
                epsilon=runs[0]["training"]["epsilon"],
                floor=float(np.median(floors)) if floors else None,
            )
            figures[name] = rel(path)
            maps = next((run["reward_maps"] for run in runs if run.get("reward_maps")), None)
            if maps:
                figures[f"reward_maps_{key}"] = maps
    profiles, cis = seed_stats.performance_profiles(
        {rows[k]["label"]: v for k, v in speeds.items() if not rows[k]["exact"]}, PROFILE_TAUS
    )
    figures["performance_profile"] = rel(
        plot_performance_profiles(profiles, cis, PROFILE_TAUS, out / "fig_performance_profile.png")
    )
    firsts = _first_episodes(out, demos, rows, cfg)
    if firsts:
        figures["trajectories"] = rel(plot_trajectories(firsts, demos.env_config(), out / "fig4_trajectories.png"))
    return figures


def _first_episodes(out: Path, demos: Demonstrations, rows: dict[str, dict[str, Any]], cfg: Any) -> dict[str, Any]:
    """The first test episode of every row, training seed 0, replayed (episodes are exact replays)."""
    env_config = demos.env_config()
    firsts = {}
    for key, row in rows.items():
        if row["exact"]:
            name = exact_policy(key, demos.policy_name)
            if name not in BUILTIN_POLICIES:
                continue
            spec = name
        else:
            spec = f"{row['kind']}:{out / row['runs'][0]['checkpoint']}"
        policy = load_policy(spec, env_config)
        firsts[row["label"]] = evaluate(policy, env_config, episodes=1, seed=cfg.test_seed, progress=False).episodes[0]
    return firsts


def write_results(out: Path, results: dict[str, Any]) -> None:
    """``results.json`` and ``report.md``, each written atomically."""
    write_json_atomic(out / "results.json", results)
    with atomic_path(out / "report.md") as tmp:
        tmp.write_text(render_report(results), encoding="utf-8")
