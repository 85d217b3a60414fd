"""The per-slot driver seam (optima/sim/drivers.py): traffic driven inside the simulator is the same traffic a
policy would drive with the same controller outside it, and only agents reach the policy."""

import numpy as np
import pytest

from optima.sim.core import IntersectionVecEnv
from optima.sim.drivers import POLICY, SCRIPTED
from optima.sim.scripted import route_follower

N, E, TRAFFIC = 8, 2, slice(4, 8)


def _envs():
    kwargs = dict(num_vehicles=N, horizon=120, crash_mode="rigid", safe_distance=True, right_of_way=True)
    inside, outside = IntersectionVecEnv(num_envs=E, **kwargs), IntersectionVecEnv(num_envs=E, **kwargs)
    inside.drivers = [POLICY] * 4 + [SCRIPTED] * 4
    return inside, outside


def test_traffic_driven_inside_moves_as_the_same_controller_outside_and_is_no_agent():
    inside, outside = _envs()
    a, b = inside.reset(seed=3), outside.reset(seed=3)
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(300):
        policy = rng.uniform(-1, 1, (E, N, 2))
        mine = policy.copy()
        mine[:, TRAFFIC] = np.nan  # nobody reads the policy's actions for traffic
        theirs = policy.copy()
        theirs[:, TRAFFIC] = route_follower(outside, b)[:, TRAFFIC]
        a, b = inside.step(mine), outside.step(theirs)
        for name in ("x", "y", "heading", "speed"):
            np.testing.assert_array_equal(getattr(inside.state, name), getattr(outside.state, name), err_msg=name)
        assert not a.active[:, TRAFFIC].any() and not a.terminated[:, TRAFFIC].any()
        assert not a.truncated[:, TRAFFIC].any() and not a.reward[:, TRAFFIC].any() and not a.cost[:, TRAFFIC].any()
        np.testing.assert_array_equal(a.active[:, :4], b.active[:, :4])
        np.testing.assert_array_equal(a.reward[:, :4], b.reward[:, :4])
        np.testing.assert_array_equal(a.cost[:, :4], b.cost[:, :4])
        assert a.reward.dtype == b.reward.dtype == np.float32
        np.testing.assert_equal(a.episode_metrics, b.episode_metrics)  # traffic counts in the metrics alike (NaN = NaN)
        resets += int(a.env_done.sum())
    assert resets >= 2  # the horizon reset both environments: drivers hold across resets
    assert (inside.drivers[:, TRAFFIC] == SCRIPTED).all()


def test_all_policy_is_the_default_and_bad_driver_codes_are_named():
    env = IntersectionVecEnv(num_envs=E, num_vehicles=N)
    assert (env.drivers == POLICY).all()
    with pytest.raises(ValueError, match=r"shape \(8,\) or \(2, 8\)"):
        env.drivers = [POLICY] * 3
    with pytest.raises(ValueError, match="codes in"):
        env.drivers = [7] * N
    with pytest.raises(TypeError, match="integer codes"):
        env.drivers = np.zeros(N)
    with pytest.raises(ValueError):
        env.drivers.flags.writeable = True
        env.drivers[0, 0] = SCRIPTED
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or inf for 1 active agent"):
        actions = np.zeros((E, N, 2))
        actions[1, 2] = np.nan
        env.step(actions)
