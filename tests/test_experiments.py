"""`optima experiment`: every declared experiment at a tiny budget through the real services, resume, the
report from results.json alone, the bolding by declared direction, declarations that are refused."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time

import pytest
from rich.console import Console

from optima.config import ConfigError
from optima.experiments import report, spec
from optima.experiments.runner import Settings, choose_dir, collect, fingerprint, plan
from optima.sim.metrics import BETTER, TABLE_METRICS

TINY = ["--set", "scenario.num_vehicles=4", "--set", "scenario.horizon=40", "--set", "actor.num_envs=1",
        "--set", "actor.segment_horizon=16", "--set", "buffer.batch_sequences=8", "--set", "ppo.epochs=1",
        "--set", "algo.hidden=[32, 32]", "--set", "metrics.port=0", "--set", "run.eval_envs=2"]
SMALL = ["--budget", "3s", "--seeds", "1", "--eval-episodes", "2", "--selection-episodes", "2", "--candidates", "2"]
CATALOG = sorted(spec.available(spec.builtin_dir()))
RUN_IN_TEST = CATALOG if os.environ.get("OPTIMA_TEST_EXPERIMENTS") == "all" else ["algorithms", "coordination"]
"""Catalog experiments the tiny run covers: `make test` two of them (every algorithm, both policy kinds), `make
test-experiments` (in .ci/run) every one; each start of five processes costs seconds on 2 cores."""


def experiment(cli, *args, timeout=600):
    """`optima experiment ...` as a process forked by `cli` (the `forked_cli` fixture)."""
    return cli(["experiment", *args], timeout=timeout)


def run_folder(root, name):
    folders = sorted((root / name).glob("*/results.json"))
    assert folders, f"no run of {name} under {root}"
    return folders[-1].parent


@pytest.fixture(scope="module")
def catalog_runs(tmp_path_factory, forked_cli):
    """Catalog experiments once, tiny (4 vehicles, 3 s of training per variant), two runs at a time."""
    root = tmp_path_factory.mktemp("experiments")
    procs = {name: experiment(forked_cli, "run", name, *SMALL, "--parallel", "2", "--dir", str(root), *TINY)
             for name in RUN_IN_TEST}
    return root, procs


def test_catalog_declares_the_papers_comparisons():
    assert {"algorithms", "rules", "coordination", "svo"} <= set(CATALOG)
    rules = spec.find("rules", spec.builtin_dir())
    assert rules.paper == "III" and list(rules.variants) == list(spec.paper_table("III"))
    svo = spec.find("svo", spec.builtin_dir())
    angles = [spec.resolve(svo, v, 0, "1m", "runs").scenario.svo_phi for v in svo.variants]
    assert angles == pytest.approx([0, math.pi / 12, math.pi / 6, math.pi / 4, math.pi / 3])


@pytest.mark.parametrize("name", RUN_IN_TEST)
def test_tiny_run_writes_every_output(catalog_runs, name):
    root, procs = catalog_runs
    proc = procs[name]
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = run_folder(root, name)
    declared = spec.find(name, spec.builtin_dir())
    for file in ("table.md", "table.csv", "results.json", "metrics.png", "experiment.json"):
        assert (out / file).is_file(), file
    for variant in declared.variants:
        assert (out / f"curves-{spec.slug(variant)}.png").is_file(), variant
    results = json.loads((out / "results.json").read_text())
    assert sorted(r["variant"] for r in results["runs"]) == sorted(declared.variants)
    for run in results["runs"]:
        assert run["selection"] and run["checkpoint"] in {s["checkpoint"] for s in run["selection"]}
        assert run["summary"]["episode_steps"]["episodes"] == 2
        config = (out / "runs" / run["run"] / "config.yaml").read_text()  # trained by optima train's services
        assert "evaluate: false" in config and (out / "runs" / run["run"] / "logs" / "learner-0.log").is_file()
        lengths = {len(values) for values in run["curve"].values()}  # the diagnostics beside the curves
        assert {"episode_cost", "approx_kl", "log_std"} <= set(run["curve"]) and len(lengths) == 1
    table = (out / "table.md").read_text()
    header = next(line for line in table.splitlines() if line.startswith("| metric"))
    for variant in declared.variants:
        assert f"| {variant} |" in header
        if declared.paper:
            assert f"| {variant} (paper) |" in header
    for metric in TABLE_METRICS:
        assert re.search(rf"^\| {metric} \|", table, re.M), metric
    assert len((out / "table.csv").read_text().splitlines()) == 1 + len(TABLE_METRICS)
    if declared.mixes:  # the variants' policies of each seed in one scene, tabled beside each alone
        assert sorted((m["mix"], m["seed"]) for m in results["mixes"]) == [(m, 0) for m in sorted(declared.mixes)]
        mix = (out / "mix.md").read_text()
        for name, shares in declared.mixes.items():
            for variant in shares:
                assert re.search(rf"^\| alone \| {variant} \| 4 \| 1 \|", mix, re.M), variant
                assert re.search(rf"^\| {name} \| {variant} \| 2 \| 1 \|", mix, re.M), (name, variant)
        assert "| half_and_half | baseline – safe | 1 |" in mix
    if declared.evaluate_on:  # each run's policy again on every declared scene, tabled in cross.md
        for run in results["runs"]:
            assert sorted(run["evaluations"]) == sorted(declared.evaluate_on)
        cross = (out / "cross.md").read_text()
        for variant in declared.variants:
            for setting in declared.evaluate_on:
                assert f"| {variant} | {setting} | 1 |" in cross, (variant, setting)


def test_rerun_resumes_and_report_rebuilds(catalog_runs, forked_cli):
    root, _ = catalog_runs
    out = run_folder(root, "coordination")
    results = json.loads((out / "results.json").read_text())
    kept, redo = (out / "jobs" / results["runs"][0]["run"]), (out / "jobs" / results["runs"][1]["run"])
    kept_mtime = (kept / "result.json").stat().st_mtime_ns
    (redo / "result.json").unlink()  # as if that run had been interrupted
    proc = experiment(forked_cli, "run", "coordination", *SMALL, "--dir", str(root), *TINY)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "1 of 2 runs finished before" in proc.stdout and str(out) in proc.stdout.replace("\n", "")
    assert (kept / "result.json").stat().st_mtime_ns == kept_mtime and (redo / "result.json").is_file()
    table = (out / "table.md").read_text()
    for name in ("table.md", "table.csv", "metrics.png", "curves-CTDE.png"):
        (out / name).unlink()
    proc = experiment(forked_cli, "report", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (out / "table.md").read_text() == table and (out / "metrics.png").is_file()
    assert (out / "curves-CTDE.png").is_file()


def training(root, name, run) -> bool:
    """The run is training: its learner has written a checkpoint, its launcher a row of its curve."""
    runs = list(root.glob(f"{name}/*/runs/{run}"))
    return bool(runs) and (runs[0] / "checkpoints" / "latest").is_file() and (runs[0] / "curves.csv").is_file() \
        and len((runs[0] / "curves.csv").read_text().splitlines()) > 1


def test_user_declared_experiment_interrupted_then_resumed(tmp_path, forked_cli):
    """A few lines of YAML make an experiment; Ctrl-C keeps the finished runs and the rerun does the rest, the
    unfinished one from its checkpoint."""
    (tmp_path / "lr.yaml").write_text("title: two learning rates\nset: {algo.name: ppo}\n"
                                      "variants:\n  slow: {ppo.lr: 1.0e-4}\n  fast: {ppo.lr: 1.0e-3}\n")
    listed = experiment(forked_cli, "list", "--dir", str(tmp_path))
    assert listed.returncode == 0 and "lr" in listed.stdout and "two learning rates" in listed.stdout
    args = ["run", "lr", *SMALL, "--budget", "4s", "--dir", str(tmp_path), *TINY]
    proc = subprocess.Popen([sys.executable, "-m", "optima.cli", "experiment", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 240
    while not training(tmp_path, "lr", "fast-s0") and time.monotonic() < deadline:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    output, _ = proc.communicate(timeout=240)
    assert proc.returncode == 130, output[-3000:]
    assert "interrupted: 1 of 2 runs finished" in output
    out = run_folder(tmp_path, "lr")
    assert not (out / "jobs" / "fast-s0" / "result.json").exists()
    assert [r["variant"] for r in json.loads((out / "results.json").read_text())["runs"]] == ["slow"]
    first_rows = (out / "runs" / "fast-s0" / "curves.csv").read_text().splitlines()
    again = experiment(forked_cli, *args)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "1 of 2 runs finished before" in again.stdout
    # the unfinished run goes on from its checkpoint: its learner resumed, its curve kept what it had
    assert "going on from their checkpoints: fast-s0" in again.stdout
    assert "resumed from" in (out / "runs" / "fast-s0" / "logs" / "learner-0.log").read_text()
    assert (out / "runs" / "fast-s0" / "curves.csv").read_text().splitlines()[:len(first_rows)] == first_rows
    assert sorted(r["variant"] for r in json.loads((out / "results.json").read_text())["runs"]) == ["fast", "slow"]


def test_each_policy_is_evaluated_again_on_the_declared_scenes(tmp_path, forked_cli):
    """evaluate_on: the trained policy on scenes with human drivers too (the same episode seeds); the per-class
    metrics appear where humans drove, and a setting that changes what the policy observes is refused."""
    (tmp_path / "mix.yaml").write_text("title: humans\nset: {algo.name: ppo}\nvariants:\n  plain: {}\n"
                                       "evaluate_on:\n  none: {scenario.human_vehicles: 0}\n"
                                       "  half: {scenario.human_vehicles: 0.5}\n")
    done = experiment(forked_cli, "run", "mix", *SMALL, "--dir", str(tmp_path), *TINY)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    out = run_folder(tmp_path, "mix")
    (run,) = json.loads((out / "results.json").read_text())["runs"]
    assert set(run["evaluations"]) == {"none", "half"}
    assert "human_success_rate" in run["evaluations"]["half"] and "human_success" not in run["evaluations"]["none"]
    assert run["evaluations"]["none"]["success"] == run["summary"]["success"]  # the same scene, the same seeds
    cross = (out / "cross.md").read_text()
    assert "| plain | none | 1 |" in cross and "| plain | half | 1 |" in cross
    (tmp_path / "bad.yaml").write_text("title: b\nvariants: {a: {}}\nevaluate_on: {x: {scenario.observe_human: true}}\n")
    refused = experiment(forked_cli, "run", "bad", *SMALL, "--dir", str(tmp_path), *TINY)
    assert refused.returncode != 0 and "changes what the policy observes" in refused.stderr
    (tmp_path / "bad2.yaml").write_text("title: b\nvariants: {a: {}}\nevaluate_on: {x: {ppo.lr: 0.1}}\n")
    refused = experiment(forked_cli, "run", "bad2", *SMALL, "--dir", str(tmp_path), *TINY)
    assert refused.returncode != 0 and "only scenario.* keys" in refused.stderr


def hand_made(values: dict[str, dict[str, list[float]]]) -> dict:
    """results.json for variants -> metric -> per-seed means (other metrics 1.0)."""
    runs = []
    for variant, metrics in values.items():
        for seed in range(len(next(iter(metrics.values())))):
            summary = {m: {"mean": metrics.get(m, [1.0] * 9)[seed], "std": 0.0, "episodes": 100}
                       for m in TABLE_METRICS}
            runs.append({"variant": variant, "seed": seed, "summary": summary,
                         "curve": {"samples": [0, 1], "success_rate": [0, 1], "crash_vehicle": [3, 2]}})
    return {"experiment": {"name": "hand", "title": "hand-made", "variants": {v: {} for v in values}},
            "settings": {"budget": "1m", "candidates": 5, "selection_episodes": 10, "eval_episodes": 100},
            "paper": {"table": "", "columns": {}}, "runs": runs, "unfinished": []}


def row_of(table: str, metric: str) -> list[str]:
    line = next(line for line in table.splitlines() if line.startswith(f"| {metric} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_bold_follows_each_metrics_declared_direction(tmp_path):
    results = hand_made({"A": {"success": [30, 34], "crash_vehicle": [10, 14], "episode_steps": [500, 500]},
                         "B": {"success": [38, 40], "crash_vehicle": [30, 34], "episode_steps": [500, 500]}})
    table = report.markdown(results)
    assert BETTER["success"] == "higher" and BETTER["crash_vehicle"] == "lower"
    assert row_of(table, "success")[3:] == ["32.00 [30.00, 34.00]", "**39.00 [38.00, 40.00]**"]
    assert row_of(table, "crash_vehicle")[3:] == ["**12.00 [10.00, 14.00]**", "32.00 [30.00, 34.00]"]
    assert row_of(table, "episode_steps")[3:] == ["500.0 [500.0, 500.0]", "500.0 [500.0, 500.0]"]  # a tie: no bold
    assert report.best_columns({"A": 1.0, "B": 1.0, "C": 2.0}, "lower") == {"A", "B"}
    assert report.best_columns({"A": 1.0, "B": math.nan}, "higher") == set()
    for direction in set(BETTER.values()):
        assert direction in ("higher", "lower")
    assert set(TABLE_METRICS) <= set(BETTER)
    report.write_all(results, tmp_path)
    assert (tmp_path / "curves-A.png").is_file() and (tmp_path / "metrics.png").is_file()


def test_an_evaluation_older_than_an_extra_metric_still_reports(tmp_path):
    """Results evaluated before an extra metric existed (timed_out) merge and report, its cells reading –; a
    paper metric missing is still refused."""
    results = hand_made({"A": {"success": [30, 34]}, "B": {"success": [38, 40]}})
    for run in results["runs"][:2]:
        del run["summary"]["timed_out"]
    assert report.check(results) == ""
    assert row_of(report.markdown(results), "timed_out")[3:] == ["–", "1.00 [1.00, 1.00]"]
    del results["runs"][0]["summary"]["success"]
    assert "runs[0].summary.success.mean" in report.check(results)


@pytest.mark.parametrize("text, expected", [
    ("title: x\nvariants: {a: {}}\nbogus: 1\n", "unknown key 'bogus'"),
    ("title: x\n", "'variants' is missing"),
    ("title: x\nvariants: {a: {ppo.nope: 1}}\n", "['nope'] in 'ppo'"),
    ("title: x\nvariants: {a: {ppo.lr: -1}}\n", "ppo.lr"),
    ("title: x\nvariants: {a: {run.seed: 3}}\n", "run.seed is set by the experiment runner"),
    ("title: x\nvariants: {a: {lr: 3}}\n", "not a section.key override"),
    ("title: x\nvariants: {a b: {}, a-b: {}}\n", "same folder name"),
    ("title: x\nbudget: soon\nvariants: {a: {}}\n", "budget"),
    ("title: x\nvariants: {a: {}, b: {}}\nmixes: {m: {a: 0.5, c: 0.5}}\n", "mixes 'm': 'c' is not a variant"),
    ("title: x\nvariants: {a: {}, b: {}}\nmixes: {m: {a: 0.5, b: 0.4}}\n", "the shares add up to 0.9, not 1"),
    ("title: x\nvariants: {a: {}, b: {}}\nmixes: {m: {a: 1}}\n", "give two variants or more"),
    ("title: x\nvariants: {a: {}, b: {}}\nmixes: {m: {a: 0.99, b: 0.01}}\n", "give a group none"),
    ("title: x\nvariants: {a: {}, b: {scenario.observe_human: true}}\nmixes: {m: {a: 0.5, b: 0.5}}\n",
     "variant 'b' observes another scene"),
])
def test_bad_declarations_are_refused_naming_the_key(tmp_path, text, expected):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(expected)):
        spec.parse(path)


def test_cli_refuses_what_it_cannot_run(tmp_path, forked_cli):
    proc = experiment(forked_cli, "run", "algorithms", "--set", "algo.name=sac", "--dir", str(tmp_path))
    assert proc.returncode == 2 and "--set algo.name: the experiment's variants set this key" in proc.stderr
    proc = experiment(forked_cli, "run", "nonesuch", "--dir", str(tmp_path))
    assert proc.returncode == 2 and "no experiment 'nonesuch'" in proc.stderr and "algorithms" in proc.stderr
    proc = experiment(forked_cli, "run", "rules", "--seeds", "0", "--dir", str(tmp_path))
    assert proc.returncode == 2 and "--seeds must be >= 1" in proc.stderr
    proc = experiment(forked_cli, "report", str(tmp_path))
    assert proc.returncode == 2 and "no results.json" in proc.stderr
    assert not list(tmp_path.iterdir())  # nothing was started or written


def test_changed_settings_start_a_new_folder(tmp_path):
    rules = spec.find("rules", spec.builtin_dir())
    settings = Settings(budget="1m")
    first = choose_dir(rules, settings, tmp_path, fresh=False, console=Console(quiet=True))
    first.mkdir(parents=True)
    (first / "experiment.json").write_text(json.dumps({"fingerprint": fingerprint(rules, settings)}))
    assert choose_dir(rules, settings, tmp_path, fresh=False, console=Console(quiet=True)) == first
    assert choose_dir(rules, Settings(budget="1m", seeds=5), tmp_path, False, Console(quiet=True)) == first
    later = Settings(budget="1m", seeds=2, first_seed=1)  # other seeds of the same experiment: the same folder
    assert choose_dir(rules, later, tmp_path, False, Console(quiet=True)) == first
    assert sorted({job.seed for job in plan(rules, later, first)}) == [1, 2]
    assert {job.config.run.seed for job in plan(rules, later, first)} == {1, 2}
    assert choose_dir(rules, Settings(budget="2m"), tmp_path, False, Console(quiet=True)) != first
    assert choose_dir(rules, settings, tmp_path, fresh=True, console=Console(quiet=True)) != first


def test_seeds_added_to_a_folder_report_with_those_before(tmp_path):
    """`--first-seed 1` after `--seeds 1` in the same folder: results.json holds seeds 0 and 1 in plan order,
    not only the last command's; a seed neither command finished is not reported."""
    rules = spec.find("rules", spec.builtin_dir())
    out = tmp_path / "rules" / "run"
    first, later = Settings(budget="1m", seeds=1), Settings(budget="1m", seeds=2, first_seed=1)
    finished = plan(rules, first, out) + [j for j in plan(rules, later, out) if j.seed == 1]
    for job in finished:
        job.job_dir.mkdir(parents=True)
        job.result_path.write_text(json.dumps({"variant": job.variant, "seed": job.seed, "run": job.name}))
    results = collect(rules, later, plan(rules, later, out), out)
    assert [(r["seed"], r["variant"]) for r in results["runs"]] == [(s, v) for s in (0, 1) for v in rules.variants]
    assert {u["seed"] for u in results["unfinished"]} == {2}


@pytest.mark.parametrize("edit, expected", [
    (lambda r: r.pop("runs"), "'runs' is missing"),
    (lambda r: r["runs"][0]["summary"].pop("crash_vehicle"), "runs[0].summary.crash_vehicle.mean"),
    (lambda r: r["runs"][1].update(variant="Z"), "runs[1]: variant missing"),
    (lambda r: r["runs"][0]["curve"]["samples"].append(2), "its lists differ in length"),
    (lambda r: r["experiment"].update(variants={}), "experiment.variants is missing or empty"),
])
def test_report_refuses_a_damaged_results_file(tmp_path, edit, expected, forked_cli):
    results = hand_made({"A": {"success": [30, 34]}, "B": {"success": [38, 40]}})
    edit(results)
    (tmp_path / "results.json").write_text(json.dumps(results))
    with pytest.raises(ConfigError, match=re.escape(expected)):
        report.load(tmp_path)
    (tmp_path / "results.json").write_text('{"runs": [')
    proc = experiment(forked_cli, "report", str(tmp_path))
    assert proc.returncode == 2 and proc.stderr.startswith("error:") and "is not JSON" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_intervals_and_differences_decide_over_seeds(tmp_path):
    from optima.experiments.stats import difference, interval

    low_crash = hand_made({"A": {"crash_vehicle": [150, 190, 160], "success": [31, 33, 32]},
                           "B": {"crash_vehicle": [30, 45, 20], "success": [32, 31, 34]}})
    compared = {c["metric"]: c for c in report.comparisons(low_crash)}
    assert compared["crash_vehicle"]["verdict"] == "lower" and compared["crash_vehicle"]["difference"] == -135
    assert compared["success"]["verdict"] == "no difference"  # the seeds overlap
    assert "| B | crash_vehicle | lower | -135.0 |" in report.markdown(low_crash)
    collapsed = {"curve": {"success_rate": [0.9] * 50 + [0.1] * 50}}  # learned, then lost it
    assert report.stability(low_crash["runs"][0]) == 1.0 and report.stability(collapsed) < 0.9
    report.write_all(low_crash, tmp_path)
    assert "B,A,crash_vehicle,lower,-135.0" in (tmp_path / "comparisons.csv").read_text()
    ci = interval([30.0, 45.0, 20.0])
    assert 20.0 <= ci["low"] < ci["mean"] < ci["high"] <= 45.0 and ci["seeds"] == 3
    assert math.isnan(interval([3.0])["low"]) and interval([])["seeds"] == 0
    assert difference([1.0], [2.0, 3.0])["verdict"] == "too few seeds"
    assert difference([1.0, 1.0], [2.0, 2.0])["verdict"] == "higher"


def test_a_later_screening_round_merges_beside_the_first(tmp_path):
    first = hand_made({"baseline": {"crash_vehicle": [150, 190, 160]}})
    later = hand_made({"smooth": {"crash_vehicle": [30, 45, 20]}})
    later["experiment"]["name"] = "later"
    for name, part in (("first", first), ("later", later)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "results.json").write_text(json.dumps(part))
    out = tmp_path / "both"
    proc = subprocess.run([sys.executable, "-m", "optima.cli", "experiment", "report", str(tmp_path / "first"),
                           "--with", str(tmp_path / "later"), "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    merged = report.load(out)
    assert report.variants(merged) == ["baseline", "smooth"] and len(merged["runs"]) == 6
    assert "smooth,baseline,crash_vehicle,lower" in (out / "comparisons.csv").read_text()
    later["settings"]["budget"] = "2m"
    (tmp_path / "later" / "results.json").write_text(json.dumps(later))
    proc = subprocess.run([sys.executable, "-m", "optima.cli", "experiment", "report", str(tmp_path / "first"),
                           "--with", str(tmp_path / "later"), "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode != 0 and "settings.budget differs" in proc.stderr and "Traceback" not in proc.stderr
    with pytest.raises(ConfigError, match="variant 'baseline' seed 0 is in both"):
        report.merge([first, first])
    other_seeds = hand_made({"baseline": {"crash_vehicle": [170, 175]}})  # a later session's seeds 3-4
    for run in other_seeds["runs"]:
        run["seed"] += 3
    joined = report.merge([first, other_seeds])
    assert report.variants(joined) == ["baseline"] and sorted(r["seed"] for r in joined["runs"]) == [0, 1, 2, 3, 4]
    assert joined["experiment"]["name"] == "hand"
    assert report.aggregate(joined)["baseline"]["crash_vehicle"]["seeds"] == 5
    other_seeds["experiment"]["variants"]["baseline"] = {"ppo.lr": 0.1}
    with pytest.raises(ConfigError, match="variant 'baseline' is in both, declared otherwise"):
        report.merge([first, other_seeds])


def test_mix_table_puts_each_policy_alone_beside_its_group_per_vehicle(tmp_path):
    from optima.experiments import mixes

    results = hand_made({"base": {"success": [36, 38], "crash_vehicle": [80, 120]},
                         "safe": {"success": [40, 40], "crash_vehicle": [40, 20]}})
    for run in results["runs"]:
        run["summary"]["success_rate"] = {"mean": run["summary"]["success"]["mean"] / 40}
    results["experiment"]["mixes"] = {"half": {"base": 0.5, "safe": 0.5}}
    results["scenario"] = {"num_vehicles": [40]}
    m = lambda v: {"mean": v, "std": 0.0, "episodes": 100}
    results["mixes"] = [{"mix": "half", "seed": s, "groups": [["base", 20], ["safe", 20]], "summary": {
        "base_success_rate": m(0.9), "base_crash_vehicle": m(30.0 + 10 * s), "safe_success_rate": m(1.0),
        "safe_crash_vehicle": m(10.0), "crash_pairs_base_safe": m(7.0 + s), "crash_pairs_base_base": m(2.0),
        "crash_pairs_safe_safe": m(0.0)}} for s in (0, 1)]
    assert report.check(results) == ""
    rows, contacts = mixes.table(results)
    by = {(r["scene"], r["policy"]): r for r in rows}
    assert by[("alone", "base")]["vehicles"] == 40 and by[("half", "safe")]["vehicles"] == 20
    assert by[("alone", "base")]["crash vehicle-steps / vehicle"]["mean"] == pytest.approx(100 / 40)
    assert by[("half", "base")]["crash vehicle-steps / vehicle"]["mean"] == pytest.approx(35 / 20)
    assert by[("half", "base")]["success %"]["mean"] == pytest.approx(90.0)
    assert by[("alone", "safe")]["success %"]["mean"] == pytest.approx(100.0)
    assert [(c["pair"], c["value"]["mean"]) for c in contacts] == [
        ("base – base", 2.0), ("base – safe", 7.5), ("safe – safe", 0.0)]  # no humans drove: no human rows
    mixes.write(results, tmp_path)
    assert "| half | base | 20 | 2 | 90.00 [90.00, 90.00] |" in (tmp_path / "mix.md").read_text()
    results["mixes"][0]["groups"] = [["base", 0]]
    assert report.check(results) == "mixes[0].groups must be [variant, vehicles] pairs"
