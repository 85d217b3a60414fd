"""The batched core's interface: shapes, masks, auto-reset, observations, and clear errors for bad input."""

import math

import re

import numpy as np
import pytest

from optima.config import ConfigError, ScenarioConfig, from_dict
from optima.sim import obs
from optima.sim.core import REWARD_TERMS, IntersectionVecEnv
from conftest import route_id


def test_shapes_and_layout():
    env = IntersectionVecEnv(num_envs=3)
    res = env.reset(seed=1)
    assert env.observation_size == 93 and env.layout.lidar == slice(21, 93)
    assert res.observation.shape == (3, 40, 93) and res.observation.dtype == np.float32
    assert res.global_state.shape == (3, 400) and res.neighbours.shape == (3, 40, 6, 7)
    assert res.active.all()
    res = env.step(np.zeros((3, 40, 2), dtype=np.float32))
    assert set(res.reward_terms) == set(REWARD_TERMS)
    np.testing.assert_allclose(res.reward, sum(res.reward_terms.values()), atol=1e-5)
    lidar = res.observation[..., env.layout.lidar]
    assert lidar.min() >= 0 and lidar.max() <= 1 and (lidar < 1).any()


def test_spawn_layout_five_per_lane_and_spacing():
    env = IntersectionVecEnv(num_envs=1)
    env.reset(seed=3)
    st, routes = env.state, env.geo.routes
    lanes = {}
    for i in range(40):
        key = (int(routes.entry_arm[st.route[0, i]]), int(routes.lane[st.route[0, i]]))
        lanes.setdefault(key, []).append((st.x[0, i], st.y[0, i]))
    assert len(lanes) == 8 and all(len(v) == 5 for v in lanes.values())
    for points in lanes.values():
        p = np.array(points)
        gaps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert gaps.min() >= 8.0


def test_neighbours_nearest_first_within_radius():
    env = IntersectionVecEnv(num_envs=1, num_vehicles=4, neighbours=2)
    env.reset(seed=0)
    r = route_id(env.geo, 0, 1, "straight")
    res = env.place(0, x=5.25, y=[-60.0, -52.0, -45.0, -30.0], heading=math.pi / 2, speed=0.0, route=r)
    assert res.neighbour_index[0, 0].tolist() == [1, 2]  # 8 m and 15 m; 30 m is beyond the 20 m radius
    assert res.neighbour_index[0, 3].tolist() == [2, -1]
    n = res.neighbours[0, 0, 0]
    assert n[0] == pytest.approx(8.0 / 20.0, abs=1e-6) and n[1] == pytest.approx(0.0, abs=1e-6) and n[6] == 1.0
    assert (res.neighbours[0, 3, 1] == 0).all()


def test_auto_reset_returns_final_observation_and_metrics():
    env = IntersectionVecEnv(num_envs=2, num_vehicles=8, horizon=5)
    env.reset(seed=0)
    for t in range(5):
        res = env.step(np.zeros((2, 8, 2)))
    assert res.env_done.all() and res.truncated.all() and res.final_observation is not None
    assert set(res.episode_metrics) == {0, 1} and res.episode_metrics[0]["episode_steps"] == 5
    assert res.active.all() and (env.steps == 0).all()
    assert not np.array_equal(res.final_observation, res.observation)


def test_done_slots_are_masked_and_ignore_actions():
    env = IntersectionVecEnv(num_envs=1, num_vehicles=2, crash_mode="remove")
    env.reset(seed=0)
    r = route_id(env.geo, 0, 1, "straight")
    env.place(0, x=[5.25, 5.25, ], y=[-40.0, -37.0], heading=math.pi / 2, speed=0.0, route=r)
    env.step(np.zeros((1, 2, 2)))  # both crash and are removed: the env ends and resets
    env.place(0, x=[5.25, 1.75], y=[-40.0, -60.0], heading=math.pi / 2, speed=0.0, route=r,
              present=[True, False])
    actions = np.zeros((1, 2, 2))
    actions[0, 1] = np.nan  # a masked slot may carry anything
    res = env.step(actions)
    assert not res.active[0, 1] and (res.observation[0, 1] == 0).all() and res.reward[0, 1] == 0


@pytest.mark.parametrize("actions, error, text", [
    (np.zeros((1, 40, 3)), ValueError, "shape"),
    (np.zeros((2, 40, 2)), ValueError, "shape"),
    (np.zeros((1, 40, 2), dtype=np.int64), TypeError, "floating"),
    (np.full((1, 40, 2), np.nan), ValueError, "NaN"),
    (np.full((1, 40, 2), np.inf), ValueError, "NaN or inf"),
])
def test_bad_actions_are_rejected_by_name(actions, error, text):
    env = IntersectionVecEnv(num_envs=1)
    env.reset(seed=0)
    with pytest.raises(error, match=text):
        env.step(actions)


def config_sections():
    import dataclasses
    import typing

    from optima.config import OptimaConfig

    hints = typing.get_type_hints(OptimaConfig)
    return [(f.name, hints[f.name]) for f in dataclasses.fields(OptimaConfig) if dataclasses.is_dataclass(hints[f.name])]


@pytest.mark.parametrize("section,cls", config_sections(), ids=[name for name, _ in config_sections()])
def test_every_number_of_the_config_declares_its_bounds(section, cls):
    """A new int or float key without In[...] bounds fails here: unbounded, a value that sizes memory or cannot
    run (a negative seed, 100,000 evaluation environments, a 100,000-wide layer) passes validation."""
    import dataclasses
    import typing

    from optima.configtools import bounds_of

    hints, bounds = typing.get_type_hints(cls), bounds_of(cls)
    numeric = lambda t: t in (int, float) or (typing.get_origin(t) is tuple and all(
        a in (int, float, Ellipsis) for a in typing.get_args(t)))
    assert not [f.name for f in dataclasses.fields(cls) if numeric(hints[f.name]) and f.name not in bounds]
    for name, bound in bounds.items():  # the default itself is inside its bounds
        default = getattr(cls(), name) if section != "scenario" else getattr(ScenarioConfig(), name)
        assert all(bound.holds(v) for v in (default if isinstance(default, tuple) else (default,))), name


@pytest.mark.parametrize("override", ["actor.seed=-1", "transport.block_wait_before_close_ms=-5",
                                      "run.eval_envs=100000", "algo.hidden=[100000, 100000]",
                                      "buffer.replay_capacity=10000000000", "ppo.gamma=1.5"])
def test_a_value_out_of_its_bounds_is_refused_naming_the_key(override):
    from optima.config import load_config

    with pytest.raises(ConfigError, match=re.escape(override.split("=")[0]) + " must be in"):
        load_config(None, [override])


def test_step_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match="reset"):
        IntersectionVecEnv(num_envs=1).step(np.zeros((1, 40, 2)))


def test_config_errors_name_the_problem():
    with pytest.raises(ConfigError, match="unknown config key.*'vehicles'"):
        from_dict(ScenarioConfig, {"vehicles": 40})
    with pytest.raises(ConfigError, match="exceeds the spawn slots"):
        ScenarioConfig(num_vehicles=41)
    with pytest.raises(ConfigError, match="crash_mode"):
        ScenarioConfig(crash_mode="bounce")
    with pytest.raises(ConfigError, match="max_speed"):
        ScenarioConfig(max_speed=-1.0)
    with pytest.raises(ConfigError, match="num_vehicles: expected"):
        from_dict(ScenarioConfig, {"num_vehicles": "forty"})
    with pytest.raises(ConfigError, match="unknown config key"):
        IntersectionVecEnv(num_envs=1, lidar_cells=16)
    cfg = from_dict(ScenarioConfig, {"num_vehicles": 8, "initial_speed": [1, 2]})
    assert cfg.initial_speed == (1.0, 2.0)
    from optima.config import load_config

    assert load_config(None, ["buffer.normalization=off"]).buffer.normalization == "off"  # YAML's false, meant


def test_observation_features_are_named():
    layout = obs.ObservationLayout.of(ScenarioConfig())
    assert len(layout.names) == layout.size == 93
    assert layout.names[:3] == ("speed", "steering", "yaw_rate") and layout.names[-1] == "lidar_71"


def test_neighbour_kernel_matches_numpy_reference(rng):
    from optima.sim import kernels

    cfg = ScenarioConfig()
    e, n, k = 3, 40, 6
    x, y = rng.uniform(-30, 30, (e, n)), rng.uniform(-30, 30, (e, n))
    heading, speed = rng.uniform(-np.pi, np.pi, (e, n)), rng.uniform(-5, 15, (e, n))
    index = rng.integers(-1, n, (e, n, k))
    out = np.empty((e, n, k, 7), dtype=np.float32)
    kernels.neighbour_features(index, x, y, heading, speed, cfg.neighbour_radius, cfg.max_speed, out)
    np.testing.assert_allclose(out, obs.build_neighbours(cfg, index, x, y, heading, speed), atol=1e-5)


def test_nearest_neighbours_kernel_matches_a_stable_sort(rng):
    """Nearest first, ties in index order (rounded distances make many), only present ones within the radius,
    -1 padded."""
    from optima.sim import kernels

    e, n, k, radius = 4, 40, 6, 20.0
    distance = np.round(rng.uniform(0.0, 30.0, (e, n, n)))
    distance[:, np.arange(n), np.arange(n)] = np.inf
    distance[0, 3] = np.inf  # an agent with no one in reach
    present = rng.random((e, n)) < 0.9  # the absent are no one's neighbours and have none
    out = np.empty((e, n, k), dtype=np.int64)
    kernels.nearest_neighbours(distance, present, radius, out)
    for env in range(e):
        for i in range(n):
            order = [j for j in np.argsort(distance[env, i], kind="stable")
                     if distance[env, i, j] <= radius and present[env, j] and present[env, i]][:k]
            assert out[env, i].tolist() == order + [-1] * (k - len(order))
    assert (out[~present] == -1).all() and (out[present] >= 0).any()



def test_contact_pairs_kernel_lists_what_numpy_lists(rng):
    """The touching pairs i < j with an acting member, in np.nonzero's order (the fault and penalty sums
    follow that order)."""
    from optima.sim import kernels

    for e, n in ((1, 1), (3, 9), (8, 40)):
        upper = rng.random((e, n, n)) < 0.1
        contact = np.triu(upper, 1) | np.triu(upper, 1).transpose(0, 2, 1)  # symmetric, as pairwise fills it
        acted = rng.random((e, n)) < 0.7
        ee, ii, jj = np.nonzero(np.triu(contact, 1))
        keep = acted[ee, ii] | acted[ee, jj]
        got = kernels.contact_pairs(contact, acted)
        for a, b in zip(got, (ee[keep], ii[keep], jj[keep])):
            np.testing.assert_array_equal(a, b)
        assert n == 1 or len(got[0]) > 0

def test_fewer_vehicles_spawn_in_the_nearest_slots_and_count_as_the_episode():
    """spawn_vehicles (the vehicle-count curriculum) fills the nearest slots of every lane, leaves the rest
    empty, and success_rate is over the vehicles the episode had; a change applies from the next reset."""
    env = IntersectionVecEnv(num_envs=2, horizon=3)
    full = env.reset(seed=0)
    env.spawn_vehicles = 16
    assert env.state.present.all() and env.spawned.tolist() == [40, 40]  # the running episodes keep theirs
    for _ in range(3):
        res = env.step(np.zeros((2, 40, 2)))
    assert env.state.present.sum(axis=1).tolist() == [16, 16] and env.spawned.tolist() == [16, 16]
    assert res.active[:, :16].all() and not res.active[:, 16:].any()
    assert full.observation.shape == res.observation.shape  # the same slots, fewer of them filled
    for _ in range(3):
        res = env.step(np.zeros((2, 40, 2)))
    metrics = res.episode_metrics[0]
    assert metrics["success_rate"] == metrics["success"] / 16
    with pytest.raises(ValueError, match="spawn_vehicles must be in"):
        env.spawn_vehicles = 0
    assert env.spawn_vehicles == 16


def test_vehicle_curriculum_config():
    from optima.config import OptimaConfig

    cfg = from_dict(OptimaConfig, {"actor": {"vehicle_curriculum": [16, 24, 32], "curriculum_stage_updates": 100}})
    assert [cfg.actor.vehicles_at(v, 40) for v in (0, 99, 100, 250, 300, 10_000)] == [16, 16, 24, 32, 40, 40]
    assert from_dict(OptimaConfig, {}).actor.vehicles_at(0, 40) == 40  # no curriculum: the full scenario
    for bad, text in (([24, 16], "increasing order"), ([0, 8], "vehicle_curriculum must be in"),
                      ([8, 41], "at most scenario.num_vehicles")):
        with pytest.raises(ConfigError, match=text):
            from_dict(OptimaConfig, {"actor": {"vehicle_curriculum": bad}})
