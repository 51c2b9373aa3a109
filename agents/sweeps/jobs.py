"""The jobs a sweep runs: one call per (cell, seed), returning one row of the results table.

A cell is a dict of fields; each job sorts them into env overrides (anything
``shepherd_phys.config.make_config`` accepts, ``preset`` included), its own settings
(``Job.params``) and, for ``al_irl``, learning settings (fields of ``agents.irl.al_irl.ALIRLConfig``).

- ``simulate``: one episode of a built-in policy (``planner``, ``strombom``, ``random``) on the seed.
- ``evaluate``: one episode of any policy spec (``bc:DIR``, ``ddpg:DIR``, ``al-irl:DIR``, ...) on the
  seed, in the checkpoint's own world unless env fields say otherwise.
- ``al_irl``: record demonstrations of the default demonstrator (or load ``demos``), train hybrid AL-IRL with the
  seed as its training seed, and evaluate the chosen policy on ``episodes`` test episodes.
- ``transfer``: train a Table III row (``row = "bc" | "ddpg" | "al-irl" | ...``, reproduce's configs) with
  the seed as its training seed in the cell's world with ``contacts = train_contacts``, from the
  default demonstrator's demonstrations there, and evaluate it on ``episodes`` test episodes in the
  cell's world itself. The policy is kept in the folder ``store`` (``agents.sweeps.policy_store``),
  so the cells that differ only in the world they test in train it once.

Every row holds ``success_rate``, ``mean_steps``, ``reward_per_action`` and ``episodes``
(``METRICS``); episode jobs add the contacts of the episode per kind (``contacts_sheep_sheep``,
...: the sum over steps of ``info["contacts"]``, i.e. pair-steps of touching). ``Job.columns``
lists a job's numbers, so a sweep can tell a row its job wrote from any other.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from shepherd_phys.config import ShepherdConfig, check_int, make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.world import CONTACT_KINDS

REQUIRED = object()
"""Default of a job setting the spec must give."""
CONTACT_COLUMNS = tuple(f"contacts_{kind}" for kind in CONTACT_KINDS.values())
METRICS = ("success_rate", "mean_steps", "reward_per_action", "episodes")
"""The numbers every job's row holds."""
EPISODE_COLUMNS = (*METRICS, *CONTACT_COLUMNS)
AL_IRL_COLUMNS = (*METRICS, "train_seconds", "chosen_iteration", "final_t", "chosen_distance")
TIMINGS = ("seconds", "cpu_seconds")
"""The timings ``run_cell`` adds to every row it returns, whatever its status."""
AL_IRL_FIXED = frozenset({"bc", "ddpg", "es", "seed"})
"""ALIRLConfig fields a sweep does not set directly (the sweep seed moves all seeds: ``with_seed``)."""


@dataclass(frozen=True)
class CellFields:
    """A cell's fields sorted by role."""

    env: dict[str, Any]
    params: dict[str, Any]
    learning: dict[str, Any]


@dataclass(frozen=True)
class Job:
    name: str
    params: Mapping[str, Any]
    """The job's own settings and their defaults (``REQUIRED``: no default)."""
    run: Callable[[CellFields, int], dict[str, Any]]
    check: Callable[[CellFields], None]
    """Refuse a cell whose fields cannot work (raises ``ValueError``); runs in the driver, before Ray."""
    columns: tuple[str, ...]
    """The keys of the dict ``run`` returns, each a finite number (a stored row with others is not this job's)."""
    learning_fields: Callable[[], frozenset[str]] = frozenset

    def split(self, fields: Mapping[str, Any]) -> CellFields:
        """Sort ``fields`` into env overrides, job settings and learning settings; fill defaults."""
        learning_names = self.learning_fields()
        env, params, learning = {}, {}, {}
        for key, value in fields.items():
            if key in self.params:
                params[key] = value
            elif key in learning_names:
                learning[key] = value
            else:
                env[key] = value
        for key, default in self.params.items():
            if key not in params:
                if default is REQUIRED:
                    raise ValueError(f"job {self.name!r} needs the field {key!r}")
                params[key] = default
        return CellFields(env, params, learning)


def _env_config(env: Mapping[str, Any]) -> ShepherdConfig:
    overrides = dict(env)
    try:
        return make_config(overrides.pop("preset", "open"), **overrides)
    except TypeError as exc:  # a value of the wrong type for its field
        raise ValueError(f"bad env field value: {exc}") from exc


def _contact_means(summary: Mapping[str, Any]) -> dict[str, float]:
    """The mean per episode of each contact kind (``CONTACT_COLUMNS``) from an evaluation summary."""
    counted = summary.get("contacts", {})
    return {f"contacts_{kind}": float(counted.get(kind, 0.0)) for kind in CONTACT_KINDS.values()}


def _episode_row(config: ShepherdConfig, policy: Any, seed: int) -> dict[str, Any]:
    from shepherd_phys.rollout import run_episode

    env = ShepherdEnv(config)
    try:
        episode = run_episode(env, policy, seed)
    finally:
        env.close()
    return {
        "success_rate": float(episode.success),
        "mean_steps": float(episode.steps),
        "reward_per_action": episode.reward_per_action,
        "episodes": 1,
        **{f"contacts_{kind}": episode.contacts.get(kind, 0) for kind in CONTACT_KINDS.values()},
    }


# -- simulate -------------------------------------------------------------------------------------
def _check_simulate(cell: CellFields) -> None:
    from shepherd_phys.builtin import builtin_policy

    builtin_policy(cell.params["policy"], _env_config(cell.env))


def _run_simulate(cell: CellFields, seed: int) -> dict[str, Any]:
    from shepherd_phys.builtin import builtin_policy

    config = _env_config(cell.env)
    return _episode_row(config, builtin_policy(cell.params["policy"], config), seed)


# -- evaluate -------------------------------------------------------------------------------------
def _evaluate_config(cell: CellFields) -> ShepherdConfig:
    from agents.policies import policy_env_config

    env = dict(cell.env)
    config = policy_env_config(cell.params["policy"], preset=env.pop("preset", None))
    return config.replace(**env) if env else config


def _check_evaluate(cell: CellFields) -> None:
    from agents.policies import parse_spec

    parse_spec(cell.params["policy"])  # the checkpoint itself is read by the worker, which may be elsewhere
    _env_config(cell.env)


def _run_evaluate(cell: CellFields, seed: int) -> dict[str, Any]:
    from agents.policies import load_policy

    config = _evaluate_config(cell)
    return _episode_row(config, load_policy(cell.params["policy"], config), seed)


# -- al_irl (train + evaluate) ---------------------------------------------------------------------
def _al_irl_learning_fields() -> frozenset[str]:
    """ALIRLConfig's fields by name (``k``, ``ddpg_steps``, ``rl_step``, ...) and its BC, DDPG and ES settings
    as ``bc.<field>`` / ``ddpg.<field>`` / ``es.<field>`` (``bc.epochs``, ``ddpg.actor_lr``, ``es.iterations``);
    seeds follow the sweep seed, and ``bc.per_dog`` is left out (AL-IRL's DDPG starts from a centralised BC actor)."""
    from agents.bc import BCConfig
    from agents.irl.al_irl import ALIRLConfig
    from agents.rl.ddpg import DDPGConfig
    from agents.rl.es import ESConfig

    names = {f.name for f in dataclasses.fields(ALIRLConfig)} - AL_IRL_FIXED
    for prefix, cls in (("bc", BCConfig), ("ddpg", DDPGConfig), ("es", ESConfig)):
        names |= {f"{prefix}.{f.name}" for f in dataclasses.fields(cls) if f.name not in ("seed", "per_dog")}
    return frozenset(names)


def _nest(learning: Mapping[str, Any], groups: tuple[str, ...]) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """Learning fields split into the top-level ones and, per group, its ``group.field`` ones (lists as tuples)."""
    top: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {group: {} for group in groups}
    for key, value in learning.items():
        group, _, name = key.partition(".")
        if name:
            nested[group][name] = tuple(value) if isinstance(value, list) else value
        else:
            top[key] = value
    return top, nested


def _al_irl_config(cell: CellFields, seed: int) -> Any:
    from agents.irl.al_irl import ALIRLConfig

    base = ALIRLConfig.pure() if cell.params["pure"] else ALIRLConfig()
    top, nested = _nest(cell.learning, ("bc", "ddpg", "es"))
    try:
        return dataclasses.replace(
            base,
            bc=dataclasses.replace(base.bc, **nested["bc"]),
            ddpg=dataclasses.replace(base.ddpg, **nested["ddpg"]),
            es=dataclasses.replace(base.es, **nested["es"]),
            **top,
        ).with_seed(seed)
    except TypeError as exc:  # a value of the wrong type for its field
        raise ValueError(f"bad AL-IRL setting: {exc}") from exc


def _check_al_irl(cell: CellFields) -> None:
    if cell.params["demos"] is not None and cell.env:
        raise ValueError(f"al_irl with a demos file trains in the file's world; drop the env fields {sorted(cell.env)}")
    if cell.params["demos"] is None:
        _env_config(cell.env)
    for name in ("demo_episodes", "episodes"):
        if not isinstance(cell.params[name], int) or cell.params[name] < 1:
            raise ValueError(f"al_irl {name} must be an integer >= 1, got {cell.params[name]!r}")
    _al_irl_config(cell, 0)


def _run_al_irl(cell: CellFields, seed: int) -> dict[str, Any]:
    import torch

    from agents.data.demonstrations import Demonstrations, record_demonstrations
    from agents.evaluation.metrics import evaluate
    from agents.registry import algorithm

    torch.set_num_threads(1)  # one core per cell: the sweep's parallelism is across cells
    p = cell.params
    if p["demos"] is not None:
        demos = Demonstrations.load(p["demos"])
    else:
        demos = record_demonstrations(
            _env_config(cell.env), n_episodes=p["demo_episodes"], seed=p["demo_seed"], progress=False
        )
    with tempfile.TemporaryDirectory(prefix="sweep-al-irl-") as tmp:  # the row keeps the outcome, not the checkpoint
        trained = algorithm("al-irl").train(_al_irl_config(cell, seed), demos, Path(tmp) / "checkpoint")
        test = evaluate(
            trained.policy(), demos.env_config(), episodes=p["episodes"], seed=p["test_seed"], progress=False
        )
    result = trained.native
    summary = test.summary()
    return {
        "success_rate": summary["success_rate"],
        "mean_steps": summary["mean_steps"],
        "reward_per_action": summary["reward_per_action"],
        "episodes": summary["episodes"],
        "train_seconds": trained.seconds,
        "chosen_iteration": result.chosen,
        "final_t": result.t[-1],
        "chosen_distance": result.distances[result.chosen],
    }


# -- transfer (train once, evaluate in the cell's world) -----------------------------------------
TRANSFER_BUDGETS = ("bc_epochs", "ddpg_steps")
"""``ReproduceConfig`` budgets a transfer cell may set; AL-IRL's are ``al_irl.<field>`` / ``al_irl_es.<field>`` /
``al_irl_pure.<field>``."""


def _transfer_learning_fields() -> frozenset[str]:
    from agents.irl.al_irl import ALIRLConfig

    names = {f.name for f in dataclasses.fields(ALIRLConfig)} - AL_IRL_FIXED
    groups = ("al_irl", "al_irl_es", "al_irl_pure")
    return frozenset({*TRANSFER_BUDGETS, *(f"{group}.{n}" for group in groups for n in names)})


def _transfer_plan(cell: CellFields, seed: int) -> tuple[str, ShepherdConfig, Any]:
    """(row, training world, training config for ``seed``) of a transfer cell; ``ValueError`` if bad."""
    from agents.evaluation.rows import LEARNED, ReproduceConfig, row_config

    p = cell.params
    if p["row"] not in LEARNED:
        raise ValueError(f"transfer row must be one of {', '.join(LEARNED)}, got {p['row']!r}")
    if not isinstance(p["train_contacts"], bool):
        raise ValueError(f"transfer train_contacts must be true or false, got {p['train_contacts']!r}")
    if not isinstance(p["store"], str) or not p["store"]:
        raise ValueError(f"transfer store must be a folder name, got {p['store']!r}")
    for name, low in (("demo_episodes", 1), ("episodes", 1), ("demo_seed", 0), ("test_seed", 0)):
        check_int(f"transfer {name}", p[name], low)
    top, nested = _nest(cell.learning, ("al_irl", "al_irl_es", "al_irl_pure"))
    budgets: dict[str, Any] = {**top, **nested}
    try:
        cfg = ReproduceConfig(**budgets)
        for group, key in (("al_irl", "al-irl"), ("al_irl_es", "al-irl-es"), ("al_irl_pure", "al-irl-pure")):
            if budgets[group]:  # settings of an AL-IRL row are checked whichever row the cell trains
                row_config(key, cfg)
        train_cfg = row_config(p["row"], cfg).with_seed(seed)
    except TypeError as exc:  # a value of the wrong type for its field
        raise ValueError(f"bad transfer budget: {exc}") from exc
    return p["row"], _env_config({**cell.env, "contacts": p["train_contacts"]}), train_cfg


def _check_transfer(cell: CellFields) -> None:
    _transfer_plan(cell, 0)
    _env_config(cell.env)


def _run_transfer(cell: CellFields, seed: int) -> dict[str, Any]:
    import torch
    from threadpoolctl import threadpool_limits

    from agents.data.demonstrations import record_demonstrations
    from agents.evaluation.metrics import evaluate
    from agents.evaluation.rows import ROW
    from agents.policies import load_policy
    from agents.registry import algorithm
    from agents.sweeps.policy_store import description_hash, stored_policy

    torch.set_num_threads(1)  # one core per cell: the sweep's parallelism is across cells
    p = cell.params
    key, train_world, train_cfg = _transfer_plan(cell, seed)
    entry = algorithm(ROW[key].kind)
    description = {
        "row": key,
        "seed": seed,
        "world": train_world.to_dict(),
        "config": train_cfg.to_dict(),
        "demonstrations": {"episodes": p["demo_episodes"], "first_seed": p["demo_seed"]} if entry.needs_demos else None,
    }

    def train(out: Path) -> None:
        data: Any = train_world
        if entry.needs_demos:
            data = record_demonstrations(
                train_world, n_episodes=p["demo_episodes"], seed=p["demo_seed"], progress=False
            )
        entry.train(train_cfg, data, out)

    with threadpool_limits(1):  # reproducible K-means and matrix products, as reproduce's tasks
        name = f"{key}-seed{seed}-{description_hash(description)}"
        checkpoint, _ = stored_policy(p["store"], name, description, train)
        world = _env_config(cell.env)
        test = evaluate(
            load_policy(f"{entry.kind}:{checkpoint}", world),
            world,
            episodes=p["episodes"],
            seed=p["test_seed"],
            progress=False,
        ).summary()
    return {
        "success_rate": test["success_rate"],
        "mean_steps": test["mean_steps"],
        "reward_per_action": test["reward_per_action"],
        "episodes": test["episodes"],
        **_contact_means(test),
    }


JOBS: dict[str, Job] = {
    "simulate": Job("simulate", {"policy": "strombom"}, _run_simulate, _check_simulate, EPISODE_COLUMNS),
    "evaluate": Job("evaluate", {"policy": REQUIRED}, _run_evaluate, _check_evaluate, EPISODE_COLUMNS),
    "al_irl": Job(
        "al_irl",
        {"demos": None, "demo_episodes": 20, "demo_seed": 0, "pure": False, "episodes": 50, "test_seed": 5000},
        _run_al_irl,
        _check_al_irl,
        AL_IRL_COLUMNS,
        _al_irl_learning_fields,
    ),
    "transfer": Job(
        "transfer",
        {
            "row": REQUIRED,
            "train_contacts": True,
            "store": REQUIRED,
            "demo_episodes": 20,
            "demo_seed": 0,
            "episodes": 50,
            "test_seed": 5000,
        },
        _run_transfer,
        _check_transfer,
        EPISODE_COLUMNS,
        _transfer_learning_fields,
    ),
}


def get_job(name: str) -> Job:
    if name not in JOBS:
        raise ValueError(f"unknown job {name!r}; choose from {sorted(JOBS)}")
    return JOBS[name]


def is_finite_number(value: Any) -> bool:
    """An int or float (not a bool) that is finite: what every number in a row must be."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def run_cell(job_name: str, fields: Mapping[str, Any], seed: int) -> dict[str, Any]:
    """Run one (cell, seed); never raises: a failure comes back as ``status="error"`` with the error.
    A result that is not exactly the job's ``columns``, all finite, is such a failure too (a sweep
    would not take it back on resume)."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    try:
        job = get_job(job_name)
        result = job.run(job.split(fields), seed)
        if set(result) != set(job.columns) or not all(map(is_finite_number, result.values())):
            raise RuntimeError(f"job {job_name!r} returned {result!r}, not finite numbers for {list(job.columns)}")
        row: dict[str, Any] = {"status": "ok", "error": "", **result}
    except Exception as exc:
        last = traceback.extract_tb(exc.__traceback__)[-1]
        row = {"status": "error", "error": f"{type(exc).__name__}: {exc} ({last.filename}:{last.lineno})"}
    row["seconds"] = time.perf_counter() - t0
    row["cpu_seconds"] = time.process_time() - cpu0  # below ``seconds`` when other processes took the core
    return row
