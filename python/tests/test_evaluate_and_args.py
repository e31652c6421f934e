import gymnasium as gym
import numpy as np
import pytest

import navworld
from conftest import SMALL


def test_evaluate_uses_the_protocols_seeds_and_pairs():
    seen = []

    def policy(obs):
        seen.append(obs["view"].shape)
        return 1

    r = navworld.evaluate(policy, dict(SMALL), episodes=20)
    assert r["seed"] == navworld.eval_seed(1, navworld.test_salt()) == (1 * 7919 + 2**63 - 1) % 2**64
    assert len(r["episodes"]) == 20 and 0.0 <= r["success_rate"] <= 1.0
    # Episode i is the copy seeded eval_seed * 1_000_003 + i, reset without a seed.
    world = navworld.make_world(**SMALL)
    for i, ep in enumerate(r["episodes"]):
        env = navworld.NavEnv(**SMALL)
        _, info = env.reset(seed=(r["seed"] * 1_000_003 + i) % 2**64)
        assert (ep["start"], ep["goal"]) == (info["node"], info["goal"])
    assert r == navworld.evaluate(policy, dict(SMALL), episodes=20)
    other = navworld.evaluate(policy, dict(SMALL), episodes=20, salt=100)
    assert other["seed"] == 7919 + 100 and other["episodes"] != r["episodes"]
    assert world.nodes == 32


def test_evaluate_scores_a_shortest_path_policy_as_successful():
    # An oracle that reads the node from a side channel: walks the shortest route (BFS over the
    # map as the environment reports it) and so succeeds on every pair under the paper's rule.
    env_kw = dict(SMALL)
    probe = navworld.NavEnv(**env_kw)
    nodes = probe.world.nodes
    nxt = {}
    from navworld import _core
    for s in range(nodes):
        for a in range(3):
            e = _core.Env(probe.world, 0, "train")
            # Find a reset that starts at s.
            for seed in range(400):
                v, g, info = e.reset(seed)
                if info[0] == s:
                    break
            else:
                continue
            out = e.step(a)
            nxt[(s, a)] = out[5][0] if out[5][4] != 2 else None
    state = {}

    def oracle_for(start, goal):
        from collections import deque
        prev = {start: None}
        q = deque([start])
        while q:
            u = q.popleft()
            for a in range(3):
                v = nxt.get((u, a))
                if v is not None and v not in prev:
                    prev[v] = (u, a)
                    q.append(v)
        path, u = [], goal
        while prev[u] is not None:
            u, a = prev[u]
            path.append(a)
        return path[::-1]

    # The policy sees only pixels; the oracle keys the route by the views it has been shown.
    r0 = navworld.evaluate(lambda o: 1, env_kw, episodes=30)
    routes = iter([oracle_for(e["start"], e["goal"]) for e in r0["episodes"]])
    plan = []

    def policy(obs):
        nonlocal plan
        if not plan:
            plan = list(next(routes))
        return plan.pop(0)

    r = navworld.evaluate(policy, env_kw, episodes=30)
    assert r["success_rate"] == 1.0
    assert all(e["actions"] == e["shortest"] for e in r["episodes"])
    assert r["mean_return"] > 9.0


@pytest.mark.parametrize(
    "kwargs,exc,words",
    [
        ({"appearance": "sometimes"}, ValueError, "appearance"),
        ({"variants": "8"}, TypeError, "variants: expected an integer"),
        ({"variants": 0}, ValueError, "variants: must be 1..=256"),
        ({"image_height": 8}, ValueError, "image_height: must be 16..=4096"),
        ({"held_out_goals": 1.5}, ValueError, "held_out_goals"),
        ({"held_out_families": ["snow"]}, ValueError, "held_out_families: `snow` is not a condition family"),
        ({"held_out_families": "fog"}, TypeError, "held_out_families: expected a list of strings"),
        ({"fov_deg": 200.0}, ValueError, "fov_deg: must be between 1 and 179"),
        ({"ground": "fast"}, ValueError, "ground: expected one of 'exact', 'interpolated'"),
        ({"resolution": "quarter"}, ValueError, "resolution: expected one of 'full', 'half', 'auto'"),
        ({"map": "generate:1x9"}, ValueError, "map"),
        ({"map": "/nonexistent/map.toml"}, ValueError, "map"),
        ({"map": 3}, TypeError, "map: expected a string"),
        ({"obs": "tiny"}, ValueError, "obs"),
        ({"downsample": 0}, ValueError, "downsample"),
        ({"downsample": 100}, ValueError, "downsample: must be 1..="),
        ({"obs": "full", "downsample": 4}, ValueError, "downsample"),
        ({"obs": "full", "resolution": "half"}, ValueError, "resolution: 'half' shades one value per 2x2 pixels and needs an even downsample, got 1"),
        ({"split": "test"}, ValueError, "split"),
        ({"colour": True}, TypeError, "unknown keyword argument 'colour'"),
        ({"max_steps": True}, TypeError, "max_steps"),
        ({"step_reward": float("nan")}, ValueError, "step_reward: must be a finite number"),
        ({"success_below_actions": 0}, ValueError, "success_below_actions: must be at least 1"),
    ],
)
def test_bad_arguments_raise_and_name_the_argument(kwargs, exc, words):
    with pytest.raises(exc, match=words.replace("(", r"\(").replace(".", r"\.").replace("*", r"\*")):
        navworld.NavEnv(**kwargs)


def test_bad_step_arguments():
    env = navworld.NavEnv(**SMALL)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action: expected 0"):
        env.step(3)
    with pytest.raises(TypeError, match="action"):
        env.step("left")
    with pytest.raises(TypeError, match="seed"):
        env.reset(seed=-1)
    vec = navworld.NavVectorEnv(num_envs=2, **SMALL)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step([0, 0])
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="actions: expected 2"):
        vec.step([0, 1, 2])
    with pytest.raises(ValueError, match="action: expected 0"):
        vec.step([0, 7])
    with pytest.raises(ValueError, match="seed: expected 2 seeds"):
        vec.reset(seed=[1])
    for bad in ({"num_envs": 0}, {"num_threads": 0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            navworld.NavVectorEnv(**bad, **SMALL)
    with pytest.raises(ValueError, match="episodes"):
        navworld.evaluate(lambda o: 0, dict(SMALL), episodes=0)
