"""Plane geometry of the paddock's walls and obstacles, vectorised over points and segments.

Used by config validation (convex polygons, a target clear of obstacles), by the start-area
placement (cells clear of every obstacle, on the start side of every fence), by the world's
fence check (no body centre crosses a wall, fence or polygon edge) and by the tests' invariants.
Points are (M, 2) float arrays. Every distance and side comes from one formula,
:func:`segment_coordinates`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Point = tuple[float, float]


@dataclass(frozen=True)
class Segments:
    """K segments a[k]-b[k] as frames: origin a and unit direction and left normal (K, 2), length
    (K,), and the origin's coordinates in its own frame (K,), so that a point's coordinates are two
    matrix products."""

    a: np.ndarray
    direction: np.ndarray
    normal: np.ndarray
    length: np.ndarray
    a_along: np.ndarray
    a_across: np.ndarray

    @classmethod
    def of(cls, a: np.ndarray | Sequence[Point], b: np.ndarray | Sequence[Point]) -> Segments:
        """Segments from endpoint arrays (K, 2); a zero-length one gets the x axis as its direction."""
        a_ = np.asarray(a, dtype=np.float64).reshape(-1, 2)
        b_ = np.asarray(b, dtype=np.float64).reshape(-1, 2)
        ab = b_ - a_
        length = np.hypot(ab[:, 0], ab[:, 1])
        direction = np.where(length[:, None] > 0.0, ab / np.where(length > 0.0, length, 1.0)[:, None], (1.0, 0.0))
        normal = np.stack((-direction[:, 1], direction[:, 0]), axis=1)
        along, across = (np.einsum("kd,kd->k", a_, m) for m in (direction, normal))
        return cls(a_, direction, normal, length, along, across)


def across_lines(points: np.ndarray, segments: Segments) -> np.ndarray:
    """Signed distance of each point (M, 2) from each segment's line (M, K) (> 0: left of a->b)."""
    return np.asarray(points, dtype=np.float64).reshape(-1, 2) @ segments.normal.T - segments.a_across


def segment_coordinates(points: np.ndarray, segments: Segments) -> tuple[np.ndarray, np.ndarray]:
    """Each point's coordinates in each segment's frame: ``along`` (M, K), from a towards b, and
    ``across`` (M, K), the signed distance from the segment's line (> 0: left of a->b)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return p @ segments.direction.T - segments.a_along, across_lines(p, segments)


def distance_in_frame(along: np.ndarray, across: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Distance to a segment from a point's coordinates in its frame (any shapes that broadcast)."""
    return np.hypot(across, along - np.clip(along, 0.0, length))


def segment_distance(points: np.ndarray, a: Point, b: Point) -> np.ndarray:
    """Distance from each point (M, 2) to the segment a-b (a point when a == b)."""
    segment = Segments.of([a], [b])
    along, across = segment_coordinates(points, segment)
    return distance_in_frame(along, across, segment.length)[:, 0]


def side_of_line(points: np.ndarray, a: Point, b: Point) -> np.ndarray:
    """Signed distance of each point from the infinite line through a and b (> 0: left of a->b);
    +inf for every point when a == b."""
    segment = Segments.of([a], [b])
    if segment.length[0] == 0.0:
        return np.full(len(np.asarray(points).reshape(-1, 2)), np.inf)
    return segment_coordinates(points, segment)[1][:, 0]


def crossings(before: np.ndarray, after: np.ndarray, segments: Segments) -> np.ndarray:
    """Which moves before[i] -> after[i] (M, 2) cross which segments (M, K): the move starts strictly
    on one side of the segment's line (``across > 0``) and ends on the other (``<= 0``), or the
    reverse, through a point of the segment itself (ends included)."""
    s0, h0 = segment_coordinates(before, segments)
    s1, h1 = segment_coordinates(after, segments)
    flip = (h0 > 0.0) != (h1 > 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):  # h0 == h1 only where there is no flip
        at = s0 + (s1 - s0) * (h0 / (h0 - h1))
    return flip & (at >= 0.0) & (at <= segments.length)


def polygon_orientation(vertices: Sequence[Point]) -> int:
    """+1 for a strictly convex counter-clockwise polygon, -1 clockwise, 0 if not strictly convex.

    Strictly convex: every turn has the same sign, none is zero (no repeated or collinear
    vertices), and the boundary winds around once (no star shapes).
    """
    v = np.asarray(vertices, dtype=np.float64)
    edges = np.roll(v, -1, axis=0) - v
    turns = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    if len(v) < 3 or not (np.all(turns > 0) or np.all(turns < 0)):
        return 0
    angles = np.arctan2(edges[:, 1], edges[:, 0])
    winding = np.sum(np.angle(np.exp(1j * (np.roll(angles, -1) - angles))))
    if abs(abs(winding) - 2.0 * np.pi) > 1e-6:
        return 0
    return 1 if turns[0] > 0 else -1


def polygon_edges(vertices: Sequence[Point]) -> Segments:
    """A polygon's edges, each vertex to the next, the last back to the first."""
    v = np.asarray(vertices, dtype=np.float64)
    return Segments.of(v, np.roll(v, -1, axis=0))


def polygon_distance(points: np.ndarray, vertices: Sequence[Point]) -> np.ndarray:
    """Distance from each point to a convex polygon; 0 for points inside it."""
    edges = polygon_edges(vertices)
    along, across = segment_coordinates(points, edges)
    inside = np.all(polygon_orientation(vertices) * across >= 0.0, axis=1)
    return np.where(inside, 0.0, distance_in_frame(along, across, edges.length).min(axis=1))


def polygon_area(vertices: Sequence[Point]) -> float:
    """Unsigned area (shoelace formula)."""
    v = np.asarray(vertices, dtype=np.float64)
    x, y = v[:, 0], v[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))
