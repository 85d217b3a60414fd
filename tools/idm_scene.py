"""Scenes of human drivers alone, in our simulator and in highway-env's own RegulatedRoad with its IDMVehicles,
from the same spawn plans: how many of the scene's vehicles arrive in a horizon, how fast they move, how many
touch. Ours gridlocks at 40 humans (docs/simulator.md); does highway-env's model, given the same scene?

highway-env's side is its own closed loop, as its AbstractEnv._simulate runs it: every simulation step each
vehicle acts (IDM along its route, no lane changes: ours has none) and the road steps, RegulatedRoad enforcing
its yields at 2 Hz; a vehicle that reaches its route's arrival zone leaves (ours: the last `arrival_zone` m of
the exit lane); highway-env's crashed vehicles brake to a standstill and stay (our contacts are rigid).
Usage: python tools/idm_scene.py [SCENES] [STEPS] [VEHICLES]"""
import sys

import numpy as np
from highway_env.road.regulation import RegulatedRoad
from highway_env.vehicle.behavior import IDMVehicle

from optima.sim.core import IntersectionVecEnv
from optima.sim.reference import lane_index


def ours(seed: int, steps: int, vehicles: int):
    env = IntersectionVecEnv(num_envs=1, num_vehicles=vehicles, human_vehicles=vehicles, horizon=steps + 1)
    env.reset(seed=seed)
    st = env.state
    plan = (st.x[0].copy(), st.y[0].copy(), st.heading[0].copy(), st.speed[0].copy(), st.route[0].copy())
    speeds, touched = [], np.zeros(vehicles, bool)
    for _ in range(steps):
        res = env.step(np.zeros((1, vehicles, 2), np.float32))  # humans drive themselves
        moving = env.state.present[0]
        if moving.any():
            speeds.append(float(env.state.speed[0][moving].mean()))
        touched |= env.state.touching[0].any(axis=1)
        if res.env_done[0]:
            raise RuntimeError("the scene ended before its horizon")
    return plan, int(env.state.arrived[0].sum()), float(np.mean(speeds)) if speeds else 0.0, int(touched.sum()), env


def highway(env, plan, steps: int, seed: int):
    cfg, geo = env.config, env.geo
    x, y, heading, speed, route = plan
    road = RegulatedRoad(network=geo.network, np_random=np.random.default_rng(seed))
    vehicle_cls = type("ScenarioIDM", (IDMVehicle,), {"LENGTH": cfg.vehicle_length, "WIDTH": cfg.vehicle_width})
    for i in range(len(x)):
        lanes = geo.routes.lanes[route[i]]
        v = vehicle_cls(road, [x[i], y[i]], heading[i], speed[i], target_speed=cfg.human_target_speed,
                        route=[lane_index(geo.network, ln) for ln in lanes], enable_lane_change=False)
        v.randomize_behavior()
        road.vehicles.append(v)
    exits = {id(v): v.route[-1] for v in road.vehicles}
    frames, dt = cfg.physics_substeps, 1.0 / cfg.policy_frequency / cfg.physics_substeps
    arrived, speeds, touched = 0, [], set()
    for _ in range(steps):
        for _ in range(frames):
            road.act()
            road.step(dt)
        touched |= {id(v) for v in road.vehicles if v.crashed}
        gone = []
        for v in road.vehicles:
            last = geo.network.get_lane(exits[id(v)])
            s, _ = last.local_coordinates(v.position)
            if v.lane_index == exits[id(v)] and last.length - cfg.arrival_zone <= s <= last.length:
                gone.append(v)
        arrived += len(gone)
        road.vehicles = [v for v in road.vehicles if v not in gone]
        if road.vehicles:
            speeds.append(float(np.mean([v.speed for v in road.vehicles])))
        else:
            break
    return arrived, float(np.mean(speeds)) if speeds else 0.0, len(touched)


def main() -> None:
    scenes = int(sys.argv[1]) if len(sys.argv) > 1 else 4
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 1000
    vehicles = int(sys.argv[3]) if len(sys.argv) > 3 else 40
    print(f"{vehicles} human drivers, {steps} steps at 10 Hz, scenes from seed 0")
    print(f"{'scene':>5} | {'arrived ours':>12} {'highway-env':>11} | {'m/s ours':>8} {'highway-env':>11} | "
          f"{'touched ours':>12} {'highway-env':>11}")
    totals = np.zeros(6)
    for seed in range(scenes):
        plan, a, v, c, env = ours(seed, steps, vehicles)
        ha, hv, hc = highway(env, plan, steps, seed)
        totals += (a, ha, v, hv, c, hc)
        print(f"{seed:>5} | {a:>12} {ha:>11} | {v:>8.2f} {hv:>11.2f} | {c:>12} {hc:>11}")
    m = totals / scenes
    print(f"{'mean':>5} | {m[0]:>12.2f} {m[1]:>11.2f} | {m[2]:>8.2f} {m[3]:>11.2f} | {m[4]:>12.2f} {m[5]:>11.2f}")


if __name__ == "__main__":
    main()
