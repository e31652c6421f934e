"""The environment ids registered with Gymnasium on import."""

from __future__ import annotations

import gymnasium as gym

# id -> default keyword arguments (any of them can be overridden in gymnasium.make).
IDS: dict[str, dict] = {
    # The paper's world: Town 02, one picture per node.
    "navrl/Town02-v0": {},
    # The harder world of configs/harder.toml: 8 conditions per node for training and 8 others
    # for the unseen-condition test, the goal under a condition of its own, fog held out of
    # training, a quarter of the nodes never a goal in training.
    "navrl/Town02Harder-v0": {
        "appearance": "variants",
        "variants": 8,
        "goal_condition": "random",
        "held_out_families": ["fog"],
        "held_out_goals": 0.25,
    },
    # Town 02 with a fresh condition rendered at every step: no observation repeats.
    "navrl/Town02PerVisit-v0": {"appearance": "per_visit", "goal_condition": "random"},
    # A generated 4 x 4-block town; success scales with each pair's shortest path.
    "navrl/Generated-v0": {"map": "generate:4x4:seed=1", "success": "shortest_plus"},
}


def register_all() -> None:
    for env_id, defaults in IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="navworld.env:NavEnv",
            vector_entry_point="navworld.vector:NavVectorEnv",
            kwargs=dict(defaults),
            # The world truncates at env.max_episode_steps itself (the `max_steps` argument);
            # Gymnasium's TimeLimit would only duplicate it.
            max_episode_steps=None,
            disable_env_checker=False,
        )
