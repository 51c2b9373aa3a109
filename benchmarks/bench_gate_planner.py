"""The planner dog in a fenced paddock beside its old rule and the Strömbom heuristic, same seeds.

Rows: ``planner`` (the default demonstrator, with the waypoints through the gaps),
``planner-direct`` (the same dog with the waypoints switched off, i.e. the planner as it was
before them: it drives straight for the target), ``strombom``, and with ``--dogs D`` (D > 1)
the team heuristic ``multi`` with D dogs. For each: success rate and steps (mean ± std, max)
over ``--episodes`` episodes from ``--seed``; the validation seeds were 3000 onwards, the test
seeds are 5000-5049.

    python benchmarks/bench_gate_planner.py [--episodes 50] [--seed 5000] [--n-sheep 10] [--preset gate] [--dogs 2] [--json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from shepherd_phys.batch_rollout import rollout_episodes
from shepherd_phys.config import ShepherdConfig, make_config
from shepherd_phys.planner import PlannerShepherd
from shepherd_phys.policies import Policy, StrombomShepherd
from shepherd_phys.rollout import summarise
from shepherd_phys.team import MultiShepherd


def direct_planner(config: ShepherdConfig) -> PlannerShepherd:
    """The planner without its waypoints: the rule before them, bit for bit."""
    policy = PlannerShepherd(config)
    policy.fences = None
    return policy


def measure(config: ShepherdConfig, policy: Policy, episodes: int, seed: int) -> dict[str, float | int]:
    results = rollout_episodes(config, policy, episodes, seed, progress=False)
    steps = np.array([e.steps for e in results])
    return {**summarise(results), "max_steps": int(steps.max())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=5000)
    parser.add_argument("--n-sheep", type=int, default=10)
    parser.add_argument("--preset", default="gate")
    parser.add_argument("--dogs", type=int, default=1, help="also run the team heuristic with this many dogs (> 1)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args()
    config = make_config(args.preset, n_sheep=args.n_sheep)
    policies = {
        "planner": PlannerShepherd(config),
        "planner-direct": direct_planner(config),
        "strombom": StrombomShepherd(config),
    }
    rows = {name: measure(config, policy, args.episodes, args.seed) for name, policy in policies.items()}
    if args.dogs > 1:
        team = config.replace(n_dogs=args.dogs)
        rows[f"multi-{args.dogs}"] = measure(team, MultiShepherd(team), args.episodes, args.seed)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    last = args.seed + args.episodes - 1
    print(f"{args.preset} task, N = {args.n_sheep}, {args.episodes} episodes, seeds {args.seed}-{last}")
    print(f"{'policy':15s} {'success':>8s} {'steps':>15s} {'max':>5s}")
    for name, r in rows.items():
        print(f"{name:15s} {r['success_rate']:8.0%} {r['mean_steps']:7.1f} ± {r['std_steps']:5.1f} {r['max_steps']:5d}")


if __name__ == "__main__":
    main()
