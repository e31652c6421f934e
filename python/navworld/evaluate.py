"""The protocol's evaluation for a Python policy: the same (start, goal) pairs, pictures and
success rule the Rust agent's evaluation uses."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from . import _core
from .env import check_seed, check_split, info_dict, make_world


def evaluate(
    policy: Callable[[dict[str, np.ndarray]], int],
    env_kwargs: dict[str, Any] | None = None,
    episodes: int = 100,
    split: str = "train",
    run_seed: int | None = None,
    salt: int | None = None,
) -> dict[str, Any]:
    """Runs ``episodes`` evaluation episodes of ``policy`` (observation dict -> action 0..2).

    The evaluation's seed is ``eval_seed(run_seed, salt)`` as the Rust trainer derives it:
    ``salt`` is the training-episode count of a periodic evaluation, or ``None`` for the final
    test episodes (``test_salt()``); ``run_seed`` defaults to the world's ``run_seed`` (1) and
    also draws the held-out goals. Episode i uses the copy seeded ``episode i``'s seed, reset
    without a seed, exactly as the Rust evaluation does, so a policy that acts like the Rust
    agent's meets the same episodes.

    Returns ``success_rate``, ``mean_return``, ``mean_length`` and per-episode ``episodes``
    records (start, goal, shortest, actions, return, outcome, success).
    """
    kwargs = dict(env_kwargs or {})
    if run_seed is not None:
        kwargs["run_seed"] = check_seed(run_seed, "run_seed")
    split = check_split(split)
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes: expected a positive integer, got {episodes!r}")
    world = make_world(**kwargs)
    seed = _core.eval_seed(world.run_seed, _core.test_salt() if salt is None else check_seed(salt, "salt"))
    records = []
    for env in _core.Env.eval_envs(world, seed, int(episodes), split):
        view, goal, info = env.reset(None)
        start = info_dict(info)
        ret, done, last = 0.0, False, start
        while not done:
            action = policy({"view": view, "goal": goal})
            view, goal, reward, terminated, truncated, info = env.step(int(action))
            ret += reward
            done = terminated or truncated
            last = info_dict(info)
        records.append({
            "start": start["node"], "goal": start["goal"], "shortest": start["shortest"], "actions": last["steps"],
            "return": ret, "outcome": last["outcome"], "success": last["success"],
        })
    n = len(records)
    return {
        "success_rate": sum(r["success"] for r in records) / n,
        "mean_return": sum(r["return"] for r in records) / n,
        "mean_length": sum(r["actions"] for r in records) / n,
        "seed": seed,
        "split": split,
        "episodes": records,
    }
