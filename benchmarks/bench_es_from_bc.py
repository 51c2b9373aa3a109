"""How much faster than its BC start can any actor near it be? Evolution strategies on the true objective.

Issue 18 asks the hybrid's RL step to make BC 3 % faster than the planner it imitates. This script
asks whether such an actor exists near the BC start at all, with a search that needs neither a
reward model nor a critic: OpenAI-style evolution strategies (Salimans et al. 2017) on the actor's
weights, maximising minus the mean episode length (a failed episode counts 1000 steps) over
Monte-Carlo episodes. Per iteration: ``--pairs`` antithetic pairs theta +- sigma eps and the centre,
all played on the same ``--episodes`` fresh seeds from 20000 on (common random numbers), in one
``ShepherdVectorEnv``; centred-rank fitness shaping; an Adam step of ``--lr`` along the estimate.

Per training seed s: 20 demonstrations of ``--demonstrator`` (the planner by default; seeds 0..19,
as ``reproduce`` records them), BC
(``BCConfig().with_seed(s)``, as ``train bc --seed s``), then ``--iterations`` ES iterations. The
centre is evaluated on the VALIDATION episodes ``--eval-seed`` .. (3000..3049; the test seeds 5000+
are refused) before the search and every ``--eval-every`` iterations. Prints, per seed, BC's and
the final centre's validation steps and the fewest any evaluated centre reached (the last is picked
on validation itself: an upper bound on what selection could find, not a result), and the
demonstrator's.

``--objective learned`` asks the next question: does the hybrid's learned reward pay for speed?
The search then maximises w . mu instead, the RL step's own objective in its first iteration: the RBF
features of ``ALIRLConfig().with_seed(s)`` fitted on the demonstrations, w = mu_E - mu(random) (the
projection method's theta^(1), scaled to unit norm), mu estimated on the same common Monte-Carlo
episodes with the absorbing goal's tail (``--goal-feature``: the goal as its own feature, as the pure
variant has it). Episode length is then only measured, never optimised.

    OMP_NUM_THREADS=1 python benchmarks/bench_es_from_bc.py [--seeds 0 1 2 3 4] [--iterations 100] \
        [--sigma 0.02] [--lr 0.005] [--pairs 8] [--episodes 16] [--demonstrator planner|strombom] \
        [--objective steps|learned] [--goal-feature] [--out renders/es_from_bc.json]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rliable.metrics import aggregate_iqm

from agents.bc import BCConfig
from agents.data.demonstrations import record_demonstrations
from agents.evaluation.metrics import DEFAULT_TEST_SEED, evaluate
from agents.irl.al_irl import ALIRLConfig, fit_feature_map, monte_carlo_mu
from agents.irl.feature_expectations import discounted_feature_sum, feature_expectations
from agents.irl.features import RBFFeatureMap
from agents.irl.projection import projection_init
from agents.registry import algorithm
from agents.rl.networks import Actor, ActorPolicy
from shepherd_phys.builtin import builtin_policy
from shepherd_phys.config import make_config
from shepherd_phys.fileio import write_json_atomic
from shepherd_phys.policies import RandomPolicy
from shepherd_phys.vector import ShepherdVectorEnv

MC_SEED = 20_000
"""First Monte-Carlo episode seed of the search (AL-IRL's Monte-Carlo seeds; never a test seed)."""
FAILED_STEPS = 1000.0
"""What a failed episode costs the search: the step limit."""


class Population:
    """P actors of one architecture as stacked numpy weights, acting on (P, E, obs) at once."""

    def __init__(self, template: Actor) -> None:
        self.template = template
        linears = [m for m in template.net if isinstance(m, torch.nn.Linear)]
        self.shapes = [(m.in_features, m.out_features) for m in linears]
        self.scale = np.float32(template.obs_scale)

    def flatten(self, actor: Actor) -> np.ndarray:
        """The actor's weights as one float64 vector (each layer's W^T, then its bias)."""
        linears = [m for m in actor.net if isinstance(m, torch.nn.Linear)]
        parts = [p for m in linears for p in (m.weight.detach().numpy().T.ravel(), m.bias.detach().numpy())]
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
        linears = [m for m in actor.net if isinstance(m, torch.nn.Linear)]
        with torch.no_grad():
            for (w, b), m in zip(self.layers(theta[None]), linears):
                m.weight.copy_(torch.from_numpy(w[0].T.copy()))
                m.bias.copy_(torch.from_numpy(b[0].copy()))
        return actor


class LearnedObjective:
    """w . mu of each episode (Eq. 22 with the absorbing goal): the hybrid's first RL objective."""

    def __init__(self, fmap: RBFFeatureMap, w: np.ndarray, cfg: ALIRLConfig) -> None:
        self.fmap, self.w, self.cfg = fmap, w, cfg

    def __call__(self, observations: np.ndarray, lengths: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        """Per episode i of ``observations`` (episodes, steps + 1, obs), whose first ``lengths[i] + 1``
        rows are its s_0 .. s_T: w . (its discounted feature sum, ``discounted_feature_sum``)."""
        cfg = self.cfg
        return np.array(
            [
                self.w
                @ discounted_feature_sum(
                    self.fmap, obs[: n + 1], cfg.gamma, bool(done), cfg.absorbing_goal, cfg.goal_feature
                )
                for obs, n, done in zip(observations, lengths, terminated)
            ]
        )


def play(
    pop: Population, thetas: np.ndarray, seeds: list[int], env_config: Any, objective: LearnedObjective | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Steps (P, E) each actor takes on each seed (``FAILED_STEPS`` where it does not arrive) and, with
    an ``objective``, its value for each episode, (P, E)."""
    p, e = len(thetas), len(seeds)
    layers = pop.layers(thetas)
    env = ShepherdVectorEnv(p * e, config=env_config)
    obs, _ = env.reset(seed=seeds * p)
    history = [obs]
    done, steps = np.zeros(p * e, bool), np.full(p * e, FAILED_STEPS)
    lengths, arrived = np.zeros(p * e, dtype=np.intp), np.zeros(p * e, bool)
    t = 0
    while not done.all():
        obs, _, terminated, truncated, _ = env.step(pop.act(layers, obs.reshape(p, e, -1)).reshape(p * e, -1))
        t += 1
        if objective is not None:
            history.append(obs)
        ended = (terminated | truncated) & ~done
        steps[ended & terminated] = t
        lengths[ended], arrived[ended] = t, terminated[ended]
        if ended.any():
            done |= ended
            env.pause(done.copy())
    values = None if objective is None else objective(np.stack(history, axis=1), lengths, arrived).reshape(p, e)
    return steps.reshape(p, e), values


def learned_objective(seed: int, demos: Any, env_config: Any, goal_feature: bool) -> LearnedObjective:
    """The hybrid's first RL objective for training seed ``seed``: features, mu_E, w = mu_E - mu(random)."""
    cfg = ALIRLConfig(goal_feature=goal_feature).with_seed(seed)
    fmap = fit_feature_map(demos, cfg)
    mu_expert = feature_expectations(fmap, demos.episodes(), cfg.gamma, cfg.absorbing_goal, cfg.goal_feature)
    mu0, _ = monte_carlo_mu(env_config, RandomPolicy(), fmap, cfg)
    _, theta, _ = projection_init(mu_expert, mu0)
    return LearnedObjective(fmap, theta / np.linalg.norm(theta), cfg)


def search(seed: int, demos: Any, env_config: Any, args: argparse.Namespace) -> dict[str, Any]:
    """BC for training seed ``seed``, then the ES search from it; the validation trace."""
    with tempfile.TemporaryDirectory() as tmp:
        start = algorithm("bc").train(BCConfig().with_seed(seed), demos, f"{tmp}/bc").policy().actor
    pop = Population(start)

    def validate(theta: np.ndarray) -> float:
        policy = ActorPolicy(pop.actor(theta), "es")
        return float(evaluate(policy, env_config, args.eval_episodes, args.eval_seed, progress=False).steps.mean())

    objective = learned_objective(seed, demos, env_config, args.goal_feature) if args.objective == "learned" else None
    rng = np.random.default_rng(seed)
    theta = pop.flatten(start)
    m, v = np.zeros_like(theta), np.zeros_like(theta)
    trace = [{"iteration": 0, "validation_steps": validate(theta)}]
    t0, mc = time.perf_counter(), MC_SEED
    for it in range(1, args.iterations + 1):
        eps = rng.standard_normal((args.pairs, theta.size))
        thetas = np.concatenate([theta[None], theta + args.sigma * eps, theta - args.sigma * eps])
        steps, values = play(pop, thetas, list(range(mc, mc + args.episodes)), env_config, objective)
        mean_steps = steps.mean(axis=1)
        mc += args.episodes
        fitness = -mean_steps[1:] if values is None else values.mean(axis=1)[1:]
        ranks = np.empty(len(fitness))
        ranks[np.argsort(fitness)] = np.arange(len(fitness))
        ranks = ranks / (len(fitness) - 1) - 0.5
        grad = ((ranks[: args.pairs] - ranks[args.pairs :]) @ eps) / (2 * args.pairs * args.sigma)
        m = 0.9 * m + 0.1 * grad
        v = 0.999 * v + 0.001 * grad**2
        theta = theta + args.lr * (m / (1 - 0.9**it)) / (np.sqrt(v / (1 - 0.999**it)) + 1e-8)
        if it % args.eval_every == 0 or it == args.iterations:
            row = {"iteration": it, "centre_mc_steps": float(mean_steps[0]), "validation_steps": validate(theta)}
            if values is not None:
                row["centre_w_mu"] = float(values[0].mean())
            trace.append(row)
            print(f"  seed {seed} iteration {it}: {trace[-1]} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return {"seed": seed, "trace": trace, "seconds": time.perf_counter() - t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--sigma", type=float, default=0.02, help="perturbation std in weight units")
    parser.add_argument("--lr", type=float, default=0.005, help="Adam step size")
    parser.add_argument("--pairs", type=int, default=8, help="antithetic pairs per iteration")
    parser.add_argument("--episodes", type=int, default=16, help="Monte-Carlo episodes per iteration")
    parser.add_argument("--eval-every", type=int, default=10)
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, default=3000)
    parser.add_argument("--demonstrator", default="planner", help="built-in policy BC imitates (default planner)")
    parser.add_argument(
        "--objective",
        choices=("steps", "learned"),
        default="steps",
        help="maximise minus the episode length (default) or the hybrid's first learned reward w . mu",
    )
    parser.add_argument("--goal-feature", action="store_true", help="with --objective learned: the goal's own feature")
    parser.add_argument("--out", type=Path, default=None, help="JSON results file (under renders/)")
    args = parser.parse_args()
    if args.eval_seed + args.eval_episodes > DEFAULT_TEST_SEED:
        parser.error(f"validation episodes must stay below the test seeds {DEFAULT_TEST_SEED}+")
    for name in ("iterations", "pairs", "episodes", "eval_every", "eval_episodes"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1")
    if not (args.sigma > 0 and args.lr > 0):
        parser.error("--sigma and --lr must be positive")
    if args.goal_feature and args.objective != "learned":
        parser.error("--goal-feature needs --objective learned")
    torch.set_num_threads(1)
    env_config = make_config()
    expert = builtin_policy(args.demonstrator, env_config)
    demos = record_demonstrations(env_config, expert, n_episodes=20, seed=0, progress=False)
    shown = evaluate(expert, env_config, args.eval_episodes, args.eval_seed, progress=False).steps.mean()
    report: dict[str, Any] = {"args": {k: str(v) for k, v in vars(args).items()}, "demonstrator_steps": shown}
    print(f"{args.demonstrator}: {shown:.2f} validation steps", flush=True)
    lines = ["| seed | BC | ES, last | ES, fewest evaluated | last / demonstrator |", "|---|---|---|---|---|"]
    for seed in args.seeds:
        run = search(seed, demos, env_config, args)
        report[f"seed{seed}"] = run
        steps = [row["validation_steps"] for row in run["trace"]]
        lines.append(f"| {seed} | {steps[0]:.2f} | {steps[-1]:.2f} | {min(steps[1:]):.2f} | {steps[-1] / shown:.3f} |")
        if args.out is not None:
            write_json_atomic(args.out, report)
    last = [report[f"seed{s}"]["trace"][-1]["validation_steps"] for s in args.seeds]
    print("\n" + "\n".join(lines))
    print(f"\n{args.demonstrator} {shown:.2f}; ES last, IQM over seeds {aggregate_iqm(np.array(last)):.2f}")


if __name__ == "__main__":
    main()
