"""The paper's figures as PNG files: BC loss (Fig. 2), t per AL-IRL iteration (Fig. 3), trajectories (Fig. 4).

Matplotlib is imported lazily and used through its object-oriented API on the Agg canvas
(no pyplot, no global state, no display needed). Every PNG is written atomically.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from shepherd_phys.fileio import atomic_path

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from shepherd_phys.config import ShepherdConfig


class Trajectory(Protocol):
    """What a trajectory plot needs from an episode (``shepherd_phys.rollout.Episode`` has it)."""

    dog_positions: np.ndarray
    gcm_positions: np.ndarray
    success: bool

    @property
    def steps(self) -> int: ...


def _figure(width: float, height: float) -> Figure:
    """A figure on the Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as a PNG at ``path``, atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def plot_bc_loss(losses: Mapping[str, Sequence[float]], path: str | os.PathLike[str],
                 xlabel: str = "epoch") -> Path:
    """Fig. 2: BC training loss per epoch; ``losses`` maps a curve name (e.g. "train") to its values."""
    fig = _figure(6, 4)
    ax = fig.add_subplot()
    for name, values in losses.items():
        values = np.asarray(values, dtype=np.float64)
        ax.plot(np.arange(1, len(values) + 1), values, label=name)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("mean squared error")
    ax.set_title("Behavioural cloning (DNN) training loss")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, path)


def plot_t_curve(t_values: Sequence[float], path: str | os.PathLike[str], epsilon: float = 2.0,
                 chosen: int | None = None, floor: float | None = None) -> Path:
    """Fig. 3: t = ||mu_E - mu_bar|| per AL-IRL iteration (0: the random initial policy pi_0),
    with the stop threshold epsilon, if given the iteration whose policy was returned, and if given
    the noise floor (||mu_E - mu|| of the demonstrator itself, ``agents.al_irl.noise_floor``)."""
    t = np.asarray(t_values, dtype=np.float64)
    fig = _figure(6, 4)
    ax = fig.add_subplot()
    iterations = np.arange(len(t))
    ax.plot(iterations, t, marker="o", label="t")
    ax.axhline(epsilon, color="grey", linestyle="--", label=f"ε = {epsilon:g}")
    if floor is not None:
        ax.axhline(floor, color="tab:red", linestyle="--",
                   label=f"noise floor: ‖μ_E − μ(demonstrator)‖ = {floor:.1f}")
    if chosen is not None:
        ax.plot(chosen, t[chosen], marker="*", markersize=14, color="tab:orange", linestyle="none",
                label=f"returned policy (iteration {chosen})")
    ax.set_xlabel("AL-IRL iteration (0: random initial policy π₀)")
    ax.set_ylabel("t = ‖μ_E − μ̄‖")
    ax.set_xticks(iterations)
    ax.set_ylim(bottom=0)
    ax.set_title("Distance to the demonstrator's feature expectation")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, path)


def _draw_paddock(ax: Axes, config: ShepherdConfig) -> None:
    """Paddock square, start area, target circle and obstacles, in paddock units."""
    from matplotlib.patches import Circle
    from matplotlib.patches import Polygon as PolygonPatch
    from matplotlib.patches import Rectangle

    from shepherd_phys.config import Segment

    size = config.task.paddock_size
    ax.add_patch(Rectangle((0, 0), size, size, fill=False, edgecolor="black", linewidth=1.5))
    x0, y0, x1, y1 = config.start_area
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor="grey",
                           linestyle=":", label="start area"))
    ax.add_patch(Circle(config.task.target, config.task.success_radius, color="green", alpha=0.25,
                        label="target"))
    for obstacle in config.task.obstacles:
        if isinstance(obstacle, Segment):
            (ax_, ay), (bx, by) = obstacle.a, obstacle.b
            ax.plot([ax_, bx], [ay, by], color="black", linewidth=max(1.0, 2 * obstacle.radius))
        else:
            ax.add_patch(PolygonPatch(np.asarray(obstacle.vertices), closed=True, color="black", alpha=0.6))
    ax.set_xlim(-2, size + 2)
    ax.set_ylim(-2, size + 2)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def plot_trajectories(episodes: Mapping[str, Trajectory], config: ShepherdConfig,
                      path: str | os.PathLike[str]) -> Path:
    """Fig. 4: one panel per setup with the dog's and the GCM's paths on the 150x150 paddock."""
    if not episodes:
        raise ValueError("plot_trajectories needs at least one episode")
    n = len(episodes)
    fig = _figure(4.2 * n, 5.0)
    axes: list[Any] = fig.subplots(1, n, squeeze=False)[0].tolist()
    for ax, (name, ep) in zip(axes, episodes.items()):
        _draw_paddock(ax, config)
        dog = np.asarray(ep.dog_positions)
        gcm = np.asarray(ep.gcm_positions)
        ax.plot(dog[:, 0], dog[:, 1], color="tab:blue", linewidth=0.9, label="dog")
        ax.plot(gcm[:, 0], gcm[:, 1], color="tab:red", linewidth=1.6, label="GCM")
        ax.plot(*dog[0], marker="o", color="tab:blue", linestyle="none")
        ax.plot(*gcm[0], marker="o", color="tab:red", linestyle="none")
        ax.plot(*gcm[-1], marker="x", color="tab:red", markersize=8, linestyle="none")
        outcome = "success" if ep.success else "fail"
        ax.set_title(f"{name}\n{ep.steps} steps, {outcome}", fontsize=10)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=9)
    return _save(fig, path)
