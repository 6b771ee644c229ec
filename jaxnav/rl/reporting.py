"""A training run's folder (config.json, metrics.csv) read for the reports: shared by
scripts/report_tables.py and scripts/compare_runs.py."""
from __future__ import annotations

import csv
import json
import os

import numpy as np

END_METRICS = ("goal_rate", "collision_rate", "timeout_rate")


def last_evaluations(rows: list[dict], last: int) -> tuple[list[int], dict]:
    """A run's metrics rows -> the episodes of its last `last` evaluations, and per metric the
    (seeds,) means over them."""
    episodes = sorted({int(r["episode"]) for r in rows})[-last:]
    seeds = sorted({int(r["seed"]) for r in rows})
    return episodes, {metric: np.array([np.mean([float(r[metric]) for r in rows
                                                 if int(r["seed"]) == s and int(r["episode"]) in episodes])
                                        for s in seeds]) for metric in END_METRICS}


def by_episode(rows: list[dict], metrics) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A run's CSV rows (`episode`, `seed` and the metrics) -> the episodes (K,) and per metric
    (K, seeds), the seeds in order."""
    table = {}
    for row in rows:
        table.setdefault(int(row["episode"]), {})[int(row["seed"])] = row
    episodes = np.array(sorted(table))
    seeds = sorted(table[episodes[0]])
    return episodes, {m: np.array([[float(table[e][s][m]) for s in seeds] for e in episodes]) for m in metrics}


def run_rows(run: str) -> tuple[str, list[dict]]:
    """A train.py run folder -> its algorithm and its metrics.csv rows. A sweep's folder is a
    ValueError: its rows hold several configurations, which a per-seed mean would mix."""
    with open(os.path.join(run, "config.json")) as f:
        config = json.load(f)
    if config.get("sweep"):
        raise ValueError(f"{run} is a sweep of {len(config['sweep'])} settings ({', '.join(config['sweep'])}), "
                         "whose rows mix its configurations: give one run folder of one configuration")
    with open(os.path.join(run, "metrics.csv"), newline="") as f:
        return config["algorithm"], list(csv.DictReader(f))
