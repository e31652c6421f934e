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
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

import navworld


class Channels(gym.ObservationWrapper):
    """(H, W) views as (1, H, W) images, the layout SB3's CNN extractors expect."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = gym.spaces.Dict({k: gym.spaces.Box(0, 255, (1, *s.shape), np.uint8) for k, s in env.observation_space.spaces.items()})

    def observation(self, obs):
        return {k: v[None] for k, v in obs.items()}


class Scaled(gym.ObservationWrapper):
    """(H, W) uint8 views as float32 in [0, 1]: SB3 scales only image spaces itself, and an MLP
    on raw 0..255 inputs barely learns."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = gym.spaces.Dict({k: gym.spaces.Box(0.0, 1.0, s.shape, np.float32) for k, s in env.observation_space.spaces.items()})

    def observation(self, obs):
        return {k: v.astype(np.float32) / 255.0 for k, v in obs.items()}


class Progress(BaseCallback):
    """Prints the training's rate and its recent episodes' return and length every `every` steps."""

    def __init__(self, every: int, total: int, csv: str | None):
        super().__init__()
        self.every, self.total, self.next = every, total, every
        self.start = time.time()
        self.csv = open(csv, "w", buffering=1) if csv else None
        if self.csv:
            self.csv.write("steps,seconds,episodes_mean_return,episodes_mean_length\n")

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.next:
            self.next += self.every
            eps = list(self.model.ep_info_buffer)
            ret = np.mean([e["r"] for e in eps]) if eps else float("nan")
            length = np.mean([e["l"] for e in eps]) if eps else float("nan")
            rate = self.num_timesteps / max(time.time() - self.start, 1e-9)
            if self.csv:
                self.csv.write(f"{self.num_timesteps},{time.time() - self.start:.1f},{ret:.4f},{length:.3f}\n")
            print(f"{self.num_timesteps}/{self.total} steps  {rate:.0f} steps/s  last {len(eps)} episodes: mean return {ret:.2f}, mean length {length:.1f}", flush=True)
        return True


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--env", default="navrl/Town02-v0")
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--policy", choices=["cnn", "mlp"], default="cnn")
    ap.add_argument("--downsample", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--test-episodes", type=int, default=100)
    ap.add_argument("--threads", type=int, default=1, help="torch's CPU threads")
    ap.add_argument("--progress-every", type=int, default=10_000, help="print progress every this many steps")
    ap.add_argument("--csv", default=None, help="also write the progress rows to this CSV file")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    env_kwargs = {"downsample": a.downsample}
    # cnn: (1, H, W) images, one Nature CNN per view; mlp: SB3's CombinedExtractor flattens the
    # (H, W) boxes, scaled to [0, 1].
    wrapper = Channels if a.policy == "cnn" else Scaled
    venv = make_vec_env(a.env, n_envs=a.envs, seed=a.seed, env_kwargs=env_kwargs, wrapper_class=wrapper)
    model = PPO("MultiInputPolicy", venv, n_steps=128, batch_size=256, n_epochs=4, learning_rate=3e-4, ent_coef=0.01, gamma=0.99, seed=a.seed, verbose=0)
    start = time.time()
    model.learn(total_timesteps=a.steps, callback=Progress(a.progress_every, a.steps, a.csv))
    trained = time.time() - start

    def policy(obs):
        o = {k: (v[None] if a.policy == "cnn" else v.astype(np.float32) / 255.0) for k, v in obs.items()}
        action, _ = model.predict(o, deterministic=True)
        return int(action)

    spec_kwargs = dict(gym.spec(a.env).kwargs)
    spec_kwargs.update(env_kwargs)
    for split in ("train", "unseen_goals") if spec_kwargs.get("held_out_goals") else ("train",):
        r = navworld.evaluate(policy, spec_kwargs, episodes=a.test_episodes, split=split)
        print(f"{a.env} {a.policy} {a.steps} steps in {trained:.0f} s: {split} success {r['success_rate']:.2f}, mean return {r['mean_return']:.2f}, mean length {r['mean_length']:.1f}")


if __name__ == "__main__":
    main()
