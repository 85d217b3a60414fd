"""PettingZoo and Gymnasium adapters pass the ecosystem's own checks."""

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import optima.sim as sim
from optima.sim.drivers import HUMAN


def test_pettingzoo_parallel_api_test():
    parallel_api_test(sim.parallel_env(num_vehicles=8, horizon=60), num_cycles=200)


def test_pettingzoo_agents_are_the_cavs_among_human_drivers():
    env = sim.parallel_env(num_vehicles=12, horizon=40, human_vehicles=5)
    parallel_api_test(env, num_cycles=100)
    observations, _ = env.reset(seed=2)
    humans = {f"vehicle_{i}" for i in np.flatnonzero(env.core.drivers[0] == HUMAN)}
    assert len(humans) == 5 and len(env.agents) == 7 and set(env.agents) == set(observations)
    assert not humans & set(env.agents)


def test_pettingzoo_episode_runs_to_the_end_and_reports_metrics():
    env = sim.parallel_env(num_vehicles=8, horizon=30, render_mode="rgb_array")
    obs, infos = env.reset(seed=0)
    assert set(obs) == set(env.possible_agents) and env.state().shape == (80,)
    frame = env.render()
    assert frame.shape == (640, 640, 3) and frame.dtype == np.uint8
    last_infos, cost = {}, 0.0
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terms, truncs, last_infos = env.step(actions)
        assert set(obs) == set(rewards) == set(terms) == set(truncs) == set(actions)
        cost += sum(i["cost"] for i in last_infos.values())
    some = next(iter(last_infos.values()))
    assert "episode_metrics" in some and some["episode_metrics"]["episode_steps"] <= 30
    metrics = some["episode_metrics"]  # the Safety-Gymnasium cost: contacts plus exits, summed
    assert cost == pytest.approx(metrics["crash_vehicle"] + metrics["out_of_road"], abs=1e-6)


def test_gymnasium_vector_env_slots_pad_and_autoreset():
    env = gymnasium.make_vec(sim.GYMNASIUM_ID, num_envs=2, num_vehicles=8, horizon=40)
    assert env.num_envs == 16
    obs, info = env.reset(seed=1)
    assert obs.shape == (16, 93) and info["active"].all()
    assert env.single_action_space.shape == (2,)
    ended_once = np.zeros(16, dtype=int)
    for t in range(40):
        obs, rew, term, trunc, info = env.step(env.action_space.sample())
        assert obs.shape == (16, 93) and rew.shape == (16,)
        if "final_obs" in info:
            assert (info["final_obs"][term | trunc] != 0).any()
        padded = ~info["active"]  # finished slots pad with zeros until their environment resets
        assert (obs[padded] == 0).all()
        ended_once += term
    assert t == 39 and (trunc | term).any()
    assert ended_once.max() <= 1
    env.close()


def test_gymnasium_make_gives_one_env_for_all_vehicles():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(sim.GYMNASIUM_ID, num_vehicles=4, horizon=30)
    check_env(env.unwrapped, skip_render_check=True)
    observation, info = env.reset(seed=0)
    assert observation.shape == (4, 93) and info["active"].all()
    for _ in range(30):
        observation, reward, terminated, truncated, info = env.step(np.zeros((4, 2), np.float32))
        assert reward == pytest.approx(float(info["rewards"].sum()), abs=1e-4)
    assert truncated and not terminated and info["episode_metrics"]["episode_steps"] == 30
    with pytest.raises(ValueError, match=r"\(4, 2\)"):
        env.step(np.zeros(2))
