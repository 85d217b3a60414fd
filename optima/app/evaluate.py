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

from optima.config import ConfigError, OptimaConfig, ScenarioConfig, group_name, vehicles_entry
from optima.policies import load_group, load_policy
from optima.rl.checkpoint import resolve_checkpoint
from optima.rl.nets import act_on_arrays
from optima.sim.core import IntersectionVecEnv, StepResult
from optima.sim.metrics import ALL_METRICS, TABLE_METRICS, UNITS


def policy_actions(policy, res: StepResult, deterministic: bool = True, active=None) -> np.ndarray:
    """Any algorithm's policy (deterministic by default, as evaluation always is) on a StepResult (on the rows
    of `active`, res.active by default)."""
    out = act_on_arrays(policy, res.observation, res.neighbours, res.global_state,
                        res.active if active is None else active, deterministic)
    return np.clip(out["action"], -1.0, 1.0)


def mixed_actions(policies: list, env: IntersectionVecEnv, res: StepResult, deterministic: bool) -> np.ndarray:
    """Several policies in one scene: each acts for the slots `env.groups` gives its group."""
    actions = np.zeros(res.observation.shape[:2] + (2,))
    for g, policy in enumerate(policies):
        mine = (env.groups == g) & res.active
        if mine.any():
            actions = np.where(mine[..., None], policy_actions(policy, res, deterministic, mine), actions)
    return actions


def evaluate(model, scenario: ScenarioConfig, episodes: int, num_envs: int = 10, seed: int = 1000,
             recorder=None, progress: bool = True, deterministic: bool = True,
             groups: tuple[tuple[str, int], ...] = ()) -> list[dict[str, float]]:
    """Run until `episodes` episodes have finished; returns their metrics in order of completion.

    Deterministic (the policy's mean action, the paper's evaluation) unless told otherwise: a policy that
    moves only by its exploration noise stands still there, and the stochastic evaluation shows the gap.

    `num_envs` environments step together with one forward pass per step for all of them (the default
    evaluates every episode at once). The display counts finished episodes and steps: episodes end near the
    horizon or all at once, so the estimate is the time to the horizon, an upper bound.

    With `groups` ((name, vehicles) per policy), `model` is a list of policies, one per group: each drives
    its group's vehicles, dealt out at random every episode, and the metrics come per group as well.
    """
    policies = list(model) if groups else [model]
    for policy in policies:
        policy.eval()
    if not deterministic:
        torch.manual_seed(seed)  # the sampled actions, like the episodes, repeat with the seed
    env = IntersectionVecEnv(scenario, num_envs=min(num_envs, episodes))
    env.policy_groups = groups
    res = env.reset(seed=seed)
    results: list[dict[str, float]] = []
    rounds = -(-episodes // env.num_envs)
    columns = (TextColumn("[bold]eval"), BarColumn(bar_width=None), TextColumn("{task.fields[done]}"),
               TimeElapsedColumn(), TextColumn("at most"), TimeRemainingColumn(compact=True))
    with Progress(*columns, disable=not progress, expand=True) as bar:
        task = bar.add_task("eval", total=rounds * scenario.horizon, done=f"0/{episodes} episodes")
        while len(results) < episodes:
            actions = mixed_actions(policies, env, res, deterministic) if groups else \
                policy_actions(model, res, deterministic)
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
    per_class = sorted(set.intersection(*(set(r) for r in results)) - set(ALL_METRICS)) if results else []
    for key in ALL_METRICS + tuple(per_class):
        values = np.array([r[key] for r in results], dtype=float)
        finite = values[np.isfinite(values)]
        out[key] = {"mean": float(finite.mean()) if finite.size else math.nan,
                    "std": float(finite.std()) if finite.size else math.nan, "episodes": int(finite.size)}
    return out


def _rows(summary: dict[str, dict[str, float]]) -> tuple[list[str], list[list[str]]]:
    """The report's columns and rows: every table metric's mean and std, and its CAV and human means where
    humans drove."""
    classes = [k[:-len("_success")] for k in summary if k.endswith("_success") and k != "success"]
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


def load_mix(entries: list[str], overrides: tuple[str, ...] = ()) -> tuple[list, tuple, OptimaConfig]:
    """`optima eval --mix PATH=VEHICLES ...`: (policies, groups, config) — each checkpoint's policy (any
    algorithm and policy kind), the groups named after their run folders, and the first one's config, whose
    scenario the scene is (with `overrides`). Every policy must read that scenario's observation as it was
    trained on it; one that cannot is named with the sizes that differ."""
    policies, groups, config = [], [], None
    for entry in entries:
        path, count = vehicles_entry(entry, "--mix")
        found = resolve_checkpoint(path)
        if config is None:
            policy, _, config = load_policy(found, overrides=overrides)
        else:
            policy, _ = load_group(found, config)
        policies.append(policy)
        groups.append((group_name(found, [g for g, _ in groups]), count))
    agents = config.scenario.num_vehicles - config.scenario.human_count
    if sum(count for _, count in groups) != agents:
        raise ConfigError(f"--mix: the vehicles add up to {sum(c for _, c in groups)}, but the scene has {agents} "
                          f"for policies (scenario.num_vehicles {config.scenario.num_vehicles} - human_vehicles "
                          f"{config.scenario.human_count})")
    return policies, tuple(groups), config
