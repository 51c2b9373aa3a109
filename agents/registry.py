"""The algorithms that train a policy, one entry per checkpoint kind: the one door to training.

Every caller (``shepherd-phys train``, ``reproduce``, ``sweep``, the benchmarks) trains through
``algorithm(kind).train(cfg.with_seed(s), data, out, logger)``: ``data`` is the demonstrations for
an algorithm that learns from them (``needs_demos``) and the env config otherwise; the run leaves
its checkpoint in ``out`` (saved with ``agents.checkpoint.save_checkpoint`` under the entry's kind)
and returns a ``TrainResult``. Progress goes to the ``agents.logger.Logger`` (learning curves and
lines for a person), never to stdout. An entry also says how a checkpoint of its kind is loaded
back and which policy it holds, so an algorithm is added here once, plus its flags in
``shepherd_cli``. Every part is imported when it is used: reading the registry imports no torch.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from agents.logger import Logger, NullLogger

if TYPE_CHECKING:
    from agents.bc import BCConfig
    from agents.dagger import DAggerConfig
    from agents.data.demonstrations import Demonstrations
    from agents.irl.al_irl import ALIRLConfig
    from agents.rl.ddpg import DDPG, DDPGConfig
    from agents.rl.networks import Actor, ActorPolicy
    from shepherd_phys.config import ShepherdConfig


@dataclass(frozen=True)
class TrainResult:
    """What a training run returns: where its checkpoint is, what it did, and the algorithm's own result."""

    kind: str
    checkpoint: Path
    summary: dict[str, Any]
    """JSON-able account of the run (its curves and choices; ``summary["text"]``: one line)."""
    seconds: float
    """Wall time of this call."""
    native: Any
    """The algorithm's own result (``BCResult``, the ``DDPG`` agent, ``ALIRLResult``)."""

    def policy(self) -> ActorPolicy:
        """The trained policy, as stored in the checkpoint."""
        return algorithm(self.kind).policy(self.checkpoint)


@dataclass(frozen=True)
class Algorithm:
    """One trainable algorithm under its checkpoint kind."""

    kind: str
    """The checkpoint kind: also ``train KIND`` on the command line and the policy spec ``KIND:DIR``."""
    description: str
    """One line for help texts."""
    needs_demos: bool
    """Whether training reads demonstrations (else it learns from the env config alone)."""
    config: Callable[[], type]
    """The config class (its defaults are the algorithm's; ``with_seed(s)`` moves its seeds)."""
    run: Callable[..., tuple[Any, dict[str, Any]]]
    """``run(cfg, data, out, logger, progress, **options)`` -> (native result, summary)."""
    load: Callable[[str | Path], Any]
    """What a checkpoint of this kind restores (the actor network; a resumable agent for DDPG)."""

    def train(
        self,
        cfg: Any,
        data: Demonstrations | ShepherdConfig,
        out: str | Path,
        logger: Logger | None = None,
        *,
        progress: bool = False,
        **options: Any,
    ) -> TrainResult:
        """Train with ``cfg`` on ``data`` into the checkpoint ``out``; progress to ``logger``."""
        if not isinstance(cfg, self.config()):
            raise ValueError(f"{self.kind}: expected a {self.config().__name__}, got {type(cfg).__name__}")
        t0 = time.perf_counter()
        native, summary = self.run(cfg, data, Path(out), logger or NullLogger(), progress, **options)
        return TrainResult(self.kind, Path(out), summary, time.perf_counter() - t0, native)

    def policy(self, directory: str | Path) -> ActorPolicy:
        """The deterministic policy of a checkpoint of this kind: every kind stores its actor network
        (``network`` block and ``actor.pt``)."""
        from agents.rl.ddpg import load_actor
        from agents.rl.networks import ActorPolicy

        actor = load_actor(directory, expected_kind=self.kind)
        actor.eval()
        return ActorPolicy(actor, name=self.kind)


# -- behavioural cloning --------------------------------------------------------------------------


def _bc_config() -> type[BCConfig]:
    from agents.bc import BCConfig

    return BCConfig


def _run_bc(
    cfg: BCConfig, demos: Demonstrations, out: Path, logger: Logger, progress: bool
) -> tuple[Any, dict[str, Any]]:
    from agents.bc import save_bc, train_bc

    result = train_bc(demos, cfg, progress=progress, logger=logger)
    save_bc(out, result, cfg, demos)
    kept = (
        f", kept epoch {result.best_epoch} (validation MSE {result.val_losses[result.best_epoch]:.4f})"
        if result.val_losses is not None
        else ""
    )
    summary = {
        "epochs": len(result.losses),
        "losses": result.losses.tolist(),
        "val_losses": None if result.val_losses is None else result.val_losses.tolist(),
        "seconds": result.seconds,
        "text": f"{len(result.losses)} epochs ({cfg.variant} variant, lr {cfg.lr:g}, batch {cfg.batch_size}) on "
        f"{demos.n_samples} pairs in {result.seconds:.1f} s, MSE {result.losses[0]:.4f} → {result.losses[-1]:.4f}"
        f"{kept}",
    }
    return result, summary


def _load_bc(directory: str | Path) -> Actor:
    from agents.rl.ddpg import load_actor

    return load_actor(directory, expected_kind="bc")


# -- DAgger ---------------------------------------------------------------------------------------


def _dagger_config() -> type[DAggerConfig]:
    from agents.dagger import DAggerConfig

    return DAggerConfig


def _run_dagger(
    cfg: DAggerConfig, demos: Demonstrations, out: Path, logger: Logger, progress: bool
) -> tuple[Any, dict[str, Any]]:
    from agents.dagger import save_dagger, train_dagger

    result = train_dagger(demos, cfg, progress=progress, logger=logger)
    save_dagger(out, result, cfg, demos)
    chosen = result.rounds[result.chosen]
    summary = {
        "rounds": result.rounds,
        "chosen": result.chosen,
        "text": f"{cfg.rounds} rounds of {cfg.episodes} labelled rollouts ({result.rounds[-1]['pairs']} pairs in "
        f"all, {'one network shared by the dogs' if cfg.bc.per_dog else 'centralised'}); returned round "
        f"{result.chosen} (validation success {chosen['validation_success']:.0%}, "
        f"{chosen['validation_steps']:.1f} steps, on seeds {cfg.first_mc_seed}..)",
    }
    return result, summary


def _load_dagger(directory: str | Path) -> Actor:
    from agents.rl.ddpg import load_actor

    return load_actor(directory, expected_kind="dagger")


# -- DDPG -----------------------------------------------------------------------------------------


def _ddpg_config() -> type[DDPGConfig]:
    from agents.rl.ddpg import DDPGConfig

    return DDPGConfig


def _run_ddpg(
    cfg: DDPGConfig,
    env_config: ShepherdConfig,
    out: Path,
    logger: Logger,
    progress: bool,
    steps: int | None = None,
    agent: DDPG | None = None,
) -> tuple[DDPG, dict[str, Any]]:
    """Train until ``steps`` env steps in all (default ``cfg.total_steps``), continuing ``agent`` (the
    checkpoint in ``out``, loaded by the caller, with its own config and world) if given.
    Checkpoints into ``out`` as it goes."""
    from agents.rl.ddpg import DDPG

    agent = DDPG(env_config, cfg) if agent is None else agent
    total = steps if steps is not None else agent.cfg.total_steps
    agent.learn(max(0, total - agent.global_step), progress=progress, checkpoint_dir=out, logger=logger)
    log = agent.log
    last = log.episode_successes[-20:]
    rate = sum(last) / len(last) if last else 0.0
    speed = log.steps / log.wall_time if log.wall_time > 0 else 0.0
    summary = {
        "steps": agent.global_step,
        "episodes": agent.episodes,
        "steps_per_second": speed,
        "train_success_last_20": rate,
        "text": f"{agent.global_step} env steps ({agent.episodes} episodes, {speed:.0f} steps/s) on the env's "
        f"Algorithm-2 reward; training success over the last {len(last)} episodes {rate:.0%}",
    }
    return agent, summary


def _load_ddpg(directory: str | Path) -> DDPG:
    from agents.rl.ddpg import DDPG

    return DDPG.load(directory)


# -- apprenticeship learning via IRL --------------------------------------------------------------


def _al_irl_config() -> type[ALIRLConfig]:
    from agents.irl.al_irl import ALIRLConfig

    return ALIRLConfig


def _run_al_irl(
    cfg: ALIRLConfig,
    demos: Demonstrations,
    out: Path,
    logger: Logger,
    progress: bool,
    bc_actor: dict | None = None,
    log_path: str | Path | None = None,
) -> tuple[Any, dict[str, Any]]:
    """Algorithm 1, resuming a checkpoint of the same config in ``out``."""
    from agents.irl.al_irl import train_al_irl

    result = train_al_irl(demos, cfg, out, progress=progress, bc_actor=bc_actor, log_path=log_path, logger=logger)
    return result, al_irl_summary(result, cfg)


def al_irl_summary(al: Any, cfg: ALIRLConfig) -> dict[str, Any]:
    """An AL-IRL run in numbers and words: t per iteration, the chosen iteration and its Monte-Carlo stats."""
    iterations = len(al.t) - 1
    init = "actor from BC (the paper's DNN)" if cfg.bc_init else "random actor"
    chosen = al.stats[al.chosen]
    guard = " among those as successful as the starting actor" if cfg.success_guard else ""
    goal = ", the goal as its own feature" if cfg.goal_feature else ""
    if cfg.rl_step == "es":
        es = cfg.es
        step = (
            f"{es.iterations} ES iterations ({2 * es.pairs + 1} actors on {es.episodes} shared episodes, "
            f"σ = {es.sigma:g}, {init}, each from the policy chosen so far; the centre, every "
            f"{es.snapshot_every} iterations, with the largest w·μ{guard}{goal})"
        )
    else:
        snapshots = (
            f", the snapshot (every {cfg.snapshot_every} steps) with the largest w·μ{guard}"
            if cfg.snapshot_every
            else ""
        )
        step = (
            f"{cfg.ddpg_steps} DDPG steps ({init}, "
            f"{'warm start across iterations' if cfg.warm_start else 'fresh DDPG each iteration'}{snapshots}{goal})"
        )
    closest = min(range(1, len(al.distances)), key=al.distances.__getitem__)
    if cfg.selection_margin == 0 or al.chosen == closest:
        choice = f"its μ is the closest to μ_E: distance {al.distances[al.chosen]:.3f}"
    else:
        choice = (
            f"distance {al.distances[al.chosen]:.3f} to μ_E, within the margin {cfg.selection_margin:g} of the "
            f"closest (iteration {closest}, {al.distances[closest]:.3f}), and the most successful, then fastest, "
            "in Monte Carlo"
        )
    mc_last = cfg.mc_seed + cfg.mc_episodes - 1
    return {
        "t": list(al.t),
        "epsilon": cfg.epsilon,
        "chosen": al.chosen,
        "distances": list(al.distances),
        "history": al.stats,
        "mc_seeds": [cfg.mc_seed, mc_last],
        "rl_seed": cfg.es.seed if cfg.rl_step == "es" else cfg.ddpg.seed,
        "seconds": al.wall_time,
        "stop_reason": al.stop_reason,
        "text": (
            f"K = {cfg.k} RBF features, ε = {cfg.epsilon:g}; {iterations} iterations of {step}, "
            f"μ(π) from {cfg.mc_episodes} Monte-Carlo episodes (seeds {cfg.mc_seed}..{mc_last}); "
            f"stopped: {al.stop_reason}; returned iteration {al.chosen} ({choice}; Monte-Carlo success "
            f"{chosen['success_rate']:.0%}, {chosen['mean_steps']:.1f} steps)"
        ),
    }


def _load_al_irl(directory: str | Path) -> Actor:
    from agents.rl.ddpg import load_actor

    return load_actor(directory, expected_kind="al-irl")


# -- the registry ---------------------------------------------------------------------------------

ALGORITHMS: dict[str, Algorithm] = {
    a.kind: a
    for a in (
        Algorithm(
            "bc",
            "behavioural cloning (the paper's DNN, or as an imitation library trains it)",
            needs_demos=True,
            config=_bc_config,
            run=_run_bc,
            load=_load_bc,
        ),
        Algorithm(
            "dagger",
            "DAgger: behavioural cloning that asks its (built-in) demonstrator about the states it reaches",
            needs_demos=True,
            config=_dagger_config,
            run=_run_dagger,
            load=_load_dagger,
        ),
        Algorithm(
            "ddpg",
            "DDPG on the env's hand-designed reward",
            needs_demos=False,
            config=_ddpg_config,
            run=_run_ddpg,
            load=_load_ddpg,
        ),
        Algorithm(
            "al-irl",
            "hybrid apprenticeship learning via IRL (Algorithm 1)",
            needs_demos=True,
            config=_al_irl_config,
            run=_run_al_irl,
            load=_load_al_irl,
        ),
    )
}
"""Every algorithm by kind."""

KINDS: tuple[str, ...] = tuple(ALGORITHMS)
"""The checkpoint kinds, in registry order."""


def algorithm(kind: str) -> Algorithm:
    """The entry of ``kind``; ``ValueError`` naming the known kinds otherwise."""
    try:
        return ALGORITHMS[kind]
    except (KeyError, TypeError):
        raise ValueError(f"unknown algorithm {kind!r}; known: {', '.join(KINDS)}") from None
