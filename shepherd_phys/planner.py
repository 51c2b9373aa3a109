"""A privileged dog that plans its path around the flock, then drives it to the target.

Geometry on complex positions (see ``shepherd_phys.strombom``): ``u`` is the unit vector
from the sheep's global centre of mass (GCM) to the target, and the dog's bearing is its
angle from the point straight behind the flock (``-u``). In a paddock with obstacles
(:class:`Fences`) the sheep whose straight way to the target is blocked are driven to a
waypoint in front of a gap, then through it, and the dog itself goes round by the gaps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from shepherd_phys.config import Obstacle, Polygon, Segment, ShepherdConfig
from shepherd_phys.policies import require_one_dog
from shepherd_phys.strombom import as_complex

if TYPE_CHECKING:
    from shepherd_phys.env import ShepherdEnv


def drive_direction(gcm: complex, target: complex) -> complex:
    """``u``: the unit vector from the GCM to the target (any unit vector if they coincide)."""
    to_target = target - gcm
    return to_target / abs(to_target) if abs(to_target) > 0.0 else 1.0 + 0j


def flank_point(z: np.ndarray, gcm: complex, dog: complex, behind: complex, clearance: float, turn: float) -> complex:
    """The next point on the dog's way round the flock to ``gcm + behind`` (dog not at the GCM).

    The dog's bearing about the GCM is turned by at most ``turn`` towards ``behind`` (the
    shorter way round), at ``clearance`` beyond the flock's extent along that bearing.
    """
    bearing = (dog - gcm) / abs(dog - gcm)
    angle = float(np.angle(bearing * np.conj(behind)))
    way = bearing * complex(math.cos(turn), -math.copysign(math.sin(turn), angle)) if abs(angle) > turn else behind
    extent = max(float(((z - gcm) * np.conj(way)).real.max()), 0.0)
    return gcm + (clearance + extent) * way


def drive_point(z: np.ndarray, gcm: complex, u: complex, distance: float, margin: float) -> complex:
    """``distance`` behind the GCM on the target line, and at least ``margin`` behind its rearmost sheep."""
    rear = -float(((z - gcm) * np.conj(u)).real.min())
    return gcm - max(distance, rear + margin) * u


# -- obstacles: gaps and the waypoints through them -----------------------------------------


def _nearest(p: complex | np.ndarray, a: complex | np.ndarray, b: complex | np.ndarray) -> complex | np.ndarray:
    """The point of segment a-b nearest to p (complex, broadcast)."""
    ab = b - a
    length2 = (ab * np.conj(ab)).real
    t = np.clip(((p - a) * np.conj(ab)).real / np.where(length2 > 0.0, length2, 1.0), 0.0, 1.0)
    return a + t * ab


def segment_gap(p: complex | np.ndarray, q: complex | np.ndarray, a: complex, b: complex) -> np.ndarray:
    """Distance between the segments p-q (complex, broadcast) and a-b; 0 where they cross."""

    def cross(v: complex | np.ndarray, w: complex | np.ndarray) -> np.ndarray:
        return (np.conj(v) * w).imag

    ends = np.minimum(
        np.minimum(np.abs(p - _nearest(p, a, b)), np.abs(q - _nearest(q, a, b))),
        np.minimum(np.abs(a - _nearest(a, p, q)), np.abs(b - _nearest(b, p, q))),
    )
    crossing = (np.sign(cross(b - a, p - a)) * np.sign(cross(b - a, q - a)) < 0) & (
        np.sign(cross(q - p, a - p)) * np.sign(cross(q - p, b - p)) < 0
    )
    return np.where(crossing, 0.0, ends)


def _cores(obstacle: Obstacle) -> list[tuple[complex, complex, float]]:
    """An obstacle as core segments ``(a, b, radius)``: a wall's axis, or a polygon's edges."""
    if isinstance(obstacle, Segment):
        return [(complex(*obstacle.a), complex(*obstacle.b), obstacle.radius)]
    v = [complex(*p) for p in obstacle.vertices]
    return [(a, b, 0.0) for a, b in zip(v, v[1:] + v[:1])]


def blocks(obstacle: Obstacle, p: complex | np.ndarray, q: complex | np.ndarray) -> np.ndarray:
    """Whether the straight way p-q (complex, broadcast) enters the obstacle."""
    hit = np.zeros(np.broadcast(p, q).shape, dtype=bool)
    for a, b, radius in _cores(obstacle):
        hit |= segment_gap(p, q, a, b) <= radius
    if isinstance(obstacle, Polygon):  # a way wholly inside crosses no edge
        start = np.broadcast_to(p, hit.shape)
        hit |= obstacle.distance(np.stack((start.real.ravel(), start.imag.ravel()), axis=1)).reshape(hit.shape) == 0.0
    return hit


@dataclass(frozen=True)
class Gap:
    """An opening between an obstacle and another obstacle or a paddock wall."""

    centre: complex
    across: complex
    """Unit vector along the opening, from one side to the other."""
    width: float
    """Its clear width."""

    @property
    def normal(self) -> complex:
        """Unit vector through the opening (``across`` turned by +90 degrees)."""
        return 1j * self.across


def _opening(first: list[tuple[complex, complex, float]], second: list[tuple[complex, complex, float]]) -> Gap:
    """The opening between two bodies given as core segments, at their closest points (its
    width is <= 0 where they touch or cross)."""
    pairs = [
        (float(segment_gap(a1, b1, a2, b2)) - r1 - r2, a1, b1, r1, a2, b2, r2)
        for a1, b1, r1 in first
        for a2, b2, r2 in second
    ]
    width, a1, b1, r1, a2, b2, r2 = min(pairs, key=lambda pair: pair[0])
    if width <= 0.0:
        return Gap(0j, 1.0 + 0j, width)
    ends = [(p, complex(_nearest(p, a2, b2))) for p in (a1, b1)] + [(complex(_nearest(p, a1, b1)), p) for p in (a2, b2)]
    near, far = min(ends, key=lambda end: abs(end[1] - end[0]))
    across = (far - near) / abs(far - near)
    return Gap((near + r1 * across + far - r2 * across) / 2.0, across, width)


def find_gaps(config: ShepherdConfig, depths: tuple[float, ...]) -> tuple[Gap, ...]:
    """The openings between each obstacle and every other obstacle or paddock wall.

    Each pair's opening lies at the two bodies' closest points. It is kept if it is wider
    than a body (the larger of a sheep's and a dog's diameter), no third obstacle crosses
    it, and the points ``depths`` in front of and behind it on its normal lie in the
    paddock, clear of every obstacle.
    """
    obstacles = config.task.obstacles
    size = config.task.paddock_size
    corners = (0j, complex(size, 0.0), complex(size, size), complex(0.0, size))
    bodies = [_cores(o) for o in obstacles] + [[(corners[k], corners[(k + 1) % 4], 0.0)] for k in range(4)]
    min_width = 2.0 * max(config.sheep.radius, config.dog.radius)
    gaps = []
    for i in range(len(obstacles)):
        for j in range(i + 1, len(bodies)):
            gap = _opening(bodies[i], bodies[j])
            if gap.width <= min_width:
                continue
            half = 0.5 * gap.width * gap.across
            doors = np.array([gap.centre + s * d * gap.normal for d in depths for s in (1.0, -1.0)])
            in_paddock = ((doors.real >= 0.0) & (doors.real <= size) & (doors.imag >= 0.0) & (doors.imag <= size)).all()
            crossed = any(
                blocks(o, gap.centre - half, gap.centre + half) for k, o in enumerate(obstacles) if k not in (i, j)
            )
            xy = np.stack((doors.real, doors.imag), axis=1)
            if in_paddock and not crossed and all((o.distance(xy) > 0.0).all() for o in obstacles):
                gaps.append(gap)
    return tuple(gaps)


class Fences:
    """The gaps of a paddock with obstacles, and the waypoints that take sheep or a dog through them.

    A way is clear when its straight segment enters no obstacle. A gap crossed from one side
    has a door on each side on its normal through its centre: the entry ``ahead`` in front of
    it and the exit ``beyond`` it. A body in front of the gap (on the entry side, within
    ``funnel`` gap widths of the normal) heads for the exit, else for the normal in front of
    the gap: to the entry, or level with itself if it is nearer the gap's line than that, so
    that it is brought in front of the gap along the fence rather than into it. The length
    of the way to the target from each entry (through that gap, then by clear legs from
    door to door) is found once per target (Bellman-Ford over the doors).
    """

    def __init__(self, config: ShepherdConfig, ahead: float, beyond: float, funnel: float) -> None:
        self.obstacles = config.task.obstacles
        self.ahead = ahead
        self.beyond = beyond
        self.funnel = funnel
        self.gaps = find_gaps(config, (ahead, beyond))
        sides = np.array([1.0, -1.0])  # door 2k + 0 crosses gap k along its normal, 2k + 1 against it
        centre = np.array([g.centre for g in self.gaps])[:, None]
        normal = np.array([g.normal for g in self.gaps])[:, None]
        self.entries = (centre + ahead * sides * normal).ravel()
        self.exits = (centre - beyond * sides * normal).ravel()
        self._to_go: dict[complex, np.ndarray] = {}

    def clear(self, p: complex | np.ndarray, q: complex | np.ndarray) -> np.ndarray:
        """Whether the straight ways p-q (complex, broadcast) enter no obstacle."""
        hit = np.zeros(np.broadcast(p, q).shape, dtype=bool)
        for obstacle in self.obstacles:
            hit |= blocks(obstacle, p, q)
        return ~hit

    def to_go(self, target: complex) -> np.ndarray:
        """The length of the way from each door's entry through its gap to ``target`` (inf: none)."""
        if target not in self._to_go:
            hop = np.abs(self.exits[:, None] - self.entries[None, :])
            hop[~self.clear(self.exits[:, None], self.entries[None, :])] = np.inf
            last = np.where(self.clear(self.exits, target), np.abs(self.exits - target), np.inf)
            length = np.full(len(self.entries), np.inf)
            for _ in range(len(self.entries) + 1):
                step = self.ahead + self.beyond + np.minimum(last, (hop + length[None, :]).min(axis=1, initial=np.inf))
                if np.array_equal(step, length):
                    break
                length = step
            self._to_go[target] = length
        return self._to_go[target]

    def doors(self, points: np.ndarray, target: complex) -> tuple[np.ndarray, np.ndarray]:
        """For each point (M,): the door with the shortest way to ``target`` whose first leg (to
        its entry) is clear, and that way's length (inf: no door)."""
        total = np.abs(points[:, None] - self.entries[None, :]) + self.to_go(target)[None, :]
        total[~self.clear(points[:, None], self.entries[None, :])] = np.inf
        door = total.argmin(axis=1)
        return door, total[np.arange(len(points)), door]

    def waypoint(self, point: complex, door: int) -> complex:
        """Where a body at ``point`` heads for to pass by ``door`` (see the class docstring)."""
        gap, side = self.gaps[door // 2], 1.0 - 2.0 * (door % 2)
        offset = point - gap.centre
        height = side * (offset * np.conj(gap.normal)).real
        if height > 0.0 and abs((offset * np.conj(gap.across)).real) <= self.funnel * gap.width:
            return gap.centre - side * self.beyond * gap.normal
        return gap.centre + side * min(max(height, 0.0), self.ahead) * gap.normal

    def leg(self, z: np.ndarray, target: complex) -> tuple[np.ndarray, complex]:
        """The sheep to drive now (of complex positions ``z`` (N,)) and the point to drive them to.

        While every sheep's straight way to the target is clear: all of them, to the target.
        Else the blocked sheep with the longest way to go picks the door; the sheep to drive are
        the blocked ones and those not yet through that gap (but, while that sheep is outside the
        gap's funnel, only those on its side of the normal or within the funnel: the flock
        split on both sides of the gap is brought in one part at a time), to the waypoint
        (:meth:`waypoint`) of their centre.
        """
        blocked = np.flatnonzero(~self.clear(z, target))
        if len(blocked) == 0 or not self.gaps:
            return z, target
        doors, lengths = self.doors(z[blocked], target)
        if not np.isfinite(lengths).any():
            return z, target
        last = int(np.argmax(np.where(np.isfinite(lengths), lengths, -1.0)))
        door = int(doors[last])
        gap, side = self.gaps[door // 2], 1.0 - 2.0 * (door % 2)
        offset = z - gap.centre
        herd = side * (offset * np.conj(gap.normal)).real > 0.0
        herd[blocked] = True
        lateral = (offset * np.conj(gap.across)).real
        funnel = self.funnel * gap.width
        if abs(lateral[blocked[last]]) > funnel:
            herd &= (np.sign(lateral) == np.sign(lateral[blocked[last]])) | (np.abs(lateral) <= funnel)
        return z[herd], self.waypoint(complex(z[herd].mean()), door)

    def reach(self, start: complex, goal: complex) -> complex:
        """Where a dog at ``start`` heads for on its way to ``goal``: ``goal`` when the straight way
        is clear, else the waypoint of the door with the shortest clear way (to its entry, from
        its exit to the goal); ``goal`` if there is none."""
        if not self.gaps or self.clear(start, goal):
            return goal
        length = np.abs(start - self.entries) + np.abs(self.exits - goal)
        length[~(self.clear(start, self.entries) & self.clear(self.exits, goal))] = np.inf
        door = int(length.argmin())
        return self.waypoint(start, door) if np.isfinite(length[door]) else goal


class OutrunShepherd:
    """What the planner dog and the team share: the outrun and drive geometry, and the move.

    ``distance`` and ``margin`` place the drive point (:func:`drive_point`); while a dog is
    more than ``flank_angle`` off its point's bearing about the GCM it runs round the flock,
    ``clearance`` outside it, turning by at most ``turn`` a step (:func:`flank_point`). With
    obstacles, ``ahead``, ``beyond`` and ``funnel`` place the waypoints through the gaps
    (:class:`Fences`). Deterministic: ``reset`` draws nothing.
    """

    def __init__(
        self,
        config: ShepherdConfig,
        distance: float = 20.0,
        margin: float = 5.0,
        clearance: float = 3.0,
        flank_angle: float = math.pi / 3,
        turn: float = math.pi / 4,
        ahead: float = 15.0,
        beyond: float = 8.0,
        funnel: float = 0.5,
    ) -> None:
        self.config = config
        self.distance = distance
        self.margin = margin
        self.clearance = clearance
        self.flank_angle = flank_angle
        self.turn = turn
        self.fences = Fences(config, ahead, beyond, funnel) if config.task.obstacles else None

    def reset(self, seed: int | None = None) -> None:
        """Deterministic: nothing to reseed."""

    def goal(self, z: np.ndarray, dog: complex, target: complex) -> complex:
        """The point a lone dog heads for, from sheep positions ``z`` (N,) complex: round the flock
        to straight behind it, then the drive point. With obstacles, the flock is the sheep to
        drive now and the target their waypoint (:meth:`Fences.leg`), and the dog goes by the
        gaps to that point (:meth:`Fences.reach`)."""
        if self.fences is None:
            return self.drive_goal(z, dog, target)
        herd, waypoint = self.fences.leg(z, target)
        return self.fences.reach(dog, self.drive_goal(herd, dog, waypoint))

    def drive_goal(self, z: np.ndarray, dog: complex, target: complex) -> complex:
        """Round the flock ``z`` to straight behind it from ``target``, then the drive point."""
        gcm = complex(z.mean())
        u = drive_direction(gcm, target)
        flank = self.flank_goal(z, gcm, dog, -u)
        return drive_point(z, gcm, u, self.distance, self.margin) if flank is None else flank

    def flank_goal(self, z: np.ndarray, gcm: complex, dog: complex, behind: complex) -> complex | None:
        """Where a dog runs round the flock while its bearing about the GCM is more than
        ``flank_angle`` from the unit direction ``behind``; None once it is within (a dog at the
        GCM counts as on bearing)."""
        off = float(np.angle((dog - gcm) * np.conj(behind))) if dog != gcm else 0.0
        if abs(off) > self.flank_angle:
            return flank_point(z, gcm, dog, behind, self.clearance, self.turn)
        return None

    def velocity(self, goal: complex | np.ndarray, dog: complex | np.ndarray) -> complex | np.ndarray:
        """The action towards ``goal`` as a complex fraction of top speed: straight for it at up to
        top speed, slowing in proportion within one step of it."""
        step = (goal - dog) / self.config.dog.speed
        return step / np.maximum(np.abs(step), 1.0)


class PlannerShepherd(OutrunShepherd):
    """A privileged dog (reads the whole flock): flank round the flock, then drive it.

    While the dog's bearing is more than ``flank_angle`` from straight behind the flock, it
    runs round the flock the shorter way, ``clearance`` outside it (a sheepdog's outrun);
    then it holds the drive point ``distance`` behind the GCM on the line from the target,
    at least ``margin`` behind the rearmost sheep, so every sheep flees towards the target.
    It moves straight for its goal point at up to top speed, slowing in proportion near it
    (matching the flock's pace); it never stalls and collects no straggler, since cohesion
    with all others brings stragglers back. Driving from behind the GCM along the target
    line is Strömbom et al. (2014)'s driving position, here held further back and reached
    round the flock instead of through it.

    With obstacles (:class:`Fences`), while some sheep's straight way to the target runs
    through an obstacle, those sheep (and the others not yet through the gap they need) are
    driven the same way to a waypoint instead of the target: first onto the gap's normal in
    front of it, then through it; the dog's own way to its point goes through a gap when
    the straight one is blocked. This sub-goal rule (the gap's doors, the funnel, the
    choice of the sheep to drive) is this project's own design, not a published method; its
    parameters were set on validation seeds 3000-3199 of the gate preset
    (``benchmarks/bench_gate_planner.py``). Deterministic: ``reset`` draws nothing.
    """

    name = "planner"

    def __init__(self, config: ShepherdConfig, **geometry: float) -> None:
        require_one_dog(config, self.name)
        super().__init__(config, **geometry)

    def act(self, obs: np.ndarray, env: ShepherdEnv) -> np.ndarray:
        dog = complex(*env.dog_position)
        step = self.velocity(self.goal(as_complex(env.sheep_positions), dog, complex(*env.target)), dog)
        return np.array((step.real, step.imag), dtype=np.float32)
