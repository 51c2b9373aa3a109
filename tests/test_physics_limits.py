"""Every config that validation accepts keeps every body inside the paddock and out of every
obstacle at every step, with random and wall-ramming dogs; the rest is refused up front."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from shepherd_phys.config import Polygon, Segment, contact_slop, make_config, max_substep_motion
from shepherd_phys.env import ShepherdEnv
from shepherd_phys.planner import PlannerShepherd
from shepherd_phys.rollout import run_episode

CONFIGS = st.fixed_dictionaries(
    {
        "dog_speed": st.floats(0.05, 12.0),
        "sheep_speed": st.floats(0.05, 6.0),
        "substeps": st.integers(1, 40),
        "sheep_radius": st.floats(0.1, 2.5),
        "dog_radius": st.floats(0.1, 2.5),
        "sheep_mass": st.floats(0.1, 1000.0),
        "dog_mass": st.floats(0.1, 1000.0),
        "elasticity": st.floats(0.0, 1.0),
        "friction": st.floats(0.0, 2.0),
        "wall_radius": st.floats(0.01, 3.0),
        "contacts": st.booleans(),
        "iterations": st.integers(1, 30),
        "n_dogs": st.integers(1, 3),
    }
)


def accepted(preset: str, **overrides):
    """The config, or a hypothesis rejection if validation refuses it (with a one-line message)."""
    try:
        return make_config(preset, **overrides)
    except ValueError as exc:
        assert "\n" not in str(exc)
        assume(False)


def assert_inside(env: ShepherdEnv, obs: np.ndarray) -> None:
    """Every body centre in the paddock and outside every obstacle; the observation in its space."""
    pos = env.world.positions()
    size = env.config.task.paddock_size
    assert np.isfinite(pos).all(), "NaN or inf position"
    assert (pos >= 0.0).all() and (pos <= size).all(), f"body outside the paddock: {pos.min()}, {pos.max()}"
    for obstacle in env.config.task.obstacles:
        assert obstacle.distance(pos).min() >= 0.0, f"a body centre entered {obstacle}"
    assert env.observation_space.contains(obs), f"observation outside its space: {obs}"


def drive(env: ShepherdEnv, seed: int, steps: int, mode: str) -> None:
    """Random actions, or an adversarial dog that chases the flock and rams walls and corners."""
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    assert_inside(env, obs)
    corners = np.array([[0.0, 0.0], [150.0, 0.0], [0.0, 150.0], [150.0, 150.0], [75.0, 75.0]])
    for k in range(steps):
        if mode == "random":
            action = rng.uniform(-1.0, 1.0, env.action_space.shape)
        else:  # push the flock, then ram a corner (or the gate) flat out
            aim = env.gcm if (k // 20) % 2 == 0 else corners[(k // 40) % len(corners)]
            action = (aim - env.dog_positions) * 1e3
        obs, *_ = env.step(action.reshape(env.action_space.shape))
        assert_inside(env, obs)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(
    overrides=CONFIGS,
    n_sheep=st.integers(1, 30),
    preset=st.sampled_from(["open", "gate"]),
    mode=st.sampled_from(["random", "ram"]),
    seed=st.integers(0, 2**31 - 1),
)
def test_accepted_configs_keep_every_body_inside(overrides, n_sheep, preset, mode, seed):
    env = ShepherdEnv(accepted(preset, n_sheep=n_sheep, **overrides))
    drive(env, seed, 80, mode)


CROWD_THROUGH_WALL = [
    # Accepted configs in which, before the wall check, a crowd pressed against a wall pushed a body's
    # centre out of the paddock (found by the property test above: about 15 in 10,000 examples).
    (
        dict(dog_speed=1.0, sheep_speed=3.0, substeps=2, sheep_radius=1.75, dog_radius=2.0, sheep_mass=1.0)
        | dict(dog_mass=1.0, elasticity=0.0, friction=0.0, wall_radius=1.0, iterations=1, n_dogs=2),
        2,
        "open",
        "random",
        1,
    ),
    (
        dict(dog_speed=2.762242605510273, sheep_speed=4.562845523974893, substeps=3, iterations=8, n_dogs=2)
        | dict(sheep_radius=2.2703842233953857, dog_radius=1.9, wall_radius=1.616235683478085)
        | dict(sheep_mass=499.2962163202032, dog_mass=579.6662162451311, elasticity=0.0, friction=0.1),
        24,
        "gate",
        "random",
        69,
    ),
    (
        dict(dog_speed=5.109361598302744, sheep_speed=5.960445206072719, substeps=5, iterations=1, n_dogs=1)
        | dict(sheep_radius=1.7673810017873253, dog_radius=2.3835119741462982, wall_radius=0.01)
        | dict(sheep_mass=734.104614402823, dog_mass=348.47997426317977, elasticity=0.0, friction=0.408399237296008),
        11,
        "gate",
        "ram",
        912,
    ),
]


ELASTIC_CROWD = (
    dict(dog_speed=0.3333333333333333, sheep_speed=4.280686444800805, substeps=11, iterations=1, n_dogs=1)
    | dict(sheep_radius=1.0522021364048557, dog_radius=1.0522021364048557, wall_radius=1.0522021364048557)
    | dict(sheep_mass=926.2879406234812, dog_mass=72.16978202657144, elasticity=1.0, friction=0.01)
)
"""Once in ``CROWD_THROUGH_WALL``: its chained elastic bounces moved bodies 2.03 per substep against
the 0.95 the one-bounce bound (1 + elasticity) allowed; the chained-bounce bound refuses it."""


def test_the_elastic_crowd_that_went_through_a_wall_is_refused_by_the_chained_bounce_bound():
    with pytest.raises(ValueError, match="substeps"):
        make_config("gate", n_sheep=21, **ELASTIC_CROWD)


@pytest.mark.parametrize(("overrides", "n_sheep", "preset", "mode", "seed"), CROWD_THROUGH_WALL)
def test_a_body_pushed_through_a_wall_is_put_back_inside(overrides, n_sheep, preset, mode, seed):
    env = ShepherdEnv(make_config(preset, n_sheep=n_sheep, **overrides))
    drive(env, seed, 80, mode)
    assert env.world.put_back > 0  # the solver did let a body through; the wall check caught it


def test_the_wall_check_changes_no_default_episode():
    for n_sheep in (10, 100):
        env = ShepherdEnv(n_sheep=n_sheep)
        for seed in range(3):
            run_episode(env, PlannerShepherd(env.config), seed)
            assert env.world.put_back == 0


def test_put_back_inside_moves_a_body_one_radius_inside_and_stops_its_outward_motion():
    env = ShepherdEnv(n_sheep=2)
    env.reset(seed=0)
    world, size = env.world, env.config.task.paddock_size
    body = world.bodies[0]
    body.position, body.velocity = (size + 3.0, 40.0), (2.0, -1.0)
    world.space.reindex_shapes_for_body(body)
    world.step(np.zeros((3, 2)))
    pos = world.positions()
    assert world.put_back == 1
    assert pos[0, 0] == size - env.config.sheep.radius and 0.0 < pos[0, 1] < size
    assert body.velocity.x == 0.0


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(
    overrides=CONFIGS,
    n_sheep=st.sampled_from([300, 1000, 2500]),
    preset=st.sampled_from(["open", "gate"]),
    seed=st.integers(0, 2**31 - 1),
)
def test_large_flocks_stay_inside(overrides, n_sheep, preset, seed):
    env = ShepherdEnv(accepted(preset, n_sheep=n_sheep, **overrides))
    drive(env, seed, 25, "ram")


@pytest.mark.parametrize(
    "overrides",
    [
        {"dog_speed": 6.0},
        {"substeps": 1},
        {"sheep_speed": 6.0},
        {"elasticity": 0.5},
        {"sheep_radius": 0.3},
        {"dog_speed": 2.0},
        {"dog_speed": 1.0, "dog_radius": 0.1},
    ],
)
def test_motion_beyond_a_body_radius_per_substep_is_refused(overrides):
    with pytest.raises(ValueError, match="per physics substep.*use substeps >="):
        make_config(**overrides)


@pytest.mark.parametrize(
    "overrides", [{"sheep_radius": 5e-324}, {"dog_radius": 1e-300}, {"sheep_radius": 1e-17}, {"dog_speed": 1e300}]
)
def test_settings_no_number_of_substeps_can_serve_say_so(overrides):
    field = "dog_radius" if "dog_radius" in overrides else "sheep_radius"
    with pytest.raises(ValueError, match=f"no number of substeps up to 2\\*\\*53 is enough; use a larger {field} or"):
        make_config(**overrides)


def test_the_limit_is_the_smallest_radius_less_the_slop_per_substep():
    assert contact_slop(make_config()) == pytest.approx(0.1)
    assert contact_slop(make_config(sheep_radius=0.25, substeps=8)) == 0.05
    cfg = make_config(dog_speed=1.599)  # 1.599 / 4 substeps < radius 0.5 - slop 0.1: accepted
    assert max_substep_motion(cfg) == pytest.approx(0.4, abs=1e-3)
    with pytest.raises(ValueError, match="use substeps >= 5"):
        make_config(dog_speed=1.7)
    assert max_substep_motion(make_config(dog_speed=5.99, substeps=15)) == pytest.approx(0.4, abs=1e-3)


def test_non_physical_values_are_refused():
    for overrides, field in [
        ({"elasticity": 10.0}, "elasticity"),
        ({"elasticity": -0.1}, "elasticity"),
        ({"friction": -1.0}, "friction"),
        ({"sheep_mass": 0.0}, "sheep_mass"),
        ({"wall_radius": 0.0}, "wall_radius"),
        ({"p_graze": 1.5}, "p_graze"),
    ]:
        with pytest.raises(ValueError, match=field):
            make_config(**overrides)


def test_gate_start_positions_stay_on_the_start_side_at_large_n():
    cfg = make_config("gate", n_sheep=1000)
    env = ShepherdEnv(cfg)
    for seed in range(3):
        env.reset(seed=seed)
        pos = env.world.positions()
        # the fence lies on x + y = 150; every body starts clear of it on the start side
        assert (pos.sum(axis=1) > 150.0 + 2 * cfg.physics.wall_radius).all()


def test_obstacles_over_the_start_area_are_avoided_or_refused():
    box = Polygon(((105.0, 105.0), (135.0, 105.0), (135.0, 135.0), (105.0, 135.0)))
    cfg = make_config(obstacles=(box,))
    env = ShepherdEnv(cfg)
    env.reset(seed=0)
    assert box.distance(env.world.positions()).min() > cfg.sheep.radius
    wall = Polygon(((95.0, 95.0), (145.0, 95.0), (145.0, 145.0), (95.0, 145.0)))
    with pytest.raises(ValueError, match="n_sheep=10 needs 11 .* clear of the obstacles"):
        make_config(obstacles=(wall,))


def test_obstacle_on_the_target_and_non_convex_polygons_are_refused():
    with pytest.raises(ValueError, match="target"):
        make_config(obstacles=(Segment((0.0, 10.0), (20.0, 10.0), 1.0),))
    for vertices in [
        ((0, 0), (10, 0), (5, 2), (10, 10), (0, 10)),  # a dent
        ((0, 0), (10, 10), (10, 0), (0, 10)),  # crossing edges
        ((0, 0), (5, 0), (10, 0), (5, 5)),  # collinear vertices
        ((0, 0), (1, 1), (2, 2)),
    ]:  # no area
        with pytest.raises(ValueError, match="strictly convex"):
            Polygon(tuple((float(x), float(y)) for x, y in vertices))
