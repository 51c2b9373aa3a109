"""Our DDPG beside Stable-Baselines3's PPO, TD3 and DDPG on the same CPU time of one core, same run.

Why: the README's RL numbers need anchors measured on this machine in this run, not figures
from other papers or other days. Every algorithm learns ShepherdPhys-v0 (the default world,
``shepherd_phys.config.make_config()``) on the env's own reward, on one torch thread, and is
scored on the same held-out test episodes.

For each training seed s in ``--seeds``:

1. ``ddpg``: our DDPG with its defaults, ``DDPGConfig(seed=s)``, trained through the registry for
   ``--steps`` env steps (as ``bench_ddpg_variants.py`` does). Its training CPU time C_s (process
   CPU seconds of the registry's ``train``: construction, learning and checkpoints; one thread) is
   the budget of the others for that seed. CPU time, not wall time: on an idle core the two are
   equal, and on a shared machine CPU time still gives every algorithm the same amount of work.
2. ``sb3_ppo``, ``sb3_td3``, ``sb3_ddpg``: SB3's algorithms with seed s, each stopped by a
   callback once C_s CPU seconds have passed since just before its model was built
   (``learn(total_timesteps=10**12, callback=...)``). Settings:

   - PPO: 8 envs (``make_vec_env``, a ``DummyVecEnv``, env i seeded s + i) and SB3's defaults
     (n_steps 2048 per env, batch 64, 10 epochs, lr 3e-4, [64, 64] tanh). SB3 checks the
     callback only while collecting, so PPO may overrun C_s by one update phase (a few
     seconds); its CPU seconds are reported as measured.
   - TD3 and DDPG: one env and SB3's defaults (lr 1e-3, batch 256, buffer 1M, [400, 300]
     ReLU, one update per env step; TD3: policy delay 2, target noise 0.2 clipped at 0.5),
     except ``learning_starts=1000`` (ours: uniform random actions for the first 1000 steps;
     SB3's 100) and Gaussian exploration noise of std 0.1 (``NormalActionNoise``, as ours and
     as SB3's own TD3/DDPG examples; SB3's default is no noise at all, i.e. no exploration
     after the random warm-up).
   - ``sb3_td3_small``: TD3 as above with our networks' size (32-16 hidden units) and batch (64), so
     that one update costs what ours costs and the budget buys a like number of steps.
   - Observations are multiplied by 1/150 (``DDPGConfig().obs_scale``, a ``TransformObservation``
     wrapper, also at evaluation) because our networks scale their input by that factor: both
     then learn on inputs in [-1, 1], as SB3's docs advise, and the comparison does not measure
     input normalisation (``bench_ddpg.py`` does the same). ``--sb3-raw-obs`` feeds SB3 the raw
     observations (up to +-150) instead.

Every trained policy is then run deterministically (PPO: the Gaussian's mean; TD3/DDPG: the
actor) with ``agents.evaluation.metrics.evaluate`` on the held-out test episodes (``--eval-episodes``
50 from seed 5000). An SB3 model is wrapped as a ``shepherd_phys.policies.Policy`` without
``act_batch``, so ``evaluate`` plays it on the single env through ``model.predict`` (the batched
env would need row-exact batch actions, which torch does not promise). Per algorithm and seed it
prints success, mean steps (failed episodes count with the steps they ran, 1000), env steps
trained and CPU seconds; per algorithm, the IQM over seeds of the per-seed mean steps
(``rliable.metrics.aggregate_iqm``: the middle 3 of 5 seeds) and the mean success, as a Markdown
table. Each run also records its wall seconds. ``--out`` writes everything as JSON (rewritten after every run, so an interrupted
benchmark keeps what it finished). Env steps differ between algorithms: the budget is time.

    OMP_NUM_THREADS=1 python benchmarks/bench_rl.py [--steps 100000] [--seeds 0 1 2 3 4] \
        [--algos ddpg sb3_ppo sb3_td3 sb3_ddpg] [--out renders/bench_rl.json]

Stable-Baselines3 is a benchmark-only extra (``pip install -e .[bench]``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from rliable.metrics import aggregate_iqm
from stable_baselines3 import DDPG as SB3DDPG
from stable_baselines3 import PPO, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.evaluation.metrics import DEFAULT_TEST_SEED, evaluate
from agents.registry import algorithm
from agents.rl.ddpg import DDPGConfig
from shepherd_phys.config import ShepherdConfig, make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.fileio import write_json_atomic

ALGOS = ("ddpg", "sb3_ppo", "sb3_td3", "sb3_td3_small", "sb3_ddpg")
LABELS = {
    "ddpg": "ours: DDPG (defaults)",
    "sb3_ppo": "SB3 PPO",
    "sb3_td3": "SB3 TD3",
    "sb3_td3_small": "SB3 TD3, our network size",
    "sb3_ddpg": "SB3 DDPG",
}
HUGE_TIMESTEPS = 10**12
"""``total_timesteps`` of the SB3 runs: never reached, the CPU-time callback stops them."""
PPO_ENVS = 8
LEARNING_STARTS = DDPGConfig().learning_starts
NOISE_STD = DDPGConfig().noise_std
SB3_SETTINGS: dict[str, dict[str, Any]] = {
    "sb3_ppo": {"n_envs": PPO_ENVS},
    "sb3_td3": {"n_envs": 1, "learning_starts": LEARNING_STARTS, "action_noise_std": NOISE_STD},
    "sb3_td3_small": {
        "n_envs": 1,
        "learning_starts": LEARNING_STARTS,
        "action_noise_std": NOISE_STD,
        "net_arch": list(DDPGConfig().hidden),
        "batch_size": DDPGConfig().batch_size,
    },
    "sb3_ddpg": {"n_envs": 1, "learning_starts": LEARNING_STARTS, "action_noise_std": NOISE_STD},
}
"""What differs from SB3's defaults (recorded in the JSON)."""


class CPUBudget(BaseCallback):
    """Stops ``learn`` at the first env step after ``deadline`` (``time.process_time()`` seconds): CPU
    time, so that a run that shares the cores with other work still gets the same amount of work."""

    def __init__(self, deadline: float) -> None:
        super().__init__()
        self.deadline = deadline

    def _on_step(self) -> bool:
        return time.process_time() < self.deadline


class SB3Policy:
    """A trained SB3 model as a ``shepherd_phys.policies.Policy``: deterministic ``predict`` on the
    observation scaled as in training. No ``act_batch``: ``evaluate`` uses the single env."""

    def __init__(self, model: BaseAlgorithm, name: str, obs_scale: float) -> None:
        self.model = model
        self.name = name
        self.obs_scale = np.float32(obs_scale)

    def reset(self, seed: int | None = None) -> None:
        """Deterministic policy: nothing to reset."""

    def act(self, obs: np.ndarray, env: Any = None) -> np.ndarray:
        action = self.model.predict(np.asarray(obs, dtype=np.float32) * self.obs_scale, deterministic=True)[0]
        action = np.asarray(action, dtype=np.float32)
        return action if env is None else action.reshape(env.action_space.shape)


def env_factory(env_config: ShepherdConfig, obs_scale: float) -> Callable[[], gym.Env]:
    """A maker of the training env: ``ShepherdEnv``, its observations times ``obs_scale`` (unless 1)."""

    def make() -> gym.Env:
        env = ShepherdEnv(env_config)
        if obs_scale == 1.0:
            return env
        space = env.observation_space
        scaled = gym.spaces.Box(space.low * obs_scale, space.high * obs_scale, space.shape, np.float32)
        scale = np.float32(obs_scale)
        return gym.wrappers.TransformObservation(env, lambda o: (o * scale).astype(np.float32), scaled)

    return make


def build_sb3(name: str, env_config: ShepherdConfig, seed: int, obs_scale: float) -> BaseAlgorithm:
    """The SB3 model ``name`` (SB3's defaults but for ``SB3_SETTINGS``) on its training env(s)."""
    make = env_factory(env_config, obs_scale)
    common = {"seed": seed, "device": "cpu", "verbose": 0}
    if name == "sb3_ppo":
        vec = make_vec_env(make, n_envs=PPO_ENVS, seed=seed, vec_env_cls=DummyVecEnv)
        return PPO("MlpPolicy", vec, **common)
    noise = NormalActionNoise(np.zeros(2), np.full(2, NOISE_STD))
    cls = SB3DDPG if name == "sb3_ddpg" else TD3
    small = SB3_SETTINGS[name].get("net_arch")  # sb3_td3_small: our 32-16 networks and batch 64
    sizes = {"policy_kwargs": {"net_arch": small}, "batch_size": SB3_SETTINGS[name]["batch_size"]} if small else {}
    return cls("MlpPolicy", make(), learning_starts=LEARNING_STARTS, action_noise=noise, **sizes, **common)


def score(policy: Any, env_config: ShepherdConfig, episodes: int, eval_seed: int) -> dict[str, Any]:
    """Success rate and mean steps of ``policy`` on the test episodes (plus per-episode steps)."""
    result = evaluate(policy, env_config, episodes, eval_seed, progress=False)
    return {
        "success_rate": result.success_rate,
        "mean_steps": float(result.steps.mean()),
        "episode_steps": result.steps.tolist(),
    }


def run_ddpg(env_config: ShepherdConfig, seed: int, steps: int, episodes: int, eval_seed: int) -> dict[str, Any]:
    """Train our DDPG (defaults, seed ``seed``) for ``steps`` env steps and score it."""
    with tempfile.TemporaryDirectory() as tmp:  # checkpoints as `train ddpg` does
        cpu0 = time.process_time()
        trained = algorithm("ddpg").train(DDPGConfig(seed=seed), env_config, f"{tmp}/ddpg", steps=steps)
        cpu = time.process_time() - cpu0
        policy = trained.policy()
    return {
        "env_steps": int(trained.summary["steps"]),
        "wall_seconds": trained.seconds,
        "cpu_seconds": cpu,
        **score(policy, env_config, episodes, eval_seed),
    }


def run_sb3(
    name: str, env_config: ShepherdConfig, seed: int, budget: float, obs_scale: float, episodes: int, eval_seed: int
) -> dict[str, Any]:
    """Train SB3's ``name`` for ``budget`` CPU seconds (model construction included) and score it."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    model = build_sb3(name, env_config, seed, obs_scale)
    model.learn(HUGE_TIMESTEPS, callback=CPUBudget(cpu0 + budget), progress_bar=False)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    model.env.close()
    return {
        "env_steps": int(model.num_timesteps),
        "wall_seconds": seconds,
        "cpu_seconds": cpu,
        "budget_seconds": budget,
        **score(SB3Policy(model, name, obs_scale), env_config, episodes, eval_seed),
    }


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Over seeds: IQM of the per-seed mean steps, mean success, mean env steps and CPU seconds."""
    mean_steps = np.array([row["mean_steps"] for row in rows])
    return {
        "seeds": [row["seed"] for row in rows],
        "iqm_mean_steps": float(aggregate_iqm(mean_steps)),
        "mean_success_rate": float(np.mean([row["success_rate"] for row in rows])),
        "mean_env_steps": float(np.mean([row["env_steps"] for row in rows])),
        "mean_cpu_seconds": float(np.mean([row["cpu_seconds"] for row in rows])),
    }


def markdown_table(summaries: dict[str, dict[str, Any]]) -> str:
    """The README table: one row per algorithm."""
    lines = [
        "| algorithm | seeds | env steps trained (mean) | CPU s (mean) | success (mean) | steps (IQM of seed means) |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in summaries.items():
        lines.append(
            f"| {LABELS[name]} | {len(s['seeds'])} | {s['mean_env_steps']:.0f} | {s['mean_cpu_seconds']:.0f} "
            f"| {100 * s['mean_success_rate']:.0f} % | {s['iqm_mean_steps']:.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000, help="our DDPG's env steps (sets the time budget)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--algos", nargs="+", choices=ALGOS, default=list(ALGOS))
    parser.add_argument(
        "--budget", type=float, default=None, help="CPU seconds per SB3 run when ddpg is not in --algos"
    )
    parser.add_argument("--sb3-raw-obs", action="store_true", help="SB3 learns on raw observations (no 1/150)")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--eval-seed", type=int, default=DEFAULT_TEST_SEED)
    parser.add_argument("--out", type=Path, default=None, help="JSON results file (e.g. under renders/)")
    args = parser.parse_args(argv)
    algos = [name for name in ALGOS if name in args.algos]
    if "ddpg" not in algos and args.budget is None:
        parser.error("without ddpg in --algos, give the SB3 runs' CPU budget with --budget")
    if args.budget is not None and args.budget <= 0:
        parser.error("--budget must be positive")

    torch.set_num_threads(1)
    env_config = make_config()
    check_env(ShepherdEnv(env_config), warn=True)  # SB3 takes the env as it is: Box obs, Box(-1, 1, (2,)) actions
    obs_scale = 1.0 if args.sb3_raw_obs else DDPGConfig().obs_scale
    rows: dict[str, list[dict[str, Any]]] = {name: [] for name in algos}
    results: dict[str, Any] = {
        "command": " ".join(sys.argv),
        "steps": args.steps,
        "budget": args.budget,
        "eval_seed": args.eval_seed,
        "eval_episodes": args.eval_episodes,
        "sb3_obs_scale": obs_scale,
        "ddpg_config": DDPGConfig().to_dict(),
        "sb3_settings": {name: SB3_SETTINGS[name] for name in algos if name in SB3_SETTINGS},
        "versions": {"stable_baselines3": stable_baselines3.__version__, "torch": torch.__version__},
        "runs": rows,
        "complete": False,
    }

    def save() -> None:
        if args.out is not None:
            write_json_atomic(args.out, results)

    for seed in args.seeds:
        budget = args.budget
        for name in algos:
            if name == "ddpg":
                row = run_ddpg(env_config, seed, args.steps, args.eval_episodes, args.eval_seed)
                budget = row["cpu_seconds"] if args.budget is None else args.budget
            else:
                assert budget is not None
                row = run_sb3(name, env_config, seed, budget, obs_scale, args.eval_episodes, args.eval_seed)
            rows[name].append({"seed": seed, **row})
            print(
                f"{name} seed {seed}: success {100 * row['success_rate']:.0f} %  mean steps {row['mean_steps']:.1f}  "
                f"{row['env_steps']} env steps  {row['wall_seconds']:.0f} s ({row['cpu_seconds']:.0f} s CPU)",
                flush=True,
            )
            save()

    summaries = {name: summarise(rows[name]) for name in algos}
    results["summary"] = summaries
    results["markdown"] = markdown_table(summaries)
    results["complete"] = True
    save()
    print()
    print(results["markdown"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
