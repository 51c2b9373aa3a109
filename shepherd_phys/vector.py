"""``ShepherdPhys-v0`` as a natively batched Gymnasium vector env: B paddocks stepped at once.

``gymnasium.make_vec("ShepherdPhys-v0", num_envs=B, vectorization_mode="vector_entry_point",
**overrides)`` returns a :class:`ShepherdVectorEnv`. The Strömbom rule, the observations and
the rewards are computed once per step for all B paddocks with the same functions the single
env calls (``shepherd_phys.env`` and ``shepherd_phys.strombom``, on arrays with a leading env
axis); each paddock keeps its own pymunk space (reset by the single env's own ``reset``),
its bodies written and read in bulk by direct chipmunk calls, so sub-env ``i`` plays exactly
the episode a :class:`~shepherd_phys.env.ShepherdEnv` plays with the same seed and actions.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from shepherd_phys.config import ShepherdConfig, check_int
from shepherd_phys.env import (
    ShepherdEnv,
    check_action,
    check_seed,
    dog_velocity,
    episode_end,
    gcm_distance,
    herd_velocities,
    observation,
    progress_reward,
)
from shepherd_phys.strombom import Neighbours, as_complex, as_xy
from shepherd_phys.world import CONTACT_KINDS, World, outside_paddock

_KINDS = tuple(CONTACT_KINDS.values())
MAX_ENVS = 4096
"""Most paddocks one batched env holds. A default paddock costs about 350 KiB (measured over 1,000),
so 4,096 are about 1.4 GiB: a config that asks for millions is refused by name here and in the
configs that size a batched env, not by the memory allocator halfway through."""


class _Spaces:
    """The sub-envs' pymunk worlds, each bound to its rows of the batch's arrays: it reads
    desired velocities from ``velocities`` (B, records, 2), one record per body
    ``pymunk.batch`` visits (the static body's last), and writes positions to ``positions``
    (B, N + 1, 2); ``step`` advances some of them by one env step."""

    def __init__(self, num_envs: int, world: World, positions: np.ndarray) -> None:
        self.velocities = np.zeros((num_envs, world.n_records, 2))
        self.positions = positions
        self.counts = np.zeros((num_envs, len(world.contact_kinds)), dtype=np.int64)
        self._worlds: list[World] = [world] * num_envs
        self._size = world.cfg.task.paddock_size

    def attach(self, i: int, world: World) -> None:
        """Step ``world`` as sub-env ``i`` from now on."""
        world.bind(self.velocities[i], self.positions[i])
        self._worlds[i] = world

    def step(self, envs: list[int]) -> None:
        """Advance the worlds of sub-envs ``envs`` as ``World.step`` does, read their positions
        into ``positions`` and their contact counts into ``counts``."""
        worlds = [self._worlds[i] for i in envs]
        for world in worlds:
            world.advance()
        if outside_paddock(self.positions.reshape(-1, 2), self._size):  # World.step's wall check, all at once
            for k in np.flatnonzero(outside_paddock(self.positions[envs], self._size)):
                worlds[k].put_back_inside()
        self.counts[envs] = [world.contact_counts for world in worlds]


class ShepherdVectorEnv(VectorEnv):
    """B independent ``ShepherdPhys-v0`` paddocks stepped as one batch.

    Spaces are the single env's, batched: actions ``(B, 2)`` float32 in [-1, 1], observations
    ``(B, 6)`` float32. ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (or ``s[i]`` for a
    list), as Gymnasium's ``SyncVectorEnv`` does; ``options={"reset_mask": mask}`` resets only
    the sub-envs ``mask`` selects (the others carry on, a pending autoreset included).

    Autoreset is ``NEXT_STEP`` (declared in ``metadata``): the step after a sub-env terminates
    or truncates resets it (from its own generator, as a single env's ``reset()`` without a
    seed would), ignores its action and returns its first observation with reward 0 and
    ``terminated = truncated = False``. ``pause(mask)`` stops stepping sub-envs until they
    are reset (``paused`` says which), for rollouts whose paddocks run out of episodes.

    Actions, seeds and ``step`` before ``reset`` are refused as the single env refuses them
    (``shepherd_phys.env.check_action``, ``check_seed``), with the same messages.

    ``info`` holds, per sub-env, the single env's keys as arrays (``success``,
    ``gcm_distance``, ``steps``, and ``contacts`` per kind), each with its ``_key`` mask.
    ``render()`` draws sub-env 0.

    Arguments: ``num_envs``, then what :class:`~shepherd_phys.env.ShepherdEnv` takes:
    ``config``, ``render_mode``, ``preset`` and any config field by name.
    """

    metadata = {
        "render_modes": ShepherdEnv.metadata["render_modes"],
        "render_fps": ShepherdEnv.metadata["render_fps"],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        config: ShepherdConfig | None = None,
        render_mode: str | None = None,
        preset: str | None = None,
        **overrides: Any,
    ) -> None:
        num_envs = check_int("num_envs", num_envs, 1, MAX_ENVS)
        first = ShepherdEnv(config, render_mode=render_mode, preset=preset, **overrides)
        # Each sub-env resets itself (start state, fresh pymunk world, its generator); the
        # batch then steps their worlds with its own arrays (the sub-envs' own state goes stale).
        self._envs = [first] + [ShepherdEnv(first.config) for _ in range(num_envs - 1)]
        self.config = cfg = first.config
        if cfg.dog.n_dogs != 1:
            raise ValueError(
                f"ShepherdVectorEnv steps one dog per paddock, got n_dogs={cfg.dog.n_dogs}; "
                f"use ShepherdEnv or shepherd_phys.parallel_env"
            )
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.single_action_space = first.action_space
        self.single_observation_space = first.observation_space
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.target = first.target
        self._target_z = complex(*cfg.task.target)
        n = self._n = cfg.sheep.n_sheep
        self._neighbours = Neighbours(cfg)
        self._pos = np.zeros((num_envs, n + 1, 2))
        self._z = as_complex(self._pos)  # (B, N + 1), the same memory as _pos
        self._heading = np.zeros((num_envs, n), dtype=np.complex128)
        self._draws = np.zeros((num_envs, 2, n))
        self._distance = np.zeros(num_envs)
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._autoreset = np.zeros(num_envs, dtype=np.bool_)
        self._was_reset = False  # step before the first reset is refused (a masked one counts)
        self.paused = np.zeros(num_envs, dtype=np.bool_)
        self._worlds: list[World] = [env.world for env in self._envs]
        self._spaces = _Spaces(num_envs, first.world, self._pos)
        self._draw = [env.np_random.random for env in self._envs]
        self._draw_rows = list(self._draws)
        self.success = np.zeros(num_envs, dtype=np.bool_)
        self.last_reward = np.zeros(num_envs)
        self.episode_return = np.zeros(num_envs)
        self._view = _FirstEnv(self) if render_mode is not None else None

    # -- state views ------------------------------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        """Every body's position (B, N + 1, 2), the sheep first, the dog last; a copy."""
        return self._pos.copy()

    @property
    def sheep_positions(self) -> np.ndarray:
        """Sheep positions (B, N, 2), a copy."""
        return self._pos[:, : self._n].copy()

    @property
    def dog_positions(self) -> np.ndarray:
        """Dog positions (B, 2), a copy."""
        return self._pos[:, self._n].copy()

    @property
    def sheep_headings(self) -> np.ndarray:
        """Each sheep's previous heading (B, N, 2) as unit vectors, a copy."""
        return as_xy(self._heading).copy()

    @property
    def worlds(self) -> list[World]:
        """Each sub-env's pymunk world, for users who study contacts."""
        return list(self._worlds)

    @property
    def gcms(self) -> np.ndarray:
        """Each flock's global centre of mass (B, 2), as the single env's ``gcm``."""
        gcm, _ = gcm_distance(self._z[:, : self._n], self._target_z)
        return np.stack((gcm.real, gcm.imag), axis=-1)

    # -- gymnasium API ------------------------------------------------------------------------
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = [check_seed(s) for s in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed list must have num_envs = {self.num_envs} entries, got {len(seeds)}")
            seed = None
        else:
            seed = check_seed(seed)
            seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        super().reset(seed=seed)  # the batch's own generator
        options = dict(options or {})
        mask = self._reset_mask(options.pop("reset_mask", None))
        for i in np.flatnonzero(mask).tolist():
            self._reset_env(i, seeds[i], options or None)
        self._autoreset[mask] = False
        self._was_reset = True
        self.paused = self.paused & ~mask
        _, self._distance = gcm_distance(self._z[:, : self._n], self._target_z)  # unchanged where not reset
        self.success = np.where(mask, False, self.success)
        self.last_reward = np.where(mask, 0.0, self.last_reward)
        self.episode_return = np.where(mask, 0.0, self.episode_return)
        return self._observation(), self._info()

    def _reset_mask(self, mask: Any) -> np.ndarray:
        """``options["reset_mask"]`` as Gymnasium's ``SyncVectorEnv`` takes it (a bool array, one
        entry per sub-env, at least one True), or every sub-env when absent."""
        if mask is None:
            return np.ones(self.num_envs, dtype=np.bool_)
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got {mask!r}")
        if not mask.any():
            raise ValueError("options['reset_mask'] must select at least one sub-env")
        return mask

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._was_reset:
            raise RuntimeError("Cannot call step() before reset()")
        actions = np.asarray(check_action(actions, (self.num_envs, 2), "actions"), dtype=np.float64)
        n, task = self._n, self.config.task
        paused = self.paused
        resetting = self._autoreset & ~paused
        stepping = np.flatnonzero(~(self._autoreset | paused)).tolist()
        draw, rows = self._draw, self._draw_rows
        for i in stepping:  # sheep_draws(rng, n, out=row), without the call in between
            draw[i](out=rows[i])
        dog = dog_velocity(actions[:, 0], actions[:, 1], self.config.dog.speed)
        heading, velocities = herd_velocities(self._z, self._heading, dog, self.config, self._neighbours, self._draws)
        self._heading = np.where(paused[:, None], self._heading, heading) if paused.any() else heading
        spaces = self._spaces
        spaces.velocities[:, : n + 1] = as_xy(velocities)
        if stepping:
            spaces.step(stepping)
        self._steps += ~paused
        for i in np.flatnonzero(resetting).tolist():
            self._reset_env(i, None, None)
        _, distance = gcm_distance(self._z[:, :n], self._target_z)
        reward = progress_reward(distance, self._distance, task.success_radius)
        terminated, truncated = episode_end(distance, self._steps, task)
        quiet = resetting | paused
        reward[quiet] = 0.0
        terminated[quiet] = False
        truncated[quiet] = False
        self._distance = distance
        self._autoreset = terminated | truncated | (self._autoreset & paused)
        self.success = np.where(paused, self.success, terminated)
        self.last_reward = np.where(paused, self.last_reward, reward)
        self.episode_return = np.where(resetting, 0.0, self.episode_return + reward)
        if self._view is not None and not quiet[0]:
            self._view.record()
        return self._observation(), reward, terminated, truncated, self._info()

    def pause(self, mask: np.ndarray) -> None:
        """Stop stepping the sub-envs ``mask`` selects (a bool array (B,), or sub-env indices in
        [0, B)), until a reset of them: a paused sub-env keeps its state, draws nothing from its
        generator and does not autoreset; ``step`` returns its last observation with reward 0
        and ``terminated = truncated = False``. For rollouts of a fixed number of episodes,
        whose paddocks run out of work one by one."""
        b = self.num_envs
        try:
            values = np.asarray(mask)
        except (ValueError, TypeError):  # ragged sequences
            values = np.asarray(None)
        if values.dtype == np.bool_ and values.shape == (b,):
            selected = values
        elif (
            values.ndim <= 1
            and (values.dtype.kind in "iu" or values.size == 0)
            and np.all((values >= 0) & (values < b))
        ):
            selected = np.zeros(b, dtype=np.bool_)
            selected[values.astype(np.intp)] = True
        else:
            raise ValueError(f"pause() takes a bool array of shape ({b},) or sub-env indices in [0, {b}), got {mask!r}")
        self.paused = self.paused | selected

    def render(self) -> np.ndarray | None:
        """Sub-env 0 as the single env draws itself."""
        if self._view is None:
            return self._envs[0].render()  # no render_mode: warns as the single env does
        return self._view.draw()

    def close_extras(self, **kwargs: Any) -> None:
        for env in self._envs:
            env.close()

    # -- helpers ------------------------------------------------------------------------------
    def _reset_env(self, i: int, seed: int | None, options: dict[str, Any] | None) -> None:
        """Reset sub-env ``i`` through the single env and take over its start state."""
        env = self._envs[i]
        env.reset(seed=seed, options=options)
        self._pos[i, : self._n] = env.sheep_positions
        self._pos[i, self._n] = env.dog_position
        self._heading[i] = as_complex(env.sheep_headings)
        self._worlds[i] = env.world
        self._spaces.attach(i, env.world)
        self._draw[i] = env.np_random.random
        self._spaces.counts[i] = env.world.contact_counts
        self._steps[i] = 0
        if i == 0 and self._view is not None:
            self._view.restart()

    def _observation(self) -> np.ndarray:
        return observation(self._z[:, : self._n], self._z[:, self._n], self._target_z)

    def _info(self) -> dict[str, Any]:
        every = np.ones(self.num_envs, dtype=np.bool_)
        contacts: dict[str, Any] = {}
        for kind, counts in zip(_KINDS, self._spaces.counts.T):
            contacts[kind], contacts[f"_{kind}"] = counts.copy(), every.copy()
        return {
            "success": self.success.copy(),
            "_success": every.copy(),
            "gcm_distance": self._distance.copy(),
            "_gcm_distance": every.copy(),
            "steps": self._steps.copy(),
            "_steps": every.copy(),
            "contacts": contacts,
            "_contacts": every,
        }


class _FirstEnv:
    """Sub-env 0 seen as the renderer sees a single env, with its dog and GCM trails."""

    def __init__(self, vec: ShepherdVectorEnv) -> None:
        self._vec = vec
        self._renderer: Any = None
        self.target = vec.target
        self.dog_trail: list[np.ndarray] = []
        self.gcm_trail: list[np.ndarray] = []

    def restart(self) -> None:
        self.dog_trail = [self.dog_position.copy()]
        self.gcm_trail = [self.gcm]

    def record(self) -> None:
        self.dog_trail.append(self.dog_position.copy())
        self.gcm_trail.append(self.gcm)

    def draw(self) -> np.ndarray:
        if self._renderer is None:
            from shepherd_phys.render import Renderer

            self._renderer = Renderer(self._vec.config)
        return self._renderer.draw(self)

    @property
    def sheep_positions(self) -> np.ndarray:
        return self._vec._pos[0, : self._vec._n]

    @property
    def dog_position(self) -> np.ndarray:
        return self._vec._pos[0, self._vec._n]

    @property
    def gcm(self) -> np.ndarray:
        gcm, _ = gcm_distance(self._vec._z[0, : self._vec._n], self._vec._target_z)
        return np.array((gcm.real, gcm.imag))

    @property
    def step_count(self) -> int:
        return int(self._vec._steps[0])

    @property
    def last_reward(self) -> float:
        return float(self._vec.last_reward[0])

    @property
    def episode_return(self) -> float:
        return float(self._vec.episode_return[0])

    @property
    def success(self) -> bool:
        return bool(self._vec.success[0])
