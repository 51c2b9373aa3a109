"""DDPG training throughput and success: ours (agents.ddpg) beside Stable-Baselines3's, same run.

Both train on ShepherdPhys-v0 (``ShepherdEnv`` directly) with the same hyperparameters:
networks [32, 16], batch 64, replay 100k, lr 1e-4 (actor and critic), gamma 0.99, tau 0.005,
Gaussian action noise 0.1, one gradient update per env step after the same
``learning_starts``, one torch thread. SB3 sees observations scaled by 1/150 (our networks
scale their input by the same factor), so both learn on the same input range. Ours also
follows the paper's per-episode epsilon schedule (``--epsilon-start 0`` for SB3's noise-only
exploration; ``--epsilon-decay``), and runs with the
paper's learning rates (``DDPGConfig.paper()``, not our critic default of 1e-3; ``--critic-lr``).
Throughput is env steps (with their update) per second of ``learn``; success is measured
afterwards on the same ``--eval-episodes`` seeds with ``shepherd_phys.rollout.run_episodes``.

    python benchmarks/bench_ddpg.py [--steps 20000] [--json]

Stable-Baselines3 is a benchmark-only extra (``pip install -e .[bench]``).
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch

from agents.ddpg import DDPG, DDPGConfig
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.rollout import run_episodes

OBS_SCALE = 1.0 / 150.0


class SB3Policy:
    """An SB3 model as a ``shepherd_phys.policies.Policy`` (deterministic, scaled input)."""

    name = "sb3-ddpg"

    def __init__(self, model) -> None:
        self.model = model

    def reset(self, seed: int | None = None) -> None:
        """Deterministic: nothing to reset."""

    def act(self, obs: np.ndarray, env) -> np.ndarray:
        return self.model.predict(obs * OBS_SCALE, deterministic=True)[0].astype(np.float32)


def success_rate(config, policy, episodes: int, seed: int) -> tuple[float, float]:
    """(success fraction, mean steps) of ``policy`` over ``episodes`` seeded episodes."""
    results = run_episodes(ShepherdEnv(config), policy, episodes, seed, progress=False, desc="eval")
    return float(np.mean([e.success for e in results])), float(np.mean([e.steps for e in results]))


def bench_ours(config, args) -> dict[str, float]:
    cfg = DDPGConfig.paper(learning_starts=args.learning_starts, seed=args.seed, critic_lr=args.critic_lr,
                           epsilon_start=args.epsilon_start, epsilon_decay=args.epsilon_decay)
    agent = DDPG(config, cfg)
    t0 = time.perf_counter()
    agent.learn(args.steps, progress=not args.json)
    seconds = time.perf_counter() - t0
    success, steps = success_rate(config, agent.policy(), args.eval_episodes, args.eval_seed)
    return {"steps_per_s": args.steps / seconds, "seconds": seconds, "success_rate": success, "eval_mean_steps": steps,
            "train_successes": int(sum(agent.log.episode_successes)), "train_episodes": agent.episodes}


def bench_sb3(config, args) -> dict[str, float]:
    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3.common.noise import NormalActionNoise

    env = ShepherdEnv(config)
    space = gym.spaces.Box(-np.inf, np.inf, env.observation_space.shape, np.float32)
    env = gym.wrappers.TransformObservation(env, lambda o: (o * OBS_SCALE).astype(np.float32), space)
    model = SB3DDPG(
        "MlpPolicy", env, learning_rate=1e-4, buffer_size=100_000, batch_size=64, learning_starts=args.learning_starts,
        tau=0.005, gamma=0.99, train_freq=1, gradient_steps=1,
        action_noise=NormalActionNoise(np.zeros(2), np.full(2, 0.1)),
        policy_kwargs={"net_arch": [32, 16]}, device="cpu", seed=args.seed, verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(args.steps, progress_bar=False)
    seconds = time.perf_counter() - t0
    success, steps = success_rate(config, SB3Policy(model), args.eval_episodes, args.eval_seed)
    return {"steps_per_s": args.steps / seconds, "seconds": seconds, "success_rate": success, "eval_mean_steps": steps}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="training env steps each (default %(default)s)")
    parser.add_argument("--learning-starts", type=int, default=1_000)
    parser.add_argument("--sheep", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--epsilon-start", type=float, default=DDPGConfig.epsilon_start,
                        help="ours only (paper 1; 0 = Gaussian noise only, as SB3)")
    parser.add_argument("--epsilon-decay", type=float, default=DDPGConfig.epsilon_decay, help="ours only (paper 0.995)")
    parser.add_argument("--critic-lr", type=float, default=1e-4, help="ours only (default: the paper's, as SB3's lr)")
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--eval-seed", type=int, default=5000)
    parser.add_argument("--skip-sb3", action="store_true", help="measure ours only")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = make_config(n_sheep=args.sheep)
    results = {"steps": args.steps, "ours": bench_ours(config, args)}
    if not args.skip_sb3:
        results["sb3"] = bench_sb3(config, args)
        results["speedup"] = results["ours"]["steps_per_s"] / results["sb3"]["steps_per_s"]
    if args.json:
        print(json.dumps(results, indent=2))
        return
    print(f"DDPG on ShepherdPhys-v0, {args.steps} steps each, 1 torch thread, eval {args.eval_episodes} episodes")
    print(f"{'impl':<8}{'steps/s':>10}{'seconds':>10}{'success':>10}{'eval steps':>12}")
    for name in ("ours", "sb3"):
        if name in results:
            r = results[name]
            success = f"{100 * r['success_rate']:.0f}%"
            print(f"{name:<8}{r['steps_per_s']:>10.0f}{r['seconds']:>10.1f}{success:>10}{r['eval_mean_steps']:>12.1f}")
    if "speedup" in results:
        print(f"speedup ours / sb3: {results['speedup']:.2f}x")


if __name__ == "__main__":
    main()
