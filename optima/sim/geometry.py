"""Road geometry of the 4-way intersection, built from highway-env's lane primitives.

Frame: x east, y north, origin at the centre of the intersection. The intersection box is the square
|x|, |y| <= box_half = lanes * lane_width + corner_radius; it is also the conflict zone. Arm k (0 south,
1 east, 2 north, 3 west) is the south arm rotated k x 90 degrees counter-clockwise. Right-hand traffic:
inbound lanes lie right of the centre line, lane 0 next to it (left lane), lane 1 outside (right lane).

The lanes are highway-env `StraightLane`/`CircularLane` objects in a `RoadNetwork`; the fast kernels read
the same parameters from a flat table (`RouteTable.segments`) and are checked against these objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, StraightLane
from highway_env.road.road import RoadNetwork

from optima.sim.config import ScenarioConfig

TURN_LEFT, TURN_STRAIGHT, TURN_RIGHT = 0, 1, 2
TURN_NAMES = ("left", "straight", "right")
SEGMENT_STRAIGHT, SEGMENT_CIRCLE = 0, 1
# segment row layout: [kind, a, b, c, d, e, length, offset]
#   straight: a, b = start; c, d = unit direction
#   circle:   a, b = centre; c = radius; d = start phase; e = direction (+1 counter-clockwise)
SEGMENT_FIELDS = 8


def _rotation(k: int) -> np.ndarray:
    c, s = np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)
    return np.array([[c, -s], [s, c]])


def _rot(k: int, point) -> np.ndarray:
    return np.round(_rotation(k) @ np.asarray(point, dtype=float), 12)


@dataclass(frozen=True)
class RouteTable:
    """All routes of the scenario as arrays (R routes, 3 segments each: entry, connector, exit)."""

    segments: np.ndarray  # [R, 3, SEGMENT_FIELDS] float64
    length: np.ndarray  # [R] total route length
    entry_arm: np.ndarray  # [R] int
    exit_arm: np.ndarray  # [R] int
    lane: np.ndarray  # [R] int, 0 = left lane
    turn: np.ndarray  # [R] int, TURN_*
    lateral_bounds: np.ndarray  # [R, 2] (left, right) edge of the travel direction's carriageway vs lane centre
    lanes: tuple[tuple[AbstractLane, AbstractLane, AbstractLane], ...]  # the highway-env lanes of each route
    route_of: dict[tuple[int, int, int], int]  # (entry_arm, lane, turn) -> route id


@dataclass(frozen=True)
class Intersection:
    """The road network plus everything the kernels need about it."""

    config: ScenarioConfig
    network: RoadNetwork
    routes: RouteTable
    box_half: float
    road_half_width: float
    arm_length: float

    @property
    def drivable_params(self) -> np.ndarray:
        """[road_half_width, box_half, corner_radius, arm_end] for the out-of-road kernel."""
        return np.array([self.road_half_width, self.box_half, self.config.corner_radius,
                         self.box_half + self.arm_length])


def _segment_row(lane: AbstractLane, offset: float) -> np.ndarray:
    row = np.zeros(SEGMENT_FIELDS)
    if isinstance(lane, StraightLane):
        row[:5] = [SEGMENT_STRAIGHT, *lane.start, *lane.direction]
    elif isinstance(lane, CircularLane):
        row[:6] = [SEGMENT_CIRCLE, *lane.center, lane.radius, lane.start_phase, lane.direction]
    else:
        raise TypeError(f"unsupported lane type {type(lane).__name__}")
    row[6], row[7] = lane.length, offset
    return row


def build_intersection(config: ScenarioConfig) -> Intersection:
    w, n_lanes = config.lane_width, config.lanes_per_direction
    half_width = n_lanes * w
    box = half_width + config.corner_radius
    network = RoadNetwork()
    entry, exit_ = {}, {}
    for arm in range(4):
        for lane in range(n_lanes):
            x = (lane + 0.5) * w
            entry[arm, lane] = StraightLane(_rot(arm, (x, -box - config.approach_length)), _rot(arm, (x, -box)),
                                            width=w)
            network.add_lane(f"o{arm}", f"ir{arm}", entry[arm, lane])
            exit_[arm, lane] = StraightLane(_rot(arm, (-x, -box)), _rot(arm, (-x, -box - config.exit_length)),
                                            width=w)
            network.add_lane(f"il{arm}", f"x{arm}", exit_[arm, lane])

    rows, lengths, meta, lanes, route_of = [], [], [], [], {}
    for arm in range(4):
        for lane in range(n_lanes):
            x = (lane + 0.5) * w
            turns = [TURN_STRAIGHT]
            if lane == 0:
                turns.insert(0, TURN_LEFT)
            if lane == n_lanes - 1:
                turns.append(TURN_RIGHT)
            for turn in turns:
                phase = arm * np.pi / 2
                if turn == TURN_STRAIGHT:
                    out_arm = (arm + 2) % 4
                    connector = StraightLane(_rot(arm, (x, -box)), _rot(arm, (x, box)), width=w)
                elif turn == TURN_RIGHT:
                    out_arm = (arm + 1) % 4
                    connector = CircularLane(_rot(arm, (box, -box)), box - x, phase + np.pi, phase + np.pi / 2,
                                             clockwise=False, width=w)
                else:
                    out_arm = (arm + 3) % 4
                    connector = CircularLane(_rot(arm, (-box, -box)), box + x, phase, phase + np.pi / 2,
                                             clockwise=True, width=w)
                network.add_lane(f"ir{arm}", f"il{out_arm}", connector)
                route_lanes = (entry[arm, lane], connector, exit_[out_arm, lane])
                offsets = np.cumsum([0.0] + [ln.length for ln in route_lanes[:-1]])
                rows.append([_segment_row(ln, off) for ln, off in zip(route_lanes, offsets)])
                lengths.append(sum(ln.length for ln in route_lanes))
                route_of[arm, lane, turn] = len(meta)
                meta.append((arm, out_arm, lane, turn))
                lanes.append(route_lanes)
    meta_arr = np.array(meta, dtype=np.int64)
    lane_idx = meta_arr[:, 2].astype(float)
    bounds = np.stack([(lane_idx + 0.5) * w, -(n_lanes - lane_idx - 0.5) * w], axis=1)
    routes = RouteTable(
        segments=np.ascontiguousarray(np.array(rows, dtype=np.float64)), length=np.array(lengths),
        entry_arm=meta_arr[:, 0].copy(), exit_arm=meta_arr[:, 1].copy(), lane=meta_arr[:, 2].copy(),
        turn=meta_arr[:, 3].copy(), lateral_bounds=bounds, lanes=tuple(lanes), route_of=route_of)
    return Intersection(config=config, network=network, routes=routes, box_half=box, road_half_width=half_width,
                        arm_length=max(config.approach_length, config.exit_length))


@dataclass(frozen=True)
class SpawnPlan:
    """Initial states of one episode's vehicles (all arrays [N])."""

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    route: np.ndarray


def spawn_order(config: ScenarioConfig) -> list[tuple[int, int]]:
    """Entry lanes in the order vehicles fill them: right lanes of the four arms first, then left lanes."""
    return [(arm, lane) for lane in reversed(range(config.lanes_per_direction)) for arm in range(4)]


def sample_spawn(geo: Intersection, rng: np.random.Generator) -> SpawnPlan:
    """Vehicle i goes to entry lane i % lanes, slot i // lanes (slot 0 nearest the box), route drawn at random."""
    cfg, routes = geo.config, geo.routes
    order = spawn_order(cfg)
    n = cfg.num_vehicles
    x, y, heading, speed = (np.zeros(n) for _ in range(4))
    route = np.zeros(n, dtype=np.int64)
    jitter = rng.uniform(-cfg.spawn_jitter, cfg.spawn_jitter, size=n)
    speeds = rng.uniform(cfg.initial_speed[0], cfg.initial_speed[1], size=n)
    choices = rng.random(n)
    for i in range(n):
        arm, lane = order[i % len(order)]
        slot = i // len(order)
        options = [r for (a, ln, _t), r in routes.route_of.items() if a == arm and ln == lane]
        route[i] = options[int(choices[i] * len(options))]
        entry_lane = routes.lanes[route[i]][0]
        s = entry_lane.length - (cfg.spawn_first_gap + slot * cfg.spawn_spacing + jitter[i])
        x[i], y[i] = entry_lane.position(s, 0.0)
        heading[i] = entry_lane.heading_at(s)
        speed[i] = speeds[i]
    return SpawnPlan(x=x, y=y, heading=heading, speed=speed, route=route)
