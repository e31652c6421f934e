"""Trains Stable-Baselines3's PPO on Town 02 (the pooled network input) and scores it with the
protocol's test episodes (navworld.evaluate: the same pairs and success rule as the Rust agent's
final test).

    pip install ./python "stable-baselines3>=2.3"
    python examples/ppo_sb3.py --steps 200000 [--policy cnn|mlp] [--downsample 4] [--envs 8]

`--policy mlp` (flattened views) trains faster on a CPU; `cnn` runs SB3's Nature CNN on each view.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import navworld


class Channels(gym.ObservationWrapper):
    """(H, W) views as (1, H, W) images, the layout SB3's CNN extractors expect."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = gym.spaces.Dict({k: gym.spaces.Box(0, 255, (1, *s.shape), np.uint8) for k, s in env.observation_space.spaces.items()})

    def observation(self, obs):
        return {k: v[None] for k, v in obs.items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--env", default="navrl/Town02-v0")
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--policy", choices=["cnn", "mlp"], default="cnn")
    ap.add_argument("--downsample", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--test-episodes", type=int, default=100)
    a = ap.parse_args()
    env_kwargs = {"downsample": a.downsample}
    # cnn: (1, H, W) images, one Nature CNN per view; mlp: SB3's CombinedExtractor flattens the
    # (H, W) boxes, which it does not take for images.
    wrapper = Channels if a.policy == "cnn" else None
    venv = make_vec_env(a.env, n_envs=a.envs, seed=a.seed, env_kwargs=env_kwargs, wrapper_class=wrapper)
    model = PPO("MultiInputPolicy", venv, n_steps=128, batch_size=256, n_epochs=4, learning_rate=3e-4, ent_coef=0.01, gamma=0.99, seed=a.seed, verbose=0)
    start = time.time()
    model.learn(total_timesteps=a.steps)
    trained = time.time() - start

    def policy(obs):
        o = {k: (v[None] if a.policy == "cnn" else v) for k, v in obs.items()}
        action, _ = model.predict(o, deterministic=True)
        return int(action)

    spec_kwargs = dict(gym.spec(a.env).kwargs)
    spec_kwargs.update(env_kwargs)
    for split in ("train", "unseen_goals") if spec_kwargs.get("held_out_goals") else ("train",):
        r = navworld.evaluate(policy, spec_kwargs, episodes=a.test_episodes, split=split)
        print(f"{a.env} {a.policy} {a.steps} steps in {trained:.0f} s: {split} success {r['success_rate']:.2f}, mean return {r['mean_return']:.2f}, mean length {r['mean_length']:.1f}")


if __name__ == "__main__":
    main()
