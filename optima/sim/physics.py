"""The fast physics backend: numpy kinematics over [E, N] plus the numba kernels.

`integrate` is highway-env's `Vehicle.step` (kinematic bicycle, `clip_actions` speed caps) written over
arrays; `measure` and `lidar` fill the per-step geometry the environment logic reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optima.sim import kernels
from optima.sim.geometry import Intersection


@dataclass
class VehicleState:
    """Kinematic and bookkeeping state of E environments x N vehicles (all arrays [E, N])."""

    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    steering: np.ndarray  # applied steering angle [rad]
    acceleration: np.ndarray  # applied acceleration after the speed caps [m/s^2]
    last_action: np.ndarray  # [E, N, 2] clipped policy action
    route: np.ndarray  # int
    alive: np.ndarray  # the agent acts (not done)
    present: np.ndarray  # the vehicle is in the scene (solid for lidar and collisions)
    halted: np.ndarray  # crashed in 'stop' mode: brakes to a stand-still, stays an obstacle
    arrived: np.ndarray  # reached the end of its route and left the scene
    zone_entry: np.ndarray  # step at which the vehicle first entered the conflict zone, inf if not yet
    touching: np.ndarray  # [E, N, N] pairs in contact after the previous step (a contact's onset is news)

    @classmethod
    def empty(cls, num_envs: int, num_vehicles: int) -> "VehicleState":
        f = lambda: np.zeros((num_envs, num_vehicles))
        b = lambda: np.zeros((num_envs, num_vehicles), dtype=bool)
        return cls(x=f(), y=f(), heading=f(), speed=f(), steering=f(), acceleration=f(),
                   last_action=np.zeros((num_envs, num_vehicles, 2)), route=np.zeros((num_envs, num_vehicles),
                   dtype=np.int64), alive=b(), present=b(), halted=b(), arrived=b(), zone_entry=np.full((num_envs, num_vehicles),
                   np.inf), touching=np.zeros((num_envs, num_vehicles, num_vehicles), dtype=bool))


@dataclass
class Geometry:
    """Per-step geometry of every vehicle (arrays [E, N] unless noted)."""

    s_route: np.ndarray
    lateral: np.ndarray
    lane_heading: np.ndarray
    segment: np.ndarray
    distance: np.ndarray  # [E, N, N] centre distances, inf unless both present
    contact: np.ndarray  # [E, N, N] box overlap
    off_road: np.ndarray


def throttle_target_speed(cfg, throttle: np.ndarray) -> np.ndarray:
    """The target speed a throttle in [-1, 1] names under scenario.throttle target_speed or signed_speed."""
    if cfg.throttle == "target_speed":
        return cfg.min_speed + (throttle + 1.0) * 0.5 * (cfg.max_speed - cfg.min_speed)
    return np.where(throttle >= 0.0, throttle * cfg.max_speed, -throttle * cfg.min_speed)


def speed_throttle(cfg, speed: np.ndarray) -> np.ndarray:
    """The throttle whose target is `speed` (the inverse of throttle_target_speed), for scripted drivers."""
    if cfg.throttle == "target_speed":
        return 2.0 * (speed - cfg.min_speed) / (cfg.max_speed - cfg.min_speed) - 1.0
    return np.where(speed >= 0.0, speed / cfg.max_speed, -speed / cfg.min_speed)


def throttle_acceleration(cfg, throttle: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """The acceleration a throttle action in [-1, 1] asks for (scenario.throttle), held for one policy step."""
    if cfg.throttle == "acceleration":
        return throttle * cfg.max_acceleration
    target = throttle_target_speed(cfg, throttle)
    return np.clip(cfg.speed_gain * (target - speed), -cfg.max_acceleration, cfg.max_acceleration)


def kinematic_step(state: VehicleState, moving: np.ndarray, dt: float, length: float, max_speed: float,
                   min_speed: float) -> None:
    """One highway-env `Vehicle.step(dt)` for the vehicles in `moving`, in place.

    As in highway-env, the speed caps rewrite the stored acceleration, which the next sub-step reuses;
    halted vehicles get steering 0 and acceleration -speed each sub-step (highway-env's crashed override).
    """
    halted = state.halted & moving
    state.steering[halted] = 0.0
    state.acceleration[halted] = -state.speed[halted]
    acc = state.acceleration
    np.copyto(acc, np.minimum(acc, max_speed - state.speed), where=moving & (state.speed > max_speed))
    np.copyto(acc, np.maximum(acc, min_speed - state.speed), where=moving & (state.speed < min_speed))
    beta = np.arctan(0.5 * np.tan(state.steering))
    v = np.where(moving, state.speed, 0.0)
    state.x += v * np.cos(state.heading + beta) * dt
    state.y += v * np.sin(state.heading + beta) * dt
    state.heading += v * np.sin(beta) / (length / 2) * dt
    state.speed += np.where(moving, acc, 0.0) * dt


class FastPhysics:
    """Numpy + numba implementation of the scenario's physics and sensing."""

    name = "optima"

    def __init__(self, geo: Intersection, num_envs: int):
        self.geo, self.cfg = geo, geo.config
        n = self.cfg.num_vehicles
        self._contact = np.zeros((num_envs, n, n), dtype=bool)
        self._off = np.zeros((num_envs, n), dtype=bool)
        self._lidar = np.zeros((num_envs, n, self.cfg.lidar_beams))

    def spawn(self, state: VehicleState, env: int) -> None:
        """Nothing to build: the arrays are the state."""

    def integrate(self, state: VehicleState, moving: np.ndarray, after_substep=None) -> None:
        """The sub-steps of one policy step; `after_substep(state)` runs after each (rigid contacts)."""
        cfg = self.cfg
        for _ in range(cfg.physics_substeps):
            kinematic_step(state, moving, cfg.dt, cfg.vehicle_length, cfg.max_speed, cfg.min_speed)
            if after_substep is not None:
                after_substep(state)

    def project(self, state: VehicleState, x: np.ndarray, y: np.ndarray):
        shape = x.shape
        flat = [np.empty(x.size) for _ in range(3)] + [np.empty(x.size, dtype=np.int64)]
        kernels.route_coordinates(x.ravel(), y.ravel(), state.route.ravel(), self.geo.routes.segments, *flat)
        return tuple(a.reshape(shape) for a in flat)

    def measure(self, state: VehicleState) -> Geometry:
        cfg = self.cfg
        s, lat, lane_heading, seg = self.project(state, state.x, state.y)
        distance = np.empty(self._contact.shape)
        kernels.pairwise(state.x, state.y, state.heading, state.present, cfg.vehicle_length, cfg.vehicle_width,
                         self._contact, distance)
        kernels.off_road(state.x, state.y, state.heading, state.present, cfg.vehicle_length, cfg.vehicle_width,
                         self.geo.drivable_params, self._off)
        return Geometry(s_route=s, lateral=lat, lane_heading=lane_heading, segment=seg, distance=distance,
                        contact=self._contact.copy(), off_road=self._off.copy())

    def lidar(self, state: VehicleState, observers: np.ndarray) -> np.ndarray:
        cfg = self.cfg
        kernels.lidar(state.x, state.y, state.heading, state.present, observers, cfg.vehicle_length,
                      cfg.vehicle_width, cfg.lidar_beams, cfg.lidar_range, self._lidar)
        return self._lidar.copy()

    def route_points(self, state: VehicleState, s_route: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ahead = np.asarray(self.cfg.route_lookahead)
        query = (s_route[..., None] + ahead).reshape(-1, ahead.size)
        px, py = np.empty_like(query), np.empty_like(query)
        kernels.route_points(state.route.ravel(), query, self.geo.routes.segments, self.geo.routes.length, px, py)
        return px.reshape(s_route.shape + (ahead.size,)), py.reshape(s_route.shape + (ahead.size,))
