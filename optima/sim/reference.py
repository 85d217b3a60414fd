"""The highway-env reference backend: the same scenario on highway-env's own objects.

Vehicles are highway-env `Vehicle`s on a plain `Road` over the scenario's `RoadNetwork`, stepped with
`Vehicle.step`; collisions use `Vehicle._is_colliding` (its polygon test), route coordinates the lanes'
`local_coordinates`/`heading_at`, and the lidar `LidarObservation.trace`. Spawning, rewards, right-of-way,
metrics and the out-of-road area are the scenario's own logic, shared with the fast backend.

A plain `Road` (not `RegulatedRoad`): road regulation only steers highway-env's own IDM traffic and all our
vehicles are controlled, so this is highway-env as fast as it honestly goes.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from highway_env.envs.common.observation import LidarObservation
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from optima.sim import kernels
from optima.sim.geometry import Intersection
from optima.sim.physics import Geometry, VehicleState


def lane_index(network, lane) -> tuple:
    """The (from, to, id) under which highway-env's network holds this lane object (what its vehicles' routes
    and `lane_index` name a lane by)."""
    for start, ends in network.graph.items():
        for end, lanes in ends.items():
            for i, candidate in enumerate(lanes):
                if candidate is lane:
                    return start, end, i
    raise KeyError(lane)


def vehicle_class(cfg) -> type[Vehicle]:
    """highway-env's Vehicle with the scenario's size and speed caps."""
    return type("ScenarioVehicle", (Vehicle,), {"LENGTH": cfg.vehicle_length, "WIDTH": cfg.vehicle_width,
                                                "MAX_SPEED": cfg.max_speed, "MIN_SPEED": cfg.min_speed})


class HighwayPhysics:
    name = "highway_env"

    def __init__(self, geo: Intersection, num_envs: int):
        self.geo, self.cfg = geo, geo.config
        self.vehicle_cls = vehicle_class(self.cfg)
        self.roads = [Road(network=geo.network, vehicles=[]) for _ in range(num_envs)]
        self.vehicles: list[list[Vehicle]] = [[] for _ in range(num_envs)]
        self.lidars = []
        for road in self.roads:
            lidar = LidarObservation(SimpleNamespace(road=road, vehicle=None), cells=self.cfg.lidar_beams,
                                     maximum_range=self.cfg.lidar_range, normalize=False)
            self.lidars.append(lidar)

    def spawn(self, state: VehicleState, env: int) -> None:
        road = self.roads[env]
        self.vehicles[env] = [self.vehicle_cls(road, [state.x[env, i], state.y[env, i]], state.heading[env, i],
                                               state.speed[env, i]) for i in range(self.cfg.num_vehicles)]
        road.vehicles = list(self.vehicles[env])

    def integrate(self, state: VehicleState, moving: np.ndarray, after_substep=None) -> None:
        """highway-env's `Vehicle.step` per sub-step; the shared `after_substep(state)` (rigid contacts) runs on
        the arrays in between, and what it changed goes back into the vehicles."""
        movers = [[i for i in range(len(vs)) if moving[e, i]] for e, vs in enumerate(self.vehicles)]
        for e, vehicles in enumerate(self.vehicles):
            for i in movers[e]:
                v = vehicles[i]
                v.crashed = bool(state.halted[e, i])
                v.act({"steering": float(state.steering[e, i]), "acceleration": float(state.acceleration[e, i])})
        for _ in range(self.cfg.physics_substeps):
            for e, vehicles in enumerate(self.vehicles):
                for i in movers[e]:
                    vehicles[i].step(self.cfg.dt)
                for i in movers[e]:
                    v = vehicles[i]
                    state.x[e, i], state.y[e, i] = v.position
                    state.heading[e, i], state.speed[e, i] = v.heading, v.speed
                    state.steering[e, i], state.acceleration[e, i] = v.action["steering"], v.action["acceleration"]
            if after_substep is not None:
                after_substep(state)
                for e, vehicles in enumerate(self.vehicles):
                    for i, v in enumerate(vehicles):
                        if state.present[e, i]:
                            v.position = np.array([state.x[e, i], state.y[e, i]])
                            v.heading, v.speed = float(state.heading[e, i]), float(state.speed[e, i])

    def project(self, state: VehicleState, x: np.ndarray, y: np.ndarray):
        s_out, lat_out, head_out = np.zeros(x.shape), np.zeros(x.shape), np.zeros(x.shape)
        seg_out = np.zeros(x.shape, dtype=np.int64)
        for idx in np.ndindex(x.shape):
            lanes = self.geo.routes.lanes[state.route[idx]]
            point = np.array([x[idx], y[idx]])
            offset, best = 0.0, np.inf
            for k, lane in enumerate(lanes):
                s, lat = lane.local_coordinates(point)
                dist = lane.distance(point)
                if dist < best:
                    best = dist
                    s_out[idx], lat_out[idx], head_out[idx], seg_out[idx] = offset + s, lat, lane.heading_at(s), k
                offset += lane.length
        return s_out, lat_out, head_out, seg_out

    def measure(self, state: VehicleState) -> Geometry:
        s, lat, heading, seg = self.project(state, state.x, state.y)
        e_n = state.x.shape
        distance = np.full(e_n + (e_n[1],), np.inf)
        contact = np.zeros(e_n + (e_n[1],), dtype=bool)
        for e, vehicles in enumerate(self.vehicles):
            self.roads[e].vehicles = [v for i, v in enumerate(vehicles) if state.present[e, i]]
            for i, vi in enumerate(vehicles):
                for j in range(i + 1, len(vehicles)):
                    if state.present[e, i] and state.present[e, j]:
                        vj = vehicles[j]
                        distance[e, i, j] = distance[e, j, i] = np.linalg.norm(vj.position - vi.position)
                        contact[e, i, j] = contact[e, j, i] = bool(vi._is_colliding(vj, 0.0)[0])
        off = np.zeros(e_n, dtype=bool)
        kernels.off_road(state.x, state.y, state.heading, state.present, self.cfg.vehicle_length,
                         self.cfg.vehicle_width, self.geo.drivable_params, off)
        return Geometry(s_route=s, lateral=lat, lane_heading=heading, segment=seg, distance=distance,
                        contact=contact, off_road=off)

    def lidar(self, state: VehicleState, observers: np.ndarray) -> np.ndarray:
        """highway-env's binned lidar (world-frame cells), rolled to the ego frame by the nearest cell."""
        cfg = self.cfg
        out = np.full(state.x.shape + (cfg.lidar_beams,), cfg.lidar_range)
        step = 2 * np.pi / cfg.lidar_beams
        for e, vehicles in enumerate(self.vehicles):
            self.roads[e].vehicles = [v for i, v in enumerate(vehicles) if state.present[e, i]]
            for i, v in enumerate(vehicles):
                if not observers[e, i]:
                    continue
                self.lidars[e].observer_vehicle = v
                grid = self.lidars[e].trace(v.position, v.velocity)[:, LidarObservation.DISTANCE]
                shift = int(np.round(v.heading / step))
                out[e, i] = np.roll(grid, -shift)
        return out

    def route_points(self, state: VehicleState, s_route: np.ndarray):
        ahead = np.asarray(self.cfg.route_lookahead)
        px, py = np.zeros(s_route.shape + (ahead.size,)), np.zeros(s_route.shape + (ahead.size,))
        for idx in np.ndindex(s_route.shape):
            lanes = self.geo.routes.lanes[state.route[idx]]
            total = float(self.geo.routes.length[state.route[idx]])
            for j, d in enumerate(ahead):
                s = min(max(s_route[idx] + d, 0.0), total)
                for lane in lanes:
                    if s <= lane.length or lane is lanes[-1]:
                        px[idx + (j,)], py[idx + (j,)] = lane.position(s, 0.0)
                        break
                    s -= lane.length
        return px, py
