"""Physics invariants under any action sequence: nobody leaves the paddock, nothing is NaN."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shepherd_phys.config import make_config
from shepherd_phys.env import ShepherdEnv

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
actions = st.lists(st.tuples(finite, finite), min_size=1, max_size=120)


def assert_inside(env: ShepherdEnv) -> None:
    size = env.config.task.paddock_size
    pos = np.vstack([env.sheep_positions, env.dog_position])
    assert np.isfinite(pos).all(), "NaN or inf position"
    assert (pos >= 0.0).all() and (pos <= size).all(), f"body outside the paddock: {pos.min()}, {pos.max()}"


def _run_actions(n_sheep: int, seq: list[tuple[float, float]], seed: int) -> None:
    env = ShepherdEnv(n_sheep=n_sheep)
    env.reset(seed=seed)
    for a in seq:
        obs, *_ = env.step(np.array(a))
        assert np.isfinite(obs).all()
    assert_inside(env)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seq=actions, seed=st.integers(0, 2**31 - 1))
def test_random_actions_keep_everyone_inside(seq, seed):
    _run_actions(10, seq, seed)


def _ram(env: ShepherdEnv, corner: np.ndarray, steps: int) -> None:
    """Adversarial dog: chase the flock's centre, then drive flat out into a corner."""
    for k in range(steps):
        to = (env.gcm if k % 50 < 30 else corner) - env.dog_position
        env.step(to / max(np.linalg.norm(to), 1e-9) * 1e3)
        assert_inside(env)


def test_dog_rams_flock_into_corners_small_and_large_flocks():
    for n, steps in ((10, 400), (300, 150)):
        env = ShepherdEnv(n_sheep=n)
        env.reset(seed=n)
        for corner in ([150.0, 150.0], [0.0, 150.0], [150.0, 0.0]):
            _ram(env, np.array(corner), steps // 3)


def test_gate_fence_is_crossed_only_through_the_gate():
    # The gate preset's fence lies on x + y = 150 with a 16-wide gap centred on (75, 75).
    env = ShepherdEnv(make_config("gate", n_sheep=30))
    env.reset(seed=1)
    side = np.sign(np.vstack([env.sheep_positions, env.dog_position]).sum(axis=1) - 150.0)
    pushed_at_fence = 0
    for k in range(300):
        aim = np.array([40.0, 110.0]) if k < 200 else np.array([75.0, 75.0])  # ram the fence, then the gate
        env.step((aim - env.dog_position) * 10)
        pos = np.vstack([env.sheep_positions, env.dog_position])
        new_side = np.sign(pos.sum(axis=1) - 150.0)
        crossed = (new_side != side) & (new_side != 0)
        along = np.abs(pos[:, 0] - pos[:, 1]) / np.sqrt(2.0)
        assert (along[crossed] < 8.0 + 1.0).all(), f"crossed the fence outside the gate at {pos[crossed]}"
        pushed_at_fence += env.world.contacts["sheep_wall"] + env.world.contacts["dog_wall"]
        side = np.where(new_side != 0, new_side, side)
    assert pushed_at_fence > 0, "the test never pressed anyone against the fence"


def test_contacts_are_counted():
    env = ShepherdEnv(n_sheep=10)
    env.reset(seed=2)
    seen = dict.fromkeys(("sheep_sheep", "sheep_dog", "sheep_wall", "dog_wall"), 0)
    for k in range(450):  # the dog parks mid-paddock, the flock flees into the corner; then it chases sheep 0
        aim = np.array([60.0, 60.0]) if k < 300 else env.sheep_positions[0]
        _, _, _, _, info = env.step(aim - env.dog_position)
        for k, v in info["contacts"].items():
            seen[k] += v
    assert min(seen.values()) > 0, seen
    off = ShepherdEnv(n_sheep=10, contacts=False)
    off.reset(seed=2)
    for _ in range(200):
        _, _, _, _, info = off.step(np.array([1.0, 1.0]))
        assert info["contacts"]["sheep_sheep"] == 0 and info["contacts"]["sheep_dog"] == 0


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seq=st.lists(st.tuples(finite, finite), min_size=1, max_size=30), seed=st.integers(0, 2**31 - 1))
def test_random_actions_keep_a_large_flock_inside(seq, seed):
    _run_actions(400, seq, seed)
