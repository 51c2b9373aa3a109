"""Two dogs that learn (issue 19, part 5): BC and DAgger from the team heuristic's 2-dog demonstrations, in both
interfaces.

For each flock size N in ``--sheep``:

1. the team heuristic's demonstrations, as ``shepherd-phys demos --policy multi --set n_dogs=2
   --sheep N --episodes 20 --seed 0 --out OUT/N/demos.npz``, and the heuristic itself on the test
   episodes (``evaluate --policy multi --set n_dogs=2 --sheep N --episodes 50 --seed 5000``);
2. per training seed s in 0..K-1 (``--seeds K``), through the registry as ``train bc`` does:

   - centralised: ``BCConfig().with_seed(s)`` (``train bc --seed s``), the (D, k) observation
     flattened to the (D, 2) action flattened, played in the Gymnasium env;
   - shared: ``BCConfig(per_dog=True).with_seed(s)``, one policy fitted on each dog's row -> that
     dog's action (both dogs' pairs pooled), played in the PettingZoo ``parallel_env`` with each
     agent on its own observation (``agents.evaluation.metrics.evaluate(..., parallel=True)``);

   - with ``--algos dagger`` (or ``bc dagger``) also DAgger, ``DAggerConfig(bc=...).with_seed(s)``
     (``train dagger [--per-dog] --seed s``): the team heuristic labels the states each round's
     policy reaches (``agents.dagger``);

   each checkpoint (``OUT/N/ALGO-centralised/seed_s``, ``OUT/N/ALGO-shared/seed_s``) tested as
   ``evaluate --policy ALGO:DIR --episodes 50 --seed 5000`` does (``agents.policies.load_policy``
   picks the interface).

Prints a Markdown table: per seed success and mean steps (failed episodes count with the steps
they ran), the IQM over seeds of the per-seed mean steps (``rliable.metrics.aggregate_iqm`` with a
95 % bootstrap CI, ``agents.evaluation.seed_stats``), the mean success over seeds, and the team
heuristic on the same test episodes; then each row against the target (100 % success in every
seed and IQM steps <= the heuristic's). Writes everything, with wall and CPU seconds per step, to
``OUT/bench_two_dogs.json`` (rewritten after every run; ``--resume`` reuses the runs it holds when the
settings that shape them match).

    OMP_NUM_THREADS=1 python benchmarks/bench_two_dogs.py [--sheep 50 100] [--seeds 5] [--algos bc dagger] \
        [--interfaces centralised shared] \
        [--variant paper|library] [--demo-episodes 20] [--episodes 50] [--seed 5000] [--out renders/two_dogs] [--resume]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.bc import BCConfig
from agents.dagger import DAggerConfig
from agents.data.demonstrations import record_demonstrations
from agents.evaluation.metrics import evaluate
from agents.evaluation.seed_stats import aggregate, format_interval
from agents.multi_dog import SharedActorPolicy
from agents.policies import load_policy
from agents.registry import algorithm
from shepherd_phys.fileio import atomic_path, read_json
from shepherd_phys.settings import world_config

N_DOGS = 2
INTERFACES = {"centralised": "Gymnasium env, (D, k) observation", "shared": "PettingZoo parallel_env, per-dog row"}


def pct(rate: float) -> str:
    """``0.46`` -> ``46 %``."""
    return f"{100 * rate:.0f} %"


def timed(fn: Callable[[], Any]) -> tuple[Any, dict[str, float]]:
    """``fn()`` and its wall and process CPU seconds."""
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, {"wall_s": time.perf_counter() - wall, "cpu_s": time.process_time() - cpu}


def test(spec: str, env_config: Any, args: argparse.Namespace) -> dict[str, Any]:
    """``evaluate --policy SPEC --episodes E --seed S`` in ``env_config``: its summary and the interface it used."""
    policy = load_policy(spec, env_config)
    shared = isinstance(policy, SharedActorPolicy)
    result, cost = timed(
        lambda: evaluate(policy, env_config, episodes=args.episodes, seed=args.seed, progress=False, parallel=shared)
    )
    summary = result.summary()
    return {
        "interface": "pettingzoo" if shared else "gymnasium",
        "success_rate": summary["success_rate"],
        "mean_steps": summary["mean_steps"],
        "std_steps": summary["std_steps"],
        "per_episode_steps": summary["per_episode"]["steps"],
        **cost,
    }


SHAPING = ("variant", "demo_episodes", "demo_seed", "episodes", "seed")
"""The arguments that shape a run's result: ``--resume`` reuses a run only where they all match."""


def finished_runs(path: Path, args: argparse.Namespace) -> dict[tuple[str, str, int], dict[str, Any]]:
    """Runs ``(N, key, seed) -> run`` of an earlier ``bench_two_dogs.json`` whose shaping arguments
    are this call's (none when the file is missing or was written with other settings)."""
    if not path.exists():
        return {}
    earlier = read_json(path)
    if any(earlier["args"].get(name) != getattr(args, name) for name in SHAPING):
        print(f"--resume: {path} was written with other settings; rerunning everything", flush=True)
        return {}
    return {
        (n_sheep, key, run["seed"]): run
        for n_sheep, cell in earlier["flocks"].items()
        for key, runs in cell.items()
        if isinstance(runs, list)
        for run in runs
    }


def flock(
    n_sheep: int,
    args: argparse.Namespace,
    report: dict[str, Any],
    save: Callable[[], None],
    finished: dict[tuple[str, str, int], dict[str, Any]],
) -> None:
    """Demonstrations, the heuristic, and BC over seeds in both interfaces at ``n_sheep`` sheep
    (reusing ``finished`` runs)."""
    out = Path(args.out) / f"N{n_sheep}"
    env_config = world_config({"n_sheep": n_sheep, "n_dogs": N_DOGS})
    demos, cost = timed(
        lambda: record_demonstrations(
            env_config, load_policy("multi", env_config), args.demo_episodes, args.demo_seed, False
        )
    )
    demos.save(out / "demos.npz")
    cell: dict[str, Any] = {"demos": {"episodes": demos.n_episodes, "samples": demos.n_samples, **cost}}
    cell["heuristic"] = test("multi", env_config, args)
    report["flocks"][str(n_sheep)] = cell
    print(
        f"N = {n_sheep}: {demos.n_samples} demonstrated steps ({cost['wall_s']:.0f} s); team heuristic "
        f"{pct(cell['heuristic']['success_rate'])}, {cell['heuristic']['mean_steps']:.1f} steps",
        flush=True,
    )
    base = BCConfig.library() if args.variant == "library" else BCConfig()
    for algo, name in itertools.product(args.algos, args.interfaces):
        bc = dataclasses.replace(base, per_dog=name == "shared")
        cfg = bc if algo == "bc" else DAggerConfig(bc=bc)
        key = f"{algo}-{name}"
        runs = cell[key] = []
        for seed in range(args.seeds):
            if (run := finished.get((str(n_sheep), key, seed))) is not None:
                runs.append(run)
                print(f"  {key} seed {seed}: {pct(run['success_rate'])}, {run['mean_steps']:.1f} steps (reused)")
                continue
            directory = out / key / f"seed_{seed}"
            trained = algorithm(algo).train(cfg.with_seed(seed), demos, directory)
            run = {"seed": seed, "train_wall_s": trained.seconds}
            run |= (
                {"epochs": trained.summary["epochs"]} if algo == "bc" else {"chosen_round": trained.summary["chosen"]}
            )
            run |= test(f"{algo}:{directory}", env_config, args)
            runs.append(run)
            save()
            print(
                f"  {key} seed {seed}: {pct(run['success_rate'])}, {run['mean_steps']:.1f} steps "
                f"(train {run['train_wall_s']:.0f} s, test {run['wall_s']:.0f} s, {run['interface']})",
                flush=True,
            )
        cell[f"{key}_stats"] = {
            "mean_steps": aggregate([r["mean_steps"] for r in runs]),
            "success_rate": aggregate([r["success_rate"] for r in runs]),
        }
        save()


def table(report: dict[str, Any]) -> str:
    """The Markdown table and the target checks."""
    seeds = report["args"]["seeds"]
    lines = [
        "| N | policy | interface | "
        + " | ".join(f"seed {s}" for s in range(seeds))
        + " | IQM steps [95 % CI] | success (mean over seeds) |",
        "|---|---|---|" + "---|" * seeds + "---|---|",
    ]
    checks = []
    for n_sheep, cell in report["flocks"].items():
        h = cell["heuristic"]
        lines.append(
            f"| {n_sheep} | team heuristic (`multi`) | Gymnasium env | "
            + " | ".join(["—"] * seeds)
            + f" | {h['mean_steps']:.1f} (deterministic: one run) | {pct(h['success_rate'])} |"
        )
        for algo, name in itertools.product(report["args"]["algos"], report["args"]["interfaces"]):
            where = INTERFACES[name]
            key, label = f"{algo}-{name}", f"{'BC' if algo == 'bc' else 'DAgger'} {name}"
            if f"{key}_stats" not in cell:
                continue
            runs, stats = cell[key], cell[f"{key}_stats"]
            per_seed = " | ".join(f"{pct(r['success_rate'])}, {r['mean_steps']:.1f}" for r in runs)
            success = stats["success_rate"]["mean"][0]
            iqm = stats["mean_steps"]["iqm"]
            lines.append(
                f"| {n_sheep} | {label} ({report['args']['variant']}) | {where} | {per_seed} | "
                f"{format_interval(iqm)} | {pct(success)} |"
            )
            every = all(r["success_rate"] == 1.0 for r in runs)
            gap = iqm[0] - h["mean_steps"]
            checks.append(
                f"- N = {n_sheep}, {label}: {'✅' if every and gap <= 0 else '❌'} 100 % success in "
                f"{sum(r['success_rate'] == 1.0 for r in runs)} of {len(runs)} seeds (mean {pct(success)}, "
                f"{100 * (1 - success):.0f} points short); IQM {iqm[0]:.1f} against the heuristic's "
                f"{h['mean_steps']:.1f} ({gap:+.1f} steps, {iqm[0] / h['mean_steps']:.2f}×)"
            )
    return "\n".join([*lines, "", *checks])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sheep", type=int, nargs="+", default=[50, 100])
    parser.add_argument("--seeds", type=int, default=5, help="training seeds 0..K-1 (default %(default)s)")
    parser.add_argument("--algos", nargs="+", choices=("bc", "dagger"), default=["bc"], help="what learns")
    parser.add_argument("--interfaces", nargs="+", choices=tuple(INTERFACES), default=list(INTERFACES))
    parser.add_argument("--variant", choices=("paper", "library"), default="paper", help="BC variant (train bc's)")
    parser.add_argument("--demo-episodes", type=int, default=20)
    parser.add_argument("--demo-seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=50, help="test episodes (default %(default)s)")
    parser.add_argument("--seed", type=int, default=5000, help="first test seed (default %(default)s)")
    parser.add_argument("--out", default="renders/two_dogs", help="checkpoints, demonstrations and the JSON")
    parser.add_argument("--resume", action="store_true", help="reuse the runs OUT/bench_two_dogs.json already has")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {"args": vars(args), "flocks": {}}
    path = out / "bench_two_dogs.json"
    finished = finished_runs(path, args) if args.resume else {}

    def save() -> None:  # atomically, so that a killed run leaves a JSON --resume can read
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(report, indent=1, default=float))

    start = time.perf_counter()
    for n_sheep in args.sheep:
        flock(n_sheep, args, report, save, finished)
    report["wall_s"] = time.perf_counter() - start
    report["cpu_s"] = time.process_time()
    save()
    print()
    print(table(report))
    print(f"\n{report['wall_s']:.0f} s wall, {report['cpu_s']:.0f} s CPU; JSON: {path}")


if __name__ == "__main__":
    main()
