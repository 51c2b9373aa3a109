"""``report.md`` from the numbers of a reproduce run (the same dict that goes to ``results.json``).

The report is a pure function of the results, so it can be regenerated or tested without
training anything. Paper figures are the seed paper's Table III (Human demonstrator, 20 episodes;
DNN and Hybrid AL-IRL, 50 test episodes each).
"""

from __future__ import annotations

from typing import Any

from agents.evaluation.metrics import TABLE_HEADER, format_row

PAPER_TABLE_III: list[dict[str, Any]] = [
    {
        "label": "Human",
        "reward_per_action": 0.144,
        "std_reward_per_action": 0.004,
        "mean_steps": 217.6,
        "std_steps": 10.9,
        "success_rate": 1.0,
    },
    {
        "label": "DNN (BC)",
        "reward_per_action": 0.111,
        "std_reward_per_action": 0.055,
        "mean_steps": 399.7,
        "std_steps": 312.2,
        "success_rate": 0.8,
    },
    {
        "label": "Hybrid AL-IRL",
        "reward_per_action": 0.147,
        "std_reward_per_action": 0.002,
        "mean_steps": 207.8,
        "std_steps": 8.7,
        "success_rate": 1.0,
    },
]
"""Table III of the seed paper."""


TARGETS = {
    "demonstrator_steps": 225.0,
    "demonstrator_std": 20.0,
    "pure_steps_ratio": 1.10,
    "hybrid_steps_ratio": 1.05,
    "hybrid_rpa_ratio": 0.95,
    "bc_library_steps": 290.0,
    "t_fall": 5.0,
    "t_iterations": 5,
    "floor_ratio": 1.5,
    "floor": 5.0,
    "wall_seconds": 900.0,
}
"""The bar a reproduce run is held to (issue 8)."""


def bar_checks(results: dict[str, Any]) -> list[tuple[str, bool, str]]:
    """Each target of the bar: (claim, met, measured)."""
    setups = {s["key"]: s for s in results["setups"]}
    demo = setups.get("demonstrator")
    checks: list[tuple[str, bool, str]] = []
    if demo is None:
        return checks

    def steps(row: dict[str, Any]) -> str:
        return f"{100 * row['success_rate']:.0f} %, {row['mean_steps']:.1f} ± {row['std_steps']:.1f} steps"

    tg = TARGETS
    checks.append(
        (
            f"demonstrator: 100 % success, mean steps ≤ {tg['demonstrator_steps']:g}, std ≤ {tg['demonstrator_std']:g}",
            demo["success_rate"] == 1.0
            and demo["mean_steps"] <= tg["demonstrator_steps"]
            and demo["std_steps"] <= tg["demonstrator_std"],
            steps(demo),
        )
    )
    for key, name, ratio in (
        ("al-irl-pure", "pure AL-IRL", tg["pure_steps_ratio"]),
        ("al-irl", "hybrid AL-IRL", tg["hybrid_steps_ratio"]),
    ):
        if key in setups:
            row = setups[key]
            checks.append(
                (
                    f"{name}: 100 % success, mean steps ≤ {ratio:.2f} × the demonstrator's "
                    f"({ratio * demo['mean_steps']:.1f})",
                    row["success_rate"] == 1.0 and row["mean_steps"] <= ratio * demo["mean_steps"],
                    steps(row),
                )
            )
    if "al-irl" in setups:
        rpa, bound = setups["al-irl"]["reward_per_action"], tg["hybrid_rpa_ratio"] * demo["reward_per_action"]
        checks.append(
            (
                f"hybrid AL-IRL: reward per action ≥ {tg['hybrid_rpa_ratio']:.2f} × the demonstrator's ({bound:.3f})",
                rpa >= bound,
                f"{rpa:.3f}",
            )
        )
    if "bc-library" in setups:
        row = setups["bc-library"]
        checks.append(
            (
                f"library BC: 100 % success, mean steps ≤ {tg['bc_library_steps']:g}",
                row["success_rate"] == 1.0 and row["mean_steps"] <= tg["bc_library_steps"],
                steps(row),
            )
        )
    for key, name in (("al_irl", "hybrid"), ("al_irl_pure", "pure")):
        al = results.get(key)
        if not al:
            continue
        t, n = al["t"], tg["t_iterations"]
        early = min(t[1 : n + 1]) if len(t) > 1 else t[0]
        checks.append(
            (
                f"Fig. 3 ({name}): t falls ≥ {tg['t_fall']:g}-fold from t₀ within {n} iterations",
                early <= t[0] / tg["t_fall"],
                " → ".join(f"{x:.1f}" for x in t),
            )
        )
    floor = (results.get("al_irl") or {}).get("noise_floor")
    if floor:
        f = floor["expert_vs_mc"]
        checks.append((f"noise floor ≤ {tg['floor']:g}", f <= tg["floor"], f"{f:.2f}"))
        for key, name in (("al_irl", "hybrid"), ("al_irl_pure", "pure")):
            if results.get(key):
                last = results[key]["t"][-1]
                f = (results[key].get("noise_floor") or floor)["expert_vs_mc"]  # each variant's own mu
                checks.append(
                    (
                        f"Fig. 3 ({name}): t ends within {tg['floor_ratio']:g} × the noise floor "
                        f"({tg['floor_ratio'] * f:.2f})",
                        last <= tg["floor_ratio"] * f,
                        f"{last:.2f}",
                    )
                )
    checks.append(
        (
            f"reproduce within {tg['wall_seconds'] / 60:g} minutes",
            results["wall_seconds"] <= tg["wall_seconds"],
            f"{results['wall_seconds'] / 60:.1f} min on {results.get('workers', 1)} worker(s)",
        )
    )
    return checks


def _table(rows: list[tuple[str, dict[str, Any]]]) -> str:
    return "\n".join([TABLE_HEADER, *(format_row(label, s) for label, s in rows)])


def _iterations(al: dict[str, Any]) -> list[str]:
    """The per-iteration table of one AL-IRL run."""

    def saturation(h: dict[str, Any]) -> str:
        return f"{100 * h['actor_saturation']:.0f} %" if "actor_saturation" in h else "–"

    def rewards(h: dict[str, Any]) -> str:
        return f"{h['reward_policy']:.2f} | {h['reward_demonstrator']:.2f}" if "reward_policy" in h else "– | –"

    return [
        "| AL-IRL iteration | t = ‖μ_E − μ̄‖ | ‖μ_E − μ(π_i)‖ | Monte-Carlo success | Monte-Carlo steps "
        "| actor saturated | w·μ(π_i) | w·μ_E |",
        "|---|---|---|---|---|---|---|---|",
        *(
            f"| {i}{' (random π₀)' if i == 0 else ''}{' ← returned' if i == al['chosen'] else ''} | {t:.3f} "
            f"| {h['distance']:.3f} | {100 * h['success_rate']:.0f} % | {h['mean_steps']:.1f} | {saturation(h)} "
            f"| {rewards(h)} |"
            for i, (t, h) in enumerate(zip(al["t"], al["history"]))
        ),
    ]


def _noise_floor(name: str, fl: dict[str, Any]) -> str:
    """One variant's noise-floor line."""
    return (
        f"- Noise floor of the {name}'s μ estimators, measured on the demonstrator ({fl['demonstrator']}) itself: "
        f"‖μ_E − μ(demonstrator)‖ = {fl['expert_vs_mc']:.2f} with μ(demonstrator) estimated exactly as AL-IRL "
        f"estimates μ(π_i) ({fl['mc_episodes']} Monte-Carlo episodes, seeds {fl['seeds'][0][0]}..{fl['seeds'][0][1]}), "
        f"and {fl['mc_vs_mc']:.2f} between two such estimates on disjoint seeds. A policy that behaves exactly "
        f"like the demonstrator is that far from μ_E (dashed red line in Fig. 3)."
    )


def render_report(results: dict[str, Any]) -> str:
    """The Markdown report of a reproduce run."""
    test, demos, al = results["test"], results["demonstrations"], results["al_irl"]
    pure = results.get("al_irl_pure")
    env = results["env_config"]
    figures = results["figures"]
    seeds = f"{test['first_seed']}..{test['first_seed'] + test['episodes'] - 1}"
    lines = [
        "# shepherd-phys: reproduction of the paper's Table III",
        "",
        f"Command: `{results['command']}`"
        + (" (**quick smoke run: tiny budgets, numbers not meaningful**)" if results["quick"] else ""),
        "",
        f"World: {env['sheep']['n_sheep']} sheep, {env['task']['paddock_size']:g}×{env['task']['paddock_size']:g} "
        f"paddock (preset `{env['preset']}`), target {tuple(env['task']['target'])} with success radius "
        f"{env['task']['success_radius']:g}, at most {env['task']['max_steps']} steps per episode.",
        f"Demonstrations: {demos['episodes']} episodes, {demos['samples']} (state, action) samples from "
        f"`{demos['policy']}` ({demos['source']}).",
        f"Test: {test['episodes']} episodes per setup on seeds {seeds}, disjoint from the demonstrations' "
        f"(from {demos['first_seed']}) and from AL-IRL's Monte-Carlo seeds "
        f"({al['mc_seeds'][0]}..{al['mc_seeds'][1]}).",
        "",
        "## Table III",
        "",
        "Reward per action = total reward / steps of an episode; mean ± std (population std) over the "
        "test episodes; failed episodes count with the steps they ran.",
        "",
        "**Paper** (human: its 20 demonstration episodes; DNN and AL-IRL: 50 test episodes):",
        "",
        _table([(row["label"], row) for row in PAPER_TABLE_III]),
        "",
        f"**Ours** ({test['episodes']} test episodes each, same seeds for every setup):",
        "",
        _table([(s["label"], s) for s in results["setups"]]),
        "",
    ]
    checks = bar_checks(results)
    if checks:
        lines += ["Targets:", ""]
        lines += [f"- {'✅' if met else '❌'} {claim}: {measured}" for claim, met, measured in checks]
        lines.append("")
    lines += [
        "## Training",
        "",
        *(f"- {info['label']}: {info['summary']}" for info in results["bc"].values()),
        f"- DDPG baseline (env reward): {results['ddpg']['summary']}",
        f"- Hybrid AL-IRL: {al['summary']}",
        *([f"- AL-IRL as published (pure): {pure['summary']}"] if pure else []),
        *(
            _noise_floor(name, fl)
            for name, run in (("hybrid", al), ("pure variant", pure or {}))
            if (fl := run.get("noise_floor"))
        ),
        "",
        "In the iteration tables, w·μ(π_i) and w·μ_E apply each iteration's reward w = θ/‖θ‖ (the RL "
        "step's objective) to its policy and to the demonstrations: a policy that fails the task yet "
        "earns more than the demonstrations has found states where the learned reward pays for "
        "something other than herding.",
        "",
        "Hybrid AL-IRL:",
        "",
        *_iterations(al),
        "",
        *(["AL-IRL as published (pure):", "", *_iterations(pure), ""] if pure else []),
        "## Figures",
        "",
        f"Fig. 2, BC training loss: ![BC loss]({figures['bc_loss']})",
        "",
        f"Fig. 3, t per AL-IRL iteration (hybrid): ![t per iteration]({figures['t_curve']})",
        "",
        *(
            [f"Fig. 3, t per AL-IRL iteration (pure): ![t per iteration, pure]({figures['t_curve_pure']})", ""]
            if "t_curve_pure" in figures
            else []
        ),
        *(
            [f"The learned reward R(s) = w·φ(s) per iteration (hybrid): ![reward maps]({figures['reward_maps']})", ""]
            if "reward_maps" in figures
            else []
        ),
        *(
            [
                f"The learned reward R(s) = w·φ(s) per iteration (pure): ![reward maps, pure]({figures['reward_maps_pure']})",
                "",
            ]
            if "reward_maps_pure" in figures
            else []
        ),
        f"Fig. 4, dog and GCM trajectories on test seed {test['first_seed']}: "
        f"![trajectories]({figures['trajectories']})",
        "",
        "## Videos (first test episode of each setup)",
        "",
        *(f"- {s['label']}: [{s['video']}]({s['video']})" for s in results["setups"] if s.get("video")),
        "",
        "## Checkpoints",
        "",
        *(f"- {name}: `{path}`" for name, path in results["checkpoints"].items()),
        "",
        f"## Wall time ({results.get('workers', 1)} worker processes; jobs overlap, so they add up to more than the total)",
        "",
        "| stage | seconds |",
        "|---|---|",
        *(f"| {stage} | {sec:.1f} |" for stage, sec in results["stage_seconds"].items()),
        f"| **total** | **{results['wall_seconds']:.1f}** |",
        "",
    ]
    return "\n".join(lines)
