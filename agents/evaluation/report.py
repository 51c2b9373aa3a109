"""``report.md`` from the numbers of a reproduce run (the same dict that goes to ``results.json``).

The report is a pure function of the results, so it can be regenerated or tested without
training anything. Paper figures are the seed paper's Table III (Human demonstrator, 20 episodes;
DNN and Hybrid AL-IRL, 50 test episodes each). Ours is a distribution over training seeds: every
learned row's targets are judged on the IQM over seeds (``agents.evaluation.seed_stats``), with its
95 % confidence interval beside it, never on one draw.
"""

from __future__ import annotations

from typing import Any

from agents.evaluation.metrics import TABLE_HEADER, format_row
from agents.evaluation.seed_stats import format_interval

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
    "bc_library_steps": 290.0,
    "ddpg_steps": 230.0,
    "hybrid_steps_ratio": 0.97,
    "hybrid_improvement_over_bc": 0.75,
    "hybrid_faster_than_bc_share": 0.8,
    "pure_steps_ratio": 1.05,
    "t_fall": 5.0,
    "t_iterations": 5,
    "herd_share": 0.9,
    "floor": 5.0,
    "floor_ratio": 1.5,
    "minutes_per_seed": 8.0,
}
"""The bar a reproduce run in the open paddock is held to (issues 8, 17 and 18), judged over training seeds."""
GATE_TARGETS = {"demonstrator_success": 0.95, "hybrid_success": 0.95, "ddpg_success": 0.90, "learned_success": 0.95}
"""The bar behind the ``gate`` fence (issue 19): success rates, the hybrid's IQM also at most the demonstrator's steps;
``learned_success`` for a learned row outside the issue's list (DAgger)."""

EXACT_NOTE = (
    "Exact rows (the demonstrator and the Strömbom heuristic) are simulator replays: bit for bit the same on "
    "every machine (tested). Learned rows are bit for bit the same on one machine, but only statistically "
    "across CPU types: BLAS kernels round differently on different CPUs, and training amplifies the last "
    "bit into a different policy. Hence every learned row is trained on several seeds and reported as a "
    "distribution (IQM and mean over seeds, each with a 95 % stratified bootstrap confidence interval, from rliable)."
)


def _rows(results: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {row["key"]: row for row in results["rows"]}


def _iqm(row: dict[str, Any], metric: str = "mean_steps", digits: int = 1, percent: bool = False) -> str:
    return f"IQM {format_interval(row['stats'][metric]['iqm'], digits, percent)}"


def _every_seed_succeeds(row: dict[str, Any]) -> bool:
    return all(v == 1.0 for v in row["stats"]["success_rate"]["per_seed"])


def _successes(row: dict[str, Any]) -> str:
    per = row["stats"]["success_rate"]["per_seed"]
    return f"100 % success in {sum(v == 1.0 for v in per)} of {len(per)} seeds"


def _t_checks(name: str, row: dict[str, Any]) -> list[tuple[str, bool, str]]:
    """Fig. 3 in every seed: t falls, later iterations herd, t ends near the noise floor."""
    tg = TARGETS
    runs = row["runs"]
    n = tg["t_iterations"]
    falls = [
        min(run["training"]["t"][1 : n + 1], default=run["training"]["t"][0]) <= run["training"]["t"][0] / tg["t_fall"]
        for run in runs
    ]
    herds = []
    for run in runs:
        later = [h["success_rate"] >= tg["herd_share"] for h in run["training"]["history"][2:]]
        herds.append(bool(later) and sum(later) >= len(later) / 2)
    checks = [
        (
            f"Fig. 3 ({name}): t falls ≥ {tg['t_fall']:g}-fold from t₀ within {n} iterations, in every seed",
            all(falls),
            f"{sum(falls)} of {len(runs)} seeds; t₀ → min: "
            + ", ".join(
                f"{run['training']['t'][0]:.1f} → {min(run['training']['t'][1:], default=run['training']['t'][0]):.1f}"
                for run in runs
            ),
        ),
        (
            f"{name}: later iterations (2, 3, ...) herd (≥ {100 * tg['herd_share']:.0f} % Monte-Carlo success) "
            "in at least half of them, in most seeds",
            sum(herds) > len(runs) / 2,
            f"{sum(herds)} of {len(runs)} seeds",
        ),
    ]
    floors = [run["noise_floor"]["expert_vs_mc"] for run in runs if run.get("noise_floor")]
    if floors:
        ends = [run["training"]["t"][-1] <= tg["floor_ratio"] * run["noise_floor"]["expert_vs_mc"] for run in runs]
        checks.append(
            (
                f"Fig. 3 ({name}): t ends within {tg['floor_ratio']:g} × that seed's noise floor, in every seed",
                all(ends),
                f"{sum(ends)} of {len(runs)} seeds; t_end / floor "
                + ", ".join(
                    f"{run['training']['t'][-1]:.2f} / {run['noise_floor']['expert_vs_mc']:.2f}" for run in runs
                ),
            )
        )
    return checks


def _steps_check(name: str, row: dict[str, Any], bound: float, bound_text: str | None = None) -> tuple[str, bool, str]:
    """100 % success in every seed and IQM steps ≤ ``bound`` (named ``bound_text``, default the number)."""
    return (
        f"{name}: 100 % success in every seed, IQM steps ≤ {bound_text or f'{bound:g}'}",
        _every_seed_succeeds(row) and row["stats"]["mean_steps"]["iqm"][0] <= bound,
        f"{_successes(row)}, {_iqm(row)}",
    )


def _steps_ratio_check(name: str, row: dict[str, Any], ratio: float, demo_steps: float) -> tuple[str, bool, str]:
    """100 % success in every seed and IQM steps within ``ratio`` × the demonstrator's."""
    bound = ratio * demo_steps
    return _steps_check(name, row, bound, f"{ratio:.2f} × the demonstrator's ({bound:.1f})")


def _success_check(name: str, row: dict[str, Any], bound: float) -> tuple[str, bool, str]:
    """IQM success over seeds ≥ ``bound``."""
    return (
        f"{name}: IQM success ≥ {100 * bound:.0f} %",
        row["stats"]["success_rate"]["iqm"][0] >= bound,
        _iqm(row, "success_rate", 0, percent=True),
    )


HYBRID_ROWS = (("al-irl", "hybrid AL-IRL", "hybrid"), ("al-irl-es", "hybrid AL-IRL, ES step", "hybrid, ES"))
"""The hybrid rows the targets judge: key, name in the claims, name in Fig. 3's claims."""


def gate_checks(rows: dict[str, dict[str, Any]]) -> list[tuple[str, bool, str]]:
    """The targets behind the ``gate`` fence (``GATE_TARGETS``)."""
    tg = GATE_TARGETS
    test = rows["demonstrator"]["runs"][0]["test"]
    checks = [
        (
            f"demonstrator: success ≥ {100 * tg['demonstrator_success']:.0f} %",
            test["success_rate"] >= tg["demonstrator_success"],
            f"{100 * test['success_rate']:.0f} %, {test['mean_steps']:.1f} ± {test['std_steps']:.1f} steps",
        )
    ]
    if "ddpg" in rows:
        checks.append(_success_check("DDPG (env reward)", rows["ddpg"], tg["ddpg_success"]))
    if "dagger" in rows:  # not one of the rows: a learned shepherd behind the fence all the same
        checks.append(_success_check("DAgger", rows["dagger"], tg["learned_success"]))
    for key, name, _ in HYBRID_ROWS:
        if key in rows:
            row, demo_steps = rows[key], test["mean_steps"]
            checks.append(_success_check(name, row, tg["hybrid_success"]))
            checks.append(
                (
                    f"{name}: IQM steps ≤ the demonstrator's ({demo_steps:.1f})",
                    row["stats"]["mean_steps"]["iqm"][0] <= demo_steps,
                    _iqm(row),
                )
            )
    return checks


def _hybrid_checks(
    key: str, name: str, short: str, rows: dict[str, dict[str, Any]], improvement: dict[str, Any], demo_steps: float
) -> list[tuple[str, bool, str]]:
    """The hybrid's targets for row ``key`` (``name`` in the claims, ``short`` in Fig. 3's): steps
    against the demonstrator, improvement over its BC start, t."""
    tg, row = TARGETS, rows[key]
    checks = [_steps_ratio_check(name, row, tg["hybrid_steps_ratio"], demo_steps)]
    poi = improvement.get(f"{key} over bc")
    if poi is not None:
        checks.append(
            (
                f"{name}: probability of improvement over BC (the paper's DNN, its start) ≥ "
                f"{tg['hybrid_improvement_over_bc']:g}",
                poi[0] >= tg["hybrid_improvement_over_bc"],
                format_interval(poi, 2),
            )
        )
    if "bc" in rows:
        bc = {run["seed"]: run["test"]["mean_steps"] for run in rows["bc"]["runs"]}
        faster = [run["test"]["mean_steps"] < bc[run["seed"]] for run in row["runs"] if run["seed"] in bc]
        checks.append(
            (
                f"{name}: the returned policy is faster than that seed's BC start in ≥ "
                f"{100 * tg['hybrid_faster_than_bc_share']:.0f} % of seeds",
                bool(faster) and sum(faster) >= tg["hybrid_faster_than_bc_share"] * len(faster),
                f"{sum(faster)} of {len(faster)} seeds",
            )
        )
    return checks + _t_checks(short, row)


def bar_checks(results: dict[str, Any]) -> list[tuple[str, bool, str]]:
    """Each target of the bar: (claim, met, measured), judged on the distribution over training seeds;
    behind the ``gate`` fence, ``gate_checks`` and the time budget."""
    rows = _rows(results)
    demo = rows.get("demonstrator")
    if demo is None:
        return []
    if results["env_config"].get("preset") == "gate":
        return gate_checks(rows) + [_time_check(results)]
    tg = TARGETS
    demo_steps = demo["stats"]["mean_steps"]["mean"][0]
    test = demo["runs"][0]["test"]
    checks = [
        (
            f"demonstrator: 100 % success, mean steps ≤ {tg['demonstrator_steps']:g}, std ≤ {tg['demonstrator_std']:g}",
            test["success_rate"] == 1.0
            and test["mean_steps"] <= tg["demonstrator_steps"]
            and test["std_steps"] <= tg["demonstrator_std"],
            f"{100 * test['success_rate']:.0f} %, {test['mean_steps']:.1f} ± {test['std_steps']:.1f} steps",
        )
    ]
    if "bc-library" in rows:
        checks.append(_steps_check("library BC", rows["bc-library"], tg["bc_library_steps"]))
    if "ddpg" in rows:
        checks.append(_steps_check("DDPG (env reward)", rows["ddpg"], tg["ddpg_steps"]))
    for key, name, short in HYBRID_ROWS:
        if key in rows:
            checks += _hybrid_checks(key, name, short, rows, results["improvement"], demo_steps)
    if "al-irl-pure" in rows:
        row = rows["al-irl-pure"]
        checks.append(_steps_ratio_check("pure AL-IRL", row, tg["pure_steps_ratio"], demo_steps))
        checks += _t_checks("pure", row)
    floors = [
        run["noise_floor"]["expert_vs_mc"] for run in rows.get("al-irl", {"runs": []})["runs"] if run.get("noise_floor")
    ]
    if floors:
        median = sorted(floors)[len(floors) // 2]
        checks.append((f"noise floor ≤ {tg['floor']:g} (median over seeds)", median <= tg["floor"], f"{median:.2f}"))
    return [*checks, _time_check(results)]


def _time_check(results: dict[str, Any]) -> tuple[str, bool, str]:
    """The run within ``TARGETS["minutes_per_seed"]`` per training seed (not judged on a resumed run)."""
    tg = TARGETS
    seeds = len(results["training_seeds"])
    limit = 60 * tg["minutes_per_seed"] * seeds
    resumed = results.get("resumed_tasks", 0)
    return (
        f"reproduce within {tg['minutes_per_seed']:g} minutes per training seed ({limit / 60:g} min for {seeds})",
        results["wall_seconds"] <= limit and resumed == 0,
        f"{results['wall_seconds'] / 60:.1f} min on {results.get('workers')} worker(s)"
        + (f", not judged: {resumed} tasks were finished by an earlier call" if resumed else ""),
    )


def _table(rows: list[tuple[str, dict[str, Any]]]) -> str:
    return "\n".join([TABLE_HEADER, *(format_row(label, s) for label, s in rows)])


def _seed_table(results: dict[str, Any]) -> list[str]:
    """Table III over seeds: exact rows as mean ± std over episodes; learned rows as IQM and mean over
    seeds of each seed's mean over its test episodes, each with its 95 % CI."""
    lines = [
        "| setup | seeds | success | steps: IQM [95 % CI] | steps: mean [95 % CI] | reward per action: IQM [95 % CI] |",
        "|---|---|---|---|---|---|",
    ]
    for row in results["rows"]:
        st = row["stats"]
        if row["exact"]:
            test = row["runs"][0]["test"]
            lines.append(
                f"| {row['label']} | exact | {100 * test['success_rate']:.0f} % | {test['mean_steps']:.1f} ± "
                f"{test['std_steps']:.1f} (over episodes) | | {test['reward_per_action']:.3f} ± "
                f"{test['std_reward_per_action']:.3f} |"
            )
            continue
        lines.append(
            f"| {row['label']} | {len(row['seeds'])} | {format_interval(st['success_rate']['iqm'], 0, percent=True)} "
            f"| {format_interval(st['mean_steps']['iqm'])} | {format_interval(st['mean_steps']['mean'])} "
            f"| {format_interval(st['reward_per_action']['iqm'], 3)} |"
        )
    return lines


def _per_seed_table(results: dict[str, Any]) -> list[str]:
    """Each learned row's test steps and success per training seed."""
    seeds = results["training_seeds"]
    lines = ["| setup | " + " | ".join(f"seed {s}" for s in seeds) + " |", "|---|" + "---|" * len(seeds)]
    for row in results["rows"]:
        if row["exact"]:
            continue
        cells = {
            run["seed"]: f"{run['test']['mean_steps']:.1f} ({100 * run['test']['success_rate']:.0f} %)"
            for run in row["runs"]
        }
        lines.append(f"| {row['label']} | " + " | ".join(cells.get(s, "–") for s in seeds) + " |")
    return lines


def _iterations(training: dict[str, Any]) -> list[str]:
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
            f"| {i}{' (random π₀)' if i == 0 else ''}{' ← returned' if i == training['chosen'] else ''} | {t:.3f} "
            f"| {h['distance']:.3f} | {100 * h['success_rate']:.0f} % | {h['mean_steps']:.1f} | {saturation(h)} "
            f"| {rewards(h)} |"
            for i, (t, h) in enumerate(zip(training["t"], training["history"]))
        ),
    ]


def _al_irl_seeds(row: dict[str, Any]) -> list[str]:
    """One line per training seed of an AL-IRL row: t, the returned iteration, its test figures, the floor."""
    lines = [
        "| seed | t per iteration | returned | Monte-Carlo steps of the returned | test steps | noise floor |",
        "|---|---|---|---|---|---|",
    ]
    for run in row["runs"]:
        tr = run["training"]
        floor = f"{run['noise_floor']['expert_vs_mc']:.2f}" if run.get("noise_floor") else "–"
        lines.append(
            f"| {run['seed']} | {' → '.join(f'{t:.1f}' for t in tr['t'])} | {tr['chosen']} "
            f"| {tr['history'][tr['chosen']]['mean_steps']:.1f} | {run['test']['mean_steps']:.1f} | {floor} |"
        )
    return lines


def render_report(results: dict[str, Any]) -> str:
    """The Markdown report of a reproduce run."""
    test, demos = results["test"], results["demonstrations"]
    env = results["env_config"]
    figures = results["figures"]
    rows = _rows(results)
    seeds = f"{test['first_seed']}..{test['first_seed'] + test['episodes'] - 1}"
    training_seeds = results["training_seeds"]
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
        f"Test: {test['episodes']} episodes per (setup, training seed) on seeds {seeds}, never used for training or "
        f"selection (demonstrations from {demos['first_seed']}, AL-IRL's Monte-Carlo seeds from 20000). "
        f"Training seeds: {training_seeds[0]}..{training_seeds[-1]} ({len(training_seeds)}).",
        "",
        EXACT_NOTE,
        "",
        "## Table III",
        "",
        "**Paper** (human: its 20 demonstration episodes; DNN and AL-IRL: 50 test episodes; one training run):",
        "",
        _table([(row["label"], row) for row in PAPER_TABLE_III]),
        "",
        f"**Ours** over {len(training_seeds)} training seeds: each seed's score is its mean over the "
        f"{test['episodes']} test episodes; IQM = interquartile mean over seeds; failed episodes count with the steps "
        "they ran:",
        "",
        *_seed_table(results),
        "",
        "Per training seed (test steps, success):",
        "",
        *_per_seed_table(results),
        "",
    ]
    if results["improvement"]:
        lines += [
            "Probability of improvement P(X faster than Y): the chance that a training run of X takes fewer test "
            "steps than one of Y (Mann-Whitney, ties half; 95 % bootstrap CI; a deterministic row counts as one run):",
            "",
            *(f"- {pair}: {format_interval(p, 2)}" for pair, p in results["improvement"].items()),
            "",
        ]
    checks = bar_checks(results)
    lines += [
        "Targets:",
        "",
        *(f"- {'✅' if met else '❌'} {claim}: {measured}" for claim, met, measured in checks),
        "",
    ]
    lines += ["## Training (training seed 0)", ""]
    for row in results["rows"]:
        if not row["exact"]:
            lines.append(f"- {row['label']}: {row['runs'][0]['training']['text']}")
    lines.append("")
    for key in ("al-irl", "al-irl-es", "al-irl-pure"):
        if key in rows:
            lines += [f"{rows[key]['label']}, every training seed:", "", *_al_irl_seeds(rows[key]), ""]
            lines += [f"{rows[key]['label']}, training seed 0:", "", *_iterations(rows[key]["runs"][0]["training"]), ""]
    lines += [
        "In the iteration tables, w·μ(π_i) and w·μ_E apply each iteration's reward w = θ/‖θ‖ (the RL "
        "step's objective) to its policy and to the demonstrations: a policy that fails the task yet "
        "earns more than the demonstrations has found states where the learned reward pays for "
        "something other than herding. The noise floor is ‖μ_E − μ(demonstrator)‖ with μ(demonstrator) "
        "estimated exactly as AL-IRL estimates μ(π_i): a policy that behaves like the demonstrator is that far from μ_E.",
        "",
        "## Figures",
        "",
        *(
            f"{caption}: ![{caption}]({figures[name]})\n"
            for name, caption in (
                ("performance_profile", "Performance profiles over training seeds"),
                ("bc_loss", "Fig. 2, BC training loss (training seed 0)"),
                ("t_curve", "Fig. 3, t per AL-IRL iteration over seeds (hybrid)"),
                ("t_curve_pure", "Fig. 3, t per AL-IRL iteration over seeds (pure)"),
                ("reward_maps_al-irl", "The learned reward R(s) = w·φ(s) per iteration (hybrid, seed 0)"),
                ("reward_maps_al-irl-pure", "The learned reward R(s) = w·φ(s) per iteration (pure, seed 0)"),
                (
                    "trajectories",
                    f"Fig. 4, dog and GCM trajectories on test seed {test['first_seed']} (training seed 0)",
                ),
            )
            if name in figures
        ),
        "## Videos (first test episode of each setup, training seed 0)",
        "",
        *(f"- {row['label']}: [{row['video']}]({row['video']})" for row in results["rows"] if row.get("video")),
        "",
        "## Checkpoints (each loads with `shepherd-phys evaluate --policy KIND:DIR`)",
        "",
        *(
            f"- {row['label']}: " + ", ".join(f"`{row['kind']}:{run['checkpoint']}`" for run in row["runs"])
            for row in results["rows"]
            if not row["exact"]
        ),
        "",
        f"## Wall time: {results['wall_seconds']:.1f} s on {results.get('workers')} Ray worker(s)",
        "",
        "| task | seconds |",
        "|---|---|",
        *(f"| {task} | {sec:.1f} |" for task, sec in results["task_seconds"].items()),
        "",
    ]
    return "\n".join(lines)
