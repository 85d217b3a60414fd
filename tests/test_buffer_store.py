"""The buffer's freshness rule, accounting and shares, without transport."""

import numpy as np
import pytest

from optima.config import OptimaConfig, from_dict
from optima.rl.store import BufferStore, Segment

def config(**buffer):
    return from_dict(OptimaConfig, {"buffer": {"batch_sequences": 4, "capacity_batches": 2.0, **buffer},
                                    "learner": {"instances": 2}})

def segment(version: int, horizon=4, agents=3, active_agents=3, source=("actor-x", 0)):
    mask = np.zeros((horizon, agents), bool)
    mask[:, :active_agents] = True
    f = lambda *shape: np.ones(shape, np.float32)
    return Segment(source=source, observation=f(horizon, agents, 5), neighbours=f(horizon, agents, 2, 7),
                   global_state=f(horizon, 10), action=f(horizon, agents, 2), log_prob=f(horizon, agents),
                   value=f(horizon, agents), reward=f(horizon, agents), done=np.zeros((horizon, agents), bool),
                   mask=mask, version=np.full(horizon, version, np.int64), bootstrap_value=np.zeros(agents, np.float32))

def test_each_learner_gets_a_distinct_share_and_counts_add_up():
    store = BufferStore(config())
    for v in range(3):
        store.add(segment(v, active_agents=2))  # 2 sequences each; the idle slot is not stored
    assert store.counters["sequences_received"] == 6 and store.share == 2
    first, second = store.take_batch(), store.take_batch()
    assert first["log_prob"].shape == (8,) and second["log_prob"].shape == (8,)
    assert store.take_batch() is not None and store.take_batch() is None
    c = store.counters
    assert c["sequences_received"] == c["sequences_served"] + c["sequences_discarded"] + c["sequences_queued"]

def test_stale_sequences_are_discarded_and_batches_stay_fresh():
    store = BufferStore(config(max_version_gap=2.0))
    store.add(segment(0))
    store.add(segment(5))
    store.learner_version = 6
    batch = store.take_batch()
    assert store.counters["sequences_discarded"] == 3
    assert float(batch["mean_version_gap"]) == 1.0 <= 2.0 and int(batch["learner_version"]) == 6
    assert store.discarded_fraction == pytest.approx(0.5)
    c = store.counters
    assert c["sequences_received"] == c["sequences_served"] + c["sequences_discarded"] + c["sequences_queued"]
    assert sum(store.gap_histogram.values()) == 8  # served agent-steps, bucketed by gap

def test_backpressure_flag_follows_capacity():
    store = BufferStore(config())
    assert store.capacity == 8 and store.accepting
    for v in range(3):
        store.add(segment(v))
    assert not store.accepting  # 9 queued >= 8
    store.take_batch()
    assert store.accepting

@pytest.mark.parametrize("mode", ["off", "advantage", "reward"])
def test_normalization_modes(mode):
    store = BufferStore(config(normalization=mode))
    seg = segment(0)
    seg.reward = np.random.default_rng(0).normal(5, 3, seg.reward.shape).astype(np.float32)
    store.add(seg)
    adv = np.concatenate([s.arrays["advantage"] for s in store.queue])
    if mode == "advantage":
        assert abs(adv.mean()) < 1e-3 and adv.std() == pytest.approx(1.0, rel=1e-2)
    elif mode == "off":
        assert adv.mean() > 1.0  # raw rewards of mean 5 against values of 1
    else:
        assert store.reward_scaler.stats.count > 1  # returns were tracked for the stream
