"""Teleoperation: the pure control mapping and bookkeeping, and the real window under Xvfb.

The window tests start their own Xvfb server and drive it with xdotool; they are skipped
(with the reason) where either is missing or the server cannot start.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from agents.data import teleop
from agents.data.demonstrations import Demonstrations, append_episode
from agents.data.teleop import (
    TeleopSession,
    check_existing,
    choose_action,
    first_seed,
    key_direction,
    pointer_action,
)
from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.policies import RandomPolicy
from shepherd_phys.render import Renderer
from shepherd_phys.rollout import run_episode
from shepherd_phys.team import MultiShepherd

TELEOP = [sys.executable, "-m", "shepherd_cli", "teleop"]
FRAME = 600  # TeleopConfig.frame_size


# -- pure functions ------------------------------------------------------------------------


def test_pointer_action_is_proportional_then_capped() -> None:
    dog = np.array([50.0, 50.0])
    near = pointer_action(np.array([47.0, 54.0]), dog, full_speed_distance=10.0)
    np.testing.assert_allclose(near, [-0.3, 0.4], atol=1e-6)
    far = pointer_action(np.array([-250.0, -350.0]), dog, full_speed_distance=10.0)
    assert np.linalg.norm(far) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(far, [-0.6, -0.8], atol=1e-6)
    assert near.dtype == np.float32
    np.testing.assert_array_equal(pointer_action(dog, dog, 10.0), [0.0, 0.0])


def test_key_direction_screen_axes_diagonals_and_cancelling() -> None:
    assert key_direction([]) is None
    assert key_direction(["space", "x"]) is None
    np.testing.assert_allclose(key_direction(["Left"]), [-1, 0])
    np.testing.assert_allclose(key_direction(["W"]), [0, -1])  # shift/caps lock still counts
    np.testing.assert_allclose(key_direction(["Down", "d"]), [2**-0.5, 2**-0.5])
    np.testing.assert_allclose(key_direction(["Right", "d"]), [1, 0])  # twins count once
    np.testing.assert_allclose(key_direction(["Left", "Right"]), [0, 0])  # held, but cancel


def test_keys_override_pointer_and_screen_up_is_world_up() -> None:
    dog, pointer = np.array([100.0, 100.0]), np.array([0.0, 0.0])
    np.testing.assert_allclose(choose_action(["Up"], pointer, dog, 10.0), [0, 1])
    np.testing.assert_allclose(choose_action(["a", "s"], pointer, dog, 10.0), [-(2**-0.5), -(2**-0.5)], atol=1e-6)
    assert np.all(choose_action([], pointer, dog, 10.0) < 0)
    np.testing.assert_array_equal(choose_action([], None, dog, 10.0), [0, 0])


def test_frame_to_world_inverts_the_renderer_transform() -> None:
    renderer = Renderer(make_config(), size=FRAME)
    np.testing.assert_allclose(renderer.frame_to_world([0.0, 0.0]), [0.0, 150.0])  # top-left pixel
    np.testing.assert_allclose(renderer.frame_to_world([FRAME, FRAME]), [150.0, 0.0])
    for world in ([10.0, 10.0], [75.0, 120.5], [150.0, 0.0]):
        np.testing.assert_allclose(renderer.frame_to_world(renderer.world_to_frame(np.array(world))), world, atol=1e-9)


def _short_episode(config, seed: int):
    env = ShepherdEnv(config.replace(max_steps=5))
    try:
        return run_episode(env, RandomPolicy(), seed)
    finally:
        env.close()


def test_session_appends_each_episode_and_overwrite_replaces_only_once(tmp_path: Path) -> None:
    config = make_config(max_steps=5)
    out = tmp_path / "human.npz"
    session = TeleopSession(out, config, n_episodes=2, seed=7)
    assert (session.current_seed, session.done) == (7, False)
    session.discard()  # a discarded episode is replayed on the same seed
    assert session.current_seed == 7 and not out.exists()
    assert session.save(_short_episode(config, 7)) == 1
    assert session.current_seed == 8
    assert session.save(_short_episode(config, 8)) == 2 and session.done
    demos = Demonstrations.load(out)
    assert demos.policy_name == "human" and demos.seeds.tolist() == [7, 8]

    again = TeleopSession(out, config, n_episodes=2, seed=0, overwrite=True)
    again.save(_short_episode(config, 0))
    again.save(_short_episode(config, 1))
    assert Demonstrations.load(out).seeds.tolist() == [0, 1]  # replaced, then extended


def test_check_existing_refuses_other_config_and_policy(tmp_path: Path) -> None:
    config = make_config(max_steps=5)
    out = tmp_path / "demos.npz"
    assert check_existing(out, config) is None
    append_episode(out, _short_episode(config, 0), config, "human")
    assert check_existing(out, config) is None
    assert "different env config" in check_existing(out, config.replace(n_sheep=3))
    other = tmp_path / "strombom.npz"
    append_episode(other, _short_episode(config, 0), config, "strombom")
    assert "'strombom'" in check_existing(other, config)


def _run(args: list[str], env: dict[str, str], timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run(TELEOP + args, env=env, capture_output=True, text=True, timeout=timeout)


def test_no_display_exits_2_with_one_line(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    proc = _run(["--episodes", "1", "--out", str(tmp_path / "h.npz")], env)
    assert proc.returncode == 2
    assert "no display" in proc.stderr and "DISPLAY" in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "h.npz").exists()


def test_mismatched_file_refused_before_any_window(tmp_path: Path) -> None:
    config = make_config(max_steps=30)
    out = tmp_path / "human.npz"
    append_episode(out, _short_episode(config, 0), config, "human")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    proc = _run(["--out", str(out), "--max-steps", "30", "--sheep", "3"], env)
    assert proc.returncode == 2 and "different env config" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert Demonstrations.load(out).n_episodes == 1


# -- the window under Xvfb -------------------------------------------------------------------


@pytest.fixture(scope="module")
def xdisplay() -> Iterator[dict[str, str]]:
    """An Xvfb server of its own; yields the environment for processes that use it."""
    for tool in ("Xvfb", "xdotool"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not installed (Debian packages xvfb, xdotool)")
    number = next(
        (
            n
            for n in range(90, 190)
            if not Path(f"/tmp/.X11-unix/X{n}").exists() and not Path(f"/tmp/.X{n}-lock").exists()
        ),
        None,
    )
    if number is None:
        pytest.skip("no free X display number")
    # -noreset: otherwise the server resets (pointer back to the centre) whenever its last
    # client, e.g. one xdotool call, disconnects.
    server = subprocess.Popen(
        ["Xvfb", f":{number}", "-screen", "0", "800x700x24", "-nolisten", "tcp", "-noreset"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    env = {**os.environ, "DISPLAY": f":{number}"}
    deadline = time.monotonic() + 10
    while subprocess.run(["xdotool", "getmouselocation"], env=env, capture_output=True).returncode != 0:
        if server.poll() is not None or time.monotonic() > deadline:
            server.kill()
            pytest.skip(f"Xvfb :{number} did not start: {server.stderr.read().decode()[-300:]}")
        time.sleep(0.1)
    yield env
    server.terminate()
    server.wait(10)


def _xdo(env: dict[str, str], *args: str) -> str:
    return subprocess.run(["xdotool", *args], env=env, capture_output=True, text=True, check=True).stdout


def _window_origin(env: dict[str, str], proc: subprocess.Popen, timeout: float = 20) -> tuple[int, int]:
    """Screen position of the teleop window's top-left corner, once it is mapped."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        found = subprocess.run(
            ["xdotool", "search", "--onlyvisible", "--name", "^shepherd-phys teleop$"],
            env=env,
            capture_output=True,
            text=True,
        )
        if found.returncode == 0 and found.stdout.split():
            geometry = _xdo(env, "getwindowgeometry", "--shell", found.stdout.split()[0])
            values = dict(line.split("=") for line in geometry.split())
            return int(values["X"]), int(values["Y"])
        time.sleep(0.05)
    raise AssertionError(f"teleop window never appeared: {proc.communicate(timeout=5)}")


def _start(args: list[str], env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen(TELEOP + args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_window_records_episodes_that_follow_the_pointer(xdisplay: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "human.npz"
    # Without a window manager the window opens at the screen's top-left, so this is its lower left.
    _xdo(xdisplay, "mousemove", "60", str(FRAME - 60))
    proc = _start(["--episodes", "2", "--seed", "3", "--out", str(out), "--max-steps", "30", "--hz", "50"], xdisplay)
    x, y = _window_origin(xdisplay, proc)
    _xdo(xdisplay, "mousemove", str(x + 40), str(y + FRAME - 40))  # the lower left, wherever it opened
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    assert "2 of 2 episodes saved" in stderr

    demos = Demonstrations.load(out)
    assert demos.n_episodes == 2 and demos.policy_name == "human"
    assert demos.seeds.tolist() == [3, 4] and demos.episode_lengths.tolist() == [30, 30]
    assert demos.observations.shape == (62, 6) and demos.actions.shape == (60, 2)
    assert demos.metadata["env_config"]["task"]["max_steps"] == 30
    # The dog starts top right; the pointer is lower left of it, so the dog heads down-left at full speed.
    assert np.mean((demos.actions[:, 0] < 0) & (demos.actions[:, 1] < 0)) > 0.9
    assert np.median(np.linalg.norm(demos.actions, axis=1)) == pytest.approx(1.0, abs=1e-3)

    # A second session extends the file.
    proc = _start(["--episodes", "1", "--seed", "5", "--out", str(out), "--max-steps", "30", "--hz", "100"], xdisplay)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    assert Demonstrations.load(out).seeds.tolist() == [3, 4, 5]


def test_held_key_overrides_the_pointer(xdisplay: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "keys.npz"
    _xdo(xdisplay, "mousemove", "40", str(FRAME - 40))
    proc = _start(["--episodes", "1", "--out", str(out), "--max-steps", "90", "--hz", "50", "--overwrite"], xdisplay)
    _window_origin(xdisplay, proc)
    _xdo(xdisplay, "keydown", "Right")
    try:
        _, stderr = proc.communicate(timeout=30)
    finally:
        _xdo(xdisplay, "keyup", "Right")
    assert proc.returncode == 0, stderr
    actions = Demonstrations.load(out).actions
    right = (np.abs(actions[:, 0] - 1.0) < 1e-6) & (np.abs(actions[:, 1]) < 1e-6)
    assert right[-10:].all(), actions[-10:]  # the key wins over the pointer while held
    assert right.sum() >= 10


def test_backspace_discards_and_escape_ends_without_saving(xdisplay: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "none.npz"
    proc = _start(["--episodes", "1", "--out", str(out), "--hz", "50"], xdisplay)
    x, y = _window_origin(xdisplay, proc)
    _xdo(xdisplay, "mousemove", str(x + 300), str(y + 300))
    time.sleep(0.3)
    _xdo(xdisplay, "key", "BackSpace")
    time.sleep(0.3)
    _xdo(xdisplay, "key", "Escape")
    _, stderr = proc.communicate(timeout=15)
    assert proc.returncode == 0, stderr
    assert "discarded" in stderr and "0 of 1 episodes saved, 1 discarded" in stderr
    assert not out.exists()


def test_ctrl_c_keeps_the_finished_episodes(xdisplay: dict[str, str], tmp_path: Path) -> None:
    out = tmp_path / "interrupted.npz"
    proc = _start(["--episodes", "3", "--out", str(out), "--max-steps", "20", "--hz", "50"], xdisplay)
    deadline = time.monotonic() + 20
    while not out.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)  # during the pause before episode 2, or in it
    _, stderr = proc.communicate(timeout=15)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "1 of 3 episodes saved" in stderr
    assert Demonstrations.load(out).n_episodes == 1


def test_first_seed_skips_every_seed_the_file_holds() -> None:
    assert first_seed(0, 3, []) == 0
    assert first_seed(0, 3, [0, 1, 2]) == 3
    assert first_seed(10, 3, [0, 1, 2]) == 10  # no overlap: the requested seeds are free
    assert first_seed(2, 3, [0, 1, 4]) == 5


def test_rerun_on_an_existing_file_continues_at_the_next_unused_seed(tmp_path: Path, monkeypatch, capsys) -> None:
    config = make_config(max_steps=30)
    out = tmp_path / "human.npz"
    for seed in (0, 1):
        append_episode(out, _short_episode(config, seed), config, "human")
    started: list[int] = []

    class Started(Exception):
        """Stops run_teleop where the window would open."""

    def session(out, env_config, n_episodes, seed, overwrite):
        started.append(seed)
        raise Started

    monkeypatch.setattr(teleop, "_open_display", lambda: object())
    monkeypatch.setattr(teleop, "TeleopSession", session)
    for requested in (0, 7):
        with pytest.raises(Started):
            teleop.run_teleop(teleop.TeleopConfig(out=out, episodes=2, seed=requested, max_steps=30))
    assert started == [2, 7]
    err = capsys.readouterr().err
    assert "starting at seed 2 (seed 0 is taken" in err and "starting at seed 7\n" in err


def test_helper_dogs_follow_a_fresh_team_policy_every_episode(xdisplay: dict[str, str], tmp_path: Path) -> None:
    """With --dogs 3 the person steers dog 0; dogs 1 and 2 act as a team policy reset for each
    episode's seed would (the team policy keeps per-episode state, e.g. which sheep it collects)."""
    out = tmp_path / "team.npz"
    _xdo(xdisplay, "mousemove", "60", str(FRAME - 60))
    args = ["--episodes", "2", "--seed", "3", "--dogs", "3", "--out", str(out), "--max-steps", "80", "--hz", "100"]
    proc = _start(args, xdisplay)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    demos = Demonstrations.load(out)
    assert demos.actions.shape == (160, 3, 2)
    env = ShepherdEnv(demos.env_config())
    helpers = MultiShepherd(env.config)
    for episode in demos.episodes():
        obs, _ = env.reset(seed=episode.seed)
        helpers.reset(episode.seed)
        for action in episode.actions:
            np.testing.assert_array_equal(action[1:], helpers.act(obs, env)[1:])
            obs, *_ = env.step(action)
