"""Evolution strategies on an actor's weights (Salimans et al. 2017): an RL step without a critic.

Why: DDPG fine-tuning a good actor is a lottery (NOTES.md, session 9: from a BC start every seed
lost the task within 8k steps of actor updates), because its critic must resolve advantages of a
fraction of a percent of the return. ES needs no critic: it scores perturbed actors on whole
Monte-Carlo episodes and steps the weights along the rank-weighted perturbations, so a small step
from a good actor stays near it.

One iteration: ``pairs`` antithetic pairs theta +- sigma eps and the centre theta, all played on the
same ``episodes`` fresh seeds (common random numbers: the candidates differ by their weights, not
by their start states) in one ``ShepherdVectorEnv``, built once per search; each candidate's
fitness is the mean of the objective over its episodes; centred ranks (invariant to the
objective's scale); an Adam step of ``lr`` along the estimated gradient.

``Population`` plays P actors at once as stacked numpy weights, so one vector env step costs one
batched matrix product per layer, not P torch calls.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from agents.rl.networks import Actor
from agents.seeding import check_training_seed
from shepherd_phys.config import check_dataclass_fields
from shepherd_phys.vector import MAX_ENVS, ShepherdVectorEnv

FAILED_STEPS = 1000.0
"""The steps recorded for an episode that does not arrive (the default step limit)."""


@dataclass(frozen=True)
class ESConfig:
    """Budget and step size of one ES run (the RL step ``ALIRLConfig(rl_step="es")`` runs)."""

    iterations: int = 20
    """ES iterations per run."""
    pairs: int = 8
    """Antithetic pairs per iteration (2 * pairs + 1 actors, the centre included)."""
    sigma: float = 0.02
    """Perturbation standard deviation, in weight units."""
    lr: float = 0.005
    """Adam step size on the weights."""
    episodes: int = 16
    """Episodes per iteration, shared by every candidate (fresh seeds each iteration)."""
    snapshot_every: int = 5
    """Every this many iterations (and at the start and the end) the centre is offered as a snapshot."""
    seed: int = 200_000
    """Seeds the perturbations and the first episode: disjoint from demonstration (0..),
    validation (3000..), test (5000..) and Monte-Carlo (20000..) seeds."""

    def __post_init__(self) -> None:
        check_dataclass_fields(
            self,
            "ESConfig",
            ints={"iterations": 1, "pairs": 1, "episodes": 1, "snapshot_every": 1, "seed": 0},
            reals={"sigma": (0.0, None, True), "lr": (0.0, None, True)},
        )
        paddocks = (2 * self.pairs + 1) * self.episodes
        if paddocks > MAX_ENVS:
            raise ValueError(
                f"ESConfig: (2 * pairs + 1) * episodes = {paddocks} paddocks played at once, more than {MAX_ENVS}"
            )

    def with_seed(self, s: int) -> ESConfig:
        """This config for training seed ``s``: ``seed`` + 10_000 s (each training seed's episodes apart)."""
        return dataclasses.replace(self, seed=self.seed + 10_000 * check_training_seed(s))


class Population:
    """P actors of one architecture as stacked numpy weights, acting on (P, E, obs) at once."""

    def __init__(self, template: Actor) -> None:
        self.template = template
        self.shapes = [(m.in_features, m.out_features) for m in _linears(template)]
        self.scale = np.float32(template.obs_scale)

    def flatten(self, actor: Actor) -> np.ndarray:
        """The actor's weights as one float64 vector (each layer's W^T, then its bias)."""
        parts = [p for m in _linears(actor) for p in (m.weight.detach().numpy().T.ravel(), m.bias.detach().numpy())]
        return np.concatenate(parts).astype(np.float64)

    def layers(self, thetas: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """``thetas`` (P, D) as per-layer weights (P, in, out) and biases (P, out), float32."""
        out, k = [], 0
        for n_in, n_out in self.shapes:
            w = thetas[:, k : k + n_in * n_out].reshape(-1, n_in, n_out)
            k += n_in * n_out
            out.append((w.astype(np.float32), thetas[:, k : k + n_out].astype(np.float32)))
            k += n_out
        return out

    def act(self, layers: list[tuple[np.ndarray, np.ndarray]], obs: np.ndarray) -> np.ndarray:
        """Actions (P, E, A) of the P actors for observations (P, E, obs): the actor's forward pass."""
        x = obs * self.scale
        for j, (w, b) in enumerate(layers):
            x = np.einsum("pei,pio->peo", x, w) + b[:, None, :]
            if j < len(layers) - 1:
                np.maximum(x, 0.0, out=x)
        return np.tanh(x)

    def actor(self, theta: np.ndarray) -> Actor:
        """``theta`` as a standalone ``Actor``."""
        t = self.template
        actor = Actor(t.obs_dim, t.act_dim, t.hidden, t.obs_scale)
        with torch.no_grad():
            for (w, b), m in zip(self.layers(theta[None]), _linears(actor)):
                m.weight.copy_(torch.from_numpy(w[0].T.copy()))
                m.bias.copy_(torch.from_numpy(b[0].copy()))
        return actor


def _linears(actor: Actor) -> list[torch.nn.Linear]:
    return [m for m in actor.net if isinstance(m, torch.nn.Linear)]


@dataclass(frozen=True)
class Episodes:
    """P x E episodes played by ``play``: what an objective scores."""

    observations: np.ndarray
    """(P * E, T + 1, obs) flat observations; episode i's s_0 .. s_T are its first ``lengths[i] + 1`` rows."""
    lengths: np.ndarray
    """(P * E,) steps each episode took."""
    arrived: np.ndarray
    """(P * E,) whether it ended in the goal (terminated), else the time limit."""

    @property
    def steps(self) -> np.ndarray:
        """(P * E,) steps to the goal, ``FAILED_STEPS`` for an episode that does not arrive."""
        return np.where(self.arrived, self.lengths, FAILED_STEPS).astype(np.float64)


Objective = Callable[[Episodes], np.ndarray]
"""Per-episode values (P * E,) of a batch of episodes, to be maximised."""


def minus_steps(episodes: Episodes) -> np.ndarray:
    """The task's own objective: minus the steps to the goal (a failed episode costs ``FAILED_STEPS``)."""
    return -episodes.steps


def play(pop: Population, thetas: np.ndarray, seeds: list[int], env: ShepherdVectorEnv) -> Episodes:
    """Every actor of ``thetas`` (P, D) on every seed, in ``env``'s P * len(seeds) paddocks (actor p's
    episodes are rows p * E .. p * E + E - 1). ``env`` is reset here with the seeds, which rebuilds
    every paddock, so one env serves every call."""
    p, e = len(thetas), len(seeds)
    if env.num_envs != p * e:
        raise ValueError(f"play needs a vector env of {p} actors x {e} seeds = {p * e} paddocks, got {env.num_envs}")
    layers = pop.layers(thetas)
    obs, _ = env.reset(seed=seeds * p)
    history = [obs.reshape(p * e, -1)]
    done = np.zeros(p * e, bool)
    lengths, arrived = np.zeros(p * e, dtype=np.intp), np.zeros(p * e, bool)
    t = 0
    while not done.all():
        obs, _, terminated, truncated, _ = env.step(pop.act(layers, obs.reshape(p, e, -1)).reshape(p * e, -1))
        t += 1
        history.append(obs.reshape(p * e, -1))
        ended = (terminated | truncated) & ~done
        lengths[ended], arrived[ended] = t, terminated[ended]
        if ended.any():
            done |= ended
            env.pause(done.copy())
    return Episodes(np.stack(history, axis=1), lengths, arrived)


def rank_gradient(eps: np.ndarray, fitness: np.ndarray, sigma: float) -> np.ndarray:
    """The ES estimate of the fitness gradient from antithetic pairs: ``eps`` (n, D) and the fitness of
    theta + sigma eps_i (``fitness[:n]``) and theta - sigma eps_i (``fitness[n:]``), each fitness replaced
    by its centred rank in [-0.5, 0.5]: sum_i (r+_i - r-_i) eps_i / (2 n sigma)."""
    n = len(eps)
    ranks = np.empty(len(fitness))
    ranks[np.argsort(fitness)] = np.arange(len(fitness))
    ranks = ranks / (len(fitness) - 1) - 0.5
    return ((ranks[:n] - ranks[n:]) @ eps) / (2 * n * sigma)


class EvolutionStrategy:
    """The ES search from ``start``: ``step`` runs one iteration; ``theta`` is the current centre.

    It owns the vector env its candidates play in, built once (building one costs about a tenth of
    an iteration); ``close`` releases it."""

    def __init__(self, start: Actor, cfg: ESConfig, env_config: Any, rng: np.random.Generator, first_seed: int) -> None:
        self.cfg, self.rng = cfg, rng
        self.env = ShepherdVectorEnv((2 * cfg.pairs + 1) * cfg.episodes, config=env_config)
        self.population = Population(start)
        self.theta = self.population.flatten(start)
        self.m, self.v = np.zeros_like(self.theta), np.zeros_like(self.theta)
        self.iteration, self.next_seed = 0, int(first_seed)

    def step(self, objective: Objective) -> dict[str, float]:
        """One iteration on ``cfg.episodes`` fresh seeds; returns the centre's mean objective and steps
        on them (measured before the step)."""
        cfg = self.cfg
        eps = self.rng.standard_normal((cfg.pairs, self.theta.size))
        thetas = np.concatenate([self.theta[None], self.theta + cfg.sigma * eps, self.theta - cfg.sigma * eps])
        seeds = list(range(self.next_seed, self.next_seed + cfg.episodes))
        self.next_seed += cfg.episodes
        episodes = play(self.population, thetas, seeds, self.env)
        values = np.asarray(objective(episodes), dtype=np.float64).reshape(len(thetas), cfg.episodes)
        grad = rank_gradient(eps, values[1:].mean(axis=1), cfg.sigma)
        self.iteration += 1
        self.m = 0.9 * self.m + 0.1 * grad
        self.v = 0.999 * self.v + 0.001 * grad**2
        m_hat, v_hat = self.m / (1 - 0.9**self.iteration), self.v / (1 - 0.999**self.iteration)
        self.theta = self.theta + cfg.lr * m_hat / (np.sqrt(v_hat) + 1e-8)
        centre_steps = episodes.steps.reshape(len(thetas), cfg.episodes)[0]
        return {"centre_value": float(values[0].mean()), "centre_steps": float(centre_steps.mean())}

    def actor(self) -> Actor:
        """The current centre as an ``Actor``."""
        return self.population.actor(self.theta)

    def close(self) -> None:
        """Release the vector env."""
        self.env.close()
