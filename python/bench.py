"""Steps per second, side by side in one run: the vector environment from Python
(NavVectorEnv), the same copies driven directly from Rust (world/examples/bench_env.rs) and
gymnasium.vector.AsyncVectorEnv over single NavEnvs, on the `fixed` and `per_visit` worlds with 1
and 2 threads. Rounds alternate the order of the three; rates are the median round's, and
vector/rust the median of the rounds' own ratios.

    python python/bench.py [--envs-fixed 32,128] [--envs-per-visit 8] [--seconds 2] [--rounds 5]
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
    rows = list(acts)
    start, k = time.perf_counter(), 0
    # The clock is read every 16 steps, as the Rust loop's own overhead is a few instructions.
    while time.perf_counter() - start < seconds:
        for a in rows[k % len(rows) : k % len(rows) + 16]:
            step(a)
        k += 16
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
    ap.add_argument("--envs-fixed", default="32,128", help="copies on the fixed world (comma-separated)")
    ap.add_argument("--envs-per-visit", default="8", help="copies on the per_visit world (comma-separated)")
    ap.add_argument("--async-max-envs", type=int, default=32, help="AsyncVectorEnv starts a process per copy: only up to this many")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    binary = rust_bin()
    cases = [("fixed", int(n)) for n in a.envs_fixed.split(",")] + [("per_visit", int(n)) for n in a.envs_per_visit.split(",")]
    rows = []
    for appearance, n in cases:
        with_async = n <= a.async_max_envs
        async_rates: list[float] = []
        for threads in (1, 2):
            vec, rust = [], []
            for r in range(a.rounds):
                order = ["vector", "rust", "async"] if r % 2 == 0 else ["async", "rust", "vector"]
                for which in order:
                    if which == "vector":
                        vec.append(bench_vector(appearance, n, threads, a.seconds))
                    elif which == "rust":
                        rust.append(bench_rust(binary, appearance, n, threads, a.seconds))
                    elif with_async and threads == 1:
                        # AsyncVectorEnv's processes do not use our threads: measured in the 1-thread rounds.
                        async_rates.append(bench_async(appearance, n, a.seconds))
            # The ratio of each round's two rates (measured minutes apart at most), then the median.
            ratio = statistics.median(v / r for v, r in zip(vec, rust))
            rows.append([appearance, n, threads, statistics.median(vec), statistics.median(rust), None, ratio])
        for row in rows:
            if row[0] == appearance and row[1] == n and async_rates:
                row[5] = statistics.median(async_rates)
    print(f"{'world':<10} {'copies':>6} {'threads':>7} {'vector':>10} {'rust':>10} {'async':>8} {'vector/rust':>11} {'vector/async':>12}")
    for appearance, n, threads, vec, rust, asy, vr in rows:
        asy_s, ratio = ("-", "-") if asy is None else (f"{asy:.0f}", f"{vec / asy:.1f}")
        print(f"{appearance:<10} {n:>6} {threads:>7} {vec:>10.0f} {rust:>10.0f} {asy_s:>8} {vr:>11.2f} {ratio:>12}")


if __name__ == "__main__":
    main()
