"""``report.md`` from the numbers of a reproduce run (the same dict that goes to ``results.json``).

The report is a pure function of the results, so it can be regenerated or tested without
training anything. Paper figures are the seed paper's Table III (Human demonstrator, 20 episodes;
DNN and Hybrid AL-IRL, 50 test episodes each).
"""

from __future__ import annotations

from typing import Any

from agents.evaluation import TABLE_HEADER, format_row

PAPER_TABLE_III: list[dict[str, Any]] = [
    {"label": "Human", "reward_per_action": 0.144, "std_reward_per_action": 0.004,
     "mean_steps": 217.6, "std_steps": 10.9, "success_rate": 1.0},
    {"label": "DNN (BC)", "reward_per_action": 0.111, "std_reward_per_action": 0.055,
     "mean_steps": 399.7, "std_steps": 312.2, "success_rate": 0.8},
    {"label": "Hybrid AL-IRL", "reward_per_action": 0.147, "std_reward_per_action": 0.002,
     "mean_steps": 207.8, "std_steps": 8.7, "success_rate": 1.0},
]
"""Table III of the seed paper."""


def bar_checks(results: dict[str, Any]) -> list[tuple[str, bool, str]]:
    """The issue's bar for AL-IRL against the demonstrator on the same seeds: (claim, met, measured)."""
    setups = {s["key"]: s for s in results["setups"]}
    ours, demo = setups.get("al-irl"), setups.get("demonstrator")
    checks: list[tuple[str, bool, str]] = []
    if ours is None or demo is None:
        return checks
    checks.append(("AL-IRL success 100 %", ours["success_rate"] == 1.0, f"{100 * ours['success_rate']:.0f} %"))
    checks.append(("AL-IRL mean steps ≤ demonstrator's", ours["mean_steps"] <= demo["mean_steps"],
                   f"{ours['mean_steps']:.1f} vs {demo['mean_steps']:.1f}"))
    checks.append(("AL-IRL reward per action ≥ demonstrator's",
                   ours["reward_per_action"] >= demo["reward_per_action"],
                   f"{ours['reward_per_action']:.3f} vs {demo['reward_per_action']:.3f}"))
    t, eps = results["al_irl"]["t"], results["al_irl"]["epsilon"]
    if len(t) >= 2:
        checks.append(("t falls over the AL-IRL iterations", min(t[1:]) < t[0],
                       " → ".join(f"{x:.2f}" for x in t)))
    floor = results["al_irl"].get("noise_floor")
    note = (f"; noise floor of the μ estimators {floor['expert_vs_mc']:.2f} (see Training)" if floor else "")
    checks.append((f"t reaches ε = {eps:g} (the paper: just above 2 after ~5 iterations)", min(t) <= eps,
                   f"smallest t {min(t):.2f}{note}"))
    return checks


def _table(rows: list[tuple[str, dict[str, Any]]]) -> str:
    return "\n".join([TABLE_HEADER, *(format_row(label, s) for label, s in rows)])


def render_report(results: dict[str, Any]) -> str:
    """The Markdown report of a reproduce run."""
    test, demos, al = results["test"], results["demonstrations"], results["al_irl"]
    env = results["env_config"]
    seeds = f"{test['first_seed']}..{test['first_seed'] + test['episodes'] - 1}"
    lines = [
        "# shepherd-phys: reproduction of the paper's Table III",
        "",
        f"Command: `{results['command']}`" + (" (**quick smoke run: tiny budgets, numbers not meaningful**)"
                                              if results["quick"] else ""),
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
        lines += ["Bar of the issue:", ""]
        lines += [f"- {'✅' if met else '❌'} {claim}: {measured}" for claim, met, measured in checks]
        lines.append("")
    lines += [
        "## Training",
        "",
        f"- BC (DNN): {results['bc']['summary']}",
        f"- DDPG baseline (env reward): {results['ddpg']['summary']}",
        f"- AL-IRL: {al['summary']}",
        *([f"- Noise floor of the μ estimators, measured on the demonstrator ({fl['demonstrator']}) itself: "
           f"‖μ_E − μ(demonstrator)‖ = {fl['expert_vs_mc']:.2f} with μ(demonstrator) estimated exactly as AL-IRL "
           f"estimates μ(π_i) ({fl['mc_episodes']} Monte-Carlo episodes, seeds {fl['seeds'][0][0]}..{fl['seeds'][0][1]}), "
           f"and {fl['mc_vs_mc']:.2f} between two such estimates on disjoint seeds. A policy that behaves exactly "
           f"like the demonstrator is that far from μ_E, so t cannot be expected to reach ε = {al['epsilon']:g} "
           f"(dashed red line in Fig. 3)."]
          if (fl := al.get("noise_floor")) else []),
        "",
        "| AL-IRL iteration | t = ‖μ_E − μ̄‖ | ‖μ_E − μ(π_i)‖ | Monte-Carlo success | Monte-Carlo steps |",
        "|---|---|---|---|---|",
        *(f"| {i}{' (random π₀)' if i == 0 else ''}{' ← returned' if i == al['chosen'] else ''} | {t:.3f} "
          f"| {h['distance']:.3f} | {100 * h['success_rate']:.0f} % | {h['mean_steps']:.1f} |"
          for i, (t, h) in enumerate(zip(al["t"], al["history"]))),
        "",
        "## Figures",
        "",
        f"Fig. 2, BC training loss: ![BC loss]({results['figures']['bc_loss']})",
        "",
        f"Fig. 3, t per AL-IRL iteration: ![t per iteration]({results['figures']['t_curve']})",
        "",
        f"Fig. 4, dog and GCM trajectories on test seed {test['first_seed']}: "
        f"![trajectories]({results['figures']['trajectories']})",
        "",
        "## Videos (first test episode of each setup)",
        "",
        *(f"- {s['label']}: [{s['video']}]({s['video']})" for s in results["setups"] if s.get("video")),
        "",
        "## Checkpoints",
        "",
        *(f"- {name}: `{path}`" for name, path in results["checkpoints"].items()),
        "",
        "## Wall time (2 CPU cores)",
        "",
        "| stage | seconds |",
        "|---|---|",
        *(f"| {stage} | {sec:.1f} |" for stage, sec in results["stage_seconds"].items()),
        f"| **total** | **{results['wall_seconds']:.1f}** |",
        "",
    ]
    return "\n".join(lines)
