"""DAgger: behavioural cloning that asks its demonstrator about the states its own policy reaches.

BC learns the demonstrator's states only; a cloned policy that drifts off them meets states it
never saw (two cloned dogs at N = 50 end a median 73 units from the flock, NOTES.md). DAgger
(Ross, Gordon and Bagnell, "A Reduction of Imitation Learning and Structured Prediction to
No-Regret Online Learning", AISTATS 2011, Algorithm 3.1 with beta = 0 after the first policy):

1. round 0: BC (``agents.bc``) on the demonstrations;
2. each round r = 1..R: run the current policy for ``episodes`` episodes; at every state it
   visits, the demonstrator (a built-in policy, which can be asked anywhere) gives the action it
   would take there; these (state, demonstrator's action) pairs join the data, and BC is fitted
   again, afresh, on all of it;
3. the returned policy is the round that scores best on ``mc_episodes`` validation episodes
   (highest success rate, then fewest mean steps), as Ross et al. pick the best policy on
   validation. Those seeds (``mc_seed`` + 1000 s ..) and the rollouts' (``rollout_seed`` +
   1000 s ..) are disjoint from the demonstration (0..) and test (5000..) seeds.

The policy is the demonstrator's actions at the learner's states, so it can at best equal the
demonstrator; DAgger fixes BC's drift, it is not a way to beat it. With ``bc.per_dog`` the policy
is one network shared by the dogs, fitted on each dog's row (``agents.bc``). Deterministic under
``seed``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from agents.bc import BCConfig, BCResult, train_bc
from agents.data.demonstrations import Demonstrations
from agents.evaluation.metrics import evaluate
from agents.logger import Logger, NullLogger
from agents.multi_dog import SharedActorPolicy
from agents.rl.networks import ActorPolicy
from agents.seeding import check_training_seed
from shepherd_phys.builtin import BUILTIN_POLICIES, builtin_policy
from shepherd_phys.config import check_dataclass_fields
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.policies import Policy
from shepherd_phys.rollout import Episode, run_episode

SEEDS_PER_TRAINING_SEED = 1000
"""Rollout and validation seeds of one training seed: ``rounds * episodes`` and ``mc_episodes`` at most."""


@dataclass(frozen=True)
class DAggerConfig:
    """Rounds, rollouts and validation of DAgger; ``bc`` fits each round's policy."""

    bc: BCConfig = field(default_factory=BCConfig)
    rounds: int = 4
    """Rounds after the first BC fit, each adding ``episodes`` labelled rollouts."""
    episodes: int = 20
    """Rollouts of the current policy per round."""
    mc_episodes: int = 20
    """Validation episodes that score each round's policy (the returned one is the best)."""
    rollout_seed: int = 30_000
    """First seed of the rollouts (training seed s: + 1000 s)."""
    mc_seed: int = 40_000
    """First seed of the validation episodes (training seed s: + 1000 s)."""
    seed: int = 0
    """The training seed the rollout and validation seeds follow."""

    def __post_init__(self) -> None:
        if not isinstance(self.bc, BCConfig):
            raise ValueError(f"DAggerConfig.bc must be a BCConfig, got {self.bc!r}")
        check_dataclass_fields(
            self,
            "DAggerConfig",
            ints={"rounds": 0, "episodes": 1, "mc_episodes": 1, "rollout_seed": 0, "mc_seed": 0, "seed": 0},
            checked_by_caller=("bc",),
        )
        if self.rounds * self.episodes > SEEDS_PER_TRAINING_SEED or self.mc_episodes > SEEDS_PER_TRAINING_SEED:
            raise ValueError(
                f"DAggerConfig: rounds x episodes ({self.rounds * self.episodes}) and mc_episodes "
                f"({self.mc_episodes}) must each be at most {SEEDS_PER_TRAINING_SEED}, so training seeds' episodes "
                "do not overlap"
            )

    @property
    def first_rollout_seed(self) -> int:
        """The seed of round 1's first rollout (round r's follow at ``episodes`` apart)."""
        return self.rollout_seed + SEEDS_PER_TRAINING_SEED * self.seed

    @property
    def first_mc_seed(self) -> int:
        """The seed of the first validation episode."""
        return self.mc_seed + SEEDS_PER_TRAINING_SEED * self.seed

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "bc": self.bc.to_dict()}

    def with_seed(self, s: int) -> DAggerConfig:
        """This config for training seed ``s``: BC's seed and the rollout and validation seeds move with it."""
        s = check_training_seed(s)
        return dataclasses.replace(self, seed=self.seed + s, bc=self.bc.with_seed(s))


@dataclass
class DAggerResult:
    """The chosen round's BC fit and every round's account."""

    bc: BCResult
    """The chosen round's fit (its actor is the policy)."""
    chosen: int
    """The chosen round (0: the BC start)."""
    rounds: list[dict[str, Any]]
    """Per round: pairs fitted on, validation success rate and mean steps, rollout success rate."""
    demos: Demonstrations
    """All the data: the demonstrations and every round's labelled rollouts."""


class _Labelling:
    """Acts with ``learner``; records, at every state, what ``demonstrator`` would do there."""

    def __init__(self, learner: Policy, demonstrator: Policy) -> None:
        self.name = learner.name
        self.learner, self.demonstrator = learner, demonstrator
        self.labels: list[np.ndarray] = []

    def reset(self, seed: int | None = None) -> None:
        self.learner.reset(seed)
        self.demonstrator.reset(seed)
        self.labels = []

    def act(self, obs: np.ndarray, env: ShepherdEnv) -> np.ndarray:
        self.labels.append(np.asarray(self.demonstrator.act(obs, env), dtype=np.float32))
        return self.learner.act(obs, env)


def demonstrator_of(demos: Demonstrations) -> Policy:
    """The built-in policy that recorded ``demos``; ``ValueError`` for one DAgger cannot ask (a person)."""
    name = demos.policy_name
    if name not in BUILTIN_POLICIES or name == "random":
        raise ValueError(
            f"DAgger asks the demonstrator about new states, so it needs demonstrations of a built-in policy "
            f"({', '.join(p for p in BUILTIN_POLICIES if p != 'random')}); these are from {name!r}"
        )
    return builtin_policy(name, demos.env_config())


def as_policy(fit: BCResult, per_dog: bool) -> Policy:
    """A fitted actor as the policy of the Gymnasium env (row by row when shared by the dogs)."""
    return SharedActorPolicy(fit.actor, name="dagger") if per_dog else ActorPolicy(fit.actor, name="dagger")


def labelled_rollouts(
    policy: Policy, demonstrator: Policy, env_config: Any, n: int, seed: int
) -> tuple[list[Episode], float]:
    """``n`` episodes of ``policy`` on seeds ``seed..``, their actions replaced by the demonstrator's at
    each visited state; and the policy's own success rate on them."""
    labelling = _Labelling(policy, demonstrator)
    env = ShepherdEnv(env_config)
    episodes, successes = [], []
    try:
        for k in range(n):
            played = run_episode(env, labelling, seed + k)
            successes.append(played.success)
            episodes.append(dataclasses.replace(played, actions=np.stack(labelling.labels)))
    finally:
        env.close()
    return episodes, float(np.mean(successes))


def train_dagger(
    demos: Demonstrations, cfg: DAggerConfig = DAggerConfig(), progress: bool = True, logger: Logger | None = None
) -> DAggerResult:
    """Run DAgger from ``demos`` (module docstring); ``logger`` receives ``dagger/*`` per round."""
    logger = logger or NullLogger()
    demonstrator = demonstrator_of(demos)
    env_config = demos.env_config()
    data, rounds, fits = demos, [], []
    for r in tqdm(range(cfg.rounds + 1), desc="dagger", disable=not progress):
        rollout_success = None
        if r > 0:
            seed = cfg.first_rollout_seed + (r - 1) * cfg.episodes
            new, rollout_success = labelled_rollouts(
                as_policy(fits[-1], cfg.bc.per_dog), demonstrator, env_config, cfg.episodes, seed
            )
            data = data.extend(new)
        fits.append(train_bc(data, cfg.bc, progress=False))
        check = evaluate(
            as_policy(fits[-1], cfg.bc.per_dog), env_config, cfg.mc_episodes, cfg.first_mc_seed, progress=False
        )
        rounds.append(
            {
                "round": r,
                "pairs": data.n_samples,
                "validation_success": check.success_rate,
                "validation_steps": float(check.steps.mean()),
                "rollout_success": rollout_success,
            }
        )
        for name in ("pairs", "validation_success", "validation_steps"):
            logger.scalar(f"dagger/{name}", rounds[-1][name], r)
        if rollout_success is not None:
            logger.scalar("dagger/rollout_success", rollout_success, r)
    chosen = max(range(len(rounds)), key=lambda i: (rounds[i]["validation_success"], -rounds[i]["validation_steps"]))
    return DAggerResult(bc=fits[chosen], chosen=chosen, rounds=rounds, demos=data)


def save_dagger(directory: str | Path, result: DAggerResult, cfg: DAggerConfig, demos: Demonstrations) -> None:
    """Write a kind "dagger" checkpoint: the chosen actor, the per-round account and the config."""
    from agents.checkpoint import save_checkpoint

    meta: dict[str, Any] = {
        "env_config": demos.metadata["env_config"],
        "network": result.bc.actor.network_spec(),
        "config": cfg.to_dict(),
        "demonstrations": {"episodes": demos.n_episodes, "samples": demos.n_samples, "policy": demos.policy_name},
        "chosen_round": result.chosen,
        "rounds": result.rounds,
    }
    save_checkpoint(directory, "dagger", meta, tensors={"actor": result.bc.actor.state_dict()})
