"""``ShepherdPhys-v0``: guide a Strömbom flock to a target with physical sheepdogs."""

from __future__ import annotations

import copy
import math
import numbers
from collections import deque
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from scipy.spatial import cKDTree

from shepherd_phys.config import (
    ShepherdConfig,
    TaskParams,
    check_int,
    check_real,
    make_config,
    start_cells,
)
from shepherd_phys.layout import ObservationLayout
from shepherd_phys.strombom import Neighbours, as_complex, as_xy, furthest_from_centres, pick, sheep_draws, sheep_rule
from shepherd_phys.world import World, outside_paddock

PROGRESS_REWARD = 0.1
SUCCESS_REWARD = 10.0
TRAIL_LENGTH = 5000
"""Steps of dog and GCM trail kept for rendering (older points are dropped: memory stays bounded)."""
STATE_KEYS = (
    "positions",
    "velocities",
    "headings",
    "rng_state",
    "step_count",
    "gcm_distance",
    "episode_return",
    "last_reward",
    "success",
)
"""The fields of a state (``ShepherdEnv.get_state`` adds its ``history``)."""


def check_seed(seed: Any) -> int | None:
    """A reset seed as Gymnasium takes it: None or an integer >= 0 (a numpy integer becomes an int);
    anything else (negative, bool, float, string) is refused with a one-line ``ValueError``."""
    if seed is None:
        return None
    if not isinstance(seed, numbers.Integral) or isinstance(seed, (bool, np.bool_)):
        raise ValueError(f"seed must be an integer >= 0 or None, got {seed!r}")
    if seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed}")
    return int(seed)


def check_action(action: Any, shape: tuple[int, ...], name: str = "action") -> np.ndarray:
    """``action`` as an array of ``shape`` of finite real numbers, else ``ValueError`` naming ``name``.

    The one check of every env's actions (single, batched, PettingZoo): booleans, complex
    numbers, strings, None, ragged or wrongly shaped sequences, NaN and inf are refused.
    """
    try:
        values = np.asarray(action)
    except (ValueError, TypeError):  # ragged sequences
        values = None
    if values is None or values.shape != shape or values.dtype.kind not in "iuf":
        wanted = (
            f"{shape[0]} finite real numbers"
            if len(shape) == 1
            else f"{shape[0]} rows of {shape[1]} finite real numbers"
        )
        got = repr(action) if values is None else f"{values.dtype} {values.shape}"
        raise ValueError(f"{name} must be {wanted} (shape {shape}), got {got}")
    finite = np.isfinite(values)
    if not finite.all():
        bad = values if values.ndim == 1 else values[~finite.all(axis=1)]  # the rows that are not
        raise ValueError(f"{name} must be finite, got {bad.tolist()}")
    return values


def sample_start(cfg: ShepherdConfig, rng: np.random.Generator) -> np.ndarray:
    """Random non-overlapping start positions (N + D, 2) in the start area, the dogs last.

    Each body is placed uniformly inside its own randomly chosen grid cell (see
    ``config.start_cells``: cells clear of obstacles, on the start side of fences), so no
    two bodies overlap whatever the flock size.
    """
    n_bodies = cfg.sheep.n_sheep + cfg.dog.n_dogs
    corners, size, clearance = start_cells(cfg)
    cells = rng.choice(len(corners), size=n_bodies, replace=False)
    room = np.asarray(size) - 2.0 * clearance
    return corners[cells] + clearance + rng.random((n_bodies, 2)) * room


def observation(sheep: np.ndarray, dog: complex | np.ndarray, target: complex) -> np.ndarray:
    """Table II of the paper: [dog - GCM, dog - furthest sheep, GCM - target], float32 (..., 6).

    ``sheep`` are complex positions (..., N), ``dog`` (...); the furthest sheep is the one
    furthest from the GCM. Leading axes are independent envs, or the dogs of one env
    (``dog`` (D,) with ``sheep`` (N,)).
    """
    gcm, far, _ = furthest_from_centres(sheep)
    parts = (dog - gcm, dog - pick(sheep, far), gcm - target)
    if np.shape(parts[0]) != np.shape(parts[2]):  # several dogs of one flock
        parts = np.broadcast_arrays(*parts)
    return np.array(parts).T.astype(np.complex64, order="C").view(np.float32)  # (3, ...) -> (..., 6)


def team_observation(sheep: np.ndarray, dogs: np.ndarray, target: complex) -> np.ndarray:
    """Every dog's row of the observation (see ``shepherd_phys.layout``), float32 (D, 6 + 2 (D - 1)):
    Table II for the dog, then each other dog minus this one, for complex ``sheep`` (N,) and ``dogs`` (D,)."""
    d = len(dogs)
    others = (dogs[None, :] - dogs[:, None])[~np.eye(d, dtype=bool)].reshape(d, d - 1)
    rows = others.astype(np.complex64).view(np.float32).reshape(d, 2 * (d - 1))
    return np.concatenate((observation(sheep, dogs, target), rows), axis=1)


def flock_centre(sheep: np.ndarray) -> np.ndarray:
    """The GCM of complex positions (..., N), each part divided by N (as Python's complex / int;
    numpy's complex division multiplies by 1 / N, which rounds differently)."""
    total = sheep.sum(axis=-1)
    n = sheep.shape[-1]
    return 1j * (total.imag / n) + total.real / n  # complex first: a Python complex for one flock, fast


def dog_velocity(x: np.ndarray | float, y: np.ndarray | float, speed: float) -> np.ndarray | complex:
    """Finite actions ``(x, y)`` as the dogs' complex velocities: scaled to norm <= 1, times ``speed``."""
    scale = np.maximum(np.maximum(abs(x), abs(y)), 1.0)  # rescale first so huge actions cannot overflow the norm
    x, y = x / scale, y / scale
    return (1j * y + x) * (speed / np.maximum(np.hypot(x, y), 1.0))


def herd_velocities(
    z: np.ndarray,
    heading: np.ndarray,
    dog: complex | np.ndarray,
    cfg: ShepherdConfig,
    neighbours: Neighbours,
    draws: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Strömbom's sheep rule for bodies ``z`` (..., N + D) (the dogs last), previous headings
    (..., N), the dogs' velocities ((...) for one dog, (..., D) for several) and the rule's
    uniforms (..., 2, N).

    Returns the headings to carry (a sheep that stands keeps its previous one) and every
    body's desired velocity (..., N + D) complex.
    """
    n, d = cfg.sheep.n_sheep, cfg.dog.n_dogs
    dogs = z[..., n] if d == 1 else z[..., n:]
    new, moving = sheep_rule(z[..., :n], heading, dogs, cfg, neighbours, draws)
    velocities = np.empty(z.shape, dtype=np.complex128)
    velocities[..., :n] = new * (moving * cfg.sheep.speed)
    velocities[..., n:] = np.reshape(dog, (*z.shape[:-1], d))
    return np.where(moving, new, heading), velocities


def gcm_distance(sheep: np.ndarray, target: complex) -> tuple[np.ndarray, np.ndarray]:
    """``(GCM, its distance to the target)`` of flocks ``sheep`` (..., N), each (...)."""
    gcm = flock_centre(sheep)
    offset = gcm - target
    return gcm, np.hypot(offset.real, offset.imag)  # as abs() of a Python complex; np.abs rounds differently


def progress_reward(
    distance: np.ndarray | float, previous: np.ndarray | float, success_radius: float
) -> np.ndarray | float:
    """Algorithm 2: +0.1 if the GCM got closer to the target, else -0.1; +10 within R_TS."""
    return PROGRESS_REWARD * (2 * (distance < previous) - 1) + SUCCESS_REWARD * (distance < success_radius)


REWARDS = frozenset({0.0, *(progress_reward(d, p, 1.0) for d in (0.0, 2.0) for p in (0.0, 3.0))})
"""Every reward a step can give (closer or not, within R_TS or not), and reset's 0."""


def episode_end(
    distance: np.ndarray | float, steps: np.ndarray | int, task: TaskParams
) -> tuple[np.ndarray | bool, np.ndarray | bool]:
    """``(terminated, truncated)``: success when the GCM is within R_TS of the target; truncated
    after ``max_steps`` steps unless successful."""
    return distance < task.success_radius, (steps >= task.max_steps) & (distance >= task.success_radius)


class ShepherdEnv(gym.Env[np.ndarray, np.ndarray]):
    """Sheepdogs herd a Strömbom flock to a target in a walled pymunk paddock.

    ## Description
    N sheep and ``n_dogs`` dogs (1 by default) are dynamic circle bodies in a square paddock
    of side L = 150 bounded by static walls (plus optional obstacles, e.g. ``preset="gate"``).
    Each step the sheep follow Strömbom et al. (2014): inertia, attraction to their
    neighbours' centre of mass, repulsion from close sheep and from every dog within r_s
    (see ``strombom.sheep_rule``), noise, grazing when the dogs are far. Those rules, and
    the agent's action for the dogs, give desired velocities, applied as impulses; pymunk
    then resolves contacts between bodies and with walls. ``dog_trail`` follows dog 0.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: the dog's velocity as a fraction of its top speed
    delta_s = 1.5 units per step. A vector longer than 1 is scaled to norm 1; an action that
    is not two finite real numbers (wrong shape, NaN, inf, complex, strings, booleans) is
    refused with ``ValueError``. With D > 1 dogs: ``Box(-1, 1, (D, 2), float32)``, row k
    dog k's velocity, each row scaled alike.

    ## Observation Space
    ``Box(-L, L, (6,), float32)``, paddock units (Table II of the paper):
    dog - GCM, dog - furthest sheep (furthest from the GCM), GCM - target. With D > 1 dogs:
    ``(D, 6 + 2 (D - 1))``, row k dog k's Table II vector, then each other dog minus dog k;
    ``shepherd_phys.layout.ObservationLayout`` names the slices.

    ## Rewards
    Algorithm 2 of the paper: +0.1 when the GCM got closer to the target this step, -0.1
    otherwise, plus 10 when the GCM is within R_TS = 10 of the target.

    ## Starting State
    Sheep and dogs at random non-overlapping positions in ``config.start_area``
    ([100, 140]^2 by default, larger for large flocks); target at (10, 10).

    ## Episode End
    Terminated on success (GCM within R_TS of the target); truncated after
    ``max_steps`` (1000) steps.

    ## Arguments
    ``config`` (a ``ShepherdConfig`` or its ``to_dict`` form), ``render_mode`` (``"rgb_array"`` or None),
    ``preset`` (``"open"`` or ``"gate"``) and any leaf field of the config by name, e.g.
    ``gymnasium.make("ShepherdPhys-v0", n_sheep=100, max_steps=2000, contacts=False)``.

    ``info`` holds ``success``, ``gcm_distance``, ``steps`` and ``contacts`` (pairs of
    sheep-sheep, sheep-dog, sheep-wall, dog-wall bodies, and dog-dog with several dogs,
    that touched during the step).

    ## Replay and state
    ``reset(seed=s)`` builds a new pymunk space, so any env replays seed s bit for bit
    whatever it ran before; ``step`` before ``reset`` (or ``set_state``) is refused.
    ``get_state()`` reads the episode's state as plain arrays and changes nothing;
    ``set_state(state)`` restores it in any env of the same config and ``copy.deepcopy(env)``
    copies an env, and both continue bit for bit as the original does. pymunk keeps state
    that no array holds (each touching pair's accumulated impulses, applied again at the next
    step, and the collision tree whose shape orders the solver's contacts; its own
    ``Space.copy()`` loses the tree: NOTES.md), so a state carries its ``history``: the state
    its space was built from and the dogs' velocity at each step since. Restoring builds a
    fresh space from that start and replays those steps, in time proportional to their number.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        config: ShepherdConfig | None = None,
        render_mode: str | None = None,
        preset: str | None = None,
        **overrides: Any,
    ) -> None:
        if isinstance(config, dict):  # the JSON form (``ShepherdConfig.to_dict``), e.g. from a dataset's env spec
            config = ShepherdConfig.from_dict(config)
        elif config is not None and not isinstance(config, ShepherdConfig):
            raise ValueError(
                f"config must be a ShepherdConfig, its to_dict() form or None, got {type(config).__name__}"
            )
        if config is None:
            config = make_config(preset or "open", **overrides)
        elif preset is not None:
            raise ValueError("give either a config or a preset, not both")
        elif overrides:
            config = config.replace(**overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.config = config
        self.render_mode = render_mode
        self.n_dogs = config.dog.n_dogs
        self.layout = ObservationLayout(self.n_dogs)
        self.action_space = spaces.Box(-1.0, 1.0, self.layout.action_shape, np.float32)
        size = config.task.paddock_size  # bodies never leave the paddock: differences are within +-L
        self.observation_space = spaces.Box(-size, size, self.layout.shape, np.float32)
        self.target = np.asarray(config.task.target, dtype=np.float64)
        self.target.flags.writeable = False
        self._target_z = complex(*config.task.target)
        self._n = config.sheep.n_sheep
        self._world = World(config)
        self._neighbours = Neighbours(config)
        self._renderer: Any = None
        self._pos = np.zeros((self._n + self.n_dogs, 2))
        self._z = as_complex(self._pos)  # the same memory as _pos, as complex numbers
        self._heading = np.zeros(self._n, dtype=np.complex128)
        self._distance = 0.0
        self.step_count = 0
        self.last_reward = 0.0
        self.episode_return = 0.0
        self.success = False
        self.dog_trail: deque[np.ndarray] = deque(maxlen=TRAIL_LENGTH)
        self.gcm_trail: deque[np.ndarray] = deque(maxlen=TRAIL_LENGTH)
        self._started = False  # by reset or set_state
        self._start: dict[str, Any] = {}  # the fields the pymunk space was built from
        self._dog_log: list[complex | np.ndarray] = []  # the dogs' velocities of every step since

    # -- state views ------------------------------------------------------------------------
    @property
    def sheep_positions(self) -> np.ndarray:
        """Sheep positions (N, 2), a read-only view."""
        view = self._pos[: self._n]
        view.flags.writeable = False
        return view

    @property
    def dog_position(self) -> np.ndarray:
        """Dog 0's position (2,), a read-only view."""
        view = self._pos[self._n]
        view.flags.writeable = False
        return view

    @property
    def dog_positions(self) -> np.ndarray:
        """Every dog's position (D, 2), a read-only view."""
        view = self._pos[self._n :]
        view.flags.writeable = False
        return view

    @property
    def sheep_headings(self) -> np.ndarray:
        """Each sheep's previous heading (N, 2) as unit vectors, a copy (Strömbom's inertia term)."""
        return as_xy(self._heading).copy()

    @property
    def gcm(self) -> np.ndarray:
        """The sheep's global centre of mass (2,)."""
        gcm = self._centre()
        return np.array((gcm.real, gcm.imag))

    @property
    def world(self) -> World:
        """The pymunk world (space, bodies), for users who study contacts."""
        return self._world

    # -- gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=check_seed(seed))
        rng = self.np_random
        # A fresh pymunk space each episode: no contact cache or solver state survives from
        # the previous one, so an episode is a function of its seed alone.
        self._world = World(self.config)
        self._set_positions(sample_start(self.config, rng))
        self._world.place(self._pos)
        self._heading = np.exp(2j * np.pi * rng.random(self._n))
        self.step_count = 0
        self.last_reward = 0.0
        self.episode_return = 0.0
        self.success = False
        self._distance = abs(self._centre() - self._target_z)
        self._restart_trails()
        self._start, self._dog_log, self._started = self._fields(np.zeros_like(self._pos)), [], True
        return self._observation(), self._info(self._world.contacts)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if not self._started:
            raise RuntimeError("Cannot call step() before reset() (or set_state())")
        return self._advance(self._dog_velocity(action))

    def _advance(self, dog: complex | np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """``step`` with the dogs' velocities ``dog`` (from ``_dog_velocity``), logged for the history."""
        self._dog_log.append(dog)
        n = self._n
        self._heading, velocities = herd_velocities(
            self._z,
            self._heading,
            dog,
            self.config,
            self._neighbours,
            sheep_draws(self.np_random, n),
        )
        contacts = self._world.step(as_xy(velocities))
        self._set_positions(self._world.positions())
        self.step_count += 1
        gcm, distance = gcm_distance(self._z[:n], self._target_z)
        distance = float(distance)
        reward = progress_reward(distance, self._distance, self.config.task.success_radius)
        self.success, truncated = episode_end(distance, self.step_count, self.config.task)
        self._distance = distance
        self.last_reward = reward
        self.episode_return += reward
        self.dog_trail.append(self._pos[n].copy())
        self.gcm_trail.append(np.array((gcm.real, gcm.imag)))
        return self._observation(), reward, self.success, truncated, self._info(contacts)

    def get_state(self) -> dict[str, Any]:
        """The episode's state as plain arrays and numbers (copies), for planning and replay; a pure
        read: the env's future is the same whether or not it was called.

        Keys: ``positions`` (N + D, 2; sheep, then the dogs), ``velocities`` (N + D, 2),
        ``headings`` (N, 2), ``rng_state`` (the env generator's state), ``step_count``,
        ``gcm_distance``, ``episode_return``, ``last_reward``, ``success``, and ``history``:
        ``start`` (the fields the pymunk space was built from) and ``dog_velocities`` (steps
        since, D, 2), which ``set_state`` replays to rebuild pymunk's contact state exactly.
        """
        if not self._started:
            raise RuntimeError("Cannot call get_state() before reset() (or set_state())")
        history = {"start": copy.deepcopy(self._start), "dog_velocities": self._logged_dogs()}
        return {**self._fields(), "history": history}

    def set_state(self, state: Mapping[str, Any]) -> None:
        """Restore a state from :meth:`get_state` (of this env or another with the same config), or
        a hand-made one; every field is checked first (``ValueError`` naming it, the env unchanged).

        A state its history reproduces continues bit for bit as the env it came from. Any other
        (no history, or fields edited after ``get_state``) is a new start: a fresh space is built
        from its fields, as ``reset`` builds one, so its bodies must be placeable there (see
        ``_check_start``).
        """
        fields = self._checked_fields(state, "state", history=True)
        if "history" in state:
            start, dogs = self._checked_history(state["history"], fields)
            replayed = type(self)(self.config)
            replayed._replay(start, dogs)
            if _same_fields(replayed._fields(), fields):
                self._adopt(replayed)
                self._restart_trails()
                return
        self._check_start(fields, "state")
        self._place(fields)
        self._restart_trails()

    def __deepcopy__(self, memo: dict[int, Any]) -> ShepherdEnv:
        """An independent env that continues bit for bit as this one (its history replayed); this
        env is not touched."""
        clone = type(self)(self.config, render_mode=self.render_mode)
        memo[id(self)] = clone
        if self._started:
            clone._replay(self._start, self._dog_log)
            clone.dog_trail, clone.gcm_trail = copy.deepcopy(self.dog_trail), copy.deepcopy(self.gcm_trail)
        return clone

    # -- state internals ----------------------------------------------------------------------
    _EPISODE = (
        "_world",
        "_pos",
        "_z",
        "_heading",
        "step_count",
        "_distance",
        "episode_return",
        "last_reward",
        "success",
        "_start",
        "_dog_log",
        "_started",
    )
    """What ``_adopt`` takes over (with the generator's state): everything ``step`` reads or writes."""

    def _fields(self, velocities: np.ndarray | None = None) -> dict[str, Any]:
        """The state's fields (copies), with the bodies' velocities read from pymunk unless given."""
        return {
            "positions": self._pos.copy(),
            "velocities": self._world.velocities() if velocities is None else velocities,
            "headings": as_xy(self._heading).copy(),
            "rng_state": self.np_random.bit_generator.state,
            "step_count": self.step_count,
            "gcm_distance": self._distance,
            "episode_return": self.episode_return,
            "last_reward": self.last_reward,
            "success": self.success,
        }

    def _logged_dogs(self) -> np.ndarray:
        """The dogs' velocities of every step since the space was built, (steps, D, 2) float64."""
        return as_xy(np.array(self._dog_log, dtype=np.complex128).reshape(-1, self.n_dogs))

    def _place(self, fields: dict[str, Any]) -> None:
        """Start the physics afresh from checked fields: a new pymunk space, built as ``reset`` builds it."""
        self._world = World(self.config)
        self._set_positions(fields["positions"].copy())
        self._world.place(self._pos, fields["velocities"])
        self._heading = as_complex(fields["headings"]).copy()
        self.np_random.bit_generator.state = fields["rng_state"]
        self.step_count = fields["step_count"]
        self._distance = fields["gcm_distance"]
        self.episode_return = fields["episode_return"]
        self.last_reward = fields["last_reward"]
        self.success = fields["success"]
        self._start, self._dog_log, self._started = fields, [], True

    def _replay(self, start: dict[str, Any], dogs: list[complex | np.ndarray]) -> None:
        """Build the space from ``start`` and step it again with the logged dog velocities."""
        self._place(start)
        for dog in dogs:
            self._advance(dog)

    def _adopt(self, other: ShepherdEnv) -> None:
        """Take over ``other``'s episode (its pymunk world, arrays, counters, history, generator state)."""
        for name in self._EPISODE:
            setattr(self, name, getattr(other, name))
        self.np_random.bit_generator.state = other.np_random.bit_generator.state

    def _restart_trails(self) -> None:
        self.dog_trail = deque([self._pos[self._n].copy()], maxlen=TRAIL_LENGTH)
        gcm = self._centre()
        self.gcm_trail = deque([np.array((gcm.real, gcm.imag))], maxlen=TRAIL_LENGTH)

    def _checked_fields(self, state: Any, name: str, history: bool = False) -> dict[str, Any]:
        """A state's fields checked for type, shape, finiteness and range, as float64 arrays, a
        generator state and Python numbers (copies); ``ValueError`` naming the first bad field."""
        if not isinstance(state, Mapping):
            raise ValueError(f"{name} must be a dict from get_state(), got {type(state).__name__}")
        missing = sorted(set(STATE_KEYS) - set(state))
        unknown = sorted(map(repr, set(state) - set(STATE_KEYS) - ({"history"} if history else set())))
        if missing or unknown:
            raise ValueError(f"{name} lacks {missing}" if missing else f"{name} has unknown keys {unknown}")
        bodies = self._n + self.n_dogs
        fields = {
            key: _float_array(f"{name}[{key!r}]", state[key], shape)
            for key, shape in (("positions", (bodies, 2)), ("velocities", (bodies, 2)), ("headings", (self._n, 2)))
        }
        bit_generator = type(self.np_random.bit_generator)()
        try:
            bit_generator.state = state["rng_state"]
        except (TypeError, ValueError, KeyError, OverflowError) as exc:
            kind = type(bit_generator).__name__
            raise ValueError(f"{name}['rng_state'] must be a {kind} state (get_state's), got {exc}") from exc
        fields["rng_state"] = bit_generator.state
        steps = fields["step_count"] = check_int(f"{name}['step_count']", state["step_count"], 0)
        farthest = math.sqrt(2.0) * self.config.task.paddock_size  # GCM and target are in the paddock
        fields["gcm_distance"] = check_real(f"{name}['gcm_distance']", state["gcm_distance"], 0.0, farthest)
        most = (PROGRESS_REWARD + SUCCESS_REWARD) * steps * (1.0 + 1e-9)  # slack for the sum's rounding
        lowest = -most or 0.0  # not -0.0
        fields["episode_return"] = check_real(f"{name}['episode_return']", state["episode_return"], lowest, most)
        last = fields["last_reward"] = check_real(f"{name}['last_reward']", state["last_reward"])
        if last not in REWARDS:
            raise ValueError(f"{name}['last_reward'] must be one of {sorted(REWARDS)}, got {last!r}")
        if not isinstance(state["success"], (bool, np.bool_)):
            raise ValueError(f"{name}['success'] must be True or False, got {state['success']!r}")
        fields["success"] = bool(state["success"])
        return fields

    def _checked_history(
        self, history: Any, fields: dict[str, Any]
    ) -> tuple[dict[str, Any], list[complex | np.ndarray]]:
        """A state's ``history`` checked: its start as any new start, one dog velocity (at most the
        dogs' speed) per step from the start's ``step_count`` to the state's; ``(start, dogs)``."""
        name = "state['history']"
        if not isinstance(history, Mapping) or set(history) != {"start", "dog_velocities"}:
            raise ValueError(f"{name} must be get_state()'s {{'start': ..., 'dog_velocities': ...}}")
        start = self._checked_fields(history["start"], f"{name}['start']")
        self._check_start(start, f"{name}['start']")
        steps = fields["step_count"] - start["step_count"]
        if steps < 0:
            raise ValueError(
                f"state['step_count'] {fields['step_count']} precedes its history's start {start['step_count']}"
            )
        xy = _float_array(f"{name}['dog_velocities']", history["dog_velocities"], (steps, self.n_dogs, 2))
        speed = self.config.dog.speed
        if steps and np.hypot(xy[..., 0], xy[..., 1]).max() > speed * (1.0 + 1e-9):
            raise ValueError(f"{name}['dog_velocities'] must be at most the dog speed {speed:g} long")
        dogs = as_complex(xy)  # (steps, D), as ``_dog_velocity`` gives them
        return start, dogs[:, 0].tolist() if self.n_dogs == 1 else list(dogs)

    def _check_start(self, fields: dict[str, Any], name: str) -> None:
        """Refuse a new start that a fresh space could not hold as the physics leaves its bodies: a
        centre outside the paddock or inside an obstacle, a centre inside another body, a speed at
        which a body would move further than the smallest body radius in one substep (it could pass
        through a wall; the config keeps desired speeds below this, but a crowd's pushes can take a
        real body past ``max_substep_motion``, so that is not the limit), or headings that are not
        unit vectors."""
        cfg, positions = self.config, fields["positions"]
        size = cfg.task.paddock_size
        for i in np.flatnonzero(outside_paddock(positions[:, None], size))[:1]:
            raise ValueError(
                f"{name}['positions'][{i}] = {positions[i].tolist()} is outside the paddock [0, {size:g}]^2"
            )
        for obstacle in cfg.task.obstacles:
            for i in np.flatnonzero(obstacle.distance(positions) <= 0.0)[:1]:
                raise ValueError(
                    f"{name}['positions'][{i}] = {positions[i].tolist()} is inside the obstacle {obstacle}"
                )
        radii = np.repeat([cfg.sheep.radius, cfg.dog.radius], [self._n, self.n_dogs])
        pairs = cKDTree(positions).query_pairs(radii.max(), output_type="ndarray")
        if len(pairs):
            a, b = pairs.T
            gap, reach = np.linalg.norm(positions[a] - positions[b], axis=1), np.maximum(radii[a], radii[b])
            for k in np.flatnonzero(gap < reach)[:1]:
                raise ValueError(
                    f"{name}['positions']: bodies {a[k]} and {b[k]} are {gap[k]:.3g} apart, "
                    f"one centre inside the other body (radius {reach[k]:g})"
                )
        fastest = min(cfg.sheep.radius, cfg.dog.radius) * cfg.physics.substeps
        speeds = np.hypot(*fields["velocities"].T)
        for i in np.flatnonzero(speeds > fastest * (1.0 + 1e-9))[:1]:
            raise ValueError(
                f"{name}['velocities'][{i}] has speed {speeds[i]:.3g}, above {fastest:g}, at which a body could pass through a wall in one substep"
            )
        lengths = np.hypot(*fields["headings"].T)
        for i in np.flatnonzero(np.abs(lengths - 1.0) > 1e-6)[:1]:
            raise ValueError(f"{name}['headings'][{i}] must be a unit vector, got length {lengths[i]:.6g}")

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; use render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from shepherd_phys.render import Renderer

            self._renderer = Renderer(self.config)
        return self._renderer.draw(self)

    # -- helpers ------------------------------------------------------------------------------
    def _centre(self) -> complex:
        """The GCM as a complex number."""
        return complex(flock_centre(self._z[: self._n]))

    def _set_positions(self, positions: np.ndarray) -> None:
        self._pos = positions
        self._z = as_complex(positions)

    def _dog_velocity(self, action: np.ndarray) -> complex | np.ndarray:
        """The action as the dogs' velocities: refused if malformed, each row scaled to norm <= 1."""
        values = check_action(action, self.action_space.shape)
        if self.n_dogs > 1:
            values = values.astype(np.float64)
            return dog_velocity(values[:, 0], values[:, 1], self.config.dog.speed)
        return complex(dog_velocity(float(values[0]), float(values[1]), self.config.dog.speed))

    def _observation(self) -> np.ndarray:
        if self.n_dogs > 1:
            return team_observation(self._z[: self._n], self._z[self._n :], self._target_z)
        return observation(self._z[: self._n], self._z[self._n], self._target_z)

    def _info(self, contacts: dict[str, int]) -> dict[str, Any]:
        return {
            "success": self.success,
            "gcm_distance": self._distance,
            "steps": self.step_count,
            "contacts": dict(contacts),
        }


def _float_array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float64 copy of ``shape`` (an empty one of any shape for an empty ``shape``), or
    ``ValueError`` unless it holds finite floats."""
    try:
        array = np.array(value)
    except (ValueError, TypeError):  # ragged sequences
        array = None
    if array is not None and array.size == 0 == math.prod(shape):
        array = array.reshape(shape)  # e.g. an empty history's [] after JSON
    if array is None or array.shape != shape or array.dtype.kind != "f" or not np.isfinite(array).all():
        got = "a ragged sequence" if array is None else f"{array.dtype} {array.shape}"
        raise ValueError(f"{name} must be finite floats of shape {shape}, got {got}")
    return array.astype(np.float64)


def _same_fields(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two states' fields are equal, arrays bit for bit."""
    return all(a[k].tobytes() == b[k].tobytes() if isinstance(a[k], np.ndarray) else a[k] == b[k] for k in STATE_KEYS)
