"""Which checkpoint a run's evaluation reports: the best of its last ones on selection episodes of their own.

A policy late in training moves between checkpoints a few updates apart, and its mean action (what evaluation
drives) can jam a scene that its sampled actions cross: on the 40-vehicle default at 60M samples, checkpoints
500 updates apart left 0 to 6 vehicles a scene late (docs/safe-policies.md, twenty-eighth round). So `optima
train` and `optima experiment` evaluate the best of `run.select_checkpoints` checkpoints, evenly spaced over the
last `run.select_window` of the run's checkpoints, each driving `run.select_episodes` deterministic episodes from
seeds no evaluation episode shares. Best: within the constraint's limit (the episode cost the learner bounds,
from the metrics), then the most arrivals, then the fewest crash vehicle-steps, then the later one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from optima.app.evaluate import evaluate, summarize
from optima.config import OptimaConfig
from optima.policies import load_policy, with_partners
from optima.rl.checkpoint import resolve_checkpoint
from optima.sim.config import ScenarioConfig

SELECTION_SEED = 500_000
"""selection episodes start at run.seed + this; the evaluation's at run.seed + EVAL_SEED"""
EVAL_SEED = 1000


def spread(items: list, count: int) -> list:
    """At most `count` of `items`, evenly spaced, the last always among them and the first from two on, in
    order."""
    if len(items) <= count or count < 2:
        return list(items[-count:]) if items else []
    return [items[i] for i in np.unique(np.linspace(0, len(items) - 1, count).round().astype(int))]


def candidates(checkpoints: Path, count: int, window: float = 1.0) -> list[Path]:
    """Up to `count` checkpoints, evenly spaced over the last `window` (a fraction) of the run's, the last one
    always included."""
    written = sorted(p for p in Path(checkpoints).glob("update-*") if (p / "meta.json").is_file())
    return spread(written[min(int(len(written) * (1.0 - window)), max(len(written) - 1, 0)):], count)


def episode_cost(means: dict[str, float], scenario: ScenarioConfig) -> float:
    """An evaluation's mean episode cost in the constraint's terms (optima.sim.costs.cost_of summed over an
    episode): crash vehicle-steps, and the exits, timeouts and reversing steps at their scenario prices."""
    return (means["crash_vehicle"] + scenario.cost_out_of_road * means["out_of_road"]
            + scenario.cost_timeout * means["timed_out"] + scenario.cost_reverse * means["reversing"])


def cost_limit(config: OptimaConfig) -> float | None:
    """The limit the run's constraint ends at; None for a run without one."""
    if getattr(config.algorithm, "constraint", "off") == "off":  # only an algorithm with one has the key
        return None
    return float(config.algorithm.cost_limit)


def best(rows: list[dict[str, float]], limit: float | None) -> int:
    """The index of the best candidate: within `limit` (the episode cost; None: every one is), then the most
    arrivals; outside it, the lowest cost; ties to fewer crash vehicle-steps, then to the later one."""
    def rank(i: int) -> tuple:
        row = rows[i]
        within = limit is None or row["cost"] <= limit
        return within, row["success"] if within else -row["cost"], -row["crash_vehicle"], i
    return max(range(len(rows)), key=rank)


def choose(config: OptimaConfig, picks: list[Path], episodes: int, on_each=None):
    """(index of the best of `picks`, its (policies, groups) as `evaluate` takes them, a row per candidate).
    `on_each(i)` is called before candidate i drives (progress)."""
    rows, scenes = [], []
    for i, path in enumerate(picks):
        if on_each is not None:
            on_each(i)
        model, meta, _ = load_policy(path)
        scene, groups = with_partners(model, config)  # the scene it trained in: beside its partners, if any
        if len(picks) > 1:
            summary = summarize(evaluate(scene, config.scenario, episodes, num_envs=min(config.run.eval_envs, episodes),
                                         progress=False, seed=config.run.seed + SELECTION_SEED, groups=groups))
            means = {k: v["mean"] for k, v in summary.items() if isinstance(v, dict) and "mean" in v}
            rows.append({"checkpoint": path.name, "version": int(meta["version"]), "success": means["success"],
                         "crash_vehicle": means["crash_vehicle"], "cost": episode_cost(means, config.scenario)})
        else:
            rows.append({"checkpoint": path.name, "version": int(meta["version"])})
        scenes.append((scene, groups))
    chosen = best(rows, cost_limit(config)) if len(picks) > 1 else 0
    return chosen, scenes[chosen], rows


def choose_in(run: Path, overrides: tuple[str, ...] = ()) -> tuple[Path, list[dict]]:
    """The best of a run's late checkpoints (`run`: its folder, checkpoints folder or one of them) by its own
    config's run.select_* keys, `overrides` over them; with each candidate's row."""
    latest = resolve_checkpoint(run)
    _, _, config = load_policy(latest, overrides=overrides)
    picks = candidates(latest.parent, config.run.select_checkpoints, config.run.select_window)
    chosen, _, rows = choose(config, picks, config.run.select_episodes)
    return picks[chosen], rows
