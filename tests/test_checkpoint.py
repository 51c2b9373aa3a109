"""Checkpoint directories: round-trip, atomic replacement, refusal of files that are not ours."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
import torch

from agents.checkpoint import has_checkpoint, load_checkpoint, save_checkpoint
from agents.rl.networks import Actor


def _save(directory, value: float = 0.0):
    actor = Actor(6, 2)
    torch.nn.init.constant_(actor.net[0].bias, value)
    meta = {"env_config": {"n": 1}, "network": actor.network_spec()}
    arrays = {"features": {"centres": np.full((3, 6), value, np.float32)}}
    save_checkpoint(directory, "bc", meta, {"actor": actor.state_dict()}, arrays)
    return actor


def test_round_trip(tmp_path):
    actor = _save(tmp_path / "ck", 0.5)
    ckpt = load_checkpoint(tmp_path / "ck", expected_kind="bc")
    assert ckpt.kind == "bc"
    assert ckpt.meta["network"]["hidden"] == [32, 16]
    assert ckpt.meta["env_config"] == {"n": 1}
    for key, value in actor.state_dict().items():
        assert torch.equal(ckpt.tensors["actor"][key], value)
    np.testing.assert_array_equal(ckpt.arrays["features"]["centres"], np.full((3, 6), 0.5, np.float32))


def test_save_replaces_and_leaves_no_temporaries(tmp_path):
    _save(tmp_path / "ck", 1.0)
    _save(tmp_path / "ck", 2.0)
    ckpt = load_checkpoint(tmp_path / "ck")
    assert float(ckpt.tensors["actor"]["net.0.bias"][0]) == 2.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck"]


def test_interrupted_swap_falls_back_to_previous(tmp_path):
    _save(tmp_path / "ck", 1.0)
    # simulate a crash after "move current aside" and before "rename new into place"
    (tmp_path / "ck").rename(tmp_path / ".ck.old")
    assert has_checkpoint(tmp_path / "ck")
    assert float(load_checkpoint(tmp_path / "ck").tensors["actor"]["net.0.bias"][0]) == 1.0
    _save(tmp_path / "ck", 3.0)  # the next save completes normally and cleans up
    assert float(load_checkpoint(tmp_path / "ck").tensors["actor"]["net.0.bias"][0]) == 3.0
    assert not (tmp_path / ".ck.old").exists()


def test_missing_header_refused(tmp_path):
    (tmp_path / "ck").mkdir()
    with pytest.raises(ValueError, match="checkpoint.json"):
        load_checkpoint(tmp_path / "ck")


@pytest.mark.parametrize(
    "header, message",
    [
        ({"format": "something-else", "version": 1, "kind": "bc"}, "format"),
        ({"format": "shepherd-phys-checkpoint", "version": 99, "kind": "bc"}, "version"),
        ({"format": "shepherd-phys-checkpoint", "version": 1, "kind": "../ppo"}, "malformed checkpoint kind"),
        ({"format": "shepherd-phys-checkpoint", "version": 1, "kind": ["bc"]}, "malformed checkpoint kind"),
        ({"format": "shepherd-phys-checkpoint", "version": 1, "kind": "bc"}, "files"),
    ],
)
def test_malformed_header_refused(tmp_path, header, message):
    _save(tmp_path / "ck")
    (tmp_path / "ck" / "checkpoint.json").write_text(json.dumps(header))
    with pytest.raises(ValueError, match=message) as info:
        load_checkpoint(tmp_path / "ck")
    assert "checkpoint.json" in str(info.value)


def test_invalid_json_refused(tmp_path):
    _save(tmp_path / "ck")
    (tmp_path / "ck" / "checkpoint.json").write_text("{not json")
    with pytest.raises(ValueError, match="checkpoint.json"):
        load_checkpoint(tmp_path / "ck")


def test_wrong_kind_refused(tmp_path):
    _save(tmp_path / "ck")
    with pytest.raises(ValueError, match="expected 'ddpg'"):
        load_checkpoint(tmp_path / "ck", expected_kind="ddpg")


class _Payload:
    """Stands in for an arbitrary pickled object (unpickling it could run code)."""

    def __reduce__(self):
        return (print, ("unpickled!",))


def test_pickled_payload_refused(tmp_path):
    _save(tmp_path / "ck")
    with open(tmp_path / "ck" / "actor.pt", "wb") as fh:
        torch.save({"net.0.weight": _Payload()}, fh)
    with pytest.raises(ValueError, match="actor.pt"):
        load_checkpoint(tmp_path / "ck")


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_raw_pickle_and_garbage_refused(tmp_path):
    _save(tmp_path / "ck")
    (tmp_path / "ck" / "actor.pt").write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(ValueError, match="actor.pt"):
        load_checkpoint(tmp_path / "ck")
    (tmp_path / "ck" / "actor.pt").write_bytes(b"\x00garbage")
    with pytest.raises(ValueError, match="actor.pt"):
        load_checkpoint(tmp_path / "ck")


def test_pickled_arrays_refused(tmp_path):
    _save(tmp_path / "ck")
    np.savez(tmp_path / "ck" / "features.npz", centres=np.array([{"x": 1}], dtype=object))
    with pytest.raises(ValueError, match="features.npz"):
        load_checkpoint(tmp_path / "ck")


def test_missing_listed_file_refused(tmp_path):
    _save(tmp_path / "ck")
    (tmp_path / "ck" / "actor.pt").unlink()
    with pytest.raises(ValueError, match="actor.pt"):
        load_checkpoint(tmp_path / "ck")


def test_reserved_meta_and_malformed_kind_refused_on_save(tmp_path):
    with pytest.raises(ValueError, match="reserved"):
        save_checkpoint(tmp_path / "ck", "bc", {"format": "x"}, {})
    with pytest.raises(ValueError, match="malformed checkpoint kind"):
        save_checkpoint(tmp_path / "ck", "PPO/x", {}, {})


def test_save_refuses_to_replace_a_folder_that_is_not_a_checkpoint(tmp_path):
    precious = tmp_path / "home"
    precious.mkdir()
    (precious / "thesis.txt").write_text("years of work")
    with pytest.raises(ValueError, match="not a shepherd-phys checkpoint"):
        _save(precious)
    assert (precious / "thesis.txt").read_text() == "years of work"
    (tmp_path / "empty").mkdir()
    _save(tmp_path / "empty")  # an empty folder is fine
    assert has_checkpoint(tmp_path / "empty")
