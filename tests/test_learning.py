"""PPO learns the small scenario: 4 vehicles, one per approach, >= 85 % arrivals within 200K samples, on two
seeds; and the staged safe recipe holds contacts down on 8 vehicles without stopping them (at the end).

The scenario is pinned here (pass-through contacts, 5 m kerbs): this tests the learner, and a change of the
scenario's defaults must not decide whether it passes. Two settings make it a test of the learner rather than of
one seed's luck (docs/training.md, "How reliably PPO learns the small scenario"):
- leaving the road ends the vehicle. With the default's penalty of -10 on every step off the road until the
  horizon, the early Gaussian policy's excursions make standing still the best it finds, and the six seeds
  0-5 evaluated 100, 9, 15, 41, 0 and 62 % (one vehicle alone: 17 % on average);
- rewards are normalized in the buffer, so the critic can fit the returns (explained variance 0.6-0.8; about
  0 with unnormalized returns of hundreds, which Adam's steps cannot reach in 400 updates).
With both, seeds 0-5 evaluated 100 % each, so a rounding-level change of the learner's numbers cannot flip it."""

import pytest
import torch

from optima.config import OptimaConfig, from_dict
from optima.app.evaluate import evaluate, summarize
from optima.app.sync import train_sync


SETTING = {
    "scenario": {"num_vehicles": 4, "horizon": 300, "crash_mode": "continue", "corner_radius": 5.0,
                 "crash_penalty_unit": "pair", "out_of_road_terminal": True},
    "actor": {"num_envs": 8, "segment_horizon": 128},
    "buffer": {"batch_sequences": 64, "normalization": "reward_and_advantage"},
    "ppo": {"epochs": 4, "minibatches": 4, "lr": 3e-4, "vf_coef": 0.5},
    "learner": {"precision": "fp32"}}
"""the test's config (tools/learning_seeds.py runs it on more seeds, with overrides); SAMPLES of training"""
SAMPLES = 200_000


def arrivals_after_training(setting: dict, seed: int) -> float:
    """Train `setting` with `seed` for SAMPLES agent-steps; the mean arrival rate of a 20-episode evaluation."""
    torch.set_num_threads(1)  # determinism of the fixed-seed run
    config = from_dict(OptimaConfig, {**setting, "run": {**setting.get("run", {}), "seed": seed}})
    model = train_sync(config, max_samples=SAMPLES)
    summary = summarize(evaluate(model, config.scenario, episodes=20, num_envs=10, progress=False))
    return summary["success_rate"]["mean"]


@pytest.mark.parametrize("seed", [0, 1])
def test_ppo_reaches_85_percent_arrivals_on_four_vehicles(seed):
    assert arrivals_after_training(SETTING, seed) >= 0.85


RECIPE = {
    "scenario": {"num_vehicles": 8, "horizon": 300, "out_of_road_terminal": True, "crash_penalty_unit": "onset",
                 "safe_distance": True, "right_of_way": True, "cost_out_of_road": 10.0},
    "actor": {"num_envs": 8, "segment_horizon": 128},
    "buffer": {"batch_sequences": 64},
    "ppo": {"constraint": "pid", "cost_limit": 5.0, "cost_limit_start": 100.0, "cost_limit_anneal": 0.15,
            "constraint_delay": 0.5},
    "learner": {"precision": "fp32"}}
"""the staged safe recipe of docs/safe-policies-2026-12-18.md ("Fourth round") at 8 vehicles on the rigid default: the
onset crash penalty with safe distance and right-of-way drives alone for half the budget, then the PID constraint
holds contacts plus 10 per exit to a limit falling from 100 to 5 over the next 15 %. The 40-vehicle default
starts the constraint at 20 % of its budget ("Twelfth round"); at this budget even 30 % is too short a drive
first: seed 0 evaluated 6.9 arrivals at 56.65 crash vehicle-steps with it, outside the bounds below"""
RECIPE_SAMPLES = 400_000


def recipe_after_training(setting: dict, seed: int) -> dict[str, float]:
    torch.set_num_threads(1)
    config = from_dict(OptimaConfig, {**setting, "run": {"seed": seed}})
    model = train_sync(config, max_samples=RECIPE_SAMPLES)
    summary = summarize(evaluate(model, config.scenario, episodes=20, num_envs=10, progress=False))
    return {k: summary[k]["mean"] for k in ("success", "crash_vehicle")}


@pytest.mark.parametrize("seed", [0, 1])
def test_the_safe_recipe_arrives_and_holds_contacts_down_on_eight_vehicles(seed):
    """Measured on seeds 0-1 (Intel Xeon, AMX; fp32): the recipe 7.85 and 7.35 of 8 arrivals at 29.4 and 31.4
    crash vehicle-steps; the same reward without the constraint 7.85 and 7.90 at 71.2 and 62.7. So a
    constraint that does nothing fails the contact bound, one that stops the vehicles the arrival bound."""
    result = recipe_after_training(RECIPE, seed)
    assert result["success"] >= 6.5 and result["crash_vehicle"] <= 45.0, result
