"""Rigid contacts (the default crash mode), crash metrics in the paper's unit, a drivable road, and the
defects found when the simulator was tried from outside."""

import math

import numpy as np
import pytest

from optima.config import ConfigError, ScenarioConfig
from optima.sim import kernels
from optima.sim import parallel_env
from optima.sim.core import IntersectionVecEnv
from optima.sim.scripted import route_follower
from conftest import route_id

NORTH = math.pi / 2
TOLERANCE = 0.05  # metres of overlap the property test allows after a step (docs/simulator.md)


def worst_overlap(env: IntersectionVecEnv) -> float:
    st, cfg = env.state, env.config
    worst = 0.0
    for e in range(env.num_envs):
        idx = np.flatnonzero(st.present[e])
        for a in range(len(idx)):
            for b in range(a + 1, len(idx)):
                i, j = idx[a], idx[b]
                depth, _, _ = kernels._penetration(st.x[e, i], st.y[e, i], st.heading[e, i], st.x[e, j], st.y[e, j],
                                                   st.heading[e, j], cfg.vehicle_length / 2, cfg.vehicle_width / 2)
                worst = max(worst, depth)
    return worst


def lane_scene(n, xs, ys, headings, speeds, route_turn="straight"):
    env = IntersectionVecEnv(num_envs=1, num_vehicles=n, crash_mode="rigid")
    env.reset(seed=0)
    r = route_id(env.geo, 0, 1, route_turn)
    env.place(0, x=xs, y=ys, heading=headings, speed=speeds, route=r)
    return env


@pytest.mark.parametrize("seed", [0, 1])
def test_no_two_vehicles_overlap_after_any_step_in_dense_random_traffic(seed):
    env = IntersectionVecEnv(num_envs=3, num_vehicles=40, spawn_spacing=7.5, spawn_jitter=1.0, crash_mode="rigid")
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    contacts = 0
    for _ in range(120):
        action = np.stack([rng.uniform(-0.6, 0.6, (3, 40)), rng.uniform(0.3, 1.0, (3, 40))], axis=-1)
        res = env.step(action)
        contacts += int(res.events["crash"].sum())
        assert worst_overlap(env) <= TOLERANCE
    assert contacts > 50  # the scene was dense enough to test something


def full_passes(x, y, heading, speed, solid, cfg, skin, touched):
    """resolve_contacts' slow reference: every pass tests every pair (i < j), in plain Python."""
    half_length, half_width = cfg.vehicle_length / 2, cfg.vehicle_width / 2
    num_envs, n = x.shape
    for e in range(num_envs):
        for _ in range(cfg.contact_iterations):
            moved = False
            for i in range(n):
                for j in range(i + 1, n):
                    if not (solid[e, i] and solid[e, j]):
                        continue
                    if (x[e, j] - x[e, i]) ** 2 + (y[e, j] - y[e, i]) ** 2 > cfg.vehicle_length ** 2 + cfg.vehicle_width ** 2:
                        continue
                    depth, nx, ny = kernels._penetration(x[e, i], y[e, i], heading[e, i], x[e, j], y[e, j],
                                                         heading[e, j], half_length, half_width)
                    if depth < 0.0:
                        continue
                    touched[e, i, j] = touched[e, j, i] = moved = True
                    push = 0.5 * (depth + skin)
                    x[e, i], y[e, i] = x[e, i] - nx * push, y[e, i] - ny * push
                    x[e, j], y[e, j] = x[e, j] + nx * push, y[e, j] + ny * push
                    ci, si, cj, sj = math.cos(heading[e, i]), math.sin(heading[e, i]), math.cos(heading[e, j]), math.sin(heading[e, j])
                    vix, viy, vjx, vjy = speed[e, i] * ci, speed[e, i] * si, speed[e, j] * cj, speed[e, j] * sj
                    vn = (vjx - vix) * nx + (vjy - viy) * ny
                    if vn >= 0.0:
                        continue
                    jn = -(1.0 + cfg.contact_restitution) * vn * 0.5
                    jt = -0.5 * ((vjx - vix) * -ny + (vjy - viy) * nx)
                    jt = min(max(jt, -cfg.contact_friction * jn), cfg.contact_friction * jn)
                    px, py = jn * nx - jt * ny, jn * ny + jt * nx
                    speed[e, i] = (vix - px) * ci + (viy - py) * si
                    speed[e, j] = (vjx + px) * cj + (vjy + py) * sj
            if not moved:
                break


@pytest.mark.parametrize("spread", [6.0, 15.0, 40.0])
def test_contact_kernel_equals_full_passes_bit_for_bit(spread):
    """The kernel retests only listed pairs after a full pass (kernels.CONTACT_LIST_SLACK); the result must be
    that of testing every pair in every pass. A 6 m square of 40 boxes pushes far enough to end the list."""
    cfg = ScenarioConfig()
    rng = np.random.default_rng(int(spread))
    shape = (4, 40)
    x, y = rng.uniform(-spread, spread, shape), rng.uniform(-spread, spread, shape)
    heading, speed = rng.uniform(-np.pi, np.pi, shape), rng.uniform(0.0, 10.0, shape)
    solid = rng.random(shape) < 0.9
    ours = [a.copy() for a in (x, y, speed)] + [np.zeros(shape + (40,), dtype=bool)]
    kernels.resolve_contacts(ours[0], ours[1], heading, ours[2], solid, cfg.vehicle_length, cfg.vehicle_width,
                             cfg.contact_restitution, cfg.contact_friction, cfg.contact_iterations, 1e-3, ours[3])
    ref = [a.copy() for a in (x, y, speed)] + [np.zeros(shape + (40,), dtype=bool)]
    full_passes(ref[0], ref[1], heading, ref[2], solid, cfg, 1e-3, ref[3])
    assert ref[3].any()
    for a, b in zip(ours, ref):
        assert np.array_equal(a, b)


def test_full_throttle_into_a_stopped_vehicle_ends_behind_it():
    env = lane_scene(2, [5.25, 5.25], [-60.0, -48.0], NORTH, [10.0, 0.0])
    for _ in range(40):
        env.step(np.array([[[0.0, 1.0], [0.0, 0.0]]]))
        gap = env.state.y[0, 1] - env.state.y[0, 0]
        assert gap >= env.config.vehicle_length - TOLERANCE  # behind it, never through it
    assert env.state.speed[0, 1] > 0  # it was pushed


def test_rear_end_leaves_both_moving_forward_and_the_follower_slower():
    env = lane_scene(2, [5.25, 5.25], [-50.0, -44.9], NORTH, [10.0, 0.0])  # just short of touching
    before = env.state.speed[0, 0]
    res = env.step(np.zeros((1, 2, 2)))
    assert res.events["crash"][0].tolist() == [1, 1]
    follower, leader = env.state.speed[0]
    assert 0 < follower < before and leader > 0
    assert follower == pytest.approx(leader, abs=1e-9)  # perfectly inelastic by default


def test_head_on_at_the_speed_cap_does_not_tunnel():
    cfg = ScenarioConfig()
    env = lane_scene(2, [5.25, 5.25], [-60.0, -45.0], [NORTH, -NORTH], [cfg.max_speed, cfg.max_speed])
    for _ in range(20):
        env.step(np.array([[[0.0, 1.0], [0.0, 1.0]]]))
        assert env.state.y[0, 1] - env.state.y[0, 0] >= cfg.vehicle_length - TOLERANCE


def test_pushing_never_moves_a_vehicle_through_a_third():
    env = lane_scene(3, [5.25, 5.25, 5.25], [-70.0, -58.0, -52.5], NORTH, [12.0, 0.0, 0.0])
    for _ in range(40):
        env.step(np.array([[[0.0, 1.0], [0.0, 0.0], [0.0, -1.0]]]))
        y = env.state.y[0]
        assert y[0] < y[1] < y[2] and worst_overlap(env) <= TOLERANCE


def test_crash_vehicle_counts_vehicle_steps_and_the_pairs_separately():
    env = IntersectionVecEnv(num_envs=1, num_vehicles=3, crash_mode="continue", horizon=2)
    env.reset(seed=0)
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[5.25, 6.75, 3.75], y=[-40.0, -40.0, -40.0], heading=NORTH, speed=0.0, route=r)  # 0 touches both
    env.step(np.zeros((1, 3, 2)))
    m = env.step(np.zeros((1, 3, 2))).episode_metrics[0]
    assert m["crash_vehicle"] == 6  # 3 vehicles in contact x 2 steps, whatever the number of partners
    assert m["crash_pairs"] == 4 and m["crashed_vehicles"] == 3


def test_reset_mid_episode_starts_every_metric_afresh():
    def run(env, steps):
        for _ in range(steps):
            res = env.step(np.tile([0.0, 1.0], (1, 8, 1)))
        return res

    interrupted = IntersectionVecEnv(num_envs=1, num_vehicles=8, horizon=30)
    interrupted.reset(seed=3)
    run(interrupted, 17)
    interrupted.reset(seed=5)
    fresh = IntersectionVecEnv(num_envs=1, num_vehicles=8, horizon=30)
    fresh.reset(seed=5)
    a, b = run(interrupted, 30).episode_metrics[0], run(fresh, 30).episode_metrics[0]
    assert a["episode_steps"] == 30
    assert a == pytest.approx(b, nan_ok=True)


@pytest.mark.parametrize("key", ["lidar_range", "max_steering", "spawn_spacing", "contact_friction"])
@pytest.mark.parametrize("value", [math.inf, math.nan])
def test_non_finite_config_values_are_errors_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=key):
        ScenarioConfig(**{key: value})


def test_pettingzoo_missing_agents_and_bad_action_shapes_are_errors():
    env = parallel_env(num_vehicles=3)
    env.reset(seed=0)
    actions = {a: np.zeros(2) for a in env.agents}
    missing = dict(actions)
    missing.pop(env.agents[1])
    with pytest.raises(ValueError, match=env.agents[1]):
        env.step(missing)
    with pytest.raises(ValueError, match=rf"{env.agents[0]}.*\(2, 1\)"):
        env.step({**actions, env.agents[0]: np.zeros((2, 1))})
    env.step(actions)  # a full, well-formed step still works


@pytest.mark.parametrize("corner_radius,clean,throttle", [(7.0, True, "acceleration"), (5.0, False, "acceleration"),
                                                          (7.0, True, "signed_speed")])
def test_the_scripted_follower_drives_every_route_alone_without_leaving_the_road(corner_radius, clean, throttle):
    """7 m kerbs are drivable on every route; the 5 m default clips the kerb on right turns (documented)."""
    env = IntersectionVecEnv(num_envs=1, num_vehicles=1, horizon=400, corner_radius=corner_radius, throttle=throttle)
    env.reset(seed=0)
    routes = env.geo.routes
    total = 0
    for r in range(len(routes.length)):
        lane = routes.lanes[r][0]
        x, y = lane.position(5.0, 0.0)
        res = env.place(0, x=[x], y=[y], heading=[lane.heading_at(5.0)], speed=[6.0], route=[r])
        off = 0
        while not res.env_done[0]:
            res = env.step(route_follower(env, res))
            off += int(res.events["out_of_road"][0, 0])
        assert off == 0 or not clean, f"route {r}: {off} out-of-road steps"
        assert res.episode_metrics[0]["success"] == 1, f"route {r} did not arrive"
        total += off
    assert (total == 0) == clean
