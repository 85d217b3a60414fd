"""Our array kinematics against highway-env's Vehicle.step, and the whole env against its reference backend."""

import numpy as np
import pytest
from highway_env.road.road import Road

from optima.config import ScenarioConfig
from optima.sim.core import IntersectionVecEnv
from optima.sim.physics import VehicleState, kinematic_step
from optima.sim.reference import vehicle_class


@pytest.mark.parametrize("halted", [False, True])
def test_kinematics_match_vehicle_step_over_200_random_steps(geo, rng, halted):
    cfg = ScenarioConfig()
    n, steps = 64, 200
    state = VehicleState.empty(1, n)
    state.x[0], state.y[0] = rng.uniform(-50, 50, n), rng.uniform(-50, 50, n)
    state.heading[0] = rng.uniform(-np.pi, np.pi, n)
    state.speed[0] = rng.uniform(cfg.min_speed - 2, cfg.max_speed + 2, n)  # start outside the caps too
    state.halted[0] = halted
    cls = vehicle_class(cfg)
    road = Road(network=geo.network)
    vehicles = [cls(road, [state.x[0, i], state.y[0, i]], state.heading[0, i], state.speed[0, i]) for i in range(n)]
    moving = np.ones((1, n), dtype=bool)
    worst = 0.0
    for _ in range(steps):
        action = rng.uniform(-1, 1, (n, 2))
        state.steering[0] = action[:, 0] * cfg.max_steering
        state.acceleration[0] = action[:, 1] * cfg.max_acceleration
        for i, v in enumerate(vehicles):
            v.crashed = halted
            v.act({"steering": state.steering[0, i], "acceleration": state.acceleration[0, i]})
        for _ in range(cfg.physics_substeps):
            kinematic_step(state, moving, cfg.dt, cfg.vehicle_length, cfg.max_speed, cfg.min_speed)
            for v in vehicles:
                v.step(cfg.dt)
        ref = np.array([[*v.position, v.heading, v.speed] for v in vehicles])
        ours = np.stack([state.x[0], state.y[0], state.heading[0], state.speed[0]], axis=1)
        worst = max(worst, np.abs(ref - ours).max())
    assert worst <= 1e-6
    if halted:
        assert np.abs(state.speed).max() < 1e-3  # the crashed override brakes to a stand-still


@pytest.mark.parametrize("crash_mode", ["continue", "rigid"])
def test_fast_backend_matches_highway_reference_backend(crash_mode):
    """Same seed and actions: identical states, rewards (lidar-free terms), events and metrics; rigid contacts
    are the shared scenario logic between the backends' sub-steps."""
    kwargs = dict(num_vehicles=12, horizon=40, crash_mode=crash_mode)
    fast, ref = IntersectionVecEnv(num_envs=1, **kwargs), IntersectionVecEnv(num_envs=1, backend="highway", **kwargs)
    fast.reset(seed=7)
    ref.reset(seed=7)
    rng = np.random.default_rng(3)
    crashes = 0
    for _ in range(40):
        action = rng.uniform(-1, 1, (1, 12, 2)) * [0.4, 1.0]
        rf, rr = fast.step(action), ref.step(action)
        for name in ("x", "y", "heading", "speed", "alive", "present"):
            np.testing.assert_allclose(getattr(fast.state, name), getattr(ref.state, name), atol=1e-6, err_msg=name)
        for term in ("progress", "speed", "arrival", "crash", "out_of_road"):
            np.testing.assert_allclose(rf.reward_terms[term], rr.reward_terms[term], atol=1e-5, err_msg=term)
        np.testing.assert_array_equal(rf.events["crash"], rr.events["crash"])
        crashes += rf.events["crash"].sum()
    assert rf.env_done[0] and rr.env_done[0]
    for key in ("success", "crash_vehicle", "crash_pairs", "crashed_vehicles", "out_of_road", "velocity_mean",
                "pair_distance"):
        assert rf.episode_metrics[0][key] == pytest.approx(rr.episode_metrics[0][key], abs=1e-6, nan_ok=True)
    assert crashes > 0  # the comparison covered collisions
