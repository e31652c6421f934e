import subprocess

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import navworld
from conftest import SMALL


@pytest.mark.parametrize("env_id", sorted(navworld.IDS))
def test_check_env_on_every_registered_id(env_id):
    env = gym.make(env_id, **SMALL)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs["view"].shape == obs["goal"].shape == (8, 20)
    assert env.action_space == gym.spaces.Discrete(3)
    assert set(info) == {"node", "goal", "shortest", "steps", "outcome", "success"}


def test_full_and_pooled_observation_sizes():
    full = navworld.NavEnv(obs="full")
    assert full.observation_space["view"].shape == (256, 691)
    assert full.reset(seed=1)[0]["view"].shape == (256, 691)
    pooled = navworld.NavEnv()
    assert pooled.observation_space["view"].shape == (64, 172)
    assert navworld.NavEnv(obs="pooled", downsample=8).observation_space["goal"].shape == (32, 86)
    # The pooled view is the block mean of the full one (round half up).
    v = full.reset(seed=3)[0]["view"].astype(np.int64)
    p = pooled.reset(seed=3)[0]["view"]
    means = v[: 64 * 4, : 172 * 4].reshape(64, 4, 172, 4).sum(axis=(1, 3))
    assert np.array_equal((means + 8) // 16, p)


def rollout(env, seed, actions):
    out = []
    obs, info = env.reset(seed=seed)
    out.append((obs["view"].tobytes(), obs["goal"].tobytes(), info["node"], info["goal"]))
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs["view"].tobytes(), obs["goal"].tobytes(), r, term, trunc, info["node"], info["outcome"]))
        if term or trunc:
            obs, info = env.reset()
            out.append((obs["view"].tobytes(), obs["goal"].tobytes(), info["node"], info["goal"]))
    return out


@pytest.mark.parametrize("kw", [{}, {"appearance": "per_visit", "goal_condition": "random"}])
def test_same_seed_same_episodes(kw):
    actions = [1, 1, 0, 2, 1, 1, 2, 0, 1, 1] * 3
    a = rollout(navworld.NavEnv(**SMALL, **kw), 11, actions)
    b = rollout(navworld.NavEnv(**SMALL, **kw), 11, actions)
    assert a == b
    c = rollout(navworld.NavEnv(**SMALL, **kw), 12, actions)
    assert a != c


def python_trace(env, seed, actions):
    """The lines the Rust trace example prints, made from the Python environment."""
    lines = []
    obs, info = env.reset(seed=seed)
    h = lambda o: (f"{navworld.view_hash(o['view'].tobytes()):016x}", f"{navworld.view_hash(o['goal'].tobytes()):016x}")
    lines.append(("reset", info["node"], info["goal"], info["shortest"], *h(obs)))
    done = False
    for a in actions:
        if done:
            obs, info = env.reset()
            lines.append(("reset", info["node"], info["goal"], info["shortest"], *h(obs)))
            done = False
            continue
        obs, r, term, trunc, info = env.step(a)
        lines.append(("step", info["node"], info["goal"], np.float32(r), int(term), int(trunc), navworld.OUTCOMES.index(info["outcome"]), int(info["success"]), *h(obs)))
        done = term or trunc
    return lines


def parse_rust(text):
    lines = []
    for line in text.strip().splitlines():
        f = line.split()
        if f[0] == "reset":
            lines.append(("reset", int(f[1]), int(f[2]), int(f[3]), f[4], f[5]))
        else:
            lines.append(("step", int(f[1]), int(f[2]), np.float32(f[3]), *map(int, f[4:8]), f[8], f[9]))
    return lines


@pytest.mark.parametrize(
    "case",
    [
        dict(obs="full", kw={}, sets=[], downsample=1, split="train"),
        dict(obs="pooled", kw=dict(SMALL, appearance="per_visit", goal_condition="random"), sets=["env.image_height=32", "env.image_width=80", "env.appearance=per_visit", "env.goal_condition=random"], downsample=4, split="train"),
        dict(obs="pooled", kw=dict(SMALL, appearance="variants", held_out_families=["fog"], held_out_goals=0.25), sets=["env.image_height=32", "env.image_width=80", "env.appearance=variants", 'env.held_out_families=["fog"]', "env.held_out_goals=0.25"], downsample=2, split="unseen_conditions"),
    ],
    ids=["full-fixed", "pooled-per_visit", "variants-unseen_conditions"],
)
def test_python_env_gives_the_rust_envs_bytes(trace_bin, case):
    seed, actions = 29, [1, 2, 1, 1, 0, 1, 1, 2, 1, 1, 1, 0, 0, 1, 2, 2, 1, 1, 1, 0] * 2
    cmd = [str(trace_bin), "--seed", str(seed), "--actions", ",".join(map(str, actions)), "--downsample", str(case["downsample"]), "--split", case["split"]]
    for s in case["sets"]:
        cmd += ["--set", s]
    rust = parse_rust(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    kw = dict(case["kw"])
    if case["obs"] == "pooled":
        kw["downsample"] = case["downsample"]
    env = navworld.NavEnv(obs=case["obs"], split=case["split"], **kw)
    py = python_trace(env, seed, actions)
    assert len(rust) == len(py) == len(actions) + 1
    for i, (r, p) in enumerate(zip(rust, py)):
        assert r == p, f"line {i}: rust {r} python {p}"
    assert any(l[0] == "reset" for l in rust[1:]), "the trace crosses an episode end"


def test_splits_draw_held_out_goals_and_conditions():
    kw = dict(SMALL, appearance="variants", goal_condition="random", held_out_families=["fog"], held_out_goals=0.25)
    train = navworld.NavEnv(split="train", **kw)
    held = set(train.world.held_out_goals)
    assert 0 < len(held) < train.world.nodes
    unseen = navworld.NavEnv(split="unseen_goals", **kw)
    train_goals, unseen_goals = set(), set()
    for s in range(60):
        train_goals.add(train.reset(seed=s)[1]["goal"])
        unseen_goals.add(unseen.reset(seed=s)[1]["goal"])
    assert train_goals.isdisjoint(held)
    assert unseen_goals <= held and len(unseen_goals) > 1
    # Unseen conditions show other pictures of the same pair than training's.
    cond = navworld.NavEnv(split="unseen_conditions", **kw)
    differ = 0
    for s in range(10):
        a, ia = train.reset(seed=s)
        b, ib = cond.reset(seed=s)
        assert (ia["node"], ia["goal"]) == (ib["node"], ib["goal"])
        differ += not np.array_equal(a["view"], b["view"])
    assert differ == 10


def test_step_limit_truncates_and_offroad_terminates():
    env = navworld.NavEnv(max_steps=3, **SMALL)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(500):
        _, r, term, trunc, info = env.step(int(rng.integers(3)))
        if trunc:
            assert info["steps"] == 3 and not term and info["outcome"] == "moved"
            seen.add("truncated")
        if term:
            assert info["outcome"] in ("offroad", "goal")
            seen.add(info["outcome"])
        if term or trunc:
            env.reset()
    assert {"truncated", "offroad"} <= seen
    with pytest.raises(RuntimeError, match="call reset"):
        env.reset(seed=1)
        while True:
            _, _, term, trunc, _ = env.step(0)
            if term or trunc:
                env.step(0)


def test_reward_values_and_success_rule_are_arguments():
    env = navworld.NavEnv(step_reward=-1.0, offroad_reward=-2.0, goal_reward=3.0, success="shortest_plus", success_slack=0, **SMALL)
    assert env.world.success_rule == "goal within shortest path + 0 actions"
    env.reset(seed=0)
    rewards = set()
    for t in range(300):
        _, r, term, trunc, _ = env.step(t % 3)
        rewards.add(round(r, 4))
        if term or trunc:
            env.reset()
    assert rewards <= {-1.0, -3.0, 2.0} and -3.0 in rewards and -1.0 in rewards


def test_generated_and_planner_maps(tmp_path):
    from conftest import ROOT
    g = navworld.NavEnv(map="generate:3x2:seed=4", **SMALL)
    assert g.world.nodes > 4
    planner = ROOT / "world" / "maps" / "example" / "two_blocks_planner.txt"
    if planner.exists():
        p = navworld.NavEnv(map=planner, **SMALL)
        check_env(p, skip_render_check=True)
