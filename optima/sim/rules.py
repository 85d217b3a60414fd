"""Right-of-way: who is at fault in a collision, from written traffic rules.

Rules are tried in order (by default this one; `scenario.right_of_way_rules` sets another, or leaves rules out);
the first that decides a pair wins (docs/simulator.md has the table):

1. rear_end     - headings within 45 degrees and lateral overlap: the follower is at fault.
2. off_route    - exactly one of the two is outside its lane (|lateral| > lane_width / 2 + margin) or
                  reversing: that one is at fault.
3. first_in_zone - the vehicle that entered the conflict zone later is at fault (one that has not entered
                  counts as latest).
4. left_turn_yields - a left-turning vehicle against oncoming traffic (entry arms opposite, the other not
                  turning left) is at fault.
5. yield_to_right - the vehicle that has the other's approach on its right is at fault.
6. undetermined - nothing decided: both share the fault (each pays the plain crash penalty).
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import Callable

import numpy as np

from optima.sim.config import RightOfWayRule
from optima.sim.geometry import TURN_LEFT

DEFAULT_ORDER: tuple[str, ...] = typing.get_args(RightOfWayRule)
RULES = DEFAULT_ORDER + ("undetermined",)
REAR_END, OFF_ROUTE, FIRST_IN_ZONE, LEFT_TURN_YIELDS, YIELD_TO_RIGHT, UNDETERMINED = range(len(RULES))
REAR_END_MAX_ANGLE = np.pi / 4
OFF_ROUTE_MARGIN = 0.5  # metres beyond the lane edge before a vehicle counts as having left its lane


@dataclass(frozen=True)
class PairState:
    """What the rules read about the two vehicles of each colliding pair (arrays [P], a = first, b = second)."""

    xa: np.ndarray
    ya: np.ndarray
    ha: np.ndarray
    xb: np.ndarray
    yb: np.ndarray
    hb: np.ndarray
    lateral_a: np.ndarray
    lateral_b: np.ndarray
    speed_a: np.ndarray
    speed_b: np.ndarray
    zone_entry_a: np.ndarray  # step the vehicle entered the conflict zone, inf if never
    zone_entry_b: np.ndarray
    arm_a: np.ndarray
    arm_b: np.ndarray
    turn_a: np.ndarray
    turn_b: np.ndarray


Verdict = tuple[np.ndarray, np.ndarray]  # (the rule decides this pair, a is at fault where it does)


def _rear_end(p: PairState, lane_width: float, vehicle_width: float) -> Verdict:
    """Aligned headings and lateral overlap: the one behind along the mean heading is at fault."""
    dh = np.angle(np.exp(1j * (p.ha - p.hb)))
    mean_h = p.hb + dh / 2
    ux, uy = np.cos(mean_h), np.sin(mean_h)
    lon = (p.xb - p.xa) * ux + (p.yb - p.ya) * uy
    lat = -(p.xb - p.xa) * uy + (p.yb - p.ya) * ux
    aligned = (np.abs(dh) < REAR_END_MAX_ANGLE) & (np.abs(lat) < 0.75 * vehicle_width)
    return aligned & (lon != 0), lon > 0


def _off_route(p: PairState, lane_width: float, vehicle_width: float) -> Verdict:
    limit = lane_width / 2 + OFF_ROUTE_MARGIN
    off_a = (np.abs(p.lateral_a) > limit) | (p.speed_a < 0)
    off_b = (np.abs(p.lateral_b) > limit) | (p.speed_b < 0)
    return off_a != off_b, off_a


def _first_in_zone(p: PairState, lane_width: float, vehicle_width: float) -> Verdict:
    return p.zone_entry_a != p.zone_entry_b, p.zone_entry_a > p.zone_entry_b


def _left_turn_yields(p: PairState, lane_width: float, vehicle_width: float) -> Verdict:
    opposite = (p.arm_a - p.arm_b) % 4 == 2
    left_a, left_b = p.turn_a == TURN_LEFT, p.turn_b == TURN_LEFT
    return opposite & (left_a != left_b), left_a


def _yield_to_right(p: PairState, lane_width: float, vehicle_width: float) -> Verdict:
    """Arm k + 1 lies to the right of a vehicle entering from arm k."""
    b_on_right_of_a = (p.arm_b - p.arm_a) % 4 == 1
    a_on_right_of_b = (p.arm_a - p.arm_b) % 4 == 1
    return b_on_right_of_a | a_on_right_of_b, b_on_right_of_a


RULE_TESTS: dict[str, Callable[[PairState, float, float], Verdict]] = {
    "rear_end": _rear_end, "off_route": _off_route, "first_in_zone": _first_in_zone,
    "left_turn_yields": _left_turn_yields, "yield_to_right": _yield_to_right}


def assign_fault(p: PairState, lane_width: float, vehicle_width: float,
                 order: tuple[str, ...] = DEFAULT_ORDER) -> tuple[np.ndarray, np.ndarray]:
    """Returns (fault, rule) per pair: fault 0 = a at fault, 1 = b at fault, -1 = shared; `order` names the
    rules tried, first to last (`scenario.right_of_way_rules`)."""
    n = p.xa.shape[0]
    fault = np.full(n, -1, dtype=np.int64)
    rule = np.full(n, UNDETERMINED, dtype=np.int64)
    open_ = np.ones(n, dtype=bool)
    for name in order:
        decides, a_at_fault = RULE_TESTS[name](p, lane_width, vehicle_width)
        take = open_ & decides
        fault[take] = np.where(a_at_fault[take], 0, 1)
        rule[take] = RULES.index(name)
        open_[take] = False
    return fault, rule
