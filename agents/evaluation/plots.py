"""The paper's figures as PNG files: BC loss (Fig. 2), t per AL-IRL iteration (Fig. 3), trajectories (Fig. 4),
the learned AL-IRL reward over the paddock per iteration, the AL-IRL actors' saturation, and where
the AL-IRL policies collect their reward.

Matplotlib is imported lazily and used through its object-oriented API on the Agg canvas
(no pyplot, no global state, no display needed). Every PNG is written atomically.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from shepherd_phys.fileio import atomic_path
from shepherd_phys.layout import ObservationLayout

DOG_TO_GCM, DOG_TO_FURTHEST = (ObservationLayout().columns(name) for name in ("dog_to_gcm", "dog_to_furthest"))
"""The observation's columns of the paper's Table II vectors (one dog)."""

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from shepherd_phys.config import ShepherdConfig
    from shepherd_phys.rollout import Episode


def new_figure(width: float, height: float) -> Figure:
    """A figure on the Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as a PNG at ``path``, atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def plot_bc_loss(losses: Mapping[str, Sequence[float]], path: str | os.PathLike[str], xlabel: str = "epoch") -> Path:
    """Fig. 2: BC training loss per epoch; ``losses`` maps a curve name (e.g. "train") to its values."""
    fig = new_figure(6, 4)
    ax = fig.add_subplot()
    for name, values in losses.items():
        values = np.asarray(values, dtype=np.float64)
        ax.plot(np.arange(1, len(values) + 1), values, label=name)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("mean squared error")
    ax.set_title("Behavioural cloning (DNN) training loss")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def plot_t_over_seeds(
    t_runs: Sequence[Sequence[float]],
    path: str | os.PathLike[str],
    title: str = "AL-IRL",
    epsilon: float = 2.0,
    floor: float | None = None,
    chosen: Sequence[int] | None = None,
) -> Path:
    """Fig. 3 over training seeds: t = ||mu_E - mu_bar|| per AL-IRL iteration (0: the random initial
    policy pi_0), one thin line per seed, their median and min-max band, the stop threshold epsilon
    and, if given, the noise floor (``agents.irl.al_irl.noise_floor``) and each run's returned iteration.

    A run that stopped early keeps its last t for the later iterations (it would not have moved)."""
    if not t_runs or not all(len(t) for t in t_runs):
        raise ValueError("plot_t_over_seeds needs at least one non-empty run")
    width = max(len(t) for t in t_runs)
    t = np.array([list(run) + [run[-1]] * (width - len(run)) for run in t_runs], dtype=np.float64)
    iterations = np.arange(width)
    fig = new_figure(6, 4)
    ax = fig.add_subplot()
    for k, run in enumerate(t_runs):
        ax.plot(
            np.arange(len(run)),
            run,
            color="tab:blue",
            alpha=0.35,
            linewidth=1,
            label="one training seed" if k == 0 else None,
        )
    if len(t_runs) > 1:
        ax.fill_between(
            iterations, t.min(axis=0), t.max(axis=0), color="tab:blue", alpha=0.15, label="min–max over seeds"
        )
    ax.plot(iterations, np.median(t, axis=0), marker="o", color="tab:blue", label=f"median of {len(t_runs)} seed(s)")
    ax.axhline(epsilon, color="grey", linestyle="--", label=f"ε = {epsilon:g}")
    if floor is not None:
        ax.axhline(floor, color="tab:red", linestyle="--", label=f"noise floor ‖μ_E − μ(demonstrator)‖ = {floor:.1f}")
    if chosen is not None:
        picks = [(c, t_runs[k][c]) for k, c in enumerate(chosen)]
        ax.plot(
            *zip(*picks), marker="*", markersize=12, color="tab:orange", linestyle="none", label="returned iteration"
        )
    ax.set_xlabel("AL-IRL iteration (0: random initial policy π₀)")
    ax.set_ylabel("t = ‖μ_E − μ̄‖")
    ax.set_xticks(iterations)
    ax.set_ylim(bottom=0)
    ax.set_title(f"{title}: distance to the demonstrator's feature expectation")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_performance_profiles(
    profiles: Mapping[str, np.ndarray],
    cis: Mapping[str, np.ndarray],
    taus: np.ndarray,
    path: str | os.PathLike[str],
) -> Path:
    """Performance profiles (``agents.evaluation.seed_stats.performance_profiles``): the fraction of
    training runs whose demonstrator-normalised speed exceeds tau, with its 95 % bootstrap band."""
    fig = new_figure(7, 4)
    ax = fig.add_subplot()
    for k, (name, profile) in enumerate(profiles.items()):
        ax.plot(taus, profile, color=f"C{k}", label=name)
        ax.fill_between(taus, cis[name][0], cis[name][1], color=f"C{k}", alpha=0.15)
    ax.axvline(1.0, color="grey", linestyle="--", linewidth=1)
    ax.set_xlabel("τ: demonstrator's steps / run's steps (1 = as fast as the demonstrator)")
    ax.set_ylabel("fraction of training runs with score > τ")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("Performance profiles over training seeds")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    return save_figure(fig, path)


def plot_learning_curves(
    runs: Mapping[str, Mapping[str, Sequence[tuple[int, float]]]],
    tags: Sequence[str],
    path: str | os.PathLike[str],
    smooth: int = 1,
) -> Path:
    """One panel per tag of ``agents.logger`` scalars (``read_scalars``), one line per run: ``runs``
    maps a run's name to its curves. ``smooth`` > 1 draws a running mean over that many points."""
    fig = new_figure(4.5 * len(tags), 3.6)
    for k, tag in enumerate(tags):
        ax = fig.add_subplot(1, len(tags), k + 1)
        for j, (name, curves) in enumerate(runs.items()):
            if tag not in curves:
                continue
            steps, values = (np.asarray(v, dtype=np.float64) for v in zip(*curves[tag]))
            if smooth > 1 and len(values) >= smooth:
                values = np.convolve(values, np.ones(smooth) / smooth, mode="valid")
                steps = steps[smooth - 1 :]
            ax.plot(steps, values, color=f"C{j}", label=name, marker="o" if len(values) < 12 else None)
        ax.set_title(tag)
        ax.set_xlabel("iteration" if tag.startswith("al_irl/") else "env step")
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    return save_figure(fig, path)


def _scatter_iterations(
    ax: Axes, runs: Mapping[str, Sequence[Mapping[str, Any]]], x: str, y: str, x_scale: float = 1.0
) -> None:
    """One colour per run, one point per iteration at (``x_scale`` * row[x], row[y]): filled where it
    herds (``success_rate`` >= 90 %), hollow where it does not."""
    for k, (name, rows) in enumerate(runs.items()):
        xs = x_scale * np.array([r[x] for r in rows], dtype=np.float64)
        ys = np.array([r[y] for r in rows], dtype=np.float64)
        herds = np.array([r["success_rate"] >= 0.9 for r in rows], dtype=np.bool_)
        colour = f"C{k}"
        ax.scatter(xs[herds], ys[herds], color=colour, label=name)
        ax.scatter(xs[~herds], ys[~herds], facecolors="none", edgecolors=colour)


def plot_saturation(runs: Mapping[str, Sequence[Mapping[str, Any]]], path: str | os.PathLike[str]) -> Path:
    """Each AL-IRL iteration's policy as a point: its actor's saturation (``actor_saturation``:
    the share of pre-tanh outputs beyond +-3 on the demonstrated states) against its Monte-Carlo
    steps, filled where it herds (Monte-Carlo success >= 90 %); ``runs`` maps a run's name to its
    per-iteration log (``history``; entries without a saturation, e.g. pi_0, are skipped)."""
    fig = new_figure(6, 4)
    ax = fig.add_subplot()
    with_actor = {name: [h for h in history if "actor_saturation" in h] for name, history in runs.items()}
    _scatter_iterations(ax, with_actor, "actor_saturation", "mean_steps", x_scale=100.0)
    ax.set_xlabel("actor saturated (% of pre-tanh outputs beyond ±3 on demonstrated states)")
    ax.set_ylabel("Monte-Carlo steps per episode")
    ax.set_title("AL-IRL iterations (filled: herds, ≥ 90 % success; hollow: fails)")
    ax.set_xlim(-2, 102)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def plot_reward_sources(
    runs: Mapping[str, Sequence[Mapping[str, Any]]], demo_distance: float, path: str | os.PathLike[str]
) -> Path:
    """Each AL-IRL iteration's policy as a point: the median distance of its states to the nearest
    RBF centre (``distance``, in sigma) against the reward per step it collects there relative to
    the demonstrated states' (``reward_ratio``), filled where it herds (``success_rate`` >= 90 %);
    ``runs`` maps a run's name to its iterations. The dotted line is ``demo_distance`` (the
    demonstrated states' 99th percentile): right of it, normalised RBFs give a state its nearest
    centre's feature whole."""
    fig = new_figure(6, 4)
    ax = fig.add_subplot()
    _scatter_iterations(ax, runs, "distance", "reward_ratio")
    ax.axvline(demo_distance, color="grey", linestyle=":", label="demonstrated states (99 %)")
    ax.axhline(1.0, color="grey", linewidth=0.8)
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.margins(0.08)
    ax.set_xlabel("median distance of the policy's states to the nearest RBF centre (σ)")
    ax.set_ylabel("reward per step ÷ on demonstrated states")
    ax.set_title("AL-IRL iterations (filled: herds, ≥ 90 % success; hollow: fails)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def _draw_paddock(ax: Axes, config: ShepherdConfig) -> None:
    """Paddock square, start area, target circle and obstacles, in paddock units."""
    from matplotlib.patches import Circle, Rectangle
    from matplotlib.patches import Polygon as PolygonPatch

    from shepherd_phys.config import Segment

    size = config.task.paddock_size
    ax.add_patch(Rectangle((0, 0), size, size, fill=False, edgecolor="black", linewidth=1.5))
    x0, y0, x1, y1 = config.start_area
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor="grey", linestyle=":", label="start area"))
    ax.add_patch(Circle(config.task.target, config.task.success_radius, color="green", alpha=0.25, label="target"))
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


def plot_trajectories(episodes: Mapping[str, Episode], config: ShepherdConfig, path: str | os.PathLike[str]) -> Path:
    """Fig. 4: one panel per setup with the dog's and the GCM's paths on the 150x150 paddock."""
    if not episodes:
        raise ValueError("plot_trajectories needs at least one episode")
    n = len(episodes)
    fig = new_figure(4.2 * n, 5.0)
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
    return save_figure(fig, path)


def behind_flock_observations(
    gcm: np.ndarray, target: Sequence[float], dog_distance: float, spread: float
) -> np.ndarray:
    """Observations (N, 6) for GCM positions ``gcm`` (N, 2) with the dog ``dog_distance`` behind the
    flock (on the far side of the GCM from the target) and the furthest sheep ``spread`` from the
    GCM on the same side, i.e. between the GCM and the dog."""
    gcm = np.asarray(gcm, dtype=np.float64)
    to_target = gcm - np.asarray(target, dtype=np.float64)
    norm = np.linalg.norm(to_target, axis=1, keepdims=True)
    away = np.divide(to_target, norm, out=np.tile([np.sqrt(0.5), np.sqrt(0.5)], (len(gcm), 1)), where=norm > 1e-9)
    dog = gcm + dog_distance * away
    furthest = gcm + spread * away
    return np.concatenate([dog - gcm, dog - furthest, to_target], axis=1).astype(np.float32)


def plot_reward_maps(
    feature_map: Any,
    weights: Sequence[np.ndarray],
    config: ShepherdConfig,
    path: str | os.PathLike[str],
    demo_observations: Sequence[np.ndarray] = (),
    resolution: int = 61,
    titles: Sequence[str] | None = None,
) -> Path:
    """The learned reward R(s) = w . phi(s), w = theta / ||theta||, as a heat map over GCM positions,
    one panel per entry of ``weights`` (AL-IRL's theta^(1), theta^(2), ...: the rewards of its
    iterations), with the demonstrations' GCM paths drawn over it. A weight vector one longer than
    the feature map's K carries the absorbing goal's weight last (``ALIRLConfig.goal_feature``):
    it is left out of the map and printed in the panel's title.

    Each grid cell is the state ``behind_flock_observations`` builds: dog behind the flock relative
    to the target at the demonstrations' median dog-GCM distance, furthest sheep at their median
    GCM distance (both from ``demo_observations``, each an episode's (T+1, 6) observations; 8 and 3
    paddock units without them). Colours are per panel, symmetric about 0 (red > 0, blue < 0).
    """
    from matplotlib.colors import TwoSlopeNorm

    from shepherd_phys.rollout import positions_from_observations

    if not len(weights):
        raise ValueError("plot_reward_maps needs at least one weight vector")
    target = np.asarray(config.task.target, dtype=np.float64)
    demo_obs = [np.asarray(o, dtype=np.float64) for o in demo_observations]
    if demo_obs:
        stacked = np.concatenate(demo_obs)
        dog_distance = float(np.median(np.linalg.norm(stacked[:, DOG_TO_GCM], axis=1)))
        spread = float(np.median(np.linalg.norm(stacked[:, DOG_TO_GCM] - stacked[:, DOG_TO_FURTHEST], axis=1)))
    else:
        dog_distance, spread = 8.0, 3.0
    size = config.task.paddock_size
    xs = np.linspace(0.0, size, resolution)
    gx, gy = np.meshgrid(xs, xs)
    states = behind_flock_observations(np.column_stack([gx.ravel(), gy.ravel()]), target, dog_distance, spread)
    phi = np.asarray(feature_map(states), dtype=np.float64)
    n = len(weights)
    cols = min(n, 4)
    rows = (n + cols - 1) // cols
    fig = new_figure(3.6 * cols, 3.6 * rows + 0.5)
    axes = fig.subplots(rows, cols, squeeze=False)
    for i, ax in enumerate(axes.ravel()):
        if i >= n:
            ax.set_axis_off()
            continue
        w = np.asarray(weights[i], dtype=np.float64)
        w = w / max(np.linalg.norm(w), 1e-12)
        goal = f"\n(goal weight {w[-1]:+.2f})" if len(w) == phi.shape[1] + 1 else ""
        reward = (phi @ w[: phi.shape[1]]).reshape(gx.shape)
        vmax = max(float(np.abs(reward).max()), 1e-12)
        image = ax.imshow(
            reward,
            origin="lower",
            extent=(0, size, 0, size),
            cmap="RdBu_r",
            norm=TwoSlopeNorm(0.0, -vmax, vmax),
            interpolation="nearest",
        )
        for obs in demo_obs:
            _, gcm = positions_from_observations(obs, config)
            ax.plot(gcm[:, 0], gcm[:, 1], color="black", linewidth=0.6, alpha=0.6)
        ax.plot(*target, marker="*", color="gold", markersize=12, markeredgecolor="black", linestyle="none")
        ax.set_xlim(0, size)
        ax.set_ylim(0, size)
        ax.set_aspect("equal")
        ax.set_title(titles[i] if titles is not None else f"iteration {i + 1}: R = w⁽{i + 1}⁾·φ{goal}", fontsize=9)
        fig.colorbar(image, ax=ax, shrink=0.8)
    fig.suptitle(
        f"R(s) over GCM positions: dog {dog_distance:.0f} behind the flock,\n"
        f"furthest sheep {spread:.0f} from the GCM; lines: demonstrations' GCM paths",
        fontsize=9,
    )
    return save_figure(fig, path)
