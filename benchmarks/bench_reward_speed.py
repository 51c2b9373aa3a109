"""What the env's reward pays for: discounted return against episode length, planner vs DDPG.

Algorithm 2 pays +0.1 for every step the GCM gets closer to the target, -0.1 for every other step,
and +10 on arrival. An episode of T steps that gets closer at every step returns

    G(T) = 0.1 (1 - gamma^T) / (1 - gamma) + 10 gamma^(T - 1),

which at the paper's gamma = 0.99 is 10 + 0.1 gamma^(T - 1): the progress reward of the steps a
slower episode adds is worth what arriving sooner would have paid, to within 0.1 gamma^(T - 1)
(``closed_form`` prints G at a few T). What separates policies is the steps that do not get
closer, early ones most. This script measures it: the planner and DDPG (``DDPGConfig()``, trained
through the registry as ``train ddpg --seed s`` does, one torch thread) on the VALIDATION episodes
``--eval-seed`` .. (3000..3049; the test seeds 5000+ are refused): mean steps, success, the
discounted return at ``DDPGConfig().gamma``, the steps that did not get closer, and each DDPG
seed's return minus the planner's on the same episodes (mean and its standard error).

    OMP_NUM_THREADS=1 python benchmarks/bench_reward_speed.py [--seeds 0 1 2 3 4] [--steps 100000] \
        [--out renders/reward_speed.json]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from rliable.metrics import aggregate_iqm

from agents.evaluation.metrics import DEFAULT_TEST_SEED, evaluate
from agents.registry import algorithm
from agents.rl.ddpg import DDPGConfig
from shepherd_phys.builtin import builtin_policy
from shepherd_phys.config import make_config
from shepherd_phys.env import PROGRESS_REWARD, SUCCESS_REWARD
from shepherd_phys.fileio import write_json_atomic


def closed_form(steps: int, gamma: float) -> float:
    """G(T): the discounted return of a successful episode of ``steps`` steps that gets closer at every step."""
    return PROGRESS_REWARD * (1 - gamma**steps) / (1 - gamma) + SUCCESS_REWARD * gamma ** (steps - 1)


def episode_figures(policy: Any, env_config: Any, episodes: int, seed: int, gamma: float) -> dict[str, Any]:
    """Per-episode steps, success, discounted return and steps that did not get closer."""
    result = evaluate(policy, env_config, episodes, seed, progress=False)
    return {
        "steps": result.steps.tolist(),
        "success": result.successes.tolist(),
        "returns": [float(gamma ** np.arange(len(e.rewards)) @ e.rewards) for e in result.episodes],
        "not_closer": [int(np.sum(e.rewards < 0)) for e in result.episodes],
    }


def summary(name: str, figures: dict[str, Any], baseline: dict[str, Any] | None) -> str:
    """One Markdown row."""
    row = (
        f"| {name} | {np.mean(figures['steps']):.1f} | {np.mean(figures['success']):.0%} | "
        f"{np.mean(figures['returns']):.4f} | {np.mean(figures['not_closer']):.2f} |"
    )
    if baseline is None:
        return row + " — |"
    diff = np.subtract(figures["returns"], baseline["returns"])
    return row + f" {diff.mean():+.4f} ± {diff.std(ddof=1) / np.sqrt(len(diff)):.4f} |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--steps", type=int, default=100_000, help="DDPG env steps per seed")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, default=3000)
    parser.add_argument("--out", type=Path, default=None, help="JSON results file (under renders/)")
    args = parser.parse_args()
    if args.eval_seed + args.eval_episodes > DEFAULT_TEST_SEED:
        parser.error(f"validation episodes must stay below the test seeds {DEFAULT_TEST_SEED}+")
    if args.eval_episodes < 2 or args.steps < 1:
        parser.error("--eval-episodes must be at least 2 (for a standard error) and --steps at least 1")
    env_config, gamma = make_config(), DDPGConfig().gamma
    print(f"G(T) at gamma = {gamma}: " + ", ".join(f"T={t}: {closed_form(t, gamma):.4f}" for t in (200, 225, 250)))
    planner = episode_figures(
        builtin_policy("planner", env_config), env_config, args.eval_episodes, args.eval_seed, gamma
    )
    report: dict[str, Any] = {"args": {k: str(v) for k, v in vars(args).items()}, "gamma": gamma, "planner": planner}
    lines = [
        "| policy | steps | success | discounted return | steps not closer | return − planner's (± s.e.) |",
        "|---|---|---|---|---|---|",
        summary("planner", planner, None),
    ]
    for seed in args.seeds:
        with tempfile.TemporaryDirectory() as tmp:
            trained = algorithm("ddpg").train(DDPGConfig().with_seed(seed), env_config, f"{tmp}/ddpg", steps=args.steps)
            figures = episode_figures(trained.policy(), env_config, args.eval_episodes, args.eval_seed, gamma)
        report[f"ddpg_seed{seed}"] = figures
        lines.append(summary(f"DDPG seed {seed}", figures, planner))
        print(lines[-1], flush=True)
        if args.out is not None:
            write_json_atomic(args.out, report)
    ddpg = [report[f"ddpg_seed{s}"] for s in args.seeds]
    iqm = aggregate_iqm(np.array([np.mean(f["steps"]) for f in ddpg]))
    higher = sum(np.mean(f["returns"]) > np.mean(planner["returns"]) for f in ddpg)
    print("\n" + "\n".join(lines))
    print(f"\nDDPG IQM steps {iqm:.1f}; {higher} of {len(ddpg)} seeds earn a higher discounted return than the planner")


if __name__ == "__main__":
    main()
