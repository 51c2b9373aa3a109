"""One RL step of pure AL-IRL, measured as it learns: a fresh DDPG from a random actor on the first
reward w = (mu_E - mu_0) / ||mu_E - mu_0||, with Monte-Carlo statistics of its actor every ``--every`` steps.

Per snapshot it prints epsilon, ||mu_E - mu||, w . mu (the RL step's own objective; the
demonstrations' w . mu_E beside it), the share of the actor's pre-tanh outputs beyond +-3 on the
demonstrated states (saturation) and the Monte-Carlo success rate and steps (seeds 20000..,
``ALIRLConfig.mc_seed``). ``--set`` overrides ``ALIRLConfig.pure()``, ``--ddpg`` its DDPG config.

    python benchmarks/alirl_rl_step.py --demos /tmp/pure/demos.npz --steps 120000 --set goal_feature=false
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
import torch

from agents.data.demonstrations import Demonstrations
from agents.irl.al_irl import (
    ALIRLConfig,
    add_demonstrations,
    feature_reward,
    fit_feature_map,
    monte_carlo_mu,
    new_agent,
)
from agents.irl.feature_expectations import feature_expectations
from shepherd_phys.policies import RandomPolicy


def _overrides(items: list[str]) -> dict:
    return {k: json.loads(v) for k, v in (item.split("=", 1) for item in items)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", required=True)
    parser.add_argument("--steps", type=int, default=120_000)
    parser.add_argument("--every", type=int, default=10_000)
    parser.add_argument("--iteration", type=int, default=1, help="seeds the DDPG as AL-IRL's iteration i does")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=JSON", help="ALIRLConfig overrides")
    parser.add_argument("--ddpg", nargs="*", default=[], metavar="FIELD=JSON", help="DDPGConfig overrides")
    args = parser.parse_args()
    demos = Demonstrations.load(args.demos)
    env_config = demos.env_config()
    base = ALIRLConfig.pure(**_overrides(args.set))
    cfg = dataclasses.replace(base, ddpg=dataclasses.replace(base.ddpg, **_overrides(args.ddpg)))
    fmap = fit_feature_map(demos, cfg)
    mu_e = feature_expectations(fmap, demos.episodes(), cfg.gamma, cfg.absorbing_goal, cfg.goal_feature)

    def estimate(policy):
        mu, episodes = monte_carlo_mu(env_config, policy, fmap, cfg)
        steps = np.array([len(ep.observations) - 1 for ep in episodes])
        return mu, np.mean([ep.terminated for ep in episodes]), steps

    mu_0, _, _ = estimate(RandomPolicy())
    w = (mu_e - mu_0) / np.linalg.norm(mu_e - mu_0)
    print(f"t_1 = {np.linalg.norm(mu_e - mu_0):.2f}; w . mu_0 = {w @ mu_0:.2f}, w . mu_E = {w @ mu_e:.2f}", flush=True)
    agent = new_agent(env_config, cfg, args.iteration, None)
    if cfg.demo_replay:
        add_demonstrations(agent, demos)
    agent.reward_fn = feature_reward(fmap, w, cfg, env_config)
    demo_obs = torch.as_tensor(demos.observations, dtype=torch.float32)
    t0, done = time.perf_counter(), 0
    while done < args.steps:
        agent.learn(args.every, progress=False)
        done += args.every
        mu, success, steps = estimate(agent.policy())
        saturated = agent.actor.module.saturation(demo_obs)
        print(
            f"{done:7d} steps: epsilon {agent.epsilon:.2f}, ||mu_E - mu|| {np.linalg.norm(mu_e - mu):6.2f}, "
            f"w . mu {w @ mu:6.2f}, saturated {saturated:.2f}, MC success {success:4.0%}, "
            f"steps {steps.mean():6.1f} ± {steps.std():5.1f} [{time.perf_counter() - t0:.0f} s]",
            flush=True,
        )


if __name__ == "__main__":
    main()
