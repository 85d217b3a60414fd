"""Every reward term and crash mode on small hand-built scenes, with numbers worked out by hand."""

import math

import numpy as np
import pytest

from optima.sim.core import IntersectionVecEnv
from conftest import route_id

NORTH = math.pi / 2


def scene(geo, n=2, **overrides):
    env = IntersectionVecEnv(num_envs=1, num_vehicles=n, **overrides)
    env.reset(seed=0)
    return env


def still(env):
    return np.zeros((1, env.num_vehicles, 2))


def test_progress_and_speed_terms(geo):
    env = scene(geo, n=1)
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[5.25], y=[-50.0], heading=[NORTH], speed=[10.0], route=[r])
    res = env.step(still(env))
    # 2 sub-steps of 0.05 s at 10 m/s straight along the lane: 1.0 m of progress
    assert res.reward_terms["progress"][0, 0] == pytest.approx(1.0, abs=1e-9)
    assert res.reward_terms["speed"][0, 0] == pytest.approx(0.1 * 10 / 15, abs=1e-6)
    assert res.reward[0, 0] == pytest.approx(1.0 + 0.1 * 10 / 15, abs=1e-6)
    assert res.active[0, 0] and not res.terminated[0, 0]


def test_arrival_once_then_leaves_the_scene(geo):
    env = scene(geo, n=2)
    r = route_id(env.geo, 0, 1, "right")  # exit on the east arm at y = -5.25, heading east
    cfg = env.config
    x_exit = env.geo.box_half + cfg.exit_length - cfg.arrival_zone - 0.5
    env.place(0, x=[x_exit, 5.25], y=[-5.25, -60.0], heading=[0.0, NORTH], speed=[10.0, 0.0], route=r)
    res = env.step(still(env))
    assert res.reward_terms["arrival"][0].tolist() == [10.0, 0.0]
    assert res.terminated[0].tolist() == [True, False] and res.active[0].tolist() == [False, True]
    assert not env.state.present[0, 0] and not res.env_done[0]
    res = env.step(still(env))
    assert res.reward[0, 0] == 0.0 and res.reward_terms["arrival"][0, 0] == 0.0  # paid once, then masked
    env.state.x[0, 1] = 1000.0  # vehicle 1 is sent off-road far away; end the episode by the horizon instead
    while not res.env_done[0]:
        res = env.step(still(env))
    assert res.env_done[0]
    metrics = res.episode_metrics[0]
    assert metrics["success"] == 1 and metrics["arrive_steps"] == 1 and metrics["success_rate"] == 0.5


def test_arrival_needs_the_carriageway_and_past_its_end_a_vehicle_has_left_the_map(geo):
    """The zone is the exit lane's last arrival_zone metres: beyond the lane's end there is no arrival, only the
    end of the map (out of road, the agent done); off the carriageway inside the zone is no arrival either."""
    env = scene(geo, n=3)
    r = route_id(env.geo, 0, 1, "right")  # exit on the east arm at y = -5.25, heading east
    cfg = env.config
    lane_end = env.geo.box_half + cfg.exit_length
    env.place(0, x=[lane_end + 3.0, lane_end - 5.0, lane_end - 5.0], y=[-5.25, -5.25, 6.0], heading=0.0,
              speed=[10.0, 0.0, 0.0], route=r)
    res = env.step(still(env))
    assert res.reward_terms["arrival"][0].tolist() == [0.0, 10.0, 0.0]  # beyond the end / in zone / wrong side
    assert res.events["out_of_road"][0, 0] and res.reward_terms["out_of_road"][0, 0] == -cfg.penalty_out_of_road
    assert res.terminated[0].tolist() == [True, True, False] and not env.state.present[0, 0]
    assert res.active[0].tolist() == [False, False, True]


@pytest.mark.parametrize("mode", ["rigid", "continue", "stop", "remove"])
def test_crash_modes(geo, mode):
    env = scene(geo, n=3, crash_mode=mode)
    r = route_id(env.geo, 0, 1, "straight")
    # vehicles 0 and 1 overlap side by side, vehicle 2 is far away
    env.place(0, x=[5.25, 6.25, 5.25], y=[-40.0, -40.0, -70.0], heading=NORTH, speed=0.0, route=r)
    res = env.step(still(env))
    assert res.events["crash"][0].tolist() == [1, 1, 0]
    assert res.reward_terms["crash"][0].tolist() == [-10.0, -10.0, 0.0]
    if mode == "rigid":
        assert res.active[0].tolist() == [True, True, True]  # crashed vehicles remain agents
        gap = env.state.x[0, 1] - env.state.x[0, 0]
        assert gap >= env.config.vehicle_width  # pushed apart sideways
        res = env.step(still(env))
        assert res.events["crash"][0].tolist() == [0, 0, 0]  # separated, so no longer in contact
    elif mode == "continue":
        assert res.active[0].tolist() == [True, True, True]
        res = env.step(np.tile([0.0, 1.0], (1, 3, 1)))
        assert res.events["crash"][0].tolist() == [1, 1, 0]  # every step in contact is a crash event
        assert env.state.speed[0, 0] > 0  # and crashed vehicles keep driving
    elif mode == "stop":
        assert res.terminated[0].tolist() == [True, True, False]
        assert env.state.present[0, :2].all() and env.state.halted[0, :2].all()
        env.state.speed[0, 0] = 3.0  # a halted vehicle brakes to a stand-still and stays an obstacle
        for _ in range(60):
            env.step(still(env))
        assert abs(env.state.speed[0, 0]) < 0.01 and env.state.present[0, 0]
    else:
        assert res.terminated[0].tolist() == [True, True, False]
        assert not env.state.present[0, :2].any()


def test_out_of_road_penalty_and_terminal_switch(geo):
    for terminal in (False, True):
        env = scene(geo, n=1, out_of_road_terminal=terminal)
        r = route_id(env.geo, 0, 1, "straight")
        env.place(0, x=[6.5], y=[-40.0], heading=[NORTH], speed=[0.0], route=[r])  # right corners past x = 7
        res = env.step(still(env))
        assert res.events["out_of_road"][0, 0]
        assert res.reward_terms["out_of_road"][0, 0] == -10.0
        assert res.terminated[0, 0] == terminal


def test_on_road_in_the_box_but_not_on_the_kerb(geo):
    env = scene(geo, n=2)
    r = route_id(env.geo, 0, 1, "right")
    box = env.geo.box_half
    # vehicle 0 inside the box near its middle; vehicle 1 on the kerb disc at the south-east corner
    env.place(0, x=[0.0, box - 1.0], y=[0.0, -box + 1.0], heading=NORTH, speed=0.0, route=r)
    res = env.step(still(env))
    assert res.events["out_of_road"][0].tolist() == [False, True]


@pytest.mark.parametrize("gap, expected", [(8.5, 0.0), (6.5, -0.5 * (5 - 4.0) / 5)])
def test_safe_distance_term(geo, gap, expected):
    env = scene(geo, n=2, safe_distance=True)
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=5.25, y=[-40.0, -40.0 + gap], heading=NORTH, speed=0.0, route=r)
    res = env.step(still(env))
    # the follower's front beam reads gap - half a length; the leader sees nothing ahead
    assert res.reward_terms["safe_distance"][0, 0] == pytest.approx(expected, abs=1e-9)
    assert res.reward_terms["safe_distance"][0, 1] == 0.0


def test_svo_mixing(geo):
    phi = 0.3
    env = scene(geo, n=3, svo=True, svo_phi=phi)
    r = route_id(env.geo, 0, 1, "straight")
    # 0 and 1 are 15 m apart (neighbours), 2 is 40 m away from both
    env.place(0, x=5.25, y=[-30.0, -45.0, -70.0], heading=NORTH, speed=[3.0, 6.0, 9.0], route=r)
    res = env.step(still(env))
    own = np.array([0.3 + 0.1 * 3 / 15, 0.6 + 0.1 * 6 / 15, 0.9 + 0.1 * 9 / 15])
    expected = [math.cos(phi) * own[0] + math.sin(phi) * own[1], math.cos(phi) * own[1] + math.sin(phi) * own[0],
                (math.cos(phi) + math.sin(phi)) * own[2]]
    np.testing.assert_allclose(res.reward[0], expected, atol=1e-5)
    np.testing.assert_allclose(res.reward_terms["svo"][0], np.array(expected) - own, atol=1e-5)


@pytest.mark.parametrize("unit,second_step", [("vehicle_step", -20.0), ("onset", 0.0)])
def test_right_of_way_doubles_the_at_fault_penalty(geo, unit, second_step):
    env = scene(geo, n=2, right_of_way=True, crash_mode="continue", crash_penalty_unit=unit)
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=5.25, y=[-40.0, -36.0], heading=NORTH, speed=0.0, route=r)  # 0 rear-ends 1
    res = env.step(still(env))
    assert res.reward_terms["crash"][0].tolist() == [-20.0, 0.0]
    assert env.step(still(env)).reward_terms["crash"][0].tolist() == [second_step, 0.0]  # still in contact


@pytest.mark.parametrize("unit,middle", [("pair", -20.0), ("vehicle_step", -10.0)])
def test_crash_penalty_unit(geo, unit, middle):
    """The middle of three overlapping vehicles touches two: per pair it pays twice, per vehicle-step once."""
    env = scene(geo, n=3, crash_mode="continue", crash_penalty_unit=unit)
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[3.7, 5.25, 6.8], y=-40.0, heading=NORTH, speed=0.0, route=r)
    res = env.step(still(env))
    assert res.events["crash"][0].tolist() == [1, 2, 1]  # others in contact, whatever the unit
    assert res.reward_terms["crash"][0].tolist() == [-10.0, middle, -10.0]


def test_determinism_by_seed():
    def rollout(seed):
        env = IntersectionVecEnv(num_envs=2, num_vehicles=16)
        res = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        observations = [res.observation]
        for _ in range(30):
            res = env.step(rng.uniform(-1, 1, (2, 16, 2)))
            observations.append(res.observation)
        return np.stack(observations)

    np.testing.assert_array_equal(rollout(5), rollout(5))
    assert not np.array_equal(rollout(5), rollout(6))


def test_smoothness_costs_the_squared_change_of_the_clipped_action(geo):
    env = scene(geo, n=1, penalty_action_change=0.5)
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[5.25], y=[-50.0], heading=[NORTH], speed=[10.0], route=[r])
    first = env.step(np.array([[[0.2, 3.0]]]))  # throttle clipped to 1; the previous action of a fresh vehicle is 0
    assert first.reward_terms["smoothness"][0, 0] == pytest.approx(-0.5 * (0.2 ** 2 + 1.0 ** 2), abs=1e-6)
    same = env.step(np.array([[[0.2, 1.0]]]))
    assert same.reward_terms["smoothness"][0, 0] == 0.0
    turn = env.step(np.array([[[-0.3, -1.0]]]))
    assert turn.reward_terms["smoothness"][0, 0] == pytest.approx(-0.5 * (0.5 ** 2 + 2.0 ** 2), abs=1e-6)
    off = scene(geo, n=1)
    off.place(0, x=[5.25], y=[-50.0], heading=[NORTH], speed=[10.0], route=[r])
    assert off.step(np.array([[[1.0, -1.0]]])).reward_terms["smoothness"][0, 0] == 0.0


def test_target_speed_throttle_is_highway_env_speed_control(geo):
    """Throttle -1..1 names a target speed in min_speed..max_speed; the acceleration is KP_A x the speed error,
    capped at max_acceleration, and the speed settles on the target without overshooting it."""
    env = scene(geo, n=1, throttle="target_speed")
    cfg = env.config
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[5.25], y=[-60.0], heading=[NORTH], speed=[0.0], route=[r])
    to_8 = np.array([[[0.0, 2.0 * (8.0 - cfg.min_speed) / (cfg.max_speed - cfg.min_speed) - 1.0]]])
    env.step(to_8)
    assert env.state.acceleration[0, 0] == pytest.approx(cfg.max_acceleration)  # 8 m/s x 1/0.6 is past the cap
    assert env.state.speed[0, 0] == pytest.approx(cfg.max_acceleration / cfg.policy_frequency)
    speeds = []
    for _ in range(60):
        env.step(to_8)
        speeds.append(env.state.speed[0, 0])
    assert max(speeds) <= 8.0 + 1e-9 and speeds[-1] == pytest.approx(8.0, abs=0.01)
    env.step(np.array([[[0.0, -1.0]]]))
    assert env.state.acceleration[0, 0] == pytest.approx(-cfg.max_acceleration)


def test_a_noisy_target_speed_holds_still_where_a_noisy_acceleration_drifts():
    """The same Gaussian noise on the throttle around standing still: as a target speed the speed reverts to 0,
    as an acceleration it is a random walk (why a queued vehicle could not wait under the old parametrization)."""
    from optima.config import ScenarioConfig
    from optima.sim.physics import throttle_acceleration

    def mean_abs_speed(mode):
        cfg = ScenarioConfig(throttle=mode)
        hold = 2.0 * (0.0 - cfg.min_speed) / (cfg.max_speed - cfg.min_speed) - 1.0 if mode == "target_speed" else 0.0
        rng, speed = np.random.default_rng(0), np.zeros(512)
        for _ in range(300):
            throttle = np.clip(hold + 0.6 * rng.standard_normal(speed.shape), -1, 1)
            speed = np.clip(speed + throttle_acceleration(cfg, throttle, speed) / cfg.policy_frequency,
                            cfg.min_speed, cfg.max_speed)
        return np.abs(speed).mean()

    assert mean_abs_speed("target_speed") < 1.5 < 2.5 < mean_abs_speed("acceleration")


@pytest.mark.parametrize("mode", ["target_speed", "signed_speed"])
def test_target_speed_mappings_span_the_speed_caps_and_invert(mode):
    """Both target-speed throttles reach min_speed at -1 and max_speed at 1, rise monotonically, and the scripted
    drivers' inverse names the throttle of a speed; signed_speed's throttle 0 is a standstill, target_speed's
    is the middle of the range."""
    from optima.config import ScenarioConfig
    from optima.sim.physics import speed_throttle, throttle_target_speed

    cfg = ScenarioConfig(throttle=mode)
    throttle = np.linspace(-1.0, 1.0, 201)
    speed = throttle_target_speed(cfg, throttle)
    assert speed[0] == pytest.approx(cfg.min_speed) and speed[-1] == pytest.approx(cfg.max_speed)
    assert (np.diff(speed) > 0).all()
    np.testing.assert_allclose(speed_throttle(cfg, speed), throttle, atol=1e-12)
    middle = 0.0 if mode == "signed_speed" else (cfg.min_speed + cfg.max_speed) / 2
    assert throttle_target_speed(cfg, np.array(0.0)) == pytest.approx(middle)


def test_signed_speed_throttle_brakes_a_moving_vehicle_to_a_standstill_at_throttle_0(geo):
    env = scene(geo, n=1, throttle="signed_speed")
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[5.25], y=[-60.0], heading=[NORTH], speed=[6.0], route=[r])
    for _ in range(60):  # at the cap for 1.2 s, then the error shrinks 1/6 a step
        env.step(np.zeros((1, 1, 2)))
    assert 0.0 <= env.state.speed[0, 0] < 1e-3


def test_speed_gain_that_overshoots_within_a_step_is_refused():
    from optima.config import ConfigError, ScenarioConfig
    with pytest.raises(ConfigError, match="scenario.speed_gain"):
        ScenarioConfig(throttle="target_speed", speed_gain=20.0)


def test_onset_crash_penalty_is_paid_once_per_contact(geo):
    """Per onset, a contact costs penalty_crash when it starts, nothing while it lasts, and again if it starts
    anew; the middle of three vehicles pays once for each of the two it starts touching."""
    env = scene(geo, n=3, crash_mode="continue", crash_penalty_unit="onset")
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[3.7, 5.25, 6.8], y=-40.0, heading=NORTH, speed=0.0, route=r)
    assert env.step(still(env)).reward_terms["crash"][0].tolist() == [-10.0, -20.0, -10.0]
    held = env.step(still(env))
    assert held.reward_terms["crash"][0].tolist() == [0.0, 0.0, 0.0] and held.events["crash"][0].tolist() == [1, 2, 1]
    env.state.x[0, 0] = -20.0  # vehicle 0 leaves the contact ...
    assert env.step(still(env)).reward_terms["crash"][0].tolist() == [0.0, 0.0, 0.0]
    env.state.x[0, 0] = 3.7  # ... and comes back: a new crash
    assert env.step(still(env)).reward_terms["crash"][0].tolist() == [-10.0, -10.0, 0.0]
    env.place(0, x=[3.7, 5.25, 6.8], y=-40.0, heading=NORTH, speed=0.0, route=r)  # a new episode starts clean
    assert env.step(still(env)).reward_terms["crash"][0].tolist() == [-10.0, -20.0, -10.0]


def test_penalty_in_contact_prices_every_step_of_a_contact_beside_its_onset(geo):
    env = scene(geo, n=3, crash_mode="continue", crash_penalty_unit="onset", penalty_in_contact=2.0)
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[3.7, 5.25, 6.8], y=-40.0, heading=NORTH, speed=0.0, route=r)
    assert env.step(still(env)).reward_terms["crash"][0].tolist() == [-12.0, -22.0, -12.0]
    assert env.step(still(env)).reward_terms["crash"][0].tolist() == [-2.0, -2.0, -2.0]  # still touching


@pytest.mark.parametrize("forfeit", [0.0, 0.5, 1.0])
def test_leaving_the_road_for_good_gives_back_the_share_of_progress_earned(geo, forfeit):
    """With out_of_road_forfeit 1 the progress reward is a potential an exit resets: a vehicle's progress plus its
    exit add up to -penalty_out_of_road wherever it leaves. A vehicle still on the road keeps what it earned."""
    env = scene(geo, n=2, out_of_road_terminal=True, out_of_road_forfeit=forfeit)
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[5.25, 1.75], y=[-60.0, -60.0], heading=[NORTH, NORTH], speed=[10.0, 10.0], route=[r, r - 1])
    earned = np.zeros(2)
    for _ in range(5):
        res = env.step(still(env))
        earned += res.reward_terms["progress"][0]
    assert earned[0] == pytest.approx(5.0, abs=1e-6)
    env.state.x[0, 0] = 9.0  # pushed past the kerb at x = 7
    res = env.step(still(env))
    assert res.terminated[0, 0] and res.events["out_of_road"][0, 0]
    total = earned[0] + res.reward_terms["progress"][0, 0]
    assert res.reward_terms["out_of_road"][0, 0] == pytest.approx(-10.0 - forfeit * total, abs=1e-5)
    assert res.reward_terms["out_of_road"][0, 1] == 0.0  # its neighbour drives on with its progress
