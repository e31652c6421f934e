"""The single Gymnasium environment and the keyword arguments every environment takes."""

from __future__ import annotations

import json
import math
import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core

# Keyword argument -> (configuration key, expected kind). The keys and their meaning are those
# of configs/default.toml ([env], [render], [protocol], run.seed).
ENV_KWARGS: dict[str, tuple[str, str]] = {
    "map": ("env.map", "str"),
    "image_height": ("env.image_height", "int"),
    "image_width": ("env.image_width", "int"),
    "step_reward": ("env.step_reward", "float"),
    "offroad_reward": ("env.offroad_reward", "float"),
    "goal_reward": ("env.goal_reward", "float"),
    "max_steps": ("env.max_episode_steps", "int"),
    "appearance": ("env.appearance", "str"),
    "variants": ("env.variants", "int"),
    "goal_condition": ("env.goal_condition", "str"),
    "held_out_families": ("env.held_out_families", "list[str]"),
    "held_out_goals": ("env.held_out_goals", "float"),
    "run_seed": ("run.seed", "int"),
    "render_seed": ("render.seed", "int"),
    "fov_deg": ("render.fov_deg", "float"),
    "camera_height_m": ("render.camera_height_m", "float"),
    "ground": ("render.ground", "str"),
    "resolution": ("render.resolution", "str"),
    "success": ("protocol.success", "str"),
    "success_below_actions": ("protocol.success_below_actions", "int"),
    "success_slack": ("protocol.success_slack", "int"),
}

# Values a string argument may take (checked here for a clear message; the world checks again).
_CHOICES = {
    "appearance": ("fixed", "variants", "per_visit"),
    "goal_condition": ("reference", "random"),
    "ground": ("exact", "interpolated"),
    "resolution": ("full", "half", "auto"),
    "success": ("below_actions", "shortest_plus"),
}

SPLITS = ("train", "unseen_conditions", "unseen_goals")

# info["outcome"] of each step, by the Rust outcome code.
OUTCOMES = ("reset", "moved", "offroad", "goal")


def _toml(arg: str, kind: str, value: Any) -> str:
    """The TOML literal of a keyword argument, after checking its Python type."""
    if kind == "str":
        if isinstance(value, os.PathLike):
            value = os.fspath(value)
        if not isinstance(value, str):
            raise TypeError(f"{arg}: expected a string, got {type(value).__name__} {value!r}")
        if arg in _CHOICES and value not in _CHOICES[arg]:
            raise ValueError(f"{arg}: expected one of {', '.join(map(repr, _CHOICES[arg]))}, got {value!r}")
        return json.dumps(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise TypeError(f"{arg}: expected an integer, got {type(value).__name__} {value!r}")
        if value < 0:
            raise ValueError(f"{arg}: expected a non-negative integer, got {value}")
        return str(int(value))
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise TypeError(f"{arg}: expected a number, got {type(value).__name__} {value!r}")
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if kind == "list[str]":
        if isinstance(value, str) or not isinstance(value, (list, tuple)) or not all(isinstance(x, str) for x in value):
            raise TypeError(f"{arg}: expected a list of strings, got {value!r}")
        return json.dumps(list(value))
    raise AssertionError(kind)


def make_world(obs: str = "pooled", downsample: int | None = None, **kwargs: Any) -> _core.World:
    """Loads a world from keyword arguments (see ``ENV_KWARGS``; the rest keep the defaults of
    configs/default.toml). ``obs="full"`` shows whole views (image_height x image_width),
    ``obs="pooled"`` the network's input (views averaged over ``downsample`` x ``downsample``
    blocks, 4 unless given). ``resolution="auto"`` (the default) shades drawn conditions at
    half resolution where ``downsample`` is even and in full elsewhere (whole views);
    ``"half"`` needs an even ``downsample``."""
    settings = []
    for arg, value in kwargs.items():
        if arg not in ENV_KWARGS:
            raise TypeError(f"unknown keyword argument {arg!r}; expected one of: obs, downsample, split, {', '.join(ENV_KWARGS)}")
        key, kind = ENV_KWARGS[arg]
        settings.append((arg, key, _toml(arg, kind, value)))
    if obs not in ("full", "pooled"):
        raise ValueError(f"obs: expected 'full' or 'pooled', got {obs!r}")
    if obs == "full":
        if downsample not in (None, 1):
            raise ValueError(f"downsample: only with obs='pooled' (obs='full' shows whole views), got {downsample!r}")
        downsample = 1
    elif downsample is None:
        downsample = 4
    elif isinstance(downsample, bool) or not isinstance(downsample, (int, np.integer)):
        raise TypeError(f"downsample: expected an integer, got {type(downsample).__name__} {downsample!r}")
    elif downsample < 1:
        raise ValueError(f"downsample: expected at least 1, got {downsample}")
    # "auto" is resolved by the observation's downsample in the world (`for_downsample`).
    if kwargs.get("resolution") == "half" and downsample % 2 == 1:
        raise ValueError(f"resolution: 'half' shades one value per 2x2 pixels and needs an even downsample, got {downsample}")
    return _core.World(settings, int(downsample))


def check_split(split: Any) -> str:
    if split not in SPLITS:
        raise ValueError(f"split: expected one of {', '.join(map(repr, SPLITS))}, got {split!r}")
    return split


def check_seed(seed: Any, arg: str = "seed") -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**64:
        raise TypeError(f"{arg}: expected an integer in [0, 2**64), got {seed!r}")
    return int(seed)


def info_dict(info: tuple) -> dict[str, Any]:
    node, goal, shortest, steps, outcome, success = info
    return {"node": node, "goal": goal, "shortest": shortest, "steps": steps, "outcome": OUTCOMES[outcome], "success": bool(success)}


class NavEnv(gym.Env):
    """Multi-goal navigation on a topological map: each episode starts at a random node with a
    random goal; the observation is the current view and the goal's view (grey levels).

    Actions: 0 left, 1 straight, 2 right. Rewards and the step limit are those of the world's
    configuration (-0.01 per action, -5 off the road, +10 at the goal, 20 actions by default).
    ``reset(seed=s)`` draws exactly the episodes of the Rust ``NavEnv::with_split(world,
    settings, s, split)``; later ``reset()`` calls continue that copy's stream.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, split: str = "train", render_mode: str | None = None, **kwargs: Any):
        self.split = check_split(split)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.world = make_world(**kwargs)
        self.world_kwargs = dict(kwargs)
        h, w = self.world.obs_shape
        view = spaces.Box(0, 255, (h, w), np.uint8)
        self.observation_space = spaces.Dict({"view": view, "goal": spaces.Box(0, 255, (h, w), np.uint8)})
        self.action_space = spaces.Discrete(3)
        self._env: _core.Env | None = None
        self._last: dict[str, np.ndarray] | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            seed = check_seed(seed)
        super().reset(seed=seed)
        if seed is not None:
            self._env = _core.Env(self.world, seed, self.split)
        elif self._env is None:
            # No seed yet: one drawn from Gymnasium's own entropy-seeded generator.
            self._env = _core.Env(self.world, int(self.np_random.integers(0, 2**63)), self.split)
        view, goal, info = self._env.reset(seed)
        self._last = {"view": view, "goal": goal}
        return self._last, info_dict(info)

    def step(self, action):
        if self._env is None:
            raise RuntimeError("step() before reset(): call reset() first")
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        if isinstance(action, bool) or not isinstance(action, (int, np.integer)):
            raise TypeError(f"action: expected an integer 0, 1 or 2, got {type(action).__name__} {action!r}")
        view, goal, reward, terminated, truncated, info = self._env.step(int(action))
        self._last = {"view": view, "goal": goal}
        return self._last, reward, terminated, truncated, info_dict(info)

    def render(self):
        """The current view beside the goal view, as an RGB array (grey levels)."""
        if self.render_mode != "rgb_array" or self._last is None:
            return None
        pair = np.concatenate([self._last["view"], self._last["goal"]], axis=1)
        return np.repeat(pair[:, :, None], 3, axis=2)
