"""No body centre ever crosses a wall, a fence or a polygon's edge, and no two bodies overlap
deeply, in every accepted config.

pymunk's iterative solver lets a crowd pressed against a thin fence push its front bodies through,
and bodies into each other (NOTES.md, sessions 7 and 10); the world's checks after every substep
put them back and pull them apart. These tests follow each body's path over every substep, not
only its position after each step: a move from one substep to the next that crosses a barrier's
centre line is a failure, whatever happens after, and so is a pair of centres closer than the
smaller radius after any substep. The crossing and overlap tests here are written independently
of ``shepherd_phys.geometry`` and ``shepherd_phys.world``.

``SHEPHERD_PROPERTY_EXAMPLES=N`` runs the random-config property test on N random examples
instead of its 40 fixed ones (NOTES.md, session 10: 10,000).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from shepherd_phys.config import (
    Polygon,
    Segment,
    ShepherdConfig,
    bounce_gain,
    contact_slop,
    gate_obstacles,
    make_config,
    max_substep_motion,
)
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.planner import PlannerShepherd
from shepherd_phys.world import World

FENCE = Segment((0.0, 90.0), (150.0, 90.0), 0.1)
"""A thin fence across the whole paddock: a body can reach the other side only through it."""


def centre_lines(cfg: ShepherdConfig) -> tuple[np.ndarray, np.ndarray]:
    """Every barrier's centre line as ends (L, 2) and (L, 2): the four walls (one wall radius
    outside the paddock), each fence segment, each polygon edge."""
    size, r = cfg.task.paddock_size, cfg.physics.wall_radius
    ends = [np.array([(-r, -r), (size + r, -r), (size + r, size + r), (-r, size + r)])]
    ends += [np.array([o.a, o.b] if isinstance(o, Segment) else o.vertices) for o in cfg.task.obstacles]
    closed = [True] + [isinstance(o, Polygon) for o in cfg.task.obstacles]
    a = np.concatenate([v if c else v[:-1] for v, c in zip(ends, closed)])
    b = np.concatenate([np.roll(v, -1, axis=0) if c else v[1:] for v, c in zip(ends, closed)])
    return a, b


def crossing_count(p: np.ndarray, q: np.ndarray, lines: tuple[np.ndarray, np.ndarray]) -> int:
    """How many moves p[...] -> q[...] (..., 2) cross a centre line: each segment's ends strictly
    on opposite sides of the other's line."""

    def turn(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])

    a, b = lines
    p, q = p[..., None, :], q[..., None, :]  # against every line at once
    across = (turn(a, b, p) * turn(a, b, q)) < 0.0
    along = (turn(p, q, a) * turn(p, q, b)) < 0.0
    return int(np.sum(across & along))


def deep_overlaps(positions: np.ndarray, radii: np.ndarray) -> int:
    """How many pairs of centres (N, 2) are closer than the smaller of their radii (N,)."""
    pairs = cKDTree(positions).query_pairs(float(radii.max()), output_type="ndarray")
    if not len(pairs):
        return 0
    gaps = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=1)
    return int(np.sum(gaps < np.minimum(radii[pairs[:, 0]], radii[pairs[:, 1]])))


def body_radii(cfg: ShepherdConfig) -> np.ndarray:
    """Every body's radius, sheep first, then the dogs."""
    return np.repeat([cfg.sheep.radius, cfg.dog.radius], [cfg.sheep.n_sheep, cfg.dog.n_dogs])


@contextlib.contextmanager
def every_substep(trace: list[np.ndarray]) -> Iterator[None]:
    """Append every body's position after each substep (after the world's checks) to ``trace``; a
    world with contacts or obstacles checks after every substep."""
    after_substep = World._after_substep

    def recording(self: World) -> None:
        after_substep(self)
        trace.append(self.positions())

    with mock.patch.object(World, "_after_substep", recording):
        yield


def push(env: ShepherdEnv, k: int) -> np.ndarray:
    """The dogs' action at step ``k``: spread along the top edge, then sweep down at full speed,
    driving the flock onto whatever lies below it (in ``gate``, along (-1, -1) onto the fence)."""
    dogs = env.dog_positions.reshape(-1, 2)
    d = len(dogs)
    if env.config.preset == "gate":
        lateral = np.linspace(-50.0, 50.0, d)[:, None] * np.array([1.0, -1.0]) / np.sqrt(2.0)
        aim = (np.array([148.0, 148.0]) if k < 70 else np.array([-200.0, -200.0])) + lateral
    else:
        aim = np.stack((np.linspace(15.0, 135.0, d), np.full(d, 148.0 if k < 70 else 0.0)), axis=1)
    return ((aim - dogs) * 1e3).reshape(env.action_space.shape)


def ram(env: ShepherdEnv, k: int, rng: np.random.Generator) -> np.ndarray:
    """Random actions on odd stretches, chasing the flock's centre flat out on even ones."""
    if (k // 10) % 2:
        return rng.uniform(-1.0, 1.0, env.action_space.shape)
    return ((env.gcm - env.dog_positions.reshape(-1, 2)) * 1e3).reshape(env.action_space.shape)


def run_swept(env: ShepherdEnv, seed: int, steps: int, mode: str) -> int:
    """Play ``steps`` steps; return how many substep moves crossed a barrier, after asserting that
    every centre stayed in the paddock and out of every obstacle after every substep, and, with
    contacts on, that no two bodies overlapped deeply."""
    cfg, rng = env.config, np.random.default_rng(seed)
    lines, size, radii = centre_lines(cfg), cfg.task.paddock_size, body_radii(cfg)
    env.reset(seed=seed)
    crossings = 0
    for k in range(steps):
        trace = [env.world.positions()]
        with every_substep(trace):
            env.step(push(env, k) if mode == "push" else ram(env, k, rng))
        path = np.array(trace)  # (substeps + 1, bodies, 2)
        assert len(path) == cfg.physics.substeps + 1
        crossings += crossing_count(path[:-1], path[1:], lines)
        after = path[1:].reshape(-1, 2)
        assert np.isfinite(after).all() and (after >= 0.0).all() and (after <= size).all(), "a centre left the paddock"
        for obstacle in cfg.task.obstacles:
            assert obstacle.distance(after).min() >= 0.0, f"a centre entered {obstacle}"
        if cfg.physics.contacts:
            deep = [deep_overlaps(p, radii) for p in path[1:]]
            assert not any(deep), f"step {k}: {deep} pairs of centres closer than the smaller radius, by substep"
    return crossings


# -- the adversarial cases: crowds pushed onto fences --------------------------------------------

CROWDS = [
    # (config, steps, bodies beyond the fence before the substep check existed)
    pytest.param(dict(n_sheep=1000, n_dogs=4, obstacles=(FENCE,)), 250, id="defaults-1000-sheep"),  # 2 crossed
    pytest.param(dict(n_sheep=300, n_dogs=4, iterations=1, obstacles=(FENCE,)), 150, id="iterations-1"),  # 27
    pytest.param(
        dict(preset="gate", n_sheep=500, n_dogs=4, iterations=1, obstacles=gate_obstacles(radius=0.3)),
        200,
        id="thin-gate-iterations-1",  # 29 crossed
    ),
]


@pytest.mark.parametrize(("overrides", "steps"), CROWDS)
def test_a_crowd_pushed_onto_a_fence_never_crosses_it(overrides, steps):
    overrides = dict(overrides)
    env = ShepherdEnv(make_config(overrides.pop("preset", "open"), **overrides))
    assert run_swept(env, 0, steps, "push") == 0
    assert env.world.put_back > 0  # the solver did push bodies through; the check put them back
    if env.config.preset == "open":
        n = env.config.sheep.n_sheep
        assert (env.world.positions()[:n, 1] > FENCE.a[1]).all()  # every sheep still on its side


# -- random accepted configs ------------------------------------------------------------------------

OBSTACLES = st.sampled_from(
    [
        gate_obstacles(),
        gate_obstacles(gate_width=6.0, radius=0.05),
        (FENCE,),
        (Segment((0.0, 100.0), (70.0, 100.0), 0.2), Segment((80.0, 100.0), (150.0, 100.0), 0.2)),  # a gap
        (Segment((30.0, 60.0), (75.0, 100.0), 0.1), Segment((75.0, 100.0), (120.0, 60.0), 0.1)),  # a V
        (Polygon(((60.0, 60.0), (90.0, 60.0), (90.0, 90.0), (60.0, 90.0))),),
        (Polygon(((40.0, 80.0), (110.0, 80.0), (75.0, 95.0))), Segment((0.0, 60.0), (150.0, 60.0), 0.5)),
    ]
)
CONFIGS = st.fixed_dictionaries(
    {
        "dog_speed": st.floats(0.05, 12.0),
        "sheep_speed": st.floats(0.05, 6.0),
        "substeps": st.integers(1, 40),
        "sheep_radius": st.floats(0.1, 2.5),
        "dog_radius": st.floats(0.1, 2.5),
        "sheep_mass": st.floats(0.1, 1000.0),
        "dog_mass": st.floats(0.1, 1000.0),
        "elasticity": st.sampled_from([0.0, 0.3, 0.9, 1.0]) | st.floats(0.0, 1.0),
        "friction": st.floats(0.0, 2.0),
        "wall_radius": st.floats(0.01, 3.0),
        "contacts": st.booleans(),
        "iterations": st.sampled_from([1, 2]) | st.integers(1, 30),
        "n_dogs": st.integers(1, 4),
        "obstacles": OBSTACLES,
    }
)


EXAMPLES = int(os.environ.get("SHEPHERD_PROPERTY_EXAMPLES", "0"))
"""0: the 40 fixed (derandomized) examples CI runs; N > 0: N random ones."""
CROWD_EXAMPLES = int(os.environ.get("SHEPHERD_CROWD_EXAMPLES", "0"))
"""The same for crowds of 300-2000 sheep: 0 for CI's 3 fixed examples; N > 0: N random ones."""


def swept_config(overrides: dict, n_sheep: int, mode: str, seed: int, steps: int) -> None:
    """Sweep ``steps`` steps of a config drawn from ``CONFIGS`` (or refused in one line)."""
    try:
        cfg = make_config(n_sheep=n_sheep, **overrides)
    except ValueError as exc:
        assert "\n" not in str(exc)
        assume(False)
    assert run_swept(ShepherdEnv(cfg), seed, steps, mode) == 0


def property_settings(examples: int, fixed: int) -> settings:
    return settings(
        max_examples=examples or fixed,
        derandomize=not examples,
        database=None,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    )


@property_settings(EXAMPLES, 40)
@given(
    overrides=CONFIGS, n_sheep=st.integers(1, 120), mode=st.sampled_from(["push", "ram"]), seed=st.integers(0, 2**31)
)
def test_no_accepted_config_lets_a_body_cross_a_barrier_or_sink_into_another(overrides, n_sheep, mode, seed):
    swept_config(overrides, n_sheep, mode, seed, 60)


@property_settings(CROWD_EXAMPLES, 3)
@given(
    overrides=CONFIGS,
    n_sheep=st.integers(300, 2000),
    mode=st.sampled_from(["push", "ram"]),
    seed=st.integers(0, 2**31),
)
def test_no_accepted_crowd_lets_a_body_cross_a_barrier_or_sink_into_another(overrides, n_sheep, mode, seed):
    swept_config(overrides, n_sheep, mode, seed, 40)


# -- the check itself ---------------------------------------------------------------------------------


def shoot(cfg: ShepherdConfig, start: tuple[float, float], velocity: tuple[float, float]) -> tuple[World, np.ndarray]:
    """Sheep 0 at ``start`` moving at ``velocity`` per step, far faster than any config allows (so
    that pymunk lets it through in one substep), every other body at rest far away: the world after
    one step and sheep 0's position after each substep."""
    world = World(cfg)
    world.place(np.array([start] + [(140.0 - 3.0 * i, 140.0) for i in range(world.n_bodies - 1)]))
    velocities = np.zeros((world.n_bodies, 2))
    velocities[0] = velocity
    trace: list[np.ndarray] = []
    with every_substep(trace):
        world.step(velocities)
    return world, np.array(trace)[:, 0]


def test_a_body_shot_through_a_fence_is_put_back_on_its_side_without_its_motion_across():
    cfg = make_config(n_sheep=2, obstacles=(FENCE,))
    world, path = shoot(cfg, (75.0, 95.0), (4.0, -60.0))
    assert world.put_back == 1
    # after the first substep: just outside the fence's thickness, where pymunk then pushes it out
    assert path[0, 1] == pytest.approx(FENCE.a[1] + FENCE.radius + contact_slop(cfg))
    assert (path[1:, 1] >= path[0, 1]).all()
    assert world.bodies[0].velocity.y == 0.0 and world.bodies[0].velocity.x == pytest.approx(4.0)


def test_a_body_shot_into_a_polygon_or_a_corner_is_put_back_outside():
    box = Polygon(((60.0, 60.0), (90.0, 60.0), (90.0, 90.0), (60.0, 90.0)))
    world, path = shoot(make_config(n_sheep=2, obstacles=(box,)), (75.0, 95.0), (0.0, -40.0))
    assert world.put_back >= 1 and (box.distance(path) > 0.0).all()
    cfg = make_config("gate", n_sheep=2)  # with obstacles, the walls too are checked after every substep
    world, path = shoot(cfg, (3.0, 3.0), (-60.0, -60.0))
    assert world.put_back >= 1
    np.testing.assert_allclose(path[0], (contact_slop(cfg), contact_slop(cfg)))
    assert (path > 0.0).all()


def test_the_checks_change_no_default_gate_episode():
    """The gate preset's default episodes are bit for bit those of a world without the checks."""
    cfg = make_config("gate")
    for seed in range(3):
        runs = []
        for check in (True, False):
            env, policy = ShepherdEnv(cfg), PlannerShepherd(cfg)
            obs, _ = env.reset(seed=seed)
            policy.reset(seed)
            patch = (
                contextlib.nullcontext() if check else mock.patch.object(World, "_after_substep", World._read_positions)
            )
            trajectory = []
            with patch:
                for _ in range(300):
                    obs, *_ = env.step(policy.act(obs, env))
                    trajectory.append(env.world.positions())
            runs.append(np.array(trajectory))
            assert env.world.put_back == env.world.pulled_apart == 0
        assert np.array_equal(runs[0], runs[1])


# -- the bound on motion per substep, for chained bounces -----------------------------------------

CHAIN = dict(n_sheep=2, sheep_mass=600.0, dog_mass=6.0, elasticity=0.9, friction=0.0)
"""A dog a hundredth of a sheep's mass, bouncing at e = 0.9."""


def test_a_light_body_bounced_between_heavy_ones_stays_within_the_chain_bound():
    """The dog between two sheep closing in: each bounce sends it back faster, far past the old
    bound (1 + e) V, never past the chain ``bounce_gain`` derives (measured: 6.25 V of 15.8 V);
    the sheep, which the derivation takes to stay at V, gain a little from the dog (1.10 V)."""
    far = (Polygon(((140.0, 2.0), (148.0, 2.0), (148.0, 10.0))),)  # out of the way; the per-substep check runs
    cfg = make_config(**CHAIN, substeps=60, obstacles=far)
    world, speed = World(cfg), cfg.dog.speed
    world.place(np.array([(70.0, 75.0), (80.0, 75.0), (75.0, 75.0)]))
    speeds: list[np.ndarray] = []
    after_substep = World._after_substep

    def recording(self: World) -> None:
        after_substep(self)
        speeds.append(np.linalg.norm(self.velocities(), axis=1))

    with mock.patch.object(World, "_after_substep", recording):
        for _ in range(6):
            world.step(np.array([(speed, 0.0), (-speed, 0.0), (-speed, 0.0)]))
    top = np.array(speeds).max(axis=0)
    assert (1.0 + cfg.physics.elasticity) * speed < top[2] <= bounce_gain(cfg) * speed
    assert top[:2].max() < 1.15 * speed


@pytest.mark.parametrize(
    ("elasticity", "sheep_mass", "dog_mass"), [(0.9, 600.0, 6.0), (1.0, 60.0, 25.0), (0.5, 5.0, 20.0)]
)
def test_the_chain_bound_is_the_bounce_recursion(elasticity, sheep_mass, dog_mass):
    cfg = make_config(elasticity=elasticity, sheep_mass=sheep_mass, dog_mass=dog_mass, substeps=200)
    mu = max(sheep_mass, dog_mass) / (sheep_mass + dog_mass)
    u = 1.0
    for substeps in range(1, 60):
        u = (1.0 + elasticity) * mu + ((1.0 + elasticity) * mu - 1.0) * u  # the next bounce off a heavier body at V
        assert bounce_gain(cfg, substeps) == pytest.approx(max(1.0 + elasticity, u), rel=1e-12)


def test_a_config_whose_chain_outruns_a_radius_is_refused_naming_the_substeps_it_needs():
    with pytest.raises(ValueError, match=r"dog_speed=1.5 with elasticity=0.9 and substeps=8 .* use substeps >= 60 or"):
        make_config(**CHAIN, substeps=8)  # (1 + e) alone allowed it: 0.356 per substep
    assert max_substep_motion(make_config(**CHAIN, substeps=60)) <= 0.5 - contact_slop(make_config())
    # where no bounce chain gains (equal masses, or no contacts), the bound is the old one
    for overrides in ({"sheep_mass": 6.0}, {"contacts": False}):
        cfg = make_config(**(CHAIN | overrides), substeps=8)
        assert bounce_gain(cfg) == 1.0 + cfg.physics.elasticity
