"""Teleoperation: a person herds the flock in a Tk window and every finished episode is saved.

The window shows the env's own OpenCV frame and steps the env in real time. The dog heads
for the mouse pointer (speed proportional to distance, capped at full speed) unless arrow
keys / WASD are held, which override the mouse. Each finished episode is appended to the
demonstrations file at once (atomic rewrite), so closing the window, a crash or Ctrl-C
loses at most the episode in progress.

The control mapping and the session bookkeeping are plain functions and classes, testable
without a display; only :class:`TeleopWindow` touches Tk (imported lazily, so this module
imports where Tk is missing).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from shepherd_phys.config import ShepherdConfig, check_int, make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.render import Renderer
from shepherd_phys.rollout import Episode, EpisodeRecorder
from shepherd_phys.team import MultiShepherd

HZ_RANGE = (0.1, 100.0)
"""Real-time step rates a person can play at (Tk's timer resolution is 1 ms)."""

POLICY_NAME = "human"
"""The ``policy`` recorded in the metadata of teleoperated demonstrations."""

KEY_DIRECTIONS: dict[str, tuple[float, float]] = {
    "left": (-1.0, 0.0),
    "a": (-1.0, 0.0),
    "kp_left": (-1.0, 0.0),
    "right": (1.0, 0.0),
    "d": (1.0, 0.0),
    "kp_right": (1.0, 0.0),
    "up": (0.0, -1.0),
    "w": (0.0, -1.0),
    "kp_up": (0.0, -1.0),
    "down": (0.0, 1.0),
    "s": (0.0, 1.0),
    "kp_down": (0.0, 1.0),
}
"""Movement keys (lower-cased Tk keysyms) to directions in screen pixels (x right, y down)."""


@dataclass(frozen=True)
class TeleopConfig:
    """Settings of one teleoperation session."""

    out: Path
    """Demonstrations file (``.npz``) the episodes are appended to."""
    episodes: int = 20
    """Episodes to record; the window closes by itself after the last."""
    seed: int = 0
    """Seed of the first episode; episode i uses ``seed + i``."""
    preset: str = "open"
    """World preset (``open`` or ``gate``)."""
    n_sheep: int = 10
    """Flock size."""
    n_dogs: int = 1
    """Dogs; the person steers dog 0, the others follow ``shepherd_phys.team.MultiShepherd``."""
    max_steps: int = 1000
    """Episode step limit."""
    hz: float = 10.0
    """Env steps per second (real time)."""
    overwrite: bool = False
    """Replace an existing file with the first finished episode instead of extending it."""
    full_speed_distance: float = 10.0
    """Pointer distance (paddock units) at and beyond which the dog runs at full speed."""
    frame_size: int = 600
    """Side of the rendered frame in pixels."""
    pause_between: float = 1.0
    """Seconds the final frame of an episode stays up before the next one starts."""
    settings: dict[str, Any] = field(default_factory=dict)
    """Any other world settings (``shepherd_phys.config.make_config`` overrides, as ``--set`` gives them)."""

    def __post_init__(self) -> None:
        for name, low in (("episodes", 1), ("seed", 0)):
            object.__setattr__(self, name, check_int(f"teleop {name}", getattr(self, name), low))
        if not (isinstance(self.hz, (int, float)) and HZ_RANGE[0] <= self.hz <= HZ_RANGE[1]):
            raise ValueError(
                f"teleop hz must be between {HZ_RANGE[0]:g} and {HZ_RANGE[1]:g} steps per second, got {self.hz!r}"
            )

    def env_config(self) -> ShepherdConfig:
        """The env config recorded with every episode."""
        return make_config(
            self.preset, n_sheep=self.n_sheep, n_dogs=self.n_dogs, max_steps=self.max_steps, **self.settings
        )


# -- control mapping (pure) --------------------------------------------------------------


def clip_norm(vector: np.ndarray, max_norm: float = 1.0) -> np.ndarray:
    """``vector`` scaled down to norm ``max_norm`` if it is longer."""
    norm = float(np.linalg.norm(vector))
    return vector * (max_norm / norm) if norm > max_norm else vector


def pointer_action(pointer: np.ndarray, dog: np.ndarray, full_speed_distance: float) -> np.ndarray:
    """Action that moves the dog towards ``pointer`` (world units): speed grows with the
    distance and is full (norm 1) from ``full_speed_distance`` on."""
    delta = (np.asarray(pointer, np.float64) - np.asarray(dog, np.float64)) / full_speed_distance
    return clip_norm(delta).astype(np.float32)


def key_direction(held: Iterable[str]) -> np.ndarray | None:
    """Unit screen direction (x right, y down) of the held movement keys; zeros when they
    cancel out; ``None`` when no movement key is held (the mouse steers)."""
    dirs = [KEY_DIRECTIONS[k] for k in {k.lower() for k in held} if k in KEY_DIRECTIONS]
    if not dirs:
        return None
    total = np.sum(np.array(dirs, dtype=np.float64), axis=0)
    # A key and its WASD twin (Left + a) add up to 2: count each direction once.
    total = np.sign(total)
    norm = float(np.linalg.norm(total))
    return total / norm if norm > 0 else total


def screen_to_world_direction(direction: np.ndarray) -> np.ndarray:
    """A screen direction (y down) as a world direction (y up)."""
    return np.array([direction[0], -direction[1]], dtype=np.float64)


def choose_action(
    held_keys: Iterable[str],
    pointer_world: np.ndarray | None,
    dog_world: np.ndarray,
    full_speed_distance: float,
) -> np.ndarray:
    """The action for this step: held keys win; else head for the pointer; else stand still
    (pointer outside the frame)."""
    keys = key_direction(held_keys)
    if keys is not None:
        return screen_to_world_direction(keys).astype(np.float32)
    if pointer_world is None:
        return np.zeros(2, dtype=np.float32)
    return pointer_action(pointer_world, dog_world, full_speed_distance)


def team_action(person: np.ndarray, helpers: MultiShepherd | None, obs: np.ndarray, env: ShepherdEnv) -> np.ndarray:
    """The env's action: the person's (2,) alone with one dog; with several, the helpers'
    heuristic (D, 2) action with row 0 replaced by the person's."""
    if helpers is None:
        return person
    action = helpers.act(obs, env)
    action[0] = person
    return action


# -- session bookkeeping (pure) ---------------------------------------------------------


@dataclass
class TeleopSession:
    """Which episode is played next and what has been saved; appends finished episodes."""

    out: Path
    env_config: ShepherdConfig
    n_episodes: int
    seed: int
    overwrite: bool = False
    saved: int = 0
    """Episodes of this session written to ``out``."""
    discarded: int = 0
    """Episodes thrown away with Backspace."""
    in_file: int = 0
    """Episodes in ``out`` after the last save (earlier sessions included)."""

    @property
    def done(self) -> bool:
        return self.saved >= self.n_episodes

    @property
    def current_seed(self) -> int:
        """Seed of the episode being played (a discarded episode is replayed on the same seed)."""
        return self.seed + self.saved

    def save(self, episode: Episode) -> int:
        """Append ``episode`` atomically (the first one replaces the file with ``overwrite``);
        returns the number of episodes now in the file."""
        from agents.data.demonstrations import append_episode

        first = self.saved == 0
        self.in_file = append_episode(
            self.out, episode, self.env_config, POLICY_NAME, overwrite=self.overwrite and first
        )
        self.saved += 1
        return self.in_file

    def discard(self) -> None:
        self.discarded += 1


def _existing(path: Path, env_config: ShepherdConfig) -> tuple[Any, str | None]:
    """The demonstrations already at ``path`` (or None) and why they cannot be extended (or None)."""
    if not path.exists():
        return None, None
    from agents.data.demonstrations import Demonstrations, append_refusal

    try:
        demos = Demonstrations.load(path)
    except ValueError as exc:
        return None, f"{exc}; pass --overwrite to replace it"
    refusal = append_refusal(demos, env_config, POLICY_NAME)
    return demos, (f"{path} was {refusal}; use another --out or --overwrite" if refusal else None)


def check_existing(path: Path, env_config: ShepherdConfig) -> str | None:
    """Why the episodes cannot be appended to the file at ``path`` (``None`` if they can):
    checked before the window opens, so a mismatch never costs a played episode."""
    return _existing(path, env_config)[1]


def first_seed(seed: int, episodes: int, used: Iterable[int]) -> int:
    """``seed``, or the seed after the highest ``used`` one if any of ``seed .. seed + episodes - 1``
    is already used, so a session never records a seed its file already holds."""
    used = list(used)
    return max(used) + 1 if any(seed <= u < seed + episodes for u in used) else seed


def status_text(
    session: TeleopSession, steps: int, max_steps: int, episode_return: float, success: bool, paused: bool
) -> str:
    """The status line under the frame."""
    rpa = episode_return / steps if steps else 0.0
    parts = [
        f"episode {min(session.saved + 1, session.n_episodes)} of {session.n_episodes} (seed {session.current_seed})",
        f"step {steps}/{max_steps}",
        f"reward/action {rpa:+.3f}",
        f"success {'yes' if success else 'no'}",
        f"saved {session.saved}",
    ]
    return "   ".join(parts) + ("   [PAUSED]" if paused else "")


HELP_TEXT = (
    "mouse: dog follows the pointer   arrows/WASD: steer   space: pause   Backspace: discard episode   Esc: quit"
)


# -- the window ---------------------------------------------------------------------------


@dataclass
class _Keys:
    """Held movement keys, with X11 auto-repeat's release/press pairs filtered out."""

    held: set[str] = field(default_factory=set)
    pending_release: dict[str, str] = field(default_factory=dict)


class TeleopWindow:
    """The Tk window: frame, status line, input handling and the real-time step loop."""

    def __init__(self, root: Any, cfg: TeleopConfig, session: TeleopSession) -> None:
        import tkinter as tk

        self.root = root
        self.cfg = cfg
        self.session = session
        self.env = ShepherdEnv(session.env_config)
        self.helpers = MultiShepherd(session.env_config) if self.env.n_dogs > 1 else None
        self.obs: np.ndarray | None = None
        self.renderer = Renderer(session.env_config, size=cfg.frame_size)
        self.period = 1.0 / cfg.hz
        self.paused = False
        self.interrupted = False
        self.keys = _Keys()
        self._next_tick = 0.0
        self._job: str | None = None
        self._closed = False
        self.error: BaseException | None = None
        self.recorder: Any = None
        """The episode in progress; ``None`` between episodes."""

        root.title("shepherd-phys teleop")
        root.resizable(False, False)
        size = cfg.frame_size
        self.canvas = tk.Canvas(root, width=size, height=size, highlightthickness=0, borderwidth=0)
        self.canvas.pack()
        self.photo = tk.PhotoImage(master=root, width=size, height=size)
        self.canvas.create_image(0, 0, anchor="nw", image=self.photo)
        # Labels wrap at the frame's width, so the window is exactly as wide as the frame.
        self.status = tk.Label(root, anchor="w", justify="left", wraplength=size)
        self.status.pack(fill="x")
        tk.Label(root, text=HELP_TEXT, anchor="w", justify="left", wraplength=size, fg="#555555").pack(fill="x")

        root.bind("<KeyPress>", self._on_press)
        root.bind("<KeyRelease>", self._on_release)
        root.protocol("WM_DELETE_WINDOW", self.close)
        root.report_callback_exception = self._on_error
        root.focus_force()
        self._start_episode()

    # episode lifecycle
    def _start_episode(self) -> None:
        obs, _ = self.env.reset(seed=self.session.current_seed)
        if self.helpers is not None:
            self.helpers.reset(self.session.current_seed)  # the team policy keeps per-episode state
        self.obs = obs
        self.recorder = EpisodeRecorder(self.env, self.session.current_seed, obs)
        self._show()
        self._schedule(time.perf_counter() + self.period)

    def _finish_episode(self) -> None:
        episode = self.recorder.finish()
        self.recorder = None
        n = self.session.save(episode)
        print(
            f"episode {self.session.saved}/{self.session.n_episodes} (seed {episode.seed}) saved: "
            f"{episode.steps} steps, success {episode.success}, reward/action {episode.reward_per_action:+.3f} "
            f"-> {self.session.out} ({n} episodes)",
            file=sys.stderr,
            flush=True,
        )
        if self.session.done:
            self.close()
            return
        self._cancel()
        self._job = self.root.after(int(self.cfg.pause_between * 1000), self._start_episode)

    def discard(self) -> None:
        """Throw away the episode in progress and replay it from its start (same seed)."""
        if self.recorder is None:
            return
        self.session.discard()
        print(
            f"episode {self.session.saved + 1} (seed {self.session.current_seed}) discarded after "
            f"{self.env.step_count} steps; restarting it",
            file=sys.stderr,
            flush=True,
        )
        self._cancel()
        self._start_episode()

    def close(self) -> None:
        """End the session (the episode in progress, if any, is not saved)."""
        if self._closed:
            return
        self._closed = True
        self._cancel()
        self.env.close()
        self.root.destroy()

    def _on_error(self, exc_type: type, exc: BaseException, tb: Any) -> None:
        """A failing callback ends the session (Tk would print it and carry on); re-raised after the loop."""
        self.error = exc
        self.close()

    def interrupt(self, *_: Any) -> None:
        """SIGINT handler: end the session cleanly from inside the Tk loop."""
        self.interrupted = True
        if not self._closed:
            self.root.after_idle(self.close)

    # the real-time loop
    def _schedule(self, at: float) -> None:
        self._cancel()
        self._next_tick = at
        self._job = self.root.after(max(1, int(round((at - time.perf_counter()) * 1000))), self._tick)

    def _cancel(self) -> None:
        if self._job is not None:
            self.root.after_cancel(self._job)
            self._job = None

    def _tick(self) -> None:
        self._job = None
        # Catch up on the schedule, but never by running a burst of steps after a stall.
        next_tick = max(self._next_tick + self.period, time.perf_counter())
        if self.paused:
            self._schedule(next_tick)
            return
        person = choose_action(
            self.keys.held, self._pointer_world(), self.env.dog_position, self.cfg.full_speed_distance
        )
        action = team_action(person, self.helpers, self.obs, self.env)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.obs = obs
        self.recorder.add(action, obs, reward, terminated, truncated, info.get("contacts"))
        self._show()
        if terminated or truncated:
            self._finish_episode()
        else:
            self._schedule(next_tick)

    def _pointer_world(self) -> np.ndarray | None:
        """The pointer in world coordinates, or ``None`` when it is outside the frame."""
        x, y = self.canvas.winfo_pointerxy()
        px = np.array([x - self.canvas.winfo_rootx(), y - self.canvas.winfo_rooty()], dtype=np.float64)
        if not np.all((px >= 0) & (px < self.cfg.frame_size)):
            return None
        return self.renderer.frame_to_world(px)

    def _show(self) -> None:
        frame = np.ascontiguousarray(self.renderer.draw(self.env), dtype=np.uint8)
        h, w = frame.shape[:2]
        self.photo.configure(data=b"P6 %d %d 255\n" % (w, h) + frame.tobytes(), format="PPM")
        self.status.configure(
            text=status_text(
                self.session,
                self.env.step_count,
                self.session.env_config.task.max_steps,
                self.env.episode_return,
                self.env.success,
                self.paused,
            )
        )

    # input
    def _on_press(self, event: Any) -> None:
        key = event.keysym.lower()
        if key == "escape":
            self.close()
        elif key == "space":
            self.paused = not self.paused
            self._show()
        elif key == "backspace":
            self.discard()
        elif key in KEY_DIRECTIONS:
            job = self.keys.pending_release.pop(key, None)
            if job is not None:
                self.root.after_cancel(job)
            self.keys.held.add(key)

    def _on_release(self, event: Any) -> None:
        key = event.keysym.lower()
        if key in KEY_DIRECTIONS and key not in self.keys.pending_release:
            # Auto-repeat sends release+press pairs; only a release not followed by a press counts.
            self.keys.pending_release[key] = self.root.after(30, self._release, key)

    def _release(self, key: str) -> None:
        self.keys.pending_release.pop(key, None)
        self.keys.held.discard(key)


# -- command line -------------------------------------------------------------------------


def _fail(message: str) -> int:
    print(f"shepherd-phys teleop: {message}", file=sys.stderr)
    return 2


def _open_display() -> Any:
    """A Tk root window, or a one-line reason why there is none."""
    if sys.platform not in ("win32", "darwin") and not os.environ.get("DISPLAY"):
        return "no display (DISPLAY is not set): run it in a desktop session, or under Xvfb with `xvfb-run`"
    try:
        import tkinter as tk
    except ImportError as exc:
        return f"tkinter is not available ({exc}); install your Python's Tk support (Debian: python3-tk)"
    try:
        return tk.Tk()
    except tk.TclError as exc:
        return f"cannot open a window on display {os.environ.get('DISPLAY', '')!r}: {exc}"


def run_teleop(cfg: TeleopConfig) -> int:
    """Run a session; 0 when it ends (last episode, Esc or window closed), 130 on Ctrl-C,
    2 when it cannot start. Extending a file starts at ``first_seed`` (announced on stderr)."""
    try:
        env_config = cfg.env_config()
    except ValueError as exc:
        return _fail(str(exc))
    seed = cfg.seed
    if not cfg.overwrite:
        demos, problem = _existing(cfg.out, env_config)
        if problem:
            return _fail(problem)
        if demos is not None:
            seed = first_seed(cfg.seed, cfg.episodes, demos.seeds.tolist())
            note = f" (seed {cfg.seed} is taken: the next unused one)" if seed != cfg.seed else ""
            print(
                f"teleop: extending {cfg.out} ({demos.n_episodes} episodes, seeds {int(demos.seeds.min())}.."
                f"{int(demos.seeds.max())}); starting at seed {seed}{note}",
                file=sys.stderr,
            )
    root = _open_display()
    if isinstance(root, str):
        return _fail(root)
    session = TeleopSession(cfg.out, env_config, cfg.episodes, seed, cfg.overwrite)
    window = TeleopWindow(root, cfg, session)
    previous = signal.signal(signal.SIGINT, window.interrupt)
    try:
        root.mainloop()
    finally:
        signal.signal(signal.SIGINT, previous)
        window.close()
    if window.error is not None:
        raise window.error
    total = f"; {cfg.out} holds {session.in_file}" if session.saved else ""
    print(
        f"teleop: {session.saved} of {cfg.episodes} episodes saved, {session.discarded} discarded{total}",
        file=sys.stderr,
    )
    return 130 if window.interrupted else 0
