"""The batched vector environment: N copies stepped by Rust threads with the GIL released,
writing into preallocated numpy arrays."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core
from .env import NavEnv, check_seed, check_split, make_world

_INFO_KEYS = ("node", "goal", "shortest", "steps", "outcome")


class NavVectorEnv(VectorEnv):
    """``num_envs`` copies of a :class:`NavEnv` (same keyword arguments), stepped together by
    ``num_threads`` Rust threads.

    Autoreset follows Gymnasium's ``AutoresetMode.NEXT_STEP``: the step that ends an episode
    returns its last observation; that copy's next step ignores its action and returns the
    first observation of a new episode (reward 0, neither flag set, info outcome 0 = reset).

    ``reset(seed=s)`` seeds copy i with ``s + i`` (a list gives each copy its own), as
    ``SyncVectorEnv`` does, so copy i's stream is that of ``NavEnv.reset(seed=s + i)``.

    With ``copy=True`` (the default) observations are fresh arrays each step; ``copy=False``
    returns the preallocated buffers themselves, which the next step overwrites.

    info holds arrays by copy: ``node``, ``goal``, ``shortest``, ``steps``, ``outcome`` (0 reset,
    1 moved, 2 offroad, 3 goal) and ``success``, each with its ``_key`` mask.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, num_threads: int = 1, split: str = "train", copy: bool = True, **kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: expected a positive integer, got {num_envs!r}")
        if isinstance(num_threads, bool) or not isinstance(num_threads, (int, np.integer)) or num_threads < 1:
            raise ValueError(f"num_threads: expected a positive integer, got {num_threads!r}")
        kwargs.pop("render_mode", None)
        self.split = check_split(split)
        self.world = make_world(**kwargs)
        self.num_envs = int(num_envs)
        self.num_threads = int(num_threads)
        self.copy = bool(copy)
        h, w = self.world.obs_shape
        self.single_observation_space = spaces.Dict({"view": spaces.Box(0, 255, (h, w), np.uint8), "goal": spaces.Box(0, 255, (h, w), np.uint8)})
        self.single_action_space = spaces.Discrete(3)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._batch: _core.Batch | None = None

    def _new_batch(self, seeds: list[int]) -> None:
        self._batch = _core.Batch(self.world, seeds, self.split, min(self.num_threads, self.num_envs))
        # The batch's own arrays, which every reset and step fills in place.
        self._views, self._goals, self._rewards, self._terminated, self._truncated, info, self._success = self._batch.buffers()
        mask = np.ones(self.num_envs, np.bool_)
        # The observation and info dicts of copy=False: views of the buffers, built once.
        self._obs_views = {"view": self._views, "goal": self._goals}
        self._info_views = {k: info[j] for j, k in enumerate(_INFO_KEYS)}
        self._info_views["success"] = self._success
        for k in list(self._info_views):
            self._info_views["_" + k] = mask

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        if isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seed)}")
            seeds = [None if s is None else check_seed(s) for s in seed]
        elif seed is None:
            seeds = [None] * self.num_envs
        else:
            s = check_seed(seed)
            seeds = [(s + i) % 2**64 for i in range(self.num_envs)]
        # Gymnasium's own generator (used for unseeded copies) follows the first seed given.
        super().reset(seed=next((s for s in seeds if s is not None), None))
        if self._batch is None:
            self._new_batch([int(self.np_random.integers(0, 2**63)) if s is None else s for s in seeds])
        self._batch.reset(seeds)
        return self._obs(), self._infos()

    def step(self, actions):
        try:
            # The common case, an int64 array of one action per copy, goes straight to Rust,
            # which checks it; anything else is converted (or refused) below.
            self._batch.step(actions)
        except (AttributeError, TypeError, ValueError):
            self._batch_step_converted(actions)
        if self.copy:
            return self._obs(), self._rewards.copy(), self._terminated.copy(), self._truncated.copy(), self._infos()
        return self._obs_views, self._rewards, self._terminated, self._truncated, self._info_views

    def _batch_step_converted(self, actions) -> None:
        if self._batch is None:
            raise RuntimeError("step() before reset(): call reset() first")
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or a.dtype.kind not in "iu":
            raise ValueError(f"actions: expected {self.num_envs} integer actions in 0..3, got {a.dtype} array of shape {a.shape}")
        self._batch.step(np.ascontiguousarray(a, dtype=np.int64))

    def _obs(self) -> dict[str, np.ndarray]:
        if self.copy:
            return {"view": self._views.copy(), "goal": self._goals.copy()}
        return self._obs_views

    def _infos(self) -> dict[str, np.ndarray]:
        if not self.copy:
            return self._info_views
        return {k: (v if k.startswith("_") else v.copy()) for k, v in self._info_views.items()}


__all__ = ["NavVectorEnv", "NavEnv"]
