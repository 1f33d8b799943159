"""One-screen summary of a set of runs (the `abm run` printout), computed from its store tables."""

from __future__ import annotations

import numpy as np
import polars as pl


def run_summary(runs: pl.DataFrame, robots: pl.DataFrame) -> dict:
    rob = robots.join(runs.select("run_id"), on="run_id")
    n_runs = runs.height
    n_robots = int(runs["n_robots"].sum()) if n_runs else 0
    return {
        "runs": n_runs,
        "median_fitness": runs["fitness"].median(),
        "mean_fitness": runs["fitness"].mean(),
        # robots_correct: judged against each run's own ground truth (abm.world.scenario.correct_decisions)
        "accuracy": int(runs["robots_correct"].sum()) / n_robots if n_robots else float("nan"),
        "all_first_right": float(runs["all_first_correct"].mean()) if n_runs else float("nan"),
        "mean_first_decision_s": rob["first_decision_s"].mean(),
        "never_decided": int((rob["n_decisions"] == 0).sum()),
        "flips_per_run": float(runs["n_flips"].mean()) if n_runs else float("nan"),
    }


class RunningSummary:
    """`run_summary` of batches added one at a time, in memory that does not grow with the campaign
    but for one float per run (the fitness, for its exact median): `abm run` of 10 million runs needs
    80 MB for them where keeping every run's rows took about 3 KB a run."""

    def __init__(self):
        self.fitness: list[np.ndarray] = []
        self.n_runs = self.n_robots = self.correct = self.all_first = self.flips = 0
        self.fd_sum, self.fd_n, self.never = 0.0, 0, 0

    def add(self, runs: pl.DataFrame, robots: pl.DataFrame) -> None:
        rob = robots.join(runs.select("run_id"), on="run_id")
        self.fitness.append(runs["fitness"].to_numpy().astype(np.float64, copy=True))
        self.n_runs += runs.height
        self.n_robots += int(runs["n_robots"].sum())
        self.correct += int(runs["robots_correct"].sum())
        self.all_first += int(runs["all_first_correct"].sum())
        self.flips += int(runs["n_flips"].sum())
        fd = rob["first_decision_s"].drop_nulls()
        self.fd_sum += float(fd.sum())
        self.fd_n += fd.len()
        self.never += int((rob["n_decisions"] == 0).sum())

    def result(self) -> dict:
        fit = np.concatenate(self.fitness) if self.fitness else np.empty(0)
        n = self.n_runs
        return {
            "runs": n,
            "median_fitness": float(np.median(fit)) if n else None,
            "mean_fitness": float(fit.mean()) if n else None,
            "accuracy": self.correct / self.n_robots if self.n_robots else float("nan"),
            "all_first_right": self.all_first / n if n else float("nan"),
            "mean_first_decision_s": self.fd_sum / self.fd_n if self.fd_n else None,
            "never_decided": self.never,
            "flips_per_run": self.flips / n if n else float("nan"),
        }


def format_summary(s: dict, wall_s: float) -> str:
    rate = s["runs"] / wall_s if wall_s > 0 else float("nan")
    fd = s["mean_first_decision_s"]
    fd_txt = "n/a" if fd is None else f"{fd:.1f} s"
    return (
        f"runs {s['runs']}  |  fitness median {s['median_fitness']:.1f}  mean {s['mean_fitness']:.1f}  |  "
        f"accuracy {s['accuracy']:.3f}  all-first-right {s['all_first_right']:.2f}  |  "
        f"first decision {fd_txt}  flips/run {s['flips_per_run']:.2f}  never decided {s['never_decided']}  |  "
        f"{rate:.2f} runs/s"
    )
