"""One variant x seed of an experiment, in its own process: train, pick the best checkpoint, evaluate it.

`python -m optima.experiments.job JOB_DIR` reads JOB_DIR/job.json (written by the runner: the resolved config
and the episode counts), trains through `optima train`'s own code (the same local services, the run folder
run.runs_dir/run.name; a folder with a checkpoint, left by an interrupted attempt, is resumed like `optima train
--resume`: its budget and schedules go on from the checkpoint) and writes JOB_DIR/result.json last,
atomically: a run is finished exactly when that file exists. Its phase goes to JOB_DIR/phase.json for the
runner's display, what it prints to JOB_DIR/job.log.

"Best": as `optima train` chooses (optima/app/selection.py), by the job's own counts: at most `candidates`
checkpoints, evenly spaced over the last run.select_window of the run's (the last always among them), each drive
`selection_episodes` episodes from seeds of their own (run.seed + SELECTION_SEED); the best within the
constraint's limit, then by arrivals, then by fewer crash_vehicle, then the later one. The winner alone is then
evaluated on `eval_episodes` episodes from run.seed + EVAL_SEED, the seeds `optima train` evaluates on, which
no selection episode shares.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from rich.console import Console

from optima.app.evaluate import evaluate, summarize
from optima.app.selection import EVAL_SEED, candidates, choose, spread
from optima.config import load_config
from optima.experiments.report import CURVE_KEYS, DIAGNOSTIC_PANELS
from optima.experiments.spec import evaluation_scenario
from optima.files import write_atomic
from optima.rl.checkpoint import latest_checkpoint

CURVE_POINTS = 200


def write_json(path: Path, data: dict) -> None:
    write_atomic(path, json.dumps(data, indent=2))


def curve(csv_path: Path) -> dict[str, list[float]]:
    """The run's learning curve (curves.csv) in the columns the report reads (the diagnostics where the run
    recorded them), at most CURVE_POINTS rows."""
    import csv

    rows = []
    if csv_path.is_file():
        with open(csv_path) as f:
            rows = spread(list(csv.DictReader(f)), CURVE_POINTS)
    value = lambda text: round(float(text), 6) if text not in ("", None) else float("nan")
    keys = CURVE_KEYS + tuple(k for k, _ in DIAGNOSTIC_PANELS if rows and k in rows[0])
    return {c: [value(row.get(c)) for row in rows] for c in keys}


def run_job(job_dir: Path, console: Console) -> int:
    from optima.app.launcher import ServiceFailed
    from optima.app.train import train

    job = json.loads((job_dir / "job.json").read_text())
    config = load_config(text=job["config"])
    phase = lambda text: write_json(job_dir / "phase.json", {"phase": text})
    phase("training")
    resume = latest_checkpoint(Path(config.run.runs_dir) / config.run.name / "checkpoints") is not None
    try:
        run_dir = train(config, resume=resume, console=console)
    except ServiceFailed as exc:
        console.print(f"training failed: {exc}")
        return 1
    trained = json.loads((run_dir / "run.json").read_text())
    if trained["interrupted"]:
        return 130
    picks = candidates(run_dir / "checkpoints", job["candidates"], config.run.select_window)
    if not picks:
        console.print("no checkpoint was written; see logs/learner-0.log")
        return 1
    best, (scene, groups), selection = choose(config, picks, job["selection_episodes"],
                                              on_each=lambda i: phase(f"selecting {i + 1}/{len(picks)}"))
    model = scene[0] if groups else scene
    phase("evaluating")
    episodes = evaluate(scene, config.scenario, job["eval_episodes"], num_envs=config.run.eval_envs,
                        seed=config.run.seed + EVAL_SEED, progress=False, groups=groups)
    evaluations = {}
    for name, overrides in job.get("evaluate_on", {}).items():  # the same policy on other scenes, same seeds
        phase(f"evaluating on {name}")
        scenario = evaluation_scenario(config, overrides, f"evaluate_on {name!r}")
        evaluations[name] = summarize(evaluate(model, scenario, job["eval_episodes"],
                                               num_envs=config.run.eval_envs, seed=config.run.seed + EVAL_SEED,
                                               progress=False))
    write_json(job_dir / "result.json", {
        "variant": job["variant"], "seed": config.run.seed, "run": run_dir.name, "checkpoint": picks[best].name,
        "version": selection[best]["version"], "selection": selection, "summary": summarize(episodes),
        "training": {k: trained[k] for k in ("seconds", "samples", "updates", "restarts")},
        "curve": curve(run_dir / "curves.csv"), **({"evaluations": evaluations} if evaluations else {})})
    phase("done")
    return 0


def main(argv: list[str] | None = None) -> int:
    job_dir = Path((argv or sys.argv[1:])[0])
    with open(job_dir / "job.log", "a") as log:
        console = Console(file=log, width=100, force_terminal=False)
        try:
            return run_job(job_dir, console)
        except KeyboardInterrupt:
            return 130


if __name__ == "__main__":
    sys.exit(main())
