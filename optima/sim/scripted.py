"""Scripted policies for demos, tests and baselines (no learning involved)."""

from __future__ import annotations

import numpy as np

from optima.sim.core import IntersectionVecEnv, StepResult


def random_policy(env: IntersectionVecEnv, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(-1.0, 1.0, size=(env.num_envs, env.num_vehicles, 2))


def route_follower(env: IntersectionVecEnv, result: StepResult, target_speed: float = 8.0,
                   brake_distance: float = 8.0) -> np.ndarray:
    """Pure pursuit on the observation's first route point (5 m ahead), cruise control, braking for lidar hits.

    The arc through the route point has curvature 2 y / d^2 in the ego frame; the kinematic bicycle (reference
    point at the centre) drives curvature sin(beta) / (L / 2) with tan(beta) = tan(delta) / 2, which gives the
    steering angle. A short lookahead keeps the vehicle on tight right turns instead of cutting the kerb.
    """
    lay, cfg = env.layout, env.config
    o = result.observation
    points = o[..., lay.route_points] * 20.0
    # the kinematic bicycle moves along heading + beta: pursue the point in the frame of the velocity
    beta_now = np.arctan(0.5 * np.tan(o[..., lay.ego][..., 1] * cfg.max_steering))
    c, s = np.cos(beta_now), np.sin(beta_now)
    px = c * points[..., 0] + s * points[..., 1]
    py = -s * points[..., 0] + c * points[..., 1]
    curvature = 2.0 * py / np.maximum(px * px + py * py, 1e-6)
    beta = np.arcsin(np.clip(curvature * cfg.vehicle_length / 2, -1.0, 1.0))
    steering = np.clip(np.arctan(2.0 * np.tan(beta)) / cfg.max_steering, -1.0, 1.0)
    speed = o[..., lay.ego][..., 0] * cfg.max_speed
    lidar = o[..., lay.lidar] * cfg.lidar_range
    front = lidar[..., np.r_[0:3, cfg.lidar_beams - 2:cfg.lidar_beams]].min(axis=-1)
    target = np.where(front < brake_distance + cfg.vehicle_length / 2, 0.0, target_speed)
    if cfg.throttle == "target_speed":
        throttle = 2.0 * (target - cfg.min_speed) / (cfg.max_speed - cfg.min_speed) - 1.0
    else:
        throttle = np.clip((target - speed) / 2.0, -1.0, 1.0)
    return np.stack([steering, throttle], axis=-1)
