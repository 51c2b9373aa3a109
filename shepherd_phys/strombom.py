"""Strömbom et al. (2014) rules, in vectorised numpy: the sheep's headings and the heuristic dog.

These functions know nothing of physics: they turn positions into desired headings. The
env turns headings into velocities applied as impulses to pymunk bodies; the pure update
``positions + speed * heading`` (``pure_step``) is the model without physics, used as the
reference in tests and benchmarks.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from shepherd_phys.config import ShepherdConfig


def unit_rows(v: np.ndarray) -> np.ndarray:
    """Each row of ``v`` scaled to unit length; zero rows stay zero."""
    norm = np.sqrt(np.einsum("ij,ij->i", v, v))
    out = np.zeros_like(v)
    np.divide(v, norm[:, None], out=out, where=norm[:, None] > 0.0)
    return out


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` (a 2-vector) scaled to unit length; the zero vector stays zero."""
    n = math.hypot(v[0], v[1])
    return v / n if n > 0.0 else np.zeros(2)


class Neighbours:
    """Repulsion and attraction neighbourhoods of every sheep.

    Small flocks use dense pairwise distances (fastest below ~64 sheep); larger ones a
    KD-tree (O(N log N)). With n = N - 1 the local centre of mass of sheep i is the mean
    of all others, computed in O(N) without any search.
    """

    def __init__(self, cfg: ShepherdConfig) -> None:
        self.n_sheep = cfg.sheep.n_sheep
        self.r_a = cfg.sheep.r_a
        self.n = cfg.n_neighbours
        self.use_tree = self.n_sheep > cfg.physics.kdtree_threshold

    def repulsion(self, pos: np.ndarray) -> np.ndarray:
        """R^a_i: unit sum of unit vectors away from every other sheep within r_a."""
        if self.n_sheep < 2:
            return np.zeros_like(pos)
        if self.use_tree:
            pairs = cKDTree(pos).query_pairs(self.r_a, output_type="ndarray")
            if len(pairs) == 0:
                return np.zeros_like(pos)
            i, j = pairs[:, 0], pairs[:, 1]
            away = unit_rows(pos[i] - pos[j])
            total = np.empty_like(pos)
            for axis in range(2):
                total[:, axis] = np.bincount(i, away[:, axis], self.n_sheep) - np.bincount(
                    j, away[:, axis], self.n_sheep
                )
            return unit_rows(total)
        diff = pos[:, None, :] - pos[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        close = (dist <= self.r_a) & (dist > 0.0)
        if not close.any():
            return np.zeros_like(pos)
        weight = np.divide(close, dist, out=np.zeros_like(dist), where=close)
        return unit_rows(np.einsum("ij,ijk->ik", weight, diff))

    def local_centres(self, pos: np.ndarray) -> np.ndarray:
        """LCM_i: centre of mass of the n nearest other sheep (n = N - 1: all others)."""
        if self.n_sheep < 2:
            return pos.copy()
        if self.n == self.n_sheep - 1:
            return (pos.sum(axis=0) - pos) / (self.n_sheep - 1)
        if self.use_tree:
            _, idx = cKDTree(pos).query(pos, k=self.n + 1)
            idx = idx[:, 1:]
        else:
            diff = pos[:, None, :] - pos[None, :, :]
            d2 = np.einsum("ijk,ijk->ij", diff, diff)
            np.fill_diagonal(d2, np.inf)
            idx = np.argpartition(d2, self.n - 1, axis=1)[:, : self.n]
        return pos[idx].mean(axis=1)


def sheep_headings(
    pos: np.ndarray,
    prev_heading: np.ndarray,
    dog: np.ndarray,
    cfg: ShepherdConfig,
    neighbours: Neighbours,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of Strömbom's sheep rule.

    Returns ``(heading, moving)``: unit headings (N, 2) and which sheep move this step.
    A sheep within r_s of the dog moves along
    ``H = h H_prev + c C + rho_a R^a + rho_s R^s + e eps`` (each term a unit vector);
    one out of range grazes: with probability p_graze it steps along
    ``h H_prev + rho_a R^a + e eps``, otherwise it stands. Draws 2N uniforms from ``rng``.
    """
    s = cfg.sheep
    draws = rng.random((2, len(pos)))
    angle = 2.0 * math.pi * draws[0]
    noise = np.stack((np.cos(angle), np.sin(angle)), axis=1)
    from_dog = pos - dog
    dist_dog = np.sqrt(np.einsum("ij,ij->i", from_dog, from_dog))
    alert = dist_dog <= s.r_s
    heading = s.h * prev_heading + s.rho_a * neighbours.repulsion(pos) + s.e * noise
    if alert.any():
        attraction = unit_rows(neighbours.local_centres(pos) - pos)
        flee = np.divide(from_dog, dist_dog[:, None], out=np.zeros_like(from_dog), where=dist_dog[:, None] > 0)
        heading += alert[:, None] * (s.c * attraction + s.rho_s * flee)
    moving = alert | (draws[1] < s.p_graze)
    heading = unit_rows(heading)
    return heading, moving


def pure_step(
    pos: np.ndarray,
    prev_heading: np.ndarray,
    dog: np.ndarray,
    cfg: ShepherdConfig,
    neighbours: Neighbours,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Strömbom's update without physics: ``P' = P + delta H`` for moving sheep.

    Returns the new positions and the headings to carry into the next step.
    """
    heading, moving = sheep_headings(pos, prev_heading, dog, cfg, neighbours, rng)
    new_heading = np.where(moving[:, None], heading, prev_heading)
    return pos + cfg.sheep.speed * heading * moving[:, None], new_heading


def collected_threshold(n_sheep: int, r_a: float) -> float:
    """f(N) = r_a N^(2/3): the flock is collected when every sheep is this close to the GCM."""
    return r_a * n_sheep ** (2.0 / 3.0)


def shepherd_point(sheep: np.ndarray, target: np.ndarray, r_a: float) -> tuple[np.ndarray, bool]:
    """The heuristic dog's goal: ``(point, driving)``.

    Driving (all sheep within f(N) of the GCM): r_a sqrt(N) behind the GCM, away from the
    target. Collecting: r_a behind the sheep furthest from the GCM, away from the GCM.
    """
    n = len(sheep)
    gcm = sheep.mean(axis=0)
    off = sheep - gcm
    d2 = np.einsum("ij,ij->i", off, off)
    far = int(np.argmax(d2))
    if d2[far] < collected_threshold(n, r_a) ** 2:
        return gcm + r_a * math.sqrt(n) * unit(gcm - target), True
    return sheep[far] + r_a * unit(off[far]), False


def shepherd_heading(
    sheep: np.ndarray,
    dog: np.ndarray,
    target: np.ndarray,
    cfg: ShepherdConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """Strömbom's dog: unit heading to its goal point plus e-weighted noise; zero (stall)
    when any sheep is within 3 r_a."""
    r_a = cfg.sheep.r_a
    d = sheep - dog
    if np.einsum("ij,ij->i", d, d).min() < (3.0 * r_a) ** 2:
        return np.zeros(2)
    point, _ = shepherd_point(sheep, target, r_a)
    angle = 2.0 * math.pi * rng.random()
    noise = np.array((math.cos(angle), math.sin(angle)))
    return unit(unit(point - dog) + cfg.dog.e * noise)
