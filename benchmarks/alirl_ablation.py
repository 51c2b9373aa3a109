"""Train AL-IRL variants on one demonstration file and test each on the held-out seeds.

Each ``--variant`` is a named set of ``ALIRLConfig`` overrides (below): the hybrid default, the
hybrid with one of its additions switched off, and the paper's pure variant. Every run trains
with its Monte-Carlo seeds (20000..), then is tested on ``--test-episodes`` episodes from seed
5000 (never used for any choice inside AL-IRL); the demonstrator (``--demonstrator``) is tested on
the same seeds. Prints one JSON line per variant and a Markdown table with each row's steps and
reward per action as ratios to the demonstrator's.

    python benchmarks/alirl_ablation.py --demos /tmp/al_demos.npz --variant hybrid no-bc-init [--out /tmp/ablation]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

from agents.data.demonstrations import Demonstrations
from agents.evaluation.metrics import evaluate
from agents.irl.al_irl import ALIRLConfig
from agents.policies import load_policy
from agents.registry import algorithm

VARIANTS = {
    "hybrid": {},
    "no-bc-init": {"bc_init": False},
    "no-warm-start": {"warm_start": False},
    "no-snapshot-selection": {"snapshot_every": 0},
    "no-critic-warmup": {"critic_warmup_steps": 0},
    "no-restart-from-best": {"restart_from_best": False},
}
PURE_VARIANTS = {
    "pure": {},  # ALIRLConfig.pure()
    "pure-no-goal-feature": {"goal_feature": False},
    "pure-last-actor": {"snapshot_every": 0},
}
"""The paper's variant, and with one of its choices (NOTES.md, "Pure AL-IRL, session 3") undone."""


def config(variant: str, extra: dict) -> ALIRLConfig:
    if variant in PURE_VARIANTS:
        return ALIRLConfig.pure(**{**PURE_VARIANTS[variant], **extra})
    return dataclasses.replace(ALIRLConfig(), **{**VARIANTS[variant], **extra})


def _test(spec: str, env_config, args: argparse.Namespace) -> dict:
    summary = evaluate(
        load_policy(spec, env_config), env_config, args.test_episodes, args.test_seed, progress=False
    ).summary()
    summary.pop("per_episode")
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", required=True)
    parser.add_argument("--variant", nargs="+", choices=sorted({**VARIANTS, **PURE_VARIANTS}), default=["hybrid"])
    parser.add_argument("--out", default="/tmp/alirl_ablation")
    parser.add_argument("--demonstrator", default="strombom", help="policy spec tested as the reference row")
    parser.add_argument("--test-episodes", type=int, default=50)
    parser.add_argument("--test-seed", type=int, default=5000)
    parser.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="FIELD=JSON",
        help="ALIRLConfig overrides applied to every variant, e.g. normalised_features=true",
    )
    args = parser.parse_args()
    extra = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    demos = Demonstrations.load(args.demos)
    env_config = demos.env_config()
    ref = _test(args.demonstrator, env_config, args)
    rows = [
        (
            f"| demonstrator ({args.demonstrator}) | {ref['mean_steps']:.1f} | 1.00 | "
            f"{ref['reward_per_action']:.3f} | 1.00 | {100 * ref['success_rate']:.0f} % | | |"
        )
    ]
    for variant in args.variant:
        out = Path(args.out) / variant
        t0 = time.perf_counter()
        result = algorithm("al-irl").train(config(variant, extra), demos, out).native
        train_s = time.perf_counter() - t0
        test = _test(f"al-irl:{out}", env_config, args)
        line = {
            "variant": variant,
            "set": extra,
            "train_seconds": round(train_s, 1),
            "t": [round(v, 3) for v in result.t],
            "chosen": result.chosen,
            "test": test,
            "demonstrator": ref,
        }
        print(json.dumps(line), flush=True)
        rows.append(
            f"| {variant} | {test['mean_steps']:.1f} | {test['mean_steps'] / ref['mean_steps']:.2f} | "
            f"{test['reward_per_action']:.3f} | {test['reward_per_action'] / ref['reward_per_action']:.2f} | "
            f"{100 * test['success_rate']:.0f} % | {' → '.join(f'{v:.1f}' for v in result.t)} | {train_s:.0f} |"
        )
    print("| setup | steps | × demonstrator | reward/action | × demonstrator | success | t | train s |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
