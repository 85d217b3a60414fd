"""A search's outputs, rebuilt from its study alone (`optima tune report DIR`): trials.csv (one row per trial),
tune.md (the trials best first, the best feasible one's settings as --set arguments, the settings' importance),
best.json and history.png (the objective per trial with the best so far; the pruning curve of every trial)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import optuna
from optuna.trial import TrialState

from optima.files import write_atomic
from optima.sim.metrics import BETTER, UNITS

REPORTS = 20
"""intermediate values per trial (the pruning curve): one every 5 % of its budget"""
IMPORTANCE_TRIALS = 4
"""finished trials before the settings' importance (Optuna's fANOVA) is worth printing"""


def fmt(value) -> str:
    if isinstance(value, bool) or not isinstance(value, float):
        return str(value).lower() if isinstance(value, bool) else str(value)
    return f"{value:.3g}" if value != 0 and (abs(value) < 1e-2 or abs(value) >= 1e4) else f"{value:.4g}"


def feasible(trial: optuna.trial.FrozenTrial) -> bool:
    return trial.state == TrialState.COMPLETE and all(c <= 0 for c in trial.constraints.values())


def ranked(study: optuna.Study, search) -> list[optuna.trial.FrozenTrial]:
    """Finished trials, feasible ones first, each group best first; then pruned, then failed."""
    sign = -1.0 if search.direction == "maximize" else 1.0
    order = {TrialState.COMPLETE: 0, TrialState.PRUNED: 1, TrialState.FAIL: 2}
    trials = [t for t in study.trials if t.state in order]
    return sorted(trials, key=lambda t: (order[t.state], not feasible(t),
                                         sign * t.value if t.state == TrialState.COMPLETE else math.inf, t.number))


def best(study: optuna.Study, search) -> optuna.trial.FrozenTrial | None:
    first = next(iter(ranked(study, search)), None)
    return first if first is not None and feasible(first) else None


def as_sets(params: dict) -> list[str]:
    return [f"{k}={json.dumps(v) if isinstance(v, (bool, list)) else v}" for k, v in params.items()]


def best_line(study: optuna.Study, search) -> str:
    top = best(study, search)
    if top is None:
        return "no feasible trial yet"
    sets = " ".join(f"--set {s}" for s in as_sets(top.params))
    return f"best: trial {top.number}, {search.objective} {top.value:.3f}; {sets}"


def state_of(trial: optuna.trial.FrozenTrial) -> str:
    if trial.state == TrialState.PRUNED:
        return f"pruned at {100 * trial.user_attrs.get('pruned_at', 0):.0f} %"
    if trial.state == TrialState.FAIL:
        return "interrupted" if trial.user_attrs.get("interrupted") else "failed"
    if trial.state == TrialState.COMPLETE:
        return "feasible" if feasible(trial) else "infeasible"
    return trial.state.name.lower()


def objective_value(trial: optuna.trial.FrozenTrial) -> float:
    """The evaluation's objective; NaN for a trial without one (Optuna keeps a pruned trial's last curve value)."""
    return float(trial.value) if trial.state == TrialState.COMPLETE else math.nan


def last_curve(trial: optuna.trial.FrozenTrial) -> float:
    """The pruning curve's last reported value."""
    return trial.intermediate_values[max(trial.intermediate_values)] if trial.intermediate_values else math.nan


def write_csv(study: optuna.Study, search, path: Path) -> None:
    keys = [d.key for d in search.space]
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["trial", "state", search.objective, *search.require, "samples",
                         f"training {search.prune_curve or 'curve'} (last reported)", *keys, "folder"])
        for t in sorted(study.trials, key=lambda t: t.number):
            seeds = t.user_attrs.get("seeds", {}).values()
            mean = lambda m: float(np.mean([s[m] for s in seeds])) if seeds else math.nan
            writer.writerow([t.number, state_of(t), objective_value(t), *[mean(m) for m in search.require],
                             t.user_attrs.get("samples", math.nan), last_curve(t),
                             *[t.params.get(k, "") for k in keys], t.user_attrs.get("folder", "")])


def importance(study: optuna.Study) -> dict[str, float]:
    complete = [t for t in study.trials if t.state == TrialState.COMPLETE]
    if len(complete) < IMPORTANCE_TRIALS or len({tuple(sorted(t.params.items())) for t in complete}) < 2:
        return {}
    try:
        return optuna.importance.get_param_importances(study)
    except (RuntimeError, ValueError):  # e.g. every trial with the same value: nothing to apportion
        return {}


def markdown(study: optuna.Study, search) -> str:
    keys = [d.key for d in search.space]
    unit = UNITS.get(search.objective, "")
    require = ", ".join(f"{m} {'>=' if BETTER[m] == 'higher' else '<='} {b:g}" for m, b in search.require.items())
    lines = [f"# {search.name}", "", f"{search.title}: {search.objective} [{unit}], {BETTER[search.objective]} is "
             f"better{'; required: ' + require if require else ''}; {search.seeds} seed(s) a trial, "
             f"{search.budget} each; TPE (seed {search.sampler_seed})"
             + (f", median pruning on the training {search.prune_curve} from {100 * search.prune_after:.0f} % of "
                "the budget" if search.prune_curve else "") + ".", ""]
    top = best(study, search)
    lines += [f"Best feasible: trial {top.number}, {search.objective} {top.value:.3f}: `"
              + " ".join(f"--set {s}" for s in as_sets(top.params)) + "`" if top else "No feasible trial yet.", ""]
    curve = [f"training {search.prune_curve}"] if search.prune_curve else []
    head = ["trial", "state", search.objective, *search.require, *curve, *keys]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for t in ranked(study, search):
        seeds = t.user_attrs.get("seeds", {}).values()
        req = [fmt(float(np.mean([s[m] for s in seeds]))) if seeds else "" for m in search.require]
        shown = lambda v: "" if math.isnan(v) else fmt(v)
        lines.append("| " + " | ".join([str(t.number), state_of(t), shown(objective_value(t)), *req,
                                        *([shown(last_curve(t))] if curve else []),
                                        *[fmt(t.params.get(k, "")) for k in keys]]) + " |")
    weights = importance(study)
    if weights:
        lines += ["", "Importance of the settings (Optuna's fANOVA over the finished trials): "
                  + ", ".join(f"{k} {v:.2f}" for k, v in weights.items()) + "."]
    return "\n".join(lines) + "\n"


def plot(study: optuna.Study, search, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.2))
    done = sorted((t for t in study.trials if t.state == TrialState.COMPLETE), key=lambda t: t.number)
    for group, style in ((True, dict(color="tab:blue")), (False, dict(facecolors="none", edgecolors="tab:gray"))):
        picked = [t for t in done if feasible(t) == group]
        left.scatter([t.number for t in picked], [t.value for t in picked], s=28, zorder=3,
                     label="feasible" if group else "infeasible", **style)
    best_so_far, line = None, []
    sign = 1.0 if search.direction == "maximize" else -1.0
    for t in done:
        if feasible(t) and (best_so_far is None or sign * t.value > sign * best_so_far):
            best_so_far = t.value
        line.append(best_so_far if best_so_far is not None else np.nan)
    left.step([t.number for t in done], line, where="post", color="tab:red", label="best feasible so far")
    left.set_xlabel("trial")
    left.set_ylabel(f"{search.objective} [{UNITS.get(search.objective, '')}]")
    left.set_title(f"objective ({BETTER[search.objective]} is better)", fontsize=10)
    left.legend(fontsize=8)
    for t in study.trials:
        points = sorted(t.intermediate_values.items())
        if points:
            pruned = t.state == TrialState.PRUNED
            right.plot([s / REPORTS for s, _ in points], [v for _, v in points], linestyle="--" if pruned else "-",
                       marker=".", color="tab:gray" if pruned else "tab:blue", alpha=0.8, linewidth=1.0)
    right.set_xlabel("fraction of the budget (dashed: pruned)")
    right.set_title(f"training {search.prune_curve or 'curve'} as the pruner saw it", fontsize=10)
    for ax in (left, right):
        ax.grid(alpha=0.3)
    fig.suptitle(search.title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_all(study: optuna.Study, search, out: Path) -> None:
    write_csv(study, search, out / "trials.csv")
    write_atomic(out / "tune.md", markdown(study, search))
    top = best(study, search)
    write_atomic(out / "best.json", json.dumps(
        {"trial": top.number, "value": top.value, "params": top.params, "set": as_sets(top.params),
         "seeds": top.user_attrs.get("seeds", {})} if top else {"trial": None}, indent=2))
    plot(study, search, out / "history.png")
