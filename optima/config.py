"""The one config model of OPTIMA.

Every section is a frozen dataclass with a docstring per field (CleanRL style). `from_dict` builds a
section from plain data (YAML, CLI overrides) and rejects unknown keys and wrong types with an error that
names the key, so a typo never silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Literal, TypeVar

T = TypeVar("T")

CRASH_MODES = ("continue", "stop", "remove")


class ConfigError(ValueError):
    """A config value or key is wrong; the message names it."""


@dataclass(frozen=True)
class ScenarioConfig:
    """The `intersection-40` scenario: road, vehicles, dynamics, sensing, rewards."""

    num_vehicles: int = 40
    """controlled vehicles per episode, all present at reset"""
    lane_width: float = 3.5
    """lane width [m]"""
    lanes_per_direction: int = 2
    """lanes per travel direction on every arm (left lane: left/straight, right lane: right/straight)"""
    corner_radius: float = 5.0
    """radius of the kerb at each corner of the intersection box [m]"""
    approach_length: float = 70.0
    """length of each approach (entry) lane up to the intersection box [m]"""
    exit_length: float = 60.0
    """length of each exit lane after the intersection box [m]"""
    arrival_zone: float = 10.0
    """a vehicle arrives when within this distance of the end of its exit lane [m]"""
    vehicles_per_lane: int = 5
    """spawn slots used per entry lane; num_vehicles must fit in lanes x this"""
    spawn_first_gap: float = 6.0
    """distance from the intersection box to the first spawn slot's centre [m]"""
    spawn_spacing: float = 10.0
    """nominal centre-to-centre spacing of spawn slots on a lane [m]"""
    spawn_jitter: float = 1.0
    """uniform longitudinal jitter of each spawn slot, +-this [m] (spacing - 2 jitter >= 8 m)"""
    initial_speed: tuple[float, float] = (4.0, 8.0)
    """initial speed drawn uniformly from this range [m/s]"""
    vehicle_length: float = 5.0
    """vehicle length [m] (highway-env Vehicle.LENGTH)"""
    vehicle_width: float = 2.0
    """vehicle width [m] (highway-env Vehicle.WIDTH)"""
    max_steering: float = math.pi / 4
    """steering angle at action 1 [rad]"""
    max_acceleration: float = 5.0
    """acceleration at throttle 1 [m/s^2]; negative throttle brakes, then reverses below 0 m/s"""
    max_speed: float = 15.0
    """speed cap [m/s], applied as highway-env's clip_actions does"""
    min_speed: float = -5.0
    """reverse speed cap [m/s] (negative)"""
    policy_frequency: float = 10.0
    """policy decisions per second [Hz]"""
    physics_substeps: int = 2
    """kinematic integration sub-steps per policy step"""
    horizon: int = 1000
    """policy steps before the episode is truncated"""
    crash_mode: Literal["continue", "stop", "remove"] = "continue"
    """continue: crashed vehicles keep driving, each step in contact is a crash event for both;
    stop: crashed vehicles halt and stay as obstacles, their agent is done; remove: they leave the scene"""
    out_of_road_terminal: bool = False
    """whether leaving the road ends the vehicle's episode (it then leaves the scene)"""
    lidar_beams: int = 72
    """lidar beams, evenly spaced, beam 0 straight ahead, counter-clockwise"""
    lidar_range: float = 50.0
    """lidar range [m]; observations are distance / range, 1 = nothing seen"""
    neighbours: int = 6
    """k nearest neighbours reported per agent"""
    neighbour_radius: float = 20.0
    """neighbours are only reported within this distance [m]"""
    route_lookahead: tuple[float, ...] = (5.0, 10.0, 20.0)
    """distances ahead along the route of the route points in the observation [m]"""
    reward_progress: float = 1.0
    """reward per metre of progress along the route"""
    reward_speed: float = 0.1
    """reward x speed / max_speed per step"""
    reward_arrival: float = 10.0
    """reward once on arrival"""
    penalty_crash: float = 10.0
    """penalty per crash event (per other vehicle in contact per step)"""
    penalty_out_of_road: float = 10.0
    """penalty per out-of-road step"""
    safe_distance: bool = False
    """enable the safe-distance term over the front lidar beams"""
    safe_distance_beams: int = 10
    """front beams watched by the safe-distance term and front_end_distance (10 beams = 50 degrees)"""
    safe_distance_threshold: float = 5.0
    """safe distance [m]; closer than this costs safe_distance_coef x (threshold - d) / threshold"""
    safe_distance_coef: float = 0.5
    """safe-distance penalty at distance 0"""
    right_of_way: bool = False
    """enable right-of-way responsibility: the at-fault vehicle pays 2x the crash penalty, the other 0"""
    svo: bool = False
    """enable neighbour reward mixing r' = cos(phi) r + sin(phi) mean of neighbours' r"""
    svo_phi: float = 0.15 * math.pi
    """SVO angle phi [rad]"""
    svo_radius: float = 20.0
    """neighbours within this distance take part in SVO mixing [m]"""

    @property
    def dt(self) -> float:
        """physics sub-step [s]"""
        return 1.0 / self.policy_frequency / self.physics_substeps

    @property
    def num_entry_lanes(self) -> int:
        return 4 * self.lanes_per_direction

    def __post_init__(self) -> None:
        _check_types(self)
        if self.crash_mode not in CRASH_MODES:
            raise ConfigError(f"scenario.crash_mode must be one of {CRASH_MODES}, got {self.crash_mode!r}")
        positive = ("lane_width", "approach_length", "exit_length", "vehicle_length", "vehicle_width",
                    "max_steering", "max_acceleration", "max_speed", "policy_frequency", "lidar_range",
                    "spawn_spacing", "neighbour_radius")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"scenario.{name} must be > 0, got {getattr(self, name)}")
        for name in ("num_vehicles", "lanes_per_direction", "vehicles_per_lane", "physics_substeps",
                     "horizon", "lidar_beams"):
            if getattr(self, name) < 1:
                raise ConfigError(f"scenario.{name} must be >= 1, got {getattr(self, name)}")
        if self.lanes_per_direction != 2:
            raise ConfigError("scenario.lanes_per_direction: only 2 lanes per direction are modelled")
        if self.min_speed > 0:
            raise ConfigError(f"scenario.min_speed must be <= 0, got {self.min_speed}")
        capacity = self.num_entry_lanes * self.vehicles_per_lane
        if self.num_vehicles > capacity:
            raise ConfigError(
                f"scenario.num_vehicles={self.num_vehicles} exceeds the spawn slots "
                f"({self.num_entry_lanes} entry lanes x vehicles_per_lane={self.vehicles_per_lane} = {capacity})")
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


def _type_ok(value: Any, annotation: Any) -> bool:
    origin = typing.get_origin(annotation)
    if annotation is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if annotation is bool:
        return isinstance(value, bool)
    if annotation is str:
        return isinstance(value, str)
    if origin is Literal:
        return value in typing.get_args(annotation)
    if origin is tuple:
        args = typing.get_args(annotation)
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_type_ok(v, args[0]) for v in value)
        return len(value) == len(args) and all(_type_ok(v, a) for v, a in zip(value, args))
    if origin in (typing.Union, types.UnionType):
        return any(_type_ok(value, a) for a in typing.get_args(annotation))
    if annotation is type(None):
        return value is None
    if dataclasses.is_dataclass(annotation):
        return isinstance(value, annotation)
    return True


def _check_types(instance: Any) -> None:
    hints = typing.get_type_hints(type(instance))
    for f in dataclasses.fields(instance):
        value = getattr(instance, f.name)
        if not _type_ok(value, hints[f.name]):
            raise ConfigError(f"{type(instance).__name__}.{f.name}: expected {hints[f.name]}, got {value!r}")


def _coerce(value: Any, annotation: Any) -> Any:
    """Turn YAML/JSON shapes into the annotated ones (lists to tuples, ints to floats)."""
    origin = typing.get_origin(annotation)
    if annotation is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if origin is tuple and isinstance(value, list):
        args = typing.get_args(annotation)
        inner = [args[0]] * len(value) if len(args) == 2 and args[1] is Ellipsis else list(args)
        if len(inner) != len(value):
            return tuple(value)
        return tuple(_coerce(v, a) for v, a in zip(value, inner))
    if origin in (typing.Union, types.UnionType):
        for arg in typing.get_args(annotation):
            coerced = _coerce(value, arg)
            if _type_ok(coerced, arg):
                return coerced
    return value


def from_dict(cls: type[T], data: dict[str, Any] | None, section: str = "") -> T:
    """Build dataclass `cls` from `data`, recursing into nested sections; unknown keys are errors."""
    data = dict(data or {})
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    where = section or cls.__name__
    if unknown:
        raise ConfigError(f"unknown config key(s) {unknown} in '{where}' (known: {sorted(names)})")
    kwargs = {}
    for name, value in data.items():
        annotation = hints[name]
        if dataclasses.is_dataclass(annotation) and isinstance(value, dict):
            value = from_dict(annotation, value, section=f"{where}.{name}" if section else name)
        kwargs[name] = _coerce(value, annotation)
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except TypeError as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def to_dict(instance: Any) -> dict[str, Any]:
    return {f.name: _plain(getattr(instance, f.name)) for f in dataclasses.fields(instance)}


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return to_dict(value)
    if isinstance(value, tuple):
        return list(value)
    return value


__all__ = ["ConfigError", "ScenarioConfig", "from_dict", "to_dict", "field", "CRASH_MODES"]
