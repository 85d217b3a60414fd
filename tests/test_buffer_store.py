"""The buffer's on-policy queue: freshness rule, accounting, shares, per-environment rows; no transport."""

import numpy as np
import pytest

from optima.algos.ppo.store import OnPolicyStore
from optima.config import OptimaConfig, from_dict


def config(policy="ctde", **buffer):
    return from_dict(OptimaConfig, {"buffer": {"batch_sequences": 4, "capacity_batches": 2.0, **buffer},
                                    "learner": {"instances": 2}, "algo": {"policy": policy}})


def segment(version: int, horizon=4, agents=3, active_agents=3, seed=0):
    rng = np.random.default_rng(seed)
    mask = np.zeros((horizon, agents), bool)
    mask[:, :active_agents] = True
    f = lambda *shape: rng.normal(size=shape).astype(np.float32)
    agent = {"observation": f(horizon, agents, 5), "neighbours": f(horizon, agents, 2, 7),
             "action": f(horizon, agents, 2), "log_prob": f(horizon, agents), "value": f(horizon, agents),
             "cost_value": f(horizon, agents), "travel_value": f(horizon, agents),
             "reward": np.ones((horizon, agents), np.float32), "cost": np.zeros((horizon, agents), np.float32),
             "travel": mask.astype(np.float32), "arrived": np.zeros((horizon, agents), bool),
             "done": np.zeros((horizon, agents), bool), "mask": mask}
    env = {"global_state": f(horizon, 10), "policy_version": np.full(horizon, version, np.int64)}
    return agent, env, {name: np.zeros(agents, np.float32) for name in ("value", "cost_value", "travel_value")}


def test_each_learner_gets_a_distinct_share_and_counts_add_up():
    store = OnPolicyStore(config())
    for v in range(3):
        store.add(("actor-x", 0), *segment(v, active_agents=2))  # 2 sequences each; the idle slot is not stored
    assert store.counters["sequences_received"] == 6 and store.share == 2
    first, second = store.take_batch(), store.take_batch()
    assert first[0]["log_prob"].shape == (8,) and second[0]["log_prob"].shape == (8,)
    assert store.take_batch() is not None and store.take_batch() is None
    c = store.counters
    assert c["sequences_received"] == c["sequences_served"] + c["sequences_discarded"] + c["sequences_queued"]


def test_global_state_travels_once_per_environment_step():
    store = OnPolicyStore(config())
    agent, env, tail = segment(0)
    store.add(("a", 0), agent, env, tail)
    batch_agent, batch_env, _ = store.take_batch()  # 2 sequences of 4 steps, the same 4 env-steps
    assert batch_env["global_state"].shape == (4, 10)
    np.testing.assert_array_equal(batch_env["global_state"][batch_agent["env_row"]],
                                  np.concatenate([env["global_state"]] * 2))
    np.testing.assert_array_equal(batch_agent["observation"][:4], agent["observation"][:, 0])


def test_stale_sequences_are_discarded_and_batches_stay_fresh():
    store = OnPolicyStore(config(max_version_gap=2.0))
    store.add(("a", 0), *segment(0))
    store.add(("a", 0), *segment(5))
    store.learner_version = 6
    _, _, info = store.take_batch()
    assert store.counters["sequences_discarded"] == 3
    assert info["mean_version_gap"] == 1.0 <= 2.0 and info["learner_version"] == 6
    assert store.discarded_fraction == pytest.approx(0.5)
    c = store.counters
    assert c["sequences_received"] == c["sequences_served"] + c["sequences_discarded"] + c["sequences_queued"]
    assert sum(store.gap_histogram.values()) == 8  # served agent-steps, bucketed by gap


def test_gap_buckets_count_each_gap_in_the_largest_bucket_at_or_below_it():
    from optima.algos.ppo.store import GAP_BUCKETS, gap_bucket_counts

    gaps = np.array([-3.0, 0.0, 0.9, 1.0, 3.5, 4.0, 7.99, 8.0, 63.0, 64.0, 1e6])
    slow = {b: 0 for b in GAP_BUCKETS}
    for g in gaps:  # the rule one gap at a time
        slow[max(b for b in GAP_BUCKETS if b <= max(int(g), 0))] += 1
    assert gap_bucket_counts(gaps).tolist() == list(slow.values())


def test_ctce_units_are_whole_segments():
    store = OnPolicyStore(config(policy="ctce"))
    store.add(("a", 0), *segment(0))
    agent, env, _ = store.take_batch()  # a share of 2 sequences takes the whole segment of 3
    assert len(agent["env_row"]) == 12 and store.counters["sequences_served"] == 3


def test_backpressure_flag_follows_capacity():
    store = OnPolicyStore(config())
    assert store.capacity == 8 and store.accepting
    for v in range(3):
        store.add(("a", 0), *segment(v))
    assert not store.accepting  # 9 queued >= 8
    store.take_batch()
    assert store.accepting


@pytest.mark.parametrize("mode", ["off", "advantage", "reward"])
def test_normalization_modes(mode):
    store = OnPolicyStore(config(normalization=mode))
    agent, env, tail = segment(0)
    agent["reward"] = np.random.default_rng(0).normal(5, 3, agent["reward"].shape).astype(np.float32)
    agent["value"][:] = 1.0
    store.add(("a", 0), agent, env, tail)
    adv = np.concatenate([u.segment["agent"]["advantage"][:, u.columns].ravel() for u in store.queue])
    if mode == "advantage":
        assert abs(adv.mean()) < 1e-3 and adv.std() == pytest.approx(1.0, rel=1e-2)
    elif mode == "off":
        assert adv.mean() > 1.0  # raw rewards of mean 5 against values of 1
    else:
        assert store.reward_scaler.stats.count > 1  # returns were tracked for the stream
    restored = OnPolicyStore(config(normalization=mode))
    restored.load_state(store.state())
    assert restored.state() == store.state()
