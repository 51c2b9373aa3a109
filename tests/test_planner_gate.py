"""The planner's waypoints through the gaps of a fenced paddock (``planner.Fences``), and the
open paddock bit for bit as before them."""

import hashlib
import math

import numpy as np
import pytest

from shepherd_phys.config import Segment, gate_obstacles, make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.planner import Fences, PlannerShepherd
from shepherd_phys.rollout import run_episode, run_episodes
from shepherd_phys.team import MultiShepherd

# Digests of the actions, dog and GCM positions of episodes run with the planner as it was
# before the waypoints existed (recorded on 2026-12-16 from commit dc13c44, the same at
# e730110; same machine and library versions as the suite), so that any change to the open
# paddock's planner or team shows: (preset, overrides, policy, first seed, episodes) ->
# digest. "gate-old" is the gate run with the waypoints switched off (``fences = None``):
# the old planner, which the gate benchmark reports beside the new one.
TRACES = {
    "open-10": (("open", {}, PlannerShepherd, 0, 3), "e7e2d3e61334804b"),
    "open-50": (
        ("open", {"n_sheep": 50}, PlannerShepherd, 0, 1),
        "5955c5a4226fefb5",
    ),  # session 10: a deep pair pulled apart
    "open-10-2-dogs": (("open", {"n_dogs": 2}, MultiShepherd, 0, 1), "d0ee443ec63c30c9"),
    "gate-old": (("gate", {"max_steps": 300}, PlannerShepherd, 0, 2), "b73f23a8096039e4"),
}
GAP = 75 + 75j
"""The gate preset's gap: the middle of the paddock's anti-diagonal."""
NORMAL = (1 + 1j) / math.sqrt(2)
"""Unit normal of the gate's fence, towards the start side (top right)."""
TARGET = 10 + 10j


def trace_digest(preset: str, overrides: dict, policy_class: type, seed: int, episodes: int, old: bool) -> str:
    config = make_config(preset, **overrides)
    policy = policy_class(config)
    if old:
        policy.fences = None
    h = hashlib.sha256()
    for episode in run_episodes(ShepherdEnv(config), policy, episodes, seed, progress=False):
        for part in (episode.actions, episode.dog_positions, episode.gcm_positions):
            h.update(np.ascontiguousarray(part).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize("key", sorted(TRACES))
def test_episodes_without_waypoints_are_bitwise_unchanged(key):
    case, digest = TRACES[key]
    assert trace_digest(*case, old=key.endswith("old")) == digest


def test_no_fences_in_the_open_paddock():
    assert PlannerShepherd(make_config("open")).fences is None


def fences(**overrides) -> Fences:
    return PlannerShepherd(make_config("gate", **overrides)).fences


def test_the_gate_is_read_from_the_obstacles():
    gate = min(fences().gaps, key=lambda g: g.width)
    assert gate.centre == pytest.approx(GAP)
    assert gate.width == pytest.approx(16.0 - 2.0)  # the gate width less the fence's two half-thicknesses
    assert abs((gate.normal * np.conj(NORMAL)).real) == pytest.approx(1.0)
    wide = PlannerShepherd(make_config("open", obstacles=gate_obstacles(gate_width=30.0))).fences
    assert min(g.width for g in wide.gaps) == pytest.approx(28.0)


def flock(centre: complex, n: int = 10) -> np.ndarray:
    return centre + 1.5 * np.exp(2j * np.pi * np.arange(n) / n)


def test_a_flock_behind_the_fence_is_taken_in_front_of_the_gap_first():
    f = fences()
    side = 75 + 95j  # 20 along the fence from the gap, ~14 from the fence: its way to the target is blocked
    herd, waypoint = f.leg(flock(side), TARGET)
    assert len(herd) == 10
    height = ((waypoint - GAP) * np.conj(NORMAL)).real
    assert 0.0 < height <= f.ahead  # in front of the gap, on the start side ...
    assert ((waypoint - GAP) * np.conj(1j * NORMAL)).real == pytest.approx(0.0, abs=1e-9)  # ... on its normal
    assert height <= ((side - GAP) * np.conj(NORMAL)).real + 1e-9  # and not behind the flock's own height


def test_a_flock_in_front_of_the_gap_is_driven_through_it():
    f = fences()
    oblique = 10 + 60j  # a target the flock in front of the gap cannot reach in a straight line
    herd, waypoint = f.leg(flock(GAP + 25 * NORMAL + 2j), oblique)
    assert len(herd) == 10
    assert waypoint == pytest.approx(GAP - f.beyond * NORMAL)


def test_a_flock_through_the_gap_or_with_a_clear_way_goes_to_the_target():
    f = fences()
    z = flock(40 + 40j)
    herd, waypoint = f.leg(z, TARGET)
    assert waypoint == TARGET and herd is z
    lined_up = flock(GAP + 30 * NORMAL)  # straight through the gap to the target: nothing blocks it
    assert f.leg(lined_up, TARGET)[1] == TARGET


def test_a_straggler_behind_the_fence_is_brought_through_on_its_own():
    f = fences()
    z = np.concatenate((flock(40 + 40j, 9), [60 + 92j]))  # one sheep left behind, pressed against the fence
    herd, waypoint = f.leg(z, TARGET)
    assert herd == pytest.approx(np.array([60 + 92j]))
    assert ((waypoint - GAP) * np.conj(NORMAL)).real > 0.0


def test_the_dog_goes_round_by_the_gap():
    f = fences()
    dog, goal = 60 + 100j, 40 + 60j  # behind the fence, its goal beyond it
    point = f.reach(dog, goal)
    assert ((point - GAP) * np.conj(NORMAL)).real > 0.0
    assert abs(point - GAP) <= f.ahead + 1e-9
    assert f.reach(GAP + 20 * NORMAL, 40 + 100j) == pytest.approx(GAP - f.beyond * NORMAL)  # in front: through
    assert f.reach(40 + 40j, goal) == goal


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_herds_the_gate_task(seed):
    env = ShepherdEnv(make_config("gate"))
    episode = run_episode(env, PlannerShepherd(env.config), seed)
    assert episode.success
    assert episode.steps <= 300


def test_herds_past_a_custom_fence_with_a_gap_at_the_wall():
    env = ShepherdEnv(make_config("open", obstacles=(Segment((0.0, 75.0), (110.0, 75.0)),)))
    assert [g.centre for g in PlannerShepherd(env.config).fences.gaps] == [pytest.approx(130.5 + 75j)]
    episode = run_episode(env, PlannerShepherd(env.config), 0)
    assert episode.success
