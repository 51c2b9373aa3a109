"""Bad files: declared sizes, demonstrations, checkpoint metadata and paths, symlinks, orphans."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from numpy.lib import format as npy_format

from agents.checkpoint import MAX_BUFFER_SIZE, MAX_WIDTH, has_checkpoint, load_checkpoint, save_checkpoint
from agents.data.demonstrations import Demonstrations, append_episode
from agents.rl.ddpg import DDPG, DDPGConfig
from agents.rl.networks import Actor
from shepherd_cli.main import main
from shepherd_phys.config import make_config
from shepherd_phys.fileio import MAX_NPZ_BYTES, atomic_path, load_npz

CONFIG = make_config(max_steps=5)


def _demo_arrays(t: int = 4) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    meta = {"format": "shepherd-phys-demos", "version": 1, "env_config": CONFIG.to_dict(), "policy": "strombom"}
    return {
        "observations": rng.normal(size=(t + 1, 6)).astype(np.float32),
        "actions": rng.uniform(-1, 1, size=(t, 2)).astype(np.float32),
        "rewards": rng.normal(size=t).astype(np.float32),
        "episode_lengths": np.array([t], np.int64),
        "seeds": np.array([0], np.int64),
        "successes": np.array([True]),
        "metadata": np.array(json.dumps(meta)),
    }


def _npy_header(shape: tuple[int, ...], descr: str = "<f4") -> bytes:
    buf = io.BytesIO()
    npy_format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": shape})
    return buf.getvalue()


# -- declared sizes ----------------------------------------------------------------------


def test_npz_whose_header_declares_more_than_it_holds_is_refused_without_allocating(tmp_path):
    path = tmp_path / "huge.npz"
    with zipfile.ZipFile(path, "w") as archive:  # a 10^14 x 6 observations array in 24 bytes
        archive.writestr("observations.npy", _npy_header((10**14, 6)) + b"\0" * 24)
    with pytest.raises(ValueError, match=r"declares shape \(100000000000000, 6\).*holds 24 bytes"):
        load_npz(path)
    with pytest.raises(ValueError, match="huge.npz"):
        Demonstrations.load(path)


def test_compressed_npz_that_would_expand_past_the_limit_is_refused_before_inflating(tmp_path):
    path = tmp_path / "bomb.npz"
    size = 32 * 2**20
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive, archive.open("observations.npy", "w") as member:
        member.write(_npy_header((size // 4,)))
        chunk = bytes(2**20)
        for _ in range(size // len(chunk)):
            member.write(chunk)
    assert path.stat().st_size < size / 100
    with pytest.raises(ValueError, match=r"declares \d+ bytes uncompressed, more than the limit of 1048576"):
        load_npz(path, max_bytes=2**20)
    assert load_npz(path)["observations"].shape == (size // 4,)  # within the default limit
    assert MAX_NPZ_BYTES < 2_400_000_000  # the 2.4 GB file is over the default limit


@pytest.mark.parametrize(
    "member, content, message",
    [
        ("notes.txt", b"hello", "not an .npy array"),
        ("x.npy", b"\x93NUMPY garbage", "no valid .npy header"),
        ("x.npy", _npy_header((2,), "|O") + b"\0" * 16, "pickled"),
        ("x.npy", _npy_header((3,)) + b"\0" * 4, r"declares shape \(3,\)"),
    ],
)
def test_npz_members_that_are_not_plain_arrays_are_refused(tmp_path, member, content, message):
    path = tmp_path / "bad.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr(member, content)
    with pytest.raises(ValueError, match=message):
        load_npz(path)


# -- demonstrations -----------------------------------------------------------------------


def _save_raw(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    np.savez(path, **arrays)
    return path


def test_episode_lengths_whose_sum_wraps_round_are_refused(tmp_path):
    arrays = _demo_arrays(t=4)
    lengths = np.array([2**62] * 4 + [4], np.int64)
    assert int(lengths.sum()) == 4  # int64 wraps round to the true number of actions
    arrays.update(
        episode_lengths=lengths,
        seeds=np.arange(5, dtype=np.int64),
        successes=np.zeros(5, bool),
        observations=np.zeros((9, 6), np.float32),
    )
    with pytest.raises(ValueError, match="episode_lengths must lie in 1..4"):
        Demonstrations.load(_save_raw(tmp_path / "wrap.npz", arrays))


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("actions", 1e30, r"action space \[-1, 1\]"),
        ("actions", 1.5, r"action space \[-1, 1\]"),
        ("actions", np.nan, "non-finite"),
        ("observations", np.inf, "non-finite"),
        ("rewards", np.nan, "non-finite"),
        ("seeds", -1, "seeds must be >= 0"),
    ],
)
def test_out_of_space_or_non_finite_values_are_refused_on_load_and_on_append(tmp_path, key, value, message):
    arrays = _demo_arrays()
    arrays[key] = arrays[key].copy()
    arrays[key].flat[0] = value
    with pytest.raises(ValueError, match=message):
        Demonstrations.load(_save_raw(tmp_path / "bad.npz", arrays))
    if key == "seeds":
        return
    episode = _episode(**{key: arrays[key]}) if key != "observations" else _episode(observations=arrays[key])
    good = tmp_path / "good.npz"
    append_episode(good, _episode(), CONFIG, "strombom")
    before = good.read_bytes()
    with pytest.raises(ValueError, match=message):
        append_episode(good, episode, CONFIG, "strombom")
    assert good.read_bytes() == before


def _episode(**overrides):
    arrays = _demo_arrays()
    fields = {
        "observations": arrays["observations"],
        "actions": arrays["actions"],
        "rewards": arrays["rewards"],
        "seed": 0,
        "success": True,
    }
    return SimpleNamespace(**{**fields, **overrides})


@pytest.mark.parametrize("obstacles", [[{"kind": "segment"}], [{"kind": "blob"}], [5], "none"])
def test_bad_env_config_in_a_demonstrations_file_is_a_value_error_naming_it(tmp_path, obstacles):
    arrays = _demo_arrays()
    meta = json.loads(str(arrays["metadata"]))
    meta["env_config"]["task"]["obstacles"] = obstacles
    arrays["metadata"] = np.array(json.dumps(meta))
    path = _save_raw(tmp_path / "obst.npz", arrays)
    with pytest.raises(ValueError, match="obst.npz.*env_config"):
        Demonstrations.load(path)


def test_appending_to_a_symlinked_demonstrations_file_updates_its_target(tmp_path):
    target = tmp_path / "store" / "demos.npz"
    target.parent.mkdir()
    append_episode(target, _episode(), CONFIG, "strombom")
    link = tmp_path / "demos.npz"
    link.symlink_to(target)
    assert append_episode(link, _episode(seed=1), CONFIG, "strombom") == 2
    assert link.is_symlink() and Demonstrations.load(target).seeds.tolist() == [0, 1]


# -- checkpoints --------------------------------------------------------------------------


def _checkpoint(directory: Path, **meta_changes) -> Path:
    actor = Actor(6, 2)
    meta = {"env_config": CONFIG.to_dict(), "network": actor.network_spec(), "config": {"epochs": 1}}
    meta.update(meta_changes)
    save_checkpoint(directory, "bc", meta, {"actor": actor.state_dict()})
    return directory


def _tamper(directory: Path, change) -> None:
    header = json.loads((directory / "checkpoint.json").read_text())
    change(header)
    (directory / "checkpoint.json").write_text(json.dumps(header))


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda h: h["network"].update(hidden=[10**9]), f"hidden must be .* in 1..{MAX_WIDTH}"),
        (lambda h: h["network"].update(hidden="32"), "hidden must be"),
        (lambda h: h["network"].update(hidden=[]), "hidden must be"),
        (lambda h: h["network"].update(hidden=[32.5]), "hidden must be"),
        (lambda h: h["network"].pop("obs_dim"), "network.obs_dim"),
        (lambda h: h["network"].update(act_dim=True), "network.act_dim"),
        (lambda h: h["network"].update(obs_scale=float("nan")), "obs_scale"),
        (lambda h: h.pop("env_config"), "env_config"),
        (lambda h: h.pop("network"), "network"),
        (lambda h: h.update(config={"ddpg": {"buffer_size": 10**13}}), f"buffer_size must be .* 1..{MAX_BUFFER_SIZE}"),
        (lambda h: h.update(ddpg_config={"buffer_size": 1e5}), "buffer_size must be"),
        (lambda h: h.update(config={"bc": {"hidden": [0]}}), "config.bc: hidden"),
    ],
)
def test_tampered_checkpoint_metadata_is_refused_before_allocation(tmp_path, change, message):
    directory = _checkpoint(tmp_path / "ck")
    _tamper(directory, change)
    with pytest.raises(ValueError, match=message) as info:
        load_checkpoint(directory)
    assert "checkpoint.json" in str(info.value)


@pytest.mark.parametrize("spec", ["bc", "ddpg"])
def test_tampered_checkpoint_through_the_cli_is_one_line_and_exit_2(tmp_path, capsys, spec):
    directory = tmp_path / "ck"
    if spec == "bc":
        _checkpoint(directory)
    else:
        DDPG(make_config(n_sheep=2, max_steps=5), DDPGConfig(buffer_size=10)).save(directory)
    key = "network" if spec == "bc" else "ddpg_config"
    _tamper(directory, lambda h: h[key].update(hidden=[10**6, 10**6], buffer_size=10**13))
    assert main(["evaluate", "--policy", f"{spec}:{directory}", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "checkpoint.json" in err and "Traceback" not in err
    if spec == "ddpg":
        assert main(["train", "ddpg", "--out", str(directory), "--resume", "--steps", "10"]) == 2


def test_bad_env_config_in_a_checkpoint_is_a_value_error_naming_it(tmp_path, capsys):
    directory = _checkpoint(tmp_path / "ck")
    _tamper(directory, lambda h: h["env_config"]["task"].update(obstacles=[{"kind": "segment"}]))
    with pytest.raises(ValueError, match="checkpoint.json: invalid env_config"):
        load_checkpoint(directory).env_config()
    assert main(["evaluate", "--policy", f"bc:{directory}", "--episodes", "1"]) == 2
    assert "invalid env_config" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["../outside", "/etc/passwd", "sub/actor", ".hidden", "", 7])
def test_file_entries_outside_the_checkpoint_folder_are_refused(tmp_path, name):
    directory = _checkpoint(tmp_path / "ck")
    torch.save(Actor(6, 2).state_dict(), tmp_path / "outside.pt")
    _tamper(directory, lambda h: h["files"]["tensors"].append(name))
    with pytest.raises(ValueError, match="not a plain name"):
        load_checkpoint(directory)


def test_symlinks_out_of_the_checkpoint_folder_are_refused(tmp_path):
    directory = _checkpoint(tmp_path / "ck")
    torch.save(Actor(6, 2).state_dict(), tmp_path / "elsewhere.pt")
    (directory / "actor.pt").unlink()
    (directory / "actor.pt").symlink_to(tmp_path / "elsewhere.pt")
    with pytest.raises(ValueError, match="links outside the checkpoint folder"):
        load_checkpoint(directory)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_tensors_are_never_saved_nor_loaded(tmp_path, bad):
    actor = Actor(6, 2)
    state = actor.state_dict()
    state["net.0.weight"][0, 0] = bad
    meta = {"env_config": CONFIG.to_dict(), "network": actor.network_spec()}
    with pytest.raises(ValueError, match="actor.pt: net.0.weight holds NaN or infinite"):
        save_checkpoint(tmp_path / "ck", "bc", meta, {"actor": state})
    assert list(tmp_path.iterdir()) == []
    good = _checkpoint(tmp_path / "good")
    torch.save(state, good / "actor.pt")
    with pytest.raises(ValueError, match="net.0.weight holds NaN or infinite"):
        load_checkpoint(good)


def test_bc_with_a_diverging_learning_rate_exits_2_without_a_checkpoint(tmp_path, capsys):
    demos = tmp_path / "d.npz"
    assert main(["demos", "--episodes", "1", "--out", str(demos), "--max-steps", "20", "--sheep", "3"]) == 0
    assert (
        main(
            [
                "train",
                "bc",
                "--demos",
                str(demos),
                "--out",
                str(tmp_path / "bc"),
                "--lr",
                "1e30",
                "--epochs",
                "3",
                "--no-progress",
            ]
        )
        == 2
    )
    assert "BCConfig.lr must be finite and in (0, 1] (a real number), got 1e+30" in capsys.readouterr().err
    assert not has_checkpoint(tmp_path / "bc")


# -- paths: symlinks and orphans -----------------------------------------------------------


def test_checkpoint_out_given_as_a_symlink_saves_into_its_target(tmp_path):
    target = tmp_path / "real"
    link = tmp_path / "link"
    link.symlink_to(target, target_is_directory=True)
    _checkpoint(link)
    _checkpoint(link)  # a second save replaces the first through the link
    assert link.is_symlink() and (target / "checkpoint.json").is_file()
    assert has_checkpoint(link) and load_checkpoint(link).kind == "bc"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]


def test_train_ddpg_into_a_symlinked_out_resumes(tmp_path):
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "real", target_is_directory=True)
    common = ["--sheep", "2", "--max-steps", "10"]
    assert main(["train", "ddpg", "--out", str(link), "--steps", "20", *common]) == 0
    assert main(["train", "ddpg", "--out", str(link), "--steps", "40", "--resume"]) == 0
    assert link.is_symlink() and load_checkpoint(link).meta["counters"]["global_step"] == 40


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_next_save_removes_temporaries_of_dead_writers_only(tmp_path):
    dead, alive = _dead_pid(), os.getppid()
    orphans = [tmp_path / f".ck.tmp{dead}-abc123", tmp_path / f".demos.tmp{dead}-x_y9.npz"]
    orphans[0].mkdir()
    (orphans[0] / "actor.pt").write_bytes(b"half")
    orphans[1].write_bytes(b"half")
    kept = [
        tmp_path / f".ck.tmp{alive}-live01",
        tmp_path / f".demos.tmp{alive}-live02.npz",
        tmp_path / f".other.tmp{dead}-zzz.npz",
        tmp_path / "ck.tmp-notours",
    ]
    kept[0].mkdir()
    for path in kept[1:]:
        path.write_bytes(b"someone else's")
    _checkpoint(tmp_path / "ck")
    with atomic_path(tmp_path / "demos.npz") as tmp:
        tmp.write_bytes(b"done")
    assert not any(p.exists() for p in orphans)
    assert all(p.exists() for p in kept)
