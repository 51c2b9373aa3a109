"""Typed configuration of the shepherding world: Strömbom's parameters, bodies, physics, task.

Every number the simulator uses lives here, with Strömbom et al. (2014) values as defaults
(paddock side L = 150). ``ShepherdConfig.replace`` takes any leaf field by name, so
``gymnasium.make("ShepherdPhys-v0", n_sheep=100, contacts=False)`` just works.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from shepherd_phys.geometry import (
    Point,
    polygon_area,
    polygon_distance,
    polygon_orientation,
    segment_distance,
    side_of_line,
)


@dataclass(frozen=True)
class Segment:
    """A static wall segment from ``a`` to ``b``; ``radius`` is its half-thickness."""

    a: Point
    b: Point
    radius: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _point("Segment a", self.a))
        object.__setattr__(self, "b", _point("Segment b", self.b))
        object.__setattr__(self, "radius", check_real("Segment radius", self.radius, lower=0.0, strict=True))

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point (M, 2) to the wall's surface (negative inside it)."""
        return segment_distance(points, self.a, self.b) - self.radius


@dataclass(frozen=True)
class Polygon:
    """A static strictly convex obstacle given by its vertices (counter-clockwise or clockwise).

    A non-convex outline is refused: pymunk would silently replace it by its convex hull.
    """

    vertices: tuple[Point, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.vertices, (tuple, list)):
            raise ValueError(f"Polygon vertices must be a sequence of (x, y) points, got {self.vertices!r}")
        vertices = tuple(_point("Polygon vertex", v) for v in self.vertices)
        if len(vertices) < 3:
            raise ValueError(f"a Polygon obstacle needs >= 3 vertices, got {vertices!r}")
        if polygon_orientation(vertices) == 0 or polygon_area(vertices) <= 0.0:
            raise ValueError(
                f"Polygon vertices must outline a strictly convex polygon in order (no repeated, collinear "
                f"or crossing vertices), got {vertices!r}; split a non-convex obstacle into convex ones"
            )
        object.__setattr__(self, "vertices", vertices)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point (M, 2) to the polygon (0 inside it)."""
        return polygon_distance(points, self.vertices)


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

    def __post_init__(self) -> None:
        _check_fields(self, "sheep")


@dataclass(frozen=True)
class DogParams:
    """The sheepdogs' number, bodies and speed."""

    n_dogs: int = 1
    """D, the number of dogs (bodies N..N+D-1)."""
    speed: float = 1.5
    """delta_s, the dog's maximum distance per step."""
    radius: float = 0.5
    """Body radius."""
    mass: float = 25.0
    """Body mass (kg)."""
    e: float = 0.3
    """Noise weight of the heuristic (Strömbom) shepherd's heading."""

    def __post_init__(self) -> None:
        _check_fields(self, "dog")


@dataclass(frozen=True)
class PhysicsParams:
    """How pymunk integrates one env step."""

    substeps: int = 4
    """Physics substeps per env step. A body may move at most its radius per substep (see
    ``validate``), so faster bodies need more substeps."""
    contacts: bool = True
    """Body-body contacts (sheep-sheep, sheep-dog); walls always collide."""
    friction: float = 0.3
    """Coulomb friction of every shape."""
    elasticity: float = 0.0
    """Restitution of every shape, in [0, 1]: 0 (the default) means animals do not bounce."""
    wall_radius: float = 1.0
    """Half-thickness of the paddock's boundary walls (their inner face is the paddock edge)."""
    iterations: int = 10
    """pymunk solver iterations per substep."""
    kdtree_threshold: int = 64
    """Flocks larger than this use a KD-tree for neighbour search instead of dense distances."""

    def __post_init__(self) -> None:
        _check_fields(self, "physics")


@dataclass(frozen=True)
class TaskParams:
    """Paddock, start area, target and episode length."""

    paddock_size: float = 150.0
    """L, side of the square paddock [0, L]^2."""
    start_area: tuple[float, float, float, float] | None = None
    """(xmin, ymin, xmax, ymax) where sheep and dog start; None: [100, 140]^2 (scaled with the
    paddock side), grown towards the bottom left for large flocks (side max(40, 2.5 sqrt(N + D)))."""
    target: Point = (10.0, 10.0)
    """Where the flock must be taken."""
    success_radius: float = 10.0
    """R_TS: success when the GCM is closer than this to the target."""
    max_steps: int = 1000
    """Episode step limit (truncation)."""
    obstacles: tuple[Obstacle, ...] = ()
    """Extra static walls and obstacles."""

    def __post_init__(self) -> None:
        _check_fields(self, "task")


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
        for name, cls in _GROUPS.items():
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"ShepherdConfig.{name} must be a {cls.__name__}, got {getattr(self, name)!r}")
        if not isinstance(self.preset, str):
            raise ValueError(f"preset must be a string, got {self.preset!r}")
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
        scale = self.task.paddock_size / 150.0
        top = 140.0 * scale
        low = max(0.0, top - max(40.0 * scale, 2.5 * math.sqrt(self.sheep.n_sheep + self.dog.n_dogs)))
        return (low, low, top, top)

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
        """Inverse of :meth:`to_dict`; unknown keys and malformed values raise ``ValueError``."""
        if not isinstance(data, dict):
            raise ValueError(f"a config must be a dict of groups, got {type(data).__name__}")
        unknown = sorted(set(data) - {*_GROUPS, "preset"})
        if unknown:
            raise ValueError(f"unknown config groups {unknown}; known: {sorted(_GROUPS)} and 'preset'")
        parts: dict[str, Any] = {}
        for name, group_cls in _GROUPS.items():
            values = data.get(name, {})
            if not isinstance(values, dict):
                raise ValueError(f"config group {name!r} must be a dict, got {values!r}")
            values = {key: _coerce(key, value) for key, value in values.items()}
            if name == "task" and isinstance(values.get("obstacles"), tuple):
                values["obstacles"] = tuple(_obstacle_from_dict(o) for o in values["obstacles"])
            try:
                parts[name] = group_cls(**values)
            except TypeError as exc:  # unknown field names
                raise ValueError(f"invalid config group {name!r}: {exc}") from exc
        return cls(**parts, preset=data.get("preset", "open"))


def _leaf_owners() -> dict[str, tuple[str, str]]:
    """Override name -> (group, field). Every leaf is reachable as ``group_field``
    (``dog_speed``, ``sheep_radius``); names unique across groups also bare (``n_sheep``)."""
    owners: dict[str, tuple[str, str]] = {}
    bare: dict[str, list[str]] = {}
    for group, cls in _GROUPS.items():
        for f in dataclasses.fields(cls):
            owners[f"{group}_{f.name}"] = (group, f.name)
            bare.setdefault(f.name, []).append(group)
    owners.update({name: (gs[0], name) for name, gs in bare.items() if len(gs) == 1})
    return owners


_GROUPS: dict[str, type] = {"sheep": SheepParams, "dog": DogParams, "physics": PhysicsParams, "task": TaskParams}
_LEAF_OWNER = _leaf_owners()
_FIELD_NAME = {owner: name for name, owner in sorted(_LEAF_OWNER.items(), key=lambda kv: len(kv[0]), reverse=True)}
"""(group, field) -> the shortest override name, used in error messages (``n_sheep``, ``dog_speed``)."""
_TOP_FIELDS = {"preset"}


def _coerce(key: str, value: Any) -> Any:
    """Turn JSON/CLI lists into the tuples the frozen config holds; the types are checked later."""
    if key in ("target", "start_area", "obstacles") and isinstance(value, list):
        return tuple(value)
    return value


def _obstacle_from_dict(data: Any) -> Obstacle:
    """An obstacle from its ``to_dict`` form; ``ValueError`` for anything else."""
    kind = data.get("kind") if isinstance(data, dict) else None
    keys = set(data) - {"kind"} if isinstance(data, dict) else set()
    if kind == "segment" and {"a", "b"} <= keys <= {"a", "b", "radius"}:
        return Segment(_point("Segment a", data["a"]), _point("Segment b", data["b"]), data.get("radius", 1.0))
    if kind == "polygon" and keys == {"vertices"} and isinstance(data["vertices"], (list, tuple)):
        return Polygon(tuple(_point("Polygon vertex", v) for v in data["vertices"]))
    raise ValueError(
        "an obstacle must be {'kind': 'segment', 'a': [x, y], 'b': [x, y], 'radius': r} or "
        f"{{'kind': 'polygon', 'vertices': [[x, y], ...]}}, got {data!r}"
    )


# -- field checks: one place for the types and ranges of every config value ------------------


MAX_INTEGER = 2**53
"""Largest value of an integer field: every integer up to it is exact as a float (and an int64)."""
MAX_PADDOCK_SIZE = 1500.0
"""Largest paddock side, ten times the paper's 150: the start area's grid of body-sized cells
(``start_cells``) then stays within a few million cells."""


def is_int(value: Any) -> bool:
    """Whether ``value`` is an integer (Python's or numpy's), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def _shown(value: Any) -> str:
    """``repr(value)`` for an error message, or what it is if it holds an integer too long to print."""
    if is_int(value) and int(value).bit_length() > 64:
        return f"an integer of about {int(int(value).bit_length() * math.log10(2)) + 1} digits"
    try:
        return repr(value)
    except ValueError:  # an integer past Python's digit limit for str()
        return f"a {type(value).__name__} holding an integer too long to print"


def check_int(name: str, value: Any, lower: int, upper: int = MAX_INTEGER) -> int:
    """``value`` as an int in ``lower..upper``; booleans, floats and integers past ``MAX_INTEGER`` are refused."""
    if not is_int(value) or not lower <= value <= upper:
        high = " (and <= 2**53)" if upper == MAX_INTEGER else f" and <= {upper}"
        raise ValueError(f"{name} must be an integer >= {lower}{high}, got {_shown(value)}")
    return int(value)


def check_real(
    name: str, value: Any, lower: float | None = None, upper: float | None = None, strict: bool = False
) -> float:
    """``value`` as a finite float in the given range; booleans, strings, None and numbers too large
    for a float (an integer of 400 digits) are refused."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    try:
        number = float(value) if ok else math.nan
    except OverflowError:  # an integer (or fraction) beyond a float
        number = math.nan
    ok = ok and math.isfinite(number)
    ok = ok and (lower is None or (number > lower if strict else number >= lower))
    ok = ok and (upper is None or number <= upper)
    if not ok:
        if lower is not None and upper is not None:
            bounds = f" and in {'(' if strict else '['}{lower:g}, {upper:g}]"
        elif lower is not None:
            bounds = f" and {'>' if strict else '>='} {lower:g}"
        else:
            bounds = "" if upper is None else f" and <= {upper:g}"
        raise ValueError(f"{name} must be finite{bounds} (a real number), got {_shown(value)}")
    return number


def check_bool(name: str, value: Any) -> bool:
    """``value`` as a bool: True or False (numpy's too); 1, "yes" and None are refused."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {_shown(value)}")
    return bool(value)


def check_dataclass_fields(
    obj: Any,
    prefix: str,
    ints: Mapping[str, int | tuple[int, int]],
    reals: Mapping[str, tuple[float | None, float | None, bool]] | None = None,
    checked_by_caller: Iterable[str] = (),
    names: Mapping[str, str] | None = None,
) -> None:
    """Check every field of the dataclass ``obj`` and store it back as a plain int, float or bool.

    ``ints`` gives an int field's lower bound, or (lower, upper); an ``int | None`` field may be None.
    ``reals`` gives a float field's (lower, upper, lower is strict); a ``bool`` field must be a bool.
    Why store: a numpy scalar passes the checks but not a checkpoint's JSON, which would fail only
    after training. ``checked_by_caller`` names the fields the caller checks itself; any other field
    is a bug (``TypeError``), so a field added without a check cannot reach a user. Messages name
    the field as ``prefix.field``, or as ``names[field]`` where given.
    """
    skip = set(checked_by_caller)
    for f in dataclasses.fields(obj):
        name, value = (names or {}).get(f.name, f"{prefix}.{f.name}"), getattr(obj, f.name)
        if f.name in skip:
            continue
        if f.name in ints:
            bounds = ints[f.name]
            lower, upper = bounds if isinstance(bounds, tuple) else (bounds, MAX_INTEGER)
            if not (value is None and f.type == "int | None"):
                value = check_int(name, value, lower, upper)
        elif reals and f.name in reals:
            value = check_real(name, value, *reals[f.name])
        elif f.type == "bool":
            value = check_bool(name, value)
        else:
            raise TypeError(f"no check for config field {prefix}.{f.name}")
        object.__setattr__(obj, f.name, value)


def _point(name: str, value: Any) -> Point:
    if not isinstance(value, (tuple, list, np.ndarray)) or len(value) != 2:
        raise ValueError(f"{name} must be an (x, y) pair of numbers, got {_shown(value)}")
    return (check_real(name, value[0]), check_real(name, value[1]))


_RANGES: dict[str, tuple[float | None, float | None, bool]] = {
    # field: (lower, upper, lower is strict)
    "r_s": (0.0, None, True),
    "r_a": (0.0, None, True),
    "rho_a": (0.0, None, False),
    "rho_s": (0.0, None, False),
    "c": (0.0, None, False),
    "h": (0.0, None, False),
    "e": (0.0, None, False),
    "speed": (0.0, None, True),
    "p_graze": (0.0, 1.0, False),
    "radius": (0.0, None, True),
    "mass": (0.0, None, True),
    "friction": (0.0, None, False),
    "elasticity": (0.0, 1.0, False),
    "wall_radius": (0.0, None, True),
    "paddock_size": (0.0, MAX_PADDOCK_SIZE, True),
    "success_radius": (0.0, None, True),
}
_INT_LOWER = {
    "n_sheep": 1,
    "n_dogs": 1,
    "n_neighbours": 1,
    "substeps": 1,
    "iterations": 1,
    "kdtree_threshold": 0,
    "max_steps": 1,
}


_SHAPED = ("target", "start_area", "obstacles")
"""The env config's fields that are not numbers: checked by ``_check_fields`` itself."""


def _check_fields(params: Any, group: str) -> None:
    """Check (and normalise: ints given for floats become floats) every field of a group, each
    named in messages as ``sweep`` and ``--set`` name it."""
    fields = [f.name for f in dataclasses.fields(params)]
    names = {leaf: _FIELD_NAME.get((group, leaf), leaf) for leaf in fields}
    check_dataclass_fields(params, group, _INT_LOWER, _RANGES, checked_by_caller=_SHAPED, names=names)
    for leaf in (f for f in fields if f in _SHAPED):
        name, value = names[leaf], getattr(params, leaf)
        if leaf == "target":
            value = _point(name, value)
        elif leaf == "start_area":
            if value is not None:
                if not isinstance(value, (tuple, list)) or len(value) != 4:
                    raise ValueError(f"start_area must be (xmin, ymin, xmax, ymax) or None, got {_shown(value)}")
                value = tuple(check_real(name, v) for v in value)
        else:
            if not isinstance(value, (tuple, list)) or not all(isinstance(o, (Segment, Polygon)) for o in value):
                raise ValueError(f"obstacles must be a tuple of Segment and Polygon objects, got {_shown(value)}")
            value = tuple(value)
        object.__setattr__(params, leaf, value)


def _inside(name: str, point: Point, size: float) -> None:
    if not all(0.0 <= float(v) <= size for v in point):
        raise ValueError(f"{name} must lie inside the paddock [0, {size:g}]^2, got {tuple(point)!r}")


def validate(cfg: ShepherdConfig) -> None:
    """Refuse a config that cannot work or cannot be simulated honestly, naming the fields.

    Field types and ranges are checked by each group; this checks what involves several:
    the physical limit on motion per substep, the target and the start area.
    """
    s, d, t = cfg.sheep, cfg.dog, cfg.task
    check_substep_motion(cfg)
    ratio = d.mass / s.mass
    if not MASS_RATIO[0] <= ratio <= MASS_RATIO[1]:
        raise ValueError(
            f"dog_mass / sheep_mass = {d.mass:g} / {s.mass:g} = {ratio:.3g} must lie in [{MASS_RATIO[0]:g}, "
            f"{MASS_RATIO[1]:g}]: pymunk's iterative solver cannot stop a much heavier dog from pushing sheep "
            f"through walls, nor resolve contacts of bodies many orders of magnitude apart"
        )
    _inside("target", t.target, t.paddock_size)
    for obstacle in t.obstacles:
        if obstacle.distance(np.array([t.target]))[0] < s.radius:
            raise ValueError(f"target {t.target!r} lies inside or against the obstacle {obstacle!r}")
    area = cfg.start_area
    if not (area[0] < area[2] and area[1] < area[3]):
        raise ValueError(f"start_area must be (xmin, ymin, xmax, ymax) with min < max, got {area!r}")
    _inside("start_area", area[:2], t.paddock_size)
    _inside("start_area", area[2:], t.paddock_size)
    corners, _, _ = start_cells(cfg)
    if len(corners) < s.n_sheep + d.n_dogs:
        which = f"start_area {area!r}" if t.start_area is not None else f"the default start area {area!r}"
        clear = " clear of the obstacles" if t.obstacles else ""
        who = f"n_sheep={s.n_sheep}" if d.n_dogs == 1 else f"n_sheep={s.n_sheep} with n_dogs={d.n_dogs}"
        bodies = "sheep and dog" if d.n_dogs == 1 else "sheep and dogs"
        raise ValueError(
            f"{who} needs {s.n_sheep + d.n_dogs} non-overlapping start places ({bodies}){clear}, "
            f"but {which} has room for {len(corners)}; lower n_sheep or set a larger start_area"
        )


PYMUNK_SLOP = float(np.float32(0.1))
"""pymunk's default allowed overlap between touching shapes (``Space.collision_slop``, a float32 0.1)."""


def contact_slop(cfg: ShepherdConfig) -> float:
    """The overlap pymunk may leave between touching shapes: its default (0.1) for bodies of
    radius 0.5 and more, a fifth of the smallest radius for smaller bodies."""
    smallest = min(cfg.sheep.radius, cfg.dog.radius)
    return PYMUNK_SLOP if smallest >= 0.5 else 0.2 * smallest


MASS_RATIO = (0.01, 4.0)
"""Accepted range of dog_mass / sheep_mass (the default is 25 / 60); checked by the property tests."""


def bounce_gain(cfg: ShepherdConfig, substeps: int | None = None) -> float:
    """How many times the fastest desired speed V a body can reach through bounces within one env
    step of ``substeps`` substeps (default: the config's).

    Along a contact's normal (the direction that drives a body into what it touches): every step
    starts with each body at its desired speed, at most V, and pymunk parts a touching pair at e
    (the elasticity) times the speed they met at. A body of mass m met head-on by one of mass
    M >= m, at speeds u and w, leaves at (1 + e) mu w + q u, where mu = M / (M + m) and
    q = (1 + e) mu - 1; off a static wall it leaves at e u. Heavier bodies are taken to stay at V:
    a bounce changes a heavier body's speed by (1 + e) m / (M + m) of their difference only (in a
    dog of a hundredth of a sheep's mass bounced between two sheep at e = 0.9, the sheep reached
    1.1 V and the dog 6.3 V, against a bound of 15.8 V; tests/test_fences.py). A body at rest
    struck by a faster one leaves at (1 + e) V at most: the floor, 1 + e. If q <= 0 (equal
    masses, or e <= m / M) no bounce takes anybody past that. If q > 0, a light body struck
    again in every substep by heavier ones coming at V (a dog bounced back and forth between two
    sheep closing in) leaves the k-th bounce at u_k = (1 + e) mu V + q u_(k-1), u_0 = V, so after
    S substeps u_S = V (x - (x - 1) q^S), with x = (1 + e) mu / (1 - q) the limit (q < 1).
    Masses are taken at most 1 / MASS_RATIO[0] apart, the most ``validate`` accepts. Without body
    contacts only walls bounce a body: the floor.
    """
    e, steps = cfg.physics.elasticity, cfg.physics.substeps if substeps is None else substeps
    lighter = max(min(cfg.sheep.mass, cfg.dog.mass) / max(cfg.sheep.mass, cfg.dog.mass), MASS_RATIO[0])
    a = (1.0 + e) / (1.0 + lighter)  # (1 + e) mu
    if not cfg.physics.contacts or a <= 1.0:
        return 1.0 + e
    q = a - 1.0
    limit = a / (1.0 - q)
    return max(1.0 + e, limit - (limit - 1.0) * q**steps)


def max_substep_motion(cfg: ShepherdConfig) -> float:
    """The furthest any body can move in one physics substep: its desired speed, at most the
    fastest, sped up by bounces (``bounce_gain``), over the substeps."""
    fastest = max(cfg.sheep.speed, cfg.dog.speed)
    return bounce_gain(cfg) * fastest / cfg.physics.substeps


def check_substep_motion(cfg: ShepherdConfig) -> None:
    """Refuse configs in which a body could sink past its own centre into a wall or a body.

    pymunk detects a contact only once shapes overlap, so a body sinks into a wall by up to
    its motion per substep, plus the contact slop, before it is stopped. Keeping that below
    the smallest body radius keeps a body's centre on its own side of what it meets, whatever
    the wall thickness (a crowd can still press one through a wall or fence: the world puts it
    back, ``World._keep_sides``).
    """
    motion = max_substep_motion(cfg)
    smallest = min(cfg.sheep.radius, cfg.dog.radius)
    allowed = smallest - contact_slop(cfg)
    if motion > allowed:
        fastest = "dog_speed" if cfg.dog.speed >= cfg.sheep.speed else "sheep_speed"
        speed = max(cfg.sheep.speed, cfg.dog.speed)
        # Enough substeps (the gain never passes its limit), then bisected down: bounce_gain(S) / S
        # never grows with S (a concave gain over S substeps). Past 2**53, just the first estimate.
        enough = bounce_gain(cfg, 2**53) * speed / allowed
        needed: float = enough
        if enough < 2**53:
            low, high = 1, math.ceil(enough)
            while low < high:
                mid = (low + high) // 2
                low, high = (low, mid) if bounce_gain(cfg, mid) * speed / mid <= allowed else (mid + 1, high)
            needed = low
        radius = "sheep_radius" if cfg.sheep.radius <= cfg.dog.radius else "dog_radius"
        remedy = f"use substeps >= {needed:.6g} or a lower speed"
        if not needed <= MAX_INTEGER:  # a radius so small that no integer number of substeps is enough
            remedy = f"no number of substeps up to 2**53 is enough; use a larger {radius} or a lower speed"
        raise ValueError(
            f"{fastest}={speed:g} with elasticity={cfg.physics.elasticity:g} and substeps={cfg.physics.substeps} "
            f"moves a body up to {motion:.3g} per physics substep, more than {allowed:.3g} (the smallest body "
            f"radius, {radius}={smallest:g}, less the contact slop {contact_slop(cfg):.3g}), so bodies could pass "
            f"through walls; {remedy}"
        )


def start_cells(cfg: ShepherdConfig) -> tuple[np.ndarray, tuple[float, float], float]:
    """The start area's usable placement cells: ``(corners (M, 2), (cell_w, cell_h), clearance)``.

    The start area is cut into a grid; each body gets its own cell, so bodies never
    overlap. Cells are at least one body diameter (plus 5 %) wide and, when room allows,
    large enough (4 cells per body) for positions to be close to uniform. A cell is usable
    if all of it is clear of every obstacle and on the start side (that of the start
    area's corner farthest from the target) of every segment's line, so no body starts
    inside, against or beyond a fence. Corners are in row-major order.
    """
    xmin, ymin, xmax, ymax = cfg.start_area
    clearance = 1.05 * max(cfg.sheep.radius, cfg.dog.radius)
    w, h = xmax - xmin, ymax - ymin
    n_bodies = cfg.sheep.n_sheep + cfg.dog.n_dogs
    corners, size = np.zeros((0, 2)), (w, h)
    for cell in (math.sqrt(w * h / (4.0 * n_bodies)), 2.0 * clearance):
        cell = max(cell, 2.0 * clearance)
        nx, ny = int(w // cell), int(h // cell)
        if nx * ny == 0:
            continue
        size = (w / nx, h / ny)
        k = np.arange(nx * ny)
        corners = np.stack((xmin + (k % nx) * size[0], ymin + (k // nx) * size[1]), axis=1)
        corners = corners[_usable(cfg, corners, size, clearance)]
        if len(corners) >= n_bodies:
            break
    return corners, size, clearance


def _usable(cfg: ShepherdConfig, corners: np.ndarray, size: tuple[float, float], clearance: float) -> np.ndarray:
    """Which cells are clear of every obstacle and on the start side of every segment."""
    ok = np.ones(len(corners), dtype=bool)
    if not cfg.task.obstacles:
        return ok
    centres = corners + 0.5 * np.asarray(size)
    reach = 0.5 * math.hypot(*size) + clearance  # every point a body in the cell can cover
    target = np.asarray(cfg.task.target)
    xmin, ymin, xmax, ymax = cfg.start_area
    area_corners = np.array(((xmin, ymin), (xmax, ymin), (xmin, ymax), (xmax, ymax)))
    anchor = area_corners[np.argmax(np.linalg.norm(area_corners - target, axis=1))]
    for obstacle in cfg.task.obstacles:
        ok &= obstacle.distance(centres) > reach
        if isinstance(obstacle, Segment):
            anchor_side = np.sign(side_of_line(anchor[None], obstacle.a, obstacle.b)[0])
            if anchor_side != 0:
                ok &= anchor_side * side_of_line(centres, obstacle.a, obstacle.b) > reach
    return ok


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
    if not isinstance(preset, str) or preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
    base = ShepherdConfig(task=TaskParams(obstacles=PRESETS[preset]), preset=preset)
    return base.replace(**overrides) if overrides else base
