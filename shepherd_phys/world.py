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

from shepherd_phys.config import Polygon, Segment, ShepherdConfig, contact_slop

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


def outside_paddock(positions: np.ndarray, size: float) -> np.ndarray:
    """For position arrays (..., bodies, 2): whether any body centre lies outside [0, size]^2 (shape ...)."""
    return (positions.min(axis=(-2, -1)) < 0.0) | (positions.max(axis=(-2, -1)) > size)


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
    writing the positions it reaches to the bound output, and without the wall check.

    The wall check: pymunk's iterative solver can let a crowd pressed against a wall push its
    front body through it (a few accepted configs in a thousand, with large heavy bodies; NOTES.md,
    session 5). After each step a body whose centre has left the paddock is put back on the
    wall's inner side (``put_back_inside``); ``put_back`` counts them. Never needed with the
    defaults, so it changes no default episode.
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
        self._set_data = self._batched_data(self._setter, batch.BodyFields.VELOCITY)
        self._getter = batch.Buffer()  # pymunk grows this one in the first read, then reuses it
        self._get_data = self._batched_data(self._getter, batch.BodyFields.POSITION)
        self._get_array = self._get_data.floatArray
        self._vel_fields = batch.BodyFields.VELOCITY
        # Velocity records for every body batch visits (the static body's stay zero).
        self.n_records = self._check_batch_order()
        self.bind(np.zeros((self.n_records, 2)), np.zeros((self.n_bodies, 2)))
        self._touching = [0] * len(self.contact_kinds)
        self.contact_counts = [0] * len(self.contact_kinds)
        self.put_back = 0
        self._radii = np.array([cfg.dog.radius if i >= n else cfg.sheep.radius for i in range(self.n_bodies)])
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

    @staticmethod
    def _batched_data(buffer: batch.Buffer, fields: batch.BodyFields) -> Any:
        data = ffi.new("pmBatchedData *")
        data.fields = fields.value
        data.floatArray = buffer._float_arr
        data.intArray = buffer._int_arr
        return data

    def _add_walls(self) -> None:
        size, r = self.cfg.task.paddock_size, self.cfg.physics.wall_radius
        lo, hi = -r, size + r  # centre lines one radius outside: inner faces on the paddock edge
        corners = [(lo, lo), (hi, lo), (hi, hi), (lo, hi)]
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

        A contact counts if the pair touched at any substep of this step.
        """
        space, step, dt = self._cp_space, lib.cpSpaceStep, self._dt
        self.contact_counts[:] = self._touching
        self._set_array.num = 0  # the setter reads its records from the start
        lib.cpSpaceEachBody(space, _SET_BODIES, self._set_data)
        for _ in self._substeps:
            step(space, dt)
        self._read_positions()

    def put_back_inside(self) -> None:
        """Put every body whose centre left the paddock back inside, at least one radius from each
        wall (its velocity across a wall it was moved off set to 0), and the bound positions with it."""
        size, pos = self.cfg.task.paddock_size, self._positions_out
        for i in np.flatnonzero(outside_paddock(pos[:, None], size)):  # each body as a paddock of one
            body, r = self.bodies[i], self._radii[i]
            x, y = (float(v) for v in np.clip(pos[i], r, size - r))
            vx, vy = body.velocity
            body.velocity = (vx if r <= pos[i, 0] <= size - r else 0.0, vy if r <= pos[i, 1] <= size - r else 0.0)
            body.position = (x, y)
            self.space.reindex_shapes_for_body(body)
            pos[i] = (x, y)
            self.put_back += 1

    def step(self, velocities: np.ndarray) -> dict[str, int]:
        """Advance one env step with desired velocities (N + D, 2), with the wall check; return
        this step's contacts."""
        self._velocity_records[: self.n_bodies] = velocities
        self.advance()
        if outside_paddock(self._positions_out, self.cfg.task.paddock_size):
            self.put_back_inside()
        return self.contacts
