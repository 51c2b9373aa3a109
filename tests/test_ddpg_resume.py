"""``train ddpg --resume`` at N = 50 ends exactly where an uninterrupted run ends."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from agents.checkpoint import load_checkpoint
from shepherd_cli.main import main

COMMON = ["--sheep", "50", "--max-steps", "20", "--seed", "3"]
TOTAL = 1304  # learning_starts is 1000: the last 304 env steps (38 batch steps of 8 paddocks) each do an update


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("full") / "ck"
    assert main(["train", "ddpg", "--out", str(out), "--steps", str(TOTAL), *COMMON]) == 0
    return out


# 8 paddocks step together: 1120 env steps end an episode in each (140 batch steps, max-steps 20, no
# success that early); 1112 stop in the middle of one.
@pytest.mark.parametrize("stop", [1120, 1112])
def test_resume_equals_an_uninterrupted_run(uninterrupted, tmp_path, stop):
    out = tmp_path / "ck"
    assert main(["train", "ddpg", "--out", str(out), "--steps", str(stop), *COMMON]) == 0
    assert main(["train", "ddpg", "--out", str(out), "--steps", str(TOTAL), "--resume"]) == 0
    full, resumed = load_checkpoint(uninterrupted), load_checkpoint(out)
    assert full.meta["counters"] == resumed.meta["counters"]
    assert full.meta["counters"]["updates"] == TOTAL - 1000
    for key in ("episode_returns", "episode_lengths", "episode_successes"):
        assert full.meta["train_log"][key] == resumed.meta["train_log"][key]
    assert full.meta["rng"] == resumed.meta["rng"]
    assert full.tensors.keys() == resumed.tensors.keys()
    for name, state in full.tensors.items():
        for key, value in state.items():
            assert torch.equal(value, resumed.tensors[name][key]), (name, key)
    for key, value in full.arrays["replay"].items():
        assert (value == resumed.arrays["replay"][key]).all(), key
