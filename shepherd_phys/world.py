"""The pymunk world: a walled paddock with sheep and dogs as dynamic circle bodies.

Bodies are read and written in bulk with ``pymunk.batch``'s C iterators and the space is
stepped by direct chipmunk calls (pymunk's Python wrappers around them cost about as much
as the physics of a 10-sheep paddock). Contacts are counted by pymunk collision callbacks
(``begin``/``separate``, one handler per contact kind) that only increment counters, so
their cost grows with the number of contact changes, not with the number of bodies.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pymunk
import pymunk.batch as batch
from pymunk._chipmunk import ffi, lib
from scipy.spatial import cKDTree

from shepherd_phys.config import Polygon, Segment, ShepherdConfig, contact_slop
from shepherd_phys.geometry import Segments, across_lines, crossings, distance_in_frame, segment_coordinates

SHEEP, DOG, WALL = 1, 2, 3
CONTACT_KINDS: dict[tuple[int, int], str] = {
    (SHEEP, SHEEP): "sheep_sheep",
    (SHEEP, DOG): "sheep_dog",
    (SHEEP, WALL): "sheep_wall",
    (DOG, WALL): "dog_wall",
}
"""The contact kinds of every world; one with several dogs also counts ``DOG_DOG``."""
DOG_DOG: dict[tuple[int, int], str] = {(DOG, DOG): "dog_dog"}
_WALL_CATEGORY, _ANIMAL_CATEGORY = 0b01, 0b10
_SET_BODIES = ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched")
_GET_BODIES = ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched")
_GET_ARBITERS = ffi.addressof(lib, "pmSpaceArbiterIteratorFuncBatched")


SIDE_MARGIN = 1e-9
"""Slack of the per-substep pre-check (``World._keep_sides``) against rounding: a body closer than a
barrier's half-thickness plus this to its line gets the exact check."""


APART_ROUNDS = 2000
"""At most this many rounds of ``_Cores.separate`` per substep. The most measured is 401, in 1000 sheep
pushed onto a fence with 2 solver iterations; 21 at the default 10 (NOTES.md, session 10)."""
SETTLE_ROUNDS = 100
"""At most this many alternations of the barrier check and ``_keep_apart`` per substep; the barrier
check comes last, so no body ends across a barrier."""
APART_MARGIN = 0.01
"""``_Cores.separate`` moves a deep pair's centres to the smaller radius times 1 + this apart, so that
rounding cannot leave them just inside it."""


def batched_data(buffer: batch.Buffer, fields: batch.BodyFields | batch.ArbiterFields) -> Any:
    """The C struct through which pymunk's batch iterators read ``fields`` into ``buffer``."""
    data = ffi.new("pmBatchedData *")
    data.fields = fields.value
    data.floatArray = buffer._float_arr
    data.intArray = buffer._int_arr
    return data


def outside_paddock(positions: np.ndarray, size: float) -> np.ndarray:
    """For position arrays (..., bodies, 2): whether any body centre lies outside [0, size]^2 (shape ...)."""
    return (positions.min(axis=(-2, -1)) < 0.0) | (positions.max(axis=(-2, -1)) > size)


def wall_corners(cfg: ShepherdConfig) -> list[tuple[float, float]]:
    """The corners of the walls' centre lines, counter-clockwise: one wall radius outside the
    paddock, so that the walls' inner faces lie on its edge."""
    size, r = cfg.task.paddock_size, cfg.physics.wall_radius
    lo, hi = -r, size + r
    return [(lo, lo), (hi, lo), (hi, hi), (lo, hi)]


def barriers(cfg: ShepherdConfig) -> tuple[Segments, np.ndarray]:
    """Every straight line piece no body centre may cross, and its half-thickness (K,): the four
    walls, each fence segment and each polygon edge (thickness 0, as pymunk's polygons)."""
    corners = wall_corners(cfg)
    pieces = [(corners[k], corners[(k + 1) % 4], cfg.physics.wall_radius) for k in range(4)]
    for obstacle in cfg.task.obstacles:
        if isinstance(obstacle, Segment):
            pieces.append((obstacle.a, obstacle.b, obstacle.radius))
        else:
            v = obstacle.vertices
            pieces += [(v[k], v[(k + 1) % len(v)], 0.0) for k in range(len(v))]
    a, b, radius = zip(*pieces)
    return Segments.of(a, b), np.array(radius, dtype=np.float64)


class _Barriers:
    """What ``World._keep_sides`` checks after every substep: the barriers' segments, their
    half-thickness (K,), how far from each line a body is put back (K,), each body's position
    after the last substep and the side of each line it is on (+1 or -1, N + D, K).

    A body is put back just outside the barrier's thickness, by the contact slop: as deep in it
    as pymunk leaves a pressed body, which pymunk's contact then pushes out. Putting it back
    touching instead (one body radius further) shoves it into the crowd pressing behind it:
    three times the deep body-body overlaps in a crowd of 1000 against a fence (NOTES.md, session 7).
    """

    def __init__(self, cfg: ShepherdConfig, n_bodies: int) -> None:
        self.segments, self.radius = barriers(cfg)
        self.reach = self.radius + contact_slop(cfg)
        self.before = np.full((n_bodies, 2), np.nan)
        self._normals = np.ascontiguousarray(self.segments.normal.T)  # (2, K)
        self._across = np.zeros((n_bodies, len(self.radius)))
        self._below = np.zeros((n_bodies, len(self.radius)), dtype=bool)
        self.sign, self._threshold = np.ones_like(self._across), np.zeros_like(self._across)

    def start(self, positions: np.ndarray) -> None:
        """Take ``positions`` (N + D, 2) as every body's position before the next substep: the
        last substep's, unless something (``World.place``, the wall check) moved a body since."""
        if positions.tobytes() != self.before.tobytes():
            np.copyto(self.before, positions)
            self.take_sides(positions)

    def take_sides(self, positions: np.ndarray, rows: np.ndarray | slice = slice(None)) -> None:
        """Record the side of each line bodies ``rows`` are on (+1 or -1, N + D, K), and the
        threshold of ``maybe_broken``: across * side < half-thickness + SIDE_MARGIN, with the
        line's offset moved to the right-hand side (one matrix product, one product, one comparison)."""
        sign = np.where(across_lines(positions[rows], self.segments) > 0.0, 1.0, -1.0)
        self.sign[rows], self._threshold[rows] = sign, self.radius + SIDE_MARGIN + self.segments.a_across * sign

    def maybe_broken(self, positions: np.ndarray) -> np.ndarray | None:
        """The bodies that may have crossed a line or entered a thickness, None if none: they lie
        on another side of a line than they did, or closer to one than its half-thickness (plus
        SIDE_MARGIN)."""
        np.dot(positions, self._normals, out=self._across)
        np.multiply(self._across, self.sign, out=self._across)
        if not np.less(self._across, self._threshold, out=self._below).any():
            return None
        return np.flatnonzero(self._below.any(axis=1))

    def broken(self, before: np.ndarray, after: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Which moves before[i] -> after[i] (M, 2) cross which barriers (their centre lines, ends
        included), and which end inside a wall's or fence's thickness: two (M, K) masks."""
        along, across = segment_coordinates(after, self.segments)
        inside = distance_in_frame(along, across, self.segments.length) < self.radius
        return crossings(before, after, self.segments), inside


class _Cores:
    """What ``World._keep_apart`` needs: each body's radius and inverse mass, and a reusable buffer
    for pymunk's contact distances.

    A pair of bodies overlaps deeply when their centres are closer than the smaller radius. pymunk
    looks for contacts only after moving the bodies, so two bodies closing fast meet that deep, and
    its iterative solver lets a squeezed crowd press bodies that deep (NOTES.md, sessions 7 and 10).
    A contact's distance in pymunk is |c_i - c_j| - r_i - r_j, so a deep
    pair's is below -max(r_i, r_j) <= -min over all radii: pymunk's contacts, read in one batch call,
    rule out a deep pair in almost every substep, and only then is every pair looked at.
    """

    def __init__(self, radii: np.ndarray, masses: np.ndarray, walls_id: int) -> None:
        self.radii = radii
        self.inverse_mass = 1.0 / masses
        self.reach = float(radii.max())
        self.suspect = -float(radii.min())
        self._walls = walls_id
        self._buffer = batch.Buffer()  # kept alive: pymunk grows its arrays in the first read, then reuses them
        fields = batch.ArbiterFields.BODY_A_ID | batch.ArbiterFields.BODY_B_ID | batch.ArbiterFields.DISTANCE_1
        self._data = batched_data(self._buffer, fields)
        self._distances, self._ids = self._data.floatArray, self._data.intArray

    def maybe_deep(self, cp_space: Any) -> bool:
        """Whether any of pymunk's contacts between two bodies in ``cp_space`` (its chipmunk space) is
        deep enough that the pair may overlap deeply; contacts with the walls' static body, whose
        shapes are not circles, do not count (one C call, as ``World._read_positions`` reads positions).
        A cached contact no longer touching reads 0."""
        read, ids = self._distances, self._ids
        read.num = ids.num = 0
        lib.cpSpaceEachCachedArbiter(cp_space, _GET_ARBITERS, self._data)
        if read.num == 0:
            return False
        distances = ffi.unpack(read.arr, read.num)
        if min(distances) >= self.suspect:
            return False
        bodies, walls = ffi.unpack(ids.arr, ids.num), self._walls
        return any(
            d < self.suspect and walls not in (bodies[2 * k], bodies[2 * k + 1]) for k, d in enumerate(distances)
        )

    def candidates(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pairs (i, j), i < j, whose centres are within twice the largest radius, in a fixed
        order: every pair that can overlap deeply before some body has moved half a radius."""
        pairs = cKDTree(positions).query_pairs(2.0 * self.reach, output_type="ndarray")
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if len(pairs) else pairs.reshape(0, 2)
        return pairs[:, 0], pairs[:, 1]

    def separate(self, positions: np.ndarray, held: np.ndarray) -> np.ndarray:
        """Move bodies apart until no pair overlaps deeply, in place (N + D, 2); return which moved.

        Each round moves every deep pair's centres along the line between them to the smaller
        radius times 1 + APART_MARGIN apart, shared in inverse proportion to the masses (so the
        pair's centre of mass stays put); a body in several pairs takes the sum of its moves. A body
        just put back on its side of a barrier has that barrier's unit normal, pointing to its side,
        in ``held`` (N + D, 2; zero for the others): it may move along the barrier or away from it,
        never towards it. Velocities are left to pymunk, as its own position correction leaves them.
        Rounds look only at ``candidates``, found again once some body has moved half a radius since
        (a Verlet list); they stop when a round moves nothing (two held bodies pressed head-on).
        """
        start = positions.copy()
        listed, i, j, least = start, np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp), np.empty(0)
        for k in range(APART_ROUNDS):
            if k == 0 or np.einsum("ij,ij->i", positions - listed, positions - listed).max() > 0.25 * self.reach**2:
                listed = positions.copy()
                i, j = self.candidates(positions)
                least = np.minimum(self.radii[i], self.radii[j])
            offset = positions[j] - positions[i]
            gap = np.hypot(offset[:, 0], offset[:, 1])
            deep = gap < least
            if not deep.any():
                break
            a, b, offset, gap = i[deep], j[deep], offset[deep], gap[deep]
            unit = np.where(gap[:, None] > 0.0, offset / np.maximum(gap, 1e-300)[:, None], [1.0, 0.0])
            short = least[deep] * (1.0 + APART_MARGIN) - gap
            inverse_a, inverse_b = self.inverse_mass[a], self.inverse_mass[b]
            move = np.zeros_like(positions)
            np.add.at(move, a, -(inverse_a / (inverse_a + inverse_b) * short)[:, None] * unit)
            np.add.at(move, b, (inverse_b / (inverse_a + inverse_b) * short)[:, None] * unit)
            towards = np.einsum("ij,ij->i", move, held)
            move -= np.minimum(towards, 0.0)[:, None] * held
            if not move.any():
                break
            positions += move
        return (positions != start).any(axis=1)


class World:
    """Sheep bodies ``0..N-1`` and the dogs (rows ``N..N+D-1``) in a paddock with static walls.

    ``step(velocities)`` applies to every body the impulse ``J = m (v_desired - v)``, which
    makes its velocity ``v_desired`` (done as one batch velocity write, not N + D Python
    calls), then advances the space by one env step in ``substeps`` substeps; pymunk
    resolves contacts with walls and between bodies. ``contact_kinds`` are the kinds counted:
    ``CONTACT_KINDS``, plus ``dog_dog`` with several dogs; ``contact_counts`` holds, in that
    order, the pairs of each kind that touched during the last step (a list updated in place).

    ``bind`` lets a caller own the velocity records (``n_records`` rows: one per body
    ``pymunk.batch`` visits, the static body's last) and the position output (the batched
    env binds each paddock to rows of its arrays); ``advance`` is ``step`` without copies,
    writing the positions it reaches to the bound output, and without the after-step wall check.

    The wall and fence check: pymunk's iterative solver can let a crowd pressed against a wall or
    fence push its front bodies through it (NOTES.md, sessions 5 and 7). After each step a body
    whose centre has left the paddock is put back on the wall's inner side (``put_back_inside``).
    In a world with obstacles, after every substep, a body whose centre crossed a wall, fence or
    polygon edge, or entered a wall's or fence's thickness, is put back on the side it came from,
    just outside that thickness (``_keep_sides``). ``put_back`` counts the bodies put back.
    Neither is needed in the default episodes of either preset, so they change none.

    The overlap check: pymunk finds a contact only after the substep that made it, and its solver
    lets a squeezed crowd press bodies into each other. With contacts on, after every substep,
    every pair of bodies whose centres are closer than the smaller radius is pulled apart
    (``_keep_apart``); ``pulled_apart`` counts the bodies moved.
    """

    def __init__(self, cfg: ShepherdConfig) -> None:
        self.cfg = cfg
        n = cfg.sheep.n_sheep
        self.n_bodies = n + cfg.dog.n_dogs
        kinds = CONTACT_KINDS | (DOG_DOG if cfg.dog.n_dogs > 1 else {})
        self.contact_kinds: tuple[str, ...] = tuple(kinds.values())
        self.space = pymunk.Space()
        self.space.iterations = cfg.physics.iterations
        self.space.collision_slop = contact_slop(cfg)
        self._dt = 1.0 / cfg.physics.substeps
        self._add_walls()
        mask = pymunk.ShapeFilter.ALL_MASKS() if cfg.physics.contacts else _WALL_CATEGORY
        animal_filter = pymunk.ShapeFilter(categories=_ANIMAL_CATEGORY, mask=mask)
        self.bodies: list[pymunk.Body] = []
        for i in range(self.n_bodies):
            is_dog = i >= n
            params = cfg.dog if is_dog else cfg.sheep
            body = pymunk.Body(params.mass, float("inf"))  # no rotation: headings are the rule's
            shape = pymunk.Circle(body, params.radius)
            shape.collision_type = DOG if is_dog else SHEEP
            shape.friction = cfg.physics.friction
            shape.elasticity = cfg.physics.elasticity
            shape.filter = animal_filter
            self.space.add(body, shape)
            self.bodies.append(body)
        self._cp_space = self.space._space
        self._substeps = range(cfg.physics.substeps)
        self._setter = batch.Buffer()
        self._set_data = batched_data(self._setter, batch.BodyFields.VELOCITY)
        self._getter = batch.Buffer()  # pymunk grows this one in the first read, then reuses it
        self._get_data = batched_data(self._getter, batch.BodyFields.POSITION)
        self._get_array = self._get_data.floatArray
        self._vel_fields = batch.BodyFields.VELOCITY
        # Velocity records for every body batch visits (the static body's stay zero).
        self.n_records = self._check_batch_order()
        self.bind(np.zeros((self.n_records, 2)), np.zeros((self.n_bodies, 2)))
        self._touching = [0] * len(self.contact_kinds)
        self.contact_counts = [0] * len(self.contact_kinds)
        self.put_back = 0
        self.pulled_apart = 0
        dog = np.arange(self.n_bodies) >= n
        self._radii = np.where(dog, cfg.dog.radius, cfg.sheep.radius)
        self._barriers = _Barriers(cfg, self.n_bodies) if cfg.task.obstacles else None
        self._held = np.zeros((self.n_bodies, 2))  # see _Cores.separate
        masses = np.where(dog, cfg.dog.mass, cfg.sheep.mass)
        self._cores = _Cores(self._radii, masses, self.space.static_body.id) if cfg.physics.contacts else None
        for k, (a, b) in enumerate(kinds):
            begin, separate = self._counters(k)
            self.space.on_collision(a, b, begin=begin, separate=separate)

    def _counters(self, k: int) -> tuple[Callable[..., None], Callable[..., None]]:
        """pymunk's ``begin`` and ``separate`` callbacks for contact kind ``k``."""
        touching, counts = self._touching, self.contact_counts

        def begin(arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
            touching[k] += 1
            counts[k] += 1

        def separate(arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
            touching[k] -= 1

        return begin, separate

    def _add_walls(self) -> None:
        r, corners = self.cfg.physics.wall_radius, wall_corners(self.cfg)
        shapes: list[pymunk.Shape] = [
            pymunk.Segment(self.space.static_body, corners[k], corners[(k + 1) % 4], r) for k in range(4)
        ]
        for obstacle in self.cfg.task.obstacles:
            if isinstance(obstacle, Segment):
                shapes.append(pymunk.Segment(self.space.static_body, obstacle.a, obstacle.b, obstacle.radius))
            elif isinstance(obstacle, Polygon):
                shapes.append(pymunk.Poly(self.space.static_body, obstacle.vertices))
        for shape in shapes:
            shape.collision_type = WALL
            shape.friction = self.cfg.physics.friction
            shape.elasticity = self.cfg.physics.elasticity
            shape.filter = pymunk.ShapeFilter(categories=_WALL_CATEGORY)
        self.space.add(*shapes)

    def _check_batch_order(self) -> int:
        """pymunk.batch visits the dynamic bodies in insertion order, then the static body
        holding the walls; return the number of bodies it visits."""
        buf = batch.Buffer()
        batch.get_space_bodies(self.space, batch.BodyFields.BODY_ID, buf)
        ids = list(memoryview(buf.int_buf()).cast("P"))
        if ids[: self.n_bodies] != [b.id for b in self.bodies]:
            raise RuntimeError("pymunk.batch body order differs from insertion order")
        return len(ids)

    @property
    def contacts(self) -> dict[str, int]:
        """The pairs of each kind that touched during the last step (or, after ``place``, touch)."""
        return dict(zip(self.contact_kinds, self.contact_counts))

    # -- bulk state ---------------------------------------------------------------------------
    def bind(self, velocity_records: np.ndarray, positions_out: np.ndarray) -> None:
        """Read desired velocities from ``velocity_records`` (one row per body batch visits,
        the static body's last) and write positions to ``positions_out`` (N + D, 2) from now
        on; both C-contiguous float64, kept alive here and never resized."""
        self._setter = batch.Buffer()
        self._setter.set_float_buf(velocity_records.reshape(-1))  # exports the array's memory
        self._set_data.floatArray = self._set_array = self._setter._float_arr
        self._velocity_records = velocity_records
        self._positions_out = positions_out
        self._positions_ptr = ffi.from_buffer("double[]", positions_out)
        self._positions_bytes = positions_out.nbytes

    def _read_positions(self) -> np.ndarray:
        """Read every body's position into the bound output (N + D, 2) and return it."""
        read = self._get_array
        read.num = 0
        lib.cpSpaceEachBody(self._cp_space, _GET_BODIES, self._get_data)
        ffi.memmove(self._positions_ptr, read.arr, self._positions_bytes)  # pymunk may move arr when it grows
        return self._positions_out

    def positions(self) -> np.ndarray:
        """All body positions, (N + D, 2), sheep first, then the dogs; a copy."""
        return self._read_positions().copy()

    def velocities(self) -> np.ndarray:
        """All body velocities, (N + D, 2), sheep first, then the dogs."""
        buffer = batch.Buffer()
        batch.get_space_bodies(self.space, self._vel_fields, buffer)
        flat = np.frombuffer(buffer.float_buf(), dtype=np.float64)
        return flat[: 2 * self.n_bodies].reshape(self.n_bodies, 2).copy()

    def place(self, positions: np.ndarray, velocities: np.ndarray | None = None) -> None:
        """Put every body at ``positions`` (N + D, 2) with ``velocities`` (default: at rest).

        Call it on a fresh ``World``: the contact counts start from the pairs touching there.
        """
        if velocities is None:
            velocities = np.zeros_like(positions)
        for body, p, v in zip(self.bodies, positions, velocities):
            body.position = (float(p[0]), float(p[1]))
            body.velocity = (float(v[0]), float(v[1]))
            self.space.reindex_shapes_for_body(body)
        # Settle the contact graph at zero time so stale contacts do not count.
        self.space.step(1e-9)
        self.contact_counts[:] = self._touching

    def advance(self) -> None:
        """Apply the bound velocity records, advance the space by one env step and write every
        body's position to the bound output.

        A contact counts if the pair touched at any substep of this step. With obstacles, every
        substep is followed by the wall and fence check.
        """
        space, step, dt = self._cp_space, lib.cpSpaceStep, self._dt
        self.contact_counts[:] = self._touching
        self._set_array.num = 0  # the setter reads its records from the start
        lib.cpSpaceEachBody(space, _SET_BODIES, self._set_data)
        if self._barriers is None and self._cores is None:
            for _ in self._substeps:
                step(space, dt)
            self._read_positions()
            return
        if self._barriers is not None:
            self._barriers.start(self._read_positions())
        for _ in self._substeps:
            step(space, dt)
            self._after_substep()
        if self._barriers is None:
            self._read_positions()

    def _after_substep(self) -> None:
        """The checks after every substep: deep body-body overlaps (``_keep_apart``), then, with
        obstacles, barriers crossed (``_keep_sides``), in turn until neither moves a body (at most
        SETTLE_ROUNDS times, the barrier check last); a body put back on its side of a barrier is
        pulled apart from others only along or away from it. With obstacles, leaves the positions
        after the substep in the bound output."""
        if self._cores is not None and self._cores.maybe_deep(self._cp_space):
            self._keep_apart()
        if self._barriers is None:
            return
        if self._keep_sides():
            if self._cores is not None:
                for _ in range(SETTLE_ROUNDS):
                    self._keep_apart()
                    if not self._keep_sides():
                        break
            self._held.fill(0.0)
        np.copyto(self._barriers.before, self._positions_out)

    def _keep_apart(self) -> None:
        """Pull apart every pair of bodies whose centres are closer than the smaller radius
        (``_Cores.separate``), a body just put back never towards the barrier it was put back
        from; the bound positions with them. ``pulled_apart`` counts the bodies moved."""
        positions = self._read_positions()
        moved = self._cores.separate(positions, self._held)
        for i in np.flatnonzero(moved):
            body = self.bodies[i]
            body.position = (float(positions[i, 0]), float(positions[i, 1]))
            self.space.reindex_shapes_for_body(body)
        self.pulled_apart += int(moved.sum())

    def _keep_sides(self) -> bool:
        """After a substep: put back every body whose centre crossed a wall, fence or polygon edge
        since the last substep, or lies inside a wall's or fence's thickness; return whether any was.

        A cheap test of every body against every line (closer than the half-thickness, or on the
        other side) picks the bodies to look at; those inside no thickness and on the side of every
        line they were on (a body in the gate's gap, near the fence's line) need nothing more; the
        others get the exact test, crossing by crossing.
        """
        b, now = self._barriers, self._read_positions()
        rows = b.maybe_broken(now)
        if rows is None:
            return False
        along, across = segment_coordinates(now[rows], b.segments)
        inside = distance_in_frame(along, across, b.segments.length) < b.radius
        if not (inside.any() or ((across > 0.0) != (b.sign[rows] > 0.0)).any()):
            return False
        crossed, inside = b.broken(b.before[rows], now[rows])
        back = rows[(crossed | inside).any(axis=1)]
        for i in back:
            self._back_onto_own_side(int(i))
        b.take_sides(now, rows)
        return len(back) > 0

    def _back_onto_own_side(self, i: int) -> None:
        """Move body ``i`` from where the substep took it back onto the side of each barrier it came
        from, just outside the barrier's thickness, its velocity across the barrier removed; one
        barrier at a time (a body in a corner may have crossed two). If that does not end clear of
        every barrier, the body goes back to where the substep found it, at rest."""
        b, body = self._barriers, self.bodies[i]
        seg, start = b.segments, b.before[i : i + 1]
        p, v = self._positions_out[i : i + 1].copy(), np.array(body.velocity)
        came_from = np.where(across_lines(start, seg)[0] > 0.0, 1.0, -1.0)
        for _ in range(len(b.radius)):
            crossed, inside = (mask[0] for mask in b.broken(start, p))
            if not (crossed | inside).any():
                break
            k = int(np.argmax(crossed)) if crossed.any() else int(np.argmax(inside))
            along = float(segment_coordinates(p, seg)[0][0, k])
            nearest = seg.a[k] + np.clip(along, 0.0, seg.length[k]) * seg.direction[k]
            offset = p[0] - nearest
            gap = float(np.hypot(*offset))
            # Crossed (or on the line): back to the side it came from; only inside: straight out.
            away = came_from[k] * seg.normal[k] if crossed[k] or gap == 0.0 else offset / gap
            p[0] = nearest + b.reach[k] * away
            self._held[i] = away
            v -= (v @ away) * away
        else:
            if any(mask.any() for mask in b.broken(start, p)):
                p[0], v = start[0], np.zeros(2)
        body.position, body.velocity = (float(p[0, 0]), float(p[0, 1])), (float(v[0]), float(v[1]))
        self.space.reindex_shapes_for_body(body)
        self._positions_out[i] = p[0]
        self.put_back += 1

    def put_back_inside(self) -> None:
        """Put every body whose centre left the paddock back inside, at least one radius from each
        wall (its velocity across a wall it was moved off set to 0), and the bound positions with it;
        then pull apart the deep overlaps that may make, never towards the walls; in turn until no
        body is outside (at most SETTLE_ROUNDS times, the put-back last)."""
        size, pos = self.cfg.task.paddock_size, self._positions_out
        for settle in range(SETTLE_ROUNDS + 1):
            outside = outside_paddock(pos[:, None], size)  # each body as a paddock of one
            if not outside.any():
                break
            for i in np.flatnonzero(outside):
                body, r = self.bodies[i], self._radii[i]
                x, y = (float(v) for v in np.clip(pos[i], r, size - r))
                vx, vy = body.velocity
                body.velocity = (vx if r <= pos[i, 0] <= size - r else 0.0, vy if r <= pos[i, 1] <= size - r else 0.0)
                body.position = (x, y)
                self.space.reindex_shapes_for_body(body)
                inward = np.sign((x, y) - pos[i])
                self._held[i] = inward / np.hypot(*inward)
                pos[i] = (x, y)
                self.put_back += 1
            if self._cores is None or settle == SETTLE_ROUNDS:
                break
            self._keep_apart()
        self._held.fill(0.0)

    def step(self, velocities: np.ndarray) -> dict[str, int]:
        """Advance one env step with desired velocities (N + D, 2), with the wall check; return
        this step's contacts."""
        self._velocity_records[: self.n_bodies] = velocities
        self.advance()
        if outside_paddock(self._positions_out, self.cfg.task.paddock_size):
            self.put_back_inside()
        return self.contacts
