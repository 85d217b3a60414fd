"""`optima tune`: a hyperparameter search over a recipe with Optuna. TPE proposes the settings, each trial trains
and evaluates like an experiment's variant (optima/experiments/job.py: the same processes, checkpoint choice and
evaluation), the median rule stops a trial whose training curve falls behind the others', and the study lives in
SQLite in the search's folder, so the same command resumes it (an interrupted trial is tried again with its
settings, from its checkpoint).

A declaration (YAML):

    title: the constrained phase's step size on eight vehicles
    budget: 400K                                 # each trial's training budget, per seed
    set: {scenario.num_vehicles: 8}              # every trial's overrides, on the embedded default
    space:                                       # the searched keys
      ppo.lr: {low: 1.0e-4, high: 1.0e-3, log: true}
      ppo.epochs: {low: 2, high: 8}              # integers when both bounds are
      ppo.anneal_lr: {choices: [true, false]}
    objective: crash_vehicle                     # an evaluation metric; its better direction is the study's
    require: {success: 7.0}                      # optional: at least this (at most, for a lower-is-better
                                                 #   metric), else the trial is infeasible
    prune: {curve: crash_vehicle, after: 0.5}    # optional: the training curve the median rule compares
    trials: 20
    seeds: 1                                     # seeds per trial, run side by side; the objective is their mean

Folder (tune/<name>/<timestamp>/): search.json (what must match to resume), study.db, trials/<number>/ (jobs/ and
runs/ as an experiment's), trials.csv, tune.md, best.json, history.png (tune_report.py).
"""

from __future__ import annotations

import csv
import json
from dataclasses import asdict, dataclass, replace
from datetime import datetime
from pathlib import Path

import numpy as np
import optuna
from optuna.trial import TrialState
from rich.console import Console

from optima.app.curves import smooth
from optima.budget import parse_budget
from optima.config import ConfigError
from optima.experiments import runner, tune_report
from optima.experiments.job import write_json
from optima.experiments.spec import Experiment, check_overrides, read_declaration, resolve
from optima.sim.metrics import BETTER

KEYS = {"title", "description", "budget", "set", "space", "objective", "require", "prune", "trials", "seeds",
        "sampler_seed"}
CURVE_BETTER = {"success_rate": "higher", "crash_vehicle": "lower", "episode_cost": "lower",
                "episode_return": "higher"}
"""curves.csv columns the pruner may compare, and which way they get better"""
STARTUP_TRIALS = 2
"""trials that finish before the median rule prunes any"""


class TrialFailed(RuntimeError):
    """A trial's training or evaluation failed (its job.log says why); the study goes on with the next."""


@dataclass(frozen=True)
class Dimension:
    key: str
    low: float = 0.0
    high: float = 0.0
    log: bool = False
    integer: bool = False
    choices: tuple = ()

    def suggest(self, trial: optuna.Trial):
        if self.choices:
            return trial.suggest_categorical(self.key, list(self.choices))
        if self.integer:
            return trial.suggest_int(self.key, int(self.low), int(self.high), log=self.log)
        return trial.suggest_float(self.key, self.low, self.high, log=self.log)

    def corners(self) -> list:
        if self.choices:
            return list(self.choices)
        return [int(self.low), int(self.high)] if self.integer else [self.low, self.high]


@dataclass(frozen=True)
class Search:
    name: str
    title: str
    budget: str
    shared: dict
    space: tuple[Dimension, ...]
    objective: str
    require: dict
    prune_curve: str = ""
    prune_after: float = 0.0
    trials: int = 20
    seeds: int = 1
    sampler_seed: int = 0
    description: str = ""
    source: str = ""

    @property
    def direction(self) -> str:
        return "maximize" if BETTER[self.objective] == "higher" else "minimize"

    def declaration(self) -> dict:
        """What defines the study (compared when a rerun resumes); `trials` may grow."""
        return {k: v for k, v in json.loads(json.dumps(asdict(self))).items()
                if k not in ("trials", "description", "source")}

    def experiment(self, number: int, params: dict) -> Experiment:
        return Experiment(name=f"{self.name}-trial-{number}", title=self.title, variants={"trial": params},
                          shared=self.shared, budget=self.budget, source=self.source)


def _number(value, where: str) -> float:
    try:  # YAML reads 1e-4 (no dot) as a string
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where} must be a number, got {value!r}") from None


def _dimension(key: str, data, where: str) -> Dimension:
    check_overrides({key: None}, where)  # a section.key the runner does not set itself
    if not isinstance(data, dict):
        raise ConfigError(f"{where}.{key} must be {{low, high[, log]}} or {{choices: [...]}}")
    unknown = sorted(set(data) - {"low", "high", "log", "choices"})
    if unknown:
        raise ConfigError(f"{where}.{key}: unknown key {unknown[0]!r} (expected low, high, log or choices)")
    if "choices" in data:
        if set(data) != {"choices"} or not isinstance(data["choices"], list) or len(data["choices"]) < 2:
            raise ConfigError(f"{where}.{key}.choices must be a list of two or more values, alone")
        return Dimension(str(key), choices=tuple(data["choices"]))
    if "low" not in data or "high" not in data:
        raise ConfigError(f"{where}.{key} needs low and high (or choices)")
    low, high = _number(data["low"], f"{where}.{key}.low"), _number(data["high"], f"{where}.{key}.high")
    log = data.get("log", False)
    if not isinstance(log, bool):
        raise ConfigError(f"{where}.{key}.log must be true or false, got {log!r}")
    if not low < high:
        raise ConfigError(f"{where}.{key}: low must be below high, got {low} and {high}")
    if log and low <= 0:
        raise ConfigError(f"{where}.{key}: a log range needs low > 0, got {low}")
    integer = all(isinstance(data[b], int) and not isinstance(data[b], bool) for b in ("low", "high"))
    return Dimension(str(key), low, high, log, integer)


def parse(path: Path) -> Search:
    """Read and check a search declaration; every problem is one ConfigError naming the file and the key."""
    where = str(path)
    data = read_declaration(path, "search", KEYS, ("title", "space", "objective"))
    if not isinstance(data["space"], dict) or not data["space"]:
        raise ConfigError(f"search {where}: space must be a non-empty mapping of setting -> range or choices")
    space = tuple(_dimension(k, v, f"search {where}: space") for k, v in data["space"].items())
    shared = check_overrides(data.get("set") or {}, f"search {where}: set")
    both = sorted(set(shared) & {d.key for d in space})
    if both:
        raise ConfigError(f"search {where}: {both[0]} is both in set and in space")
    objective = str(data["objective"])
    if objective not in BETTER:
        raise ConfigError(f"search {where}: objective {objective!r} is not an evaluation metric "
                          f"(one of {', '.join(BETTER)})")
    require = data.get("require") or {}
    if not isinstance(require, dict) or any(m not in BETTER for m in require):
        raise ConfigError(f"search {where}: require must map evaluation metrics to bounds, got {require!r}")
    require = {m: _number(b, f"search {where}: require.{m}") for m in sorted(require) for b in [require[m]]}
    prune = data.get("prune") or {}
    if not isinstance(prune, dict) or set(prune) - {"curve", "after"}:
        raise ConfigError(f"search {where}: prune must be {{curve, after}}, got {prune!r}")
    curve = str(prune.get("curve", "")) if prune else ""
    if prune and curve not in CURVE_BETTER:
        raise ConfigError(f"search {where}: prune.curve must be one of {', '.join(CURVE_BETTER)}, got {curve!r}")
    if curve and CURVE_BETTER[curve] != BETTER[objective]:
        raise ConfigError(f"search {where}: prune.curve {curve} gets better {CURVE_BETTER[curve]}, the objective "
                          f"{objective} {BETTER[objective]}: the median rule compares the curve in the study's "
                          "direction")
    after = _number(prune.get("after", 0.3), f"search {where}: prune.after") if prune else 0.0
    if not 0 <= after < 1:
        raise ConfigError(f"search {where}: prune.after must be in [0, 1), got {after}")
    counts = {}
    for key, default in (("trials", 20), ("seeds", 1), ("sampler_seed", 0)):
        value = data.get(key, default)
        if not isinstance(value, int) or isinstance(value, bool) or value < (0 if key == "sampler_seed" else 1):
            raise ConfigError(f"search {where}: {key} must be a whole number >= "
                              f"{0 if key == 'sampler_seed' else 1}, got {value!r}")
        counts[key] = value
    budget = str(data.get("budget", "400K"))
    try:
        parse_budget(budget)
    except ConfigError as exc:
        raise ConfigError(f"search {where}: budget: {exc}") from None
    search = Search(name=Path(path).stem, title=str(data["title"]), budget=budget, shared=shared, space=space,
                    objective=objective, require=require, prune_curve=curve, prune_after=after,
                    description=" ".join(str(data.get("description", "")).split()), source=where, **counts)
    for dimension in space:  # each end of each range (and each choice) must make a valid config
        for value in dimension.corners():
            try:
                resolve(search.experiment(0, {dimension.key: value}), "trial", 0, budget, "runs")
            except ConfigError as exc:
                raise ConfigError(f"search {where}: space.{dimension.key} = {value!r}: {exc}") from None
    return search


def choose_dir(search: Search, settings: runner.Settings, root: Path, fresh: bool, console: Console) -> Path:
    """The newest folder of this search when its declaration and settings match (resume), else a new one."""
    fingerprint = {"search": search.declaration(), "settings": asdict(settings)}
    folder = root / search.name
    previous = sorted(folder.glob("*/search.json")) if folder.is_dir() else []
    if previous and not fresh:
        if json.loads(previous[-1].read_text()).get("fingerprint") == json.loads(json.dumps(fingerprint)):
            return previous[-1].parent
        console.print(f"[yellow]{previous[-1].parent}: other settings or declaration; starting a new search[/yellow]")
    out = folder / datetime.now().strftime("%Y%m%d-%H%M%S")
    out.mkdir(parents=True)
    out.chmod(0o700)
    write_json(out / "search.json", {"fingerprint": fingerprint, "title": search.title,
                                     "description": search.description, "source": search.source})
    return out


def open_study(search: Search, out: Path) -> optuna.Study:
    sampler = optuna.samplers.TPESampler(seed=search.sampler_seed)  # it reads the trials' constraints itself
    pruner = (optuna.pruners.MedianPruner(n_startup_trials=STARTUP_TRIALS,
                                          n_warmup_steps=int(round(search.prune_after * tune_report.REPORTS)))
              if search.prune_curve else optuna.pruners.NopPruner())
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna.create_study(study_name=search.name, storage=f"sqlite:///{out / 'study.db'}",
                               direction=search.direction, sampler=sampler, pruner=pruner, load_if_exists=True)


def requeue_interrupted(study: optuna.Study) -> list[int]:
    """Trials an interruption ended (or a killed process left running) are tried again with their settings and
    folder, so their runs go on from their checkpoints; each once."""
    retried = {t.user_attrs.get("retry_of") for t in study.trials}
    again = []
    for t in study.trials:
        if t.state == TrialState.RUNNING:  # its process is gone: this command is the study's only runner
            study.tell(t.number, state=TrialState.FAIL)
        elif not (t.state == TrialState.FAIL and t.user_attrs.get("interrupted")):
            continue
        if t.number not in retried:
            study.enqueue_trial(t.params, user_attrs={"retry_of": t.number, "folder": t.user_attrs.get("folder")})
            again.append(t.number)
    return again


def counted(study: optuna.Study) -> int:
    """Trials that used up one of the search's `trials`: finished, pruned, or failed on their own (not those an
    interruption ended, which are tried again)."""
    trials = study.get_trials(deepcopy=False)
    retried = {t.user_attrs.get("retry_of") for t in trials}
    return sum(t.state in (TrialState.COMPLETE, TrialState.PRUNED) or
               (t.state == TrialState.FAIL and not t.user_attrs.get("interrupted") and t.number not in retried)
               for t in trials)


def curve_points(job: runner.Job, curve: str) -> tuple[np.ndarray, np.ndarray]:
    """(budget fraction, the curve smoothed as the plots smooth it) at each row of a job's curves.csv so far."""
    try:
        with open(job.run_dir / "curves.csv") as f:
            rows = list(csv.DictReader(f))
    except OSError:
        rows = []
    number = lambda r, k: float(r.get(k) or "nan")
    budget = parse_budget(job.config.run.budget)
    done = np.array([budget.fraction(number(r, "seconds"), number(r, "samples")) for r in rows])
    return done, smooth(np.array([number(r, curve) for r in rows]))


def report_curve(trial: optuna.Trial, search: Search, jobs: list[runner.Job], reported: dict[int, float]) -> bool:
    """Report the seeds' mean pruning curve at each 1/REPORTS of the budget that all of them have passed since the
    last step in `reported` (step -> value), each step its own value from the rows, since the median rule compares
    trials step by step; whether the rule then prunes the trial."""
    points = [curve_points(j, search.prune_curve) for j in jobs]
    if any(len(done) == 0 for done, _ in points):
        return False
    reached = int(min(done[-1] for done, _ in points) * tune_report.REPORTS + 1e-9)
    new = range(max(reported, default=-1) + 1, reached + 1)
    for step in new:
        at = [values[np.searchsorted(done, step / tune_report.REPORTS + 1e-9, side="right") - 1]
              for done, values in points if done[0] <= step / tune_report.REPORTS + 1e-9]
        at = [v for v in at if np.isfinite(v)]
        if at:
            reported[step] = float(np.mean(at))
            trial.report(reported[step], step)
    return bool(new) and trial.should_prune()


def run_trial(trial: optuna.Trial, search: Search, jobs: list[runner.Job], settings: runner.Settings,
              parallel: int, console: Console, header: str) -> list[dict]:
    """Train and evaluate a trial's seeds (the experiment runner's supervision), stopping them when the median
    rule prunes the trial; the seeds' result.json contents."""
    reported: dict[int, float] = {}
    prune = (lambda: report_curve(trial, search, jobs, reported)) if search.prune_curve else None
    todo = [j for j in jobs if not j.result_path.is_file()]
    reason = runner.supervise(jobs, todo, settings, parallel, console, header=header, stop_when=prune)
    if reason == "interrupted":
        raise KeyboardInterrupt
    if reason == "stopped":
        at = max(reported)
        trial.set_user_attr("pruned_at", at / tune_report.REPORTS)
        raise optuna.TrialPruned(f"pruned at {100 * at / tune_report.REPORTS:.0f} % of the budget")
    failed = [j for j in jobs if not j.result_path.is_file()]
    if failed:
        raise TrialFailed("; ".join(f"{j.name}: {j.state}, see {j.job_dir / 'job.log'}" for j in failed))
    return [json.loads(j.result_path.read_text()) for j in jobs]


def objective(search: Search, settings: runner.Settings, out: Path, parallel: int, console: Console):
    def evaluate(trial: optuna.Trial) -> float:
        params = {d.key: d.suggest(trial) for d in search.space}
        folder = Path(trial.user_attrs.get("folder") or out / "trials" / f"{trial.number:03d}")
        trial.set_user_attr("folder", str(folder))
        jobs = runner.plan(search.experiment(trial.number, params), settings, folder)
        shown = "  ".join(f"{k}={tune_report.fmt(v)}" for k, v in params.items())
        header = f"trial {trial.number} ({counted(trial.study) + 1} of {search.trials}): {shown}"
        try:
            results = run_trial(trial, search, jobs, settings, parallel, console, header)
        except KeyboardInterrupt:
            trial.set_user_attr("interrupted", True)
            raise
        mean = lambda metric: float(np.mean([r["summary"][metric]["mean"] for r in results]))
        trial.set_user_attr("seeds", {str(r["seed"]): {m: r["summary"][m]["mean"] for m in
                                                       dict.fromkeys([search.objective, *search.require,
                                                                      "success", "crash_vehicle", "out_of_road"])}
                                      for r in results})
        trial.set_user_attr("samples", float(np.mean([r["training"]["samples"] for r in results])))
        for m, bound in search.require.items():  # > 0 violates
            trial.set_constraint(m, bound - mean(m) if BETTER[m] == "higher" else mean(m) - bound)
        value = mean(search.objective)
        console.print(f"  trial {trial.number}: {search.objective} {value:.3f}")
        return value

    return evaluate


def run_search(search: Search, settings: runner.Settings, root: Path, parallel: int = 1, fresh: bool = False,
               trials: int | None = None, console: Console | None = None) -> Path:
    """Run (or resume) the search until `trials` (default: the declaration's) have been counted."""
    console = console or Console()
    for name, value in (("--parallel", parallel), ("--trials", 1 if trials is None else trials)):
        if value < 1:
            raise ConfigError(f"{name} must be >= 1, got {value}")
    search = replace(search, trials=trials) if trials is not None else search
    settings = replace(settings, budget=search.budget, seeds=search.seeds)
    out = choose_dir(search, settings, root, fresh, console)
    study = open_study(search, out)
    again = requeue_interrupted(study)
    console.print(f"[bold]search {search.name}[/bold]: {search.title}\n  {search.objective} "
                  f"({search.direction}), {len(search.space)} settings, {search.seeds} seed(s) a trial, "
                  f"{search.budget} each -> {out}")
    if again:
        console.print(f"  trying again the interrupted trial(s) {', '.join(map(str, again))}")
    left = max(0, search.trials - counted(study))
    write = lambda study, _trial=None: tune_report.write_all(study, search, out)
    try:
        study.optimize(objective(search, settings, out, parallel, console), n_trials=left, catch=(TrialFailed,),
                       callbacks=[write])
    except KeyboardInterrupt:
        write(study)
        console.print(f"[yellow]interrupted: {counted(study)} of {search.trials} trials counted; the same "
                      "command resumes[/yellow]")
        raise
    write(study)
    console.print(tune_report.best_line(study, search))
    return out


def load(out: Path) -> tuple[optuna.Study, Search]:
    """A search folder's study and declaration, for `optima tune report`."""
    saved = json.loads((out / "search.json").read_text())
    declared = saved["fingerprint"]["search"]
    search = Search(**{**declared, "space": tuple(Dimension(**{**d, "choices": tuple(d["choices"])})
                                                  for d in declared["space"]),
                       "source": saved.get("source", ""), "description": saved.get("description", "")})
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna.load_study(study_name=search.name, storage=f"sqlite:///{out / 'study.db'}"), search
