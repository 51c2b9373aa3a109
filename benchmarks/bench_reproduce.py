"""Wall time of ``shepherd-phys reproduce`` on 1 Ray worker against 2, in the same run.

Each repeat runs the same reproduce command once with ``--workers 1`` and once with
``--workers 2`` (alternating which goes first), each into a fresh folder so nothing is resumed,
and prints every wall time, the medians and the ratio 2 workers / 1 worker (target: <= 0.6).
The tasks are the same either way (``tests/test_reproduce.py`` checks that the table does not
depend on where a task ran), so the ratio is what the second core buys::

    python benchmarks/bench_reproduce.py                 # --quick, 2 repeats
    python benchmarks/bench_reproduce.py --seeds 1 --full  # the default budgets, one training seed
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(workers: int, args: argparse.Namespace, root: Path, repeat: int) -> float:
    out = root / f"w{workers}-r{repeat}"
    command = [sys.executable, "-m", "shepherd_cli", "reproduce", "--out", str(out), "--no-progress"]
    command += ["--workers", str(workers), "--seeds", str(args.seeds)] + ([] if args.full else ["--quick"])
    t0 = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=2, help="training seeds per learned row")
    parser.add_argument("--full", action="store_true", help="the default budgets instead of --quick")
    args = parser.parse_args()
    times: dict[int, list[float]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as tmp:
        for repeat in range(args.repeats):
            for workers in (1, 2) if repeat % 2 == 0 else (2, 1):
                seconds = run(workers, args, Path(tmp), repeat)
                times[workers].append(seconds)
                print(f"repeat {repeat}: {workers} worker(s) {seconds:.1f} s", flush=True)
    one, two = statistics.median(times[1]), statistics.median(times[2])
    print(f"median wall time: 1 worker {one:.1f} s, 2 workers {two:.1f} s; 2 / 1 = {two / one:.3f} (target <= 0.6)")


if __name__ == "__main__":
    main()
