"""Checkpoint directories of plain files, written atomically and loaded without unpickling.

Layout of a checkpoint directory::

    checkpoint.json   {"format": "shepherd-phys-checkpoint", "version": 1, "kind": ...,
                       "files": {"tensors": [names], "arrays": [names]}, **meta}
    NAME.pt           one torch state_dict per entry of ``tensors`` (loaded weights_only=True)
    NAME.npz          one group of numpy arrays per entry of ``arrays`` (allow_pickle=False)

Atomicity: a save writes a complete sibling ``.NAME.tmp-*`` directory, moves the current
directory aside to ``.NAME.old``, renames the new one into place, then deletes the old one.
If a crash interrupts the two renames, ``load_checkpoint`` finds ``.NAME.old`` and loads it,
so the previous complete checkpoint always stays loadable. The directory belongs to the
checkpoint: other files in it are dropped by the next save.
"""

from __future__ import annotations

import pickle
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from shepherd_phys.fileio import load_npz, read_json, save_npz_atomic, write_json_atomic

FORMAT = "shepherd-phys-checkpoint"
VERSION = 1
KINDS = ("bc", "ddpg", "al-irl")
_RESERVED = ("format", "version", "kind", "files")


@dataclass
class Checkpoint:
    """A loaded checkpoint: its kind, JSON metadata, state_dicts and array groups."""

    kind: str
    meta: dict[str, Any]
    tensors: dict[str, dict[str, Any]] = field(default_factory=dict)
    arrays: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)


def _old_path(directory: Path) -> Path:
    return directory.parent / f".{directory.name}.old"


def save_checkpoint(
    directory: str | Path,
    kind: str,
    meta: dict[str, Any],
    tensors: dict[str, dict[str, Any]],
    arrays: dict[str, dict[str, np.ndarray]] | None = None,
) -> Path:
    """Write a checkpoint into ``directory`` atomically (replacing any previous one)."""
    if kind not in KINDS:
        raise ValueError(f"unknown checkpoint kind {kind!r}; expected one of {KINDS}")
    clash = [key for key in _RESERVED if key in meta]
    if clash:
        raise ValueError(f"meta keys {clash} are reserved by the checkpoint format")
    arrays = arrays or {}
    directory = Path(directory)
    if directory.exists() and (not directory.is_dir() or (any(directory.iterdir()) and not has_checkpoint(directory))):
        raise ValueError(f"{directory} exists and is not a shepherd-phys checkpoint; refusing to replace it")
    directory.parent.mkdir(parents=True, exist_ok=True)
    old = _old_path(directory)
    if directory.exists() and old.exists():
        shutil.rmtree(old)  # leftover of a save that completed its renames
    tmp = Path(tempfile.mkdtemp(prefix=f".{directory.name}.tmp-", dir=directory.parent))
    try:
        tmp.chmod(0o755)  # mkdtemp's 0700 would make the checkpoint private to its writer
        for name, state in tensors.items():
            torch.save(state, tmp / f"{name}.pt")
        for name, group in arrays.items():
            save_npz_atomic(tmp / f"{name}.npz", **group)
        header = {"format": FORMAT, "version": VERSION, "kind": kind,
                  "files": {"tensors": sorted(tensors), "arrays": sorted(arrays)}}
        write_json_atomic(tmp / "checkpoint.json", {**header, **meta})
        if directory.exists():
            directory.rename(old)
        tmp.rename(directory)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    if old.exists():
        shutil.rmtree(old)
    return directory


def has_checkpoint(directory: str | Path) -> bool:
    """Whether ``directory`` (or its interrupted-swap fallback) holds a checkpoint.json."""
    directory = Path(directory)
    return (directory / "checkpoint.json").is_file() or (_old_path(directory) / "checkpoint.json").is_file()


def remove_checkpoint(directory: str | Path) -> None:
    """Delete the checkpoint in ``directory`` and its interrupted-swap fallback, if there is one."""
    directory = Path(directory)
    if has_checkpoint(directory):
        for path in (directory, _old_path(directory)):
            if path.exists():
                shutil.rmtree(path)


def _load_state(path: Path) -> dict[str, Any]:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise ValueError(f"{path}: listed in checkpoint.json but missing") from None
    except (pickle.UnpicklingError, RuntimeError, EOFError, OSError) as exc:
        # keep torch's reason, not its advice to retry with weights_only=False
        detail = str(exc).partition("WeightsUnpickler error:")[2].strip().split("\n")[0].split(". ")[0]
        reason = detail or type(exc).__name__
        raise ValueError(f"{path}: not a plain torch state_dict, refusing to unpickle it ({reason})") from exc
    if not isinstance(state, dict):
        raise ValueError(f"{path}: expected a state_dict (dict), got {type(state).__name__}")
    return state


def load_checkpoint(directory: str | Path, expected_kind: str | None = None) -> Checkpoint:
    """Load and validate a checkpoint; ``ValueError`` naming the offending file otherwise."""
    directory = Path(directory)
    if not (directory / "checkpoint.json").is_file() and (_old_path(directory) / "checkpoint.json").is_file():
        directory = _old_path(directory)  # a save was interrupted between its renames
    header_path = directory / "checkpoint.json"
    if not header_path.is_file():
        raise ValueError(f"{header_path}: missing; {directory} is not a shepherd-phys checkpoint")
    header = read_json(header_path)
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        got = header.get("format") if isinstance(header, dict) else type(header).__name__
        raise ValueError(f"{header_path}: format is {got!r}, expected {FORMAT!r}")
    if header.get("version") != VERSION:
        raise ValueError(f"{header_path}: unsupported version {header.get('version')!r} (expected {VERSION})")
    kind = header.get("kind")
    if kind not in KINDS:
        raise ValueError(f"{header_path}: unknown kind {kind!r}")
    if expected_kind is not None and kind != expected_kind:
        raise ValueError(f"{header_path}: checkpoint kind is {kind!r}, expected {expected_kind!r}")
    files = header.get("files")
    if not isinstance(files, dict) or not all(isinstance(files.get(k), list) for k in ("tensors", "arrays")):
        raise ValueError(f"{header_path}: missing or malformed 'files' listing")
    tensors = {name: _load_state(directory / f"{name}.pt") for name in files["tensors"]}
    arrays = {}
    for name in files["arrays"]:
        path = directory / f"{name}.npz"
        if not path.is_file():
            raise ValueError(f"{path}: listed in checkpoint.json but missing")
        arrays[name] = load_npz(path)
    meta = {key: value for key, value in header.items() if key not in _RESERVED}
    return Checkpoint(kind=kind, meta=meta, tensors=tensors, arrays=arrays)
