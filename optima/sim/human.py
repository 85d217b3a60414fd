"""Human drivers as highway-env's `IDMVehicle` drives them (highway_env/vehicle/behavior.py, controller.py).

Longitudinal: the Intelligent Driver Model, a free-road term towards the target speed and an interaction term
that keeps the desired gap to the vehicle in front (centre to centre along the lane, the closing speed
projected on the ego's direction). Lateral: `ControlledVehicle.steering_control`, a cascade from lateral
offset to lateral speed to heading to heading rate to steering angle, on the lane the vehicle is on, looking
`tau_pursuit` seconds ahead along it. Both take arrays of any shape (one entry per vehicle) and return the
commands in physical units (rad, m/s^2) with highway-env's own bounds; `tests/test_human.py` checks them
against highway-env's classes on the same states.

`front_vehicles` finds each driver's front vehicle as highway-env's `Road.neighbour_vehicles` does (every
other vehicle on the driver's lane, within a metre of its edges, nearest ahead). `yielders` decides who yields
as `RegulatedRoad.enforce_road_rules` does: every pair whose constant-speed predictions along their routes
come into conflict, the one behind yields (all our lanes have highway-env's default priority, 0); a yielding
driver's target speed is 0 until the next regulation tick.

One deliberate difference: highway-env never drops the lanes a vehicle has passed from its route, so a vehicle
past its entry lane predicts itself from the route's start with its current lane's coordinate, metres behind
where it is. We predict along the route from where the vehicle is (the parity test gives highway-env's
vehicles their route from their current lane, where the two agree).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from optima.sim.geometry import SEGMENT_CIRCLE
from optima.sim.kernels import (_route_segment, _segment_heading, _segment_local, _segment_point,
                                route_coordinates)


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


@njit(cache=True)
def heading_along(segment, local_s, out):
    """The lane's heading at longitudinal coordinate local_s[m] of segment row segment[m], continued past its
    ends (kernels' `_segment_heading`), into out[m]."""
    for m in range(local_s.shape[0]):
        out[m] = _segment_heading(segment[m], local_s[m])


def lane_steering(x: np.ndarray, y: np.ndarray, heading: np.ndarray, speed: np.ndarray, route: np.ndarray,
                  segments: np.ndarray, length: float, p: IDMParameters = IDMParameters()) -> np.ndarray:
    """`steering_control` on the segment of its route each vehicle is nearest to (the lane highway-env's
    vehicle is on), flat arrays [M]; the steering angle [rad] within +-max_steering."""
    m = x.shape[0]
    s, lateral, _, segment = np.empty(m), np.empty(m), np.empty(m), np.empty(m, dtype=np.int64)
    route = np.asarray(route, dtype=np.int64)
    route_coordinates(np.asarray(x, np.float64), np.asarray(y, np.float64), route, segments, s, lateral, _,
                      segment)
    return steering_control(s, lateral, segment, heading, speed, route, segments, length, p)


def steering_control(s: np.ndarray, lateral: np.ndarray, segment: np.ndarray, heading: np.ndarray,
                     speed: np.ndarray, route: np.ndarray, segments: np.ndarray, length: float,
                     p: IDMParameters = IDMParameters()) -> np.ndarray:
    """`lane_steering` from the vehicles' route coordinates, lateral offsets and segments (where the scene
    has them already)."""
    rows = segments[route, segment]
    local = s - rows[:, 7]
    future_heading = np.empty(s.shape[0])
    heading_along(rows, local + speed * p.tau_pursuit, future_heading)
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


PREDICTION_TIMES = np.arange(0.25, 3.0, 0.25)
"""`RegulatedRoad.is_conflict_possible`'s horizon: 0.25 s to 2.75 s ahead"""


@njit(cache=True, inline="always")
def _along_route(segs, s):
    """(x, y, heading) at route coordinate s, lateral 0, as `position_heading_along_route` walks the lanes."""
    k, local = _route_segment(segs, s)
    x, y = _segment_point(segs[k], local)
    return x, y, _segment_heading(segs[k], local)


@njit(cache=True, inline="always")
def _corner_inside(ax, ay, ah, bx, by, bh, length, width):
    """highway-env's `has_corner_inside`: one of a's corners, edge midpoints or centre inside b. Like
    `point_in_rotated_rectangle` it turns the point's offset by +b's heading (not -), which decides some
    diagonal cases differently from an exact test; kept, so that the decisions are highway-env's."""
    ca, sa, cb, sb = math.cos(ah), math.sin(ah), math.cos(bh), math.sin(bh)
    hl, hw = length / 2, width / 2
    for u, v in ((-hl, -hw), (-hl, hw), (hl, hw), (hl, -hw), (0.0, 0.0), (-hl, 0.0), (hl, 0.0), (0.0, -hw),
                 (0.0, hw)):
        dx, dy = ax + ca * u - sa * v - bx, ay + sa * u + ca * v - by
        ru, rv = cb * dx - sb * dy, sb * dx + cb * dy
        if -hl <= ru <= hl and -hw <= rv <= hw:
            return True
    return False


@njit(cache=True)
def conflict_possible(xa, ya, ha, xb, yb, hb, length, width):
    """`is_conflict_possible` on predicted poses [T] of two vehicles: at some time they are within a vehicle
    length and their rectangles, 1.5 lengths by 0.9 widths, intersect (corners, either way)."""
    for t in range(xa.shape[0]):
        if math.hypot(xb[t] - xa[t], yb[t] - ya[t]) > length:
            continue
        if _corner_inside(xa[t], ya[t], ha[t], xb[t], yb[t], hb[t], 1.5 * length, 0.9 * width) or \
                _corner_inside(xb[t], yb[t], hb[t], xa[t], ya[t], ha[t], 1.5 * length, 0.9 * width):
            return True
    return False


@njit(cache=True)
def yielders(x, y, heading, speed, present, route, s, segments, times, length, width, out_yield):
    """One scene [N]: out_yield[m] is True where vehicle m must yield (`enforce_road_rules`, equal priorities):
    for every pair of present vehicles whose constant-speed predictions conflict, the one farther behind the
    other along its own heading (`front_distance_to`) yields. Whether m obeys (a human does, a learning agent
    is not told) is the caller's."""
    n, steps = x.shape[0], times.shape[0]
    px, py, ph = np.empty((n, steps)), np.empty((n, steps)), np.empty((n, steps))
    for m in range(n):
        out_yield[m] = False
        for t in range(steps):
            px[m, t], py[m, t], ph[m, t] = _along_route(segments[route[m]], s[m] + speed[m] * times[t])
    for i in range(n - 1):
        if not present[i]:
            continue
        for j in range(i + 1, n):
            if not present[j] or not conflict_possible(px[i], py[i], ph[i], px[j], py[j], ph[j], length, width):
                continue
            ahead_of_i = math.cos(heading[i]) * (x[j] - x[i]) + math.sin(heading[i]) * (y[j] - y[i])
            ahead_of_j = math.cos(heading[j]) * (x[i] - x[j]) + math.sin(heading[j]) * (y[i] - y[j])
            out_yield[i if ahead_of_i > ahead_of_j else j] = True


@njit(cache=True)
def scenes_front_and_yield(x, y, heading, speed, present, route, s, segment, segments, lane_width, length, width,
                           times, drive, regulate, out_front, out_distance, out_yield):
    """`front_vehicles` of every scene with a driver [E] and, where `regulate[e]`, its `yielders` (out_yield
    keeps the last decision elsewhere), in one compiled loop over the scenes."""
    decide = np.zeros(x.shape[1], dtype=np.bool_)
    for e in range(x.shape[0]):
        if not drive[e].any():
            continue
        front_vehicles(x[e], y[e], present[e], route[e], segment[e], segments, lane_width, length, out_front[e],
                       out_distance[e])
        if regulate[e]:
            yielders(x[e], y[e], heading[e], speed[e], present[e], route[e], s[e], segments, times, length, width,
                     decide)
            for m in range(x.shape[1]):
                out_yield[e, m] = decide[m] and drive[e, m]


REGULATION_FREQUENCY = 2.0
"""`RegulatedRoad.REGULATION_FREQUENCY` [Hz]: yields are decided this often (and last until the next tick, its
YIELD_DURATION being 0)"""


class HumanDrivers:
    """The human slots of E scenes across steps: each driver's IDM exponent (drawn at its reset) and who is
    yielding (decided every regulation tick). Humans decide at the policy frequency, when the agents do;
    highway-env's IDM vehicles decide every simulation step."""

    def __init__(self, segments: np.ndarray, num_envs: int, num_vehicles: int, policy_frequency: float,
                 target_speed: float, lateral_acceleration: float, length: float, width: float, lane_width: float,
                 randomize: bool, p: IDMParameters = IDMParameters()):
        self.segments, self.p, self.randomize = segments, p, randomize
        connector = segments[:, 1]
        # each route's speed through its connector: sqrt(a_lat R) on a turn, the target speed straight on
        self.turn_speed = np.where(connector[:, 0] == SEGMENT_CIRCLE,
                                   np.minimum(target_speed, np.sqrt(lateral_acceleration * np.abs(connector[:, 3]))),
                                   target_speed)
        self.target_speed, self.length, self.width, self.lane_width = target_speed, length, width, lane_width
        self.delta = np.full((num_envs, num_vehicles), p.delta)
        self.yielding = np.zeros((num_envs, num_vehicles), dtype=bool)
        self.every = max(1, round(policy_frequency / REGULATION_FREQUENCY))
        self.policy_frequency = policy_frequency

    def reset(self, e: int, rng: np.random.Generator) -> None:
        n = self.delta.shape[1]
        self.delta[e] = self.p.randomized_delta(rng, n) if self.randomize else self.p.delta
        self.yielding[e] = False

    def targets(self, s, segment, speed, route) -> np.ndarray:
        """Each driver's desired speed: its turn's on the connector, and on the approach from where braking
        at comfort_acc_max brings it down to that by the box; the target speed elsewhere."""
        turn = self.turn_speed[route]
        to_box = self.segments[route, 0, 6] - s
        braking = (np.square(np.maximum(speed, 0.0)) - turn * turn) / (2 * self.p.comfort_acc_max)
        slow = (segment == 1) | ((segment == 0) & (to_box <= np.maximum(braking, 0.0) + self.length / 2))
        return np.where(slow, turn, self.target_speed)

    def commands(self, x, y, heading, speed, route, present, geo, drive, steps) -> tuple[np.ndarray, np.ndarray]:
        """(steering [rad], acceleration [m/s^2]) [E, N] for the slots in `drive` (0 elsewhere), from the scene as
        it is now (`geo`: its route coordinates, lateral offsets and segments, as the step measured them); `steps`
        [E], each scene's policy steps so far, times its regulation."""
        s, segment = geo.s_route, geo.segment
        front, distance = np.full(x.shape, -1, dtype=np.int64), np.full(x.shape, np.nan)
        scenes_front_and_yield(x, y, heading, speed, present, route, s, segment, self.segments, self.lane_width,
                               self.length, self.width, PREDICTION_TIMES, drive, steps % self.every == 0, front,
                               distance, self.yielding)
        steering, acceleration = np.zeros(x.shape), np.zeros(x.shape)
        if drive.any():
            steering[drive] = steering_control(s[drive], geo.lateral[drive], segment[drive], heading[drive],
                                               speed[drive], route[drive], self.segments, self.length, self.p)
            ahead = np.maximum(front, 0)
            take = lambda a: np.take_along_axis(a, ahead, axis=1)[drive]
            target = np.where(self.yielding[drive], 0.0, self.targets(s, segment, speed, route)[drive])
            idm = idm_acceleration(speed[drive], target, self.delta[drive], distance[drive], take(speed),
                                   take(heading), heading[drive], self.p)
            # a human at rest closer than its jam distance waits; highway-env's IDM would reverse there (its own
            # scenes never start inside the jam distance, ours do: 10 m spawn spacing, +-1 m)
            acceleration[drive] = np.maximum(idm, -np.maximum(speed[drive], 0.0) * self.policy_frequency)
        return steering, acceleration
