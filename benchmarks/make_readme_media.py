"""Render the README's picture and animation of one seeded Strömbom-heuristic episode.

Writes ``renders/readme/episode.png`` (a mid-episode frame at full size) and
``renders/readme/episode.gif`` (about 6 s: 4.5 s of subsampled, downscaled frames, then the last one held 1.5 s).
Usage: ``python benchmarks/make_readme_media.py [--seed 3] [--out renders/readme]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np
from PIL import Image

import shepherd_phys  # noqa: F401  (registers ShepherdPhys-v0)
from shepherd_phys.fileio import atomic_path
from shepherd_phys.policies import StrombomShepherd
from shepherd_phys.rollout import run_episode


def record_frames(seed: int, n_sheep: int) -> list[np.ndarray]:
    """Every frame (after reset and after each step) of one heuristic episode."""
    env = gym.make("ShepherdPhys-v0", n_sheep=n_sheep, render_mode="rgb_array")
    frames: list[np.ndarray] = []
    episode = run_episode(env.unwrapped, StrombomShepherd(env.unwrapped.config), seed, frame_sink=frames.append)
    env.close()
    print(f"seed {seed}: {episode.steps} steps, success={episode.success}")
    return frames


def save_gif(path: Path, frames: list[np.ndarray], seconds: float, fps: int, width: int, hold: float) -> None:
    """Subsample ``frames`` evenly (first and last kept) to ``seconds`` at ``fps``, downscale, quantise to one shared palette."""
    count = min(len(frames), max(2, round(seconds * fps)))
    picked = [frames[i] for i in np.linspace(0, len(frames) - 1, count).round().astype(int)]
    small = [cv2.resize(f, (width, width), interpolation=cv2.INTER_AREA) for f in picked]
    # One palette for all frames (from a strip of samples) avoids colour flicker between frames.
    sample = np.concatenate(small[:: max(1, len(small) // 8)], axis=0)
    palette = Image.fromarray(sample).quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in small]
    durations = [round(1000 / fps)] * (len(images) - 1) + [round(1000 * hold)]
    with atomic_path(path) as tmp:
        images[0].save(tmp, save_all=True, append_images=images[1:], duration=durations, loop=0, optimize=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3, help="episode seed")
    parser.add_argument("--sheep", type=int, default=10, help="flock size")
    parser.add_argument("--out", type=Path, default=Path("renders/readme"), help="output folder")
    args = parser.parse_args()

    frames = record_frames(args.seed, args.sheep)
    png = args.out / "episode.png"
    with atomic_path(png) as tmp:
        Image.fromarray(frames[len(frames) // 2]).save(tmp, optimize=True)
    gif = args.out / "episode.gif"
    # 20 fps: GIF delays are whole centiseconds, so 50 ms per frame is exact.
    save_gif(gif, frames, seconds=4.5, fps=20, width=420, hold=1.5)
    for path in (png, gif):
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KB)")


if __name__ == "__main__":
    main()
