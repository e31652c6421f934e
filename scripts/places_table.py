#!/usr/bin/env python3
"""The table across levers of scripts/places-matrix.sh: for each lever folder under OUT and each
setting, the mean ± sample std over seeds of test success on training's conditions and goals,
unseen conditions and unseen goals, with a random policy's success on the same episodes, and
each run's wall time and the learner's peak resident memory.

    python3 scripts/places_table.py OUT > OUT/LEVERS.md
"""
import json
import re
import statistics
import sys
from pathlib import Path

LEVERS = ["baseline", "rad", "drac", "haze", "drac_haze", "same_place", "shared_encoder", "per_visit", "variants16", "combination"]
RUN = re.compile(r"^(?P<setting>.+)-s(?P<seed>\d+)$")


def spread(xs):
    xs = [100.0 * x for x in xs if x is not None]
    if not xs:
        return "—"
    if len(xs) == 1:
        return f"{xs[0]:.1f}"
    return f"{statistics.mean(xs):.1f} ± {statistics.stdev(xs):.1f}"


def mean(xs):
    xs = [100.0 * x for x in xs if x is not None]
    return f"{statistics.mean(xs):.0f}" if xs else "—"


def split(s, key, field):
    part = s.get(key)
    return part.get(field) if isinstance(part, dict) else None


def lever_folders(program):
    """The lever folders of the matrix folder named on the command line, in LEVERS' order."""
    if len(sys.argv) != 2:
        sys.exit(f"usage: {program} OUT (the folder of places-matrix.sh)")
    out = Path(sys.argv[1])
    if not out.is_dir():
        sys.exit(f"{program}: {out}: no such folder")
    return sorted((p for p in out.iterdir() if (p / "runs").is_dir()), key=lambda p: (LEVERS.index(p.name) if p.name in LEVERS else len(LEVERS), p.name))


def main():
    folders = lever_folders("places_table.py")
    print("| lever | setting | seeds | training's conditions and goals | unseen conditions | unseen goals | chance (three splits) | wall time per run | peak RSS |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for folder in folders:
        by_setting = {}
        for run in sorted((folder / "runs").iterdir()):
            m = RUN.match(run.name)
            summary = run / "summary.json"
            if not m or not summary.is_file():
                continue
            try:
                s = json.loads(summary.read_text())
            except (OSError, json.JSONDecodeError) as e:
                sys.exit(f"places_table.py: {summary}: {e}")
            by_setting.setdefault(m["setting"], []).append(s)
        for setting, runs in sorted(by_setting.items()):
            seen = [r.get("test_success_rate") for r in runs]
            cond = [split(r, "test_unseen_conditions", "success_rate") for r in runs]
            goals = [split(r, "test_unseen_goals", "success_rate") for r in runs]
            chance = " / ".join(
                mean(xs)
                for xs in (
                    [r.get("test_chance_success_rate") for r in runs],
                    [split(r, "test_unseen_conditions", "chance_success_rate") for r in runs],
                    [split(r, "test_unseen_goals", "chance_success_rate") for r in runs],
                )
            )
            wall = statistics.mean(r.get("wall_seconds", float("nan")) for r in runs) / 60.0
            rss = statistics.mean(r.get("peak_rss_mb", float("nan")) for r in runs)
            print(f"| {folder.name} | {setting} | {len(runs)} | {spread(seen)} | {spread(cond)} | {spread(goals)} | {chance} | {wall:.0f} min | {rss:.0f} MB |")


if __name__ == "__main__":
    main()
