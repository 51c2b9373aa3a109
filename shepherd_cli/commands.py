"""The handlers of the ``shepherd-phys`` commands: flags in, library calls, one summary out.

Each handler takes the parsed ``argparse.Namespace`` and returns the exit status; it imports
what it uses when it runs, so ``simulate`` never imports torch. Bad input raises
``ValueError`` (``shepherd_cli.main`` prints it as one line and exits 2). The ``train`` handlers
turn an algorithm's flags into its config and options and train it through ``agents.registry``.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from agents.bc import BCConfig
    from agents.data.demonstrations import Demonstrations
    from agents.rl.ddpg import DDPG
    from shepherd_phys.config import ShepherdConfig

MINARI_PREFIX = "minari:"
"""A ``--demos`` value naming a local Minari dataset instead of a file: ``minari:DATASET_ID``."""
WORLD_FLAGS = {
    "sheep": ("--sheep", "n_sheep"),
    "preset": ("--preset", "preset"),
    "max_steps": ("--max-steps", "max_steps"),
    "dogs": ("--dogs", "n_dogs"),
}
"""The dedicated world flags: argparse name -> (flag, the world setting it gives)."""


# -- shared ---------------------------------------------------------------------------------------


def world_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The world settings a command's flags give: its ``--set`` items and the dedicated flags
    (``--sheep``, ``--preset``, ``--max-steps``, ``--dogs``) it was given; a flag that contradicts a
    ``--set`` of the same field is refused (``shepherd_phys.settings``)."""
    from shepherd_phys.settings import merge_flags, parse_settings

    flags = {
        flag: (field, getattr(args, dest))
        for dest, (flag, field) in WORLD_FLAGS.items()
        if getattr(args, dest, None) is not None
    }
    return merge_flags(parse_settings(getattr(args, "set", [])), flags)


def env_config_from_args(args: argparse.Namespace) -> ShepherdConfig:
    """The world the flags ask for, from preset ``open`` with 10 sheep unless they say otherwise."""
    from shepherd_phys.settings import world_config

    return world_config(world_settings(args))


def as_given(args: argparse.Namespace, name: str, value: Any) -> str:
    """World setting ``name`` as the command line gave it: ``--sheep 4`` or ``--set elasticity=0.05``."""
    from shepherd_phys.settings import show

    for dest, (flag, field) in WORLD_FLAGS.items():
        if field == name and getattr(args, dest, None) is not None:
            return f"{flag} {show(value)}"
    return f"--set {name}={show(value)}"


def world_changes(args: argparse.Namespace, reference: ShepherdConfig, asked: ShepherdConfig, label: str) -> str:
    """The fields in which ``asked`` differs from ``reference``, one clause each, as given with the
    reference's value named by ``label`` (``--set elasticity=0.05 (checkpoint: 0.0)``); "" if none."""
    from shepherd_phys.settings import show, world_diff

    return ", ".join(
        f"{as_given(args, name, new)} ({label}: {show(old)})" for name, old, new in world_diff(reference, asked)
    )


def check_demos_world(args: argparse.Namespace, settings: dict[str, Any], demonstrations: Demonstrations) -> None:
    """Refuse world settings the demonstrations were not recorded with: BC, AL-IRL and reproduce
    learn and test in the world of their demonstrations."""
    from shepherd_phys.settings import world_config

    recorded = demonstrations.env_config()
    changes = world_changes(args, recorded, world_config(settings, base=recorded), "demonstrations")
    if changes:
        command = " ".join(filter(None, (args.command, getattr(args, "algo", None))))
        raise ValueError(
            f"{args.demos} was recorded in another world: {changes}; {command} learns in its demonstrations' "
            "world, so record them with these settings (shepherd-phys demos --set ...) or drop them"
        )


def load_demonstrations(source: str) -> Demonstrations:
    """A ``--demos`` value: an ``.npz`` file or ``minari:DATASET_ID``."""
    from agents.data.demonstrations import Demonstrations

    if source.startswith(MINARI_PREFIX):
        from agents.data.minari_data import import_minari

        return import_minari(source.removeprefix(MINARI_PREFIX))
    return Demonstrations.load(source)


def format_summary(summary: dict[str, Any], label: str) -> str:
    """One line of ``rollout.summarise`` output, contact counts (mean per episode) included."""
    contacts = summary.get("contacts")
    per_kind = ", ".join(f"{kind} {n:.1f}" for kind, n in contacts.items()) if contacts else ""
    return (
        f"{label}: {summary['episodes']} episodes, success {summary['success_rate']:.0%}, "
        f"steps {summary['mean_steps']:.1f} ± {summary['std_steps']:.1f}, "
        f"reward/action {summary['reward_per_action']:.3f} ± {summary['std_reward_per_action']:.3f}"
        + (f"; contacts per episode: {per_kind}" if per_kind else "")
    )


# -- simulator ------------------------------------------------------------------------------------


def simulate(args: argparse.Namespace) -> int:
    """``shepherd-phys simulate``: run a built-in policy for some episodes and summarise them."""
    from shepherd_phys.builtin import builtin_policy
    from shepherd_phys.env import ShepherdEnv
    from shepherd_phys.rollout import run_episode, run_episodes, summarise

    config = env_config_from_args(args)
    policy = builtin_policy(args.policy, config)
    env = ShepherdEnv(config, render_mode="rgb_array" if args.video else None)
    episodes = []
    if args.video:
        from shepherd_phys.video import VideoRecorder

        with VideoRecorder(args.video, fps=env.metadata["render_fps"]) as video:
            episodes.append(run_episode(env, policy, args.seed, frame_sink=video.add))
        print(f"video: {args.video}", file=sys.stderr)
    if args.episodes > len(episodes):
        episodes += run_episodes(
            env, policy, args.episodes - len(episodes), args.seed + len(episodes), progress=True, desc=args.policy
        )
    summary = summarise(episodes)
    if args.json:
        print(json.dumps({"policy": args.policy, "n_sheep": config.sheep.n_sheep, **summary}))
    else:
        print(format_summary(summary, args.policy))
    return 0


def sweep(args: argparse.Namespace) -> int:
    """``shepherd-phys sweep [SPEC.toml] --out DIR [flags]``: exit status 1 when a cell failed."""
    from agents.sweeps.sweep import (
        MARKER,
        SweepSpec,
        apply_flags,
        check_out,
        check_spec,
        finished_rows,
        load_spec,
        markdown_summary,
        run_sweep,
        summary_rows,
    )

    data = load_spec(args.spec) if args.spec else {}
    spec = SweepSpec.from_dict(apply_flags(data, args.job, args.grid, args.set, args.seeds))
    if args.max_cells is not None and args.max_cells < 1:
        raise ValueError(f"--max-cells must be >= 1, got {args.max_cells}")
    out = Path(args.out)
    if args.dry_run:
        cells = check_spec(spec)
        check_out(out)
        done = finished_rows(out) if (out / MARKER).is_file() else {}
        todo = sum(done.get(c.id, {}).get("status") != "ok" for c in cells)
        print(
            f"sweep {spec.job}: {len(cells) // len(spec.seeds)} grid points x {len(spec.seeds)} seeds = "
            f"{len(cells)} runs; {len(cells) - todo} finished, {todo} to run"
        )
        return 0
    outcome = run_sweep(spec, out, address=args.address, max_cells=args.max_cells, progress=not args.no_progress)
    print(markdown_summary(spec, summary_rows(spec, outcome.rows)))
    print(
        f"sweep: ran {outcome.ran}, {len(outcome.rows)} rows ({outcome.failed} failed), {outcome.missing} not run; "
        f"{out / 'results.csv'}, {out / 'summary.csv'}, {out / 'plots'}"
    )
    return 1 if outcome.failed else 0


# -- demonstrations -------------------------------------------------------------------------------


def demos(args: argparse.Namespace) -> int:
    """``shepherd-phys demos --episodes 20 --seed 0 --out PATH.npz [--policy SPEC] [--minari ID] [env flags]``."""
    from agents.data.demonstrations import DEFAULT_DEMONSTRATOR, record_demonstrations, summary
    from agents.policies import load_policy

    env_config = env_config_from_args(args)
    if args.minari is not None:  # refuse an existing dataset before recording, not after
        from agents.data.minari_data import check_new_dataset

        check_new_dataset(args.minari)
    policy = load_policy(args.policy or DEFAULT_DEMONSTRATOR, env_config)
    demonstrations = record_demonstrations(
        env_config, policy, n_episodes=args.episodes, seed=args.seed, progress=not getattr(args, "no_progress", False)
    )
    demonstrations.save(args.out)
    if args.minari is not None:
        from agents.data.minari_data import export_minari

        export_minari(demonstrations, args.minari)
        print(f"exported to the Minari dataset {args.minari}")
    s = summary(demonstrations)
    print(
        f"saved {s['episodes']} episodes ({s['samples']} samples) from {demonstrations.policy_name} to {args.out}: "
        f"success {s['success_rate']:.0%}, mean steps {s['mean_steps']:.1f}, reward/action {s['reward_per_action']:.3f}"
    )
    return 0


def teleop(args: argparse.Namespace) -> int:
    """``shepherd-phys teleop --episodes 20 --seed 0 --out demos/human.npz [--sheep 10] [--dogs 1]
    [--hz 10] [--max-steps 1000] [--preset open] [--set FIELD=VALUE ...] [--overwrite]``."""
    from agents.data.teleop import TeleopConfig, run_teleop

    world = env_config_from_args(args)  # checks every setting before the window opens
    dedicated = {field for _, field in WORLD_FLAGS.values()}
    return run_teleop(
        TeleopConfig(
            out=Path(args.out),
            episodes=args.episodes,
            seed=args.seed,
            preset=world.preset,
            n_sheep=world.sheep.n_sheep,
            n_dogs=world.dog.n_dogs,
            max_steps=world.task.max_steps,
            hz=args.hz,
            overwrite=args.overwrite,
            settings={k: v for k, v in world_settings(args).items() if k not in dedicated},
        )
    )


# -- training -------------------------------------------------------------------------------------


def refuse_existing(out: Path, resume: bool) -> None:
    """``ValueError`` if ``out`` holds a checkpoint that ``--resume`` does not ask to continue."""
    from agents.checkpoint import has_checkpoint

    if has_checkpoint(out) and not resume:
        raise ValueError(f"{out} already holds a checkpoint; pass --resume to continue it or choose another --out")


def _train_logger(args: argparse.Namespace) -> Any:
    """The run's logger: curves in ``--log-dir`` (default ``OUT/logs``, kept across checkpoint saves),
    lines on the terminal above the progress bars."""
    from tqdm import tqdm

    from agents.checkpoint import LOGS
    from agents.logger import RunLogger

    return RunLogger(getattr(args, "log_dir", None) or Path(args.out) / LOGS, echo=tqdm.write)


def train_bc(args: argparse.Namespace) -> int:
    """``shepherd-phys train bc --demos SOURCE --out DIR [--variant paper|library] [--epochs N] [--lr LR]
    [--per-dog] [--seed S] [--log-dir DIR] [--set FIELD=VALUE ...]``."""
    from agents.registry import algorithm

    settings = world_settings(args)  # refused before the demonstrations are read
    bc = algorithm("bc")
    cfg = _bc_config(args)
    demonstrations = load_demonstrations(args.demos)
    check_demos_world(args, settings, demonstrations)
    with _train_logger(args) as logger:
        result = bc.train(
            cfg.with_seed(args.seed), demonstrations, args.out, logger, progress=not getattr(args, "no_progress", False)
        )
    print(f"bc ({cfg.variant}): {result.summary['text']}; saved to {args.out}")
    return 0


def _bc_config(args: argparse.Namespace) -> BCConfig:
    """The ``BCConfig`` of ``--variant``, ``--epochs``, ``--lr`` and ``--per-dog``."""
    from agents.bc import BCConfig

    given = {name: getattr(args, name, None) for name in ("epochs", "lr")}
    given = {name: value for name, value in given.items() if value is not None}
    if getattr(args, "per_dog", False):
        given["per_dog"] = True
    return BCConfig.library(**given) if getattr(args, "variant", "paper") == "library" else BCConfig(**given)


def train_dagger(args: argparse.Namespace) -> int:
    """``shepherd-phys train dagger --demos SOURCE --out DIR [--rounds R] [--episodes E] [--mc-episodes M]``
    plus ``train bc``'s flags: DAgger from demonstrations of a built-in policy, which labels the rollouts."""
    from agents.dagger import DAggerConfig, demonstrator_of
    from agents.registry import algorithm

    settings = world_settings(args)
    given = {name: getattr(args, name, None) for name in ("rounds", "episodes", "mc_episodes")}
    cfg = DAggerConfig(bc=_bc_config(args), **{k: v for k, v in given.items() if v is not None})
    demonstrations = load_demonstrations(args.demos)
    check_demos_world(args, settings, demonstrations)
    demonstrator_of(demonstrations)  # refused before anything is trained
    with _train_logger(args) as logger:
        result = algorithm("dagger").train(
            cfg.with_seed(args.seed), demonstrations, args.out, logger, progress=not getattr(args, "no_progress", False)
        )
    print(f"dagger: {result.summary['text']}; saved to {args.out}")
    return 0


def resume_conflicts(args: argparse.Namespace, settings: dict[str, Any], agent: DDPG) -> list[str]:
    """The world settings (``world_settings(args)``) and the seed given with ``--resume`` that differ
    from the checkpoint's."""
    from shepherd_phys.settings import world_config

    env = agent.env_config
    changes = world_changes(args, env, world_config(settings, base=env), "checkpoint")
    conflicts = [changes] if changes else []
    if args.seed is not None and args.seed != agent.cfg.seed:
        conflicts.append(f"--seed {args.seed} (checkpoint: {agent.cfg.seed})")
    return conflicts


def train_ddpg(args: argparse.Namespace) -> int:
    """``shepherd-phys train ddpg``: DDPG on the env's reward (the hand-designed-reward baseline).

    ``--steps`` is the total including resumed steps. With ``--resume`` the checkpoint's env and
    seed apply: a flag that differs from them is refused, and so is a ``--steps`` the checkpoint
    has already reached. Flags left as ``None`` take the defaults (10 sheep, ``open``, seed 0)
    for a new run; ``--set`` gives any other world setting.
    """
    from agents.checkpoint import has_checkpoint
    from agents.registry import algorithm
    from shepherd_phys.settings import world_config

    settings = world_settings(args)
    ddpg = algorithm("ddpg")
    out = Path(args.out)
    refuse_existing(out, args.resume)
    if args.resume and has_checkpoint(out):
        agent = ddpg.load(out)
        conflicts = resume_conflicts(args, settings, agent)
        if conflicts:
            raise ValueError(
                f"--resume continues {out} with its own settings; these flags differ: "
                f"{', '.join(conflicts)}; drop them or choose another --out"
            )
        if args.steps is not None and args.steps <= agent.global_step:
            raise ValueError(
                f"--steps {args.steps}: {out} has already trained {agent.global_step} steps "
                f"(--steps is the total); ask for more"
            )
        print(f"resuming {out} at step {agent.global_step}")
        cfg, env_config = agent.cfg, agent.env_config
    else:
        if args.resume:
            print(f"no checkpoint in {out} yet: starting a new run")
        agent, env_config = None, world_config(settings)
        cfg = ddpg.config()().with_seed(0 if args.seed is None else args.seed)
    with _train_logger(args) as logger:
        result = ddpg.train(cfg, env_config, out, logger, progress=True, steps=args.steps, agent=agent)
    print(f"ddpg: {result.summary['text']}; checkpoint {out}")
    return 0


def train_al_irl(args: argparse.Namespace) -> int:
    """``shepherd-phys train al-irl --demos SOURCE --out DIR [--seed S] [--resume] [--pure | --es] [--bc DIR]
    [--iterations N] [--ddpg-steps N] [--mc-episodes N] [--pre-activation-weight LAMBDA] [--background-radius R]
    [--no-background-feature] [--log PATH.json] [--log-dir DIR] [--set FIELD=VALUE ...]``."""
    import dataclasses

    from agents.bc import load_bc_actor_state
    from agents.registry import algorithm

    settings = world_settings(args)  # refused before the demonstrations are read
    al_irl = algorithm("al-irl")
    out = Path(args.out)
    refuse_existing(out, getattr(args, "resume", False))
    config = al_irl.config()
    if getattr(args, "pure", False):
        base = config.pure()
    else:
        base = config.evolution() if getattr(args, "es", False) else config()
    overrides: dict[str, Any] = {}
    if getattr(args, "pre_activation_weight", None) is not None:
        overrides["ddpg"] = dataclasses.replace(base.ddpg, pre_activation_weight=args.pre_activation_weight)
    for flag, name in (
        ("iterations", "max_iterations"),
        ("ddpg_steps", "ddpg_steps"),
        ("mc_episodes", "mc_episodes"),
        ("background_radius", "background_radius"),
        ("background_feature", "background_feature"),
    ):
        if getattr(args, flag, None) is not None:
            overrides[name] = getattr(args, flag)
    cfg = dataclasses.replace(base, **overrides).with_seed(args.seed)  # moves every seeded part
    bc_dir = getattr(args, "bc", None)
    bc_actor = load_bc_actor_state(bc_dir) if bc_dir and cfg.bc_init else None
    demonstrations = load_demonstrations(args.demos)
    check_demos_world(args, settings, demonstrations)
    with _train_logger(args) as logger:
        result = al_irl.train(
            cfg,
            demonstrations,
            out,
            logger,
            progress=not getattr(args, "no_progress", False),
            bc_actor=bc_actor,
            log_path=getattr(args, "log", None),
        )
    print(f"al-irl: {result.summary['text']}; saved to {out} ({result.seconds:.0f}s)")
    return 0


# -- evaluation -----------------------------------------------------------------------------------


def trained_world(spec: str) -> ShepherdConfig | None:
    """The world the checkpoint of a ``KIND:DIR`` policy spec was trained in; None for a built-in policy."""
    from agents.checkpoint import load_checkpoint
    from agents.policies import parse_spec

    kind, directory = parse_spec(spec)
    if directory is None:
        return None
    if not directory.is_dir():
        raise ValueError(f"{directory}: no such checkpoint directory")
    return load_checkpoint(directory, expected_kind=kind).env_config()


def evaluate(args: argparse.Namespace) -> int:
    """``shepherd-phys evaluate``: print Table III's columns for one policy (or one JSON object).

    A checkpoint is evaluated in the world it was trained in, changed by the world flags given
    (``--preset`` swaps only the obstacles); a world that differs from it is named in a warning. A
    policy shared by the dogs (``BCConfig(per_dog=True)``) plays in the PettingZoo parallel env, each
    dog on its own row; every other policy in the Gymnasium env."""
    from agents.evaluation.metrics import TABLE_HEADER
    from agents.evaluation.metrics import evaluate as run_evaluation
    from agents.multi_dog import SharedActorPolicy
    from agents.policies import load_policy
    from shepherd_phys.settings import world_config

    settings = world_settings(args)
    trained = trained_world(args.policy)
    env_config = world_config(settings, base=trained)
    policy = load_policy(args.policy, env_config)
    changes = "" if trained is None else world_changes(args, trained, env_config, "trained")
    if changes:
        print(
            f"shepherd-phys evaluate: warning: {args.policy} was trained in another world; evaluating with {changes}",
            file=sys.stderr,
        )
    shared = isinstance(policy, SharedActorPolicy)
    result = run_evaluation(
        policy,
        env_config,
        episodes=args.episodes,
        seed=args.seed,
        progress=not getattr(args, "no_progress", False),
        video=args.video,
        parallel=shared,
    )
    summary = {"spec": args.policy, "interface": "pettingzoo" if shared else "gymnasium", **result.summary()}
    if args.json:
        json.dump(summary, sys.stdout)
        sys.stdout.write("\n")
    else:
        where = "; PettingZoo parallel_env, each dog acting on its own row with the shared policy" if shared else ""
        print(f"{len(result.episodes)} test episodes, seeds {args.seed}..{args.seed + args.episodes - 1}{where}")
        print(TABLE_HEADER)
        print(result.table_row(args.policy))
        if args.video:
            print(f"video of the first episode: {args.video}")
    return 0


def reproduce(args: argparse.Namespace) -> int:
    """``shepherd-phys reproduce [--out renders/reproduce] [--quick] [--seeds K] [--rows ROW ...] [--workers N]
    [--address HEAD:PORT] [--demos SOURCE | --demo-episodes N] [--preset open|gate] [--set FIELD=VALUE ...]``: every row learns and is tested
    in the world of the demonstrations, recorded with the ``--set`` settings (or checked against them)."""
    import dataclasses

    from agents.checkpoint import check_checkpoint_dir
    from agents.evaluation.report import bar_checks
    from agents.evaluation.reproduce import reproduce as run_reproduce
    from agents.evaluation.rows import LEARNED, QUICK, ReproduceConfig, checkpoint_dir, task_seeds
    from agents.evaluation.seed_stats import format_interval
    from shepherd_phys.settings import world_config

    out = Path(args.out)
    if args.demos and args.demo_episodes is not None:
        raise ValueError("--demo-episodes records demonstrations; with --demos they are given: use one of the two")
    settings = world_settings(args)
    cfg = QUICK if args.quick else ReproduceConfig()
    given = (("seeds", args.seeds), ("workers", args.workers), ("demo_episodes", args.demo_episodes))
    cfg = dataclasses.replace(
        cfg,
        world=settings,
        **{k: v for k, v in given if v is not None},
        **({"rows": tuple(args.rows)} if args.rows else {}),
    )
    for key in LEARNED:  # before any task runs, not when the first checkpoint is saved
        for s in task_seeds(key, cfg):
            check_checkpoint_dir(checkpoint_dir(out, key, s))
    command = " ".join(
        [
            "shepherd-phys reproduce",
            f"--out {args.out}",
            *(["--quick"] if args.quick else []),
            *([f"--seeds {args.seeds}"] if args.seeds else []),
            *([f"--preset {args.preset}"] if args.preset else []),
            *([f"--demo-episodes {args.demo_episodes}"] if args.demo_episodes else []),
            *([f"--rows {' '.join(args.rows)}"] if args.rows else []),
            *([f"--demos {args.demos}"] if args.demos else []),
            *(f"--set {shlex.quote(item)}" for item in args.set),
        ]
    )
    demos_path = Path(args.demos) if args.demos else None
    if args.demos:
        demonstrations = load_demonstrations(args.demos)
        check_demos_world(args, settings, demonstrations)
        if args.demos.startswith(MINARI_PREFIX):  # the tasks read one .npz: copy the dataset into the run
            demos_path = out / "demos.npz"
            demonstrations.save(demos_path)
    else:
        world_config(settings)  # refused now, not once the demonstrations are being recorded
    results = run_reproduce(
        out,
        cfg,
        demos_path,
        quick=args.quick,
        progress=not getattr(args, "no_progress", False),
        command=command,
        address=args.address,
    )
    print("| setup | steps: IQM over seeds [95 % CI] | success: IQM [95 % CI] |")
    for row in results["rows"]:
        st = row["stats"]
        print(
            f"| {row['label']} | {format_interval(st['mean_steps']['iqm'])} "
            f"| {format_interval(st['success_rate']['iqm'], 0, percent=True)} |"
        )
    met = [m for _, m, _ in bar_checks(results)]
    print(f"targets met: {sum(met)} of {len(met)}; report: {out / 'report.md'}")
    print(f"total wall time: {results['wall_seconds']:.1f} s")
    return 0
