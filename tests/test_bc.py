"""Behavioural cloning fits a small dataset and saves a loadable "bc" checkpoint."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import torch

from agents.bc import BCConfig, load_bc_actor_state, save_bc, train_bc
from agents.checkpoint import load_checkpoint
from agents.demonstrations import Demonstrations


def _demos(n_episodes: int = 4, t: int = 100) -> Demonstrations:
    rng = np.random.default_rng(0)
    eps = []
    for i in range(n_episodes):
        obs = rng.uniform(-100, 100, size=(t + 1, 6)).astype(np.float32)
        act = np.tanh(-obs[:-1, :2] / 50.0).astype(np.float32)  # a smooth "steer home" rule
        eps.append(SimpleNamespace(observations=obs, actions=act, rewards=np.zeros(t, np.float32), seed=i, success=True))
    return Demonstrations.from_episodes(eps, {"task": {}}, "synthetic")


def test_bc_fits_small_dataset_and_round_trips(tmp_path) -> None:
    demos = _demos()
    cfg = BCConfig(epochs=60, seed=1)
    result = train_bc(demos, cfg, progress=False)
    assert result.losses.shape == (60,)
    assert result.losses[-1] < 0.1 * result.losses[0]
    states, actions = demos.state_action_pairs()
    with torch.no_grad():
        pred = result.actor(torch.as_tensor(states)).numpy()
    assert np.mean((pred - actions) ** 2) < 0.01
    save_bc(tmp_path / "bc", result, cfg, demos)
    ckpt = load_checkpoint(tmp_path / "bc", expected_kind="bc")
    np.testing.assert_allclose(ckpt.arrays["loss_curve"]["train_loss"], result.losses)
    assert ckpt.meta["network"]["hidden"] == [32, 16]
    state = load_bc_actor_state(tmp_path / "bc")
    for key, value in result.actor.state_dict().items():
        torch.testing.assert_close(state[key], value)
