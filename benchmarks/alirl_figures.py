"""Fig. 3 (t per iteration) and the learned reward per iteration from an AL-IRL checkpoint.

    python benchmarks/alirl_figures.py --ckpt DIR --demos PATH.npz --out renders/alirl [--floor F]

Writes ``fig3_t.png`` (``agents.evaluation.plots.plot_t_over_seeds``) and ``reward_maps.png``
(``agents.evaluation.plots.plot_reward_maps``: R = w . phi for theta^(1), theta^(2), ... beside the
demonstrations' GCM paths) into ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from agents.checkpoint import load_checkpoint
from agents.data.demonstrations import Demonstrations
from agents.evaluation.plots import plot_reward_maps, plot_t_over_seeds
from agents.irl.features import RBFFeatureMap


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ckpt", required=True)
    parser.add_argument("--demos", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--floor", type=float, default=None, help="noise floor line on Fig. 3")
    args = parser.parse_args()
    ckpt = load_checkpoint(args.ckpt, expected_kind="al-irl")
    irl = ckpt.arrays["irl"]
    fmap = RBFFeatureMap.from_arrays(ckpt.arrays["features"])
    demos = Demonstrations.load(args.demos)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n_trained = len(ckpt.meta["history"]) - 1  # thetas[i] was the reward of iteration i + 1
    plot_t_over_seeds([irl["t_history"]], out / "fig3_t.png", floor=args.floor, chosen=[int(ckpt.meta["chosen_index"])])
    plot_reward_maps(
        fmap,
        list(irl["thetas"][:n_trained]),
        demos.env_config(),
        out / "reward_maps.png",
        demo_observations=[e.observations for e in demos.episodes()],
    )
    print(f"wrote {out / 'fig3_t.png'} and {out / 'reward_maps.png'} ({n_trained} iterations)")


if __name__ == "__main__":
    main()
