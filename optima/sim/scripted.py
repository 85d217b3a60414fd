"""Scripted policies for demos, tests and baselines (no learning involved)."""

from __future__ import annotations

import numpy as np

from optima.sim.core import IntersectionVecEnv, StepResult


def random_policy(env: IntersectionVecEnv, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, size=(env.num_envs, env.num_vehicles, 2))


def route_follower(env: IntersectionVecEnv, result: StepResult, target_speed: float = 8.0,
                   brake_distance: float = 8.0) -> np.ndarray:
    """Pure pursuit on the observation's second route point, cruise control, braking for lidar hits ahead."""
    lay, cfg = env.layout, env.config
    o = result.observation
    points = o[..., lay.route_points] * 20.0
    px, py = points[..., 2], points[..., 3]
    angle = np.arctan2(py, np.maximum(px, 1e-3))
    steering = np.clip(2.0 * angle / cfg.max_steering, -1.0, 1.0)
    speed = o[..., lay.ego][..., 0] * cfg.max_speed
    lidar = o[..., lay.lidar] * cfg.lidar_range
    front = lidar[..., np.r_[0:3, cfg.lidar_beams - 2:cfg.lidar_beams]].min(axis=-1)
    target = np.where(front < brake_distance + cfg.vehicle_length / 2, 0.0, target_speed)
    throttle = np.clip((target - speed) / 2.0, -1.0, 1.0)
    return np.stack([steering, throttle], axis=-1)
