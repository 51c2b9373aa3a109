"""Typed configuration of the shepherding world: Strömbom's parameters, bodies, physics, task.

Every number the simulator uses lives here, with Strömbom et al. (2014) values as defaults
(paddock side L = 150). ``ShepherdConfig.replace`` takes any leaf field by name, so
``gymnasium.make("ShepherdPhys-v0", n_sheep=100, contacts=False)`` just works.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

Point = tuple[float, float]


@dataclass(frozen=True)
class Segment:
    """A static wall segment from ``a`` to ``b``; ``radius`` is its half-thickness."""

    a: Point
    b: Point
    radius: float = 1.0


@dataclass(frozen=True)
class Polygon:
    """A static convex obstacle given by its vertices (counter-clockwise or clockwise)."""

    vertices: tuple[Point, ...]


Obstacle = Segment | Polygon


@dataclass(frozen=True)
class SheepParams:
    """The flock: Strömbom's sheep rules and the sheep's bodies."""

    n_sheep: int = 10
    """N, the number of sheep."""
    n_neighbours: int | None = None
    """n, neighbours whose centre of mass attracts a sheep; None means N - 1 (all others)."""
    r_s: float = 65.0
    """Sheep sense (and flee) the dog within this distance."""
    r_a: float = 2.0
    """Sheep repel each other within this distance."""
    rho_a: float = 2.0
    """Weight of the repulsion from nearby sheep."""
    rho_s: float = 1.0
    """Weight of the repulsion from the dog."""
    c: float = 1.05
    """Weight of the attraction to the local centre of mass."""
    h: float = 0.5
    """Weight of inertia (the previous heading)."""
    e: float = 0.3
    """Weight of the noise."""
    speed: float = 1.0
    """delta, distance a sheep moves in one step."""
    p_graze: float = 0.05
    """Chance that a sheep out of the dog's range takes a grazing step."""
    radius: float = 0.5
    """Body radius (paddock units; a sheep is about 1 m wide)."""
    mass: float = 60.0
    """Body mass (kg); only the ratio to the dog's mass matters in contacts."""


@dataclass(frozen=True)
class DogParams:
    """The sheepdog's body and speed."""

    speed: float = 1.5
    """delta_s, the dog's maximum distance per step."""
    radius: float = 0.5
    """Body radius."""
    mass: float = 25.0
    """Body mass (kg)."""
    e: float = 0.3
    """Noise weight of the heuristic (Strömbom) shepherd's heading."""


@dataclass(frozen=True)
class PhysicsParams:
    """How pymunk integrates one env step."""

    substeps: int = 4
    """Physics substeps per env step; 4 keeps the fastest relative motion per substep below a body diameter."""
    contacts: bool = True
    """Body-body contacts (sheep-sheep, sheep-dog); walls always collide."""
    friction: float = 0.3
    """Coulomb friction of every shape."""
    elasticity: float = 0.0
    """Restitution of every shape: animals do not bounce."""
    wall_radius: float = 1.0
    """Half-thickness of the paddock's boundary walls (their inner face is the paddock edge)."""
    iterations: int = 10
    """pymunk solver iterations per substep."""
    kdtree_threshold: int = 64
    """Flocks larger than this use a KD-tree for neighbour search instead of dense distances."""


@dataclass(frozen=True)
class TaskParams:
    """Paddock, start area, target and episode length."""

    paddock_size: float = 150.0
    """L, side of the square paddock [0, L]^2."""
    start_area: tuple[float, float, float, float] | None = None
    """(xmin, ymin, xmax, ymax) where sheep and dog start; None: [100, 140]^2, grown towards the
    bottom left for large flocks (side max(40, 2.5 sqrt(N + 1)))."""
    target: Point = (10.0, 10.0)
    """Where the flock must be taken."""
    success_radius: float = 10.0
    """R_TS: success when the GCM is closer than this to the target."""
    max_steps: int = 1000
    """Episode step limit (truncation)."""
    obstacles: tuple[Obstacle, ...] = ()
    """Extra static walls and obstacles."""


@dataclass(frozen=True)
class ShepherdConfig:
    """Everything that defines a shepherding world and task."""

    sheep: SheepParams = field(default_factory=SheepParams)
    dog: DogParams = field(default_factory=DogParams)
    physics: PhysicsParams = field(default_factory=PhysicsParams)
    task: TaskParams = field(default_factory=TaskParams)
    preset: str = "open"
    """Name of the preset the obstacles came from (informational)."""

    def __post_init__(self) -> None:
        validate(self)

    # -- derived values -------------------------------------------------------------------
    @property
    def n_neighbours(self) -> int:
        """n, with None resolved to N - 1."""
        n = self.sheep.n_neighbours
        return self.sheep.n_sheep - 1 if n is None else min(n, self.sheep.n_sheep - 1)

    @property
    def start_area(self) -> tuple[float, float, float, float]:
        """The start area, with the default resolved for this flock size."""
        if self.task.start_area is not None:
            return self.task.start_area
        side = max(40.0, 2.5 * math.sqrt(self.sheep.n_sheep + 1))
        return (140.0 - side, 140.0 - side, 140.0, 140.0)

    # -- construction ---------------------------------------------------------------------
    def replace(self, **overrides: Any) -> ShepherdConfig:
        """A copy with leaf fields replaced by name: ``n_sheep=100``, ``contacts=False``, or
        ``group_field`` for names several groups share (``dog_speed=2.0``, ``sheep_e=0.0``)."""
        groups: dict[str, dict[str, Any]] = {}
        top: dict[str, Any] = {}
        for key, value in overrides.items():
            if key in _TOP_FIELDS:
                top[key] = value
                continue
            if key not in _LEAF_OWNER:
                shared = sorted(k for k, (_, name) in _LEAF_OWNER.items() if name == key and k != key)
                if shared:
                    raise ValueError(f"ambiguous config field {key!r}: say {' or '.join(shared)}")
                raise ValueError(f"unknown config field {key!r}; known: {sorted(_LEAF_OWNER)}")
            group, name = _LEAF_OWNER[key]
            groups.setdefault(group, {})[name] = _coerce(name, value)
        parts = {g: dataclasses.replace(getattr(self, g), **kw) for g, kw in groups.items()}
        return dataclasses.replace(self, **parts, **top)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (tuples become lists; obstacles carry a ``kind``)."""
        out = dataclasses.asdict(self)
        out["task"]["obstacles"] = [
            {"kind": "segment", "a": list(o.a), "b": list(o.b), "radius": o.radius}
            if isinstance(o, Segment)
            else {"kind": "polygon", "vertices": [list(v) for v in o.vertices]}
            for o in self.task.obstacles
        ]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ShepherdConfig:
        """Inverse of :meth:`to_dict`; unknown keys are refused."""
        try:
            task = dict(data.get("task", {}))
            task["obstacles"] = tuple(_obstacle_from_dict(o) for o in task.get("obstacles", ()))
            for key in ("target",):
                if key in task:
                    task[key] = tuple(task[key])
            if task.get("start_area") is not None:
                task["start_area"] = tuple(task["start_area"])
            return cls(
                sheep=SheepParams(**data.get("sheep", {})),
                dog=DogParams(**data.get("dog", {})),
                physics=PhysicsParams(**data.get("physics", {})),
                task=TaskParams(**task),
                preset=data.get("preset", "open"),
            )
        except TypeError as exc:
            raise ValueError(f"invalid config dict: {exc}") from exc


def _leaf_owners() -> dict[str, tuple[str, str]]:
    """Override name -> (group, field). Every leaf is reachable as ``group_field``
    (``dog_speed``, ``sheep_radius``); names unique across groups also bare (``n_sheep``)."""
    groups = {"sheep": SheepParams, "dog": DogParams, "physics": PhysicsParams, "task": TaskParams}
    owners: dict[str, tuple[str, str]] = {}
    bare: dict[str, list[str]] = {}
    for group, cls in groups.items():
        for f in dataclasses.fields(cls):
            owners[f"{group}_{f.name}"] = (group, f.name)
            bare.setdefault(f.name, []).append(group)
    owners.update({name: (gs[0], name) for name, gs in bare.items() if len(gs) == 1})
    return owners


_LEAF_OWNER = _leaf_owners()
_TOP_FIELDS = {"preset"}


def _coerce(key: str, value: Any) -> Any:
    """Turn JSON/CLI lists into the tuples the frozen config holds."""
    if key in ("target", "start_area") and value is not None:
        return tuple(float(v) for v in value)
    if key == "obstacles":
        return tuple(value)
    return value


def _obstacle_from_dict(data: dict[str, Any]) -> Obstacle:
    kind = data.get("kind")
    if kind == "segment":
        return Segment(tuple(data["a"]), tuple(data["b"]), float(data.get("radius", 1.0)))
    if kind == "polygon":
        return Polygon(tuple(tuple(v) for v in data["vertices"]))
    raise ValueError(f"unknown obstacle kind {kind!r}")


def _positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = value >= 0 if allow_zero else value > 0
    if not (ok and math.isfinite(value)):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")


def _inside(name: str, point: Point, size: float) -> None:
    if not all(0.0 <= float(v) <= size for v in point):
        raise ValueError(f"{name} must lie inside the paddock [0, {size}]^2, got {tuple(point)!r}")


def validate(cfg: ShepherdConfig) -> None:
    """Refuse a config that cannot work, naming the field and the value."""
    s, d, p, t = cfg.sheep, cfg.dog, cfg.physics, cfg.task
    if not isinstance(s.n_sheep, int) or s.n_sheep < 1:
        raise ValueError(f"n_sheep must be an integer >= 1, got {s.n_sheep!r}")
    if s.n_neighbours is not None and s.n_neighbours < 1 and s.n_sheep > 1:
        raise ValueError(f"n_neighbours must be >= 1 or None, got {s.n_neighbours!r}")
    for name in ("r_s", "r_a", "speed", "radius", "mass"):
        _positive(name if name in ("r_s", "r_a") else f"sheep {name}", getattr(s, name))
    for name in ("rho_a", "rho_s", "c", "h", "e"):
        _positive(name, getattr(s, name), allow_zero=True)
    if not 0.0 <= s.p_graze <= 1.0:
        raise ValueError(f"p_graze must be in [0, 1], got {s.p_graze!r}")
    for name in ("speed", "radius", "mass"):
        _positive(f"dog {name}", getattr(d, name))
    _positive("dog e", d.e, allow_zero=True)
    if not isinstance(p.substeps, int) or p.substeps < 1:
        raise ValueError(f"substeps must be an integer >= 1, got {p.substeps!r}")
    if not isinstance(p.iterations, int) or p.iterations < 1:
        raise ValueError(f"iterations must be an integer >= 1, got {p.iterations!r}")
    _positive("friction", p.friction, allow_zero=True)
    _positive("elasticity", p.elasticity, allow_zero=True)
    _positive("wall_radius", p.wall_radius)
    _positive("paddock_size", t.paddock_size)
    _positive("success_radius", t.success_radius)
    if not isinstance(t.max_steps, int) or t.max_steps < 1:
        raise ValueError(f"max_steps must be an integer >= 1, got {t.max_steps!r}")
    _inside("target", t.target, t.paddock_size)
    area = cfg.start_area
    if len(area) != 4 or not (area[0] < area[2] and area[1] < area[3]):
        raise ValueError(f"start_area must be (xmin, ymin, xmax, ymax) with min < max, got {area!r}")
    _inside("start_area", area[:2], t.paddock_size)
    _inside("start_area", area[2:], t.paddock_size)
    nx, ny, _ = start_grid(cfg)
    if nx * ny < s.n_sheep + 1:
        raise ValueError(
            f"start_area {tuple(area)!r} is too small to place {s.n_sheep} sheep and the dog without "
            f"overlap (room for {nx * ny} bodies); enlarge start_area or leave it None"
        )
    for obstacle in t.obstacles:
        if isinstance(obstacle, Segment):
            _positive("obstacle radius", obstacle.radius)
        elif isinstance(obstacle, Polygon):
            if len(obstacle.vertices) < 3:
                raise ValueError(f"a Polygon obstacle needs >= 3 vertices, got {obstacle.vertices!r}")
        else:
            raise ValueError(f"obstacles must be Segment or Polygon, got {obstacle!r}")


def start_grid(cfg: ShepherdConfig) -> tuple[int, int, float]:
    """The start area's placement grid: ``(columns, rows, body_clearance)``.

    Each body gets its own cell, so bodies never overlap; cells are at least one body
    diameter (plus 5 %) wide and, when room allows, large enough (4 cells per body) for
    positions to be close to uniform.
    """
    xmin, ymin, xmax, ymax = cfg.start_area
    clearance = 1.05 * max(cfg.sheep.radius, cfg.dog.radius)
    w, h = xmax - xmin, ymax - ymin
    for cell in (math.sqrt(w * h / (4.0 * (cfg.sheep.n_sheep + 1))), 2.0 * clearance):
        cell = max(cell, 2.0 * clearance)
        nx, ny = int(w // cell), int(h // cell)
        if nx * ny >= cfg.sheep.n_sheep + 1:
            break
    return nx, ny, clearance


def gate_obstacles(size: float = 150.0, gate_width: float = 16.0, radius: float = 1.0) -> tuple[Segment, ...]:
    """A fence across the paddock's anti-diagonal with a gate in its middle.

    The fence runs from the top-left corner to the bottom-right corner, so the flock
    (starting top right) must pass the gate to reach the target at the bottom left.
    """
    mid = size / 2.0
    half = gate_width / (2.0 * math.sqrt(2.0))
    return (
        Segment((0.0, size), (mid - half, mid + half), radius),
        Segment((mid + half, mid - half), (size, 0.0), radius),
    )


PRESETS: dict[str, tuple[Obstacle, ...]] = {"open": (), "gate": gate_obstacles()}


def make_config(preset: str = "open", **overrides: Any) -> ShepherdConfig:
    """A config from a preset name (``open``: the paper's empty paddock; ``gate``: a fence
    with a gate) and leaf-field overrides."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
    base = ShepherdConfig(task=TaskParams(obstacles=PRESETS[preset]), preset=preset)
    return base.replace(**overrides) if overrides else base
