"""Hybrid apprenticeship learning via IRL (the paper's Algorithm 1): K-means + RBF features,
Abbeel-Ng projection, DDPG as the RL step.

Loop: fit phi on the demonstration states; mu_E by Eq. 22; pi_0 = a uniformly random policy
and mu_0 by Monte Carlo; theta = mu_E - mu_bar, t = ||mu_E - mu_bar|| (``agents.irl.projection``).
While t > epsilon and iterations remain: DDPG on R(s') = w . phi(s') with w = theta / ||theta||
(scaling a reward does not change its optimal policy, and a unit-norm w keeps the critic's
targets on one scale while t shrinks), estimate mu(pi_i) by Monte Carlo, project, log t.

The returned policy: the pure variant returns the iteration whose Monte-Carlo mu is closest to
mu_E (Abbeel and Ng's "pick the policy nearest the expert", without the convex-mixture step);
the hybrid returns, among the iterations within ``selection_margin`` (epsilon) of the closest
mu, the one that succeeds most often and fastest in its Monte-Carlo episodes (Abbeel and Ng
leave that pick to the designer who examines the candidates).

Features: normalised RBFs by default (``normalised_features``; ``agents.irl.features``): every
state's K features sum to 1, so mu is a discounted occupancy over the K centres and a state far
from every demonstrated state takes the features of its nearest centres. With plain Gaussians
such a state has phi ~ 0: the random pi_0's states, where the dog drifts far from the flock, are
then invisible in mu_0, and the reward is ~0 on nearly everything a random-actor DDPG visits.

Absorbing goal: success terminates an episode. R = w . phi is positive on expert-like states,
so with a plain terminal (no value after success) the agent would rather keep collecting
reward than finish. We treat the goal as absorbing, as Eq. 21 does (the sum runs to infinity):
by default the flock stays in s_T, the terminal transition earns R(s_T) / (1 - gamma) and
``agents.irl.feature_expectations`` adds the same tail to every successful episode's mu; with
``goal_feature`` the absorbing goal is a state with its own feature instead. theta . mu is then
an affine function of the value DDPG maximises (R is paid on s', mu counts s_0 too).

Defaults (the hybrid): ``bc_init=True`` (the actor starts from behavioural cloning),
``warm_start=True`` (one DDPG agent carries its actor, critic and replay memory from iteration
to iteration; only the reward changes, recomputed from stored states), a critic warm-up with
the actor frozen at the start of every iteration (a fresh critic's gradients would otherwise
wreck the BC actor), little exploration (epsilon 0.1, Gaussian noise 0.1), actor lr 3e-5, and
pi_i = the Monte-Carlo-best snapshot on w . mu that keeps the starting actor's success rate
(``ALIRLConfig.snapshot_every``). ``noise_floor`` measures ||mu_E - mu|| for the demonstrator
itself, the level below which t cannot be expected to fall.

The paper's pure variant is ``ALIRLConfig.pure()`` (``--pure``): random actor, a fresh DDPG per
iteration with the paper's epsilon schedule; each DDPG's replay memory starts with the
demonstrations' transitions (``demo_replay``). Its absorbing goal has its own feature
(``goal_feature``): with the tail on phi(s_T) every policy's normalised-RBF mu sums to
1 / (1 - gamma), finishing is worth exactly as much as lingering on expert-like states, and
neither the reward nor ||mu_E - mu|| sees how fast the task is done; the goal feature makes the
discounted time spent at the goal a coordinate of mu. Its RL step returns the snapshot with the
largest w . mu (``snapshot_every``, ``success_guard=False``): a DDPG run from a random actor
reaches good policies and drifts away from them again, so the last actor is an arbitrary one.

``ALIRLConfig(rl_step="es")`` replaces DDPG by evolution strategies on the same objective, w . mu
per episode (``ALIRL.es_step``; ``agents.rl.es`` says why): no critic, so a step from the BC start
cannot lose the task the way DDPG's first actor updates do (NOTES.md, session 9).

``ALIRL`` runs the algorithm as steps, one method each, in the order ``ALIRL.train`` calls them;
``train_al_irl`` is the entry point. Progress goes to an ``agents.logger.Logger``: a line per
iteration and the ``al_irl/...`` scalars at step i (0 for pi_0); nothing is printed.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from agents.bc import BCConfig, train_bc
from agents.checkpoint import check_fits, checked_array, has_checkpoint, load_checkpoint, save_checkpoint
from agents.data.demonstrations import Demonstrations
from agents.irl.feature_expectations import (
    discounted_feature_sum,
    feature_expectations,
    policy_feature_expectations,
)
from agents.irl.features import RBFFeatureMap, check_background_radius
from agents.irl.projection import projection_init, projection_step
from agents.irl.selection import SnapshotSelection, chosen_iteration
from agents.logger import Logger, NullLogger
from agents.rl.ddpg import DDPG, DDPGConfig
from agents.rl.es import Episodes, ESConfig, EvolutionStrategy
from agents.rl.networks import Actor, ActorPolicy, Critic
from agents.rl.rewards import LinearFeatureReward, RewardFunction
from agents.seeding import check_training_seed
from shepherd_phys.config import check_dataclass_fields, check_real
from shepherd_phys.fileio import write_json_atomic
from shepherd_phys.layout import ObservationLayout
from shepherd_phys.policies import RandomPolicy
from shepherd_phys.rollout import summarise

RL_STEPS = ("ddpg", "es")
"""The RL steps ``ALIRLConfig.rl_step`` names."""


def _default_ddpg() -> DDPGConfig:
    return DDPGConfig.paper(
        learning_starts=500,
        epsilon_start=0.1,
        epsilon_decay=0.99,
        epsilon_min=0.02,
        noise_std=0.1,
        critic_lr=1e-3,
        actor_lr=3e-5,
        seed=100_000,
    )  # actor lr 3e-5: fine-tuning the BC actor, not relearning it (NOTES.md, "Hybrid AL-IRL"); the
    # paper's plain DDPG: TD3's tricks and batched collection did not help the hybrid (NOTES.md, session 6)


@dataclass
class ALIRLConfig:
    """Hyperparameters of hybrid AL-IRL (paper values where it gives them)."""

    k: int = 100
    """Number of K-means centres / RBF features (paper: 100)."""
    kmeans_n_init: int = 3
    """K-means restarts (scikit-learn ``n_init``); small for speed."""
    standardise_features: bool = True
    """Cluster standardised states (else raw paddock units; see ``agents.irl.features``)."""
    normalised_features: bool = True
    """Normalised RBFs (features sum to 1; see ``agents.irl.features.RBFFeatureMap.normalised``)."""
    sigma_scale: float = 1.0
    """Multiplies the RBF width heuristic sigma = d_max / sqrt(2K) (the paper's future work varies it)."""
    background_radius: float = 0.0
    """With normalised features: a background feature for states farther than about this many sigma
    from every centre (``agents.irl.features``), which would otherwise take their nearest centre's
    feature at full strength and let the RL step collect that centre's weight far from every
    demonstrated state. 0: none (the default; NOTES.md, session 5, measures both kinds)."""
    background_feature: bool = True
    """With a ``background_radius``: the background's share is a feature of its own (mu and theta get
    one more entry); False: it is dropped, so far states get features near 0."""
    gamma: float = 0.99
    """Discount of feature expectations and of DDPG (paper: 0.99)."""
    epsilon: float = 2.0
    """Stop threshold on t = ||mu_E - mu_bar|| (paper: 2)."""
    max_iterations: int = 4
    """Maximum number of IRL iterations (DDPG runs) after pi_0."""
    ddpg_steps: int = 24_000
    """DDPG env steps per iteration (critic warm-up included)."""
    critic_warmup_steps: int = 8_000
    """Env steps at the start of each iteration during which only the critic learns."""
    stop_when_stalled: bool = True
    """End the loop when an iteration leaves t unchanged (see ``_stop_reason``)."""
    snapshot_every: int = 4_000
    """After the warm-up, every this many env steps (and once before the actor moves) the actor is
    snapshotted and its mu estimated by Monte Carlo; the iteration's policy pi_i is the snapshot with
    the largest w . mu (the RL step's own objective) among those whose Monte-Carlo success rate is
    at least the starting actor's. 0: just the last actor (the paper's plain RL step).

    Why: w = mu_E - mu_bar can pay more per step on some mid-task states than at the goal, and
    a long DDPG run on it can drift to a flock parked beside the target that never finishes. The
    success guard uses the env's own termination, which the reward cannot see, so that no
    iteration loses the task."""
    success_guard: bool = True
    """Snapshot selection only among snapshots at least as successful as the starting actor; False:
    the largest w . mu alone (the RL step returns the best policy it found for its own reward)."""
    mc_episodes: int = 20
    """Monte-Carlo rollouts per estimate of mu(pi); the same seeds every iteration. Fewer make the
    snapshot and returned-policy choices follow Monte-Carlo noise (see ``noise_floor``)."""
    absorbing_goal: bool = True
    """Treat success as an absorbing state in mu and in the DDPG reward (module docstring)."""
    goal_feature: bool = False
    """Give the absorbing goal its own feature (mu and theta get K + 1 entries; see
    ``agents.irl.feature_expectations``); needs ``absorbing_goal``."""
    normalise_theta: bool = True
    """Train DDPG on (theta / ||theta||) . phi instead of theta . phi (same optimal policy)."""
    bc_init: bool = True
    """Initialise the actor from behavioural cloning on the demonstrations."""
    warm_start: bool = True
    """Carry the DDPG agent (actor, critic, replay) over iterations; else a fresh agent each time."""
    restart_from_best: bool = True
    """With warm start: if the last iteration's policy is not the chosen one so far, reset the
    actor to the chosen one (keeping critic and replay), so one unstable DDPG run does not compound."""
    selection_margin: float = 2.0
    """The returned policy: among the iterations whose mu lies within this distance of the closest
    one's, the one with the highest Monte-Carlo success rate, then the fewest Monte-Carlo steps.
    Abbeel and Ng leave the final pick among the candidates to the designer; this makes it on the
    task's own success and episode length, with the paper's epsilon as the margin within which mu
    does not tell policies apart. 0: just the closest mu (``ALIRLConfig.pure``)."""
    demo_replay: bool = False
    """Put the demonstrations' transitions into every new DDPG agent's replay memory (they stay:
    the memory holds ``ddpg.buffer_size`` transitions, more than one RL step adds)."""
    bc: BCConfig = field(default_factory=BCConfig)
    """BC settings used when ``bc_init`` and no BC actor is passed in."""
    ddpg: DDPGConfig = field(default_factory=_default_ddpg)
    """DDPG settings; its ``seed`` (episode seeds seed, seed+1, ...) is disjoint from demo/test seeds.
    Its ``hidden`` and ``obs_scale`` are the actor's with either RL step."""
    rl_step: str = "ddpg"
    """The RL step: "ddpg" (the paper's) or "es", evolution strategies on w . mu from the policy chosen
    so far (``agents.rl.es``; ``ALIRL.es_step``), which needs ``bc_init``: ES fine-tunes, it does not
    learn from a random actor within its budget."""
    es: ESConfig = field(default_factory=ESConfig)
    """ES settings with ``rl_step="es"`` (its seeds are disjoint from every other episode seed)."""
    seed: int = 0
    """Seed of K-means."""
    mc_seed: int = 20_000
    """First seed of the Monte-Carlo rollouts (disjoint from demos 0.. and tests 5000..)."""

    def __post_init__(self) -> None:
        check_dataclass_fields(
            self,
            "ALIRLConfig",
            ints={
                "k": 2,  # the RBF width heuristic needs two centres
                "kmeans_n_init": 1,
                "max_iterations": 1,
                "ddpg_steps": 1,
                "critic_warmup_steps": 0,
                "snapshot_every": 0,
                "mc_episodes": (1, 1_000),  # with_seed moves mc_seed by 1000 per training seed
                "seed": 0,
                "mc_seed": 0,
            },
            reals={
                "sigma_scale": (0.0, None, True),
                "gamma": (0.0, 1.0, True),
                "epsilon": (0.0, None, False),
                "selection_margin": (0.0, None, False),
            },
            checked_by_caller=("background_radius", "bc", "ddpg", "rl_step", "es"),
        )
        if self.gamma == 1.0:
            raise ValueError("ALIRLConfig.gamma must be < 1: the absorbing goal's tail is gamma^(T+1) / (1 - gamma)")
        object.__setattr__(
            self, "background_radius", check_background_radius(self.background_radius, "ALIRLConfig.background_radius")
        )
        for name, kind in (("bc", BCConfig), ("ddpg", DDPGConfig), ("es", ESConfig)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"ALIRLConfig.{name} must be of type {kind.__name__}, got {getattr(self, name)!r}")
        if self.background_radius > 0 and not self.normalised_features:
            raise ValueError("ALIRLConfig.background_radius needs normalised_features")
        if not self.background_feature and self.background_radius == 0:
            raise ValueError("ALIRLConfig.background_feature=False needs a background_radius > 0")
        if self.goal_feature and not self.absorbing_goal:
            raise ValueError("ALIRLConfig.goal_feature needs absorbing_goal")
        if self.rl_step not in RL_STEPS:
            raise ValueError(f"ALIRLConfig.rl_step must be one of {', '.join(RL_STEPS)}, got {self.rl_step!r}")
        if self.rl_step == "es" and not self.bc_init:
            raise ValueError('ALIRLConfig.rl_step="es" needs bc_init (ES fine-tunes a BC actor)')

    @classmethod
    def pure(cls, **overrides: Any) -> ALIRLConfig:
        """The paper's variant: random initial actor, a fresh DDPG per iteration (paper actor lr),
        epsilon from 1, the demonstrations in each DDPG's replay memory, the goal as its own
        feature, and per iteration the snapshot with the largest w . mu (no success guard) of a
        120k-step run (NOTES.md, "Pure AL-IRL, session 3")."""
        ddpg = DDPGConfig.paper(seed=100_000, critic_lr=1e-3)
        return cls(
            **{
                "bc_init": False,
                "warm_start": False,
                "restart_from_best": False,
                "critic_warmup_steps": 0,
                "ddpg_steps": 120_000,
                "snapshot_every": 10_000,
                "success_guard": False,
                "goal_feature": True,
                "demo_replay": True,
                "selection_margin": 0.0,
                "ddpg": ddpg,
                **overrides,
            }
        )

    @classmethod
    def evolution(cls, **overrides: Any) -> ALIRLConfig:
        """The hybrid with evolution strategies as its RL step (``rl_step="es"``), the goal as its own
        feature (without it w . mu can pay for a flock parked beside the target: NOTES.md, "Does the
        hybrid's learned reward pay for speed?") and at most 2 iterations: an ES step of the default
        budget plays 5,440 episodes (over a million env steps, in batches of 272), several times the
        time of the hybrid's DDPG step."""
        return cls(**{"rl_step": "es", "goal_feature": True, "max_iterations": 2, **overrides})

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["ddpg"] = self.ddpg.to_dict()
        d["bc"]["hidden"] = list(self.bc.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ALIRLConfig:
        d = dict(d)
        ddpg = DDPGConfig.from_dict(d.pop("ddpg"))
        bc = dict(d.pop("bc"))
        bc["hidden"] = tuple(bc["hidden"])
        es = ESConfig(**d.pop("es", {}))  # a run saved before the ES step: its defaults
        return cls(**d, ddpg=ddpg, bc=BCConfig(**bc), es=es)

    def with_seed(self, s: int) -> ALIRLConfig:
        """This config for training seed ``s``: every seed it draws moved by ``s`` (``s = 0``: an equal config).

        K-means ``seed`` + s, BC ``bc.seed`` + s, DDPG ``ddpg.seed`` + s (its episode seeds move with
        it), ES ``es.seed`` + 10_000 s and the Monte-Carlo episodes ``mc_seed`` + 1000 s, so that the
        training seeds' Monte-Carlo sets do not overlap (``mc_episodes`` <= 1000). With the default ``mc_seed`` (20_000) and s in
        0..1000 they stay clear of the test seeds 5000..5049 and the demonstration seeds 0..19.
        ``s`` must be a training seed (``agents.seeding.check_training_seed``): else ``ValueError``.
        """
        s = check_training_seed(s)
        return dataclasses.replace(
            self,
            seed=self.seed + s,
            mc_seed=self.mc_seed + 1_000 * s,
            bc=self.bc.with_seed(s),
            ddpg=self.ddpg.with_seed(s),
            es=self.es.with_seed(s),
        )


class AbsorbingGoalReward:
    """``base`` reward plus the discounted value of the absorbing goal on a transition into the goal.

    With ``goal_weight`` (the weight of the goal feature, ``agents.irl.feature_expectations``): the
    transition earns R(s') + gamma / (1 - gamma) * goal_weight (s', then the absorbing goal state
    forever). Without: R(s') / (1 - gamma) (the flock stays in s' forever). The goal test is the
    env's success test on the observation: ||GCM - target|| below the success radius.
    """

    def __init__(
        self,
        base: RewardFunction,
        gamma: float,
        success_radius: float,
        goal_weight: float | None = None,
        layout: ObservationLayout | None = None,
    ) -> None:
        self.base, self.gamma, self.success_radius = base, float(gamma), float(success_radius)
        self.goal_weight = None if goal_weight is None else float(goal_weight)
        self.layout = layout or ObservationLayout()

    def __call__(self, obs: np.ndarray, next_obs: np.ndarray, env_reward: np.ndarray) -> np.ndarray:
        """``next_obs``: a batch of flat observations (B, D * width); the GCM is read from dog 0's row."""
        r = np.asarray(self.base(obs, next_obs, env_reward), dtype=np.float32)
        rows = next_obs.reshape(len(next_obs), self.layout.n_dogs, self.layout.width)
        to_target = rows[:, 0, self.layout.columns("gcm_to_target")]
        goal = np.hypot(to_target[:, 0], to_target[:, 1]) < self.success_radius
        if self.goal_weight is None:
            at_goal = r / (1.0 - self.gamma)
        else:
            at_goal = r + self.gamma / (1.0 - self.gamma) * self.goal_weight
        return np.where(goal, at_goal, r).astype(np.float32)


@dataclass
class ALIRLResult:
    """Outcome of ``train_al_irl``; index 0 of ``mus`` / ``stats`` is the random policy pi_0."""

    t: list[float]
    """t^(1), t^(2), ...: ||mu_E - mu_bar|| after pi_0 and after each iteration."""
    thetas: np.ndarray
    """(len(t), K) reward weights theta^(i) (unnormalised)."""
    mus: np.ndarray
    """(n_iterations + 1, K) Monte-Carlo mu of pi_0, pi_1, ..."""
    mu_expert: np.ndarray
    """(K,) mu_E."""
    distances: list[float]
    """||mu_E - mu(pi_i)|| per policy."""
    stats: list[dict[str, Any]]
    """Per policy: Monte-Carlo success rate, mean steps, reward per action, DDPG seconds."""
    chosen: int
    """Index (>= 1) of the returned policy (``ALIRLConfig.selection_margin``)."""
    feature_map: RBFFeatureMap
    actor: Any
    """The chosen policy's ``agents.rl.networks.Actor``."""
    wall_time: float
    stop_reason: str
    """Why the loop ended: t <= epsilon, the iteration limit, or no progress (see ``_stop_reason``)."""

    def policy(self) -> ActorPolicy:
        return ActorPolicy(self.actor, name="al-irl")


@dataclass
class _State:
    """Everything needed to continue the loop (saved after every iteration)."""

    mus: list[np.ndarray]
    thetas: list[np.ndarray]
    t: list[float]
    mu_bar: np.ndarray
    stats: list[dict[str, Any]]
    margin: float = 0.0
    """``ALIRLConfig.selection_margin``."""
    actors: list[dict | None] = field(default_factory=lambda: [None])
    """Each iteration's policy (state dict); None for the random pi_0."""
    agent_state: dict[str, dict] | None = None
    wall_time: float = 0.0

    @property
    def distances(self) -> list[float]:
        return [float(s["distance"]) for s in self.stats]

    @property
    def chosen(self) -> int:
        """The iteration returned (``ALIRLConfig.selection_margin``); 0 before any."""
        return chosen_iteration(self.stats, self.margin)

    @property
    def best_actor(self) -> dict | None:
        return self.actors[self.chosen]


def fit_feature_map(demos: Demonstrations, cfg: ALIRLConfig) -> RBFFeatureMap:
    """The RBF features of ``cfg`` fitted on the demonstrated states (width times ``cfg.sigma_scale``)."""
    fmap = RBFFeatureMap.fit(
        demos.observations,
        k=cfg.k,
        seed=cfg.seed,
        n_init=cfg.kmeans_n_init,
        standardise=cfg.standardise_features,
        normalised=cfg.normalised_features,
        background_radius=cfg.background_radius,
        background_feature=cfg.background_feature,
    )
    return dataclasses.replace(fmap, sigma=fmap.sigma * cfg.sigma_scale)


def monte_carlo_mu(
    env_config: Any, policy: Any, fmap: RBFFeatureMap, cfg: ALIRLConfig, progress: bool = False
) -> tuple[np.ndarray, list]:
    """mu(policy) from ``cfg.mc_episodes`` episodes on seeds ``cfg.mc_seed``..; also the episodes."""
    return policy_feature_expectations(
        env_config,
        policy,
        fmap,
        cfg.mc_episodes,
        cfg.mc_seed,
        cfg.gamma,
        cfg.absorbing_goal,
        progress,
        cfg.goal_feature,
    )


def feature_reward(fmap: RBFFeatureMap, w: np.ndarray, cfg: ALIRLConfig, env_config: Any) -> RewardFunction:
    """The RL step's reward R(s') = w . phi(s'), with the absorbing goal's value when ``cfg.absorbing_goal``."""
    reward: RewardFunction = LinearFeatureReward(fmap, w[: fmap.n_features])
    if not cfg.absorbing_goal:
        return reward
    goal_weight = float(w[fmap.n_features]) if cfg.goal_feature else None
    layout = ObservationLayout(env_config.dog.n_dogs)
    return AbsorbingGoalReward(reward, cfg.gamma, env_config.task.success_radius, goal_weight, layout)


class LearnedReturn:
    """The ES step's objective: w . (each episode's discounted feature sum, Eq. 22 with the absorbing
    goal of ``cfg``), the quantity DDPG's value estimates on R = w . phi (``feature_reward``)."""

    def __init__(self, fmap: RBFFeatureMap, w: np.ndarray, cfg: ALIRLConfig) -> None:
        self.fmap, self.w, self.cfg = fmap, w, cfg

    def __call__(self, episodes: Episodes) -> np.ndarray:
        cfg = self.cfg
        return np.array(
            [
                self.w
                @ discounted_feature_sum(
                    self.fmap, obs[: n + 1], cfg.gamma, bool(arrived), cfg.absorbing_goal, cfg.goal_feature
                )
                for obs, n, arrived in zip(episodes.observations, episodes.lengths, episodes.arrived)
            ]
        )


def _mc_stats(mu: np.ndarray, mu_expert: np.ndarray, episodes: list) -> dict[str, Any]:
    return {"distance": float(np.linalg.norm(mu_expert - mu)), **summarise(episodes)}


def new_agent(env_config: Any, cfg: ALIRLConfig, iteration: int, actor_init: dict | None) -> DDPG:
    """The DDPG agent of iteration ``iteration``, seeded as Algorithm 1 seeds it (one seed for a warm start)."""
    seed = cfg.ddpg.seed + (0 if cfg.warm_start else 1_000 * iteration)
    return DDPG(env_config, dataclasses.replace(cfg.ddpg, seed=seed), actor_init=actor_init)


def add_demonstrations(agent: DDPG, demos: Demonstrations) -> None:
    """Store every demonstrated transition (s_t, a_t, r_t, s_t+1, terminated) in ``agent``'s replay memory."""
    for ep in demos.episodes():
        obs = ep.observations.reshape(len(ep.observations), -1)  # the agent's flat view of several dogs
        actions = np.clip(ep.actions, -1.0, 1.0).reshape(ep.steps, -1)
        for t in range(ep.steps):
            agent.replay.add(
                obs[t],
                actions[t],
                float(ep.rewards[t]),
                obs[t + 1],
                bool(ep.terminated and t == ep.steps - 1),
            )


def _agent_state(agent: DDPG) -> dict[str, dict]:
    return {
        name: {k: v.clone() for k, v in getattr(agent, name).module.state_dict().items()}
        for name in ("actor", "critic", "actor_target", "critic_target")
    }


def _learn(
    agent: DDPG, cfg: ALIRLConfig, w: np.ndarray, estimate: Callable, progress: bool
) -> tuple[dict, np.ndarray, dict[str, Any]]:
    """One RL step: ``cfg.ddpg_steps`` steps, the first ``critic_warmup_steps`` with the actor's learning
    rate at 0; returns ``(actor_state, mu, stats)`` of the snapshot ``agents.irl.selection.SnapshotSelection``
    keeps (see ``ALIRLConfig.snapshot_every``), its Monte-Carlo mu and statistics from ``estimate``.

    Snapshots are taken after the warm-up (the starting actor) and every ``snapshot_every`` steps
    after it; with ``snapshot_every = 0`` only the last actor. The agent's actor (and its target)
    are left at the kept snapshot.
    """
    warmup = min(cfg.critic_warmup_steps, cfg.ddpg_steps)
    if warmup:
        agent.actor_opt.lr = 0.0
        agent.learn(warmup, progress=progress)
        agent.actor_opt.lr = cfg.ddpg.actor_lr
    remaining = cfg.ddpg_steps - warmup
    every = cfg.snapshot_every if cfg.snapshot_every > 0 else max(remaining, 1)
    selection = SnapshotSelection(w, cfg.success_guard)
    kept: tuple[dict, np.ndarray, dict[str, Any]] | None = None
    while True:
        if cfg.snapshot_every > 0 or remaining == 0:
            policy = agent.policy("al-irl")
            mu, stats = estimate(policy)
            if selection.offer(mu, stats):
                kept = ({k: v.clone() for k, v in policy.actor.state_dict().items()}, mu, stats)
        if remaining == 0:
            break
        n = min(every, remaining)
        agent.learn(n, progress=progress)
        remaining -= n
    if not selection.last_kept:  # an earlier snapshot won: continue from it
        for name in ("actor", "actor_target"):
            getattr(agent, name).module.load_state_dict(kept[0])
    return kept


def _stop_reason(
    t: list[float], epsilon: float, n_iterations: int, max_iterations: int, stop_when_stalled: bool = True
) -> str | None:
    """Why Algorithm 1 should stop now, or None to go on.

    Besides t <= epsilon and the iteration limit: an iteration that leaves t unchanged (the RL
    step kept the previous policy, so mu and hence mu_bar and theta repeat) would repeat itself
    exactly; the projection has converged for this RL step, and further iterations only cost time.
    """
    if t[-1] <= epsilon:
        return f"t <= epsilon = {epsilon:g}"
    if stop_when_stalled and n_iterations >= 1 and len(t) >= 2 and t[-2] - t[-1] <= 1e-9 * t[-2]:
        return "no progress: the RL step kept the previous policy, so t would repeat (converged)"
    if n_iterations >= max_iterations:
        return f"the maximum of {max_iterations} iterations"
    return None


def _load_state(out_dir: Path, cfg: ALIRLConfig) -> tuple[_State, RBFFeatureMap] | None:
    """The loop state and features of the AL-IRL checkpoint in ``out_dir`` (None if there is none);
    ``ValueError`` if it was saved under another config (``max_iterations`` aside: a run may be extended),
    or, naming the file, if any part is malformed: the features (``features.npz``, as ``cfg`` makes them),
    the loop arrays (``irl.npz``: ``mus`` and ``thetas`` (n + 1, K'), ``t_history`` (n + 1,), ``mu_bar``
    (K',), finite; K' features with the goal's), the history (n + 1 objects of finite statistics), the
    wall time, and every actor and saved agent network (their shapes)."""
    if not has_checkpoint(out_dir):
        return None
    ckpt = load_checkpoint(out_dir, expected_kind="al-irl")
    header, folder = ckpt.header_path, ckpt.header_path.parent
    try:  # a field added since the run was saved takes its default, which keeps the old behaviour
        saved = json.loads(json.dumps(ALIRLConfig.from_dict(ckpt.meta.get("config") or {}).to_dict()))
    except (TypeError, ValueError, KeyError, AttributeError, OverflowError) as exc:
        raise ValueError(
            f"{out_dir}: holds an AL-IRL run with an unreadable config ({exc}); use another --out"
        ) from exc
    wanted = json.loads(json.dumps(cfg.to_dict()))
    saved.pop("max_iterations"), wanted.pop("max_iterations")
    if saved != wanted:
        raise ValueError(f"{out_dir}: holds an AL-IRL run with a different config; use another --out")
    missing = sorted({"features", "irl"} - set(ckpt.arrays))
    if missing:
        raise ValueError(f"{header}: lists no {' or '.join(f'{name}.npz' for name in missing)}")
    try:
        fmap = RBFFeatureMap.from_arrays(ckpt.arrays["features"])
    except ValueError as exc:
        raise ValueError(f"{folder / 'features.npz'}: {exc}") from None
    made = (fmap.k, fmap.normalised, fmap.background_radius, fmap.background_feature)
    if made != (cfg.k, cfg.normalised_features, cfg.background_radius, cfg.background_feature):
        raise ValueError(f"{folder / 'features.npz'}: not the feature map of this run's config")
    history = ckpt.meta.get("history")
    if not isinstance(history, list) or not history or not all(isinstance(s, dict) for s in history):
        raise ValueError(f"{header}: history must be a non-empty list of JSON objects")
    needed = ("distance", "success_rate", "mean_steps", "reward_per_action")  # the iteration line and choice read them
    for i, stats in enumerate(history):
        for key in dict.fromkeys((*needed, *(key for key in _SCALARS.values() if key in stats))):
            check_real(f"{header}: history[{i}].{key}", stats.get(key))
    n_features, n = fmap.n_features + cfg.goal_feature, len(history)
    irl, where = ckpt.arrays["irl"], folder / "irl.npz"
    mus = checked_array(irl, "mus", (n, n_features), where)
    thetas = checked_array(irl, "thetas", (n, n_features), where)
    t_history = checked_array(irl, "t_history", (n,), where)
    mu_bar = checked_array(irl, "mu_bar", (n_features,), where)
    network = ckpt.meta["network"]
    sizes = (network["obs_dim"], network["act_dim"], network["hidden"], network["obs_scale"])
    if len(fmap.mean) != sizes[0]:
        raise ValueError(f"{folder / 'features.npz'}: its states are not the network's {sizes[0]} numbers")
    actors = [ckpt.tensors.get(f"actor_{i}") for i in range(1, n)]
    agent_state = {k[len("last_") :]: v for k, v in ckpt.tensors.items() if k.startswith("last_")} or None
    names = ("actor", "critic", "actor_target", "critic_target")
    if agent_state is not None and sorted(agent_state) != sorted(names):
        raise ValueError(f"{header}: the saved agent must be last_{', last_'.join(names)}.pt")
    with torch.random.fork_rng(devices=[]):  # scratch networks to check shapes: leave torch's generator be
        for i, actor in enumerate(actors, start=1):
            check_fits(Actor(*sizes), actor, folder / f"actor_{i}.pt")
        for name, sd in (agent_state or {}).items():
            check_fits((Actor if "actor" in name else Critic)(*sizes), sd, folder / f"last_{name}.pt")
    state = _State(
        mus=list(mus),
        thetas=list(thetas),
        t=[float(v) for v in t_history],
        mu_bar=mu_bar,
        stats=history,
        margin=cfg.selection_margin,
        actors=[None, *actors],
        agent_state=agent_state,
        wall_time=check_real(f"{header}: wall_time", ckpt.meta.get("wall_time"), lower=0.0),
    )
    return state, fmap


_SCALARS = {  # al_irl/<tag> <- an iteration's statistic, logged where present
    "distance": "distance",
    "mc_success": "success_rate",
    "mc_steps": "mean_steps",
    "mc_reward_per_action": "reward_per_action",
    "w_mu_policy": "reward_policy",
    "w_mu_demonstrator": "reward_demonstrator",
    "actor_saturation": "actor_saturation",
    "ddpg_seconds": "ddpg_seconds",
    "es_seconds": "es_seconds",
}


def _iteration_line(i: int, t: float, s: dict[str, Any]) -> str:
    """Iteration i's summary for a person (``s``: its statistics)."""
    return (
        f"al-irl iteration {i}: t = {t:.3f}, ||mu_E - mu|| = {s['distance']:.3f}, "
        f"MC success {s['success_rate']:.0%}, steps {s['mean_steps']:.1f}, "
        f"reward/action {s['reward_per_action']:.3f}"
        + (f", actor saturated {s['actor_saturation']:.0%}" if "actor_saturation" in s else "")
        + (
            f"; w.mu: pi_i {s['reward_policy']:.2f}, demonstrator {s['reward_demonstrator']:.2f}"
            if "reward_policy" in s
            else ""
        )
    )


class ALIRL:
    """Algorithm 1 on ``demos``, one method per step; ``train`` calls them in the algorithm's order.

    ``fit_features`` (K-means + RBF) -> ``expert_feature_expectations`` (mu_E) -> ``start_actor``
    (BC) -> ``initial_policy`` (pi_0, its Monte-Carlo mu, the projection's start); then, until
    ``stop_reason``, ``iteration``: ``rl_step`` (DDPG on w . phi; it returns pi_i with its
    Monte-Carlo mu, which its snapshot selection needs anyway), ``project``; finally ``result``,
    the policy ``ALIRLConfig.selection_margin`` picks. Each new policy is ``report``-ed: logged,
    checkpointed into ``out_dir`` (``save``), written to ``log_path``. A checkpoint of the same
    config in ``out_dir`` replaces the features and pi_0 .. pi_n (``resume``).
    """

    def __init__(
        self,
        demos: Demonstrations,
        cfg: ALIRLConfig | None = None,
        out_dir: str | Path | None = None,
        progress: bool = True,
        bc_actor: dict | None = None,
        log_path: str | Path | None = None,
        logger: Logger | None = None,
    ) -> None:
        self.demos = demos
        self.cfg = ALIRLConfig() if cfg is None else cfg
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.progress = progress
        self.bc_actor = bc_actor  # a BC actor state_dict to start from (else one is trained when cfg.bc_init)
        self.log_path = log_path
        self.logger: Logger = NullLogger() if logger is None else logger
        self.env_config = demos.env_config()
        self.network = Actor(*demos.sizes, self.cfg.ddpg.hidden, self.cfg.ddpg.obs_scale).network_spec()
        self.demo_states = torch.as_tensor(
            demos.state_action_pairs()[0].reshape(-1, demos.sizes[0]), dtype=torch.float32
        )
        self.feature_map: RBFFeatureMap | None = None
        self.mu_expert: np.ndarray | None = None
        self.actor_init: dict | None = None  # every new DDPG agent's actor (start_actor); None: a random one
        self.state: _State | None = None
        self.agent: DDPG | None = None
        self._started = time.perf_counter()
        self._earlier_seconds = 0.0  # spent by the interrupted run being resumed

    def train(self) -> ALIRLResult:
        """Run Algorithm 1 (resuming a checkpoint of this config in ``out_dir``) and return its policy."""
        resumed = self.resume()
        if not resumed:
            self.fit_features()
        self.expert_feature_expectations()
        self.start_actor()
        if not resumed:
            self.initial_policy()
        while (stop := self.stop_reason()) is None:
            self.iteration()
        return self.result(stop)

    # -- the steps of Algorithm 1, in order ---------------------------------------------------------
    def fit_features(self) -> RBFFeatureMap:
        """phi: K-means on the demonstrated states and an RBF per centre (``fit_feature_map``)."""
        self.feature_map = fit_feature_map(self.demos, self.cfg)
        return self.feature_map

    def expert_feature_expectations(self) -> np.ndarray:
        """mu_E by Eq. 22 on the demonstrations (with the absorbing goal's tail)."""
        cfg = self.cfg
        self.mu_expert = feature_expectations(
            self.feature_map, self.demos.episodes(), cfg.gamma, cfg.absorbing_goal, cfg.goal_feature
        )
        return self.mu_expert

    def start_actor(self) -> dict | None:
        """The actor the RL steps start from: with ``cfg.bc_init`` behavioural cloning on the
        demonstrations (``bc_actor`` if given), else None (a random actor)."""
        if self.cfg.bc_init and self.bc_actor is None:
            self.bc_actor = train_bc(self.demos, self.cfg.bc, progress=self.progress).actor.state_dict()
        self.actor_init = self.bc_actor if self.cfg.bc_init else None
        return self.actor_init

    def initial_policy(self) -> None:
        """Steps 1 and 5-6: pi_0 = uniformly random actions, mu_0 by Monte Carlo, mu_bar = mu_0, theta, t."""
        mu0, stats0 = self.estimate(RandomPolicy())
        mu_bar, theta, t = projection_init(self.mu_expert, mu0)
        self.state = _State(
            mus=[mu0], thetas=[theta], t=[t], mu_bar=mu_bar, stats=[stats0], margin=self.cfg.selection_margin
        )
        self.report()

    def iteration(self) -> None:
        """One pass of the loop: pi_i from the RL step (``cfg.rl_step``) on the current theta, then the projection."""
        i, w = len(self.state.stats), self.reward_weights()
        if self.cfg.rl_step == "es":
            actor_state, mu, stats = self.es_step(i, w)
        else:
            agent = self.agent_for(i)
            actor_state, mu, stats = self.rl_step(agent, w)
            self.state.agent_state = _agent_state(agent)
        self.project(mu, stats, actor_state)
        self.state.wall_time = self.wall_time()
        self.report()

    def reward_weights(self) -> np.ndarray:
        """w of the RL step's reward w . phi: theta, scaled to unit norm with ``cfg.normalise_theta``."""
        theta = self.state.thetas[-1]
        return theta / np.linalg.norm(theta) if self.cfg.normalise_theta else theta

    def agent_for(self, i: int) -> DDPG:
        """Iteration i's DDPG agent: a new one (from ``actor_init``, or the checkpoint's agent when a warm
        start resumes; the demonstrations in its replay with ``cfg.demo_replay``), or with a warm start
        the previous one, its actor reset to the chosen policy if the last run was not chosen."""
        cfg, state = self.cfg, self.state
        if self.agent is None or not cfg.warm_start:
            resume = cfg.warm_start and state.agent_state is not None
            self.agent = new_agent(self.env_config, cfg, i, state.agent_state["actor"] if resume else self.actor_init)
            if resume:
                for name, sd in state.agent_state.items():
                    getattr(self.agent, name).module.load_state_dict(sd)
            if cfg.demo_replay:
                add_demonstrations(self.agent, self.demos)
        elif cfg.restart_from_best and state.chosen != i - 1:
            for name in ("actor", "actor_target"):  # the last DDPG run drifted away: resume from the best
                getattr(self.agent, name).module.load_state_dict(state.best_actor)
        return self.agent

    def rl_step(self, agent: DDPG, w: np.ndarray) -> tuple[dict, np.ndarray, dict[str, Any]]:
        """DDPG on R = w . phi (``_learn``: warm-up, snapshots): pi_i's actor, its Monte-Carlo mu and
        statistics, plus its DDPG seconds, actor saturation on the demonstrated states and w . mu
        for pi_i and for the demonstrations (the RL step's objective)."""
        agent.reward_fn = feature_reward(self.feature_map, w, self.cfg, self.env_config)
        t0 = time.perf_counter()
        actor_state, mu, stats = _learn(agent, self.cfg, w, self.estimate, self.progress)
        stats["ddpg_seconds"] = time.perf_counter() - t0
        self.record_policy(stats, agent.actor.module, w, mu)  # the agent's actor is the kept snapshot
        return actor_state, mu, stats

    def es_step(self, i: int, w: np.ndarray) -> tuple[dict, np.ndarray, dict[str, Any]]:
        """Iteration i's RL step with ``cfg.rl_step="es"``: ``cfg.es.iterations`` of ES on
        ``LearnedReturn`` (w . mu per episode) from the policy chosen so far (with ``restart_from_best``;
        else the last one; the BC start before any). The centre is offered to
        ``SnapshotSelection`` at the start and every ``cfg.es.snapshot_every`` iterations, each with
        its Monte-Carlo mu, as DDPG's snapshots are; returns the kept one as ``rl_step`` does.

        Its episodes are seeds ``cfg.es.seed`` + (i - 1) * iterations * episodes .. (fresh every ES
        iteration) and its perturbations come from a generator seeded by (``cfg.es.seed``, i), so a
        resumed run repeats the iteration exactly. ES scalars go to the logger at step
        (i - 1) * iterations + j as ``es/centre_w_mu`` and ``es/centre_steps``.
        """
        cfg, state, es_cfg = self.cfg, self.state, self.cfg.es
        start_state = state.best_actor if cfg.restart_from_best else state.actors[-1]
        start = Actor(*self.demos.sizes, cfg.ddpg.hidden, cfg.ddpg.obs_scale)
        start.load_state_dict(self.actor_init if start_state is None else start_state)
        first_seed = es_cfg.seed + (i - 1) * es_cfg.iterations * es_cfg.episodes
        search = EvolutionStrategy(start, es_cfg, self.env_config, np.random.default_rng([es_cfg.seed, i]), first_seed)
        objective = LearnedReturn(self.feature_map, w, cfg)
        selection = SnapshotSelection(w, cfg.success_guard)
        t0 = time.perf_counter()
        kept: tuple[Actor, np.ndarray, dict[str, Any]] | None = None
        try:
            for j in tqdm(
                range(es_cfg.iterations + 1), desc=f"es (iteration {i})", disable=not self.progress, leave=False
            ):
                if j > 0:
                    trace = search.step(objective)
                    step = (i - 1) * es_cfg.iterations + j
                    self.logger.scalar("es/centre_w_mu", trace["centre_value"], step)
                    self.logger.scalar("es/centre_steps", trace["centre_steps"], step)
                if j % es_cfg.snapshot_every == 0 or j == es_cfg.iterations:
                    actor = search.actor()
                    mu, stats = self.estimate(ActorPolicy(actor, "al-irl"))
                    if selection.offer(mu, stats):
                        kept = (actor, mu, stats)
        finally:
            search.close()
        actor, mu, stats = kept
        stats["es_seconds"] = time.perf_counter() - t0
        self.record_policy(stats, actor, w, mu)
        return actor.state_dict(), mu, stats

    def record_policy(self, stats: dict[str, Any], actor: Actor, w: np.ndarray, mu: np.ndarray) -> None:
        """What either RL step adds to pi_i's ``stats``: its actor's saturation on the demonstrated states
        and w . mu for pi_i and for the demonstrations (the RL step's objective)."""
        stats["actor_saturation"] = actor.saturation(self.demo_states)
        stats["reward_policy"] = float(w @ mu)
        stats["reward_demonstrator"] = float(w @ self.mu_expert)

    def estimate(self, policy: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """mu(policy) by Monte Carlo (``monte_carlo_mu``) and its episodes' statistics with ``distance`` ||mu_E - mu||."""
        mu, episodes = monte_carlo_mu(self.env_config, policy, self.feature_map, self.cfg, self.progress)
        return mu, _mc_stats(mu, self.mu_expert, episodes)

    def project(self, mu: np.ndarray, stats: dict[str, Any], actor_state: dict) -> None:
        """Steps 13-17: project mu_E onto the line from mu_bar through mu(pi_i); record pi_i."""
        state = self.state
        state.mu_bar, theta, t = projection_step(self.mu_expert, state.mu_bar, mu)
        state.mus.append(mu)
        state.thetas.append(theta)
        state.t.append(t)
        state.stats.append(stats)
        state.actors.append(actor_state)

    def stop_reason(self) -> str | None:
        """Why the loop ends now (``_stop_reason``), or None to go on."""
        cfg, state = self.cfg, self.state
        return _stop_reason(state.t, cfg.epsilon, len(state.stats) - 1, cfg.max_iterations, cfg.stop_when_stalled)

    def result(self, stop: str) -> ALIRLResult:
        """The policy ``ALIRLConfig.selection_margin`` picks, with the run's history."""
        state = self.state
        if state.best_actor is None:
            raise RuntimeError("AL-IRL stopped before training any policy (t <= epsilon already for pi_0?)")
        actor = Actor(*self.demos.sizes, self.cfg.ddpg.hidden, self.cfg.ddpg.obs_scale)
        actor.load_state_dict(state.best_actor)
        actor.eval()
        wall = self.wall_time()
        self.logger.info(
            f"al-irl: chose iteration {state.chosen} (margin {state.margin:g} from the closest mu; distance "
            f"{state.distances[state.chosen]:.3f}); t = {[round(v, 3) for v in state.t]}; stopped: {stop}; "
            f"{wall:.0f}s"
        )
        return ALIRLResult(
            t=state.t,
            thetas=np.stack(state.thetas),
            mus=np.stack(state.mus),
            mu_expert=self.mu_expert,
            distances=state.distances,
            stats=state.stats,
            chosen=state.chosen,
            feature_map=self.feature_map,
            actor=actor,
            wall_time=wall,
            stop_reason=stop,
        )

    # -- bookkeeping --------------------------------------------------------------------------------
    def report(self) -> None:
        """The latest policy's line and scalars (step = its iteration) to the logger; checkpoint; JSON log."""
        state = self.state
        i, t, s = len(state.stats) - 1, state.t[-1], state.stats[-1]
        self.logger.info(_iteration_line(i, t, s))
        self.logger.scalar("al_irl/t", t, i)
        for tag, key in _SCALARS.items():
            if key in s:
                self.logger.scalar(f"al_irl/{tag}", s[key], i)
        if self.out_dir is not None:
            self.save()
        if self.log_path is not None:
            write_json_atomic(
                self.log_path,
                {"t": state.t, "history": state.stats, "chosen_index": state.chosen, "selection_margin": state.margin},
            )

    def save(self) -> None:
        """Checkpoint (kind "al-irl") into ``out_dir``: features, mu_E, every policy, the loop state."""
        state = self.state
        meta = {
            "env_config": self.env_config.to_dict(),
            "network": self.network,
            "config": self.cfg.to_dict(),
            "selection": f"the most successful, then fastest, iteration within {state.margin:g} of the closest mu to mu_E",
            "chosen_index": state.chosen,
            "t_history": state.t,
            "history": state.stats,
            "wall_time": state.wall_time,
        }
        tensors = {"actor": state.best_actor} if state.best_actor is not None else {}
        tensors.update({f"actor_{i}": sd for i, sd in enumerate(state.actors) if sd is not None})
        for name, sd in (state.agent_state or {}).items():
            tensors[f"last_{name}"] = sd
        arrays = {
            "features": self.feature_map.to_arrays(),
            "irl": {
                "mu_expert": self.mu_expert,
                "mus": np.stack(state.mus),
                "thetas": np.stack(state.thetas),
                "t_history": np.array(state.t),
                "mu_bar": state.mu_bar,
            },
        }
        save_checkpoint(self.out_dir, "al-irl", meta, tensors, arrays)

    def resume(self) -> bool:
        """Take the features and pi_0 .. pi_n from the checkpoint of this config in ``out_dir``; False if none.

        The DDPG replay memory is not saved, so a resumed warm start refills it.
        """
        loaded = _load_state(self.out_dir, self.cfg) if self.out_dir is not None else None
        if loaded is None:
            return False
        self.state, self.feature_map = loaded
        self._earlier_seconds = self.state.wall_time
        return True

    def wall_time(self) -> float:
        """Seconds of training so far, the interrupted run's included when resumed."""
        return self._earlier_seconds + time.perf_counter() - self._started


def train_al_irl(
    demos: Demonstrations,
    cfg: ALIRLConfig | None = None,
    out_dir: str | Path | None = None,
    progress: bool = True,
    bc_actor: dict | None = None,
    log_path: str | Path | None = None,
    logger: Logger | None = None,
) -> ALIRLResult:
    """Run Algorithm 1 on ``demos`` (``ALIRL``); checkpoint (kind "al-irl") into ``out_dir`` after every iteration.

    An existing checkpoint in ``out_dir`` with the same config is resumed. ``bc_actor``: a BC actor
    state_dict to start from (else one is trained when ``cfg.bc_init``). ``log_path``: also write the
    per-iteration log there as JSON. ``logger``: where the lines and ``al_irl/...`` scalars go
    (``NullLogger`` by default). ``progress``: progress bars. ``cfg`` defaults to ``ALIRLConfig()``.
    Returns the policy ``ALIRLConfig.selection_margin`` picks.
    """
    return ALIRL(demos, cfg, out_dir, progress, bc_actor, log_path, logger).train()


def noise_floor(
    demos: Demonstrations,
    demonstrator: Any,
    feature_map: RBFFeatureMap,
    mu_expert: np.ndarray,
    cfg: ALIRLConfig,
    progress: bool = False,
) -> dict[str, Any]:
    """How small ||mu_E - mu(pi)|| can get with these estimators, measured on the demonstrator itself.

    ``expert_vs_mc``: ||mu_E - mu^(MC)(demonstrator)||, its mu estimated exactly as AL-IRL
    estimates mu(pi_i) (``cfg.mc_episodes`` episodes on seeds ``cfg.mc_seed..``, same gamma and
    absorbing tail). ``mc_vs_mc``: two such estimates on disjoint seed sets (``cfg.mc_seed..`` and
    ``cfg.mc_seed + 10_000..``). A policy that *is* the demonstrator sits at about these
    distances, and so does t once mu_bar has caught up with it: t cannot reach epsilon when the
    floor is above it.
    """
    env_config = demos.env_config()
    other_seeds = dataclasses.replace(cfg, mc_seed=cfg.mc_seed + 10_000)
    mu_a, _ = monte_carlo_mu(env_config, demonstrator, feature_map, cfg, progress)
    mu_b, _ = monte_carlo_mu(env_config, demonstrator, feature_map, other_seeds, progress)
    return {
        "expert_vs_mc": float(np.linalg.norm(mu_expert - mu_a)),
        "mc_vs_mc": float(np.linalg.norm(mu_a - mu_b)),
        "demonstrator": getattr(demonstrator, "name", "demonstrator"),
        "mc_episodes": cfg.mc_episodes,
        "seeds": [
            [cfg.mc_seed, cfg.mc_seed + cfg.mc_episodes - 1],
            [cfg.mc_seed + 10_000, cfg.mc_seed + 10_000 + cfg.mc_episodes - 1],
        ],
    }
