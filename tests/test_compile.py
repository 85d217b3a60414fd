"""learner.compile: the compiled PPO update against the uncompiled one (its slow reference), when auto compiles,
and what a learner does when the compile fails."""

import logging
import math

import pytest
import torch

from optima.algos import ALGORITHMS, make_learner, synthetic_batch
from optima.algos.common import batch_from_arrays
from optima.algos.schema import Measured
from optima.budget import parse_budget
from optima.config import ConfigError, OptimaConfig, from_dict
from optima.probes import Health
from optima.rl.nets import COMPILE_MIN_BUDGET, resolve_compile
from optima.services.learner.start import compile_update

SMALL = {"scenario": {"num_vehicles": 4}, "ppo": {"epochs": 2, "minibatches": 2, "target_kl": 0.0,
                                                 "constraint": "pid", "cost_limit": 1.0},
         "learner": {"precision": "fp32"}}
"""fp32 whatever the CPU: `auto` picks bf16 where AVX-512 bf16 or AMX exists, and the compiled graph rounds its
bf16 products in another order than the eager one (float32 rounding is what these tests hold it to)"""


TOLERANCE = {"fp32": {"loss": dict(rel=1e-4, abs=1e-6), "parameter": dict(rtol=1e-5, atol=1e-6)},
             "bf16": {"loss": dict(rel=2e-2, abs=1e-3), "parameter": dict(rtol=1e-2, atol=1e-3)}}
"""losses and updated parameters within float32 rounding; bf16 products carry 8 bits of mantissa, rounded in each
graph's own order"""


@pytest.mark.parametrize("policy, cost_critic, entropy_scale, travel_limit, precision", [
    ("ctde", "shared", "fixed", 0.0, "fp32"), ("ctce", "shared", "fixed", 0.0, "fp32"),
    ("ctde", "separate", "advantage", 0.0, "fp32"), ("ctde", "shared", "fixed", 300.0, "fp32"),
    ("ctde", "separate", "fixed", 300.0, "fp32"), ("ctde", "shared", "fixed", 300.0, "bf16")])
def test_the_compiled_update_follows_the_uncompiled_one(policy, cost_critic, entropy_scale, travel_limit, precision):
    """Two learners from the same weights, one compiled (warmed up on another batch of other sizes), then the
    same update on the same batch: the same losses and parameters within the precision's rounding, so the compiled
    graph did not keep the warm-up's sizes or anything of its batch, and a new multiplier (the entropy's
    weight with it) compiled nothing again."""
    config = from_dict(OptimaConfig, {**SMALL, "ppo": {**SMALL["ppo"], "cost_critic": cost_critic,
                                                       "entropy_scale": entropy_scale, "travel_limit": travel_limit},
                                      "algo": {"policy": policy, "hidden": [32, 32]},
                                      "learner": {"precision": precision}})
    torch.set_num_threads(1)
    eager, compiled = make_learner(config, "cpu", seed=0), make_learner(config, "cpu", seed=0)
    compiled.policy.load_state_dict(eager.policy.state_dict())
    frames = torch._dynamo.utils.counters["frames"]["ok"]
    compiled.compile(batch_from_arrays(*synthetic_batch(config, 96, seed=1), "cpu"))
    assert torch._dynamo.utils.counters["frames"]["ok"] > frames  # dynamo compiled the loss: not a no-op
    assert all(torch.equal(a, b) for a, b in zip(eager.policy.parameters(), compiled.policy.parameters()))
    batch = batch_from_arrays(*synthetic_batch(config, 160, seed=2), "cpu")
    frames = torch._dynamo.utils.counters["frames"]["ok"]
    stats = [learner.update(batch, 0.5, Measured(cost=3.0, travel=600.0)) for learner in (eager, compiled)]
    assert compiled.multiplier.lam > 0 and torch._dynamo.utils.counters["frames"]["ok"] == frames
    assert (compiled.travel.lam > 0) if travel_limit else compiled.travel is None
    travel = ("travel_value_loss",) if travel_limit else ()
    for key in ("policy_loss", "value_loss", "cost_value_loss", *travel, "entropy", "approx_kl", "grad_norm"):
        assert stats[1][key] == pytest.approx(stats[0][key], **TOLERANCE[precision]["loss"]), key
    for a, b in zip(eager.policy.parameters(), compiled.policy.parameters()):
        torch.testing.assert_close(b, a, **TOLERANCE[precision]["parameter"])
    assert any(not torch.equal(a, b) for a, b in zip(make_learner(config, "cpu", seed=0).policy.parameters(),
                                                      compiled.policy.parameters()))  # it did update


LONG, SHORT = "60m", "5m"


@pytest.mark.parametrize("setting, implemented, budget, compiler, expected", [
    ("auto", True, LONG, True, True),
    ("auto", True, "29M", True, True),
    ("auto", True, SHORT, True, False),  # a short run does not win its compile time back
    ("auto", True, "4M", True, False),
    ("auto", True, LONG, False, False),  # no C++ compiler for the CPU backend
    ("auto", False, LONG, True, False),  # the algorithm has no compiled update
    ("on", True, SHORT, False, True),
    ("off", True, LONG, True, False),
])
def test_auto_compiles_long_runs_where_it_can(monkeypatch, setting, implemented, budget, compiler, expected):
    monkeypatch.setattr("shutil.which", lambda name: f"/usr/bin/{name}" if compiler else None)
    wanted, why = resolve_compile(setting, implemented, parse_budget(budget), torch.device("cpu"))
    assert wanted is expected and why
    assert parse_budget(SHORT).seconds < COMPILE_MIN_BUDGET.seconds <= parse_budget(LONG).seconds


def test_compile_on_is_refused_by_name_for_an_algorithm_without_it():
    without = [name for name, a in ALGORITHMS.items() if not a.compiled]
    assert without and ALGORITHMS["ppo"].compiled
    with pytest.raises(ConfigError, match="learner.compile on is implemented for ppo only, not " + without[0]):
        from_dict(OptimaConfig, {"algo": {"name": without[0]}, "learner": {"compile": "on"}})


class FailingLearner:
    compiled_calls = uncompiled_calls = 0

    def compile(self, batch) -> None:
        self.compiled_calls += 1
        raise RuntimeError("InductorError: no working C++ compiler\nmore lines")

    def uncompile(self) -> None:
        self.uncompiled_calls += 1


class Ctx:
    health = Health(None, liveness_timeout_s=120.0)


def test_a_failed_compile_trains_uncompiled_under_auto_and_stops_the_learner_under_on(caplog, monkeypatch):
    monkeypatch.setattr("shutil.which", lambda name: f"/usr/bin/{name}")
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [8, 8]},
                                      "run": {"budget": LONG}})
    learner = FailingLearner()
    with caplog.at_level(logging.INFO, logger="optima.learner"):
        assert compile_update(config, Ctx(), learner, torch.device("cpu")) is False
    assert (learner.compiled_calls, learner.uncompiled_calls) == (1, 1)
    assert "torch.compile failed (RuntimeError: InductorError: no working C++ compiler)" in caplog.text
    on = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "algo": {"hidden": [8, 8]},
                                  "learner": {"compile": "on"}, "run": {"budget": SHORT}})
    with pytest.raises(SystemExit, match="learner.compile on: the update did not compile"):
        compile_update(on, Ctx(), FailingLearner(), torch.device("cpu"))
    short = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4}, "run": {"budget": SHORT}})
    untouched = FailingLearner()
    assert compile_update(short, Ctx(), untouched, torch.device("cpu")) is False
    assert untouched.compiled_calls == 0 and not math.isnan(parse_budget(SHORT).seconds)
