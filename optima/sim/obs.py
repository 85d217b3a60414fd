"""Observation, neighbour and global-state layouts, and the code that fills them.

Every feature is normalized to roughly [-1, 1]; `ObservationLayout.slices` names each block so users and
tests can index by name instead of by magic offsets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optima.sim.config import ScenarioConfig

EGO_FEATURES = ("speed", "steering", "yaw_rate", "heading_error_sin", "heading_error_cos", "lateral_offset",
                "left_edge_distance", "right_edge_distance", "last_steering", "last_throttle")
NAV_FEATURES = ("turn_left", "turn_straight", "turn_right", "progress", "remaining_distance")
NEIGHBOUR_FEATURES = ("dx", "dy", "dvx", "dvy", "heading_cos", "heading_sin", "valid")
HUMAN_FEATURE = "human"  # scenario.observe_human: 1 for a neighbour the human model drives
PRIORITY_FEATURE = "priority"  # scenario.observe_priority: +1 this vehicle must yield to the neighbour, -1 it to this


def neighbour_features(cfg: ScenarioConfig) -> tuple[str, ...]:
    """The neighbour features of this scenario: NEIGHBOUR_FEATURES, then the human flag and the priority where
    they are observed."""
    return (NEIGHBOUR_FEATURES + ((HUMAN_FEATURE,) if cfg.observe_human else ())
            + ((PRIORITY_FEATURE,) if cfg.observe_priority else ()))


GLOBAL_FEATURES = ("x", "y", "heading_cos", "heading_sin", "speed", "turn_left", "turn_straight", "turn_right",
                   "progress", "present")
POSITION_SCALE = 100.0  # metres, global state positions
ROUTE_POINT_SCALE = 20.0  # metres, route points in the ego frame
REMAINING_SCALE = 100.0  # metres


def feature_bound(cfg: ScenarioConfig) -> float:
    """No observation, neighbour or global-state feature can exceed this in magnitude: a vehicle gets at most
    `reach` metres from the box (the road plus driving flat out for the whole horizon), and the smallest scale a
    distance is divided by is the lane width; receivers reject larger values."""
    reach = cfg.approach_length + cfg.exit_length + max(cfg.max_speed, -cfg.min_speed) * cfg.horizon / cfg.policy_frequency
    return 2.0 * reach / min(cfg.lane_width, ROUTE_POINT_SCALE, POSITION_SCALE) + 10.0


@dataclass(frozen=True)
class ObservationLayout:
    ego: slice
    navigation: slice
    route_points: slice
    lidar: slice
    size: int
    names: tuple[str, ...]

    @classmethod
    def of(cls, cfg: ScenarioConfig) -> "ObservationLayout":
        points = tuple(f"route_point_{i}_{axis}" for i in range(len(cfg.route_lookahead)) for axis in "xy")
        beams = tuple(f"lidar_{k}" for k in range(cfg.lidar_beams))
        names = EGO_FEATURES + NAV_FEATURES + points + beams
        e, n, p = len(EGO_FEATURES), len(NAV_FEATURES), len(points)
        return cls(ego=slice(0, e), navigation=slice(e, e + n), route_points=slice(e + n, e + n + p),
                   lidar=slice(e + n + p, len(names)), size=len(names), names=names)


def max_yaw_rate(cfg: ScenarioConfig) -> float:
    beta = np.arctan(0.5 * np.tan(cfg.max_steering))
    return cfg.max_speed * np.sin(beta) / (cfg.vehicle_length / 2)


def build_observation(cfg: ScenarioConfig, layout: ObservationLayout, *, speed, steering, heading, lane_heading,
                      lateral, lateral_bounds, last_action, turn, s_route, route_length, route_px, route_py, x, y,
                      lidar) -> np.ndarray:
    """All arrays are [..., N]-shaped per vehicle (route_p* [..., N, K], lidar [..., N, B] in metres)."""
    out = np.empty(speed.shape + (layout.size,), dtype=np.float32)
    beta = np.arctan(0.5 * np.tan(steering))
    err = heading - lane_heading
    ego = out[..., layout.ego]
    ego[..., 0] = speed / cfg.max_speed
    ego[..., 1] = steering / cfg.max_steering
    ego[..., 2] = speed * np.sin(beta) / (cfg.vehicle_length / 2) / max_yaw_rate(cfg)
    ego[..., 3] = np.sin(err)
    ego[..., 4] = np.cos(err)
    ego[..., 5] = lateral / cfg.lane_width
    ego[..., 6] = (lateral_bounds[..., 0] - lateral) / cfg.lane_width
    ego[..., 7] = (lateral - lateral_bounds[..., 1]) / cfg.lane_width
    ego[..., 8:10] = last_action
    nav = out[..., layout.navigation]
    nav[..., 0:3] = turn[..., None] == np.arange(3)
    nav[..., 3] = np.clip(s_route / route_length, 0.0, 1.0)
    nav[..., 4] = (route_length - s_route) / REMAINING_SCALE
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    dx, dy = route_px - x[..., None], route_py - y[..., None]
    points = out[..., layout.route_points]
    points[..., 0::2] = (c * dx + s * dy) / ROUTE_POINT_SCALE
    points[..., 1::2] = (-s * dx + c * dy) / ROUTE_POINT_SCALE
    out[..., layout.lidar] = lidar / cfg.lidar_range
    return out


def build_neighbours(cfg: ScenarioConfig, index: np.ndarray, x, y, heading, speed) -> np.ndarray:
    """Relative states of the neighbours index[E, N, k] (-1 = none) in each agent's frame: [E, N, k, 7].

    The numpy reference of kernels.neighbour_features, which the environment uses.
    """
    valid = index >= 0
    safe = np.where(valid, index, 0)
    take = lambda a: np.take_along_axis(a[:, None, :], safe.reshape(a.shape[0], 1, -1), axis=2).reshape(safe.shape)
    nx, ny, nh, nv = take(x), take(y), take(heading), take(speed)
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    dx, dy = nx - x[..., None], ny - y[..., None]
    dvx = nv * np.cos(nh) - (speed * np.cos(heading))[..., None]
    dvy = nv * np.sin(nh) - (speed * np.sin(heading))[..., None]
    out = np.zeros(index.shape + (len(NEIGHBOUR_FEATURES),), dtype=np.float32)
    out[..., 0] = (c * dx + s * dy) / cfg.neighbour_radius
    out[..., 1] = (-s * dx + c * dy) / cfg.neighbour_radius
    out[..., 2] = (c * dvx + s * dvy) / cfg.max_speed
    out[..., 3] = (-s * dvx + c * dvy) / cfg.max_speed
    out[..., 4] = np.cos(nh - heading[..., None])
    out[..., 5] = np.sin(nh - heading[..., None])
    out[..., 6] = valid
    out[~valid] = 0.0
    return out


def build_global_state(cfg: ScenarioConfig, *, x, y, heading, speed, turn, s_route, route_length,
                       present) -> np.ndarray:
    """All vehicles of each environment, padded, flattened: [E, N * len(GLOBAL_FEATURES)]."""
    out = np.zeros(x.shape + (len(GLOBAL_FEATURES),), dtype=np.float32)
    out[..., 0] = x / POSITION_SCALE
    out[..., 1] = y / POSITION_SCALE
    out[..., 2] = np.cos(heading)
    out[..., 3] = np.sin(heading)
    out[..., 4] = speed / cfg.max_speed
    out[..., 5:8] = turn[..., None] == np.arange(3)
    out[..., 8] = np.clip(s_route / route_length, 0.0, 1.0)
    out[..., 9] = present
    out[~present] = 0.0
    return out.reshape(x.shape[0], -1)
