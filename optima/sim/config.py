"""The scenario's config: road, vehicles, dynamics, sensing, rewards. The simulator's own section, importable
without the rest of OPTIMA's config (which composes it as `scenario`)."""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass
from typing import Any, Literal

from optima.configtools import ConfigError, In, check_types, from_dict, to_dict

CRASH_MODES = ("rigid", "continue", "stop", "remove")
RightOfWayRule = Literal["rear_end", "off_route", "first_in_zone", "left_turn_yields", "yield_to_right"]
"""the right-of-way rules (optima/sim/rules.py), in their default order"""


@dataclass(frozen=True)
class ScenarioConfig:
    """The `intersection-40` scenario: road, vehicles, dynamics, sensing, rewards."""

    num_vehicles: In[int, 1, 200] = 40
    """controlled vehicles per episode, all present at reset"""
    lane_width: In[float, 0, 10, 'open'] = 3.5
    """lane width [m]"""
    lanes_per_direction: In[int, 1, 8] = 2
    """lanes per travel direction on every arm (left lane: left/straight, right lane: right/straight)"""
    corner_radius: In[float, 0, 100, 'open'] = 7.0
    """radius of the kerb return at each corner of the intersection box [m]. The right turn runs at this +
    lane_width / 2 (8.75 m, above a passenger-car design vehicle's 7.3 m minimum turning radius), so the kinematic
    bicycle's rear inner corner, which swings about 1.5 m inside its centre's path at the slip angle a tight
    turn needs, clears the kerb; at the earlier 5 m it clips it on every right turn (docs/simulator.md)"""
    approach_length: In[float, 0, 1000, 'open'] = 70.0
    """length of each approach (entry) lane up to the intersection box [m]"""
    exit_length: In[float, 0, 1000, 'open'] = 60.0
    """length of each exit lane after the intersection box [m]"""
    arrival_zone: In[float, 0, 1000, 'open'] = 10.0
    """a vehicle arrives when within this distance of the end of its exit lane [m]"""
    vehicles_per_lane: In[int, 1, 50] = 5
    """spawn slots used per entry lane; num_vehicles must fit in lanes x this"""
    spawn_first_gap: In[float, 0, 1000] = 6.0
    """distance from the intersection box to the first spawn slot's centre [m]"""
    spawn_spacing: In[float, 0, 1000, 'open'] = 10.0
    """nominal centre-to-centre spacing of spawn slots on a lane [m]"""
    spawn_jitter: In[float, 0, 100] = 1.0
    """uniform longitudinal jitter of each spawn slot, +-this [m] (spacing - 2 jitter >= 8 m)"""
    initial_speed: In[tuple[float, float], -100, 100] = (4.0, 8.0)
    """initial speed drawn uniformly from this range [m/s]"""
    vehicle_length: In[float, 0, 50, 'open'] = 5.0
    """vehicle length [m] (highway-env Vehicle.LENGTH)"""
    vehicle_width: In[float, 0, 20, 'open'] = 2.0
    """vehicle width [m] (highway-env Vehicle.WIDTH)"""
    max_steering: In[float, 0, math.pi / 2, 'open'] = math.pi / 4
    """steering angle at action 1 [rad]"""
    max_acceleration: In[float, 0, 100, 'open'] = 5.0
    """largest acceleration [m/s^2]: throttle 1's (throttle acceleration) or the speed controller's cap
    (throttle target_speed); negative throttle brakes, then reverses below 0 m/s"""
    throttle: Literal["acceleration", "target_speed", "signed_speed"] = "acceleration"
    """what the throttle action sets. acceleration: throttle x max_acceleration (highway-env's ContinuousAction);
    target_speed: a target speed, throttle -1..1 mapped linearly onto min_speed..max_speed, which highway-env's
    speed controller (ControlledVehicle.speed_control, gain speed_gain) follows at most max_acceleration;
    signed_speed: the same controller, throttle 0..1 onto 0..max_speed and -1..0 onto min_speed..0, so
    throttle 0 (an untrained policy's mean) stands still. Noise on a target speed is mean-reverting; noise on
    an acceleration integrates into a random walk of the speed, so a queued vehicle cannot hold still"""
    speed_gain: In[float, 0, 1000, 'open'] = 1 / 0.6
    """throttle target_speed: acceleration per m/s of speed error [1/s] (highway-env's KP_A)"""
    max_speed: In[float, 0, 100, 'open'] = 15.0
    """speed cap [m/s], applied as highway-env's clip_actions does"""
    min_speed: In[float, -100, 0] = -5.0
    """reverse speed cap [m/s] (negative)"""
    policy_frequency: In[float, 0, 1000, 'open'] = 10.0
    """policy decisions per second [Hz]"""
    physics_substeps: In[int, 1, 100] = 2
    """kinematic integration sub-steps per policy step"""
    horizon: In[int, 1, 100_000] = 1000
    """policy steps before the episode is truncated"""
    crash_mode: Literal["rigid", "continue", "stop", "remove"] = "rigid"
    """rigid: vehicles are rigid bodies that block and push each other (overlaps separated, an inelastic impulse
    exchanged along the contact normal, every physics sub-step) and keep driving after a crash, as in the
    paper's MetaDrive setting; continue: they pass through each other; stop: crashed vehicles halt and stay as
    obstacles, their agent is done; remove: they leave the scene"""
    contact_restitution: In[float, 0, 1] = 0.0
    """rigid contacts: coefficient of restitution along the contact normal (0: perfectly inelastic)"""
    contact_friction: In[float, 0, 10] = 0.3
    """rigid contacts: Coulomb coefficient bounding the tangential impulse by this x the normal one"""
    contact_iterations: In[int, 1, 100] = 8
    """rigid contacts: separation passes per sub-step (chains of pushed vehicles need several)"""
    out_of_road_terminal: bool = False
    """whether leaving the road ends the vehicle's episode (penalty_out_of_road once; it then leaves the scene).
    Off here, as the paper's authors ran it; the embedded training default (configs/local.yaml) turns it on, as
    MetaDrive's multi-agent environments do, because PPO learns far more reliably with it (docs/training.md)"""
    human_vehicles: In[float, 0, 200] = 0
    """vehicles per episode driven by the human model (highway-env's IDMVehicle: IDM, lane-following steering,
    RegulatedRoad's yielding; optima/sim/human.py), drawn at each reset among the spawned slots; the others
    are the policy's agents: a whole number, or a fraction of num_vehicles below 1 (0.25: a quarter, rounded),
    so that a share holds at any scene size. Humans are obstacles to the lidar, parties to contacts and counted
    in the metrics, never agents"""
    human_target_speed: In[float, 0, 100, 'open'] = 10.0
    """the humans' desired speed [m/s] (the speed limit of highway-env's intersection lanes)"""
    human_lateral_acceleration: In[float, 0, 100, 'open'] = 3.0
    """the lateral acceleration a human accepts in a turn [m/s^2]: it takes a turn of radius R at most at
    sqrt(this x R) and brakes for it on the approach. highway-env's IDM takes every turn at the lane's speed
    limit, which on this intersection's right turn (8.75 m) runs over the kerb"""
    observe_human: bool = False
    """the CAVs' neighbour features carry one more, 1 for a neighbour the human model drives (the policy's input
    grows by `neighbours`; a checkpoint trained with it needs it)"""
    observe_priority: bool = False
    """the CAVs' neighbour features carry one more: +1 for a neighbour the right-of-way rules
    (right_of_way_rules, in their order) would put this vehicle at fault against if the two touched now (this
    one must yield), -1 for one that must yield to it, 0 where no rule decides (the policy's input grows by
    `neighbours`; a checkpoint trained with it needs it)"""
    human_randomize: bool = True
    """each human draws its IDM exponent from highway-env's DELTA_RANGE at reset (`randomize_behavior`)"""
    lidar_beams: In[int, 1, 1024] = 72
    """lidar beams, evenly spaced, beam 0 straight ahead, counter-clockwise"""
    lidar_range: In[float, 0, 1000, 'open'] = 50.0
    """lidar range [m]; observations are distance / range, 1 = nothing seen"""
    neighbours: In[int, 1, 64] = 6
    """k nearest neighbours reported per agent"""
    neighbour_radius: In[float, 0, 1000, 'open'] = 20.0
    """neighbours are only reported within this distance [m]"""
    route_lookahead: In[tuple[float, ...], 0, 1000, 'open'] = (5.0, 10.0, 20.0)
    """distances ahead along the route of the route points in the observation [m]"""
    reward_progress: In[float, -1e4, 1e4] = 1.0
    """reward per metre of progress along the route"""
    reward_speed: In[float, -1e4, 1e4] = 0.1
    """reward x speed / max_speed per step"""
    reward_arrival: In[float, -1e4, 1e4] = 10.0
    """reward once on arrival"""
    penalty_crash: In[float, 0, 1e4] = 10.0
    """crash penalty, per crash_penalty_unit (with right_of_way: per pair, weighted by fault)"""
    crash_penalty_unit: Literal["vehicle_step", "pair", "onset"] = "vehicle_step"
    """vehicle_step: penalty_crash once per step in contact, however many others are touched (MetaDrive's
    per-step crash flag, the unit of crash_vehicle); pair: once per other vehicle in contact per step; onset:
    once per other vehicle a vehicle starts touching (a crash event), nothing for staying in contact, so a
    long contact costs no more than leaving the road"""
    penalty_in_contact: In[float, 0, 1e4] = 0.0
    """per vehicle-step in contact, beside penalty_crash in its unit (with onset: the price of staying in a
    contact, so that a vehicle that started one still wants out of it); 0: off"""
    out_of_road_forfeit: In[float, 0, 1] = 0.0
    """the share of the progress reward a vehicle earned on its route that it gives back when it leaves the road
    for good (out_of_road_terminal, or past the end of the map). With 1, progress is a potential that an exit
    resets (Ng et al. 1999, a terminal state's potential is 0), so driving up to a crowded box and leaving there
    pays nothing; with 0 (off) the exit costs penalty_out_of_road alone and keeps the progress"""
    penalty_out_of_road: In[float, 0, 1e4] = 10.0
    """penalty per out-of-road step"""
    penalty_action_change: In[float, 0, 1e4] = 0.0
    """smoothness: this x the squared change of the action ([steering, throttle], each in [-1, 1]) since the
    vehicle's previous step, per step (0: off). A jerky policy brakes and accelerates in turn: the paper's
    policies accelerate at 0.6 m/s^2 on average"""
    cost_out_of_road: In[float, 0, 1e4] = 1.0
    """safety cost of an out-of-road step, beside 1 per vehicle-step in contact (the crash_vehicle unit): what a
    constrained learner (ppo.constraint) bounds. Leaving the road must cost something there, or it becomes the
    way out of a contact"""
    cost_timeout: In[float, 0, 1e4] = 0.0
    """safety cost of a vehicle still driving when the horizon ends its episode (a timed_out vehicle), once, in
    the constraint beside the contacts and exits (0: off). Creeping is the constraint's cheapest way out of a
    contact; priced, being late costs what it loses: the arrival. At 10 on the 40-vehicle default, three seeds
    (docs/safe-policies-2026-12-24.md, sixteenth round): on time where the policy drove well, but a seed that
    drove poorly when the constraint started could not meet the limit at all (the multiplier at its cap): not
    the default"""
    cost_reverse: In[float, 0, 1e4] = 0.0
    """safety cost of a step a vehicle ends moving backwards (speed below 0), in the constraint beside the
    contacts (0: off). Forbidding it (min_speed 0) halved the eight-vehicle proxy's contacts but left seeds
    standing still (docs/safe-policies-2026-12-24.md, twenty-first round); priced, backing out of a jam stays
    possible"""
    safe_distance: bool = False
    """enable the safe-distance term over the front lidar beams"""
    safe_distance_beams: In[int, 1, 1024] = 10
    """front beams watched by the safe-distance term and front_end_distance (10 beams = 50 degrees)"""
    safe_distance_threshold: In[float, 0, 1000, 'open'] = 5.0
    """safe distance [m]; closer than this costs safe_distance_coef x (threshold - d) / threshold"""
    safe_distance_coef: In[float, 0, 1e4] = 0.5
    """safe-distance penalty at distance 0"""
    right_of_way: bool = False
    """enable right-of-way responsibility: the at-fault vehicle pays 2x the crash penalty, the other 0"""
    right_of_way_rules: tuple[RightOfWayRule, ...] = typing.get_args(RightOfWayRule)
    """the rules that decide who is at fault in a colliding pair, in the order they are tried; the first that
    decides a pair wins, one left out never decides, a pair none decides is undetermined (docs/simulator.md).
    Whichever comes first of first_in_zone (a time the vehicles choose) and yield_to_right / left_turn_yields
    (fixed by their routes) decides most crossing pairs"""
    svo: bool = False
    """enable neighbour reward mixing r' = cos(phi) r + sin(phi) mean of neighbours' r"""
    svo_phi: In[float, -math.pi, math.pi] = 0.15 * math.pi
    """SVO angle phi [rad]"""
    svo_radius: In[float, 0, 1000, 'open'] = 20.0
    """neighbours within this distance take part in SVO mixing [m]"""

    @property
    def dt(self) -> float:
        """physics sub-step [s]"""
        return 1.0 / self.policy_frequency / self.physics_substeps

    @property
    def human_count(self) -> int:
        """human_vehicles as a number of vehicles (a fraction of num_vehicles, rounded, where below 1)."""
        share = self.human_vehicles
        return int(round(share * self.num_vehicles)) if share < 1 else int(share)

    @property
    def num_entry_lanes(self) -> int:
        return 4 * self.lanes_per_direction

    def __post_init__(self) -> None:
        check_types(self)
        if len(set(self.right_of_way_rules)) != len(self.right_of_way_rules):
            raise ConfigError(f"scenario.right_of_way_rules names a rule twice: {list(self.right_of_way_rules)}")
        if self.crash_mode not in CRASH_MODES:
            raise ConfigError(f"scenario.crash_mode must be one of {CRASH_MODES}, got {self.crash_mode!r}")
        if self.lanes_per_direction != 2:
            raise ConfigError("scenario.lanes_per_direction: only 2 lanes per direction are modelled")
        if not 0 < self.speed_gain <= self.policy_frequency:
            raise ConfigError(f"scenario.speed_gain must be in (0, policy_frequency={self.policy_frequency}] (a larger "
                              f"gain overshoots the target within one policy step), got {self.speed_gain}")
        if not 0 <= self.penalty_action_change < math.inf:
            raise ConfigError(f"scenario.penalty_action_change must be >= 0 and finite, got "
                              f"{self.penalty_action_change}")
        if not 0 <= self.cost_out_of_road < math.inf:
            raise ConfigError(f"scenario.cost_out_of_road must be >= 0 and finite, got {self.cost_out_of_road}")
        capacity = self.num_entry_lanes * self.vehicles_per_lane
        if self.num_vehicles > capacity:
            raise ConfigError(
                f"scenario.num_vehicles={self.num_vehicles} exceeds the spawn slots "
                f"({self.num_entry_lanes} entry lanes x vehicles_per_lane={self.vehicles_per_lane} = {capacity})")
        if self.human_vehicles >= 1 and self.human_vehicles != int(self.human_vehicles):
            raise ConfigError(f"scenario.human_vehicles={self.human_vehicles}: a whole number of vehicles, or a "
                              "fraction of num_vehicles below 1")
        if self.human_count > self.num_vehicles:
            raise ConfigError(f"scenario.human_vehicles={self.human_vehicles} exceeds num_vehicles="
                              f"{self.num_vehicles}")
        last_slot = self.spawn_first_gap + (self.vehicles_per_lane - 1) * self.spawn_spacing + self.spawn_jitter
        if last_slot + self.vehicle_length / 2 > self.approach_length:
            raise ConfigError(
                f"scenario: {self.vehicles_per_lane} spawn slots need {last_slot + self.vehicle_length / 2:.1f} m "
                f"but approach_length is {self.approach_length} m")
        if self.spawn_spacing - 2 * self.spawn_jitter < self.vehicle_length:
            raise ConfigError("scenario: spawn_spacing - 2 spawn_jitter must exceed vehicle_length (spawn overlap)")
        if self.spawn_first_gap < self.vehicle_length / 2:
            raise ConfigError("scenario.spawn_first_gap must be >= vehicle_length / 2")
        if self.corner_radius < 0 or self.corner_radius + self.lane_width / 2 < self.vehicle_length:
            raise ConfigError("scenario.corner_radius: the right-turn radius (corner_radius + lane_width/2) "
                              "must be >= vehicle_length")
        if not 0 < self.safe_distance_beams <= self.lidar_beams:
            raise ConfigError("scenario.safe_distance_beams must be in [1, lidar_beams]")
        lo, hi = self.initial_speed
        if not (self.min_speed <= lo <= hi <= self.max_speed):
            raise ConfigError(f"scenario.initial_speed {self.initial_speed} must lie within [min_speed, max_speed]")
        if self.arrival_zone <= 0 or self.arrival_zone >= self.exit_length:
            raise ConfigError("scenario.arrival_zone must be in (0, exit_length)")
        if not self.route_lookahead or min(self.route_lookahead) <= 0:
            raise ConfigError("scenario.route_lookahead must be positive distances")

    def replace(self, **overrides: Any) -> "ScenarioConfig":
        return from_dict(ScenarioConfig, {**to_dict(self), **overrides}, section="scenario")
