"""`optima tune`: declarations refused with the key named, the median rule on the training curve, and a tiny
search through the real services, interrupted and resumed (the interrupted trial again with its settings, from
its checkpoint), whose report is rebuilt from the study alone."""

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import optuna
import pytest

from optima.config import ConfigError
from optima.experiments import runner, tune, tune_report

TINY = ["--set", "scenario.num_vehicles=4", "--set", "scenario.horizon=40", "--set", "actor.num_envs=1",
        "--set", "actor.segment_horizon=16", "--set", "buffer.batch_sequences=8", "--set", "ppo.epochs=1",
        "--set", "algo.hidden=[32, 32]", "--set", "metrics.port=0", "--set", "run.eval_envs=2"]
SMALL = ["--eval-episodes", "2", "--selection-episodes", "2", "--candidates", "2"]
GOOD = {"title": "t", "budget": "3s", "space": {"ppo.lr": {"low": 1.0e-4, "high": 1.0e-3, "log": True}},
        "objective": "crash_vehicle"}


def declare(tmp_path, **changes) -> Path:
    data = {**GOOD, **changes}
    path = tmp_path / "search.yaml"
    path.write_text(json.dumps({k: v for k, v in data.items() if v is not None}))  # JSON is YAML
    return path


@pytest.mark.parametrize("changes, message", [
    ({"spaces": {}}, "unknown key 'spaces'"),
    ({"objective": "speed"}, "objective 'speed' is not an evaluation metric"),
    ({"space": {"ppo.lr": {"low": 1e-3, "high": 1e-4}}}, "space.ppo.lr: low must be below high"),
    ({"space": {"ppo.lr": {"low": 0, "high": 1e-3, "log": True}}}, "a log range needs low > 0"),
    ({"space": {"ppo.lr": {"low": 1e-4, "high": 5.0}}}, "space.ppo.lr = 5.0"),
    ({"space": {"ppo.nope": {"choices": [1, 2]}}}, "space.ppo.nope = 1"),
    ({"space": {"ppo.lr": {"choices": [1e-4]}}}, "choices must be a list of two or more"),
    ({"space": {"run.seed": {"low": 0, "high": 9}}}, "run.seed is set by the experiment runner"),
    ({"space": {"lr": {"low": 0, "high": 9}}}, "'lr' is not a section.key override"),
    ({"set": {"ppo.lr": 1e-4}}, "ppo.lr is both in set and in space"),
    ({"prune": {"curve": "success_rate"}}, "prune.curve success_rate gets better higher"),
    ({"prune": {"curve": "crash_vehicle", "after": 1.0}}, "prune.after must be in [0, 1)"),
    ({"require": {"sucess": 7}}, "require must map evaluation metrics"),
    ({"trials": 0}, "trials must be a whole number >= 1"),
    ({"budget": "soon"}, "budget:"),
    ({"objective": None}, "'objective' is missing"),
])
def test_a_declaration_is_refused_naming_what_is_wrong(tmp_path, changes, message):
    with pytest.raises(ConfigError, match=None) as caught:
        tune.parse(declare(tmp_path, **changes))
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_declaration_reads_ranges_choices_and_integers(tmp_path):
    search = tune.parse(declare(tmp_path, space={"ppo.lr": {"low": "1e-4", "high": 1.0e-3, "log": True},
                                                 "ppo.epochs": {"low": 2, "high": 8},
                                                 "ppo.anneal_lr": {"choices": [True, False]}},
                                require={"success": 3}, prune={"curve": "crash_vehicle"}))
    lr, epochs, anneal = search.space
    assert (lr.low, lr.log, lr.integer) == (1e-4, True, False) and epochs.integer and anneal.choices == (True, False)
    assert search.direction == "minimize" and search.require == {"success": 3.0} and search.prune_after == 0.3


@pytest.mark.parametrize("option, value", [("parallel", 0), ("trials", 0)])
def test_a_search_refuses_a_count_below_one_before_anything_runs(tmp_path, option, value):
    settings = runner.Settings(budget="3s")
    with pytest.raises(ConfigError, match=f"--{option} must be >= 1, got {value}"):
        tune.run_search(tune.parse(declare(tmp_path)), settings, tmp_path / "out", **{option: value})
    assert not (tmp_path / "out").exists()


def fake_job(tmp_path: Path, name: str, rows: list[tuple[float, float]]):
    """A job whose run has written these (samples, crash_vehicle) rows of curves.csv so far, of a 100-sample
    budget."""
    run_dir = tmp_path / name
    run_dir.mkdir(exist_ok=True)
    with open(run_dir / "curves.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["seconds", "samples", "crash_vehicle"])
        writer.writerows([(1.0, samples, crash) for samples, crash in rows])
    return SimpleNamespace(run_dir=run_dir, config=SimpleNamespace(run=SimpleNamespace(budget="0.1K")))


def test_the_median_rule_prunes_a_trial_whose_curve_falls_behind(tmp_path):
    search = tune.parse(declare(tmp_path, prune={"curve": "crash_vehicle", "after": 0.2}))
    study = optuna.create_study(direction="minimize", pruner=optuna.pruners.MedianPruner(
        n_startup_trials=tune.STARTUP_TRIALS, n_warmup_steps=4))
    for number, crash in enumerate((10.0, 12.0, 11.0)):  # three trials whose training crashes stayed near 11
        trial, reported = study.ask(), {}
        for end in range(0, 101, 10):  # as their curves grew, a row every 10 % of the budget
            job = fake_job(tmp_path, f"done{number}", [(s, crash) for s in range(0, end + 1, 10)])
            assert not tune.report_curve(trial, search, [job], reported)
        assert sorted(reported) == list(range(21))  # every step, those between two rows too
        study.tell(trial, crash)
    worse, reported = study.ask(), {}
    early = fake_job(tmp_path, "worse", [(10, 50.0), (15, 50.0)])  # 15 % of the budget: still warming up
    assert not tune.report_curve(worse, search, [early], reported) and sorted(reported) == [2, 3]
    late = fake_job(tmp_path, "worse", [(s, 50.0) for s in range(10, 41, 5)])  # 40 %: behind every other trial
    assert tune.report_curve(worse, search, [late], reported) and max(reported) == 8
    assert not tune.report_curve(worse, search, [late], reported)  # nothing new to report, nothing decided
    better, reported = study.ask(), {}
    good = fake_job(tmp_path, "better", [(s, 5.0) for s in range(0, 41, 5)])
    assert not tune.report_curve(better, search, [good], reported) and max(reported) == 8


def search_running(folder: Path) -> bool:
    """A trial's run has a checkpoint and a row of its curve."""
    runs = list(folder.glob("*/trials/000/runs/trial-s0"))
    return bool(runs) and (runs[0] / "checkpoints" / "latest").is_file() and (runs[0] / "curves.csv").is_file() \
        and len((runs[0] / "curves.csv").read_text().splitlines()) > 1


def test_a_tiny_search_interrupted_then_resumed_and_reported(tmp_path):
    declaration = declare(tmp_path, budget="4s", trials=2, require={"success": 0},
                          space={"ppo.lr": {"low": 1.0e-4, "high": 1.0e-3, "log": True},
                                 "ppo.anneal_lr": {"choices": [True, False]}})
    args = [sys.executable, "-m", "optima.cli", "tune", "run", str(declaration), "--dir", str(tmp_path / "out"),
            *SMALL, *TINY]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 240
    while not search_running(tmp_path / "out" / "search") and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    output, _ = proc.communicate(timeout=240)
    assert proc.returncode == 130, output[-3000:]
    assert "interrupted: 0 of 2 trials counted" in output
    again = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "trying again the interrupted trial(s) 0" in again.stdout
    out = next((tmp_path / "out" / "search").iterdir())
    study, search = tune.load(out)
    states = {t.number: t.state for t in study.trials}
    assert list(states.values()).count(optuna.trial.TrialState.COMPLETE) == 2
    retry = next(t for t in study.trials if t.user_attrs.get("retry_of") == 0)
    assert retry.params == study.trials[0].params and retry.user_attrs["folder"].endswith("trials/000")
    # the retried trial's run went on from the checkpoint the interrupted one left
    assert "resumed from" in (out / "trials" / "000" / "runs" / "trial-s0" / "logs" / "learner-0.log").read_text()
    table = (out / "tune.md").read_text()
    assert "| 0 | interrupted |" in table and "Best feasible: trial" in table
    best = json.loads((out / "best.json").read_text())
    assert best["set"] == tune_report.as_sets(study.best_trial.params)
    for name in ("tune.md", "trials.csv", "history.png"):
        (out / name).unlink()
    report = subprocess.run([sys.executable, "-m", "optima.cli", "tune", "report", str(out)], capture_output=True,
                            text=True, timeout=120)
    assert report.returncode == 0, report.stderr[-3000:]
    assert (out / "tune.md").read_text() == table and (out / "history.png").is_file()
