"""Checkpoint directories of plain files, written atomically and loaded without unpickling.

Layout of a checkpoint directory::

    checkpoint.json   {"format": "shepherd-phys-checkpoint", "version": 1, "kind": ...,
                       "files": {"tensors": [names], "arrays": [names]}, **meta}
    NAME.pt           one torch state_dict per entry of ``tensors`` (loaded weights_only=True)
    NAME.npz          one group of numpy arrays per entry of ``arrays`` (allow_pickle=False)

Atomicity: a save writes a complete sibling ``.NAME.tmpPID-*`` directory, moves the current
directory aside to ``.NAME.old``, renames the new one into place, then deletes the old one.
If a crash interrupts the two renames, ``load_checkpoint`` finds ``.NAME.old`` and loads it,
so the previous complete checkpoint always stays loadable; the next save removes temporary
directories left by processes that died. The directory belongs to the checkpoint: other
files in it are dropped by the next save. A symbolic link to a directory is followed (the
checkpoint goes into its target, the link stays); a symbolic link loop is refused
before any work. A save that runs out of room (a full disk) is one ``OSError`` naming the
checkpoint, whose previous version stays intact; its temporary directory is removed.

The world: ``env_config`` is the trained-in world as ``ShepherdConfig.to_dict`` holds it, every leaf
(so every ``--set`` of the run) and the preset; a field missing from an older checkpoint, written
before the field existed, takes its preset's default (``shepherd_phys.settings.stored_config``).

Validation: the kind is the caller's to name (``agents.registry`` knows which kinds exist; this
module imports nothing of it) and must be a plain name; ``validate_meta`` checks the
metadata (the ``env_config`` and ``network`` blocks, network and replay sizes within the
``MAX_*`` bounds) before anything is allocated from it; file names listed in ``files`` must be
plain names that stay inside the directory; tensors must be finite, on save and on load.
"""

from __future__ import annotations

import io
import pickle
import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from shepherd_phys.config import ShepherdConfig, check_real, is_int
from shepherd_phys.fileio import (
    MAX_NPZ_BYTES,
    NO_ROOM,
    check_writable_folder,
    check_zip_sizes,
    load_npz,
    read_json,
    remove_orphans,
    resolve_path,
    save_npz_atomic,
    temp_prefix,
    write_failure,
    write_json_atomic,
)
from shepherd_phys.settings import stored_config

FORMAT = "shepherd-phys-checkpoint"
VERSION = 1
_RESERVED = ("format", "version", "kind", "files")
REQUIRED_META = ("env_config", "network")
"""The JSON object blocks every checkpoint has (``env_config`` is null for an agent of a custom env;
the kinds' own loaders check the rest)."""
MAX_DIM = 1024
"""Largest observation or action dimension of a stored network."""
MAX_LAYERS = 8
"""Most hidden layers of a network."""
MAX_WIDTH = 1024
"""Widest hidden layer of a network (with MAX_LAYERS: at most ~8M parameters, 32 MB, per network)."""
MAX_BUFFER_SIZE = 5_000_000
"""Largest replay memory, in transitions (a few hundred MB)."""
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
_KIND = re.compile(r"[a-z][a-z0-9-]{0,31}")
LOGS = "logs"
"""The folder of a checkpoint that holds its run's learning curves and survives every save."""


def check_kind(kind: Any) -> str:
    """``kind`` if it is a plain kind name (lower-case letters, digits, dashes); ``ValueError`` otherwise."""
    if not isinstance(kind, str) or not _KIND.fullmatch(kind):
        raise ValueError(f"malformed checkpoint kind {kind!r}: expected a name like 'bc' or 'al-irl'")
    return kind


def check_hidden(hidden: Any, where: str) -> tuple[int, ...]:
    """``hidden`` as a tuple of ints if it is 1..MAX_LAYERS widths in 1..MAX_WIDTH; ``ValueError`` naming ``where`` if not."""
    if (
        not isinstance(hidden, (list, tuple))
        or not 1 <= len(hidden) <= MAX_LAYERS
        or not all(is_int(h) and 1 <= h <= MAX_WIDTH for h in hidden)
    ):
        raise ValueError(f"{where}: hidden must be 1 to {MAX_LAYERS} integer widths in 1..{MAX_WIDTH}, got {hidden!r}")
    return tuple(int(h) for h in hidden)


def check_buffer_size(size: Any, where: str) -> int:
    """``size`` as an int if it is an integer in 1..MAX_BUFFER_SIZE; ``ValueError`` naming ``where`` if not."""
    if not is_int(size) or not 1 <= size <= MAX_BUFFER_SIZE:
        raise ValueError(f"{where}: buffer_size must be an integer in 1..{MAX_BUFFER_SIZE}, got {size!r}")
    return int(size)


def validate_meta(meta: dict[str, Any], source: str) -> None:
    """Check a checkpoint's metadata before anything is built from it; ``ValueError`` naming ``source``."""
    missing = [
        key
        for key in REQUIRED_META
        if not isinstance(meta.get(key), dict) and not (key == "env_config" and key in meta and meta[key] is None)
    ]  # None: a custom env
    if missing:
        raise ValueError(
            f"{source}: missing or malformed blocks {missing} (every checkpoint needs "
            f"the JSON objects {list(REQUIRED_META)})"
        )
    network = meta["network"]
    for key in ("obs_dim", "act_dim"):
        if not is_int(network.get(key)) or not 1 <= network[key] <= MAX_DIM:
            raise ValueError(f"{source}: network.{key} must be an integer in 1..{MAX_DIM}, got {network.get(key)!r}")
    check_real(f"{source}: network.obs_scale", network.get("obs_scale"), lower=0.0, strict=True)
    config = meta.get("config") if isinstance(meta.get("config"), dict) else {}
    blocks = {
        "network": network,
        "ddpg_config": meta.get("ddpg_config"),
        "config": config,
        "config.ddpg": config.get("ddpg"),
        "config.bc": config.get("bc"),
    }
    for where, block in blocks.items():
        if not isinstance(block, dict):
            continue
        if "hidden" in block or where == "network":
            check_hidden(block.get("hidden"), f"{source}: {where}")
        if "buffer_size" in block:
            check_buffer_size(block["buffer_size"], f"{source}: {where}")


def _member(directory: Path, name: Any, suffix: str, header_path: Path) -> Path:
    """The file ``NAME.suffix`` of a ``files`` entry, refused unless it stays inside ``directory``."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(f"{header_path}: file entry {name!r} is not a plain name (letters, digits, _ . -)")
    path = directory / f"{name}{suffix}"
    if path.exists() and not path.resolve().is_relative_to(directory.resolve()):
        raise ValueError(f"{header_path}: {path.name} links outside the checkpoint folder")
    return path


def _check_finite(state: dict[str, Any], where: str) -> None:
    for key, value in state.items():
        if torch.is_tensor(value) and value.is_floating_point() and not bool(torch.isfinite(value).all()):
            raise ValueError(f"{where}: {key} holds NaN or infinite values (training diverged?)")


def checked_array(arrays: dict[str, np.ndarray], key: str, shape: tuple[int, ...], source: str | Path) -> np.ndarray:
    """``arrays[key]`` as finite float64 numbers of ``shape``; ``ValueError`` naming ``source`` and ``key``
    if it is missing, not numbers, of another shape, or holds NaN or infinite values."""
    if key not in arrays:
        raise ValueError(f"{source}: no array {key!r}")
    array = np.asarray(arrays[key])
    if array.dtype.kind not in "biuf" or array.shape != shape:
        raise ValueError(f"{source}: {key} is {array.dtype} {array.shape}, expected numbers of shape {shape}")
    with np.errstate(over="ignore"):
        array = array.astype(np.float64)
    if not np.isfinite(array).all():
        raise ValueError(f"{source}: {key} holds NaN or infinite values")
    return array


def check_fits(module: torch.nn.Module, state: Any, path: str | Path) -> None:
    """``ValueError`` naming ``path`` unless the state_dict ``state`` loads into ``module``: the same keys
    and shapes (``module`` is overwritten; pass a scratch copy)."""
    if not isinstance(state, dict):
        raise ValueError(f"{path}: missing, or not a state_dict")
    try:
        module.load_state_dict(state)
    except RuntimeError as exc:
        detail = " ".join(str(exc).split())
        raise ValueError(f"{path}: does not fit the checkpoint's network ({detail})") from None


def _real(directory: str | Path) -> Path:
    """``directory`` with symbolic links resolved; ``ValueError`` if a link on the way loops
    (``shepherd_phys.fileio.resolve_path``)."""
    return resolve_path(directory, "checkpoint folder")


def _save_state(state: dict[str, Any], path: Path) -> None:
    """``torch.save`` into memory, then one plain write to ``path``: a failed write is then an ``OSError``
    (torch's own file writer reports a short write as a ``RuntimeError``, "unexpected pos ...")."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    path.write_bytes(buffer.getbuffer())


def check_checkpoint_dir(directory: str | Path) -> Path:
    """The real path a checkpoint can be saved to at ``directory``; ``ValueError`` before any work if not.

    Refuses a file, a folder that is not a checkpoint and holds anything but a ``logs`` folder (a run
    that logged before its first save), and a parent that cannot be written.
    """
    real = _real(directory)
    if real.exists() and not real.is_dir():
        raise ValueError(f"checkpoint folder {directory} exists and is not a folder")
    if real.is_dir() and any(p.name != LOGS for p in real.iterdir()) and not has_checkpoint(real):
        raise ValueError(f"{directory} exists and is not a shepherd-phys checkpoint; refusing to replace it")
    check_writable_folder(real.parent, what=f"parent of checkpoint folder {directory}")
    return real


@dataclass
class Checkpoint:
    """A loaded checkpoint: its kind, JSON metadata, state_dicts and array groups."""

    kind: str
    meta: dict[str, Any]
    tensors: dict[str, dict[str, Any]] = field(default_factory=dict)
    arrays: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    header_path: Path = Path("checkpoint.json")
    """The ``checkpoint.json`` it was read from (named in errors)."""

    def env_config(self) -> ShepherdConfig:
        """The world it was trained in, fields it lacks taken from its preset's defaults; ``ValueError``
        naming the file if it is not a valid one."""
        if self.meta.get("env_config") is None:
            raise ValueError(f"{self.header_path}: no env_config (trained on a custom env)")
        try:
            return stored_config(self.meta["env_config"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise ValueError(f"{self.header_path}: invalid env_config ({exc})") from exc

    def check_sizes(self, obs_dim: int, act_dim: int, what: str) -> None:
        """``ValueError`` naming the checkpoint unless its network takes ``obs_dim`` numbers per observation
        and gives ``act_dim`` per action, those of ``what`` (``"demonstrations d.npz"``, ``"this world"``):
        one line before a mismatch fails deep in a matrix product."""
        network = self.meta["network"]
        if (network["obs_dim"], network["act_dim"]) != (obs_dim, act_dim):
            raise ValueError(
                f"{self.header_path}: its network takes {network['obs_dim']} numbers per observation and gives "
                f"{network['act_dim']} per action, but {what} has {obs_dim} and {act_dim} (another number of dogs?)"
            )


def _old_path(directory: Path) -> Path:
    return directory.parent / f".{directory.name}.old"


def save_checkpoint(
    directory: str | Path,
    kind: str,
    meta: dict[str, Any],
    tensors: dict[str, dict[str, Any]],
    arrays: dict[str, dict[str, np.ndarray]] | None = None,
) -> Path:
    """Write a checkpoint into ``directory`` atomically (replacing any previous one).

    A ``logs`` folder in the previous checkpoint (a run's learning curves, ``agents.logger``) is
    carried into the new one; open log files keep writing to it."""
    check_kind(kind)
    clash = [key for key in _RESERVED if key in meta]
    if clash:
        raise ValueError(f"meta keys {clash} are reserved by the checkpoint format")
    arrays = arrays or {}
    for name in (*tensors, *arrays):
        if not _NAME.fullmatch(name):
            raise ValueError(f"checkpoint file name {name!r} is not a plain name (letters, digits, _ . -)")
    for name, state in tensors.items():
        _check_finite(state, f"refusing to save {directory}: {name}.pt")
    directory = check_checkpoint_dir(directory)
    directory.parent.mkdir(parents=True, exist_ok=True)
    remove_orphans(directory.parent, directory.name)
    old = _old_path(directory)
    if directory.exists() and old.exists():
        shutil.rmtree(old)  # leftover of a save that completed its renames
    tmp = Path(tempfile.mkdtemp(prefix=temp_prefix(directory.name), dir=directory.parent))
    try:
        tmp.chmod(0o755)  # mkdtemp's 0700 would make the checkpoint private to its writer
        header = {
            "format": FORMAT,
            "version": VERSION,
            "kind": kind,
            "files": {"tensors": sorted(tensors), "arrays": sorted(arrays)},
        }
        try:
            for name, state in tensors.items():
                _save_state(state, tmp / f"{name}.pt")
            for name, group in arrays.items():
                save_npz_atomic(tmp / f"{name}.npz", **group)
            write_json_atomic(tmp / "checkpoint.json", {**header, **meta})
        except OSError as exc:
            if exc.errno not in NO_ROOM:
                raise
            kept = "the previous checkpoint is intact" if has_checkpoint(directory) else "nothing was saved"
            raise write_failure(exc, f"checkpoint {directory}", kept) from exc
        if directory.exists():
            directory.rename(old)
            if (old / LOGS).is_dir():
                (old / LOGS).rename(tmp / LOGS)
        tmp.rename(directory)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    if old.exists():
        shutil.rmtree(old)
    return directory


def has_checkpoint(directory: str | Path) -> bool:
    """Whether ``directory`` (or its interrupted-swap fallback) holds a checkpoint.json."""
    directory = _real(directory)
    return (directory / "checkpoint.json").is_file() or (_old_path(directory) / "checkpoint.json").is_file()


def remove_checkpoint(directory: str | Path) -> None:
    """Delete the checkpoint in ``directory`` and its interrupted-swap fallback, if there is one."""
    directory = _real(directory)
    if has_checkpoint(directory):
        for path in (directory, _old_path(directory)):
            if path.exists():
                shutil.rmtree(path)


def _load_state(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ValueError(f"{path}: listed in checkpoint.json but missing")
    try:
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as archive:
                check_zip_sizes(path, archive, MAX_NPZ_BYTES)
        state = torch.load(path, map_location="cpu", weights_only=True)
    except zipfile.BadZipFile as exc:
        raise ValueError(f"{path}: not a readable torch file ({exc})") from exc
    except (pickle.UnpicklingError, RuntimeError, EOFError, OSError) as exc:
        # keep torch's reason, not its advice to retry with weights_only=False
        detail = str(exc).partition("WeightsUnpickler error:")[2].strip().split("\n")[0].split(". ")[0]
        reason = detail or type(exc).__name__
        raise ValueError(f"{path}: not a plain torch state_dict, refusing to unpickle it ({reason})") from exc
    if not isinstance(state, dict):
        raise ValueError(f"{path}: expected a state_dict (dict), got {type(state).__name__}")
    _check_finite(state, str(path))
    return state


def load_checkpoint(directory: str | Path, expected_kind: str | None = None) -> Checkpoint:
    """Load and validate a checkpoint; ``ValueError`` naming the offending file otherwise."""
    directory = _real(directory)
    if not (directory / "checkpoint.json").is_file() and (_old_path(directory) / "checkpoint.json").is_file():
        directory = _old_path(directory)  # a save was interrupted between its renames
    header_path = directory / "checkpoint.json"
    if not header_path.is_file():
        raise ValueError(f"{header_path}: missing; {directory} is not a shepherd-phys checkpoint")
    _member(directory, "checkpoint", ".json", header_path)
    header = read_json(header_path)
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        got = header.get("format") if isinstance(header, dict) else type(header).__name__
        raise ValueError(f"{header_path}: format is {got!r}, expected {FORMAT!r}")
    if header.get("version") != VERSION:
        raise ValueError(f"{header_path}: unsupported version {header.get('version')!r} (expected {VERSION})")
    kind = header.get("kind")
    try:
        check_kind(kind)
    except ValueError as exc:
        raise ValueError(f"{header_path}: {exc}") from None
    if expected_kind is not None and kind != expected_kind:
        raise ValueError(f"{header_path}: checkpoint kind is {kind!r}, expected {expected_kind!r}")
    files = header.get("files")
    if not isinstance(files, dict) or not all(isinstance(files.get(k), list) for k in ("tensors", "arrays")):
        raise ValueError(f"{header_path}: missing or malformed 'files' listing")
    meta = {key: value for key, value in header.items() if key not in _RESERVED}
    validate_meta(meta, str(header_path))
    tensor_paths = {name: _member(directory, name, ".pt", header_path) for name in files["tensors"]}
    array_paths = {name: _member(directory, name, ".npz", header_path) for name in files["arrays"]}
    tensors = {name: _load_state(path) for name, path in tensor_paths.items()}
    arrays = {}
    for name, path in array_paths.items():
        if not path.is_file():
            raise ValueError(f"{path}: listed in checkpoint.json but missing")
        arrays[name] = load_npz(path)
    return Checkpoint(kind=kind, meta=meta, tensors=tensors, arrays=arrays, header_path=header_path)
