"""Sweep speed-up: the same (cell, seed) runs one after another in this process, then as a
``shepherd-phys sweep`` on a local Ray using every core, in one run.

    python benchmarks/bench_sweep.py [--seeds 64] [--pool] [--only sequential|pool|ray]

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

from agents.ray_runtime import init_ray
from agents.sweeps.jobs import run_cell
from agents.sweeps.sweep import SweepSpec, expand, run_sweep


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


def sequential(spec: SweepSpec, cells: list) -> tuple[float, list[dict]]:
    """Every (cell, seed) one after another in this process: (wall seconds, rows)."""
    t0 = time.perf_counter()
    rows = [run_cell(spec.job, c.fields, c.seed) for c in cells]
    return time.perf_counter() - t0, rows


def pool(spec: SweepSpec, cells: list) -> tuple[float, list[dict]]:
    """The same on a plain process pool of one fresh interpreter per core (as Ray's workers are)."""
    t0 = time.perf_counter()
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(os.cpu_count(), mp_context=context) as executor:
        jobs = [executor.submit(run_cell, spec.job, c.fields, c.seed) for c in cells]
        rows = [job.result() for job in jobs]
    return time.perf_counter() - t0, rows


def on_ray(spec: SweepSpec) -> tuple[float, float, list[dict]]:
    """The same as a ``shepherd-phys sweep`` on a new local Ray: (wall seconds, of which Ray start, rows)."""
    import ray

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        init_ray(None)
        t_init = time.perf_counter() - t0
        try:
            outcome = run_sweep(spec, Path(tmp) / "sweep", progress=False, plots=False)
        finally:
            ray.shutdown()
        return time.perf_counter() - t0, t_init, outcome.rows


def cpu(rows: list[dict]) -> float:
    return sum(r["cpu_seconds"] for r in rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=64, help="seeds per grid point (default %(default)s)")
    parser.add_argument("--pool", action="store_true", help="also time a plain process pool (no Ray)")
    parser.add_argument(
        "--only",
        choices=("sequential", "pool", "ray"),
        help="run just this way and print its time (for timing whole processes, pair by pair, from outside)",
    )
    args = parser.parse_args()
    spec = bench_spec(args.seeds)
    cells = expand(spec)
    if args.only:
        if args.only == "sequential":
            t = sequential(spec, cells)[0]
        elif args.only == "pool":
            t = pool(spec, cells)[0]
        else:
            t = on_ray(spec)[0]
        print(f"{args.only}: {len(cells)} runs in {t:.1f} s")
        return
    print(
        f"{len(cells)} runs ({len(cells) // args.seeds} grid points x {args.seeds} seeds); "
        f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f} at start; "
        f"{time.strftime('%Y-%m-%d %H:%M:%S UTC', time.gmtime())}"
    )
    t_seq, seq_rows = sequential(spec, cells)
    if args.pool:
        t_pool, pool_rows = pool(spec, cells)
    t_ray, t_init, ray_rows = on_ray(spec)
    same = all(
        r["mean_steps"] == s["mean_steps"] and r["success_rate"] == s["success_rate"]
        for r, s in zip(ray_rows, seq_rows)
    )
    print(f"sequential (one process):   {t_seq:7.1f} s  (cells' CPU time {cpu(seq_rows):.1f} s)")
    print(
        f"sweep on local Ray:         {t_ray:7.1f} s  (of which Ray start {t_init:.1f} s; "
        f"cells' CPU time {cpu(ray_rows):.1f} s, {cpu(ray_rows) / (t_ray - t_init):.2f} cores busy on average)"
    )
    print(
        f"ratio Ray / sequential:     {t_ray / t_seq:7.3f}  (target <= 0.55: {'met' if t_ray <= 0.55 * t_seq else 'NOT met'})"
    )
    print(f"ratio without the Ray start: {(t_ray - t_init) / t_seq:6.3f}")
    if args.pool:
        print(
            f"plain process pool, no Ray: {t_pool:7.1f} s  (cells' CPU time {cpu(pool_rows):.1f} s; "
            f"ratio to sequential {t_pool / t_seq:.3f}; Ray / pool {t_ray / t_pool:.3f})"
        )
    print(f"rows identical to the sequential runs: {same}; load average {os.getloadavg()[0]:.2f} at end")


if __name__ == "__main__":
    main()
