"""PPO learns the small scenario: 4 vehicles, one per approach, >= 85 % arrivals within 200K samples, on two
seeds.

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
