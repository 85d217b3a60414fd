"""An experiment's table and figures, from its results.json alone (`optima experiment report DIR`).

table.md / table.csv: rows are the paper's 17 metrics and our crash counts, columns the variants (the mean over
seeds of each seed's 100-episode mean, with its 95 % bootstrap interval over seeds: stats.py), the better value
of each row in bold (the direction is optima.sim.metrics.BETTER), the paper's number beside ours where its
table has one; then each variant against the first on the key metrics: the difference, its interval, and
whether it is one. metrics.png: bar charts of the key metrics with the intervals, the paper's values as
markers; curves-<variant>.png: learning curves per seed.
"""

from __future__ import annotations

import csv
import json
import math
import textwrap
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from optima.config import ConfigError
from optima.experiments import crosseval, mixes
from optima.experiments.spec import slug
from optima.experiments.stats import cell, difference, fmt, interval
from optima.sim.metrics import BETTER, PAPER_METRICS, TABLE_METRICS, UNITS

KEY_METRICS = ("success", "crash_vehicle", "out_of_road", "velocity_mean", "arrive_steps", "episode_steps")
CURVE_PANELS = (("success_rate", "success rate (training episodes)"),
                ("crash_vehicle", "crash vehicle-steps per episode"))
CURVE_KEYS = ("samples",) + tuple(key for key, _ in CURVE_PANELS)
DIAGNOSTIC_PANELS = (("episode_cost", "episode cost (the constraint's measure)"),
                     ("cost_multiplier", "cost multiplier"), ("approx_kl", "approximate KL per update"),
                     ("log_std", "policy log-std (mean)"), ("episode_travel", "travel steps per vehicle-episode"),
                     ("travel_multiplier", "travel multiplier"))
"""Drawn in a second row where a run's curve has them (results written before they were recorded lack them)"""


def load(out: Path) -> dict:
    """results.json, checked: a file edited or cut short gives one error naming what is wrong."""
    path = Path(out) / "results.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no results.json (is {out} an experiment run folder?)")
    try:
        results = json.loads(path.read_text())
    except ValueError as exc:
        raise ConfigError(f"{path} is not JSON: {exc}") from None
    problem = check(results)
    if problem:
        raise ConfigError(f"{path}: {problem}")
    return results


def check(results) -> str:
    """What makes `results` unusable for the report ('' when nothing does)."""
    if not isinstance(results, dict):
        return "not a mapping"
    shape = {"experiment": dict, "settings": dict, "paper": dict, "runs": list}
    for key, kind in shape.items():
        if not isinstance(results.get(key), kind):
            return f"{key!r} is missing or not a {kind.__name__}"
    if not isinstance(results["experiment"].get("variants"), dict) or not results["experiment"]["variants"]:
        return "experiment.variants is missing or empty"
    for key in ("name", "title"):
        if not isinstance(results["experiment"].get(key), str):
            return f"experiment.{key} is missing"
    for key in ("budget", "candidates", "selection_episodes", "eval_episodes"):
        if key not in results["settings"]:
            return f"settings.{key} is missing"
    if not isinstance(results["paper"].get("columns"), dict):
        return "paper.columns is missing"
    if not isinstance(results["experiment"].get("evaluate_on", {}), dict):
        return "experiment.evaluate_on is not a mapping"
    if not isinstance(results["experiment"].get("mixes", {}), dict):
        return "experiment.mixes is not a mapping"
    for i, mix in enumerate(results.get("mixes", [])):
        if not isinstance(mix, dict) or not isinstance(mix.get("mix"), str) or not isinstance(mix.get("seed"), int):
            return f"mixes[{i}]: mix or seed missing"
        groups = mix.get("groups")
        if not isinstance(groups, list) or not all(isinstance(g, list) and len(g) == 2 and isinstance(g[0], str)
                                                   and isinstance(g[1], int) and g[1] > 0 for g in groups):
            return f"mixes[{i}].groups must be [variant, vehicles] pairs"
        summary = mix.get("summary")
        if not isinstance(summary, dict) or not all(isinstance(m, dict) and isinstance(m.get("mean"), (int, float))
                                                    for m in summary.values()):
            return f"mixes[{i}].summary must map metrics to {{mean: number}}"
    for i, run in enumerate(results["runs"]):
        if not isinstance(run, dict) or run.get("variant") not in results["experiment"]["variants"]:
            return f"runs[{i}]: variant missing or not one of the experiment's"
        if not isinstance(run.get("seed"), int) or not isinstance(run.get("summary"), dict):
            return f"runs[{i}]: seed or summary missing"
        for metric in TABLE_METRICS:
            value = run["summary"].get(metric)
            if value is None and metric not in PAPER_METRICS:
                continue  # an extra metric newer than the run's evaluation: its cell reads –
            if not isinstance(value, dict) or not isinstance(value.get("mean"), (int, float)):
                return f"runs[{i}].summary.{metric}.mean is missing or not a number"
        evaluations = run.get("evaluations", {})
        if not isinstance(evaluations, dict) or not all(
                isinstance(summary, dict) and all(isinstance(m, dict) and isinstance(m.get("mean"), (int, float))
                                                  for m in summary.values()) for summary in evaluations.values()):
            return f"runs[{i}].evaluations: each setting's summary must map metrics to {{mean: number}}"
        curve = run.get("curve")
        if not isinstance(curve, dict) or not all(isinstance(curve.get(k), list) for k in CURVE_KEYS):
            return f"runs[{i}].curve needs lists {list(CURVE_KEYS)}"
        present = CURVE_KEYS + tuple(k for k, _ in DIAGNOSTIC_PANELS if k in curve)
        if not all(isinstance(curve[k], list) for k in present) or len({len(curve[k]) for k in present}) != 1:
            return f"runs[{i}].curve: its lists differ in length"
    return ""


MERGE_KEYS = ("budget", "eval_episodes", "selection_episodes", "candidates", "base", "user_set")
"""Settings that must agree for two experiments' runs to stand in one table."""


def merge(parts: list[dict]) -> dict:
    """One results dict from experiments run with the same settings: a screen's later rounds beside its first
    (their variants side by side, the first's first), or other seeds of the same variants (a later session's
    `--first-seed`; their runs join the variant's). A variant declared otherwise in two of them, a variant x
    seed in two of them, or a setting that differs is an error naming it."""
    first = parts[0]
    merged = {**first, "experiment": {**first["experiment"], "variants": dict(first["experiment"]["variants"])},
              "paper": {"table": first["paper"].get("table", ""), "columns": dict(first["paper"]["columns"])},
              "runs": list(first["runs"]), "unfinished": list(first.get("unfinished", []))}
    for part in parts[1:]:
        for key in MERGE_KEYS:
            if part["settings"].get(key) != first["settings"].get(key):
                raise ConfigError(f"cannot merge {part['experiment']['name']!r} into {first['experiment']['name']!r}: "
                                  f"settings.{key} differs ({part['settings'].get(key)!r} against "
                                  f"{first['settings'].get(key)!r})")
        for name, overrides in part["experiment"]["variants"].items():
            known = merged["experiment"]["variants"].setdefault(name, overrides)
            if known != overrides:
                raise ConfigError(f"cannot merge {part['experiment']['name']!r}: variant {name!r} is in both, "
                                  f"declared otherwise ({overrides} against {known})")
        have = {(r["variant"], r["seed"]) for r in merged["runs"]}
        twice = sorted({(r["variant"], r["seed"]) for r in part["runs"]} & have)
        if twice:
            raise ConfigError(f"cannot merge {part['experiment']['name']!r}: variant {twice[0][0]!r} seed "
                              f"{twice[0][1]} is in both")
        merged["paper"]["columns"].update(part["paper"]["columns"])
        merged["runs"] += part["runs"]
        if part["experiment"].get("mixes"):  # a mix x seed evaluated in both is the same scene: kept once
            merged["experiment"]["mixes"] = {**merged["experiment"].get("mixes", {}), **part["experiment"]["mixes"]}
            seen = {(m["mix"], m["seed"]) for m in merged.get("mixes", [])}
            merged["mixes"] = merged.get("mixes", []) + [m for m in part.get("mixes", [])
                                                         if (m["mix"], m["seed"]) not in seen]
        done = {(r["variant"], r["seed"]) for r in merged["runs"]}
        merged["unfinished"] = [u for u in merged["unfinished"] + part.get("unfinished", [])
                                if (u.get("variant"), u.get("seed")) not in done]
        if part["experiment"]["name"] not in merged["experiment"]["name"].split("+"):
            merged["experiment"]["name"] += f"+{part['experiment']['name']}"
    return merged


def variants(results: dict) -> list[str]:
    return list(results["experiment"]["variants"])


def seed_values(results: dict, variant: str, metric: str) -> list[float]:
    """Each finished seed's evaluation mean of one metric, in seed order."""
    runs = sorted((r for r in results["runs"] if r["variant"] == variant), key=lambda r: r["seed"])
    return [float(r["summary"].get(metric, {"mean": math.nan})["mean"]) for r in runs]


def aggregate(results: dict) -> dict[str, dict[str, dict[str, float]]]:
    """variant -> metric -> mean over seeds of the per-seed means, its 95 % bootstrap interval (low, high; NaN
    for one seed), std over seeds (ddof 1; NaN for one seed), seeds (how many seeds have a finite value)."""
    out = {}
    for variant in variants(results):
        out[variant] = {}
        for metric in TABLE_METRICS:
            values = np.array(seed_values(results, variant, metric), dtype=float)
            values = values[np.isfinite(values)]
            out[variant][metric] = {**interval(values),
                                    "std": float(values.std(ddof=1)) if values.size > 1 else math.nan}
    return out


def comparisons(results: dict) -> list[dict]:
    """Each variant after the first against the first, on the key metrics: difference of means over seeds, its
    bootstrap interval and verdict (stats.difference)."""
    names = variants(results)
    return [{"variant": v, "against": names[0], "metric": metric, "better": BETTER[metric],
             **difference(seed_values(results, names[0], metric), seed_values(results, v, metric))}
            for v in names[1:] for metric in KEY_METRICS]


def stability(run: dict) -> float:
    """Training success at the end of a run over its peak (both of the smoothed curve; NaN before any success):
    1 for a run still at its best, low for one that collapsed. The safe-policies issue asks >= 0.9."""
    from optima.app.curves import smooth

    curve = smooth(np.array(run["curve"]["success_rate"], dtype=float))
    curve = curve[np.isfinite(curve)]
    return float(curve[-1] / curve.max()) if curve.size and curve.max() > 0 else math.nan


def best_columns(row: dict[str, float], better: str) -> set[str]:
    """The variants whose mean is the better of the row (all of them on a tie); none with fewer than two
    finite values or when they are all equal."""
    finite = {k: v for k, v in row.items() if v == v}
    if len(finite) < 2 or len(set(finite.values())) == 1:
        return set()
    target = max(finite.values()) if better == "higher" else min(finite.values())
    return {k for k, v in finite.items() if math.isclose(v, target, rel_tol=1e-9, abs_tol=1e-12)}


def rows(results: dict) -> list[dict]:
    """One dict per table row: metric, unit, better, each variant's cell and bolding, the paper's number."""
    agg, paper = aggregate(results), results["paper"]["columns"]
    out = []
    for metric in TABLE_METRICS:
        means = {v: agg[v][metric]["mean"] for v in agg}
        out.append({"metric": metric, "unit": UNITS[metric], "better": BETTER[metric],
                    "bold": best_columns(means, BETTER[metric]),
                    "cells": {v: cell(agg[v][metric]) for v in agg}, "stats": {v: agg[v][metric] for v in agg},
                    "paper": {v: paper.get(v, {}).get(metric, math.nan) for v in agg}})
    return out


def headline(results: dict) -> str:
    s, e = results["settings"], results["experiment"]
    seeds = sorted({r["seed"] for r in results["runs"]})
    paper = f", beside the paper's Table {results['paper']['table']}" if results["paper"]["columns"] else ""
    scenario = "".join(f", {key} {'/'.join(map(str, values))}"
                       for key, values in results.get("scenario", {}).items())
    return (f"{e['title']}{scenario}: {s['budget']} of training per run, seeds {seeds or 'none finished'}, "
            f"each run's best "
            f"of {s['candidates']} checkpoints (on {s['selection_episodes']} selection episodes of their own) "
            f"evaluated on {s['eval_episodes']} episodes; mean over seeds [95 % bootstrap interval]{paper}")


def markdown(results: dict) -> str:
    names, with_paper = variants(results), bool(results["paper"]["columns"])
    head = ["metric", "unit", "better"]
    for v in names:
        head += [v] + ([f"{v} (paper)"] if with_paper else [])
    lines = [f"# {results['experiment']['name']}", "", headline(results), "",
             "| " + " | ".join(head) + " |", "|" + "---|" * 3 + "---:|" * (len(head) - 3)]
    for row in rows(results):
        cells = [row["metric"], row["unit"], row["better"]]
        for v in names:
            cells.append(f"**{row['cells'][v]}**" if v in row["bold"] else row["cells"][v])
            if with_paper:
                cells.append(fmt(row["paper"][v]))
        lines.append("| " + " | ".join(cells) + " |")
    missing = results.get("unfinished", [])
    if missing:
        lines += ["", "Not finished: " + ", ".join(f"{m['variant']} seed {m['seed']} ({m['state']})"
                                                  for m in missing)]
    lines += ["", "crash_vehicle: vehicle-steps in contact (the paper's unit); crash_pairs: contacting pairs per "
              "step; crashed_vehicles: distinct vehicles with a contact. Bold: the better variant of the row."]
    lines += ["", "Training stability (training success at the end over its peak, smoothed; >= 0.9 holds): " + "; ".join(
        f"{v} " + ", ".join(f"seed {r['seed']} {stability(r):.2f}" for r in sorted(
            (r for r in results["runs"] if r["variant"] == v), key=lambda r: r["seed"])) for v in names)]
    compared = comparisons(results)
    if compared:
        lines += ["", f"## Against {compared[0]['against']}", "",
                  "Difference of the means over seeds, its 95 % bootstrap interval, and whether the interval "
                  "excludes zero (with 3 seeds a screen, to confirm on more).", "",
                  "| variant | metric | better | difference | 95 % interval | verdict |", "|---|---|---|---:|---:|---|"]
        for c in compared:
            span = "–" if c["low"] != c["low"] else f"[{fmt(c['low'])}, {fmt(c['high'])}]"
            lines.append(f"| {c['variant']} | {c['metric']} | {c['better']} | {fmt(c['difference'])} | {span} "
                         f"| {c['verdict']} |")
    return "\n".join(lines) + "\n"


def write_csv(results: dict, path: Path) -> None:
    names = variants(results)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        keys = ("mean", "low", "high", "std", "seeds")
        writer.writerow(["metric", "unit", "better"] + [f"{v} {k}" for v in names for k in keys + ("paper",)])
        for row in rows(results):
            writer.writerow([row["metric"], row["unit"], row["better"]] + [
                x for v in names for x in [row["stats"][v][k] for k in keys] + [row["paper"][v]]])


def console_table(results: dict) -> Table:
    table = Table(title=results["experiment"]["name"], caption="bold: the better variant of the row")
    table.add_column("metric")
    for v in variants(results):
        table.add_column(v[:24], justify="right")
    for row in rows(results):
        table.add_row(row["metric"], *[f"[bold]{row['cells'][v]}[/bold]" if v in row["bold"] else row["cells"][v]
                                       for v in variants(results)])
    return table


def plot_metrics(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names, agg, paper = variants(results), aggregate(results), results["paper"]["columns"]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    x = np.arange(len(names))
    for ax, metric in zip(axes.ravel(), KEY_METRICS):
        means = [agg[v][metric]["mean"] for v in names]
        bars = np.nan_to_num(np.array(means, dtype=float))
        low = np.array([agg[v][metric]["low"] for v in names], dtype=float)
        high = np.array([agg[v][metric]["high"] for v in names], dtype=float)
        ax.bar(x, bars, color="tab:blue", alpha=0.8, label="ours")
        known = np.isfinite(low) & np.isfinite(high)  # one seed has no interval: no bar is drawn for it
        ax.errorbar(x[known], bars[known], yerr=[bars[known] - low[known], high[known] - bars[known]], fmt="none",
                    ecolor="black", capsize=4)
        for i in np.flatnonzero(~known & (np.array([agg[v][metric]["seeds"] for v in names]) == 1)):
            ax.annotate("1 seed", (x[i], bars[i]), ha="center", va="bottom", fontsize=7, color="dimgray")
        theirs = [paper.get(v, {}).get(metric, math.nan) for v in names]
        if any(t == t for t in theirs):
            ax.scatter(x, theirs, marker="D", color="black", zorder=3, label="paper")
            ax.legend(fontsize=8)
        if _wide(means + theirs):  # DDPG's 16,543 crash vehicle-steps beside PPO's 31
            ax.set_yscale("symlog", linthresh=1.0)
            ax.set_ylim(bottom=0)
        ax.set_title(f"{metric} [{UNITS[metric]}], {BETTER[metric]} is better", fontsize=9)
        ax.set_xticks(x, [textwrap.fill(v, 16) for v in names], fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"{results['experiment']['name']}: mean over seeds, 95 % bootstrap interval")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _wide(values: list[float]) -> bool:
    positive = [v for v in values if v == v and v > 0]
    return len(positive) > 1 and max(positive) > 50 * min(positive)


def plot_curves(results: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    from optima.app.curves import smooth

    paths = []
    for variant in variants(results):
        runs = sorted((r for r in results["runs"] if r["variant"] == variant), key=lambda r: r["seed"])
        drawn = lambda key: any(np.isfinite(np.array(r["curve"].get(key, []), dtype=float)).any() for r in runs)
        panels = CURVE_PANELS + tuple(p for p in DIAGNOSTIC_PANELS if drawn(p[0]))  # not a column no run filled
        rows = 1 if len(panels) == len(CURVE_PANELS) else 1 + -(-(len(panels) - 2) // 2)
        fig, axes = plt.subplots(rows, 2, figsize=(11, 4 * rows), squeeze=False)
        for run in runs:
            samples = np.array(run["curve"]["samples"], dtype=float)
            for ax, (key, _) in zip(axes.ravel(), panels):
                if key in run["curve"]:
                    ax.plot(samples, smooth(np.array(run["curve"][key], dtype=float)), label=f"seed {run['seed']}")
        for ax in axes.ravel()[len(panels):]:
            ax.set_visible(False)
        for ax, (_, label) in zip(axes.ravel(), panels):
            ax.set_title(label, fontsize=10)
            ax.set_xlabel("training samples consumed (agent-steps)", fontsize=9)
            ax.xaxis.set_major_formatter(EngFormatter())
            ax.grid(alpha=0.3)
            if ax.lines:
                ax.legend(fontsize=8)
        fig.suptitle(f"{results['experiment']['name']}: {variant}")
        fig.tight_layout()
        path = out / f"curves-{slug(variant)}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def write_all(results: dict, out: Path, console: Console | None = None) -> None:
    out = Path(out)
    (out / "table.md").write_text(markdown(results))
    write_csv(results, out / "table.csv")
    with open(out / "comparisons.csv", "w", newline="") as f:
        fields = ("variant", "against", "metric", "better", "difference", "low", "high", "verdict")
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(comparisons(results))
    plot_metrics(results, out / "metrics.png")
    plot_curves(results, out)
    cross = crosseval.write(results, out)
    mixed = mixes.write(results, out)
    if console is not None:
        console.print(console_table(results))
        console.print(f"wrote {out}/table.md, table.csv, comparisons.csv, results.json, metrics.png, curves-*.png"
                      + (", cross.md, cross.csv" if cross else "") + (", mix.md, mix.csv" if mixed else ""))
