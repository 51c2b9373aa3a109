"""Gaussian RBF feature map over K-means centres (the paper's Section IV.A, Eq. 23).

States are standardised with the demonstrations' mean and standard deviation, clustered
into K centres by K-means, and mapped to ``phi_k(s) = exp(-||z - c_k||^2 / (2 sigma^2))``
where ``z`` is the standardised state. A state is the whole observation read as one vector,
whatever its shape (the paper's (6,), or (D, 6 + 2(D - 1)) for D dogs, see
``shepherd_phys.layout.ObservationLayout``): the map keeps the observation shape it was
fitted on and takes states in that shape or flattened (as ``FlattenObservation`` gives them
to DDPG). One shared width is used:

    sigma = d_max / sqrt(2 K),

``d_max`` being the largest distance between two centres (the usual heuristic for RBF
networks, Haykin, "Neural Networks", Sec. 5.8): wide enough that neighbouring centres
overlap, narrow enough that the K features stay distinct.

Normalised maps divide the Gaussians by their sum, so features sum to 1. Far from every centre
that makes the nearest centre's feature 1: a state unlike any demonstrated one looks like the
demonstrated states of its nearest centre. With a ``background_radius`` r the normalisation
has one more component, a constant ``exp(-r^2 / 2)`` (a Gaussian at r sigma): the state's share
of "far from every centre", near 0 on states within a sigma of a centre and near 1 beyond r + 1
sigma (the mixture models' uniform background class). That share is an extra, last feature, or,
without ``background_feature``, dropped, so that far states get features near 0. The radius is at
most ``MAX_BACKGROUND_RADIUS``, where ``exp(-r^2 / 2)`` is still a normal float.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.distance import pdist
from sklearn.cluster import KMeans

from shepherd_phys.config import check_real

MAX_BACKGROUND_RADIUS = math.floor(math.sqrt(-2.0 * math.log(sys.float_info.min)))
"""Largest background radius, in sigma: 37, the last whole r at which the background's Gaussian
``exp(-r^2 / 2)`` is a normal float64 (beyond it, it is 0 and the background would mean nothing)."""


def check_background_radius(value: Any, name: str = "background_radius") -> float:
    """``value`` as a background radius in [0, ``MAX_BACKGROUND_RADIUS``]; ``ValueError`` naming ``name`` if not."""
    return check_real(name, value, lower=0.0, upper=MAX_BACKGROUND_RADIUS)


def rbf_sigma(centres: np.ndarray) -> float:
    """The width heuristic ``d_max / sqrt(2K)`` for ``centres`` of shape (K, d)."""
    k = len(centres)
    if k < 2:
        raise ValueError("the sigma heuristic needs at least two centres")
    d_max = float(pdist(centres).max())
    if d_max <= 0.0:
        raise ValueError("all centres coincide; cannot set an RBF width")
    return d_max / np.sqrt(2.0 * k)


@dataclass(frozen=True)
class RBFFeatureMap:
    """phi(s) in [0, 1]^K: Gaussian RBFs on K-means centres of standardised states."""

    mean: np.ndarray
    """(d,) mean of the states the map was fitted on."""
    std: np.ndarray
    """(d,) standard deviation of those states (floored to avoid division by zero)."""
    centres: np.ndarray
    """(K, d) K-means centres, in standardised coordinates."""
    sigma: float
    """Shared RBF width, in standardised coordinates."""
    obs_shape: tuple[int, ...] = ()
    """Shape of one observation the map was fitted on; () means flat (d,)."""
    normalised: bool = False
    """Divide the K Gaussians by their sum (a normalised RBF map: every state's features sum to 1,
    so a state far from all centres takes the features of its nearest centres instead of ~0)."""
    background_radius: float = 0.0
    """With ``normalised``: the background component's radius r, in sigma (module docstring). 0: no
    background."""
    background_feature: bool = True
    """With a background: its share is a (K + 1-th, last) feature; False: it is dropped."""

    def __post_init__(self) -> None:
        if not self.obs_shape:
            object.__setattr__(self, "obs_shape", (len(self.mean),))
        if int(np.prod(self.obs_shape)) != len(self.mean):
            raise ValueError(f"observation shape {self.obs_shape} does not hold {len(self.mean)} numbers")
        r = check_background_radius(self.background_radius)
        object.__setattr__(self, "background_radius", r)
        if r > 0.0 and not self.normalised:
            raise ValueError("a background component needs a normalised feature map")
        if not self.background_feature and r == 0.0:
            raise ValueError("background_feature=False needs a background_radius > 0")

    @property
    def k(self) -> int:
        """Number of RBF centres."""
        return len(self.centres)

    @property
    def n_features(self) -> int:
        """Number of features: the K RBFs, and the background's if it is kept."""
        return self.k + (self.background_radius > 0.0 and self.background_feature)

    def flatten(self, states: np.ndarray) -> np.ndarray:
        """(B, d) from states (B, *obs_shape), (*obs_shape,), (B, d) or (d,)."""
        states = np.asarray(states)
        d, rank = len(self.mean), len(self.obs_shape)
        observations = states.shape[-rank:] == self.obs_shape and states.ndim in (rank, rank + 1)
        if observations or (states.shape[-1:] == (d,) and states.ndim in (1, 2)):
            return states.reshape(-1, d)
        raise ValueError(f"states of shape {states.shape} are neither observations {self.obs_shape} nor ({d},) vectors")

    @classmethod
    def fit(
        cls,
        states: np.ndarray,
        k: int = 100,
        seed: int = 0,
        n_init: int = 3,
        standardise: bool = True,
        normalised: bool = False,
        background_radius: float = 0.0,
        background_feature: bool = True,
    ) -> RBFFeatureMap:
        """Fit on ``states`` (n, *observation shape): standardise (unless told not to: then mean 0,
        std 1, i.e. raw units), run seeded K-means with ``k`` centres."""
        states = np.asarray(states, dtype=np.float64)
        if states.ndim < 2 or len(states) < k:
            raise ValueError(f"need a (n, *observation shape) array with n >= k={k}, got shape {states.shape}")
        obs_shape = states.shape[1:]
        states = states.reshape(len(states), -1)
        if standardise:
            mean, std = states.mean(axis=0), np.maximum(states.std(axis=0), 1e-8)
        else:
            mean, std = np.zeros(states.shape[1]), np.ones(states.shape[1])
        z = (states - mean) / std
        km = KMeans(n_clusters=k, n_init=n_init, random_state=seed).fit(z)
        centres = km.cluster_centers_.astype(np.float64)
        return cls(mean, std, centres, rbf_sigma(centres), obs_shape, normalised, background_radius, background_feature)

    def squared_distances(self, states: np.ndarray) -> np.ndarray:
        """(B, K) squared distances of a batch of states (see :meth:`flatten`) to the centres, in
        standardised coordinates (clipped at 0 against rounding)."""
        z = (self.flatten(states).astype(np.float64) - self.mean) / self.std
        return np.maximum((z * z).sum(1, keepdims=True) - 2.0 * z @ self.centres.T + (self.centres**2).sum(1), 0.0)

    def __call__(self, states: np.ndarray) -> np.ndarray:
        """Map a batch of states (B, ...) to (B, n_features) features, one state to (n_features,) (see
        :meth:`flatten`), same float dtype (float32 default)."""
        states = np.asarray(states)
        dtype = states.dtype if states.dtype in (np.float32, np.float64) else np.float32
        single = states.shape in (self.obs_shape, (len(self.mean),))
        log_phi = -self.squared_distances(states) / (2.0 * self.sigma**2)
        if self.background_radius > 0.0:
            log_phi = np.append(log_phi, np.full((len(log_phi), 1), -0.5 * self.background_radius**2), axis=1)
        if self.normalised:  # softmax of the log-Gaussians: no underflow far from every centre
            log_phi -= log_phi.max(1, keepdims=True)
            phi = np.exp(log_phi)
            phi /= phi.sum(1, keepdims=True)
            phi = phi[:, : self.n_features]  # the background's share, unless it is a feature
        else:
            phi = np.exp(log_phi)
        phi = phi.astype(dtype)
        return phi[0] if single else phi

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays for ``features.npz`` (no pickling needed)."""
        return {
            "mean": self.mean,
            "std": self.std,
            "centres": self.centres,
            "sigma": np.array(self.sigma, dtype=np.float64),
            "obs_shape": np.array(self.obs_shape, dtype=np.int64),
            "normalised": np.array(self.normalised),
            "background_radius": np.array(self.background_radius, dtype=np.float64),
            "background_feature": np.array(self.background_feature),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> RBFFeatureMap:
        """Rebuild from :meth:`to_arrays` output, validating shapes."""
        missing = {"mean", "std", "centres", "sigma"} - set(arrays)
        if missing:
            raise ValueError(f"feature map arrays missing {sorted(missing)}")
        mean, std, centres = (_numbers(arrays, key) for key in ("mean", "std", "centres"))
        sigma = float(_numbers(arrays, "sigma", scalar=True))
        if centres.ndim != 2 or mean.shape != (centres.shape[1],) or std.shape != mean.shape:
            raise ValueError(
                f"inconsistent feature map shapes: mean {mean.shape}, std {std.shape}, centres {centres.shape}"
            )
        if not (sigma > 0.0 and np.all(std > 0.0)):
            raise ValueError("feature map sigma and std must be positive")
        normalised = bool(np.asarray(arrays.get("normalised", False)))
        background_radius = float(_numbers({"background_radius": 0.0, **arrays}, "background_radius", scalar=True))
        background_feature = bool(np.asarray(arrays.get("background_feature", True)))
        obs_shape = tuple(int(n) for n in np.asarray(arrays.get("obs_shape", mean.shape), dtype=np.int64).reshape(-1))
        return cls(mean, std, centres, sigma, obs_shape, normalised, background_radius, background_feature)


def _numbers(arrays: dict[str, np.ndarray], key: str, scalar: bool = False) -> np.ndarray:
    """``arrays[key]`` as finite float64 numbers (one number with ``scalar``), else ``ValueError`` naming it."""
    try:
        values = np.asarray(arrays[key], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"feature map {key} must hold numbers ({exc})") from exc
    if scalar and values.size != 1:
        raise ValueError(f"feature map {key} must be one number, got shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ValueError(f"feature map {key} must be finite")
    return values.reshape(()) if scalar else values
