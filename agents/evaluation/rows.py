"""Table III's rows and the budgets of a reproduce run: which algorithm and config each row trains.

An exact row (the demonstrator, the Strömbom heuristic) is a built-in policy evaluated once; a
learned row names a registry kind and its config for training seed 0, whose ``with_seed(s)`` gives
training seed s.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.evaluation.metrics import DEFAULT_TEST_EPISODES, DEFAULT_TEST_SEED
from agents.seeding import MAX_TRAINING_SEED
from shepherd_phys.config import check_dataclass_fields

STROMBOM_LABEL = "Strömbom heuristic"


@dataclass(frozen=True)
class Row:
    """One row of Table III."""

    key: str
    """Its name: checkpoint folder, task folder, video name."""
    label: str
    kind: str | None
    """The registry kind that trains it; None: an exact row (a built-in policy or recorded episodes)."""


ROWS: tuple[Row, ...] = (
    Row("demonstrator", "Demonstrator", None),
    Row("strombom", STROMBOM_LABEL, None),
    Row("bc", "DNN (BC, the paper's SGD)", "bc"),
    Row("bc-library", "BC (imitation-library training)", "bc"),
    Row("ddpg", "DDPG (env reward)", "ddpg"),
    Row("ddpg-paper", "DDPG (env reward, the paper's settings)", "ddpg"),
    Row("dagger", "DAgger (BC asking the demonstrator)", "dagger"),
    Row("al-irl", "Hybrid AL-IRL", "al-irl"),
    Row("al-irl-es", "Hybrid AL-IRL, ES as the RL step", "al-irl"),
    Row("al-irl-pure", "AL-IRL as published (pure)", "al-irl"),
)
"""Table III's rows, in table order."""
ROW = {row.key: row for row in ROWS}
LEARNED = tuple(row.key for row in ROWS if row.kind is not None)
LONGEST_FIRST = (
    "al-irl-pure",
    "al-irl-es",
    "al-irl",
    "dagger",
    "ddpg",
    "ddpg-paper",
    "bc-library",
    "bc",
    "demonstrator",
    "strombom",
)
"""The order tasks are handed to the workers (longest first keeps both cores busy to the end)."""
OPT_IN = ("dagger", "al-irl-es")
"""Rows a run holds only when asked (``--rows``): neither is in the paper. DAgger asks a built-in
demonstrator (not a person) and would take the default run past its time budget; the ES hybrid
replaces the paper's DDPG step (``ALIRLConfig.evolution``)."""
DEFAULT_ROWS = tuple(row.key for row in ROWS if row.key not in OPT_IN)


@dataclass(frozen=True)
class ReproduceConfig:
    """Budgets of one reproduce run (the defaults are the full run)."""

    seeds: int = 5
    """Training seeds per learned row: 0..seeds-1 (each moves every draw of the row's training)."""
    demo_episodes: int = 20
    """Demonstration episodes recorded from the demonstrator (the paper: 20)."""
    demo_seed: int = 0
    """Seed of the first demonstration episode."""
    test_episodes: int = DEFAULT_TEST_EPISODES
    """Test episodes per (row, seed) (the paper: 50)."""
    test_seed: int = DEFAULT_TEST_SEED
    """Seed of the first test episode; disjoint from demonstration and Monte-Carlo seeds."""
    bc_epochs: int | None = None
    """BC epochs (both variants and the hybrid's BC start); None: their configs' defaults."""
    ddpg_steps: int | None = None
    """Env steps of the DDPG rows on the env reward; None: ``DDPGConfig``'s ``total_steps``."""
    al_irl: dict[str, Any] = field(default_factory=dict)
    """Overrides of the hybrid ``ALIRLConfig`` (empty: its defaults)."""
    al_irl_pure: dict[str, Any] = field(default_factory=dict)
    """Overrides of ``ALIRLConfig.pure()`` (empty: its defaults)."""
    al_irl_es: dict[str, Any] = field(default_factory=dict)
    """Overrides of ``ALIRLConfig.evolution()`` (empty: its defaults; its BC takes ``bc_epochs``); ``es`` is a
    dict of ``ESConfig`` fields."""
    dagger: dict[str, Any] = field(default_factory=dict)
    """Overrides of ``DAggerConfig`` (empty: its defaults; its BC takes ``bc_epochs``)."""
    workers: int = 0
    """Ray workers (tasks at once); 0: one per CPU core."""
    world: dict[str, Any] = field(default_factory=dict)
    """World settings (``shepherd_phys.settings``) the demonstrations are recorded in; every row learns
    and is tested in the demonstrations' world."""
    rows: tuple[str, ...] = DEFAULT_ROWS
    """The rows to run (keys of ``ROW``; default: all but ``OPT_IN``); the demonstrator always runs, since every
    ratio target is to it."""

    def __post_init__(self) -> None:
        overrides = ("al_irl", "al_irl_pure", "al_irl_es", "dagger", "world")
        check_dataclass_fields(
            self,
            "ReproduceConfig",
            ints={
                "seeds": (1, MAX_TRAINING_SEED + 1),
                "demo_episodes": 1,
                "demo_seed": 0,
                "test_episodes": 1,
                "test_seed": 0,
                "bc_epochs": 1,
                "ddpg_steps": 1,
                "workers": 0,
            },
            checked_by_caller=(*overrides, "rows"),
        )
        for name in overrides:
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"ReproduceConfig.{name} must be a dict of overrides, got {getattr(self, name)!r}")
        if not isinstance(self.rows, (tuple, list)):
            raise ValueError(f"ReproduceConfig.rows must be a tuple of row keys, got {self.rows!r}")
        object.__setattr__(self, "rows", tuple(self.rows))
        unknown = [key for key in self.rows if key not in ROW]
        if unknown or not self.rows:
            raise ValueError(f"ReproduceConfig.rows: no row {unknown or '(none given)'}; rows: {', '.join(ROW)}")
        if "demonstrator" not in self.rows:
            object.__setattr__(self, "rows", ("demonstrator", *self.rows))


QUICK = ReproduceConfig(
    seeds=2,
    demo_episodes=3,
    test_episodes=5,
    bc_epochs=20,
    ddpg_steps=600,
    al_irl={
        "max_iterations": 2,
        "ddpg_steps": 800,
        "critic_warmup_steps": 200,
        "mc_episodes": 2,
        "k": 20,
        "kmeans_n_init": 1,
    },
    al_irl_pure={"max_iterations": 2, "ddpg_steps": 800, "mc_episodes": 2, "k": 20, "kmeans_n_init": 1},
    al_irl_es={
        "max_iterations": 2,
        "mc_episodes": 2,
        "k": 20,
        "kmeans_n_init": 1,
        "es": {"iterations": 2, "pairs": 1, "episodes": 2, "snapshot_every": 1},
    },
    dagger={"rounds": 1, "episodes": 2, "mc_episodes": 2},
)
"""A smoke run of a minute or so that still writes every file (two seeds, so the statistics have a spread)."""


def row_config(key: str, cfg: ReproduceConfig) -> Any:
    """The training config of learned row ``key`` for training seed 0 (``with_seed(s)`` gives seed s)."""
    from agents.bc import BCConfig
    from agents.dagger import DAggerConfig
    from agents.irl.al_irl import ALIRLConfig
    from agents.rl.ddpg import DDPGConfig
    from agents.rl.es import ESConfig

    epochs = {} if cfg.bc_epochs is None else {"epochs": cfg.bc_epochs}
    steps = {} if cfg.ddpg_steps is None else {"total_steps": cfg.ddpg_steps}
    if key == "bc":
        return BCConfig(**epochs)
    if key == "bc-library":
        return BCConfig.library(**epochs)
    if key == "dagger":
        return DAggerConfig(bc=BCConfig(**epochs), **cfg.dagger)
    if key == "ddpg":
        return DDPGConfig(**steps)
    if key == "ddpg-paper":
        return DDPGConfig.paper(**steps)
    if key == "al-irl":
        base = dataclasses.replace(ALIRLConfig(), **cfg.al_irl)
        return dataclasses.replace(base, bc=dataclasses.replace(base.bc, **epochs))
    if key == "al-irl-pure":
        return ALIRLConfig.pure(**cfg.al_irl_pure)
    if key == "al-irl-es":
        overrides = dict(cfg.al_irl_es)
        if "es" in overrides:
            overrides["es"] = ESConfig(**overrides["es"])
        base = ALIRLConfig.evolution(**overrides)
        return dataclasses.replace(base, bc=dataclasses.replace(base.bc, **epochs))
    raise ValueError(f"no learned row {key!r}; learned rows: {', '.join(LEARNED)}")


def exact_policy(key: str, demos_policy: str) -> str:
    """The policy exact row ``key`` replays: the demonstrations' own for the demonstrator (a built-in
    policy's name, or ``human``: then its recorded episodes are the row), else the Strömbom heuristic."""
    return demos_policy if key == "demonstrator" else "strombom"


def demonstrator_label(policy_name: str) -> str:
    """Table III label of the demonstrations' source ("Human" for teleoperated ones)."""
    labels = {"planner": "Demonstrator (planner)", "strombom": f"Demonstrator ({STROMBOM_LABEL})", "human": "Human"}
    return labels.get(policy_name, f"Demonstrator ({policy_name})")


def checkpoint_dir(out: Path, key: str, seed: int) -> Path:
    return out / "checkpoints" / key / f"seed{seed}"


def task_seeds(key: str, cfg: ReproduceConfig) -> list[int]:
    """The training seeds of a row: 0..K-1 for a learned row, [0] for an exact one; none for a row
    the run leaves out (``ReproduceConfig.rows``)."""
    if key not in cfg.rows:
        return []
    return list(range(cfg.seeds)) if ROW[key].kind is not None else [0]
