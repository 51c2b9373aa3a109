"""Demonstration episodes in one ``.npz`` file: record, save, load (validated), append.

Layout (all plain arrays, loadable with ``allow_pickle=False``):

- ``observations`` (sum(T_i + 1), *observation shape) float32: each episode's states s_0 .. s_T,
  concatenated (6 numbers per state for one dog; ``shepherd_phys.layout`` for several);
- ``actions`` (sum T_i, *action shape) float32 and ``rewards`` (sum T_i,) float32;
- ``episode_lengths`` (m,) int64 (T_i, the number of actions), ``seeds`` (m,) int64,
  ``successes`` (m,) bool;
- ``metadata``: a 0-d unicode array holding a JSON object with ``format``
  ("shepherd-phys-demos"), ``version`` (1), ``env_config``, ``policy`` and
  ``shepherd_phys_version``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from shepherd_phys.fileio import load_npz, parse_json, save_npz_atomic
from shepherd_phys.rollout import Episode

FORMAT = "shepherd-phys-demos"
VERSION = 1
_KEYS = ("observations", "actions", "rewards", "episode_lengths", "seeds", "successes", "metadata")


def _config_dict(env_config: Any) -> dict:
    """A JSON-normalised dict of a ``ShepherdConfig`` (or of a dict already)."""
    d = env_config if isinstance(env_config, dict) else env_config.to_dict()
    return json.loads(json.dumps(d))


def _package_version() -> str:
    try:
        from importlib.metadata import version

        return version("shepherd-phys")
    except Exception:
        return "unknown"


@dataclass(frozen=True)
class Demonstrations:
    """Concatenated demonstration episodes plus metadata (see the module docstring)."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    episode_lengths: np.ndarray
    seeds: np.ndarray
    successes: np.ndarray
    metadata: dict

    def __post_init__(self) -> None:
        _validate(self._arrays(), self.metadata, source="Demonstrations")

    # construction -----------------------------------------------------------------
    @classmethod
    def from_episodes(cls, episodes: Sequence[Episode], env_config: Any, policy_name: str) -> Demonstrations:
        """Build from episodes; what is stored of each: ``observations``, ``actions``, ``rewards``,
        ``seed``, ``success``."""
        if not episodes:
            raise ValueError("no episodes to store")
        metadata = {
            "format": FORMAT,
            "version": VERSION,
            "env_config": _config_dict(env_config),
            "policy": str(policy_name),
            "shepherd_phys_version": _package_version(),
        }
        return cls(
            observations=np.concatenate([np.asarray(e.observations, np.float32) for e in episodes]),
            actions=np.concatenate([np.asarray(e.actions, np.float32) for e in episodes]),
            rewards=np.concatenate([np.asarray(e.rewards, np.float32).reshape(-1) for e in episodes]),
            episode_lengths=np.array([len(e.actions) for e in episodes], dtype=np.int64),
            seeds=np.array([int(e.seed) for e in episodes], dtype=np.int64),
            successes=np.array([bool(e.success) for e in episodes], dtype=bool),
            metadata=metadata,
        )

    def extend(self, episodes: Sequence[Episode]) -> Demonstrations:
        """A new ``Demonstrations`` with ``episodes`` appended (same env config and policy)."""
        other = Demonstrations.from_episodes(episodes, self.metadata["env_config"], self.metadata["policy"])
        return Demonstrations(
            observations=np.concatenate([self.observations, other.observations]),
            actions=np.concatenate([self.actions, other.actions]),
            rewards=np.concatenate([self.rewards, other.rewards]),
            episode_lengths=np.concatenate([self.episode_lengths, other.episode_lengths]),
            seeds=np.concatenate([self.seeds, other.seeds]),
            successes=np.concatenate([self.successes, other.successes]),
            metadata=dict(self.metadata),
        )

    # access -------------------------------------------------------------------------
    @property
    def n_episodes(self) -> int:
        return len(self.episode_lengths)

    @property
    def n_samples(self) -> int:
        """Number of (state, action) pairs."""
        return len(self.actions)

    @property
    def policy_name(self) -> str:
        return str(self.metadata["policy"])

    def env_config(self):
        """The recorded ``ShepherdConfig``; ``ValueError`` if the metadata does not describe a valid one."""
        from shepherd_phys.config import ShepherdConfig

        try:
            return ShepherdConfig.from_dict(self.metadata["env_config"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ValueError(f"metadata env_config is not a valid ShepherdConfig ({exc})") from exc

    @property
    def sizes(self) -> tuple[int, int]:
        """(numbers per observation, numbers per action): the input and output sizes of a policy network."""
        return int(np.prod(self.observations.shape[1:])), int(np.prod(self.actions.shape[1:]))

    def state_action_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """(states, actions) for supervised learning: every observation that has an action."""
        return np.concatenate([e.observations[:-1] for e in self.episodes()]), self.actions

    def episodes(self) -> list[Episode]:
        """The recorded episodes (``Episode.from_observations``: arrays are slices of the concatenated
        ones; positions are derived from the observations; no contacts)."""
        config = self.env_config()
        out = []
        o = a = 0
        for length, seed, success in zip(self.episode_lengths, self.seeds, self.successes):
            n = int(length)
            out.append(
                Episode.from_observations(
                    self.observations[o : o + n + 1],
                    self.actions[a : a + n],
                    self.rewards[a : a + n],
                    int(seed),
                    bool(success),
                    config,
                )
            )
            o += n + 1
            a += n
        return out

    # disk ---------------------------------------------------------------------------
    def _arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in _KEYS if k != "metadata"}

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write atomically; metadata goes in as a JSON unicode string (no pickling)."""
        save_npz_atomic(path, **self._arrays(), metadata=np.array(json.dumps(self.metadata, sort_keys=True)))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Demonstrations:
        """Load and validate (arrays, episode boundaries, finite values, actions in [-1, 1], env config);
        raise ``ValueError`` naming the file if anything is malformed."""
        data = load_npz(path)
        missing = set(_KEYS) - set(data)
        extra = set(data) - set(_KEYS)
        if missing or extra:
            raise ValueError(
                f"{path}: not a demonstrations file (missing {sorted(missing)}, unexpected {sorted(extra)})"
            )
        meta_arr = data.pop("metadata")
        if meta_arr.shape != () or meta_arr.dtype.kind != "U":
            raise ValueError(
                f"{path}: metadata must be a 0-d unicode (JSON) array, got {meta_arr.dtype} {meta_arr.shape}"
            )
        metadata = parse_json(str(meta_arr), f"{path}: metadata")
        try:
            demos = cls(**data, metadata=metadata)
            demos.env_config()
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from exc
        return demos


def _validate(arrays: dict[str, np.ndarray], metadata: Any, source: str) -> None:
    """Check metadata, dtypes, shapes (those of the env config's spaces), episode boundaries and
    values; raise ``ValueError`` on the first problem."""
    if not isinstance(metadata, dict):
        raise ValueError(f"{source}: metadata must be a JSON object")
    if metadata.get("format") != FORMAT or metadata.get("version") != VERSION:
        raise ValueError(
            f"{source}: metadata format/version {metadata.get('format')!r}/{metadata.get('version')!r} is not {FORMAT!r}/{VERSION}"
        )
    if not isinstance(metadata.get("env_config"), dict) or not isinstance(metadata.get("policy"), str):
        raise ValueError(f"{source}: metadata needs an env_config object and a policy name")
    from shepherd_phys.config import ShepherdConfig
    from shepherd_phys.layout import ObservationLayout

    try:
        layout = ObservationLayout(ShepherdConfig.from_dict(metadata["env_config"]).dog.n_dogs)
    except ValueError as exc:
        raise ValueError(f"{source}: invalid env_config ({exc})") from exc
    expected = {
        "observations": (np.float32, 1 + len(layout.shape)),
        "actions": (np.float32, 1 + len(layout.action_shape)),
        "rewards": (np.float32, 1),
        "episode_lengths": (np.int64, 1),
        "seeds": (np.int64, 1),
        "successes": (np.bool_, 1),
    }
    for key, (dtype, ndim) in expected.items():
        arr = arrays[key]
        if not isinstance(arr, np.ndarray) or arr.dtype != dtype or arr.ndim != ndim:
            got = f"{getattr(arr, 'dtype', type(arr))} ndim {getattr(arr, 'ndim', '?')}"
            raise ValueError(f"{source}: {key} must be {np.dtype(dtype)} with ndim {ndim}, got {got}")
    obs, act, rew, lengths = arrays["observations"], arrays["actions"], arrays["rewards"], arrays["episode_lengths"]
    m = len(lengths)
    if m == 0:
        raise ValueError(f"{source}: no episodes")
    if obs.shape[1:] != layout.shape or act.shape[1:] != layout.action_shape:
        raise ValueError(
            f"{source}: observations must be (n, {', '.join(map(str, layout.shape))}) and actions "
            f"(n, {', '.join(map(str, layout.action_shape))}) for its env config, got {obs.shape}, {act.shape}"
        )
    if len(arrays["seeds"]) != m or len(arrays["successes"]) != m:
        raise ValueError(f"{source}: seeds and successes must have one entry per episode ({m})")
    if np.any(lengths < 1) or np.any(lengths > len(act)):
        # bounding each length first keeps the int64 sum below from wrapping round
        raise ValueError(
            f"{source}: episode_lengths must lie in 1..{len(act)} (the number of actions), "
            f"got {int(lengths.min())}..{int(lengths.max())}"
        )
    if int(lengths.sum()) != len(act) or len(rew) != len(act):
        raise ValueError(
            f"{source}: episode_lengths sum to {int(lengths.sum())} but there are {len(act)} actions and {len(rew)} rewards"
        )
    if len(obs) != len(act) + m:
        raise ValueError(
            f"{source}: need one more observation than actions per episode: {len(obs)} != {len(act)} + {m}"
        )
    for key in ("observations", "actions", "rewards"):
        if not np.all(np.isfinite(arrays[key])):
            raise ValueError(f"{source}: {key} holds non-finite values")
    if np.any(np.abs(act) > 1):
        raise ValueError(
            f"{source}: actions must lie in the action space [-1, 1], got values up to {float(np.abs(act).max()):g}"
        )
    if np.any(arrays["seeds"] < 0):
        raise ValueError(f"{source}: seeds must be >= 0, got {int(arrays['seeds'].min())}")


DEFAULT_DEMONSTRATOR = "planner"
"""The built-in policy that records demonstrations unless told otherwise: the human-grade planner."""


def record_demonstrations(
    env_config: Any, policy: Any = None, n_episodes: int = 20, seed: int = 0, progress: bool = True
) -> Demonstrations:
    """Record ``n_episodes`` from ``policy`` (default: the planner, ``DEFAULT_DEMONSTRATOR``) on seeds
    ``seed, seed+1, ...``, in a batched env when the policy can act there (the same episodes)."""
    from shepherd_phys.batch_rollout import rollout_episodes
    from shepherd_phys.builtin import builtin_policy

    policy = builtin_policy(DEFAULT_DEMONSTRATOR, env_config) if policy is None else policy
    episodes = rollout_episodes(env_config, policy, n_episodes, seed, progress=progress, desc=f"demos ({policy.name})")
    return Demonstrations.from_episodes(episodes, env_config, policy.name)


def append_refusal(demos: Demonstrations, env_config: Any, policy_name: str) -> str | None:
    """Why episodes of ``policy_name`` in ``env_config`` cannot join ``demos`` (None if they can)."""
    if demos.metadata["env_config"] != _config_dict(env_config):
        return "recorded with a different env config"
    if demos.policy_name != policy_name:
        return f"recorded with policy {demos.policy_name!r}, not {policy_name!r}"
    return None


def append_episode(
    path: str | os.PathLike[str], episode: Episode, env_config: Any, policy_name: str, overwrite: bool = False
) -> int:
    """Add ``episode`` to the file at ``path`` (created if absent, or replaced if ``overwrite``).

    Refuses (``ValueError``) an existing file recorded with a different env config or policy.
    The rewrite is atomic. Returns the number of episodes now in the file.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        demos = Demonstrations.load(path)
        refusal = append_refusal(demos, env_config, policy_name)
        if refusal:
            raise ValueError(f"{path}: {refusal}; use overwrite or another file")
        demos = demos.extend([episode])
    else:
        demos = Demonstrations.from_episodes([episode], env_config, policy_name)
    demos.save(path)
    return demos.n_episodes


def summary(demos: Demonstrations) -> dict[str, float]:
    """Episodes, samples, success rate, mean steps and reward per action of a demonstration set."""
    from shepherd_phys.rollout import summarise

    return {"samples": demos.n_samples, **summarise(demos.episodes())}
