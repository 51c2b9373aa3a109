"""Learning curves of training runs from their ``scalars.csv`` (``agents.logger``), as one PNG.

    python benchmarks/plot_learning_curves.py --out curves.png --tags ddpg/episode_length al_irl/t \\
        --smooth 20 --logs renders/reproduce/logs/ddpg/seed0 renders/reproduce/logs/al-irl/seed0

Each ``--logs`` folder is a log folder (``--log-dir`` of ``train``, or ``OUT/logs/ROW/seedS`` of
``reproduce``); the run is named after its last two path parts. TensorBoard reads the same folders.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.evaluation.plots import plot_learning_curves
from agents.logger import read_scalars


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", nargs="+", required=True, help="log folders holding scalars.csv")
    parser.add_argument("--tags", nargs="+", required=True, help="the scalars to draw, one panel each")
    parser.add_argument("--smooth", type=int, default=1, help="running mean over this many points")
    parser.add_argument("--out", required=True, help="PNG file")
    args = parser.parse_args()
    runs = {"/".join(Path(folder).parts[-2:]): read_scalars(folder) for folder in args.logs}
    print(plot_learning_curves(runs, args.tags, args.out, smooth=args.smooth))


if __name__ == "__main__":
    main()
