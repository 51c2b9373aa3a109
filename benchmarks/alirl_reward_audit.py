"""Where each AL-IRL iteration's policy earns its reward: on demonstrated states, or off them?

    python benchmarks/alirl_reward_audit.py --demos DEMOS CHECKPOINT [CHECKPOINT ...] [--plot PNG]

For each iteration i of each AL-IRL checkpoint (``train al-irl --out``), with its reward
w = theta / ||theta||, prints:

- w . mu of the iteration's policy (its actor rolled out again on the run's Monte-Carlo seeds,
  which reproduces the training's estimate: "stored") and of the demonstrations (w . mu_E);
- the best the demonstrations can do by stopping after tau steps and holding the flock there
  (``agents.irl.stopping``): if it beat finishing, an exact RL step would park the flock on the
  demonstrated states;
- where the policy's states lie: their median distance to the nearest RBF centre in sigma (the
  demonstrated states' median and 99th percentile are printed first), the mean largest feature
  (near 1: far from every centre, a normalised RBF map gives a state one centre's feature
  whole), the background feature's mean share if the map has one, and the reward per step on
  the policy's states against the demonstrated states'.

``--plot`` draws every iteration of every run as a point, distance against the reward-per-step
ratio (``agents.evaluation.plots.plot_reward_sources``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.checkpoint import load_checkpoint
from agents.data.demonstrations import Demonstrations
from agents.evaluation.plots import plot_reward_sources
from agents.irl.al_irl import ALIRLConfig, monte_carlo_mu
from agents.irl.features import RBFFeatureMap
from agents.irl.stopping import stopping_summary, stopping_values
from agents.rl.ddpg import load_actor
from agents.rl.networks import ActorPolicy


def centre_distances(fmap: RBFFeatureMap, states: np.ndarray) -> np.ndarray:
    """Each state's distance to its nearest centre, in sigma."""
    return np.sqrt(fmap.squared_distances(states).min(1)) / fmap.sigma


def audit(checkpoint: Path, demos: Demonstrations) -> tuple[list[dict[str, Any]], float]:
    """Print one run's iterations; return their rows and the demonstrated states' 99th-percentile distance."""
    ckpt = load_checkpoint(checkpoint, expected_kind="al-irl")
    cfg = ALIRLConfig.from_dict(ckpt.meta["config"])
    fmap = RBFFeatureMap.from_arrays(ckpt.arrays["features"])
    irl = ckpt.arrays["irl"]
    episodes = demos.episodes()
    demo_states = np.concatenate([ep.observations for ep in episodes]).astype(np.float64)
    demo_phi = fmap(demo_states)
    d = centre_distances(fmap, demo_states)
    print(
        f"{checkpoint}: demonstrated states lie {np.median(d):.2f} sigma from their nearest centre "
        f"(99th percentile {np.percentile(d, 99):.2f}); their largest feature is {demo_phi.max(1).mean():.2f} on average"
    )
    rows = []
    for i in range(1, len(irl["mus"])):
        w = irl["thetas"][i - 1] / np.linalg.norm(irl["thetas"][i - 1])
        best = stopping_summary(stopping_values(fmap, episodes, w, cfg.gamma, cfg.absorbing_goal, cfg.goal_feature))
        actor = load_actor(checkpoint, "al-irl", tensor=f"actor_{i}")
        mu, runs = monte_carlo_mu(demos.env_config(), ActorPolicy(actor), fmap, cfg)
        states = np.concatenate([ep.observations for ep in runs]).astype(np.float64)
        phi, wk = fmap(states), w[: fmap.n_features]
        row = {
            "distance": float(np.median(centre_distances(fmap, states))),
            "reward_ratio": float(np.mean(phi @ wk) / np.mean(demo_phi @ wk)),
            "success_rate": float(np.mean([ep.success for ep in runs])),
        }
        rows.append(row)
        background = f", background {phi[:, -1].mean():.2f}" if fmap.n_features > fmap.k else ""
        print(
            f"iteration {i}: w.mu pi_i {w @ mu:6.2f} (stored {w @ irl['mus'][i]:6.2f}; MC success "
            f"{row['success_rate']:4.0%}), demonstrations {best['reward_demonstrator']:6.2f}, "
            f"stopped at step {best['stop_step']} {best['reward_stopped']:6.2f} | pi_i's states: "
            f"{row['distance']:5.2f} sigma from a centre, largest feature {phi.max(1).mean():.2f}{background}, "
            f"reward per step {np.mean(phi @ wk):+.4f} (demonstrated states {np.mean(demo_phi @ wk):+.4f})",
            flush=True,
        )
    return rows, float(np.percentile(d, 99))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", type=Path, help="AL-IRL checkpoint directories")
    parser.add_argument("--demos", required=True, type=Path, help="the demonstrations they were trained on")
    parser.add_argument("--plot", type=Path, help="PNG of every iteration: distance against reward ratio")
    args = parser.parse_args()
    torch.set_num_threads(1)
    runs, demo_distance = {}, 0.0
    try:
        demos = Demonstrations.load(args.demos)
        for checkpoint in args.checkpoints:
            runs[checkpoint.name], demo_distance = audit(checkpoint, demos)
    except (OSError, ValueError) as exc:  # a missing or foreign file: one line, not a traceback
        parser.error(str(exc))
    rows = [row for run in runs.values() for row in run]
    for name, keep in (("fail", lambda r: r["success_rate"] <= 0.05), ("herd", lambda r: r["success_rate"] >= 0.9)):
        chosen = [r for r in rows if keep(r)]
        if chosen:
            distance = np.array([r["distance"] for r in chosen])
            ratio = np.array([r["reward_ratio"] for r in chosen])
            print(
                f"{name}: {len(chosen)} iterations, median distance {np.median(distance):.2f} sigma "
                f"({distance.min():.2f}-{distance.max():.2f}), reward per step {np.median(ratio):.2f} x the "
                f"demonstrated states' (median; {ratio.min():.2f}-{ratio.max():.2f})"
            )
    if args.plot:
        print(plot_reward_sources(runs, demo_distance, args.plot))


if __name__ == "__main__":
    main()
