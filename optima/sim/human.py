"""Human drivers as highway-env's `IDMVehicle` drives them (highway_env/vehicle/behavior.py, controller.py).

Longitudinal: the Intelligent Driver Model, a free-road term towards the target speed and an interaction term
that keeps the desired gap to the vehicle in front (centre to centre along the lane, the closing speed
projected on the ego's direction). Lateral: `ControlledVehicle.steering_control`, a cascade from lateral
offset to lateral speed to heading to heading rate to steering angle, on the lane the vehicle is on, looking
`tau_pursuit` seconds ahead along it. Both take arrays of any shape (one entry per vehicle) and return the
commands in physical units (rad, m/s^2) with highway-env's own bounds; `tests/test_human.py` checks them
against highway-env's classes on the same states.

`front_vehicles` finds each driver's front vehicle as highway-env's `Road.neighbour_vehicles` does (every
other vehicle on the driver's lane, within a metre of its edges, nearest ahead). Whom a driver yields to at the
box is the scene's question, where the drivers are wired into the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from optima.sim.geometry import SEGMENT_CIRCLE
from optima.sim.kernels import _segment_local, route_coordinates


@dataclass(frozen=True)
class IDMParameters:
    """highway-env's IDMVehicle and ControlledVehicle class constants (their names in capitals)."""

    acc_max: float = 6.0
    """ACC_MAX [m/s^2]: the bound on the commanded acceleration"""
    comfort_acc_max: float = 3.0
    """COMFORT_ACC_MAX [m/s^2]: the desired maximum acceleration (the IDM's a)"""
    comfort_acc_min: float = -5.0
    """COMFORT_ACC_MIN [m/s^2]: the desired maximum deceleration (the IDM's -b)"""
    distance_wanted: float = 10.0
    """DISTANCE_WANTED [m]: the jam distance to the front vehicle, centre to centre (5 m + the length)"""
    time_wanted: float = 1.5
    """TIME_WANTED [s]: the desired time gap"""
    delta: float = 4.0
    """DELTA: the exponent of the free-road term"""
    delta_range: tuple[float, float] = (3.5, 4.5)
    """DELTA_RANGE: `randomize_behavior` draws each driver's delta uniformly from it"""
    tau_pursuit: float = 0.1
    """TAU_PURSUIT [s] (0.5 TAU_HEADING): how far ahead along the lane the heading reference is taken"""
    kp_lateral: float = 1 / 0.6
    """KP_LATERAL [1/s] (1 / TAU_LATERAL)"""
    kp_heading: float = 1 / 0.2
    """KP_HEADING [1/s] (1 / TAU_HEADING)"""
    max_steering: float = math.pi / 3
    """MAX_STEERING_ANGLE [rad]"""

    def randomized_delta(self, rng: np.random.Generator, shape) -> np.ndarray:
        """Each driver's exponent, as `randomize_behavior` draws it."""
        return rng.uniform(self.delta_range[0], self.delta_range[1], shape)


def not_zero(x: np.ndarray, eps: float = 1e-2) -> np.ndarray:
    """highway-env's `utils.not_zero`: x, or +-eps where |x| <= eps (the sign of x, + at 0)."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(np.abs(x) > eps, x, np.where(x >= 0, eps, -eps))


def desired_gap(speed: np.ndarray, closing_speed: np.ndarray, p: IDMParameters = IDMParameters()) -> np.ndarray:
    """The IDM's s* = s0 + v T + v dv / (2 sqrt(a b)); dv is the closing speed on the ego's direction."""
    ab = -p.comfort_acc_max * p.comfort_acc_min
    return p.distance_wanted + speed * p.time_wanted + speed * closing_speed / (2 * math.sqrt(ab))


def idm_acceleration(speed: np.ndarray, target_speed: np.ndarray, delta: np.ndarray, front_distance: np.ndarray,
                     front_speed: np.ndarray, front_heading: np.ndarray, heading: np.ndarray,
                     p: IDMParameters = IDMParameters()) -> np.ndarray:
    """The commanded acceleration [m/s^2], clipped to +-acc_max as `IDMVehicle.act` clips it.

    front_distance: the front vehicle's lane coordinate minus the ego's, NaN where there is none; its speed
    and heading give the closing speed projected on the ego's heading (highway-env's `desired_gap`,
    projected)."""
    speed = np.asarray(speed, dtype=np.float64)
    free = p.comfort_acc_max * (1 - np.power(np.maximum(speed, 0) / np.abs(not_zero(target_speed)), delta))
    closing = speed - front_speed * np.cos(np.asarray(front_heading) - heading)
    ratio = desired_gap(speed, closing, p) / not_zero(np.nan_to_num(front_distance, nan=1.0))
    interaction = np.where(np.isnan(front_distance), 0.0, p.comfort_acc_max * ratio * ratio)
    return np.clip(free - interaction, -p.acc_max, p.acc_max)


def heading_along(segment: np.ndarray, local_s: np.ndarray) -> np.ndarray:
    """The lane's heading at longitudinal coordinate local_s of its segment rows [..., SEGMENT_FIELDS],
    continued past its ends as highway-env's `heading_at` continues a straight or circular lane."""
    circle = segment[..., 0] == SEGMENT_CIRCLE
    radius = np.where(circle, segment[..., 3], 1.0)
    along_circle = segment[..., 5] * local_s / radius + segment[..., 4] + math.pi / 2 * segment[..., 5]
    return np.where(circle, along_circle, np.arctan2(segment[..., 4], segment[..., 3]))


def lane_steering(x: np.ndarray, y: np.ndarray, heading: np.ndarray, speed: np.ndarray, route: np.ndarray,
                  segments: np.ndarray, length: float, p: IDMParameters = IDMParameters()) -> np.ndarray:
    """`steering_control` on the segment of its route each vehicle is nearest to (the lane highway-env's
    vehicle is on), flat arrays [M]; the steering angle [rad] within +-max_steering."""
    m = x.shape[0]
    s, lateral, _, segment = np.empty(m), np.empty(m), np.empty(m), np.empty(m, dtype=np.int64)
    route = np.asarray(route, dtype=np.int64)
    route_coordinates(np.asarray(x, np.float64), np.asarray(y, np.float64), route, segments, s, lateral, _,
                      segment)
    rows = segments[route, segment]
    local = s - rows[:, 7]
    future_heading = heading_along(rows, local + speed * p.tau_pursuit)
    lateral_speed_command = -p.kp_lateral * lateral  # lateral as highway-env's lanes measure it
    heading_command = np.arcsin(np.clip(lateral_speed_command / not_zero(speed), -1, 1))
    heading_ref = future_heading + np.clip(heading_command, -math.pi / 4, math.pi / 4)
    heading_rate = p.kp_heading * (((heading_ref - heading) + math.pi) % (2 * math.pi) - math.pi)
    slip = np.arcsin(np.clip(length / 2 / not_zero(speed) * heading_rate, -1, 1))
    return np.clip(np.arctan(2 * np.tan(slip)), -p.max_steering, p.max_steering)


@njit(cache=True)
def front_vehicles(x, y, present, route, segment, segments, lane_width, vehicle_length, out_front, out_distance):
    """For each vehicle m of one scene [N]: the nearest other present vehicle ahead on m's lane (segment
    `segment[m]` of route `route[m]`), as highway-env's `Road.neighbour_vehicles` finds it: one whose lane
    coordinates put it within lane_width / 2 + 1 m of the centre line and within a vehicle length of the
    lane's ends, at or ahead of m's own coordinate. out_front: its index or -1; out_distance: the difference of
    lane coordinates (`lane_distance_to`), NaN where none."""
    n = x.shape[0]
    for m in range(n):
        out_front[m] = -1
        out_distance[m] = np.nan
        if not present[m]:
            continue
        seg = segments[route[m], segment[m]]
        own, _, _ = _segment_local(seg, x[m], y[m])
        best = np.inf
        for j in range(n):
            if j == m or not present[j]:
                continue
            s, lateral, _ = _segment_local(seg, x[j], y[j])
            if abs(lateral) > lane_width / 2 + 1.0 or not (-vehicle_length <= s < seg[6] + vehicle_length):
                continue
            if own <= s <= best:  # a tie goes to the later vehicle, as in highway-env
                best = s
                out_front[m] = j
                out_distance[m] = s - own
