"""Which checkpoint a run reports (optima/app/selection.py): the candidates, the episode cost and the choice."""

import json

import numpy as np
import pytest
import torch

from optima.algos import make_learner
from optima.app.selection import EVAL_SEED, SELECTION_SEED, best, candidates, cost_limit, episode_cost
from optima.config import OptimaConfig, dump_config, from_dict
from optima.rl.checkpoint import save_checkpoint
from optima.sim.config import ScenarioConfig
from optima.sim.costs import cost_of


def written(folder, updates):
    for v in updates:
        (folder / f"update-{v:07d}").mkdir()
        (folder / f"update-{v:07d}" / "meta.json").write_text("{}")
    (folder / "update-0000999").mkdir()  # one being written (no meta.json yet) is no candidate


def test_candidates_span_the_last_window_of_the_run_and_end_at_its_last(tmp_path):
    assert SELECTION_SEED != EVAL_SEED  # selection episodes never evaluated on
    assert candidates(tmp_path, 5) == []
    written(tmp_path, range(0, 100, 10))
    names = lambda picks: [p.name[-2:] for p in picks]
    assert names(candidates(tmp_path, 4)) == ["00", "30", "60", "90"]  # the whole run
    assert names(candidates(tmp_path, 3, 0.3)) == ["70", "80", "90"]
    assert names(candidates(tmp_path, 5, 0.2)) == ["80", "90"]  # fewer written there than asked for
    assert names(candidates(tmp_path, 1, 0.2)) == ["90"]  # one: the latest
    assert names(candidates(tmp_path, 2, 0.01)) == ["90"]  # a window under one checkpoint still holds the last


def test_the_episode_cost_prices_what_the_constraint_prices():
    means = {"crash_vehicle": 12.0, "out_of_road": 0.5, "timed_out": 2.0, "reversing": 100.0}
    assert episode_cost(means, ScenarioConfig()) == 12.5  # the model's scenario: contacts and exits at 1
    priced = ScenarioConfig(cost_out_of_road=10.0, cost_timeout=3.0, cost_reverse=0.01)
    assert episode_cost(means, priced) == pytest.approx(12.0 + 5.0 + 6.0 + 1.0)
    # the same sum as the learner's per-step cost over the episode's steps
    steps = [np.array([12.0]), np.array([0.5]), np.array([2.0]), np.array([100.0])]
    assert episode_cost(means, priced) == pytest.approx(float(cost_of(priced, *steps)[0]))


def row(success, crash, cost=None):
    return {"success": success, "crash_vehicle": crash, "cost": crash if cost is None else cost}


def test_the_best_is_within_the_limit_then_arrives_most_then_touches_least():
    # within 25 beats more arrivals over it
    assert best([row(40.0, 30.0), row(38.0, 20.0)], 25.0) == 1
    # within it, arrivals first, then fewer contacts, then the later checkpoint
    assert best([row(39.0, 5.0), row(39.8, 15.0), row(39.8, 10.0)], 25.0) == 2
    assert best([row(39.8, 10.0), row(39.8, 10.0)], 25.0) == 1
    # none within it: the lowest cost, whatever it arrives
    assert best([row(40.0, 60.0), row(30.0, 40.0, cost=45.0)], 25.0) == 1
    # exits priced into the cost count against the limit
    assert best([row(39.9, 10.0, cost=30.0), row(39.0, 12.0)], 25.0) == 1
    # no constraint: arrivals, then contacts
    assert best([row(38.0, 1.0), row(39.0, 90.0)], None) == 1


def test_the_limit_is_the_constraints_end_and_none_without_one():
    assert cost_limit(from_dict(OptimaConfig, {})) is None
    constrained = from_dict(OptimaConfig, {"ppo": {"constraint": "pid", "cost_limit": 25.0}})
    assert cost_limit(constrained) == 25.0
    assert cost_limit(from_dict(OptimaConfig, {"algo": {"name": "sac"}})) is None


def test_eval_select_evaluates_the_best_of_a_runs_late_checkpoints(tmp_path, forked_cli):
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4, "horizon": 40},
                                      "ppo": {"constraint": "pid", "cost_limit": 25.0}})
    learner = make_learner(config, torch.device("cpu"))
    for version in (20, 40, 60, 80):
        save_checkpoint(tmp_path / "checkpoints", learner.modules, learner.optimizers, version,
                        {"config": dump_config(config)})
    proc = forked_cli(["eval", "--checkpoint", str(tmp_path), "--select", "--set", "run.select_window=0.5",
                       "--set", "run.select_episodes=2", "--episodes", "2", "--json"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    rows = result["selection"]  # the last half of the four, the latest among them, each with its cost
    assert [r["version"] for r in rows] == [60, 80] and all(r["cost"] >= r["crash_vehicle"] for r in rows)
    # equal policies (one learner saved four times) tie: the later one wins
    assert result["version"] == 80 and result["checkpoint"].endswith(rows[1]["checkpoint"])
