"""Demonstrations as a Minari dataset (the Farama standard for offline and imitation data).

``export_minari`` writes one Minari episode per demonstration episode (its seed as the
episode's seed, observations one longer than actions, termination on success, truncation
otherwise) with the env's spec, so ``dataset.recover_environment()`` builds the same world,
and our metadata (policy, env config, version) as the dataset's JSON ``description``.
``import_minari`` reads such a dataset back into :class:`~agents.data.demonstrations.Demonstrations`
exactly. Datasets live where Minari keeps them (``MINARI_DATASETS_PATH``, else
``~/.minari/datasets``); ``minari:DATASET_ID`` names one wherever a demonstrations file is taken.
Every id is checked by :func:`check_dataset_id` before anything touches the disk, since Minari
joins it to the store's path as given (``../x-v0`` or ``/tmp/x-v0`` would land outside the store).
"""

from __future__ import annotations

import dataclasses
import json
import re
from typing import Any

import numpy as np

from agents.data.demonstrations import Demonstrations
from shepherd_phys.config import ShepherdConfig
from shepherd_phys.fileio import parse_json
from shepherd_phys.rollout import Episode


def _minari() -> Any:
    try:
        import minari
    except ImportError as exc:  # an optional extra
        raise ValueError('Minari datasets need the minari package: pip install "minari[hdf5]"') from exc
    return minari


DATASET_ID_RE = re.compile(r"(?:[A-Za-z0-9_-]+/)*[A-Za-z0-9_-]+-v(?:0|[1-9][0-9]*)")
"""``[NAMESPACE/...]NAME-vN`` in ASCII letters, digits, ``_`` and ``-``: no dots, no leading or doubled
``/``, no whitespace, so the id is a relative path inside the store; Minari must parse it too."""
MAX_DATASET_ID_CHARS = 200
"""Longer ids are refused: each part becomes a folder name, which file systems cap at 255 bytes."""


def check_dataset_id(dataset_id: Any) -> str:
    """``dataset_id`` if it is a Minari dataset id that stays inside the store (``ValueError`` otherwise)."""
    well_formed = (
        isinstance(dataset_id, str)
        and len(dataset_id) <= MAX_DATASET_ID_CHARS
        and DATASET_ID_RE.fullmatch(dataset_id) is not None
    )
    if well_formed:
        _minari()
        from minari.dataset.minari_dataset import gen_dataset_id, parse_dataset_id

        try:
            well_formed = gen_dataset_id(*parse_dataset_id(dataset_id)) == dataset_id
        except ValueError:  # Minari's own grammar is narrower (a namespace of one character)
            well_formed = False
    if not well_formed:
        raise ValueError(
            f"bad Minari dataset id {dataset_id!r}: expected [NAMESPACE/]NAME-vN (e.g. shepherd/planner-v0) "
            f"in letters, digits, '_' and '-', at most {MAX_DATASET_ID_CHARS} characters"
        )
    return dataset_id


def _local_datasets() -> dict[str, Any]:
    """The ids of the store's datasets, or one line when a folder in it is not a dataset id."""
    minari = _minari()
    try:
        return minari.list_local_datasets()
    except ValueError as exc:  # Minari refuses the whole store for one malformed folder name
        raise ValueError(f"the Minari store {_store()} holds a folder that is no dataset id: {exc}") from exc


def _store() -> str:
    from minari.storage import get_dataset_path

    return str(get_dataset_path())


def check_new_dataset(dataset_id: str) -> None:
    """``ValueError`` if ``dataset_id`` is malformed or a local Minari dataset of that id already exists."""
    if check_dataset_id(dataset_id) in _local_datasets():
        raise ValueError(f"Minari dataset {dataset_id!r} already exists; choose another id or delete it first")


def export_minari(demos: Demonstrations, dataset_id: str) -> Any:
    """Write ``demos`` as the new local Minari dataset ``dataset_id`` and return it."""
    import gymnasium as gym
    from minari.data_collector.episode_buffer import EpisodeBuffer

    from shepherd_phys import ENV_ID

    minari = _minari()
    check_new_dataset(dataset_id)
    buffers = []
    for i, ep in enumerate(demos.episodes()):
        last = np.arange(ep.steps) == ep.steps - 1
        buffers.append(
            EpisodeBuffer(
                id=i,
                seed=int(ep.seed),
                observations=list(ep.observations),
                actions=list(ep.actions),
                rewards=list(ep.rewards),
                terminations=list(last & ep.terminated),
                truncations=list(last & ep.truncated),
            )
        )
    spec = dataclasses.replace(gym.spec(ENV_ID), kwargs={"config": demos.metadata["env_config"]})
    try:
        return minari.create_dataset_from_buffers(
            dataset_id,
            buffers,
            env=spec,
            algorithm_name=demos.policy_name,
            description=json.dumps(demos.metadata, sort_keys=True),
        )
    except ValueError as exc:  # e.g. a malformed dataset id
        raise ValueError(f"cannot create Minari dataset {dataset_id!r}: {exc}") from exc


def import_minari(dataset_id: str) -> Demonstrations:
    """Read a Minari dataset written by :func:`export_minari` (or any with 6-d observations and
    2-d actions and its env config in the description) into ``Demonstrations``."""
    minari = _minari()
    if check_dataset_id(dataset_id) not in _local_datasets():
        raise ValueError(
            f"no local Minari dataset {dataset_id!r} in {_store()} (the store is MINARI_DATASETS_PATH, "
            f"else ~/.minari/datasets)"
        )
    dataset = minari.load_dataset(dataset_id)
    source = f"Minari dataset {dataset_id!r}"
    description = dataset.storage.metadata.get("description") or ""
    metadata = parse_json(str(description), f"{source}: its description", "shepherd-phys metadata (JSON)")
    if not isinstance(metadata, dict) or "env_config" not in metadata:
        raise ValueError(f"{source}: its description holds no shepherd-phys metadata")
    try:
        config = ShepherdConfig.from_dict(metadata["env_config"])
    except (TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{source}: its env config is not a valid ShepherdConfig ({exc})") from exc
    seeds = [m.get("seed") for m in dataset.storage.get_episode_metadata(dataset.episode_indices)]
    episodes = []
    for seed, ep in zip(seeds, dataset.iterate_episodes()):
        terminated, truncated = np.asarray(ep.terminations, bool), np.asarray(ep.truncations, bool)
        steps = len(ep.actions)
        ended = terminated | truncated
        if steps == 0 or seed is None or ended[:-1].any() or terminated[-1] == truncated[-1]:
            raise ValueError(
                f"{source}: episode {ep.id} needs a seed, and exactly one of termination or "
                f"truncation, at its last step only"
            )
        episodes.append(
            Episode.from_observations(
                np.asarray(ep.observations, np.float32),
                np.asarray(ep.actions, np.float32),
                np.asarray(ep.rewards, np.float32),
                int(seed),
                bool(terminated[-1]),
                config,
            )
        )
    return Demonstrations.from_episodes(episodes, metadata["env_config"], str(metadata.get("policy", "unknown")))
