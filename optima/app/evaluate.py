"""Evaluation of a checkpoint: the paper's metrics over N episodes (mean and std), tables, MCAP recordings."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from optima.algos import make_policy, spec_for
from optima.config import ConfigError, ScenarioConfig, load_config, to_dict
from optima.rl.checkpoint import CheckpointError, load_module, module_state, read_meta, resolve_checkpoint
from optima.rl.nets import act_on_arrays
from optima.sim.core import IntersectionVecEnv, StepResult
from optima.sim.metrics import ALL_METRICS, CLASS_METRICS, CLASSES, TABLE_METRICS, UNITS


def policy_actions(policy, res: StepResult, deterministic: bool = True) -> np.ndarray:
    """Any algorithm's policy (deterministic by default, as evaluation always is) on a StepResult."""
    out = act_on_arrays(policy, res.observation, res.neighbours, res.global_state, res.active, deterministic)
    return np.clip(out["action"], -1.0, 1.0)


def evaluate(model, scenario: ScenarioConfig, episodes: int, num_envs: int = 10, seed: int = 1000,
             recorder=None, progress: bool = True, deterministic: bool = True) -> list[dict[str, float]]:
    """Run until `episodes` episodes have finished; returns their metrics in order of completion.

    Deterministic (the policy's mean action, the paper's evaluation) unless told otherwise: a policy that
    moves only by its exploration noise stands still there, and the stochastic evaluation shows the gap.

    `num_envs` environments step together with one forward pass per step for all of them (the default
    evaluates every episode at once). The display counts finished episodes and steps: episodes end near the
    horizon or all at once, so the estimate is the time to the horizon, an upper bound.
    """
    model.eval()
    if not deterministic:
        torch.manual_seed(seed)  # the sampled actions, like the episodes, repeat with the seed
    env = IntersectionVecEnv(scenario, num_envs=min(num_envs, episodes))
    res = env.reset(seed=seed)
    results: list[dict[str, float]] = []
    rounds = -(-episodes // env.num_envs)
    columns = (TextColumn("[bold]eval"), BarColumn(bar_width=None), TextColumn("{task.fields[done]}"),
               TimeElapsedColumn(), TextColumn("at most"), TimeRemainingColumn(compact=True))
    with Progress(*columns, disable=not progress, expand=True) as bar:
        task = bar.add_task("eval", total=rounds * scenario.horizon, done=f"0/{episodes} episodes")
        while len(results) < episodes:
            actions = policy_actions(model, res, deterministic)
            if recorder is not None:
                recorder.before_step(env, actions)
            res = env.step(actions)
            if recorder is not None:
                recorder.after_step(env, res)
            for _, metrics in sorted(res.episode_metrics.items()):
                if len(results) < episodes:
                    results.append(metrics)
            finished_rounds = len(results) // env.num_envs
            bar.update(task, completed=max(finished_rounds * scenario.horizon,
                                           bar.tasks[0].completed + 1), done=f"{len(results)}/{episodes} episodes")
    return results


def summarize(results: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Mean and std of every metric over the episodes (and of the per-class ones, where humans drove in all)."""
    out = {}
    mixed = bool(results) and all("cav_success" in r for r in results)
    for key in ALL_METRICS + (CLASS_METRICS if mixed else ()):
        values = np.array([r[key] for r in results], dtype=float)
        finite = values[np.isfinite(values)]
        out[key] = {"mean": float(finite.mean()) if finite.size else math.nan,
                    "std": float(finite.std()) if finite.size else math.nan, "episodes": int(finite.size)}
    return out


def _rows(summary: dict[str, dict[str, float]]) -> tuple[list[str], list[list[str]]]:
    """The report's columns and rows: every table metric's mean and std, and its CAV and human means where
    humans drove."""
    classes = [c for c in CLASSES if f"{c}_success" in summary]
    columns = ["metric", "unit", "mean", "std"] + [f"{c} mean" for c in classes]
    rows = [[key, UNITS[key], f"{summary[key]['mean']:.3f}", f"{summary[key]['std']:.3f}"]
            + [f"{summary[f'{c}_{key}']['mean']:.3f}" for c in classes] for key in TABLE_METRICS]
    return columns, rows


def table(summary: dict[str, dict[str, float]], title: str) -> Table:
    t = Table(title=title)
    columns, rows = _rows(summary)
    for col in columns:
        t.add_column(col, justify="left" if col in ("metric", "unit") else "right")
    for row in rows:
        t.add_row(*row)
    return t


def markdown(summary: dict[str, dict[str, float]], title: str) -> str:
    columns, rows = _rows(summary)
    lines = [f"# {title}", "", "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def write_reports(summary: dict, results: list[dict], out_dir: Path, title: str, console: Console | None = None,
                  run: dict | None = None) -> None:
    """eval.json (the summary, every episode and, from `optima train`, the run's own summary: samples,
    restarts, what faults lost), eval.md and the table on the console."""
    out_dir.mkdir(parents=True, exist_ok=True)
    report = {"summary": summary, "episodes": results, **({"run": run} if run is not None else {})}
    (out_dir / "eval.json").write_text(json.dumps(report, indent=2))
    (out_dir / "eval.md").write_text(markdown(summary, title))
    if console is not None:
        console.print(table(summary, title))


def load_policy(path, device="cpu", overrides: tuple[str, ...] = ()):
    """(policy, meta, config) of a checkpoint of any algorithm; the config is the run's own, saved with it."""
    path = resolve_checkpoint(path)
    meta = read_meta(path)
    if not isinstance(meta.get("config"), str):
        raise CheckpointError(f"{path}/meta.json holds no run config (needed to rebuild the policy)")
    try:
        saved = load_config(None, [], text=meta["config"])
    except ConfigError as exc:
        raise CheckpointError(f"{path}/meta.json: the saved config is invalid ({exc})") from None
    config = load_config(None, list(overrides), text=meta["config"]) if overrides else saved
    if spec_for(config) != spec_for(saved):  # name the settings, not the tensor shapes they would mismatch
        was, now = to_dict(saved), to_dict(config)
        changed = [f"{section}.{key}={now[section][key]} (trained with {value})" for section, keys in was.items()
                   if isinstance(keys, dict) for key, value in keys.items() if now[section][key] != value]
        raise CheckpointError(f"{path}: {'; '.join(changed)} changes the policy's input or layer sizes; the "
                              "checkpoint runs only on the sizes it was trained with")
    policy = make_policy(config).to(device)
    load_module(policy, module_state(path, "policy", device), f"{path} (policy)")
    return policy.eval(), meta, config
