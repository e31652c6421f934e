"""Steps per second, side by side in one run: the vector environment from Python
(NavVectorEnv), the same copies driven directly from Rust (world/examples/bench_env.rs) and
gymnasium.vector.AsyncVectorEnv over single NavEnvs, on the `fixed` and `per_visit` worlds with 1
and 2 threads. Rounds alternate the order of the three, and the median round counts.

    python python/bench.py [--envs-fixed 128] [--envs-per-visit 8] [--seconds 2] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import time

import sys

# This folder holds the package's source, without its compiled part: import the installed one.
HERE = pathlib.Path(__file__).resolve().parent
sys.path = [p for p in sys.path if pathlib.Path(p or ".").resolve() != HERE]

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import navworld  # noqa: E402

ROOT = HERE.parent


def rust_bin() -> pathlib.Path:
    subprocess.run(["cargo", "build", "-q", "-p", "world", "--release", "--example", "bench_env"], cwd=ROOT, check=True)
    return pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release" / "examples" / "bench_env"


def actions(n: int) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 3, size=(4096, n), dtype=np.int64)


def timed(step, n: int, seconds: float) -> float:
    acts = actions(n)
    start, k = time.perf_counter(), 0
    while time.perf_counter() - start < seconds:
        step(acts[k % len(acts)])
        k += 1
    return k * n / (time.perf_counter() - start)


def bench_vector(appearance: str, n: int, threads: int, seconds: float) -> float:
    env = navworld.NavVectorEnv(num_envs=n, num_threads=threads, appearance=appearance, copy=False)
    env.reset(seed=0)
    return timed(env.step, n, seconds)


def bench_rust(binary, appearance: str, n: int, threads: int, seconds: float) -> float:
    out = subprocess.run([str(binary), "--envs", str(n), "--threads", str(threads), "--seconds", str(seconds), "--set", f"env.appearance={appearance}"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)["steps_per_s"]


def bench_async(appearance: str, n: int, seconds: float) -> float:
    env = gym.vector.AsyncVectorEnv([lambda: navworld.NavEnv(appearance=appearance) for _ in range(n)], autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP)
    try:
        env.reset(seed=0)
        return timed(env.step, n, seconds)
    finally:
        env.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs-fixed", type=int, default=128)
    ap.add_argument("--envs-per-visit", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    binary = rust_bin()
    rows = []
    for appearance, n in (("fixed", a.envs_fixed), ("per_visit", a.envs_per_visit)):
        # AsyncVectorEnv's processes do not use our threads: measured once per world, in every round.
        async_rates = []
        for threads in (1, 2):
            vec, rust = [], []
            for r in range(a.rounds):
                order = ["vector", "rust", "async"] if r % 2 == 0 else ["async", "rust", "vector"]
                for which in order:
                    if which == "vector":
                        vec.append(bench_vector(appearance, n, threads, a.seconds))
                    elif which == "rust":
                        rust.append(bench_rust(binary, appearance, n, threads, a.seconds))
                    elif threads == 1 or not async_rates:
                        async_rates.append(bench_async(appearance, n, a.seconds))
            rows.append((appearance, n, threads, statistics.median(vec), statistics.median(rust)))
        asy = statistics.median(async_rates)
        rows = [(*row, asy) if row[0] == appearance else row for row in rows]
    print(f"{'world':<10} {'copies':>6} {'threads':>7} {'vector':>12} {'rust':>12} {'async':>10} {'vector/rust':>11} {'vector/async':>12}")
    for appearance, n, threads, vec, rust, asy in rows:
        print(f"{appearance:<10} {n:>6} {threads:>7} {vec:>12.0f} {rust:>12.0f} {asy:>10.0f} {vec / rust:>11.2f} {vec / asy:>12.1f}")


if __name__ == "__main__":
    main()
