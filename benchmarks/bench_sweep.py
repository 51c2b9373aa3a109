"""Sweep speed-up: the same (cell, seed) runs one after another in this process, then as a
``shepherd-phys sweep`` on a local Ray using every core, in one run.

    python benchmarks/bench_sweep.py [--seeds 64]

Prints both wall times and their ratio (target on a 2-core machine: Ray <= 0.55 x sequential).
The Ray time counts everything a sweep does: starting Ray and its workers, the tasks, writing
every row and the tables (plots off); the Ray start is also printed on its own. The cells' CPU
time shows how much of the cores the runs got: on a machine shared with other work, less than
``cores x wall time``. ``--pool`` also runs the cells on a plain process pool of one process
per core (no Ray): the best a sweep of these cells can do on this machine, so the gap between
the pool and Ray is Ray's own cost, and the gap between the pool and sequential / cores is
the machine's (two busy cores run each cell more slowly than one).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.sweeps.jobs import run_cell
from agents.sweeps.sweep import SweepSpec, expand, init_ray, run_sweep


def bench_spec(seeds: int) -> SweepSpec:
    """Heuristic episodes of large flocks, open paddock and gate (gate episodes often run all 1000 steps)."""
    return SweepSpec.from_dict(
        {
            "job": "simulate",
            "seeds": {"first": 0, "count": seeds},
            "fixed": {"policy": "strombom"},
            "grid": {"n_sheep": [100, 200], "preset": ["open", "gate"]},
        }
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=64, help="seeds per grid point (default %(default)s)")
    parser.add_argument("--pool", action="store_true", help="also time a plain process pool (no Ray)")
    args = parser.parse_args()
    import ray

    spec = bench_spec(args.seeds)
    cells = expand(spec)
    print(
        f"{len(cells)} runs ({len(cells) // args.seeds} grid points x {args.seeds} seeds); "
        f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f} at start; "
        f"{time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}"
    )

    t0 = time.perf_counter()
    sequential = [run_cell(spec.job, c.fields, c.seed) for c in cells]
    t_seq = time.perf_counter() - t0

    if args.pool:
        t0 = time.perf_counter()
        context = multiprocessing.get_context("spawn")  # fresh interpreters, as Ray's workers are
        with ProcessPoolExecutor(os.cpu_count(), mp_context=context) as pool:
            jobs = [pool.submit(run_cell, spec.job, c.fields, c.seed) for c in cells]
            pooled = [job.result() for job in jobs]
        t_pool = time.perf_counter() - t0
        cpu_pool = sum(r["cpu_seconds"] for r in pooled)

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        init_ray(None)
        t_init = time.perf_counter() - t0
        try:
            outcome = run_sweep(spec, Path(tmp) / "sweep", progress=False, plots=False)
        finally:
            ray.shutdown()
        t_ray = time.perf_counter() - t0

    same = all(
        r["mean_steps"] == s["mean_steps"] and r["success_rate"] == s["success_rate"]
        for r, s in zip(outcome.rows, sequential)
    )
    cpu_seq = sum(r["cpu_seconds"] for r in sequential)
    cpu_ray = sum(r["cpu_seconds"] for r in outcome.rows)
    print(f"sequential (one process):   {t_seq:7.1f} s  (cells' CPU time {cpu_seq:.1f} s)")
    print(
        f"sweep on local Ray:         {t_ray:7.1f} s  (of which Ray start {t_init:.1f} s; "
        f"cells' CPU time {cpu_ray:.1f} s, {cpu_ray / (t_ray - t_init):.2f} cores busy on average)"
    )
    print(
        f"ratio Ray / sequential:     {t_ray / t_seq:7.3f}  (target <= 0.55: {'met' if t_ray <= 0.55 * t_seq else 'NOT met'})"
    )
    print(f"ratio without the Ray start: {(t_ray - t_init) / t_seq:6.3f}")
    if args.pool:
        print(
            f"plain process pool, no Ray: {t_pool:7.1f} s  (cells' CPU time {cpu_pool:.1f} s; "
            f"ratio to sequential {t_pool / t_seq:.3f}; Ray / pool {t_ray / t_pool:.3f})"
        )
    print(f"rows identical to the sequential runs: {same}; load average {os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
