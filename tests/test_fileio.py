"""Atomic writes and safe loads."""

import os

import numpy as np
import pytest

from shepherd_phys.fileio import atomic_path, load_npz, read_json, save_npz_atomic, write_json_atomic


def test_atomic_write_leaves_nothing_on_error_and_usual_permissions(tmp_path):
    target = tmp_path / "out.json"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")
    assert list(tmp_path.iterdir()) == []
    write_json_atomic(target, {"a": 1})
    assert read_json(target) == {"a": 1}
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_npz_round_trip_and_refusals(tmp_path):
    save_npz_atomic(tmp_path / "a.npz", x=np.arange(3))
    assert load_npz(tmp_path / "a.npz")["x"].tolist() == [0, 1, 2]
    np.save(tmp_path / "plain.npy", np.zeros(2))
    os.replace(tmp_path / "plain.npy", tmp_path / "plain.npz")
    (tmp_path / "text.npz").write_text("hello")
    np.savez(tmp_path / "pickled.npz", x=np.array([{"evil": 1}], dtype=object))
    for name, message in (("plain.npz", "not an .npz"), ("text.npz", "not an .npz"), ("pickled.npz", "pickled")):
        with pytest.raises(ValueError, match=message):
            load_npz(tmp_path / name)
    with pytest.raises(FileNotFoundError):
        load_npz(tmp_path / "missing.npz")
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(ValueError, match="not a valid JSON"):
        read_json(tmp_path / "bad.json")
