"""Atomic file writes, output-path checks and safe loads, shared by every module that touches disk.

A write goes to a temporary file in the destination's folder and is renamed over the
destination only once complete, so a crash never leaves a half-written file behind. A
temporary name carries its writer's process id (``.NAME.tmpPID-XXXXXXXX``): the next write of
the same destination removes those whose process is gone. Writes through a symbolic link
update the link's target and keep the link (a link to nothing yet: the target is created); a
path through a symbolic link loop is refused (``resolve_path``) before anything is written. A write that fails for
want of room (a full disk, a quota, a file size limit) ends in one ``OSError`` naming the
destination, which stays as it was (``write_failure``).
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import re
import shutil
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format

MAX_NPZ_BYTES = 1 << 30
"""Largest total uncompressed size (declared in the zip directory) ``load_npz`` accepts: 1 GiB."""
MAX_JSON_BYTES = 64 << 20
"""Largest JSON document read: 64 MiB (a checkpoint's header holds a few kB to a few MB)."""
MAX_JSON_DEPTH = 32
"""Deepest nesting of lists and objects a JSON document may have (the project's own go 6 deep)."""
NO_ROOM = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})
"""Errors of a write that ran out of room: a full disk, a full quota, a file size limit."""


def resolve_path(path: str | os.PathLike[str], what: str) -> Path:
    """``path`` with symbolic links resolved (a link to a missing target resolves to the target);
    ``ValueError`` naming ``what`` if a link on the way loops, or a part of it cannot be looked up."""
    lexical = Path(path).absolute()
    existing = next((p for p in (lexical, *lexical.parents) if os.path.lexists(p)), None)
    if existing is not None:
        try:
            os.path.realpath(existing, strict=True)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise ValueError(f"{what} {path}: {existing} is a symbolic link loop") from None
            if exc.errno != errno.ENOENT:  # ENOENT: a link to a target yet to be written
                raise ValueError(f"{what} {path}: cannot resolve {existing} ({exc.strerror})") from None
    return Path(os.path.realpath(path))


def write_failure(exc: OSError, what: str, kept: str) -> OSError:
    """A one-line ``OSError`` (same errno) for a write of ``what`` that failed with ``exc``: the reason,
    the destination, and ``kept``, what survives (``"the previous checkpoint is intact"``)."""
    reason = os.strerror(exc.errno) if exc.errno else str(exc)
    error = OSError(f"{reason[:1].lower()}{reason[1:]} writing {what}; {kept}")
    error.errno = exc.errno
    return error


def temp_prefix(name: str) -> str:
    """Prefix of this process's temporary names for destination ``name``."""
    return f".{name}.tmp{os.getpid()}-"


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # exists (another user's) or cannot tell: keep its files
    return True


def remove_orphans(folder: Path, name: str, suffix: str = "") -> None:
    """Delete temporary files or folders for destination ``name`` left by processes that died.

    Only names of the ``temp_prefix`` form are touched, and never those of a live process.
    """
    pattern = re.compile(rf"\.{re.escape(name)}\.tmp(\d+)-[A-Za-z0-9_]+{re.escape(suffix)}")
    if not folder.is_dir():
        return
    for entry in folder.iterdir():
        match = pattern.fullmatch(entry.name)
        if match is None or int(match[1]) == os.getpid() or _process_alive(int(match[1])):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                entry.unlink()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` if the block succeeds.

    The temporary name keeps the destination's suffix, so writers that pick a format from
    the extension (OpenCV, ``np.savez``) behave as they would on the real name. A symbolic
    link at ``path`` is followed: its target is replaced, the link stays. Running out of room
    (``NO_ROOM``) in the block is one ``OSError`` naming ``path`` (``write_failure``).
    """
    path = resolve_path(path, "output file")
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_orphans(path.parent, path.stem, path.suffix)
    fd, tmp_name = tempfile.mkstemp(prefix=temp_prefix(path.stem), suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        try:
            yield tmp
        except OSError as exc:
            if exc.errno not in NO_ROOM:
                raise
            kept = f"the previous {path.name} is intact" if path.exists() else f"{path.name} was not written"
            raise write_failure(exc, str(path), kept) from exc
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; give the usual permissions
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _existing_ancestor(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path(".")


def check_writable_folder(path: str | os.PathLike[str], what: str = "output folder") -> Path:
    """``path`` (symlinks resolved) if a folder can be created or written there; else ``ValueError``
    (also for a symbolic link loop, ``resolve_path``)."""
    real = resolve_path(path, what)
    if real.exists() and not real.is_dir():
        raise ValueError(f"{what} {path} exists and is not a folder")
    ancestor = _existing_ancestor(real)
    if not ancestor.is_dir():
        raise ValueError(f"{what} {path}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {path}: {ancestor} is not writable")
    return real


def check_writable_file(path: str | os.PathLike[str], suffix: str, what: str = "output file") -> Path:
    """``path`` (symlinks resolved) if a regular ``suffix`` file can be written there; else ``ValueError``.

    Refuses another extension, a folder or a device at ``path``, and a parent that cannot be
    created or written (the atomic write renames a temporary file in that folder).
    """
    real = resolve_path(path, what)
    if Path(path).suffix.lower() != suffix or real.suffix.lower() != suffix:
        raise ValueError(f"{what} {path} must be a {suffix} file")
    if real.exists() and not real.is_file():
        raise ValueError(f"{what} {path} exists and is not a regular file")
    check_writable_folder(real.parent, what=f"folder of {what} {path}")
    return real


def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n", encoding="utf-8")


def json_depth(value: Any) -> int:
    """How deep lists and objects nest in a parsed JSON ``value`` (0 for a number or string)."""
    deepest, level = 0, [(value, 0)]
    while level:
        item, depth = level.pop()
        if isinstance(item, (dict, list)):
            deepest = max(deepest, depth + 1)
            level.extend((child, depth + 1) for child in (item.values() if isinstance(item, dict) else item))
    return deepest


def parse_json(text: str, source: str, valid: str = "valid JSON") -> Any:
    """Parse JSON ``text``; ``ValueError`` naming ``source`` (``"SOURCE: not {valid} (why)"``) if it is not
    valid JSON, holds an integer too long to read, is longer than ``MAX_JSON_BYTES`` characters or nests
    deeper than ``MAX_JSON_DEPTH``."""
    if len(text) > MAX_JSON_BYTES:
        raise ValueError(f"{source}: not {valid} ({len(text)} characters, more than the limit of {MAX_JSON_BYTES})")
    too_deep = f"{source}: not {valid} (lists and objects nested more than {MAX_JSON_DEPTH} deep)"
    try:
        value = json.loads(text)
    except RecursionError:
        raise ValueError(too_deep) from None
    except ValueError as exc:  # JSONDecodeError, and integers past Python's digit limit
        raise ValueError(f"{source}: not {valid} ({exc})") from exc
    if json_depth(value) > MAX_JSON_DEPTH:
        raise ValueError(too_deep)
    return value


def read_json(path: str | os.PathLike[str], max_bytes: int = MAX_JSON_BYTES) -> Any:
    """Read a JSON file (``parse_json``); ``ValueError`` naming the file if it is not a regular file of at
    most ``max_bytes`` bytes holding valid JSON."""
    path = Path(path)
    if path.exists() and not path.is_file():
        raise ValueError(f"{path}: not a regular file")
    size = path.stat().st_size
    if size > max_bytes:
        raise ValueError(f"{path}: {size} bytes, more than the limit of {max_bytes} for a JSON file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a valid JSON file ({exc})") from exc
    return parse_json(text, str(path), "a valid JSON file")


def save_npz_atomic(path: str | os.PathLike[str], **arrays: np.ndarray) -> None:
    """Save arrays to an uncompressed ``.npz``, atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)


def check_zip_sizes(path: Path, archive: zipfile.ZipFile, max_bytes: int) -> None:
    """Refuse an archive whose members declare more than ``max_bytes`` uncompressed in total.

    ``zipfile`` never inflates a member past its declared size, so this bounds what reading it costs.
    """
    total = sum(info.file_size for info in archive.infolist())
    if total > max_bytes:
        raise ValueError(f"{path}: declares {total} bytes uncompressed, more than the limit of {max_bytes}")


def _check_npy_header(path: Path, archive: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
    """Read one member's ``.npy`` header (not its data) and check it against the member's size."""
    with archive.open(info) as fp:
        try:
            version = npy_format.read_magic(fp)
            readers = {(1, 0): npy_format.read_array_header_1_0, (2, 0): npy_format.read_array_header_2_0}
            if version not in readers:
                raise ValueError(f"unsupported .npy version {version}")
            shape, _, dtype = readers[version](fp)
        except ValueError as exc:
            raise ValueError(f"{path}: member {info.filename} has no valid .npy header ({exc})") from exc
        data_bytes = info.file_size - fp.tell()
    if dtype.hasobject:
        raise ValueError(f"{path}: refusing to load pickled (object) data in {info.filename}")
    declared = math.prod(shape) * dtype.itemsize
    if declared != data_bytes:
        raise ValueError(
            f"{path}: member {info.filename} declares shape {shape} of {dtype} ({declared} bytes) "
            f"but holds {data_bytes} bytes"
        )


def load_npz(path: str | os.PathLike[str], max_bytes: int = MAX_NPZ_BYTES) -> dict[str, np.ndarray]:
    """Load every array of an ``.npz`` without unpickling anything.

    Before reading any data it checks the declared sizes: the zip directory's uncompressed
    sizes against ``max_bytes``, and each member's ``.npy`` header (shape and dtype) against
    its size. Raises ``ValueError`` naming the file when it is not an ``.npz`` archive, holds
    object (pickled) arrays or members that are not arrays, or fails these checks.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path}: not an .npz archive")
    try:
        with zipfile.ZipFile(path) as archive:
            check_zip_sizes(path, archive, max_bytes)
            for info in archive.infolist():
                if not info.filename.endswith(".npy"):
                    raise ValueError(f"{path}: member {info.filename!r} is not an .npy array")
                _check_npy_header(path, archive, info)
            with np.load(path, allow_pickle=False) as data:
                return {key: data[key] for key in data.files}
    except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError) as exc:
        raise ValueError(f"{path}: not a readable .npz archive ({exc})") from exc
