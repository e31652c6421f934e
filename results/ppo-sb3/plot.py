"""Draws curves.png from the two runs' progress CSVs (needs matplotlib):
    python results/ppo-sb3/plot.py"""

import csv
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
RUNS = [("town02-mlp-scaled.csv", "MLP, views scaled to [0, 1]: test success 0.24"), ("town02-mlp-raw.csv", "MLP, raw 0..255 views: test success 0.07")]

fig, ax = plt.subplots(figsize=(7, 4))
for name, label in RUNS:
    rows = list(csv.DictReader(open(HERE / name)))
    ax.plot([int(r["steps"]) for r in rows], [float(r["episodes_mean_return"]) for r in rows], label=label)
ax.axhline(-4.58, color="gray", ls="--", label="random policy (test episodes): success 0.03")
ax.set_xlabel("environment steps")
ax.set_ylabel("mean return, last 100 training episodes")
ax.set_title("SB3 PPO on navrl/Town02-v0 (downsample 8, 8 copies)")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(HERE / "curves.png", dpi=110)
