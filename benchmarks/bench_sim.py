"""Simulator throughput: env steps/s with the heuristic shepherd, beside a pure-numpy
Strömbom update (no physics) measured in the same run.

    python benchmarks/bench_sim.py [--sizes 10 100 1000] [--seconds 3] [--json]

Targets (issue 2): N = 10 at >= 15,000 env steps/s on one core; N = 1000 under 10 ms per
step; cost growing no faster than N log N. Everything runs in one thread (one core).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv, sample_start
from shepherd_phys.policies import StrombomShepherd
from shepherd_phys.strombom import Neighbours, as_complex, pure_step, shepherd_heading


def env_rate(n: int, seconds: float) -> float:
    """Env steps per second: heuristic action + ``env.step``, resetting when an episode ends."""
    env = ShepherdEnv(n_sheep=n)
    policy = StrombomShepherd(env.config)
    obs, _ = env.reset(seed=0)
    policy.reset(0)
    steps, episode = 0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(50):
            obs, _, term, trunc, _ = env.step(policy.act(obs, env))
            steps += 1
            if term or trunc:
                episode += 1
                obs, _ = env.reset(seed=episode)
                policy.reset(episode)
    return steps / (time.perf_counter() - start)


def pure_rate(n: int, seconds: float) -> float:
    """Steps per second of the model without physics: sheep rule, heuristic dog, P' = P + delta H."""
    cfg = make_config(n_sheep=n)
    rng = np.random.default_rng(0)
    pos = as_complex(sample_start(cfg, rng))
    z, dog = pos[:-1].copy(), complex(pos[-1])
    heading = np.exp(2j * np.pi * rng.random(n))
    target = complex(*cfg.task.target)
    neighbours = Neighbours(cfg)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(50):
            dog_heading = shepherd_heading(z, dog, target, cfg, rng)
            z, heading = pure_step(z, heading, dog, cfg, neighbours, rng)
            dog += cfg.dog.speed * dog_heading
            steps += 1
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000])
    parser.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = []
    for n in args.sizes:
        env_sps, pure_sps = env_rate(n, args.seconds), pure_rate(n, args.seconds)
        rows.append({"n_sheep": n, "env_steps_per_s": env_sps, "ms_per_step": 1e3 / env_sps,
                     "pure_numpy_steps_per_s": pure_sps, "physics_overhead": pure_sps / env_sps})
    base = rows[0]
    for row in rows:
        n0, n = base["n_sheep"], row["n_sheep"]
        row["cost_ratio"] = base["env_steps_per_s"] / row["env_steps_per_s"]
        row["nlogn_ratio"] = (n * math.log(n)) / (n0 * math.log(n0))
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"{'N':>6} {'env steps/s':>12} {'ms/step':>8} {'pure numpy/s':>13} {'pure/env':>9} {'cost vs N0':>11} {'NlogN vs N0':>12}")
    for r in rows:
        print(f"{r['n_sheep']:>6} {r['env_steps_per_s']:>12,.0f} {r['ms_per_step']:>8.3f} {r['pure_numpy_steps_per_s']:>13,.0f} "
              f"{r['physics_overhead']:>8.2f}x {r['cost_ratio']:>10.1f}x {r['nlogn_ratio']:>11.1f}x")


if __name__ == "__main__":
    main()
