"""The observation layout of ``ShepherdPhys-v0``: the one place that names its slices.

Each dog observes one row (paddock units, float32): Table II of the paper, then the other
dogs relative to it:

====================  =======  ===========================================================
name                  columns  value
====================  =======  ===========================================================
``dog_to_gcm``        0:2      this dog - the sheep's global centre of mass (GCM)
``dog_to_furthest``   2:4      this dog - the sheep furthest from the GCM
``gcm_to_target``     4:6      GCM - target
``other_dogs``        6:6+2(D-1)  each other dog - this dog, in dog order (this one skipped)
====================  =======  ===========================================================

With one dog the observation is that row, shape (6,) (the paper's vector); with D > 1 dogs
it is the rows stacked, shape (D, 6 + 2 (D - 1)), row k for dog k.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shepherd_phys.config import check_int

TABLE_II = ("dog_to_gcm", "dog_to_furthest", "gcm_to_target")
"""The paper's three 2-vectors, in observation order."""


@dataclass(frozen=True)
class ObservationLayout:
    """Where each named part of the observation lies, for ``n_dogs`` dogs."""

    n_dogs: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_dogs", check_int("n_dogs", self.n_dogs, 1))

    @property
    def width(self) -> int:
        """Numbers each dog observes: 6 + 2 (D - 1)."""
        return 2 * len(TABLE_II) + 2 * (self.n_dogs - 1)

    @property
    def shape(self) -> tuple[int, ...]:
        """(6,) for one dog, (D, width) for several."""
        return (self.width,) if self.n_dogs == 1 else (self.n_dogs, self.width)

    @property
    def action_shape(self) -> tuple[int, ...]:
        """The action's shape: (2,), a velocity for one dog; (D, 2), one row per dog, for several."""
        return (2,) if self.n_dogs == 1 else (self.n_dogs, 2)

    def columns(self, name: str) -> slice:
        """The columns of ``name`` within one dog's row."""
        if name in TABLE_II:
            start = 2 * TABLE_II.index(name)
            return slice(start, start + 2)
        if name == "other_dogs":
            return slice(2 * len(TABLE_II), self.width)
        raise ValueError(f"unknown observation part {name!r}; known: {[*TABLE_II, 'other_dogs']}")

    def slice(self, name: str, dog: int = 0) -> tuple[int | slice, ...] | slice:
        """The index of ``name`` for dog ``dog`` in a full observation: ``obs[layout.slice(name, dog)]``."""
        if not 0 <= dog < self.n_dogs:
            raise ValueError(f"dog must be in [0, {self.n_dogs}), got {dog!r}")
        columns = self.columns(name)
        return columns if self.n_dogs == 1 else (dog, columns)

    def row(self, obs: np.ndarray, dog: int = 0) -> np.ndarray:
        """Dog ``dog``'s own (width,) vector of a full observation."""
        if not 0 <= dog < self.n_dogs:
            raise ValueError(f"dog must be in [0, {self.n_dogs}), got {dog!r}")
        return obs if self.n_dogs == 1 else obs[dog]
