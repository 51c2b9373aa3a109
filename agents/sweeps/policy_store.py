"""A folder of trained policies that a sweep's cells share: each policy is trained once.

The ``transfer`` job evaluates one trained policy in several worlds (contacts on and off, ...),
one cell per world; every cell of one policy finds it here instead of training it again. An entry
is a folder named by the caller (``bc-<key>-seed3``) holding the checkpoint and ``key.json``, the
description of what it was trained from. An entry appears by one rename once its training is
complete, so a killed training leaves no entry (its half-written folder is removed by the next
attempt), and a lock file per entry makes a second worker wait for the first rather than train the
same policy twice. An entry whose ``key.json`` is not its description (edited, or from older code)
is trained again.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from shepherd_phys.fileio import read_json, write_json_atomic

KEY_FILE = "key.json"
MAX_KEY_BYTES = 1_000_000
"""Largest ``key.json`` read (a description is a few kilobytes)."""


def description_hash(description: Mapping[str, Any]) -> str:
    """A short stable hash of a JSON-able description, for entry names."""
    return hashlib.sha256(json.dumps(description, sort_keys=True).encode()).hexdigest()[:16]


def _matches(entry: Path, description: Mapping[str, Any]) -> bool:
    key = entry / KEY_FILE
    if entry.is_symlink() or not entry.is_dir() or key.is_symlink() or not key.is_file():
        return False
    try:
        stored = read_json(key, MAX_KEY_BYTES)
    except ValueError:  # too large, not UTF-8 or not JSON
        return False
    return stored == json.loads(json.dumps(description))


def _remove(path: Path) -> None:
    if path.is_symlink() or path.is_file():
        path.unlink()
    elif path.exists():
        shutil.rmtree(path)


def stored_policy(
    store: str | os.PathLike[str], name: str, description: Mapping[str, Any], train: Callable[[Path], None]
) -> tuple[Path, bool]:
    """The checkpoint folder of entry ``name`` of ``store``, trained by ``train(folder)`` unless an
    entry with this description is there already; also whether this call trained it."""
    if not name or "/" in name or name.startswith("."):
        raise ValueError(f"bad policy store entry name {name!r}")
    store = Path(store)
    store.mkdir(parents=True, exist_ok=True)
    entry, partial = store / name, store / f".partial-{name}"
    with open(store / f".{name}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, also if the process dies
        if _matches(entry, description):
            return entry / "checkpoint", False
        _remove(partial)
        partial.mkdir()
        train(partial / "checkpoint")
        write_json_atomic(partial / KEY_FILE, dict(description))
        _remove(entry)
        os.replace(partial, entry)
    return entry / "checkpoint", True
