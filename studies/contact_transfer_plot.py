"""The contact-transfer study's figure and table from its ``summary.csv``.

For each learned row and world (open paddock, ``gate``): success (95 % interval, the sweep's
``summary.csv``: Wilson over the episodes, widened to the spread between training seeds) and
mean steps (95 % t interval over training seeds) of the policy trained with contacts on or off
and tested with contacts on or off; then a Markdown table of the same numbers.

    python studies/contact_transfer_plot.py renders/sweeps/contact_transfer [--out FIGURE.png]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from agents.evaluation.plots import new_figure, save_figure

ROWS = {"bc": "BC", "ddpg": "DDPG (env reward)", "al-irl": "hybrid AL-IRL"}
WORLDS = ("open", "gate")
PAIRS = ((True, True), (True, False), (False, True), (False, False))
"""(trained with contacts, tested with contacts), in bar order."""


def _on(value: bool) -> str:
    return "on" if value else "off"


def read_summary(folder: Path) -> dict[tuple[str, str, bool, bool], dict[str, float]]:
    """``summary.csv`` keyed by (row, preset, train_contacts, contacts)."""
    with open(folder / "summary.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for r in rows:
        if not r.get("success_rate"):
            continue
        key = (r["row"], r["preset"], r["train_contacts"] == "True", r["contacts"] == "True")
        out[key] = {k: float(v) for k, v in r.items() if k not in ("row", "preset", "train_contacts", "contacts") and v}
    return out


def figure(summary: dict, path: Path) -> Path:
    groups = [(row, world) for row in ROWS for world in WORLDS]
    fig = new_figure(10.0, 5.6)
    for i, (metric, label) in enumerate((("success_rate", "test success"), ("mean_steps", "test steps"))):
        ax = fig.add_subplot(2, 1, i + 1)
        width = 0.2
        for j, (train, test) in enumerate(PAIRS):
            xs, ys, errs = [], [], []
            for g, (row, world) in enumerate(groups):
                cell = summary.get((row, world, train, test))
                if cell is None:
                    continue
                y = cell[metric]
                if metric == "success_rate":
                    err = (y - cell["success_lo"], cell["success_hi"] - y)
                else:
                    err = (cell.get("steps_ci", 0.0),) * 2
                xs.append(g + (j - 1.5) * width)
                ys.append(y)
                errs.append(err)
            if xs:
                ax.bar(
                    xs,
                    ys,
                    width,
                    yerr=np.clip(np.array(errs).T, 0.0, None),
                    capsize=2,
                    label=f"trained {_on(train)}, tested {_on(test)}",
                )
        ax.set_xticks(range(len(groups)), [f"{ROWS[r]}\n{w}" for r, w in groups], fontsize=8)
        ax.set_ylabel(label)
        if metric == "success_rate":
            ax.set_ylim(0, 1.3)  # room above the bars for the legend
            ax.set_yticks([0, 0.2, 0.4, 0.6, 0.8, 1.0])
        ax.grid(alpha=0.3, axis="y")
    fig.axes[0].legend(fontsize=7, ncol=4, loc="upper center", title="body contacts", title_fontsize=7)
    seeds = max(int(c["rows"]) for c in summary.values())
    fig.suptitle(f"Policies trained with body contacts on or off, tested both ways ({seeds} training seeds, 95 % CI)")
    return save_figure(fig, path)


def table(summary: dict) -> str:
    head = "| policy | world | " + " | ".join(f"trained {_on(a)} → tested {_on(b)}" for a, b in PAIRS) + " |"
    lines = [head, "|---|---|" + "---|" * len(PAIRS)]
    for row, name in ROWS.items():
        for world in WORLDS:
            cells = []
            for train, test in PAIRS:
                c = summary.get((row, world, train, test))
                cells.append(
                    "—"
                    if c is None
                    else f"{100 * c['success_rate']:.0f} % [{100 * c['success_lo']:.0f}, {100 * c['success_hi']:.0f}], "
                    f"{c['mean_steps']:.1f} ± {c.get('steps_ci', float('nan')):.1f}"
                )
            lines.append(f"| {name} | {world} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="the sweep's --out folder")
    parser.add_argument("--out", type=Path, default=None, help="figure path (default FOLDER/contact_transfer.png)")
    args = parser.parse_args()
    summary = read_summary(args.folder)
    print(f"figure: {figure(summary, args.out or args.folder / 'contact_transfer.png')}")
    print(table(summary))


if __name__ == "__main__":
    main()
