"""The constraint's multipliers on plants and schedules, without a learner: the plain and PID Lagrangian settling
where the cost meets its limit, the floor under the training success, the delayed and success-gated start."""

import math

import numpy as np
import pytest

from optima.algos.ppo.config import PPOConfig
from optima.algos.ppo.constraint import Multiplier
from optima.config import ConfigError, OptimaConfig, from_dict


def closed_loop(cfg: PPOConfig, steps=3000, lag=0.99, start=300.0):
    """A plant whose cost follows 300 / (1 + 2 lambda) with a first-order lag (a policy takes a while to react):
    the limit 25 needs lambda = 5.5."""
    m, cost, lams, costs = Multiplier(cfg), start, [], []
    for _ in range(steps):
        lam = m.update(cost)
        cost = lag * cost + (1 - lag) * 300 / (1 + 2 * lam)
        lams.append(lam)
        costs.append(cost)
    return np.array(lams), np.array(costs)


@pytest.mark.parametrize("constraint", ["lagrangian", "pid"])
def test_the_multiplier_settles_where_the_cost_meets_the_limit(constraint):
    lams, costs = closed_loop(PPOConfig(constraint=constraint, cost_limit=25.0), steps=6000)
    assert lams[-1] == pytest.approx(5.5, rel=0.05) and costs[-1] == pytest.approx(25.0, rel=0.05)
    assert lams.min() >= 0 and lams.max() <= 100


def test_the_pid_multiplier_overshoots_less_than_the_plain_one_on_a_slow_policy():
    plain, plain_cost = closed_loop(PPOConfig(constraint="lagrangian"), lag=0.995)
    pid, pid_cost = closed_loop(PPOConfig(constraint="pid"), lag=0.995)
    assert pid.max() < plain.max()
    assert pid_cost.min() > plain_cost.min()  # it drives the cost less far below the limit


def test_the_multiplier_is_clipped_ignores_missing_costs_and_stays_zero_when_off():
    m = Multiplier(PPOConfig(constraint="lagrangian", multiplier_lr=10.0, multiplier_max=3.0))
    assert m.update(1e6) == 3.0 and m.update(math.nan) == 3.0
    assert m.update(0.0) == 0.0 and m.update(0.0) == 0.0  # never below zero
    off = Multiplier(PPOConfig(constraint="off", multiplier_init=2.0))
    assert off.update(1e6) == 0.0
    pid = Multiplier(PPOConfig(constraint="pid"))
    for _ in range(50):
        pid.update(0.0)
    assert float(pid.integral) == 0.0 and pid.lam == 0.0  # the integral winds no lower than zero


def jamming_loop(cfg: PPOConfig, steps=8000, lag=0.99):
    """A plant that jams as it is pressed: its cost falls with lambda only to 100 (the limit 25 is unreachable),
    and its training success falls as 1 / (1 + (lambda / 20)^2) (a policy slowed into standing still)."""
    m, cost, lams, successes = Multiplier(cfg), 300.0, [], []
    for _ in range(steps):
        success = 1.0 / (1.0 + (m.lam / 20.0) ** 2)
        lam = m.update(cost, episode_success=success)
        cost = lag * cost + (1 - lag) * (100.0 + 200.0 / (1 + lam))
        lams.append(lam)
        successes.append(success)
    return np.array(lams), np.array(successes)


def test_below_its_success_floor_the_cost_multiplier_yields_instead_of_jamming_the_policy():
    """ppo.constraint_success_floor: with an unreachable limit the multiplier of a plain PID climbs to its cap
    and the success to nothing; with a floor of 0.9 it settles where the success holds near the floor."""
    pressed, pressed_success = jamming_loop(PPOConfig(constraint="pid", cost_limit=25.0))
    floored, floored_success = jamming_loop(PPOConfig(constraint="pid", cost_limit=25.0,
                                                      constraint_success_floor=0.9))
    assert pressed[-1] == 100.0 and pressed_success[-1] < 0.05
    assert floored_success[-1000:].min() > 0.8 and floored[-1] < 10.0
    assert floored.max() > 5.0  # it pressed while the success allowed
    lagrangian, success = jamming_loop(PPOConfig(constraint="lagrangian", cost_limit=25.0,
                                                 constraint_success_floor=0.9))
    assert success[-1000:].min() > 0.8


def test_the_success_floor_is_relative_to_the_best_success_yields_by_the_shortfall_and_not_for_travel():
    """A success climbing from the reward alone's 0.7 never yields; a fall below floor x its best does, in
    proportion; the best travels with a checkpoint's state; the travel time's multiplier never yields."""
    cfg = PPOConfig(constraint="pid", cost_limit=25.0, constraint_success_floor=0.8, travel_limit=300.0)
    cost, travel = Multiplier(cfg), Multiplier(cfg, cfg.travel_limit, cfg.travel_gain)
    assert cost.yielding(math.nan) == 1.0 and math.isnan(float(cost.peak_success))
    for success in np.linspace(0.7, 1.0, 100):
        assert cost.update(250.0, episode_success=success) > 0 and cost.yielding(success) == 1.0
    assert cost.yielding(0.81) == 1.0 and cost.yielding(0.6) == pytest.approx(0.75)
    assert travel.yielding(0.0) == 1.0
    before = float(cost.integral)
    cost.update(250.0, episode_success=0.4)
    assert float(cost.integral) == pytest.approx(before * 0.5)
    resumed = Multiplier(cfg)
    resumed.load_state_dict(cost.state_dict())
    assert resumed.yielding(0.6) == pytest.approx(0.75)



def test_the_floor_yields_at_its_pace_by_how_deep_and_how_long_the_shortfall_is():
    """ppo.constraint_floor_updates: a shallow dip (0.864 under a floor of 0.877) held 183 updates costs a
    paced integral a few percent where the per-update yield (1) takes almost all of it; a standstill yields
    about exp(-1) per pace, never all at once; pace 1 is the share success / (floor x best) per update."""
    def dipped(pace: int, success: float, updates: int) -> float:
        m = Multiplier(PPOConfig(constraint="pid", cost_limit=25.0, constraint_success_floor=0.9,
                                 constraint_floor_updates=pace))
        for _ in range(400):
            m.update(100.0, episode_success=0.974)  # pressed while driving: the integral grows
        before = float(m.integral)
        for _ in range(updates):
            m.update(100.0, episode_success=success)
        return float(m.integral) / before

    assert dipped(1, 0.864, 183) < 0.1
    assert 0.95 < dipped(122, 0.864, 183) < 1.0
    assert dipped(122, 0.0, 1) == pytest.approx(1 - 1 / 122)
    assert dipped(122, 0.0, 122) == pytest.approx(math.exp(-1), rel=0.01)
    assert dipped(1, 0.5, 1) == pytest.approx(0.5 / (0.9 * 0.974))
    with pytest.raises(ConfigError, match="constraint_floor_updates"):
        from_dict(OptimaConfig, {"ppo": {"constraint_floor_updates": 0}})

def test_a_delayed_constraint_waits_then_anneals_its_limit():
    """ppo.constraint_delay: the multiplier stays at its initial value and the limit at its start until that
    fraction of the budget, then the curriculum runs its own fraction."""
    cfg = PPOConfig(constraint="pid", cost_limit=100.0, cost_limit_start=1000.0, cost_limit_anneal=0.2,
                    constraint_delay=0.5)
    m = Multiplier(cfg)
    assert m.update(1e6, progress=0.1) == 0.0 and m.update(1e6, progress=0.49) == 0.0
    assert math.isnan(float(m.smoothed))  # nothing measured while it waits
    assert m.limit(0.3) == 1000.0 and m.limit(0.6) == pytest.approx(550.0) and m.limit(0.8) == 100.0
    assert m.update(1e6, progress=0.5) > 0.0
    with pytest.raises(ConfigError, match="constraint_delay"):
        from_dict(OptimaConfig, {"ppo": {"constraint_delay": 0.9, "cost_limit_anneal": 0.2}})


def test_a_constraint_that_waits_for_success_starts_where_it_is_reached_and_stays_on():
    """ppo.constraint_start_success: past constraint_delay the multiplier waits for the training success; the
    start is fixed at the first update that sees it, the limit's curriculum runs from there, and a later dip in
    success does not stop the constraint."""
    cfg = PPOConfig(constraint="pid", cost_limit=100.0, cost_limit_start=1000.0, cost_limit_anneal=0.2,
                    constraint_delay=0.2, constraint_start_success=0.8)
    m = Multiplier(cfg)
    assert m.update(1e6, progress=0.1, episode_success=0.9) == 0.0  # before the delay, whatever the success
    assert m.update(1e6, progress=0.3, episode_success=0.79) == 0.0
    assert m.update(1e6, progress=0.35, episode_success=math.nan) == 0.0  # no measure yet: it waits
    assert math.isnan(m.start) and m.limit(0.6) == 1000.0
    assert m.update(1e6, progress=0.4, episode_success=0.8) > 0.0
    assert m.start == 0.4 and m.limit(0.5) == pytest.approx(550.0) and m.limit(0.7) == 100.0
    lam = m.lam
    assert m.update(1e6, progress=0.45, episode_success=0.1) >= lam and m.start == 0.4


def test_a_constraint_that_waits_for_success_starts_by_its_deadline():
    cfg = PPOConfig(constraint="lagrangian", constraint_delay=0.2, constraint_start_success=0.9,
                    constraint_start_by=0.5)
    m = Multiplier(cfg)
    assert m.update(1e6, progress=0.49, episode_success=0.3) == 0.0
    assert m.update(1e6, progress=0.5, episode_success=0.3) > 0.0 and m.start == 0.5
    without = Multiplier(PPOConfig(constraint="lagrangian", constraint_delay=0.2))  # no success needed
    assert without.start == 0.2 and without.update(1e6, progress=0.2) > 0.0
    with pytest.raises(ConfigError, match="constraint_start_by"):
        from_dict(OptimaConfig, {"ppo": {"constraint_delay": 0.3, "constraint_start_by": 0.2}})
