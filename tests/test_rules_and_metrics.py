"""Right-of-way rules on hand-built scenes, and the episode metrics against hand-computed values."""

import math

import numpy as np
import pytest

from optima.sim.core import IntersectionVecEnv
from optima.sim.geometry import TURN_LEFT, TURN_STRAIGHT
from optima.sim.metrics import _SUMS, PAPER_METRICS, EpisodeMetrics, record_step_reference
from optima.sim.obs import NEIGHBOUR_FEATURES
from optima.configtools import ConfigError
from optima.sim.config import ScenarioConfig
from optima.sim.rules import (DEFAULT_ORDER, FIRST_IN_ZONE, LEFT_TURN_YIELDS, OFF_ROUTE, REAR_END, RULE_TESTS,
                              RULES, UNDETERMINED, YIELD_TO_RIGHT, PairState, assign_fault)
from conftest import route_id
from test_lidar import slow_lidar

NORTH, EAST, SOUTH, WEST = math.pi / 2, 0.0, -math.pi / 2, math.pi


def pair(a: dict, b: dict) -> PairState:
    base = dict(x=0.0, y=0.0, h=NORTH, lateral=0.0, speed=5.0, zone_entry=np.inf, arm=0, turn=TURN_STRAIGHT)
    a, b = {**base, **a}, {**base, **b}
    arr = lambda v: np.array([v])
    return PairState(xa=arr(a["x"]), ya=arr(a["y"]), ha=arr(a["h"]), xb=arr(b["x"]), yb=arr(b["y"]), hb=arr(b["h"]),
                     lateral_a=arr(a["lateral"]), lateral_b=arr(b["lateral"]), speed_a=arr(a["speed"]),
                     speed_b=arr(b["speed"]), zone_entry_a=arr(a["zone_entry"]), zone_entry_b=arr(b["zone_entry"]),
                     arm_a=arr(a["arm"]), arm_b=arr(b["arm"]), turn_a=arr(a["turn"]), turn_b=arr(b["turn"]))


CASES = {
    # follower (a, behind) drives into the leader's rear
    "rear_end": (dict(y=-4.0), dict(y=0.0), 0, REAR_END),
    "rear_end_reversed_roles": (dict(y=0.0), dict(y=-4.0), 1, REAR_END),
    # b left its lane by 3 m while a crossed from the east; both in the zone at the same step
    "off_route": (dict(x=0.0, h=WEST, arm=1, zone_entry=3), dict(x=2.0, y=-2.0, lateral=3.0, zone_entry=3), 1,
                  OFF_ROUTE),
    "reversing_is_off_route": (dict(h=WEST, arm=1, speed=-1.0), dict(x=2.0, y=-2.0), 0, OFF_ROUTE),
    # crossing paths: a entered the zone at step 3, b at step 5 -> b must yield
    "first_in_zone": (dict(h=WEST, arm=1, zone_entry=3), dict(x=2.0, y=-2.0, zone_entry=5), 1, FIRST_IN_ZONE),
    # a turns left from the south, b comes straight from the north; same entry step
    "left_turn_yields": (dict(turn=TURN_LEFT, zone_entry=4, h=NORTH + 0.6), dict(x=1.0, y=2.0, h=SOUTH, arm=2,
                                                                                zone_entry=4), 0, LEFT_TURN_YIELDS),
    # a from the south, b from the east (a's right); both straight, same entry step
    "yield_to_right": (dict(zone_entry=2), dict(x=2.0, y=2.0, h=WEST, arm=1, zone_entry=2), 0, YIELD_TO_RIGHT),
    "yield_to_right_other_side": (dict(x=2.0, y=2.0, h=WEST, arm=1, zone_entry=2), dict(zone_entry=2), 1,
                                  YIELD_TO_RIGHT),
    # two left turners from opposite arms, same entry step: no rule separates them
    "undetermined": (dict(turn=TURN_LEFT, h=EAST, zone_entry=1), dict(x=1.0, y=3.0, h=SOUTH, arm=2, turn=TURN_LEFT,
                                                                     zone_entry=1), -1, UNDETERMINED),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_rule_table(name):
    a, b, fault, rule = CASES[name]
    got_fault, got_rule = assign_fault(pair(a, b), lane_width=3.5, vehicle_width=2.0)
    assert (int(got_fault[0]), int(got_rule[0])) == (fault, rule)


def test_the_rules_are_declared_once_in_their_default_order():
    assert tuple(RULE_TESTS) == DEFAULT_ORDER == ScenarioConfig().right_of_way_rules == RULES[:-1]


# a from the south entered the zone first (step 3); b comes from the east, a's right, at step 5
RACE = (dict(zone_entry=3), dict(x=2.0, y=2.0, h=WEST, arm=1, zone_entry=5))


@pytest.mark.parametrize("order, fault, rule", [
    (DEFAULT_ORDER, 1, FIRST_IN_ZONE),  # the later entrant is at fault
    (("rear_end", "off_route", "left_turn_yields", "yield_to_right", "first_in_zone"), 0, YIELD_TO_RIGHT),
    (("first_in_zone",), 1, FIRST_IN_ZONE),
    (("rear_end", "off_route"), -1, UNDETERMINED),  # the rules left out never decide
    ((), -1, UNDETERMINED),
])
def test_rule_order_decides_a_race_into_the_box(order, fault, rule):
    got_fault, got_rule = assign_fault(pair(*RACE), lane_width=3.5, vehicle_width=2.0, order=order)
    assert (int(got_fault[0]), int(got_rule[0])) == (fault, rule)


@pytest.mark.parametrize("rules, message", [
    (["first_in_zone", "yield_to_right", "first_in_zone"], "right_of_way_rules names a rule twice"),
    (["yield_to_left"], "right_of_way_rules"),
])
def test_bad_rule_orders_name_the_key(rules, message):
    with pytest.raises(ConfigError, match=message):
        ScenarioConfig().replace(right_of_way_rules=rules)


@pytest.mark.parametrize("order, rear_end, undetermined", [(DEFAULT_ORDER, 0.5, 0.5), (("off_route",), 0.0, 1.0)])
def test_rule_shares_are_metrics(geo, order, rear_end, undetermined):
    env = IntersectionVecEnv(num_envs=1, num_vehicles=4, horizon=1, right_of_way_rules=order)
    env.reset(seed=0)
    r = route_id(env.geo, 0, 1, "straight")
    # a rear-end pair and a side-by-side pair (same arm, both in lane, no zone entry): undetermined
    env.place(0, x=[5.25, 5.25, -30.0, -30.0], y=[-40.0, -36.0, 5.25, 3.25], heading=[NORTH, NORTH, EAST, EAST],
              speed=0.0, route=[r, r, route_id(env.geo, 3, 1, "straight"), route_id(env.geo, 3, 0, "straight")])
    res = env.step(np.zeros((1, 4, 2)))
    m = res.episode_metrics[0]
    assert (m["right_of_way_rear_end"], m["right_of_way_undetermined"]) == (rear_end, undetermined)


def test_metrics_by_hand(geo):
    env = IntersectionVecEnv(num_envs=1, num_vehicles=2, horizon=2)
    env.reset(seed=0)
    r = route_id(env.geo, 0, 0, "straight")
    r1 = route_id(env.geo, 0, 1, "straight")
    # A in the conflict zone at 5 m/s, B on the approach at 10 m/s; no acceleration, no contact
    env.place(0, x=[1.75, 5.25], y=[0.0, -40.0], heading=NORTH, speed=[5.0, 10.0], route=[r, r1])
    env.step(np.zeros((1, 2, 2)))
    res = env.step(np.zeros((1, 2, 2)))
    m = res.episode_metrics[0]
    assert set(PAPER_METRICS) <= set(m)
    a_y, b_y = np.array([0.5, 1.0]), np.array([-39.0, -38.0])
    expected_pair = np.mean(np.hypot(3.5, a_y - b_y))
    lidar = {k: [slow_lidar(x, y, NORTH, [(ox, oy, NORTH)], 5.0, 2.0, 72, 50.0) / 50.0
                 for (x, y), (ox, oy) in (((1.75, ay), (5.25, by)), ((5.25, by), (1.75, ay)))]
             for k, (ay, by) in enumerate(zip(a_y, b_y))}
    front = np.r_[0:5, 67:72]
    front_vals = [lidar[k][v][front].min() for k in range(2) for v in range(2)]
    limited_vals = [np.mean(lidar[k][v] >= 1.0) for k in range(2) for v in range(2)]
    expected = {
        "success": 0, "out_of_road": 0, "crash_vehicle": 0, "velocity_mean": 7.5,
        "velocity_mean_in_conflict_zone": 5.0, "acceleration": 0.0, "acceleration_in_conflict_zone": 0.0,
        "episode_steps": 2, "mean_conflict_zone_num": 1.0, "max_conflict_zone_num": 1.0,
        "pair_distance": expected_pair, "front_end_distance": np.mean(front_vals),
        "limited_lidar": np.mean(limited_vals),
        "front_end_distance_in_conflict_zone": np.mean([lidar[k][0][front].min() for k in range(2)]),
        "limited_lidar_in_conflict_zone": np.mean([np.mean(lidar[k][0] >= 1.0) for k in range(2)]),
        "timed_out": 2, "reversing": 0,
    }
    for key, value in expected.items():
        assert m[key] == pytest.approx(value, abs=1e-6), key
    assert math.isnan(m["arrive_steps"]) and math.isnan(m["conflict_zone_when_crash"])
    assert front_vals[1] < 1.0  # B sees A ahead: the front-distance metric is exercised


def test_every_vehicle_arrives_leaves_the_road_or_times_out():
    """With leaving the road terminal and rigid contacts (no vehicle crashes out), each spawned vehicle ends its
    episode one way: success + out_of_road + timed_out = vehicles, and each way occurs."""
    env = IntersectionVecEnv(num_envs=4, num_vehicles=12, horizon=120, out_of_road_terminal=True)
    env.reset(seed=3)
    totals, episodes = np.zeros(3), 0
    while episodes < env.num_envs:  # straight ahead at half throttle: turners leave the road, queues run late
        res = env.step(np.tile([0.0, 0.5], (env.num_envs, env.num_vehicles, 1)))
        for m in res.episode_metrics.values():
            assert m["success"] + m["out_of_road"] + m["timed_out"] == 12, m
            totals += [m["success"], m["out_of_road"], m["timed_out"]]
            episodes += 1
    assert (totals > 0).all(), totals


def test_conflict_zone_when_crash_and_crash_count(geo):
    env = IntersectionVecEnv(num_envs=1, num_vehicles=3, horizon=1)
    env.reset(seed=0)
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[5.25, 5.25, 1.75], y=[0.0, 3.0, -60.0], heading=NORTH, speed=0.0, route=r)
    m = env.step(np.zeros((1, 3, 2))).episode_metrics[0]
    assert m["crash_vehicle"] == 2 and m["conflict_zone_when_crash"] == 2.0


ROUTES_FIRST = ("rear_end", "off_route", "left_turn_yields", "yield_to_right", "first_in_zone")


@pytest.mark.parametrize("b_x, order, a_sees", [
    (10.0, DEFAULT_ORDER, 1.0),  # both in the box since the start: b comes from a's right, a yields
    (16.0, DEFAULT_ORDER, -1.0),  # a is in the box, b not yet: b entered later, b yields
    (16.0, ROUTES_FIRST, 1.0),  # the routes first: a yields to its right whoever is in the box
])
def test_observed_priority_is_what_the_rules_would_say_if_the_two_touched_now(geo, b_x, order, a_sees):
    """a from the south, b from the east (a's right), both going straight: each one's neighbour feature
    `priority` is +1 where it would be at fault, -1 where the other would, as the configured rule order says."""
    env = IntersectionVecEnv(num_envs=1, num_vehicles=2, horizon=5, observe_priority=True, right_of_way_rules=order)
    assert env.neighbour_shape == (6, len(NEIGHBOUR_FEATURES) + 1)
    res = env.place(0, x=[1.75, b_x], y=[-10.0, 1.75], heading=[NORTH, WEST], speed=0.0,
                    route=[route_id(env.geo, 0, 0, "straight"), route_id(env.geo, 1, 0, "straight")])
    priority = res.neighbours[0, :, :, -1]
    assert list(res.neighbour_index[0, :, 0]) == [1, 0]  # each the other's nearest
    assert (priority[0, 0], priority[1, 0]) == (a_sees, -a_sees)
    assert not priority[:, 1:].any()  # no neighbour in the other slots: 0
    without = IntersectionVecEnv(num_envs=1, num_vehicles=2, horizon=5, right_of_way_rules=order)
    kinematic = without.place(0, x=[1.75, b_x], y=[-10.0, 1.75], heading=[NORTH, WEST], speed=0.0,
                              route=[route_id(env.geo, 0, 0, "straight"), route_id(env.geo, 1, 0, "straight")])
    np.testing.assert_array_equal(res.neighbours[..., :-1], kinematic.neighbours)


def random_step(rng: np.random.Generator, envs: int, vehicles: int) -> dict:
    """One step's record_step arrays with every flag mixed: absent, present, acting, arriving, touching."""
    present = rng.random((envs, vehicles)) < 0.8
    acted = present & (rng.random((envs, vehicles)) < 0.8)
    flag = lambda p: rng.random((envs, vehicles)) < p
    distance = rng.uniform(0.0, 80.0, (envs, vehicles, vehicles))
    distance[~(present[:, :, None] & present[:, None, :])] = np.inf  # absent vehicles are at no distance
    return dict(acted=acted, speed=rng.normal(3.0, 4.0, (envs, vehicles)),
                acceleration=rng.normal(0.0, 2.0, (envs, vehicles)), in_zone=flag(0.4) & present, present=present,
                front=rng.random((envs, vehicles)), limited=rng.random((envs, vehicles)), in_contact=flag(0.2),
                crash_pairs=rng.integers(0, 4, envs), off_road=flag(0.05), arrived_now=flag(0.05),
                truncated_now=flag(0.02), steps_now=rng.integers(1, 1000, envs), distance=distance,
                rule_counts=rng.integers(0, 3, (envs, len(RULES))).astype(float))


def test_the_compiled_metrics_equal_their_numpy_reference():
    """EpisodeMetrics' one-pass kernel against record_step_reference, column by column, over many steps (the
    zone_max column is a running maximum, the others sums)."""
    rng = np.random.default_rng(7)
    for envs, vehicles in ((1, 1), (3, 7), (8, 40)):
        metrics = EpisodeMetrics(envs, vehicles)
        sums, crashed = np.zeros_like(metrics.sums), np.zeros_like(metrics.crashed)
        for _ in range(25):
            step = random_step(rng, envs, vehicles)
            metrics.record_step(**step)
            record_step_reference(sums, crashed, **step)
        for k, name in enumerate(_SUMS):
            np.testing.assert_allclose(metrics.sums[:, k], sums[:, k], rtol=1e-12, atol=1e-9, err_msg=name)
        np.testing.assert_array_equal(metrics.crashed, crashed)
        if vehicles > 1:  # the draws reached the pair and crash columns
            assert (sums[:, _SUMS.index("pair_steps")] > 0).all() and (sums[:, _SUMS.index("crash_steps")] > 0).all()
