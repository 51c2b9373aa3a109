"""Evaluation in the batched env against the single env, in one run on one core.

    python benchmarks/bench_eval.py [--episodes 50] [--num-envs 64] [--clock cpu|wall] [--json]

Trains a small BC actor on Strömbom demonstrations (``--demos`` episodes, ``--epochs``
epochs), then runs the same test episodes (seeds 5000, ...) of that actor, of the Strömbom
heuristic and of the planner (the demonstrator: demonstrations and its noise floor), once
one after another on a single env (``rollout.run_episodes``, what ``evaluate``, the
Monte-Carlo feature expectations and the demonstrations ran before) and once in the batched
env (``batch_rollout.run_batched_episodes``, what they run now); checks that the episodes
are identical and prints the time of each and the speed-up. The script pins itself to one
core and one thread; ``--clock cpu`` (the default) times this process's CPU time.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import tempfile
import time
from collections.abc import Callable

import numpy as np

from agents.bc import BCConfig
from agents.data.demonstrations import record_demonstrations
from agents.evaluation.metrics import DEFAULT_TEST_SEED
from agents.registry import algorithm
from shepherd_phys.batch_rollout import run_batched_episodes
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.planner import PlannerShepherd
from shepherd_phys.policies import StrombomShepherd
from shepherd_phys.rollout import Episode, run_episodes

CLOCKS: dict[str, Callable[[], float]] = {"cpu": time.process_time, "wall": time.perf_counter}


def same(a: list[Episode], b: list[Episode]) -> bool:
    """Whether two lists of episodes are identical, array by array."""
    names = ("observations", "actions", "rewards", "dog_positions", "gcm_positions")
    return len(a) == len(b) and all(
        all(np.array_equal(getattr(x, k), getattr(y, k)) for k in names)
        and (x.seed, x.terminated, x.truncated, x.contacts) == (y.seed, y.terminated, y.truncated, y.contacts)
        for x, y in zip(a, b)
    )


def compare(name: str, make_policy: Callable[[], object], config, episodes: int, num_envs: int, clock) -> dict:
    env = ShepherdEnv(config)
    start = clock()
    single = run_episodes(env, make_policy(), episodes, DEFAULT_TEST_SEED, progress=False)
    t_single = clock() - start
    start = clock()
    batched = run_batched_episodes(config, make_policy(), episodes, DEFAULT_TEST_SEED, num_envs, progress=False)
    t_batched = clock() - start
    steps = sum(e.steps for e in single)
    return {
        "policy": name,
        "episodes": episodes,
        "env_steps": steps,
        "success_rate": float(np.mean([e.success for e in single])),
        "single_s": t_single,
        "batched_s": t_batched,
        "speedup": t_single / t_batched,
        "identical": same(batched, single),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50, help="test episodes per policy")
    parser.add_argument("--num-envs", type=int, default=64, help="paddocks of the batched env")
    parser.add_argument("--demos", type=int, default=20, help="Strömbom demonstrations to train BC on")
    parser.add_argument("--epochs", type=int, default=100, help="BC epochs")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="cpu")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    clock = CLOCKS[args.clock]
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    config = make_config()
    demos = record_demonstrations(config, StrombomShepherd(config), args.demos, seed=0, progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        bc = algorithm("bc").train(BCConfig(epochs=args.epochs), demos, f"{tmp}/bc").policy()
    rows = [
        compare("bc", lambda: bc, config, args.episodes, args.num_envs, clock),
        compare("strombom", lambda: StrombomShepherd(config), config, args.episodes, args.num_envs, clock),
        compare("planner", lambda: PlannerShepherd(config), config, args.episodes, args.num_envs, clock),
    ]
    if args.json:
        print(json.dumps({"core": core, "clock": args.clock, "rows": rows}, indent=2))
        return
    print(f"one core (#{core}), {args.clock} clock; {args.episodes} test episodes from seed {DEFAULT_TEST_SEED}")
    print(
        f"{'policy':>9} {'env steps':>10} {'success':>8} {'single s':>9} {'batched s':>10} {'speed-up':>9} {'identical':>10}"
    )
    for r in rows:
        print(
            f"{r['policy']:>9} {r['env_steps']:>10,} {r['success_rate']:>7.0%} {r['single_s']:>9.2f} "
            f"{r['batched_s']:>10.2f} {r['speedup']:>8.2f}x {r['identical']!s:>10}"
        )


if __name__ == "__main__":
    main()
