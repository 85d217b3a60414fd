"""`optima experiment run`: every variant x seed of a declaration as a job process, resumable, with a live view.

Folder of one experiment run (experiments/<name>/<timestamp>/):
    experiment.json   the declaration and the settings; a rerun resumes here when they are the same
    jobs/<run>/       job.json (the resolved config), job.log, phase.json, result.json once finished
    runs/<run>/       the training run (`optima train`'s outputs: config.yaml, checkpoints, curves.csv, logs)
    mixes/<mix>-s<seed>.json   a declaration's mixes: the variants' policies of one seed in one scene (mixes.py)
    results.json      every finished run's evaluation, the paper's numbers: the report is rebuilt from it alone
    table.md, table.csv, metrics.png, curves-<variant>.png   (report.py); cross.md, mix.md where declared
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from optima.app.selection import EVAL_SEED
from optima.budget import parse_budget
from optima.config import ConfigError, OptimaConfig, RunConfig, dump_config
from optima.experiments import mixes, report
from optima.experiments.job import write_json
from optima.experiments.spec import Experiment, paper_table, resolve
from optima.process import Interrupts
from optima.rl.checkpoint import latest_checkpoint


@dataclass(frozen=True)
class Settings:
    """What an experiment run is asked for on the command line (all but `parallel` and `fresh` define it)."""

    budget: str
    """training budget of each variant x seed"""
    seeds: int = 3
    """how many seeds per variant, first_seed .. first_seed + seeds - 1 (run.seed: model initialization, actors,
    evaluation episodes)"""
    first_seed: int = 0
    """the first of them: a later session runs seeds 1-2 of an experiment whose seed 0 it has, and `optima
    experiment report --with` merges the two folders"""
    user_set: tuple[str, ...] = ()
    """--set overrides for every variant (keys the variants set are refused)"""
    base: tuple[str, ...] = ()
    """--config files under everything (default: the embedded local config)"""
    eval_episodes: int = RunConfig.eval_episodes
    """episodes of the final evaluation of each run's best checkpoint"""
    selection_episodes: int = RunConfig.select_episodes
    """episodes, on seeds of their own, each candidate checkpoint drives to pick the best"""
    candidates: int = RunConfig.select_checkpoints
    """checkpoints (evenly spaced over the run's last run.select_window, the last always among them) that
    compete for best"""

    def __post_init__(self) -> None:
        parse_budget(self.budget)
        for name in ("seeds", "eval_episodes", "selection_episodes", "candidates"):
            if getattr(self, name) < 1:
                raise ConfigError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if not 0 <= self.first_seed <= 1_000_000:
            raise ConfigError(f"--first-seed must be in [0, 1000000], got {self.first_seed}")

    @property
    def seed_list(self) -> range:
        return range(self.first_seed, self.first_seed + self.seeds)


@dataclass
class Job:
    variant: str
    seed: int
    name: str
    job_dir: Path
    run_dir: Path
    config: OptimaConfig
    evaluate_on: dict | None = None
    """setting name -> scenario overrides its chosen policy is evaluated on again"""
    process: subprocess.Popen | None = None
    state: str = "queued"
    evaluation: dict | None = None
    """its result's summary, read once when it is done (the display shows it on every tick)"""

    @property
    def result_path(self) -> Path:
        return self.job_dir / "result.json"


def fingerprint(experiment: Experiment, settings: Settings) -> dict:
    """What must match for a rerun to resume: the declaration and the settings but which seeds (more seeds
    extend a run), as the JSON experiment.json keeps."""
    defining = {k: v for k, v in asdict(settings).items() if k not in ("seeds", "first_seed")}
    return json.loads(json.dumps({"experiment": experiment.declaration(), "settings": defining}))


def choose_dir(experiment: Experiment, settings: Settings, root: Path, fresh: bool, console: Console) -> Path:
    """The newest run of this experiment when its declaration and settings match (resume), else a new one."""
    folder = root / experiment.name
    previous = sorted(p for p in folder.glob("*/experiment.json")) if folder.is_dir() else []
    if previous and not fresh:
        saved = json.loads(previous[-1].read_text())
        if saved.get("fingerprint") == fingerprint(experiment, settings):
            return previous[-1].parent
        console.print(f"[yellow]{previous[-1].parent}: other settings or declaration; starting a new run "
                      "(its results stay where they are)[/yellow]")
    out = folder / datetime.now().strftime("%Y%m%d-%H%M%S")
    while out.exists():
        out = out.with_name(out.name + "x")
    return out


def plan(experiment: Experiment, settings: Settings, out: Path) -> list[Job]:
    """Seed-major order, so that an interrupted run already has every column; configs resolved up front, so
    that a bad override stops the run before anything trains."""
    jobs = []
    for seed in settings.seed_list:
        for variant in experiment.variants:
            config = resolve(experiment, variant, seed, settings.budget, str(out / "runs"),
                             base=list(settings.base) or None, user_set=settings.user_set)
            name = config.run.name
            jobs.append(Job(variant, seed, name, out / "jobs" / name, out / "runs" / name, config,
                            evaluate_on=experiment.evaluate_on))
    return jobs


def start(job: Job, settings: Settings) -> None:
    """The next attempt: one an earlier attempt left a checkpoint for goes on from it (the experiment's
    fingerprint matched, so the config is the same); otherwise what it left is removed first."""
    if latest_checkpoint(job.run_dir / "checkpoints") is None:
        shutil.rmtree(job.run_dir, ignore_errors=True)
        shutil.rmtree(job.job_dir, ignore_errors=True)
    job.job_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("phase.json", "result.json"):  # the earlier attempt's: this one writes its own
        (job.job_dir / stale).unlink(missing_ok=True)
    write_json(job.job_dir / "job.json", {
        "variant": job.variant, "config": dump_config(job.config), "eval_episodes": settings.eval_episodes,
        "selection_episodes": settings.selection_episodes, "candidates": settings.candidates,
        "evaluate_on": job.evaluate_on or {}})
    with open(job.job_dir / "job.log", "a") as log:
        # its own session: Ctrl-C reaches the runner alone, which passes it on once, to each job
        job.process = subprocess.Popen([sys.executable, "-m", "optima.experiments.job", str(job.job_dir)],
                                       stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                                       env={**os.environ, "PYTHONUNBUFFERED": "1"})
    job.state = "training"


def run_experiment(experiment: Experiment, settings: Settings, root: Path, parallel: int = 1, fresh: bool = False,
                   console: Console | None = None) -> Path:
    console = console or Console()
    if parallel < 1:
        raise ConfigError(f"--parallel must be >= 1, got {parallel}")
    out = choose_dir(experiment, settings, root, fresh, console)
    jobs = plan(experiment, settings, out)
    out.mkdir(parents=True, exist_ok=True)
    out.chmod(0o700)  # its runs' checkpoints and logs are the owner's
    write_json(out / "experiment.json", {"fingerprint": fingerprint(experiment, settings),
                                         "description": experiment.description, "source": experiment.source})
    for job in jobs:
        if job.result_path.is_file():
            job.state = "done before"
    todo = [j for j in jobs if j.state == "queued"]
    console.print(f"[bold]experiment {experiment.name}[/bold]: {experiment.title}")
    seeds = settings.seed_list
    console.print(f"  {len(experiment.variants)} variants x seeds {seeds[0]}-{seeds[-1]}, {settings.budget} each, "
                  f"{parallel} at a time -> {out}")
    if len(todo) < len(jobs):
        console.print(f"  resuming: {len(jobs) - len(todo)} of {len(jobs)} runs finished before, not repeated")
    unfinished = [j.name for j in todo if latest_checkpoint(j.run_dir / "checkpoints") is not None]
    if unfinished:
        console.print(f"  going on from their checkpoints: {', '.join(unfinished)}")
    interrupted = supervise(jobs, todo, settings, parallel, console)
    if experiment.mixes and not interrupted:
        mixes.evaluate_mixes(experiment, jobs, out, settings.eval_episodes, EVAL_SEED, console)
    results = collect(experiment, settings, jobs, out)
    report.write_all(results, out, console)
    failed = [j for j in jobs if j.state.startswith("failed")]
    if interrupted:
        console.print(f"[yellow]interrupted: {sum(j.result_path.is_file() for j in jobs)} of {len(jobs)} runs "
                      "finished; the same command resumes[/yellow]")
        raise KeyboardInterrupt
    if failed:
        raise RuntimeError(f"{len(failed)} runs failed: " + ", ".join(f"{j.job_dir / 'job.log'}" for j in failed))
    return out


def supervise(jobs: list[Job], todo: list[Job], settings: Settings, parallel: int, console: Console,
              header: str = "", stop_when=None) -> str:
    """Run the queue `parallel` at a time. "" when every job ended; "interrupted" (Ctrl-C, SIGTERM) or "stopped"
    (`stop_when()`, asked on each tick once every job has started, said True) after stopping the running jobs."""
    changed = threading.Event()
    queue = list(todo)
    budget = parse_budget(settings.budget)
    shown = lambda: Group(Text(header), view(jobs, budget)) if header else view(jobs, budget)
    reason = ""
    try:
        with Interrupts(changed) as interrupts, Live(shown(), console=console, refresh_per_second=2) as live:
            try:
                while queue or any(_alive(j) for j in jobs):
                    while queue and sum(_alive(j) for j in jobs) < parallel:
                        job = queue.pop(0)
                        start(job, settings)
                        threading.Thread(target=lambda p=job.process: (p.wait(), changed.set()), daemon=True).start()
                    changed.wait(1.0)  # a job ended, a signal, or the display's tick
                    changed.clear()
                    interrupts.check()
                    for job in jobs:
                        update(job)
                    live.update(shown())
                    if stop_when is not None and not queue and stop_when():
                        reason = "stopped"
                        break
            except KeyboardInterrupt:  # more signals meanwhile are only noted: the jobs' shutdown is not cut short
                reason = "interrupted"
            if reason:
                for job in filter(_alive, jobs):
                    job.process.send_signal(signal.SIGINT)
                live.update(Group(shown(), Text(f"{reason}: stopping the running jobs")))
                for job in jobs:
                    if job.process:
                        job.process.wait()
                        update(job)
                live.update(shown())
    finally:
        if not console.is_terminal:
            console.line()
    return reason


def _alive(job: Job) -> bool:
    return job.process is not None and job.process.poll() is None


def update(job: Job) -> None:
    if job.process is None or job.state in ("done", "done before") or job.state.startswith("failed"):
        return
    code = job.process.poll()
    if code is not None:
        job.state = "done" if code == 0 and job.result_path.is_file() else (
            "interrupted" if code == 130 else f"failed ({code})")
        return
    try:
        job.state = json.loads((job.job_dir / "phase.json").read_text())["phase"]
    except (OSError, ValueError, KeyError):
        pass


def progress(job: Job) -> dict[str, float]:
    """The last row of the run's curves.csv (training time, success and crashes so far); {} before the first."""
    try:
        with open(job.run_dir / "curves.csv") as f:
            rows = list(csv.DictReader(f))
    except OSError:
        return {}
    return {k: float(v) for k, v in rows[-1].items() if v not in ("", None)} if rows else {}


def view(jobs: list[Job], budget) -> Table:
    """One row per variant x seed: state, training time left, its training episodes' success and crashes, then
    the evaluation of its best checkpoint once finished; fits 80 columns."""
    table = Table(box=None, padding=(0, 1), header_style="bold")
    for column, justify in (("variant", "left"), ("seed", "right"), ("state", "left"), ("train ok", "right"),
                            ("crash/ep", "right"), ("eval ok", "right"), ("crash/ep", "right")):
        table.add_column(column, justify=justify, no_wrap=True)
    for job in jobs:
        state = job.state
        train_ok = train_crash = eval_ok = eval_crash = ""
        if job.state == "training" and job.process is not None:
            p = progress(job)
            if budget.in_samples:
                state = f"training {100 * budget.fraction(0.0, p.get('samples', 0.0)):.0f}%"
            else:
                left = max(budget.seconds - p.get("seconds", 0.0), 0.0)
                state = f"training {int(left // 60)}:{int(left % 60):02d} left"
            train_ok = _percent(p.get("success_rate"))
            train_crash = _number(p.get("crash_vehicle"))
        if job.state in ("done", "done before"):
            if job.evaluation is None:
                job.evaluation = json.loads(job.result_path.read_text())["summary"]
            summary = job.evaluation
            eval_ok = f"{summary['success']['mean']:.1f}"
            eval_crash = _number(summary["crash_vehicle"]["mean"])
        table.add_row(job.variant[:24], str(job.seed), state, train_ok, train_crash, eval_ok, eval_crash)
    return table


def _percent(value) -> str:
    return "" if value is None or value != value else f"{100 * value:.0f}%"


def _number(value) -> str:
    return "" if value is None or value != value else f"{value:,.1f}"


SCENARIO_KEYS = ("num_vehicles", "crash_mode", "corner_radius", "horizon")
"""What the table's headline says of the scenario, since the paper's figures depend on it."""


def scenario_of(jobs: list[Job]) -> dict[str, list]:
    """Each SCENARIO_KEYS value the runs used (one value unless a variant changes it)."""
    return {key: sorted({getattr(j.config.scenario, key) for j in jobs}) for key in SCENARIO_KEYS}


def finished_results(experiment: Experiment, out: Path) -> list[dict]:
    """Every finished run of this folder, seed-major in the declaration's variant order as `plan` orders them:
    this command's and those an earlier command with other seeds finished here (the folder's fingerprint says
    they share the declaration and the settings, so `--first-seed 1 --seeds 2` after `--seeds 1` reports seeds
    0-2); read from the folder as mixes.collect reads its mixes."""
    order = list(experiment.variants)
    runs = [json.loads(p.read_text()) for p in (out / "jobs").glob("*/result.json")]
    return sorted((r for r in runs if r.get("variant") in order), key=lambda r: (r["seed"], order.index(r["variant"])))


def collect(experiment: Experiment, settings: Settings, jobs: list[Job], out: Path) -> dict:
    """results.json: every finished run's result in this folder, the declaration, the settings and the paper's
    numbers."""
    results = {
        "experiment": {**experiment.declaration(), "description": experiment.description,
                       "source": experiment.source},
        "settings": asdict(settings),
        "paper": {"table": experiment.paper, "columns": paper_table(experiment.paper)},
        "scenario": scenario_of(jobs),
        "runs": finished_results(experiment, out),
        "unfinished": [{"variant": j.variant, "seed": j.seed, "state": j.state}
                       for j in jobs if not j.result_path.is_file()],
        **({"mixes": mixes.collect(out)} if experiment.mixes else {}),
    }
    write_json(out / "results.json", results)
    return results
