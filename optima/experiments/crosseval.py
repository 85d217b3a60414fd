"""Cross-evaluation: each variant's chosen policy evaluated again on other scenarios (a declaration's
`evaluate_on`: name -> scenario overrides), e.g. a policy trained without human drivers in scenes with 25 to 75 %
of them. Each job stores those summaries beside its own (result.json `evaluations`); this module tables them:
variant x setting, mean over seeds with the 95 % bootstrap interval, in cross.md and cross.csv."""

from __future__ import annotations

import csv
from pathlib import Path

from optima.experiments.stats import cell, interval

METRICS = ("success", "success_rate", "crash_vehicle", "out_of_road", "velocity_mean", "cav_success_rate",
           "human_success_rate", "crash_pairs_cav_human")
"""The columns, where the summaries have them (the per-class ones only with humans in the scene)."""


def settings(results: dict) -> list[str]:
    return list(results["experiment"].get("evaluate_on") or {})


def table(results: dict) -> list[dict]:
    """One row per variant x setting: each metric's interval over the seeds that evaluated it."""
    out = []
    variants = list(results["experiment"]["variants"])
    for variant in variants:
        runs = sorted((r for r in results["runs"] if r["variant"] == variant), key=lambda r: r["seed"])
        for setting in settings(results):
            summaries = [r["evaluations"][setting] for r in runs if setting in r.get("evaluations", {})]
            row = {"variant": variant, "evaluated on": setting, "seeds": len(summaries)}
            for metric in METRICS:
                values = [s[metric]["mean"] for s in summaries if metric in s]
                if values:
                    row[metric] = interval(values)
            out.append(row)
    return out


def write(results: dict, out: Path) -> list[Path]:
    """cross.md and cross.csv (nothing when the declaration has no evaluate_on)."""
    if not settings(results):
        return []
    rows = table(results)
    metrics = [m for m in METRICS if any(m in r for r in rows)]
    overrides = results["experiment"]["evaluate_on"]
    lines = [f"# {results['experiment']['name']}: each variant's policy evaluated on other scenes", "",
             "Settings: " + "; ".join(f"{name}: {', '.join(f'{k}={v}' for k, v in over.items())}"
                                      for name, over in overrides.items()), "",
             "| variant | evaluated on | seeds | " + " | ".join(metrics) + " |",
             "|---|---|---:|" + "---:|" * len(metrics)]
    lines += [f"| {r['variant']} | {r['evaluated on']} | {r['seeds']} | "
              + " | ".join(cell(r[m]) if m in r else "–" for m in metrics) + " |" for r in rows]
    (out / "cross.md").write_text("\n".join(lines) + "\n")
    with open(out / "cross.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["variant", "evaluated_on", "seeds"] + [f"{m}_{p}" for m in metrics for p in ("mean", "low", "high")])
        for r in rows:
            writer.writerow([r["variant"], r["evaluated on"], r["seeds"]]
                            + [r[m][p] if m in r else "" for m in metrics for p in ("mean", "low", "high")])
    return [out / "cross.md", out / "cross.csv"]
