import gymnasium as gym
import numpy as np
import pytest

import navworld
from conftest import SMALL


def single_stream(kw, seed, actions_of, n_steps):
    """NEXT_STEP autoreset by hand on one NavEnv."""
    env = navworld.NavEnv(**kw)
    obs, info = env.reset(seed=seed)
    rows = [(obs["view"].copy(), obs["goal"].copy(), 0.0, False, False, info["node"], navworld.OUTCOMES.index(info["outcome"]))]
    ended = False
    for t in range(n_steps):
        if ended:
            obs, info = env.reset()
            r, term, trunc = 0.0, False, False
        else:
            obs, r, term, trunc, info = env.step(actions_of(t))
        ended = term or trunc
        rows.append((obs["view"].copy(), obs["goal"].copy(), r, term, trunc, info["node"], navworld.OUTCOMES.index(info["outcome"])))
    return rows


@pytest.mark.parametrize("kw,threads", [(dict(SMALL), 1), (dict(SMALL), 3), (dict(SMALL, appearance="per_visit", goal_condition="random"), 2)], ids=["fixed-1", "fixed-3", "per_visit-2"])
def test_vector_env_equals_single_envs(kw, threads):
    n, steps, seed = 4, 25, 100
    vec = navworld.NavVectorEnv(num_envs=n, num_threads=threads, **kw)
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    rng = np.random.default_rng(1)
    actions = rng.integers(0, 3, size=(steps, n))
    obs, info = vec.reset(seed=seed)
    got = [[(obs["view"][i].copy(), obs["goal"][i].copy(), 0.0, False, False, info["node"][i], info["outcome"][i])] for i in range(n)]
    for t in range(steps):
        obs, r, term, trunc, info = vec.step(actions[t])
        assert obs["view"].shape == (n, 8, 20) and r.dtype == np.float64
        for i in range(n):
            got[i].append((obs["view"][i].copy(), obs["goal"][i].copy(), r[i], term[i], trunc[i], info["node"][i], info["outcome"][i]))
    resets = 0
    for i in range(n):
        want = single_stream(kw, seed + i, lambda t: int(actions[t][i]), steps)
        for t, (g, w) in enumerate(zip(got[i], want)):
            assert np.array_equal(g[0], w[0]) and np.array_equal(g[1], w[1]), f"copy {i} step {t}"
            assert (np.float32(g[2]), bool(g[3]), bool(g[4]), int(g[5]), int(g[6])) == (np.float32(w[2]), w[3], w[4], w[5], w[6]), f"copy {i} step {t}"
        resets += sum(1 for w in want[1:] if w[6] == 0)
    assert resets > 0, "autoreset happened"


def test_make_vec_and_copy_modes():
    vec = gym.make_vec("navrl/Town02-v0", num_envs=3, vectorization_mode="vector_entry_point", num_threads=2, **SMALL)
    assert isinstance(vec, navworld.NavVectorEnv) and vec.num_threads == 2
    assert vec.observation_space["view"].shape == (3, 8, 20)
    obs, info = vec.reset(seed=[5, None, 7])
    assert info["_node"].all()
    obs2, *_ = vec.step(np.array([1, 1, 1]))
    assert obs2["view"] is not vec._views
    nocopy = navworld.NavVectorEnv(num_envs=2, copy=False, **SMALL)
    o, _ = nocopy.reset(seed=0)
    o2, *_ = nocopy.step([0, 1])
    assert o2["view"] is o["view"]
    vec.close()


def test_vector_reset_seed_is_deterministic():
    a = navworld.NavVectorEnv(num_envs=3, **SMALL)
    b = navworld.NavVectorEnv(num_envs=3, num_threads=3, **SMALL)
    for env in (a, b):
        env.reset(seed=9)
    for t in range(30):
        act = np.array([t % 3, (t + 1) % 3, 1])
        oa, ra, *_ = a.step(act)
        ob, rb, *_ = b.step(act)
        assert np.array_equal(oa["view"], ob["view"]) and np.array_equal(ra, rb)
