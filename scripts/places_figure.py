#!/usr/bin/env python3
"""The learning curves of scripts/places-matrix.sh as one SVG figure: for each test split
(training's conditions and goals, unseen conditions, unseen goals), test success against
training episodes, one line per lever (the mean over its settings and seeds of every run's
curves.csv, drawn by `./launch.sh curves`), beside a random policy's success on the same
episodes. Standard library only, so it runs wherever the matrix ran.

    python3 scripts/places_figure.py OUT > OUT/levers.svg
"""
import csv
import statistics
import sys
from collections import defaultdict

from places_table import LEVERS, lever_folders

SPLITS = [("seen", "training's conditions and goals"), ("unseen_conditions", "unseen conditions"), ("unseen_goals", "unseen goals")]
COLOURS = ["#222222", "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf"]
PANEL_W, PANEL_H, MARGIN, TOP, LEGEND_W = 330, 240, 46, 34, 150


def curves(folder):
    """{split: {episode: [success of each run]}} and {split: [chance of each row]}."""
    success, chance = defaultdict(lambda: defaultdict(list)), defaultdict(list)
    for path in sorted((folder / "runs").glob("*/curves.csv")):
        try:
            with path.open(newline="") as f:
                for row in csv.DictReader(f):
                    success[row["split"]][int(row["train_episode"])].append(100.0 * float(row["success_rate"]))
                    chance[row["split"]].append(100.0 * float(row["chance_success_rate"]))
        except (OSError, KeyError, ValueError) as e:
            sys.exit(f"places_figure.py: {path}: {e} (expected curves.csv of `./launch.sh curves`)")
    return success, chance


def main():
    folders = lever_folders("places_figure.py")
    data = [(p.name, *curves(p)) for p in folders]
    data = [d for d in data if d[1]]
    if not data:
        sys.exit(f"places_figure.py: {out}: no run has a curves.csv (run `./launch.sh curves` on each lever's folder)")
    last = max(ep for _, s, _ in data for split in s.values() for ep in split)
    width = len(SPLITS) * (PANEL_W + MARGIN) + MARGIN + LEGEND_W
    height = PANEL_H + TOP + MARGIN + 10
    svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" font-family="sans-serif" font-size="11">', f'<rect width="{width}" height="{height}" fill="white"/>']
    for k, (split, title) in enumerate(SPLITS):
        x0, y0 = MARGIN + k * (PANEL_W + MARGIN), TOP
        px = lambda ep: x0 + PANEL_W * ep / last
        py = lambda pct: y0 + PANEL_H * (1.0 - pct / 100.0)
        svg.append(f'<text x="{x0 + PANEL_W / 2}" y="{y0 - 12}" text-anchor="middle" font-size="13">{title}</text>')
        svg.append(f'<rect x="{x0}" y="{y0}" width="{PANEL_W}" height="{PANEL_H}" fill="none" stroke="#888"/>')
        for pct in range(0, 101, 20):
            svg.append(f'<line x1="{x0}" x2="{x0 + PANEL_W}" y1="{py(pct)}" y2="{py(pct)}" stroke="#eee"/>')
            svg.append(f'<text x="{x0 - 4}" y="{py(pct) + 4}" text-anchor="end">{pct}</text>')
        for ep in range(0, last + 1, 1000):
            svg.append(f'<text x="{px(ep)}" y="{y0 + PANEL_H + 14}" text-anchor="middle">{ep}</text>')
        svg.append(f'<text x="{x0 + PANEL_W / 2}" y="{y0 + PANEL_H + 28}" text-anchor="middle">training episodes</text>')
        chance = [c for _, _, ch in data for c in ch.get(split, [])]
        if chance:
            c = statistics.mean(chance)
            svg.append(f'<line x1="{x0}" x2="{x0 + PANEL_W}" y1="{py(c)}" y2="{py(c)}" stroke="#999" stroke-dasharray="4 3"/>')
        for i, (lever, success, _) in enumerate(data):
            points = sorted(success.get(split, {}).items())
            if points:
                path = " ".join(f"{px(ep):.1f},{py(statistics.mean(v)):.1f}" for ep, v in points)
                svg.append(f'<polyline points="{path}" fill="none" stroke="{COLOURS[i % len(COLOURS)]}" stroke-width="1.6"/>')
    svg.append(f'<text x="{MARGIN}" y="{height - 4}" fill="#555">test success (%), mean over each lever\'s runs; dashed: a uniformly random policy on the same episodes</text>')
    lx = len(SPLITS) * (PANEL_W + MARGIN) + 10
    for i, (lever, success, _) in enumerate(data):
        runs = max((len(v) for s in success.values() for v in s.values()), default=0)
        y = TOP + 14 + 18 * i
        svg.append(f'<line x1="{lx}" x2="{lx + 22}" y1="{y - 4}" y2="{y - 4}" stroke="{COLOURS[i % len(COLOURS)]}" stroke-width="2"/>')
        svg.append(f'<text x="{lx + 28}" y="{y}">{lever} ({runs} run{"s" if runs != 1 else ""})</text>')
    svg.append("</svg>")
    print("\n".join(svg))


if __name__ == "__main__":
    main()
