"""The buffer's on-policy queue: freshness rule, accounting, shares, per-environment rows, the critic's values and
GAE; no transport."""

import numpy as np
import pytest
import torch

from optima.algos import make_critic, make_policy
from optima.algos.ppo.store import OnPolicyStore
from optima.config import OptimaConfig, from_dict
from optima.rl.nets import Rows
from optima.sim.core import IntersectionVecEnv


class FeatureCritic:
    """Values read off the first observation feature (the cost's its negative, the travel time's twice it), zero
    where a vehicle is inactive, as the real critic leaves them: what the tests can predict."""

    def __init__(self):
        self.ready, self.calls = True, []

    def __call__(self, segments):
        self.calls.append(len(segments))
        out = []
        for seg in segments:
            steps = np.where(seg["agent"]["mask"], seg["agent"]["observation"][..., 0], 0.0).astype(np.float32)
            tail = np.where(seg["tail"]["mask"], seg["tail"]["observation"][..., 0], 0.0).astype(np.float32)
            out.append({"value": (steps, tail), "cost_value": (-steps, -tail), "travel_value": (2 * steps, 2 * tail)})
        return out


def store_of(cfg, critic=None):
    return OnPolicyStore(cfg, critic or FeatureCritic())


def config(policy="ctde", **buffer):
    return from_dict(OptimaConfig, {"buffer": {"batch_sequences": 4, "capacity_batches": 2.0, **buffer},
                                    "learner": {"instances": 2}, "algo": {"policy": policy}})


def segment(version: int, horizon=4, agents=3, active_agents=3, seed=0):
    rng = np.random.default_rng(seed)
    mask = np.zeros((horizon, agents), bool)
    mask[:, :active_agents] = True
    f = lambda *shape: rng.normal(size=shape).astype(np.float32)
    agent = {"observation": f(horizon, agents, 5), "neighbours": f(horizon, agents, 2, 7),
             "action": f(horizon, agents, 2), "log_prob": f(horizon, agents),
             "reward": np.ones((horizon, agents), np.float32), "cost": np.zeros((horizon, agents), np.float32),
             "travel": mask.astype(np.float32), "arrived": np.zeros((horizon, agents), bool),
             "done": np.zeros((horizon, agents), bool), "mask": mask}
    env = {"global_state": f(horizon, 10), "policy_version": np.full(horizon, version, np.int64)}
    tail = {"observation": f(agents, 5), "neighbours": f(agents, 2, 7), "mask": mask[-1].copy(),
            "global_state": f(10)}
    return agent, env, tail


def test_each_learner_gets_a_distinct_share_and_counts_add_up():
    store = store_of(config())
    for v in range(3):
        store.add(("actor-x", 0), *segment(v, active_agents=2))  # 2 sequences each; the idle slot is not stored
    assert store.counters["sequences_received"] == 6 and store.share == 2
    first, second = store.take_batch(), store.take_batch()
    assert first[0]["log_prob"].shape == (8,) and second[0]["log_prob"].shape == (8,)
    assert store.take_batch() is not None and store.take_batch() is None
    c = store.counters
    assert c["sequences_received"] == c["sequences_served"] + c["sequences_discarded"] + c["sequences_queued"]


def test_global_state_travels_once_per_environment_step():
    store = store_of(config())
    agent, env, tail = segment(0)
    store.add(("a", 0), agent, env, tail)
    batch_agent, batch_env, _ = store.take_batch()  # 2 sequences of 4 steps, the same 4 env-steps
    assert batch_env["global_state"].shape == (4, 10)
    np.testing.assert_array_equal(batch_env["global_state"][batch_agent["env_row"]],
                                  np.concatenate([env["global_state"]] * 2))
    np.testing.assert_array_equal(batch_agent["observation"][:4], agent["observation"][:, 0])


def test_stale_sequences_are_discarded_and_batches_stay_fresh():
    store = store_of(config(max_version_gap=2.0))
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
    store = store_of(config(policy="ctce"))
    store.add(("a", 0), *segment(0))
    agent, env, _ = store.take_batch()  # a share of 2 sequences takes the whole segment of 3
    assert len(agent["env_row"]) == 12 and store.counters["sequences_served"] == 3


def test_backpressure_flag_follows_capacity():
    store = store_of(config())
    assert store.capacity == 8 and store.accepting
    for v in range(3):
        store.add(("a", 0), *segment(v))
    assert not store.accepting  # 9 queued >= 8
    store.take_batch()
    assert store.accepting


@pytest.mark.parametrize("mode", ["off", "advantage", "reward"])
def test_normalization_modes(mode):
    store = store_of(config(normalization=mode, batch_sequences=6))
    agent, env, tail = segment(0)
    agent["reward"] = np.random.default_rng(0).normal(5, 3, agent["reward"].shape).astype(np.float32)
    agent["observation"][..., 0] = 1.0  # values of 1
    store.add(("a", 0), agent, env, tail)
    adv = store.take_batch()[0]["advantage"]
    if mode == "advantage":
        assert abs(adv.mean()) < 1e-3 and adv.std() == pytest.approx(1.0, rel=1e-2)
    elif mode == "off":
        assert adv.mean() > 1.0  # raw rewards of mean 5 against values of 1
    else:
        assert store.reward_scaler.stats.count > 1  # returns were tracked for the stream
    restored = store_of(config(normalization=mode))
    restored.load_state(store.state())
    assert restored.state() == store.state()


def test_no_batch_is_served_before_the_critic_has_weights_and_each_segment_is_valued_once():
    critic = FeatureCritic()
    critic.ready = False
    store = store_of(config(), critic)
    for v in range(3):
        store.add(("a", 0), *segment(v, seed=v))
    assert store.take_batch() is None and critic.calls == [] and store.queued_sequences == 9
    critic.ready = True
    store.take_batch()  # 2 of the first segment's 3 sequences
    store.take_batch()  # its third and one of the second's
    assert critic.calls == [1, 1]


def test_the_served_advantages_are_gae_of_the_scaled_rewards_against_the_critics_values():
    """Values read at each step and after the last (the tail bootstrap), returns = advantage + value; off
    normalization so the numbers are GAE's own, pinned to the slow reference."""
    from optima.rl.gae import gae_reference

    cfg = config(normalization="off", batch_sequences=6)
    store = store_of(cfg)
    agent, env, tail = segment(0, active_agents=3, seed=4)
    agent["reward"] = np.random.default_rng(1).normal(size=agent["reward"].shape).astype(np.float32)
    agent["done"][2, 1] = True
    store.add(("a", 0), {k: v.copy() for k, v in agent.items()}, env, tail)
    batch = store.take_batch()[0]
    value = agent["observation"][..., 0]
    advantage, returns = gae_reference(agent["reward"], value, agent["done"], agent["mask"],
                                       tail["observation"][:, 0], cfg.ppo.gamma, cfg.ppo.gae_lambda)
    np.testing.assert_allclose(batch["advantage"], advantage.T.ravel(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(batch["returns"], returns.T.ravel(), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(batch["value"], value.T.ravel())
    np.testing.assert_array_equal(batch["cost_value"], -value.T.ravel())


@pytest.mark.parametrize("policy", ["ctde", "ctce"])
def test_the_buffers_critic_values_each_active_row_as_the_policy_does_and_zero_elsewhere(policy):
    """SegmentCritic's one pass over several segments and their tails equals `policy.values` on each environment
    step's active rows alone (a CTCE pool reads only those); inactive slots get 0."""
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 8}, "algo": {"policy": policy},
                                      "ppo": {"constraint": "pid", "travel_limit": 100.0}})  # all three heads
    torch.manual_seed(0)
    model = make_policy(config).eval()
    critic = make_critic(config, model)
    env = IntersectionVecEnv(config.scenario, num_envs=2)
    res, steps = env.reset(seed=3), []
    for _ in range(7):
        steps.append(res)
        res = env.step(np.tile([0.0, 0.6], (*res.active.shape, 1)))
    segments = []
    for e in range(2):
        stack = lambda name: np.stack([getattr(r, name)[e] for r in steps])
        segments.append({"agent": {"observation": stack("observation"), "neighbours": stack("neighbours"),
                                   "mask": stack("active")}, "env": {"global_state": stack("global_state")},
                         "tail": {"observation": res.observation[e], "neighbours": res.neighbours[e],
                                  "mask": res.active[e], "global_state": res.global_state[e]}})
    segments[0]["agent"]["mask"][2:, 3] = False  # as if it arrived: no row of it is read
    segments[1]["tail"]["mask"][5] = False
    out = critic(segments)
    assert critic.ready
    for seg, values in zip(segments, out):
        for t in range(8):
            part = seg["agent"] if t < 7 else seg["tail"]
            pick = (lambda a: a[t]) if t < 7 else (lambda a: a)
            gs = seg["env"]["global_state"][t] if t < 7 else seg["tail"]["global_state"]
            active = pick(part["mask"])
            index = np.flatnonzero(active)
            rows = Rows(torch.as_tensor(pick(part["observation"])[index]),
                        torch.as_tensor(pick(part["neighbours"])[index]), torch.zeros(len(index), dtype=torch.long),
                        torch.ones(len(index), dtype=torch.bool), torch.as_tensor(gs[None]))
            with torch.no_grad():
                reference = [v.numpy() for v in model.values(rows)]
            for name, ref in zip(("value", "cost_value", "travel_value"), reference):
                got = values[name][0][t] if t < 7 else values[name][1]
                np.testing.assert_allclose(got[index], ref, rtol=1e-5, atol=1e-6)
                assert not got[~active].any()
