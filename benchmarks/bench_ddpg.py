"""DDPG training throughput and success: ours (agents.rl.ddpg) beside Stable-Baselines3's, same run.

Both train on ShepherdPhys-v0 (``ShepherdEnv`` directly) with identical settings: networks
[32, 16] (ReLU, tanh actor output, PyTorch default init in both), batch 64, replay 100k,
gamma 0.99, tau 0.005, the same actor and critic learning rates (``--actor-lr``,
``--critic-lr``; defaults are ``DDPGConfig``'s 1e-4 / 1e-3, the paper's are 1e-4 / 1e-4),
uniform random actions for the same ``--learning-starts`` steps, then the actor's action plus
Gaussian noise ``--noise-std`` clipped to [-1, 1], one gradient update per env step, one torch
thread. Ours runs with epsilon 0: SB3 has no epsilon schedule, so the paper's decaying
epsilon would make ours explore far more (epsilon is still 0.74 after 60 episodes) and the
comparison would measure exploration, not the implementation. SB3 sees observations scaled by
1/150 (a ``TransformObservation`` wrapper) because our networks scale their input by the same
factor, so both learn on the same input range. SB3's separate critic learning rate is set by
``_SB3DDPG`` (stock SB3 DDPG uses one rate for both networks).

Throughput is env steps (with their update) per second of ``learn``; success is measured
afterwards on the same ``--eval-episodes`` seeds with ``shepherd_phys.rollout.run_episodes``.
Each ``--seeds`` value trains both implementations once (seeded init, exploration, replay).

    python benchmarks/bench_ddpg.py [--steps 20000] [--seeds 0 1 2] [--json]

Stable-Baselines3 is a benchmark-only extra (``pip install -e .[bench]``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.registry import algorithm
from agents.rl.ddpg import DDPGConfig
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.rollout import run_episodes

OBS_SCALE = DDPGConfig().obs_scale  # as our networks scale their input
IMPLS = ("ours", "sb3")


class SB3Policy:
    """An SB3 model as a ``shepherd_phys.policies.Policy`` (deterministic, scaled input)."""

    name = "sb3-ddpg"

    def __init__(self, model) -> None:
        self.model = model

    def reset(self, seed: int | None = None) -> None:
        """Deterministic: nothing to reset."""

    def act(self, obs: np.ndarray, env) -> np.ndarray:
        return self.model.predict(obs * OBS_SCALE, deterministic=True)[0].astype(np.float32)


def evaluate(config, policy, episodes: int, seed: int) -> dict[str, float]:
    """Success rate, mean steps, and reward per action / steps of the successful episodes."""
    results = run_episodes(ShepherdEnv(config), policy, episodes, seed, progress=False, desc="eval")
    wins = [e for e in results if e.success]
    nan = float("nan")
    return {
        "success_rate": len(wins) / len(results),
        "eval_mean_steps": float(np.mean([e.steps for e in results])),
        "success_reward_per_action": float(np.mean([e.reward_per_action for e in wins])) if wins else nan,
        "success_mean_steps": float(np.mean([e.steps for e in wins])) if wins else nan,
    }


def bench_ours(config, args, seed: int) -> dict[str, float]:
    cfg = DDPGConfig(
        actor_lr=args.actor_lr,
        critic_lr=args.critic_lr,
        learning_starts=args.learning_starts,
        noise_std=args.noise_std,
        epsilon_start=0.0,
        seed=seed,
    )
    with tempfile.TemporaryDirectory() as tmp:  # training checkpoints as it goes (as `train ddpg` does)
        trained = algorithm("ddpg").train(cfg, config, f"{tmp}/ddpg", progress=not args.json, steps=args.steps)
        policy = trained.policy()
    return {
        "steps_per_s": args.steps / trained.seconds,
        "seconds": trained.seconds,
        **evaluate(config, policy, args.eval_episodes, args.eval_seed),
    }


def bench_sb3(config, args, seed: int) -> dict[str, float]:
    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.utils import update_learning_rate

    class _SB3DDPG(SB3DDPG):
        """SB3 DDPG with separate actor and critic learning rates (stock SB3 applies one to both)."""

        def _update_learning_rate(self, optimizers) -> None:
            update_learning_rate(self.actor.optimizer, args.actor_lr)
            update_learning_rate(self.critic.optimizer, args.critic_lr)

    env = ShepherdEnv(config)
    space = gym.spaces.Box(-np.inf, np.inf, env.observation_space.shape, np.float32)
    env = gym.wrappers.TransformObservation(env, lambda o: (o * OBS_SCALE).astype(np.float32), space)
    model = _SB3DDPG(
        "MlpPolicy",
        env,
        learning_rate=args.actor_lr,
        buffer_size=100_000,
        batch_size=64,
        learning_starts=args.learning_starts,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(2), np.full(2, args.noise_std)),
        policy_kwargs={"net_arch": [32, 16]},
        device="cpu",
        seed=seed,
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(args.steps, progress_bar=False)
    seconds = time.perf_counter() - t0
    return {
        "steps_per_s": args.steps / seconds,
        "seconds": seconds,
        **evaluate(config, SB3Policy(model), args.eval_episodes, args.eval_seed),
    }


def _mean(values: list[float]) -> float:
    """Mean ignoring NaN (seeds without a successful episode); NaN if all are NaN."""
    finite = [v for v in values if not np.isnan(v)]
    return float(np.mean(finite)) if finite else float("nan")


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over seeds; success-episode statistics are means over the seeds that had any."""
    out: dict[str, Any] = {}
    for name in IMPLS:
        if name in runs[0]:
            out[name] = {key: _mean([r[name][key] for r in runs]) for key in runs[0][name]}
    if "sb3" in out:
        out["speedup"] = out["ours"]["steps_per_s"] / out["sb3"]["steps_per_s"]
    return out


def print_table(results: dict[str, Any], args) -> None:
    print(
        f"DDPG on ShepherdPhys-v0, {args.steps} steps each, actor lr {args.actor_lr:g}, critic lr "
        f"{args.critic_lr:g}, noise {args.noise_std:g}, epsilon 0, learning_starts {args.learning_starts}, "
        f"1 torch thread, eval {args.eval_episodes} episodes from seed {args.eval_seed}"
    )
    print(
        f"{'seed':<6}{'impl':<6}{'steps/s':>9}{'seconds':>9}{'success':>9}{'eval steps':>12}"
        f"{'win r/act':>11}{'win steps':>11}{'ratio':>7}"
    )
    rows = [(str(r["seed"]), r) for r in results["runs"]] + [("mean", results["mean"])]
    for label, r in rows:
        for name in IMPLS:
            if name not in r:
                continue
            x = r[name]
            ratio = f"{r['ours']['steps_per_s'] / r['sb3']['steps_per_s']:.2f}x" if name == "sb3" else ""
            print(
                f"{label:<6}{name:<6}{x['steps_per_s']:>9.0f}{x['seconds']:>9.1f}{100 * x['success_rate']:>8.0f}%"
                f"{x['eval_mean_steps']:>12.1f}{x['success_reward_per_action']:>11.4f}"
                f"{x['success_mean_steps']:>11.1f}{ratio:>7}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="training env steps each (default %(default)s)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="training seeds (default %(default)s)")
    parser.add_argument("--learning-starts", type=int, default=1_000)
    parser.add_argument("--sheep", type=int, default=10)
    parser.add_argument("--actor-lr", type=float, default=DDPGConfig.actor_lr, help="both (paper 1e-4)")
    parser.add_argument("--critic-lr", type=float, default=DDPGConfig.critic_lr, help="both (paper 1e-4)")
    parser.add_argument("--noise-std", type=float, default=DDPGConfig.noise_std, help="both, Gaussian")
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--eval-seed", type=int, default=5000)
    parser.add_argument("--skip-sb3", action="store_true", help="measure ours only")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = make_config(n_sheep=args.sheep)
    runs = []
    for seed in args.seeds:
        run: dict[str, Any] = {"seed": seed, "ours": bench_ours(config, args, seed)}
        if not args.skip_sb3:
            run["sb3"] = bench_sb3(config, args, seed)
        runs.append(run)
        print(f"seed {seed}: {json.dumps(run)}", file=sys.stderr, flush=True)
    results = {
        "steps": args.steps,
        "settings": {k: v for k, v in vars(args).items() if k != "json"},
        "runs": runs,
        "mean": summarise(runs),
    }
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print_table(results, args)


if __name__ == "__main__":
    main()
