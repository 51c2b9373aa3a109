"""``shepherd-phys reproduce``: the paper end to end, from demonstrations to Table III over training seeds.

Stages: demonstrations (the demonstrator, 20 episodes from seed 0, or ``--demos``), then one task
per (row, training seed), run on Ray (``agents.ray_runtime``: an embedded loopback-only Ray
by default, a cluster with ``--address``):

- the exact rows, evaluated once: the demonstrator and the Strömbom heuristic;
- the learned rows, each trained once per training seed s = 0..K-1 through the registry
  (``algorithm(kind).train(config.with_seed(s), ...)``): BC (the paper's DNN, and BC as an
  imitation library trains it), DDPG on the env's reward (ours and the paper's settings), hybrid
  AL-IRL (Algorithm 1 from BC, with the noise floor of its mu estimators) and AL-IRL as published.

Every task evaluates its policy on the same test seeds (5000, 5001, ...) and writes
``OUT/tasks/ROW/seedS.json`` atomically; a rerun skips every task whose file matches its
fingerprint (row config, seed, demonstrations, test seeds), so a stopped run resumes without
redoing finished tasks. Checkpoints go to ``OUT/checkpoints/ROW/seedS/`` and learning curves
(CSV + TensorBoard) to ``OUT/logs/ROW/seedS/``. Then the statistics over seeds
(``agents.evaluation.seed_stats``), ``OUT/report.md`` + ``OUT/results.json``, the figures and one
video per row (training seed 0). ``--quick`` (``QUICK``) shrinks every budget.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agents.evaluation.results import assemble, write_results
from agents.evaluation.rows import (
    LONGEST_FIRST,
    ROW,
    ReproduceConfig,
    checkpoint_dir,
    exact_policy,
    row_config,
    task_seeds,
)
from agents.ray_runtime import run_tasks
from shepherd_phys.builtin import BUILTIN_POLICIES
from shepherd_phys.fileio import read_json, write_json_atomic

if TYPE_CHECKING:
    from agents.data.demonstrations import Demonstrations

TASK_FORMAT = 1
"""Bumped when a task's result file changes meaning, so old files are rerun rather than merged."""


@dataclass(frozen=True)
class JobInput:
    """What every task needs, picklable for a Ray worker."""

    out: Path
    cfg: ReproduceConfig
    demos_path: Path
    demos_sha256: str


def task_path(out: Path, key: str, seed: int) -> Path:
    return out / "tasks" / key / f"seed{seed}.json"


def fingerprint(key: str, seed: int, job: JobInput) -> str:
    """What a task's result depends on, hashed: a stored result with another fingerprint is rerun."""
    cfg = job.cfg
    spec = row_config(key, cfg).with_seed(seed).to_dict() if ROW[key].kind is not None else {"policy": key}
    material = {
        "format": TASK_FORMAT,
        "row": key,
        "seed": seed,
        "config": spec,
        "demos": job.demos_sha256,
        "test": [cfg.test_episodes, cfg.test_seed],
    }
    return hashlib.sha256(json.dumps(material, sort_keys=True, default=str).encode()).hexdigest()


# -- one task ---------------------------------------------------------------------------------------
def run_task(key: str, seed: int, job: JobInput) -> dict[str, Any]:
    """Train (a learned row) and evaluate one (row, training seed); runs in a Ray worker with one
    torch thread and one BLAS/OpenMP thread (reproducible K-means and matrix products)."""
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    with threadpool_limits(1):
        result = _exact_task(key, job) if ROW[key].kind is None else _learned_task(key, seed, job)
    return {"row": key, "seed": seed, **result, "seconds": time.perf_counter() - t0}


def _test(job: JobInput, key: str, seed: int, policy: Any, env_config: Any) -> dict[str, Any]:
    """``policy`` on the test seeds: its summary, and for training seed 0 (and exact rows) a video of
    the first test episode."""
    from agents.evaluation.metrics import evaluate

    video = job.out / "videos" / f"{key}.mp4" if seed == 0 else None
    test = evaluate(
        policy, env_config, episodes=job.cfg.test_episodes, seed=job.cfg.test_seed, progress=False, video=video
    )
    return {"test": test.summary(), "video": _relative(job, video)}


def _exact_task(key: str, job: JobInput) -> dict[str, Any]:
    """The demonstrator (replayed, or its recorded episodes) or the Strömbom heuristic on the test seeds."""
    from agents.data.demonstrations import Demonstrations
    from agents.evaluation.metrics import EvalResult
    from agents.policies import load_policy

    demos = Demonstrations.load(job.demos_path)
    env_config = demos.env_config()
    name = exact_policy(key, demos.policy_name)
    if name not in BUILTIN_POLICIES:  # a person: their own episodes are the row
        return {"test": EvalResult(name, demos.episodes()).summary(), "video": None}
    return _test(job, key, 0, load_policy(name, env_config), env_config)


def _learned_task(key: str, seed: int, job: JobInput) -> dict[str, Any]:
    """Train row ``key`` with training seed ``seed`` through the registry, afresh, then test it."""
    from agents.checkpoint import remove_checkpoint
    from agents.data.demonstrations import Demonstrations
    from agents.logger import RunLogger
    from agents.registry import algorithm

    demos = Demonstrations.load(job.demos_path)
    env_config = demos.env_config()
    entry = algorithm(ROW[key].kind)
    cfg = row_config(key, job.cfg).with_seed(seed)
    ckpt, logs = checkpoint_dir(job.out, key, seed), job.out / "logs" / key / f"seed{seed}"
    remove_checkpoint(ckpt)  # a fresh run (AL-IRL would otherwise resume a half-finished one)
    shutil.rmtree(logs, ignore_errors=True)
    with RunLogger(logs) as logger:
        trained = entry.train(cfg, demos if entry.needs_demos else env_config, ckpt, logger)
    out = {"config": cfg.to_dict(), "training": trained.summary, **_test(job, key, seed, trained.policy(), env_config)}
    if entry.kind == "al-irl":
        out.update(_al_irl_extras(job, key, seed, demos, trained.native, cfg))
    return out


def _al_irl_extras(job: JobInput, key: str, seed: int, demos: Demonstrations, al: Any, cfg: Any) -> dict[str, Any]:
    """The noise floor of this run's mu estimators (a replayable demonstrator only) and, for training
    seed 0, the learned reward of every iteration as heat maps."""
    from agents.evaluation.plots import plot_reward_maps
    from agents.irl.al_irl import noise_floor
    from agents.policies import load_policy

    env_config = demos.env_config()
    floor = None
    if demos.policy_name in BUILTIN_POLICIES:
        floor = noise_floor(demos, load_policy(demos.policy_name, env_config), al.feature_map, al.mu_expert, cfg)
    maps = None
    if seed == 0:
        path = plot_reward_maps(
            al.feature_map,
            list(al.thetas[: len(al.t) - 1]),
            env_config,
            job.out / f"fig_reward_maps_{key}.png",
            demo_observations=[e.observations for e in demos.episodes()],
        )
        maps = _relative(job, path)
    return {"noise_floor": floor, "reward_maps": maps}


def _relative(job: JobInput, path: Path | None) -> str | None:
    return None if path is None else path.relative_to(job.out).as_posix()


# -- resuming -------------------------------------------------------------------------------------
def stored_task(path: Path, expected: str, episodes: int) -> dict[str, Any] | None:
    """A finished task's result if ``path`` holds one with the ``expected`` fingerprint and a
    well-formed test summary of ``episodes`` episodes; None (rerun it) otherwise."""
    if not path.is_file():
        return None
    try:
        data = read_json(path)
    except (ValueError, OSError):
        return None
    if not isinstance(data, dict) or data.get("fingerprint") != expected:
        return None
    test = data.get("test")
    per = test.get("per_episode") if isinstance(test, dict) else None
    if not isinstance(per, dict) or not all(
        isinstance(per.get(k), list) and len(per[k]) == episodes for k in ("steps", "success")
    ):
        return None
    numbers = [test.get(k) for k in ("mean_steps", "success_rate", "reward_per_action")]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in numbers):
        return None
    return data


# -- the driver -----------------------------------------------------------------------------------
def _record_demos(out: Path, cfg: ReproduceConfig, progress: bool) -> tuple[Path, str]:
    from agents.data.demonstrations import record_demonstrations
    from shepherd_phys.settings import world_config

    demos = record_demonstrations(
        world_config(cfg.world), n_episodes=cfg.demo_episodes, seed=cfg.demo_seed, progress=progress
    )
    path = out / "demos.npz"
    demos.save(path)
    return path, f"recorded by reproduce, seeds {cfg.demo_seed}..{cfg.demo_seed + cfg.demo_episodes - 1}"


def _check_seed_roles(demos: Demonstrations, cfg: ReproduceConfig, demos_path: Path) -> None:
    """Test seeds must be disjoint from the demonstrations' and from every AL-IRL run's Monte-Carlo seeds."""
    test = set(range(cfg.test_seed, cfg.test_seed + cfg.test_episodes))
    if set(demos.seeds.tolist()) & test:
        raise ValueError(f"{demos_path}: demonstration seeds overlap the test seeds {min(test)}..{max(test)}")
    for key in ("al-irl", "al-irl-es", "al-irl-pure"):
        for seed in task_seeds(key, cfg):
            al = row_config(key, cfg).with_seed(seed)
            for first in (al.mc_seed, al.mc_seed + 10_000):  # the Monte-Carlo seeds and the noise floor's second set
                if set(range(first, first + al.mc_episodes)) & test:
                    raise ValueError(f"{key} seed {seed}: Monte-Carlo seeds {first}.. overlap the test seeds")


def reproduce(
    out: Path,
    cfg: ReproduceConfig,
    demos_path: Path | None = None,
    quick: bool = False,
    progress: bool = True,
    command: str = "shepherd-phys reproduce",
    address: str | None = None,
    echo: Callable[[str], Any] | None = None,
) -> dict[str, Any]:
    """Run every unfinished task into ``out`` on Ray, then write the statistics, figures and report;
    return the results written to ``results.json``. ``echo`` receives a line per finished or failed task."""
    from tqdm.auto import tqdm

    from agents.data.demonstrations import Demonstrations

    start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    if demos_path is None:
        demos_path, source = _record_demos(out, cfg, progress)
    else:
        source = f"loaded from `{demos_path}`"
    demos = Demonstrations.load(demos_path)
    _check_seed_roles(demos, cfg, demos_path)
    if "dagger" in cfg.rows:
        from agents.dagger import demonstrator_of

        demonstrator_of(demos)  # refused now (a person's demonstrations), not in the task
    job = JobInput(out, cfg, demos_path, hashlib.sha256(demos_path.read_bytes()).hexdigest())

    tasks = [(key, seed) for key in LONGEST_FIRST for seed in task_seeds(key, cfg)]
    prints = {task: fingerprint(*task, job) for task in tasks}
    results = {t: r for t in tasks if (r := stored_task(task_path(out, *t), prints[t], cfg.test_episodes))}
    todo = [t for t in tasks if t not in results]
    failures: list[str] = []
    with tqdm(total=len(tasks), initial=len(results), desc="reproduce", unit="task", disable=not progress) as bar:
        for i, result, error in run_tasks(run_task, [(*t, job) for t in todo], address, cfg.workers or None):
            key, seed = todo[i]
            if error is not None:
                failures.append(f"{key} seed {seed}: {error}")
                (echo or tqdm.write)(f"reproduce: {key} seed {seed} failed: {error}")
            else:
                result["fingerprint"] = prints[todo[i]]
                write_json_atomic(task_path(out, key, seed), result)
                results[todo[i]] = result
                if echo is not None:
                    echo(
                        f"reproduce: {key} seed {seed}: {result['test']['mean_steps']:.1f} steps, "
                        f"success {result['test']['success_rate']:.0%} ({result['seconds']:.0f} s)"
                    )
            bar.update()
    if failures:
        raise RuntimeError(
            f"{len(failures)} of {len(tasks)} tasks failed (finished ones are kept; rerun to retry): "
            + "; ".join(failures)
        )
    report = assemble(out, job, demos, source, results, command, quick)
    report["wall_seconds"] = time.perf_counter() - start
    report["resumed_tasks"] = len(tasks) - len(todo)  # finished by an earlier call: not in wall_seconds
    report["workers"] = cfg.workers or os.cpu_count()
    write_results(out, report)
    return report
