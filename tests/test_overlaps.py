"""No two bodies overlap deeply (centres closer than the smaller radius) after any substep.

pymunk finds a contact only after the substep that made it, so two bodies closing fast meet deep
inside each other, and its iterative solver lets a crowd press bodies into each other (NOTES.md,
session 10). The world pulls such pairs apart after every substep (``World._keep_apart``).
"""

from __future__ import annotations

import contextlib
from unittest import mock

import numpy as np
import pytest
from test_fences import FENCE, body_radii, deep_overlaps, every_substep, push

from shepherd_phys.config import contact_slop, make_config
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.planner import PlannerShepherd
from shepherd_phys.world import APART_MARGIN, World, _Cores

NO_PULL = mock.patch.object(World, "_keep_apart", lambda self: None)
"""The world without the pull: what pymunk alone gives."""


def centre_of_mass(positions: np.ndarray, masses: np.ndarray) -> np.ndarray:
    return (positions * masses[:, None]).sum(axis=0) / masses.sum()


# -- the pull itself -------------------------------------------------------------------------------


def test_a_deep_pair_is_moved_to_the_smaller_radius_apart_around_its_centre_of_mass():
    radii, masses = np.array([0.5, 0.3]), np.array([60.0, 25.0])
    positions = np.array([[10.0, 10.0], [10.1, 10.1]])
    before = positions.copy()
    moved = _Cores(radii, masses, -1).separate(positions, np.zeros((2, 2)))
    assert moved.tolist() == [True, True]
    assert np.linalg.norm(positions[1] - positions[0]) == pytest.approx(0.3 * (1.0 + APART_MARGIN))
    np.testing.assert_allclose(centre_of_mass(positions, masses), centre_of_mass(before, masses), atol=1e-12)
    direction = (positions[1] - positions[0]) / np.linalg.norm(positions[1] - positions[0])
    np.testing.assert_allclose(direction, np.array([1.0, 1.0]) / np.sqrt(2.0), atol=1e-12)  # along the line of centres
    # the lighter body takes the larger share: 60 / 85 of the move
    assert np.linalg.norm(positions[1] - before[1]) / np.linalg.norm(positions[0] - before[0]) == pytest.approx(60 / 25)


def test_pairs_that_do_not_overlap_deeply_are_left_exactly_where_they_are():
    radii, masses = np.full(3, 0.5), np.full(3, 1.0)
    positions = np.array([[10.0, 10.0], [10.5, 10.0], [10.0, 10.9]])  # touching, one at exactly the radius
    before = positions.copy()
    assert not _Cores(radii, masses, -1).separate(positions, np.zeros((3, 2))).any()
    assert np.array_equal(positions, before)


def test_bodies_at_one_point_are_pulled_apart_along_x():
    positions = np.array([[20.0, 30.0], [20.0, 30.0]])
    _Cores(np.full(2, 0.5), np.full(2, 1.0), -1).separate(positions, np.zeros((2, 2)))
    np.testing.assert_allclose(positions, [[20.0 - 0.2525, 30.0], [20.0 + 0.2525, 30.0]])


def test_a_squeezed_crowd_ends_with_no_deep_pair():
    rng = np.random.default_rng(0)
    positions = rng.uniform(0.0, 6.0, (200, 2))  # 200 bodies of radius 0.5 in 6 x 6: many deep pairs
    radii = np.full(200, 0.5)
    assert deep_overlaps(positions, radii) > 50
    _Cores(radii, np.full(200, 1.0), -1).separate(positions, np.zeros((200, 2)))
    assert deep_overlaps(positions, radii) == 0


def test_a_held_body_moves_only_along_or_away_from_its_barrier():
    """Body 0 was just put back above a barrier (its side is +y): the pull may not move it down."""
    radii, masses = np.full(2, 0.5), np.full(2, 1.0)
    held = np.array([[0.0, 1.0], [0.0, 0.0]])
    positions = np.array([[10.0, 10.0], [10.0, 10.2]])  # body 1 straight above body 0
    _Cores(radii, masses, -1).separate(positions, held)
    np.testing.assert_array_equal(positions[0], [10.0, 10.0])
    assert positions[1, 1] - positions[0, 1] >= 0.5
    positions = np.array([[10.0, 10.0], [10.2, 10.2]])  # above and to the right: body 0 slides left only
    _Cores(radii, masses, -1).separate(positions, held)
    assert positions[0, 1] == 10.0 and positions[0, 0] < 10.0
    assert np.linalg.norm(positions[1] - positions[0]) >= 0.5


def test_pymunks_contacts_flag_a_deep_pair_and_only_a_deep_pair():
    """The pre-check reads pymunk's contact distances: a pair 0.45 apart (radius 0.5) is deep, one
    0.55 apart is touching but not deep, bodies far apart have no contact at all."""
    cfg = make_config(n_sheep=2)
    for gap, deep in ((0.45, True), (0.55, False), (5.0, False)):
        world = World(cfg)
        world.place(np.array([[70.0, 75.0], [70.0 + gap, 75.0], [20.0, 20.0]]))
        assert world._cores.maybe_deep(world._cp_space) is deep


# -- in the world ------------------------------------------------------------------------------------


def substep_positions(world: World, positions: np.ndarray, velocities: np.ndarray, steps: int) -> np.ndarray:
    """Place the bodies, step them ``steps`` times at ``velocities``; every substep's positions."""
    world.place(positions)
    trace: list[np.ndarray] = []
    with every_substep(trace):
        for _ in range(steps):
            world.step(velocities)
    return np.array(trace)


def test_a_dog_running_into_a_sheep_running_at_it_does_not_end_inside_it():
    """pymunk finds their contact only after the substep that made it: 0.625 closer per substep
    takes centres 1.05 apart to 0.425, under the radius 0.5, before any contact pushes back."""
    cfg = make_config(n_sheep=1)
    start = np.array([[70.0, 75.0], [71.05, 75.0]])
    velocities = np.array([[cfg.sheep.speed, 0.0], [-cfg.dog.speed, 0.0]])
    with NO_PULL:
        alone = substep_positions(World(cfg), start, velocities, 1)
    assert np.linalg.norm(alone[0, 1] - alone[0, 0]) == pytest.approx(0.425)
    world = World(cfg)
    trace = substep_positions(world, start, velocities, 3)
    gaps = np.linalg.norm(trace[:, 1] - trace[:, 0], axis=1)
    assert gaps.min() >= 0.5 and world.pulled_apart > 0


def test_a_default_flock_of_100_never_overlaps_deeply():
    """Measured without the pull: 46 deep pair-substeps in this episode (NOTES.md, session 10)."""
    cfg = make_config(n_sheep=100)
    counts = {}
    for pull in (False, True):
        env, policy = ShepherdEnv(cfg), PlannerShepherd(cfg)
        obs, _ = env.reset(seed=0)
        policy.reset(0)
        trace: list[np.ndarray] = []
        with every_substep(trace), contextlib.nullcontext() if pull else NO_PULL:
            for _ in range(300):
                obs, *_ = env.step(policy.act(obs, env))
        counts[pull] = sum(deep_overlaps(p, body_radii(cfg)) for p in trace)
        assert len(trace) == 300 * cfg.physics.substeps
    assert counts[False] > 0 and counts[True] == 0


def test_a_crowd_pushed_onto_a_wall_never_overlaps_deeply():
    cfg = make_config(n_sheep=400, n_dogs=4)
    counts = {}
    for pull in (False, True):
        env = ShepherdEnv(cfg)
        env.reset(seed=0)
        trace: list[np.ndarray] = []
        with every_substep(trace), contextlib.nullcontext() if pull else NO_PULL:
            for k in range(150):
                env.step(push(env, k))
        counts[pull] = sum(deep_overlaps(p, body_radii(cfg)) for p in trace)
    assert counts[False] > 0 and counts[True] == 0


def test_a_body_put_back_inside_onto_another_pushes_the_other_away():
    env = ShepherdEnv(n_sheep=2)
    env.reset(seed=0)
    world, size, r = env.world, env.config.task.paddock_size, env.config.sheep.radius
    world.place(np.array([[size + 3.0, 40.0], [size - r - 0.1, 40.0], [20.0, 20.0]]))
    world.step(np.zeros((3, 2)))
    pos = world.positions()
    assert world.put_back == 1 and pos[0, 0] == size - r  # the body put back stays where it was put
    assert np.linalg.norm(pos[1] - pos[0]) >= r


def test_a_body_put_back_from_a_fence_onto_another_stays_on_its_side():
    """Sheep 0 shot through the fence is put back just above it, inside sheep 1: the pull moves it
    only along the fence and moves sheep 1 away."""
    cfg = make_config(n_sheep=2, obstacles=(FENCE,))
    world = World(cfg)
    ledge = FENCE.a[1] + FENCE.radius + contact_slop(cfg)  # where the put-back leaves it
    start = np.array([[75.0, 95.0], [76.1, 90.6], [140.0, 140.0]])
    velocities = np.array([[4.0, -60.0], [0.0, 0.0], [0.0, 0.0]])
    trace = substep_positions(world, start, velocities, 1)
    assert world.put_back == 1 and world.pulled_apart > 0
    assert trace[0, 0, 1] == pytest.approx(ledge)
    assert np.linalg.norm(trace[0, 1] - trace[0, 0]) >= cfg.sheep.radius
    assert (trace[:, :2, 1] > FENCE.a[1]).all()
