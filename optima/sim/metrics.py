"""The paper's 17 episode metrics (plus success_rate and right-of-way shares), accumulated per environment.

Definitions (docs/simulator.md repeats them with units). "Agent-steps" are the steps at which a vehicle's
agent acted; "in the conflict zone" means the vehicle's centre is inside the intersection box after the step.

- success: vehicles that arrived (count); success_rate: success / vehicles
- out_of_road: out-of-road events, i.e. agent-steps ending with a corner off the road (count)
- crash_vehicle: vehicle-steps in contact, one per agent per step however many others it touches, summed over
  the episode (the paper's unit, as its authors' code counts MetaDrive's per-step crash flag)
- crash_pairs: contacting pairs per step (at least one of them acting), summed over the episode
- crashed_vehicles: distinct vehicles with at least one contact in the episode
- timed_out: vehicles still driving when the horizon ends the episode
- reversing: agent-steps ending with the vehicle moving backwards (speed below 0), summed over the episode
- velocity_mean[_in_conflict_zone]: mean speed over agent-steps [m/s]
- acceleration[_in_conflict_zone]: mean |applied acceleration| over agent-steps [m/s^2]
- arrive_steps: mean policy steps from reset to arrival over arrived vehicles (NaN if none)
- episode_steps: policy steps of the episode
- mean_/max_conflict_zone_num: mean / max over steps of vehicles in the conflict zone
- conflict_zone_when_crash: mean vehicles in the conflict zone over steps with a crash event (NaN if none)
- front_end_distance[_in_conflict_zone]: mean over agent-steps of the nearest front-beam reading (normalized
  lidar, 1 = nothing within range)
- limited_lidar[_in_conflict_zone]: mean over agent-steps of the fraction of beams that see nothing
- pair_distance: mean over steps of the mean centre distance between vehicles present [m]
- right_of_way_<rule>: share of colliding pairs decided by each rule (NaN if no collision)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from optima.sim.rules import RULES

PAPER_METRICS = (
    "success", "out_of_road", "crash_vehicle", "velocity_mean", "velocity_mean_in_conflict_zone",
    "acceleration", "acceleration_in_conflict_zone", "arrive_steps", "episode_steps", "mean_conflict_zone_num",
    "max_conflict_zone_num", "conflict_zone_when_crash", "front_end_distance", "limited_lidar",
    "limited_lidar_in_conflict_zone", "front_end_distance_in_conflict_zone", "pair_distance",
)
SCENE_EXTRAS = ("success_rate", "crash_pairs", "crashed_vehicles", "timed_out", "reversing")
"""Our metrics beside the paper's that every experiment table shows"""
EXTRA_METRICS = SCENE_EXTRAS + tuple(f"right_of_way_{r}" for r in RULES)
ALL_METRICS = PAPER_METRICS + EXTRA_METRICS
TABLE_METRICS = PAPER_METRICS + SCENE_EXTRAS
UNITS = {"success": "vehicles", "out_of_road": "agent-steps", "crash_vehicle": "vehicle-steps",
         "velocity_mean": "m/s", "velocity_mean_in_conflict_zone": "m/s", "acceleration": "m/s²",
         "acceleration_in_conflict_zone": "m/s²", "arrive_steps": "steps", "episode_steps": "steps",
         "mean_conflict_zone_num": "vehicles", "max_conflict_zone_num": "vehicles",
         "conflict_zone_when_crash": "vehicles", "front_end_distance": "lidar/range", "limited_lidar": "fraction",
         "limited_lidar_in_conflict_zone": "fraction", "front_end_distance_in_conflict_zone": "lidar/range",
         "pair_distance": "m", "success_rate": "fraction", "crash_pairs": "pair-steps",
         "crashed_vehicles": "vehicles", "timed_out": "vehicles", "reversing": "agent-steps"}

BETTER = {"success": "higher", "out_of_road": "lower", "crash_vehicle": "lower", "velocity_mean": "higher",
          "velocity_mean_in_conflict_zone": "higher", "acceleration": "lower",
          "acceleration_in_conflict_zone": "lower", "arrive_steps": "lower", "episode_steps": "lower",
          "mean_conflict_zone_num": "lower", "max_conflict_zone_num": "lower", "conflict_zone_when_crash": "lower",
          "front_end_distance": "higher", "limited_lidar": "higher", "limited_lidar_in_conflict_zone": "higher",
          "front_end_distance_in_conflict_zone": "higher", "pair_distance": "higher", "success_rate": "higher",
          "crash_pairs": "lower", "crashed_vehicles": "lower", "timed_out": "lower", "reversing": "lower"}
"""Which value of each table metric is the better one (experiment tables bold it). Safety and efficiency read as
in the paper's text: more arrivals, speed and clearance, fewer crashes, steps and vehicles crowding the conflict
zone (the paper's Table III bolds the fewest, its Table IV the most; we keep one direction), and gentler
acceleration (the paper bolds the larger; comfort and energy favour the smaller)."""

_SUMS = ("success", "out_of_road", "crash_vehicle", "crash_pairs", "agent_steps", "speed", "acceleration", "front", "limited",
         "zone_agent_steps", "zone_speed", "zone_acceleration", "zone_front", "zone_limited", "arrive_steps",
         "steps", "zone_count", "zone_max", "crash_steps", "zone_count_at_crash", "pair_distance",
         "pair_steps", "timed_out", "reversing") + tuple(f"rule_{r}" for r in RULES)
_INDEX = {name: i for i, name in enumerate(_SUMS)}


class EpisodeMetrics:
    """Running sums for E environments; `finish(e)` returns env e's metrics and clears its sums."""

    def __init__(self, num_envs: int, num_vehicles: int):
        self.vehicles = np.full(num_envs, num_vehicles)
        """vehicles in each environment's episode (success_rate's denominator)"""
        self.sums = np.zeros((num_envs, len(_SUMS)))
        self.crashed = np.zeros((num_envs, num_vehicles), dtype=bool)

    def clear(self, env: int | None = None) -> None:
        """Start the sums of one environment (or all) afresh."""
        if env is None:
            self.sums[:] = 0.0
            self.crashed[:] = False
        else:
            self.sums[env] = 0.0
            self.crashed[env] = False

    def record_step(self, *, acted, speed, acceleration, in_zone, present, front, limited, in_contact,
                    crash_pairs, off_road, arrived_now, truncated_now, steps_now, distance, rule_counts) -> None:
        """Per-vehicle arrays [E, N] after the step (`acted` masks agent-steps; front/limited normalized);
        in_contact: the vehicle touched another during the step; truncated_now: the horizon cut it off;
        crash_pairs [E]: contacting pairs. One compiled pass (`_accumulate`), pinned to `record_step_reference`."""
        _accumulate(self.sums, self.crashed, acted, speed, acceleration, in_zone, present, front, limited,
                    in_contact, np.asarray(crash_pairs, dtype=np.float64), off_road, arrived_now, truncated_now,
                    np.asarray(steps_now, dtype=np.float64), distance, np.asarray(rule_counts, dtype=np.float64))

    def finish(self, env: int) -> dict[str, float]:
        s = dict(zip(_SUMS, self.sums[env]))
        crashed_vehicles = int(self.crashed[env].sum())
        self.clear(env)

        def ratio(num: float, den: float) -> float:
            return float(num / den) if den > 0 else float("nan")

        rule_total = sum(s[f"rule_{r}"] for r in RULES)
        out = {
            "success": s["success"], "out_of_road": s["out_of_road"], "crash_vehicle": s["crash_vehicle"],
            "velocity_mean": ratio(s["speed"], s["agent_steps"]),
            "velocity_mean_in_conflict_zone": ratio(s["zone_speed"], s["zone_agent_steps"]),
            "acceleration": ratio(s["acceleration"], s["agent_steps"]),
            "acceleration_in_conflict_zone": ratio(s["zone_acceleration"], s["zone_agent_steps"]),
            "arrive_steps": ratio(s["arrive_steps"], s["success"]),
            "episode_steps": s["steps"],
            "mean_conflict_zone_num": ratio(s["zone_count"], s["steps"]),
            "max_conflict_zone_num": s["zone_max"],
            "conflict_zone_when_crash": ratio(s["zone_count_at_crash"], s["crash_steps"]),
            "front_end_distance": ratio(s["front"], s["agent_steps"]),
            "limited_lidar": ratio(s["limited"], s["agent_steps"]),
            "limited_lidar_in_conflict_zone": ratio(s["zone_limited"], s["zone_agent_steps"]),
            "front_end_distance_in_conflict_zone": ratio(s["zone_front"], s["zone_agent_steps"]),
            "pair_distance": ratio(s["pair_distance"], s["pair_steps"]),
            "success_rate": s["success"] / max(int(self.vehicles[env]), 1),
            "crash_pairs": s["crash_pairs"], "crashed_vehicles": crashed_vehicles, "timed_out": s["timed_out"],
            "reversing": s["reversing"],
        }
        out.update({f"right_of_way_{r}": ratio(s[f"rule_{r}"], rule_total) for r in RULES})
        return {k: float(v) for k, v in out.items()}



def record_step_reference(sums: np.ndarray, crashed: np.ndarray, *, acted, speed, acceleration, in_zone, present,
                          front, limited, in_contact, crash_pairs, off_road, arrived_now, truncated_now, steps_now,
                          distance, rule_counts) -> None:
    """The definition `EpisodeMetrics.record_step` compiles, in numpy over [E, N] (tests pin the kernel to it):
    each step's increments of the running sums `sums` [E, len(_SUMS)] and `crashed` [E, N]."""
    def add(name: str, value) -> None:
        sums[:, _INDEX[name]] += value

    zone = acted & in_zone
    add("success", (arrived_now & acted).sum(1))
    add("out_of_road", (off_road & acted).sum(1))
    add("timed_out", (truncated_now & acted).sum(1))
    add("reversing", (acted & (speed < 0)).sum(1))
    touched = in_contact & acted
    events = touched.sum(1)
    add("crash_vehicle", events)
    add("crash_pairs", crash_pairs)
    crashed |= touched
    add("agent_steps", acted.sum(1))
    add("speed", np.where(acted, speed, 0).sum(1))
    add("acceleration", np.where(acted, np.abs(acceleration), 0).sum(1))
    add("front", np.where(acted, front, 0).sum(1))
    add("limited", np.where(acted, limited, 0).sum(1))
    add("zone_agent_steps", zone.sum(1))
    add("zone_speed", np.where(zone, speed, 0).sum(1))
    add("zone_acceleration", np.where(zone, np.abs(acceleration), 0).sum(1))
    add("zone_front", np.where(zone, front, 0).sum(1))
    add("zone_limited", np.where(zone, limited, 0).sum(1))
    add("arrive_steps", np.where(arrived_now & acted, steps_now[:, None], 0).sum(1))
    add("steps", 1)
    zone_count = (present & in_zone).sum(1)
    add("zone_count", zone_count)
    idx = _INDEX["zone_max"]
    sums[:, idx] = np.maximum(sums[:, idx], zone_count)
    crash_step = events > 0
    add("crash_steps", crash_step)
    add("zone_count_at_crash", np.where(crash_step, zone_count, 0))
    pair_mask = present[:, :, None] & present[:, None, :] & ~np.eye(present.shape[1], dtype=bool)
    pairs = pair_mask.sum((1, 2))
    mean_dist = np.where(pair_mask, distance, 0).sum((1, 2)) / np.maximum(pairs, 1)
    add("pair_distance", np.where(pairs > 0, mean_dist, 0))
    add("pair_steps", pairs > 0)
    for r, name in enumerate(RULES):
        add(f"rule_{name}", rule_counts[:, r])


_KINEMATICS = ("agent_steps", "speed", "acceleration", "front", "limited")
"""the sums kept twice, over agent-steps and over agent-steps in the zone (zone_ + each), in this order"""
_ALL, _ZONE = _INDEX["agent_steps"], _INDEX["zone_agent_steps"]
assert [_INDEX[k] for k in _KINEMATICS] == list(range(_ALL, _ALL + 5))
assert [_INDEX["zone_" + k] for k in _KINEMATICS] == list(range(_ZONE, _ZONE + 5))
(_SUCCESS, _OUT_OF_ROAD, _CRASH_VEHICLE, _CRASH_PAIRS, _ARRIVE_STEPS, _STEPS, _ZONE_COUNT, _ZONE_MAX, _CRASH_STEPS,
 _ZONE_COUNT_AT_CRASH, _PAIR_DISTANCE, _PAIR_STEPS, _TIMED_OUT, _REVERSING) = (
    _INDEX[k] for k in ("success", "out_of_road", "crash_vehicle", "crash_pairs", "arrive_steps", "steps",
                        "zone_count", "zone_max", "crash_steps", "zone_count_at_crash", "pair_distance",
                        "pair_steps", "timed_out", "reversing"))
_RULE0 = _INDEX[f"rule_{RULES[0]}"]
assert [_INDEX[f"rule_{r}"] for r in RULES] == list(range(_RULE0, _RULE0 + len(RULES)))


@njit(cache=True, inline="always")
def _add_kinematics(row, at, speed, acceleration, front, limited):
    """One agent-step into the five _KINEMATICS sums from column `at`."""
    row[at] += 1
    row[at + 1] += speed
    row[at + 2] += abs(acceleration)
    row[at + 3] += front
    row[at + 4] += limited


@njit(cache=True)
def _accumulate(sums, crashed, acted, speed, acceleration, in_zone, present, front, limited, in_contact,
                crash_pairs, off_road, arrived_now, truncated_now, steps_now, distance, rule_counts):
    """record_step_reference in one pass over each environment's vehicles and their pairs."""
    num_envs, num_vehicles = acted.shape
    for e in range(num_envs):
        row = sums[e]
        events, zone_count, pairs, distance_sum = 0, 0, 0, 0.0
        for i in range(num_vehicles):
            if present[e, i]:
                zone_count += in_zone[e, i]
                for j in range(num_vehicles):
                    if j != i and present[e, j]:
                        pairs += 1
                        distance_sum += distance[e, i, j]
            if not acted[e, i]:
                continue
            touched = in_contact[e, i]
            crashed[e, i] |= touched
            events += touched
            row[_SUCCESS] += arrived_now[e, i]
            row[_OUT_OF_ROAD] += off_road[e, i]
            _add_kinematics(row, _ALL, speed[e, i], acceleration[e, i], front[e, i], limited[e, i])
            if in_zone[e, i]:
                _add_kinematics(row, _ZONE, speed[e, i], acceleration[e, i], front[e, i], limited[e, i])
            if arrived_now[e, i]:
                row[_ARRIVE_STEPS] += steps_now[e]
            row[_TIMED_OUT] += truncated_now[e, i]
            row[_REVERSING] += speed[e, i] < 0
        row[_CRASH_VEHICLE] += events
        row[_CRASH_PAIRS] += crash_pairs[e]
        row[_STEPS] += 1
        row[_ZONE_COUNT] += zone_count
        row[_ZONE_MAX] = max(row[_ZONE_MAX], zone_count)
        if events > 0:
            row[_CRASH_STEPS] += 1
            row[_ZONE_COUNT_AT_CRASH] += zone_count
        if pairs > 0:
            row[_PAIR_DISTANCE] += distance_sum / pairs
            row[_PAIR_STEPS] += 1
        for r in range(rule_counts.shape[1]):
            row[_RULE0 + r] += rule_counts[e, r]

CLASSES = ("cav", "human")
"""The classes of a scene with human drivers: the policy's vehicles, and the humans"""


def class_pairs(names: tuple[str, ...]) -> tuple[tuple[int, int], ...]:
    """Every unordered pair of classes, each with itself first: (0, 0), (0, 1), ... (1, 1), ..."""
    return tuple((a, b) for a in range(len(names)) for b in range(a, len(names)))


class ClassMetrics:
    """Mixed traffic: every metric again per class of vehicle, as `<class>_<metric>` (the classes: the CAVs
    and the humans, or the groups of several policies and the humans), and the contacting pairs per step
    between and within the classes (`crash_pairs_<class>_<class>`), beside the scene's metrics over every
    vehicle. `labels` [E, N] give each slot's class, -1 for none."""

    def __init__(self, num_envs: int, num_vehicles: int, names: tuple[str, ...] = CLASSES):
        self.names = tuple(names)
        self.of = [EpisodeMetrics(num_envs, num_vehicles) for _ in self.names]
        self.pair_index = class_pairs(self.names)
        self.pairs = np.zeros((num_envs, len(self.pair_index)))

    def clear(self, env: int | None = None) -> None:
        for m in self.of:
            m.clear(env)
        self.pairs[slice(None) if env is None else env] = 0.0

    def start(self, env: int, labels: np.ndarray, spawned: np.ndarray) -> None:
        """Env `env`'s episode begins with these classes [N] among its spawned vehicles [N]."""
        self.clear(env)
        for c, m in enumerate(self.of):
            m.vehicles[env] = int((spawned & (labels == c)).sum())

    def record_step(self, labels: np.ndarray, contact: np.ndarray, **step) -> None:
        """EpisodeMetrics.record_step's arrays, each slot's class [E, N] and who touches whom [E, N, N]."""
        upper = np.triu(contact, 1)
        li, lj = labels[:, :, None], labels[:, None, :]
        pairs = np.stack([(upper & (((li == a) & (lj == b)) | ((li == b) & (lj == a)))).sum((1, 2))
                          for a, b in self.pair_index], 1)
        self.pairs += pairs
        per_vehicle = ("acted", "in_contact", "off_road", "arrived_now", "truncated_now")
        for c, metrics in enumerate(self.of):
            mask = labels == c
            masked = {k: (v & mask if k in per_vehicle else v) for k, v in step.items()}
            masked["present"] = step["present"] & mask  # the class's vehicles in the zone and in pair distances
            masked["crash_pairs"] = pairs[:, [k for k, ab in enumerate(self.pair_index) if c in ab]].sum(1)
            metrics.record_step(**masked)

    def finish(self, env: int) -> dict[str, float]:
        out = {f"{name}_{k}": v for name, m in zip(self.names, self.of) for k, v in m.finish(env).items()}
        out.update({f"crash_pairs_{self.names[a]}_{self.names[b]}": float(self.pairs[env, k])
                    for k, (a, b) in enumerate(self.pair_index)})
        self.pairs[env] = 0.0
        return out
