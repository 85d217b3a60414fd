"""The record schema end to end, on arrays alone: what an actor records, the segment it sends, the buffer's
decode and store, the batch a learner decodes; staggered segment groups; malformed segments refused."""

import numpy as np
import pytest

from conftest import store_with_critic
from optima.algos import batch_schema, policy_outputs, record_schema
from optima.algos.schema import (Dims, Field, RecordSchema, SegmentRecorder, batch_message, carried_steps,
                                 parse_batch, parse_segment, segment_message, staggered_groups, step_values)
from optima.config import OptimaConfig, from_dict
from optima.sim.core import IntersectionVecEnv
from optima.wire.codec import Sender, WireError, messages_pb2, tensor


def record_round_trip(config, schema):
    """Actor recording -> segment message -> buffer decode and store -> batch message -> learner decode."""
    import optima.algos.ppo.record as ppo_record

    env = IntersectionVecEnv(config.scenario, num_envs=2)
    res = env.reset(seed=0)
    recorder = SegmentRecorder(schema)
    horizon = config.actor.segment_horizon
    zeros = np.zeros(res.active.shape, np.float32)
    for _ in range(horizon):
        outputs = {"action": np.zeros((*res.active.shape, 2), np.float32),
                   **{name: zeros for name in ppo_record.POLICY_OUTPUTS}}
        after = env.step(outputs["action"])
        recorder.record(step_values(res, outputs, 0, after))
        res = after
    tail = step_values(res, {name: zeros for name in ppo_record.POLICY_OUTPUTS}, 0)
    store = store_with_critic(config)
    dims = Dims.of(config.scenario)
    sender = Sender("actor", "r")
    for e, steps, tail_e in recorder.segments(tail):
        payload = segment_message(messages_pb2, sender.header(), "ppo", e, steps, tail_e, schema).SerializeToString()
        msg = messages_pb2.TrajectorySegment.FromString(payload)
        store.add(("a", e), *parse_segment(msg, schema, dims, horizon, "ppo"))
    taken = store.take_batch()
    wire = batch_message(messages_pb2, sender.header(), "ppo", *taken).SerializeToString()
    return parse_batch(messages_pb2.TrainingBatch.FromString(wire), batch_schema(config, schema), dims, "ppo")


@pytest.mark.parametrize("algo", ["ppo", "sac"])
@pytest.mark.parametrize("kind", ["ctde", "ctce"])
def test_the_learner_batch_is_the_same_from_sparse_segments_value_for_value(algo, kind):
    """Segments of a real rollout (vehicles leaving and arriving, slots empty) into one store as the actor
    recorded them, into another through the wire, which carries only the acting steps and their successors:
    every batch the learners get is the same, array for array and value for value."""
    config = from_dict(OptimaConfig, {"scenario": {"num_vehicles": 6, "horizon": 40, "out_of_road_terminal": True},
                                      "actor": {"segment_horizon": 16}, "buffer": {"batch_sequences": 4,
                                                                                   "replay_min": 64},
                                      "algo": {"name": algo, "policy": kind}, "sac": {"batch_size": 64}})
    schema, dims, horizon = record_schema(config), Dims.of(config.scenario), config.actor.segment_horizon
    env = IntersectionVecEnv(config.scenario, num_envs=3)
    res, rng = env.reset(seed=5), np.random.default_rng(5)
    outputs = {name: np.zeros(res.active.shape, np.float32) for name in policy_outputs(config)}
    dense, wired = store_with_critic(config), store_with_critic(config)  # one critic's weights
    sender, empty_slot_steps, batches = Sender("actor", "r"), 0, 0
    for _ in range(8):
        recorder = SegmentRecorder(schema)
        for _ in range(horizon):
            action = np.stack([rng.uniform(-1, 1, res.active.shape), rng.uniform(0, 1, res.active.shape)], -1)
            values = {**outputs, **{k: rng.normal(size=v.shape).astype(np.float32) for k, v in outputs.items()},
                      "action": action.astype(np.float32)}
            after = env.step(action)
            recorder.record(step_values(res, values, 0, after))
            res = after
        for e, steps, tail in recorder.segments(step_values(res, {**outputs, "action": None}, 0)):
            empty_slot_steps += int((~steps["mask"]).sum())
            dense.add(("a", e), {f.name: steps[f.name] for f in schema.of("agent")},
                      {f.name: steps[f.name] for f in schema.of("env")}, tail)
            msg = segment_message(messages_pb2, sender.header(), algo, e, steps, tail, schema)
            wired.add(("a", e), *parse_segment(messages_pb2.TrajectorySegment.FromString(msg.SerializeToString()),
                                               schema, dims, horizon, algo))
        while (one := dense.take_batch()) is not None:
            other = wired.take_batch()
            assert other is not None
            for part, same in zip(one[:2], other[:2]):
                assert part.keys() == same.keys()
                for name in part:
                    assert part[name].dtype == same[name].dtype and np.array_equal(part[name], same[name]), name
            batches += 1
        assert wired.take_batch() is None
    assert batches >= 2 and empty_slot_steps > 0.2 * 8 * 3 * horizon * 6  # the wire had slots to leave out


def small_config():
    return from_dict(OptimaConfig, {"scenario": {"num_vehicles": 4, "horizon": 50},
                                    "actor": {"segment_horizon": 8}, "buffer": {"batch_sequences": 4}})


def test_a_field_added_to_the_record_reaches_the_learner(monkeypatch):
    import optima.algos.ppo.record as ppo_record

    config = small_config()
    extended = ppo_record.RECORD.extend(Field("truncated", "bool"))
    monkeypatch.setattr(ppo_record, "RECORD", extended)  # the one edit
    assert record_schema(config) is extended
    agent, env = record_round_trip(config, extended)
    assert agent["truncated"].dtype == np.bool_ and agent["truncated"].shape == agent["log_prob"].shape
    assert env["global_state"].shape[0] < len(agent["env_row"])  # environment rows travel once


def test_staggered_groups_cover_every_environment_once_with_evenly_spaced_segment_ends():
    for envs, horizon, stagger in ((8, 128, 4), (2, 16, 4), (5, 32, 3), (3, 10, 1)):
        groups = staggered_groups(envs, horizon, stagger)
        covered = np.concatenate([np.arange(envs)[g] for g, _ in groups])
        assert covered.tolist() == list(range(envs))  # every environment in exactly one group, in order
        starts = [first for _, first in groups]
        assert len(groups) == min(stagger, envs) and starts[0] == 0 and starts == sorted(set(starts))
        assert all(0 <= first < horizon for first in starts)
        assert max(np.diff(starts + [horizon])) - min(np.diff(starts + [horizon])) <= 1  # evenly spread


def test_a_recorder_of_some_environments_slices_their_steps_and_names_them_by_actor_index():
    config = small_config()
    schema = record_schema(config)
    env = IntersectionVecEnv(config.scenario, num_envs=3)
    res = env.reset(seed=0)
    whole, part = SegmentRecorder(schema), SegmentRecorder(schema, slice(1, 3))
    outputs = {"action": np.zeros((3, config.scenario.num_vehicles, 2), np.float32),
               "log_prob": np.arange(3 * config.scenario.num_vehicles, dtype=np.float32).reshape(3, -1)}
    for _ in range(4):
        after = env.step(np.zeros((3, config.scenario.num_vehicles, 2)))
        for recorder in (whole, part):
            recorder.record(step_values(res, outputs, 0, after))
        res = after
    full = {e: (steps, tail) for e, steps, tail in whole.segments(step_values(res, outputs, 0))}
    sliced = list(part.segments(step_values(res, outputs, 0)))
    assert [e for e, _, _ in sliced] == [1, 2]
    for e, steps, tail in sliced:
        assert all(np.array_equal(steps[k], full[e][0][k]) for k in steps)
        assert all(np.array_equal(tail[k], full[e][1][k]) for k in tail)


def test_segments_that_do_not_match_the_schema_are_rejected():
    config = small_config()
    schema, dims = record_schema(config), Dims.of(config.scenario)
    sender = Sender("actor", "r")
    h, n = config.actor.segment_horizon, config.scenario.num_vehicles
    good = {f.name: np.zeros((h, *f.step_shape(dims)), f.dtype) for f in schema}
    good["mask"][:, 1:3] = True  # two slots act the whole segment: 2 h agent-steps carried
    tail = {f.name: np.zeros(f.step_shape(dims), f.dtype) for f in schema.tail_fields}
    carried = 2 * h

    def reason(steps=good, algo="ppo", tail=tail, **tampered):
        msg = segment_message(messages_pb2, sender.header(), algo, 0, steps, tail,
                              RecordSchema(tuple(f for f in schema if f.name in steps)))
        for name, value in tampered.items():  # what a sender that is not the actor's code could put there
            (msg.carried if name == "carried" else msg.agent[name]).CopyFrom(tensor(value))
        with pytest.raises(WireError) as err:
            parse_segment(msg, schema, dims, h, "ppo")
        return err.value.reason, str(err.value)

    assert reason(algo="sac")[0] == "wrong_algo"
    assert "missing fields ['log_prob']" in reason({k: v for k, v in good.items() if k != "log_prob"})[1]
    assert reason(reward=np.zeros(carried + 1, np.float32))[0] == "schema"  # more steps than carried
    assert reason(reward=np.zeros(carried, np.float64))[0] == "schema"
    assert reason(reward=np.full(carried, np.nan, np.float32))[0] == "non_finite"
    assert reason(carried=np.ones((h, n + 1), bool))[0] == "schema"
    assert reason(carried=np.ones((h, n), np.uint8))[0] == "schema"
    assert reason({**good, "policy_version": np.full(h, -1, np.int64)})[0] == "schema"
    assert reason(tail={})[0] == "schema"


def test_a_segment_carries_the_acting_steps_and_their_successors_and_puts_them_back():
    config = small_config()
    schema, dims = record_schema(config), Dims.of(config.scenario)
    h, n = config.actor.segment_horizon, config.scenario.num_vehicles
    rng = np.random.default_rng(0)
    steps = {f.name: rng.uniform(-1, 1, (h, *f.step_shape(dims))).astype(f.dtype) for f in schema}
    mask = np.zeros((h, n), bool)
    mask[2:5, 0] = mask[0, 1] = mask[h - 1, 3] = True  # a vehicle's run, a first step, a last step
    steps["mask"], steps["policy_version"] = mask, np.zeros(h, np.int64)
    tail = {f.name: np.zeros(f.step_shape(dims), f.dtype) for f in schema.tail_fields}
    msg = segment_message(messages_pb2, Sender("actor", "r").header(), "ppo", 0, steps, tail, schema)
    carried = np.zeros((h, n), bool)
    carried[2:6, 0] = carried[0:2, 1] = carried[h - 1, 3] = True
    assert np.array_equal(carried_steps(mask), carried)
    assert len(msg.agent["reward"].data) == 4 * int(carried.sum())  # [C] float32: nothing else travels
    agent, _, _ = parse_segment(messages_pb2.TrajectorySegment.FromString(msg.SerializeToString()), schema, dims,
                                h, "ppo")
    for f in schema.of("agent"):
        assert np.array_equal(agent[f.name][carried], steps[f.name][carried])
        assert not agent[f.name][~carried].any()
    assert np.array_equal(agent["mask"], mask)
