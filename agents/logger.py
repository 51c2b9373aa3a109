"""Where training reports progress: learning curves as scalars, and lines for a person to read.

Every trainer takes a ``Logger`` instead of printing, so the command line shows its lines, a
sweep or a Ray task stays quiet, and the curves land where RL users look for them:

- ``Logger.scalar(tag, value, step)``: one point of a curve (``ddpg/episode_return`` at env step
  ``step``, ``al_irl/t`` at iteration ``step``, ...);
- ``Logger.info(text)``: a line for a person (an AL-IRL iteration's summary, the chosen policy).

``NullLogger`` drops both (the default). ``RunLogger(log_dir, echo=...)`` appends every scalar
to ``log_dir/scalars.csv`` (flushed per line, so a crash loses nothing already reported) and to
TensorBoard event files in ``log_dir`` (``tensorboard --logdir DIR``), and hands each line to
``echo`` (the command line passes ``tqdm.write``).
"""

from __future__ import annotations

import csv
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

CSV_NAME = "scalars.csv"
CSV_COLUMNS = ("tag", "step", "value", "wall_time")


class Logger(Protocol):
    """What a trainer reports to."""

    def scalar(self, tag: str, value: float, step: int) -> None: ...

    def info(self, text: str) -> None: ...


class NullLogger:
    """Reports nowhere."""

    def scalar(self, tag: str, value: float, step: int) -> None:
        pass

    def info(self, text: str) -> None:
        pass


class RunLogger:
    """Scalars to ``log_dir/scalars.csv`` and TensorBoard event files; lines to ``echo``.

    A second logger on the same folder (a resumed run) appends to the same CSV. TensorBoard needs
    the ``tensorboard`` package (the ``test`` and ``tensorboard`` extras); without it the CSV alone
    is written and ``tensorboard`` is False.
    """

    def __init__(self, log_dir: str | Path, echo: Callable[[str], Any] | None = None) -> None:
        self.log_dir = Path(os.path.realpath(log_dir))  # through a symlink whose target does not exist yet
        self.log_dir.mkdir(parents=True, exist_ok=True)
        path = self.log_dir / CSV_NAME
        new = not path.exists() or path.stat().st_size == 0
        self._file = open(path, "a", newline="", encoding="utf-8")  # noqa: SIM115 - closed by close()
        self._csv = csv.writer(self._file)
        if new:
            self._csv.writerow(CSV_COLUMNS)
            self._file.flush()
        self._echo = echo
        try:  # optional extra, imported only here: TensorBoard event files
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            self._tb = None
        else:
            self._tb = SummaryWriter(log_dir=str(self.log_dir), flush_secs=10)
        self.tensorboard = self._tb is not None

    def scalar(self, tag: str, value: float, step: int) -> None:
        value, step = float(value), int(step)
        self._csv.writerow((tag, step, repr(value), f"{time.time():.3f}"))
        self._file.flush()
        if self._tb is not None:
            self._tb.add_scalar(tag, value, step)

    def info(self, text: str) -> None:
        if self._echo is not None:
            self._echo(text)

    def close(self) -> None:
        if self._tb is not None:
            self._tb.close()
        self._file.close()

    def __enter__(self) -> RunLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_scalars(log_dir: str | Path) -> dict[str, list[tuple[int, float]]]:
    """The curves of ``log_dir/scalars.csv``: tag -> [(step, value), ...] in file order."""
    curves: dict[str, list[tuple[int, float]]] = {}
    with open(Path(log_dir) / CSV_NAME, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            curves.setdefault(row["tag"], []).append((int(row["step"]), float(row["value"])))
    return curves
