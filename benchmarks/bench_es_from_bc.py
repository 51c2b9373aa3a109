"""How much faster than its BC start can any actor near it be? Evolution strategies on the true objective.

Issue 18 asks the hybrid's RL step to make BC 3 % faster than the planner it imitates. This script
asks whether such an actor exists near the BC start at all, with a search that needs neither a
reward model nor a critic: OpenAI-style evolution strategies (Salimans et al. 2017; ``agents.rl.es``,
also the RL step of ``train al-irl --es``) on the actor's weights, maximising minus the mean episode length (a failed episode counts 1000 steps) over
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
from agents.irl.al_irl import ALIRLConfig, LearnedReturn, fit_feature_map, monte_carlo_mu
from agents.irl.feature_expectations import feature_expectations
from agents.irl.projection import projection_init
from agents.registry import algorithm
from agents.rl.es import ESConfig, EvolutionStrategy, minus_steps
from agents.rl.networks import Actor, ActorPolicy
from shepherd_phys.builtin import builtin_policy
from shepherd_phys.config import make_config
from shepherd_phys.fileio import write_json_atomic
from shepherd_phys.policies import RandomPolicy

MC_SEED = 20_000
"""First Monte-Carlo episode seed of the search (AL-IRL's Monte-Carlo seeds; never a test seed)."""


def learned_objective(seed: int, demos: Any, env_config: Any, goal_feature: bool) -> LearnedReturn:
    """The hybrid's first RL objective for training seed ``seed``: features, mu_E, w = mu_E - mu(random)."""
    cfg = ALIRLConfig(goal_feature=goal_feature).with_seed(seed)
    fmap = fit_feature_map(demos, cfg)
    mu_expert = feature_expectations(fmap, demos.episodes(), cfg.gamma, cfg.absorbing_goal, cfg.goal_feature)
    mu0, _ = monte_carlo_mu(env_config, RandomPolicy(), fmap, cfg)
    _, theta, _ = projection_init(mu_expert, mu0)
    return LearnedReturn(fmap, theta / np.linalg.norm(theta), cfg)


def search(seed: int, demos: Any, env_config: Any, args: argparse.Namespace) -> dict[str, Any]:
    """BC for training seed ``seed``, then the ES search from it; the validation trace."""
    with tempfile.TemporaryDirectory() as tmp:
        start = algorithm("bc").train(BCConfig().with_seed(seed), demos, f"{tmp}/bc").policy().actor

    def validate(actor: Actor) -> float:
        policy = ActorPolicy(actor, "es")
        return float(evaluate(policy, env_config, args.eval_episodes, args.eval_seed, progress=False).steps.mean())

    objective = learned_objective(seed, demos, env_config, args.goal_feature) if args.objective == "learned" else None
    es_cfg = ESConfig(args.iterations, args.pairs, args.sigma, args.lr, args.episodes)
    es = EvolutionStrategy(start, es_cfg, env_config, np.random.default_rng(seed), MC_SEED)
    trace = [{"iteration": 0, "validation_steps": validate(es.actor())}]
    t0 = time.perf_counter()
    for it in range(1, args.iterations + 1):
        centre = es.step(minus_steps if objective is None else objective)
        if it % args.eval_every == 0 or it == args.iterations:
            row = {"iteration": it, "centre_mc_steps": centre["centre_steps"], "validation_steps": validate(es.actor())}
            if objective is not None:
                row["centre_w_mu"] = centre["centre_value"]
            trace.append(row)
            print(f"  seed {seed} iteration {it}: {trace[-1]} ({time.perf_counter() - t0:.0f} s)", flush=True)
    es.close()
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
