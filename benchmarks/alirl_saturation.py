"""The AL-IRL iterations' actor saturation against their Monte-Carlo steps, from ``--log`` files.

    shepherd-phys train al-irl --pure --demos DEMOS --out DIR --seed S --iterations 8 --log S.log.json
    python benchmarks/alirl_saturation.py --out renders/saturation_pure.png s0.log.json s1.log.json ...

Each log is one run (named by its file name up to the first dot); each iteration is a point
(``agents.evaluation.plots.plot_saturation``), filled where it herds. Also prints, over all
runs, the saturations of the iterations that fail (<= 5 % Monte-Carlo success) and herd
(>= 90 %).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from agents.evaluation.plots import plot_saturation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="+", type=Path, help="per-iteration logs of train al-irl --log")
    parser.add_argument("--out", required=True, type=Path, help="PNG to write")
    args = parser.parse_args()
    runs = {path.name.split(".")[0]: json.loads(path.read_text())["history"] for path in args.logs}
    iterations = [h for history in runs.values() for h in history if "actor_saturation" in h]
    for name, keep in (("fail", lambda h: h["success_rate"] <= 0.05), ("herd", lambda h: h["success_rate"] >= 0.9)):
        values = np.array([h["actor_saturation"] for h in iterations if keep(h)])
        if len(values):
            print(
                f"{name}: {len(values)} iterations, saturation median {np.median(values):.2f} "
                f"({values.min():.2f}-{values.max():.2f})"
            )
    print(plot_saturation(runs, args.out))


if __name__ == "__main__":
    main()
