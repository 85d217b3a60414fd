"""PPO learns the small scenario: 4 vehicles, one per approach, >= 85% arrivals within 200K samples.

The scenario is pinned here (pass-through contacts, 5 m kerbs): this tests the learner, and a change of the
scenario's defaults must not decide whether it passes. (85 %, not the earlier 90 %: arrival now needs the exit
carriageway, so the vehicles that used to count as arrived anywhere past the lane's end on its axis do not.)"""

import torch

from optima.config import OptimaConfig, from_dict
from optima.app.evaluate import evaluate, summarize
from optima.rl.sync import train_sync


def test_ppo_reaches_85_percent_arrivals_on_four_vehicles():
    torch.set_num_threads(1)  # determinism of the fixed-seed run
    config = from_dict(OptimaConfig, {
        "scenario": {"num_vehicles": 4, "horizon": 300, "crash_mode": "continue", "corner_radius": 5.0,
                     "crash_penalty_unit": "pair"},
        "actor": {"num_envs": 8, "segment_horizon": 128},
        "buffer": {"batch_sequences": 64, "normalization": "advantage"},
        "ppo": {"epochs": 4, "minibatches": 4, "lr": 3e-4, "vf_coef": 0.5},
        "run": {"seed": 0}})
    model = train_sync(config, max_samples=200_000)
    summary = summarize(evaluate(model, config.scenario, episodes=20, num_envs=10, progress=False))
    assert summary["success_rate"]["mean"] >= 0.85, summary["success_rate"]
