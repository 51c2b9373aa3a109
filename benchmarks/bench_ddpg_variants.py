"""DDPG variants on the env's own reward: success and steps on validation episodes, per training seed.

Each ``--seeds`` value trains ``DDPGConfig(**PLAIN_DDPG, **VARIANTS[name], seed=s)`` (overrides of
the plain DDPG of sessions 1-5; ``default`` is today's ``DDPGConfig()``) through the registry for
``--steps`` env steps on one torch thread, then evaluates its deterministic policy with
``agents.evaluation.metrics.evaluate`` on the VALIDATION episodes ``--eval-seed`` ..
(3000..3049 by default; seeds 5000+ are the held-out test episodes of the final table and are
refused here). Per seed it prints success, mean steps (failed episodes count with the steps
they ran), train seconds and env steps per second of ``learn``; over seeds, the IQM of the
per-seed mean steps (``rliable.metrics.aggregate_iqm``: the 25 % trimmed mean, i.e. the middle
3 of 5 seeds) and the mean success. ``--out`` writes everything as JSON.

    OMP_NUM_THREADS=1 python benchmarks/bench_ddpg_variants.py --variant td3 \
        [--steps 100000] [--seeds 0 1 2 3 4] [--out renders/ddpg_variants/td3.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from rliable.metrics import aggregate_iqm

from agents.evaluation.metrics import DEFAULT_TEST_SEED, evaluate
from agents.registry import algorithm
from agents.rl.ddpg import PLAIN_DDPG, DDPGConfig
from shepherd_phys.config import make_config

TD3 = {"twin_critics": True, "target_noise_std": 0.2, "target_noise_clip": 0.5, "policy_delay": 2}
VARIANTS: dict[str, dict[str, Any]] = {
    "baseline": {},
    "default": {field: getattr(DDPGConfig(), field) for field in PLAIN_DDPG},
    "vec8": {"n_envs": 8},
    "td3": TD3,
    "nstep3": {"n_step": 3},
    "wide64": {"hidden": (64, 64)},
    "wide256": {"hidden": (256, 256)},
    "vec8_td3": {"n_envs": 8, **TD3},
    "vec8_nstep3": {"n_envs": 8, "n_step": 3},
    "vec8_td3_nstep3": {"n_envs": 8, "n_step": 3, **TD3},
    "vec8_td3_wide64": {"n_envs": 8, "hidden": (64, 64), **TD3},
    "vec8_td3_gamma995": {"n_envs": 8, "gamma": 0.995, **TD3},
    "vec8_td3_nstep3_wide64": {"n_envs": 8, "n_step": 3, "hidden": (64, 64), **TD3},
}
"""Named ``DDPGConfig`` overrides (the seed comes from ``--seeds``)."""


def run_seed(overrides: dict[str, Any], seed: int, steps: int, episodes: int, eval_seed: int) -> dict[str, Any]:
    """Train one agent and evaluate its policy: the per-seed row of the results."""
    env_config = make_config()
    cfg = DDPGConfig(**{**PLAIN_DDPG, **overrides, "seed": seed})
    with tempfile.TemporaryDirectory() as tmp:  # checkpoints as `train ddpg` does
        trained = algorithm("ddpg").train(cfg, env_config, f"{tmp}/ddpg", steps=steps)
        policy = trained.policy()
    agent, train_seconds = trained.native, trained.seconds
    result = evaluate(policy, env_config, episodes=episodes, seed=eval_seed, progress=False)
    return {
        "seed": seed,
        "success_rate": result.success_rate,
        "mean_steps": float(result.steps.mean()),
        "train_seconds": train_seconds,
        "steps_per_second": steps / train_seconds,
        "train_episodes": agent.episodes,
        "updates": agent.updates,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", required=True, choices=sorted(VARIANTS))
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, default=3000)
    parser.add_argument("--out", type=Path, default=None, help="JSON results file (under renders/)")
    args = parser.parse_args(argv)
    if args.eval_seed + args.eval_episodes > DEFAULT_TEST_SEED:
        parser.error(f"validation episodes must stay below the test seeds {DEFAULT_TEST_SEED}+")

    overrides = VARIANTS[args.variant]
    rows = []
    for seed in args.seeds:
        row = run_seed(overrides, seed, args.steps, args.eval_episodes, args.eval_seed)
        rows.append(row)
        print(
            f"{args.variant} seed {seed}: success {100 * row['success_rate']:.0f} %  steps {row['mean_steps']:.1f}  "
            f"train {row['train_seconds']:.0f} s  {row['steps_per_second']:.0f} steps/s",
            flush=True,
        )
    mean_steps = np.array([row["mean_steps"] for row in rows])
    summary = {
        "variant": args.variant,
        "overrides": {k: list(v) if isinstance(v, tuple) else v for k, v in overrides.items()},
        "steps": args.steps,
        "eval_seed": args.eval_seed,
        "eval_episodes": args.eval_episodes,
        "iqm_mean_steps": float(aggregate_iqm(mean_steps)),
        "mean_success_rate": float(np.mean([row["success_rate"] for row in rows])),
        "command": " ".join(sys.argv),
        "seeds": rows,
    }
    print(
        f"{args.variant}: IQM steps {summary['iqm_mean_steps']:.1f}  "
        f"mean success {100 * summary['mean_success_rate']:.0f} %  over seeds {args.seeds}"
    )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
