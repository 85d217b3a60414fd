"""The human driver model against highway-env's IDMVehicle on the same states (its acceleration and its
steering_control), on every route of the intersection: entry lanes, turns and exits."""

import numpy as np
import pytest
from highway_env import utils
from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle

from optima.sim.config import ScenarioConfig
from optima.sim.kernels import boxes_overlap
from optima.sim.reference import lane_index
from optima.sim.human import (PREDICTION_TIMES, IDMParameters, conflict_possible, front_vehicles, idm_acceleration,
                               lane_steering, not_zero, yielders)


def states_on_routes(geo, rng, n):
    """n vehicles near random points of random routes: off the centre line, off the lane's heading, at speeds
    from reversing to fast."""
    routes = rng.integers(0, len(geo.routes.lanes), n)
    segment = rng.integers(0, 3, n)
    out = []
    for r, k in zip(routes, segment):
        lane = geo.routes.lanes[r][k]
        s = rng.uniform(0, lane.length)
        x, y = lane.position(s, rng.uniform(-1.5, 1.5))
        out.append((r, k, lane, x, y, lane.heading_at(s) + rng.uniform(-0.6, 0.6), rng.uniform(-2, 14)))
    return out


def test_parameters_are_highway_envs():
    p = IDMParameters()
    assert (p.acc_max, p.comfort_acc_max, p.comfort_acc_min) == (IDMVehicle.ACC_MAX, IDMVehicle.COMFORT_ACC_MAX,
                                                                 IDMVehicle.COMFORT_ACC_MIN)
    assert (p.distance_wanted, p.time_wanted, p.delta) == (IDMVehicle.DISTANCE_WANTED, IDMVehicle.TIME_WANTED,
                                                           IDMVehicle.DELTA)
    assert tuple(p.delta_range) == tuple(IDMVehicle.DELTA_RANGE)
    assert (p.tau_pursuit, p.kp_lateral, p.kp_heading, p.max_steering) == pytest.approx(
        (IDMVehicle.TAU_PURSUIT, IDMVehicle.KP_LATERAL, IDMVehicle.KP_HEADING, IDMVehicle.MAX_STEERING_ANGLE))
    assert not_zero(np.array([0.0, 1e-3, -1e-3, 0.5])).tolist() == [1e-2, 1e-2, -1e-2, 0.5]


def test_steering_matches_steering_control_on_every_kind_of_lane(geo, rng):
    road = Road(network=geo.network)
    states = states_on_routes(geo, rng, 400)
    ours = lane_steering(np.array([s[3] for s in states]), np.array([s[4] for s in states]),
                         np.array([s[5] for s in states]), np.array([s[6] for s in states]),
                         np.array([s[0] for s in states]), geo.routes.segments, ScenarioConfig().vehicle_length)
    reference = []
    for r, k, lane, x, y, heading, speed in states:
        vehicle = IDMVehicle(road, [x, y], heading, speed)
        reference.append(vehicle.steering_control(lane_index(geo.network, lane)))
    np.testing.assert_allclose(ours, reference, atol=1e-9)
    assert np.abs(ours).max() == pytest.approx(IDMVehicle.MAX_STEERING_ANGLE)  # the bound was reached too


def test_acceleration_matches_idm_with_and_without_a_front_vehicle(geo, rng):
    road = Road(network=geo.network)
    p = IDMParameters()
    n = 300
    rows = []
    for _ in range(n):
        r = rng.integers(0, len(geo.routes.lanes))
        lane = geo.routes.lanes[r][0]  # the entry lane: where queues form
        s = rng.uniform(0, lane.length - 30)
        ego = IDMVehicle(road, lane.position(s, 0.0), lane.heading_at(s), rng.uniform(-1, 14),
                         target_speed=rng.uniform(0, 12))
        ego.DELTA = rng.uniform(*p.delta_range)  # as randomize_behavior sets it, per driver
        ahead = rng.uniform(3, 30)
        front = IDMVehicle(road, lane.position(s + ahead, rng.uniform(-0.5, 0.5)),
                           lane.heading_at(s) + rng.uniform(-0.3, 0.3), rng.uniform(-1, 14))
        has_front = rng.random() < 0.8
        ego.lane, ego.lane_index = lane, lane_index(geo.network, lane)
        reference = np.clip(ego.acceleration(ego, front if has_front else None), -p.acc_max, p.acc_max)
        distance = ego.lane_distance_to(front) if has_front else np.nan
        rows.append((ego.speed, ego.target_speed, ego.DELTA, distance, front.speed, front.heading, ego.heading,
                     reference))
    a = np.array(rows)
    ours = idm_acceleration(*(a[:, i] for i in range(7)))
    np.testing.assert_allclose(ours, a[:, 7], rtol=1e-12, atol=1e-9)
    assert (np.abs(a[:, 7]) == p.acc_max).any() and (np.abs(a[:, 7]) < p.acc_max).any()
    assert np.isnan(a[:, 3]).any() and (a[:, 7][~np.isnan(a[:, 3])] < 0).any()  # both cases, braking included


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_front_vehicle_is_the_one_neighbour_vehicles_finds(geo, seed):
    """A crowded scene (60 vehicles on the routes' lanes, some absent): each one's front vehicle and the
    distance to it, against highway-env's Road.neighbour_vehicles on the lane it was placed on."""
    rng = np.random.default_rng(seed)
    cfg = ScenarioConfig()
    states = states_on_routes(geo, rng, 60)
    present = rng.random(60) < 0.9
    road = Road(network=geo.network)
    vehicles = [IDMVehicle(road, [x, y], heading, speed) for _, _, _, x, y, heading, speed in states]
    road.vehicles = [v for v, here in zip(vehicles, present) if here]
    x, y = np.array([s[3] for s in states]), np.array([s[4] for s in states])
    route, segment = np.array([s[0] for s in states]), np.array([s[1] for s in states])
    front, distance = np.empty(60, dtype=np.int64), np.empty(60)
    front_vehicles(x, y, present, route, segment, geo.routes.segments, cfg.lane_width, cfg.vehicle_length,
                   front, distance)
    found = 0
    for i, (_, _, lane, *_) in enumerate(states):
        if not present[i]:
            assert front[i] == -1 and np.isnan(distance[i])
            continue
        index = lane_index(geo.network, lane)
        reference, _ = road.neighbour_vehicles(vehicles[i], index)
        assert front[i] == (vehicles.index(reference) if reference is not None else -1), i
        if reference is not None:
            found += 1
            assert distance[i] == pytest.approx(vehicles[i].lane_distance_to(reference, lane), abs=1e-9)
    assert found >= 10  # the scene had queues to look into


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_yield_decisions_are_regulated_roads(geo, seed):
    """A scene of 40 drivers on every kind of lane, spread over the box: who yields, against highway-env's
    RegulatedRoad.enforce_road_rules (each vehicle's route given from the lane it is on)."""
    rng = np.random.default_rng(seed)
    cfg = ScenarioConfig()
    n = 40
    states = []
    for _ in range(n):  # near the box, close to the lane's heading, so that predictions cross
        r = int(rng.integers(0, len(geo.routes.lanes)))
        k = int(rng.choice([0, 1, 1, 2]))
        lane = geo.routes.lanes[r][k]
        s = rng.uniform(max(0.0, lane.length - 25) if k == 0 else 0.0, lane.length if k else lane.length - 1)
        x, y = lane.position(s, rng.uniform(-0.5, 0.5))
        states.append((r, k, lane, x, y, lane.heading_at(s) + rng.uniform(-0.1, 0.1), rng.uniform(0, 10)))
    road = RegulatedRoad(network=geo.network)
    vehicles = []
    for r, k, lane, x, y, heading, speed in states:
        v = IDMVehicle(road, [x, y], heading, speed, route=[lane_index(geo.network, ln)
                                                             for ln in geo.routes.lanes[r][k:]])
        v.lane, v.lane_index = lane, lane_index(geo.network, lane)
        vehicles.append(v)
    road.vehicles = vehicles
    road.enforce_road_rules()
    reference = np.array([getattr(v, "is_yielding", False) for v in vehicles])

    x, y = np.array([s[3] for s in states]), np.array([s[4] for s in states])
    heading, speed = np.array([s[5] for s in states]), np.array([s[6] for s in states])
    route, segment = np.array([s[0] for s in states]), np.array([s[1] for s in states])
    s_route = np.array([geo.routes.segments[r, k, 7] + lane.local_coordinates([x_, y_])[0]
                        for (r, k, lane, x_, y_, *_) in states])
    ours = np.empty(n, dtype=np.bool_)
    yielders(x, y, heading, speed, np.ones(n, dtype=np.bool_), route, s_route, geo.routes.segments,
             PREDICTION_TIMES, cfg.vehicle_length, cfg.vehicle_width, ours)
    np.testing.assert_array_equal(ours, reference)
    assert 0 < reference.sum() < n  # some yield, some do not


def test_conflict_test_keeps_highway_envs_corner_rule():
    """Two rectangles crossing like a plus sign with no corner, edge midpoint or centre of either inside the
    other: an exact overlap test says they intersect, highway-env's test says they do not, and so does ours."""
    a, b = ([0.0, 0.0], 0.0), ([2.0, 1.0], np.pi / 2)
    length, width = 5.0, 0.4  # rectangles of 7.5 x 0.36 m
    assert boxes_overlap(*a[0], a[1], *b[0], b[1], 0.75 * length, 0.45 * width)
    assert not utils.rotated_rectangles_intersect((a[0], 7.5, 0.36, a[1]), (b[0], 7.5, 0.36, b[1]))
    pose = lambda p: (np.full(1, p[0][0]), np.full(1, p[0][1]), np.full(1, p[1]))
    assert not conflict_possible(*pose(a), *pose(b), length, width)
    assert conflict_possible(*pose(a), *pose(([1.0, 0.0], 0.3)), length, width)  # a corner inside: yes


def test_conflict_test_is_highway_envs_on_random_poses(rng):
    """2,000 pairs of poses within a vehicle length, any headings: the same answers as highway-env's
    rotated_rectangles_intersect (its rotation by +heading included), which differ from an exact overlap test
    on some of them."""
    length, width = 5.0, 2.0
    differ = 0
    for _ in range(2000):
        a = rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi)
        b = a[0] + rng.uniform(-3.5, 3.5, 2), rng.uniform(-np.pi, np.pi)
        if np.hypot(*(b[0] - a[0])) > length:
            continue
        reference = utils.rotated_rectangles_intersect((a[0], 1.5 * length, 0.9 * width, a[1]),
                                                       (b[0], 1.5 * length, 0.9 * width, b[1]))
        pose = lambda p: (np.full(1, p[0][0]), np.full(1, p[0][1]), np.full(1, p[1]))
        assert conflict_possible(*pose(a), *pose(b), length, width) == reference
        differ += reference != boxes_overlap(*a[0], a[1], *b[0], b[1], 0.75 * length, 0.45 * width)
    assert differ > 0
