"""The ``shepherd-phys`` command line: simulate, record demonstrations, train, evaluate, reproduce.

Every subcommand's implementation is imported only when it runs, so ``simulate`` never
pays for importing torch. Numbers are checked by the argument types below, output paths
by ``preflight`` and world settings (``--set FIELD=VALUE``, ``shepherd_phys.settings``) by the
config as a command builds its world, all before any work starts; every bad input ends in one
line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
from collections.abc import Callable, Sequence

MAX_SEED = 2**32 - 1
"""Largest seed accepted on the command line (seeds of later episodes count up from it)."""
MAX_TRAINING_SEEDS = 1001
"""Most training seeds of a reproduce run (``agents.seeding.MAX_TRAINING_SEED`` + 1; the command
line imports nothing of ``agents`` before it runs a command)."""


def _integer(text: str, low: int, high: int | None, rule: str) -> int:
    """``text`` as an integer in [low, high]; ``ArgumentTypeError`` stating ``rule`` otherwise."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{rule}, got {text!r}") from None
    if value < low or (high is not None and value > high):
        raise argparse.ArgumentTypeError(f"{rule}, got {value}")
    return value


def count(text: str) -> int:
    """An integer >= 1 (episodes, steps, epochs, iterations, sheep)."""
    return _integer(text, 1, None, "must be an integer >= 1")


def natural(text: str) -> int:
    """An integer >= 0 (rounds)."""
    return _integer(text, 0, None, "must be an integer >= 0")


def training_seeds(text: str) -> int:
    """A number of training seeds: an integer in 1..MAX_TRAINING_SEEDS."""
    return _integer(text, 1, MAX_TRAINING_SEEDS, f"must be an integer in 1..{MAX_TRAINING_SEEDS}")


def seed(text: str) -> int:
    """A seed: an integer in 0..MAX_SEED."""
    return _integer(text, 0, MAX_SEED, f"seeds are integers in 0..{MAX_SEED}")


def _finite(text: str, low: float, strict: bool) -> float:
    """``text`` as a finite number above ``low`` (or at least ``low`` unless ``strict``);
    ``ArgumentTypeError`` stating the rule otherwise."""
    rule = f"must be a finite number {'>' if strict else '>='} {low:g}"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{rule}, got {text!r}") from None
    if not (math.isfinite(value) and (value > low if strict else value >= low)):
        raise argparse.ArgumentTypeError(f"{rule}, got {text}")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    return _finite(text, 0.0, strict=True)


def non_negative_float(text: str) -> float:
    """A finite number >= 0."""
    return _finite(text, 0.0, strict=False)


def _add_set_arg(p: argparse.ArgumentParser, note: str = "a flag naming the same field must agree with it") -> None:
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="any world setting, named as sweep names it (elasticity=0.05, dog_speed=1.2, contacts=false); "
        f"repeatable; {note}",
    )


def _add_env_args(p: argparse.ArgumentParser, default: str = "{}") -> None:
    """``--sheep``, ``--preset``, ``--max-steps`` and ``--set``. The flags stay ``None`` when not given, so
    a ``--set`` of the same field or a checkpoint's world applies; ``default`` words their defaults."""
    p.add_argument("--sheep", type=count, default=None, help=f"number of sheep N (default {default.format(10)})")
    p.add_argument("--preset", default=None, help=f"world preset: open | gate (default {default.format('open')})")
    p.add_argument("--max-steps", type=count, default=None, help=f"episode step limit (default {default.format(1000)})")
    _add_set_arg(p)


def _add_log_dir(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--log-dir", default=None, metavar="DIR", help="learning curves (CSV + TensorBoard) here (default: OUT/logs)"
    )


def _add_bc_args(p: argparse.ArgumentParser) -> None:
    """The flags of a BC fit (``train bc``, and each round of ``train dagger``)."""
    p.add_argument("--demos", required=True, help="demonstrations .npz or minari:DATASET_ID")
    p.add_argument("--out", required=True, help="checkpoint directory")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--epochs", type=count, default=None, help="training epochs (default: BCConfig's)")
    p.add_argument("--lr", type=positive_float, default=None, help="learning rate (default: the variant's)")
    p.add_argument(
        "--variant",
        choices=("paper", "library"),
        default="paper",
        help="paper: the paper's DNN (SGD); library: AdamW, standardised observations, "
        "validation-selected weights (default %(default)s)",
    )
    p.add_argument(
        "--per-dog",
        action="store_true",
        help="one network shared by the dogs, fitted on each dog's row (plays in the PettingZoo parallel_env)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_log_dir(p)
    _add_set_arg(p, "it trains in the demonstrations' world, so they must have been recorded with it")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="shepherd-phys", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("simulate", help="run episodes of a policy and print a summary")
    p.add_argument("--policy", default="strombom", help="planner | strombom | multi | random (default %(default)s)")
    _add_env_args(p)
    p.add_argument("--dogs", type=count, default=None, help="number of dogs (policies multi and random; default 1)")
    p.add_argument("--episodes", type=count, default=20, help="number of episodes (default %(default)s)")
    p.add_argument("--seed", type=seed, default=1000, help="seed of the first episode (default %(default)s)")
    p.add_argument("--video", default=None, help="record the first episode to this MP4 file")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(handler="shepherd_cli.commands:simulate")

    p = sub.add_parser("demos", help="record demonstrations to an .npz file")
    p.add_argument("--episodes", type=count, default=20, help="number of episodes (default %(default)s)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the first episode (default %(default)s)")
    p.add_argument("--out", required=True, help="output .npz path")
    p.add_argument("--policy", default="planner", help="demonstrator policy spec (default %(default)s)")
    p.add_argument(
        "--minari",
        default=None,
        metavar="DATASET_ID",
        help="also export the episodes as this local Minari dataset (e.g. shepherd/planner-v0)",
    )
    _add_env_args(p)
    p.set_defaults(handler="shepherd_cli.commands:demos", out_kind="npz")

    train = sub.add_parser("train", help="train an agent").add_subparsers(dest="algo", required=True, metavar="ALGO")
    p = train.add_parser("bc", help="behavioural cloning (the paper's DNN, or as an imitation library trains it)")
    _add_bc_args(p)
    p.set_defaults(handler="shepherd_cli.commands:train_bc", out_kind="checkpoint")

    p = train.add_parser(
        "dagger", help="DAgger: BC that asks its (built-in) demonstrator about the states the policy reaches"
    )
    _add_bc_args(p)
    p.add_argument("--rounds", type=natural, default=None, help="rounds after the first BC fit (default 4)")
    p.add_argument("--episodes", type=count, default=None, help="labelled rollouts per round (default 20)")
    p.add_argument(
        "--mc-episodes", type=count, default=None, help="validation episodes that pick the round (default 20)"
    )
    p.set_defaults(handler="shepherd_cli.commands:train_dagger", out_kind="checkpoint")

    p = train.add_parser("ddpg", help="DDPG on the env's hand-designed reward")
    p.add_argument("--out", required=True, help="checkpoint directory")
    p.add_argument("--steps", type=count, default=None, help="total environment steps (default: DDPGConfig's)")
    p.add_argument("--seed", type=seed, default=None, help="seed (default 0; with --resume: the checkpoint's)")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue from the checkpoint in --out, with its env and seed (differing flags are refused)",
    )
    _add_env_args(p, default="{}; with --resume: the checkpoint's")
    _add_log_dir(p)
    p.set_defaults(handler="shepherd_cli.commands:train_ddpg", out_kind="checkpoint")

    p = train.add_parser("al-irl", help="hybrid apprenticeship learning via IRL (Algorithm 1)")
    p.add_argument("--demos", required=True, help="demonstrations .npz or minari:DATASET_ID")
    p.add_argument("--out", required=True, help="checkpoint directory")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    variant = p.add_mutually_exclusive_group()
    variant.add_argument("--pure", action="store_true", help="the paper's pure variant: no BC init, no warm start")
    variant.add_argument(
        "--es",
        action="store_true",
        help="evolution strategies as the RL step, with the goal feature (ALIRLConfig.evolution; not the paper's)",
    )
    p.add_argument("--bc", default=None, metavar="DIR", help="start from this BC checkpoint instead of training one")
    p.add_argument("--iterations", type=count, default=None, help="maximum IRL iterations (default: ALIRLConfig's)")
    p.add_argument("--ddpg-steps", type=count, default=None, help="DDPG steps per iteration (default: ALIRLConfig's)")
    p.add_argument("--mc-episodes", type=count, default=None, help="Monte-Carlo episodes per mu estimate")
    p.add_argument(
        "--pre-activation-weight",
        type=non_negative_float,
        default=None,
        metavar="LAMBDA",
        help="penalty LAMBDA * mean ||u||^2 on the DDPG actor's pre-tanh outputs (default: 0, off; NOTES.md)",
    )
    p.add_argument(
        "--background-radius",
        type=non_negative_float,
        default=None,
        metavar="R",
        help="a background feature for states farther than about R sigma from every RBF centre "
        "(default: ALIRLConfig's; 0: none; NOTES.md)",
    )
    p.add_argument(
        "--no-background-feature",
        dest="background_feature",
        action="store_false",
        default=None,
        help="with --background-radius: drop the background's feature, so far states get features near 0",
    )
    p.add_argument("--log", default=None, metavar="PATH.json", help="write the per-iteration log here")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    _add_log_dir(p)
    _add_set_arg(p, "it trains in the demonstrations' world, so they must have been recorded with it")
    p.set_defaults(handler="shepherd_cli.commands:train_al_irl", out_kind="checkpoint")

    p = sub.add_parser("evaluate", help="evaluate a policy on test episodes (Table III columns)")
    p.add_argument(
        "--policy",
        required=True,
        help="planner | strombom | multi | random | bc:DIR | dagger:DIR | ddpg:DIR | al-irl:DIR",
    )
    p.add_argument("--episodes", type=count, default=50)
    p.add_argument("--seed", type=seed, default=5000)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--video", default=None, help="record the first episode to this MP4 file")
    _add_env_args(p, default="the checkpoint's, else {}")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(handler="shepherd_cli.commands:evaluate")

    p = sub.add_parser("reproduce", help="the whole paper end to end over training seeds, with report.md")
    p.add_argument("--out", default="renders/reproduce", help="output directory (default %(default)s)")
    p.add_argument("--quick", action="store_true", help="a smoke run with tiny budgets")
    p.add_argument(
        "--seeds",
        type=training_seeds,
        default=None,
        metavar="K",
        help="train every learned row with training seeds 0..K-1 (default 5; --quick: 2)",
    )
    p.add_argument(
        "--rows",
        nargs="+",
        default=None,
        metavar="ROW",
        help="run only these rows of Table III (demonstrator strombom bc bc-library ddpg ddpg-paper al-irl "
        "al-irl-pure, and dagger and al-irl-es, only when asked; the demonstrator always runs; default: all but "
        "those two)",
    )
    p.add_argument("--preset", default=None, help="world preset of the demonstrations: open | gate (default open)")
    p.add_argument("--workers", type=count, default=None, help="Ray workers, tasks at once (default: one per core)")
    p.add_argument(
        "--address", default=None, metavar="HEAD:PORT", help="run the tasks on this Ray cluster (a trusted network)"
    )
    p.add_argument(
        "--demos", default=None, help="use these demonstrations, .npz or minari:DATASET_ID (e.g. human ones)"
    )
    p.add_argument(
        "--demo-episodes",
        type=count,
        default=None,
        metavar="N",
        help="record N demonstration episodes (default 20, the paper's; --quick: 3); not with --demos",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    _add_set_arg(p, "the world the demonstrations are recorded in (with --demos: must be theirs)")
    p.set_defaults(handler="shepherd_cli.commands:reproduce", out_kind="folder")

    p = sub.add_parser("sweep", help="run a grid of experiments on Ray into one table and plots")
    p.add_argument("spec", nargs="?", default=None, help="spec file (TOML); the flags below add to or override it")
    p.add_argument("--out", required=True, help="output folder (new, empty, or a previous sweep's to resume)")
    p.add_argument("--job", default=None, help="simulate | evaluate | al_irl")
    p.add_argument("--grid", action="append", default=[], metavar="FIELD=V,V,...", help="vary a field")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=V", help="fix a field")
    p.add_argument("--seeds", default=None, help="FIRST-LAST or S,S,... (replaces the spec's seeds)")
    p.add_argument("--address", default=None, help="attach to this Ray cluster instead of starting a local one")
    p.add_argument("--max-cells", type=int, default=None, help="run at most this many unfinished (cell, seed) pairs")
    p.add_argument("--dry-run", action="store_true", help="check the spec and the folder, count the work, run nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler="shepherd_cli.commands:sweep")

    p = sub.add_parser("teleop", help="herd the flock yourself and record demonstrations")
    p.add_argument("--episodes", type=count, default=20)
    p.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="seed of the first episode; a file that holds it continues at its next unused seed",
    )
    p.add_argument("--out", required=True, help="demonstrations .npz (extended if it exists)")
    p.add_argument(
        "--dogs", type=count, default=None, help="number of dogs: you steer dog 0, the others follow multi (default 1)"
    )
    p.add_argument(
        "--hz", type=positive_float, default=10.0, help="env steps per second, 0.1 to 100 (default %(default)s)"
    )
    _add_env_args(p)
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.set_defaults(handler="shepherd_cli.commands:teleop", out_kind="npz")
    return parser


def preflight(args: argparse.Namespace) -> None:
    """Check the output paths a command will write (``--out``, ``--video``, ``--log``) before it
    starts, so a path that cannot be written never costs a finished run; ``ValueError`` if not."""
    from shepherd_phys.fileio import check_writable_file, check_writable_folder

    out_kind = getattr(args, "out_kind", None)
    if out_kind == "checkpoint":
        from agents.checkpoint import check_checkpoint_dir

        check_checkpoint_dir(args.out)
    elif out_kind == "npz":
        check_writable_file(args.out, ".npz", what="--out")
    elif out_kind == "folder":
        check_writable_folder(args.out, what="--out")
    if getattr(args, "video", None):
        from shepherd_phys.video import check_video_path

        check_video_path(args.video)
    if getattr(args, "log", None):
        check_writable_file(args.log, ".json", what="--log")
    if getattr(args, "log_dir", None):
        check_writable_folder(args.log_dir, what="--log-dir")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, check it, run the command. Bad input (``ValueError``) and unusable paths
    (``OSError``) end in one line on stderr and exit code 2; anything else is a bug and raises."""
    args = build_parser().parse_args(argv)
    module_name, func_name = args.handler.split(":")
    command = " ".join(filter(None, (args.command, getattr(args, "algo", None))))
    try:
        preflight(args)
        handler: Callable[[argparse.Namespace], int | None] = getattr(importlib.import_module(module_name), func_name)
        return int(handler(args) or 0)
    except (ValueError, OSError) as exc:  # bad input, or a path that cannot be read or written
        print(f"shepherd-phys {command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"shepherd-phys {command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
