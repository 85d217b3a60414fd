"""Scripted policies for demos, tests and baselines (no learning involved)."""

from __future__ import annotations

import numpy as np

from optima.sim.core import IntersectionVecEnv, StepResult
from optima.sim.drivers import follow_route


def random_policy(env: IntersectionVecEnv, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, size=(env.num_envs, env.num_vehicles, 2))


def route_follower(env: IntersectionVecEnv, result: StepResult, target_speed: float = 8.0,
                   brake_distance: float = 8.0) -> np.ndarray:
    """The scripted lane follower (optima.sim.drivers.follow_route) as a policy: actions for every slot from
    `result`'s observations. Inside the simulator it drives the slots `env.drivers` gives it."""
    return follow_route(env.config, env.layout, result.observation, target_speed, brake_distance)
