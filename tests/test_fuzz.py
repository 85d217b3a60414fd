"""Property-based fuzzing of every receiver's decode-and-validate step: whatever bytes arrive, a receiver
either accepts a message that its next step can use, or rejects it with a WireError (counted by the service).
No other exception may come out, since that would reach a service's main loop.

Each receiver gets random bytes, byte-level mutations of a valid message, and structured corruptions of a
valid message's tensors (shapes up to 2^40, unknown dtypes, short or long data, NaN and inf values).
"""

import hashlib

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import store_with_critic
from optima.algos import batch_schema, make_policy, policy_outputs, record_schema
from optima.algos.common import batch_from_arrays
from optima.algos.schema import Dims, Measured, batch_message, parse_batch, parse_segment, segment_message
from optima.config import OptimaConfig, from_dict
from optima.policy_slot import PolicySlot
from optima.services.actor.main import parse_reply
from optima.services.buffer.main import queue_slack, take_announcement, take_segment
from optima.services.inference.main import batch_rows, parse_request
from optima.weights import check_digest, load_weights, weights_to_bytes
from optima.wire.codec import Sender, VersionGate, WireError, decode, encode, messages_pb2, tensor

RUN, H, E = "fuzz", 4, 2
MAX = 1 << 20
JUMP = 1000
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))


def config(algo: str) -> OptimaConfig:
    return from_dict(OptimaConfig, {"scenario": {"num_vehicles": 3, "horizon": 20}, "algo": {"name": algo,
                     "hidden": [8, 8]}, "actor": {"segment_horizon": H}, "buffer": {"batch_sequences": 3},
                     "run": {"name": RUN}, "transport": {"max_message_bytes": MAX, "max_version_jump": JUMP}})


def valid_arrays(fields, leading: tuple[int, ...], dims: Dims) -> dict[str, np.ndarray]:
    """Arrays of the declared dtypes and shapes (masks on, versions 0): what a healthy sender sends."""
    out = {}
    for f in fields:
        shape = (*leading, *f.step_shape(dims))
        out[f.name] = np.ones(shape, f.dtype) if f.dtype == "bool" else np.zeros(shape, f.dtype)
    return out


def valid_segment(cfg: OptimaConfig) -> messages_pb2.TrajectorySegment:
    schema, dims = record_schema(cfg), Dims.of(cfg.scenario)
    steps = {**valid_arrays(schema.of("agent"), (H,), dims), **valid_arrays(schema.of("env"), (H,), dims)}
    tail = valid_arrays(schema.tail_fields, (), dims)
    return segment_message(messages_pb2, Sender("actor", RUN).header(), cfg.algo.name, 0, steps, tail, schema)


def valid_batch(cfg: OptimaConfig) -> messages_pb2.TrainingBatch:
    store, schema, dims = store_with_critic(cfg), record_schema(cfg), Dims.of(cfg.scenario)
    while (taken := store.take_batch()) is None:
        msg = valid_segment(cfg)
        store.add(("a", 0), *parse_segment(msg, schema, dims, H, cfg.algo.name))
    return batch_message(messages_pb2, Sender("buffer", RUN).header(), cfg.algo.name, *taken)


def valid_request(cfg: OptimaConfig) -> messages_pb2.ObservationBatch:
    dims = Dims.of(cfg.scenario)
    return messages_pb2.ObservationBatch(
        header=Sender("actor", RUN).header(), observation=tensor(np.zeros((E * dims.N, dims.O), np.float32)),
        neighbours=tensor(np.zeros((E * dims.N, dims.K, dims.F), np.float32)),
        global_state=tensor(np.zeros((E, dims.G), np.float32)), active=tensor(np.ones((E, dims.N), bool)))


def valid_reply(cfg: OptimaConfig) -> messages_pb2.ActionReply:
    n = cfg.scenario.num_vehicles
    reply = messages_pb2.ActionReply(header=Sender("inference", RUN).header(), policy_version=3)
    reply.outputs["action"].CopyFrom(tensor(np.zeros((E, n, 2), np.float32)))
    for name in policy_outputs(cfg):
        reply.outputs[name].CopyFrom(tensor(np.zeros((E, n), np.float32)))
    return reply


def valid_weights(cfg: OptimaConfig) -> messages_pb2.WeightsBlob:
    blob = weights_to_bytes(make_policy(cfg))
    return messages_pb2.WeightsBlob(header=Sender("learner", RUN).header(), version=5, safetensors=blob,
                                    sha256=hashlib.sha256(blob).hexdigest(), algo=cfg.algo.name)


# The receivers, each as its service runs it: decode, validate, then the step that uses the result.

def buffer_receives_segment(cfg, store, payload: bytes, versions: VersionGate | None = None) -> None:
    take_segment(cfg, record_schema(cfg), Dims.of(cfg.scenario), store, versions or VersionGate(JUMP, "announced"), payload)
    store.take_batch()  # what once failed on a well-formed segment of the wrong width


def learner_receives_batch(cfg, payload: bytes) -> None:
    msg = decode(messages_pb2.TrainingBatch, payload, MAX, RUN)
    agent, env = parse_batch(msg, batch_schema(cfg), Dims.of(cfg.scenario), cfg.algo.name)
    Measured.of_batch(msg).checked(Dims.of(cfg.scenario), cfg.scenario.horizon)
    batch_from_arrays(agent, env, torch.device("cpu"))


def inference_receives_request(cfg, policy, payload: bytes) -> None:
    rows, _, _ = batch_rows([parse_request(payload, Dims.of(cfg.scenario), MAX, RUN).arrays], "cpu")
    with torch.no_grad():
        outputs = policy.act(rows)
    assert all(torch.isfinite(v).all() for v in outputs.values())


def inference_receives_weights(cfg, slot, payload: bytes) -> None:
    blob = decode(messages_pb2.WeightsBlob, payload, MAX, RUN)
    slot.offer(blob.version, check_digest(blob))
    slot.swap()


def actor_receives_reply(cfg, payload: bytes, versions: VersionGate | None = None) -> None:
    n = cfg.scenario.num_vehicles
    expected = {"action": (E, n, 2), **{name: (E, n) for name in policy_outputs(cfg)}}
    parse_reply(cfg, payload, expected, versions or VersionGate(JUMP, "reply"))


def corrupt_tensor(msg, data):
    """Replace one tensor of `msg` (any named-tensor map or tensor field) with a drawn corruption."""
    tensors = []
    for fd, value in msg.ListFields():
        if fd.message_type is not None and fd.message_type.name == "Tensor":
            tensors.append(value)
        elif fd.message_type is not None and fd.message_type.GetOptions().map_entry:
            tensors.extend(value.values())
    if not tensors:
        return msg
    t = data.draw(st.sampled_from(tensors))
    kind = data.draw(st.sampled_from(["shape", "resized", "reshaped", "dtype", "data", "nonfinite"]))
    itemsize = {1: 4, 2: 8, 3: 8, 4: 4, 5: 1, 6: 1}.get(t.dtype, 1)
    if kind == "resized":  # consistent bytes, other shape: only the schema check can catch it
        shape = data.draw(st.lists(st.integers(0, 6), max_size=4))
        del t.shape[:]
        t.shape.extend(shape)
        t.data = bytes(int(np.prod(shape, dtype=np.int64)) * itemsize)
    elif kind == "reshaped":  # the same values under another shape
        count = len(t.data) // itemsize
        del t.shape[:]
        t.shape.extend(data.draw(st.sampled_from([[count], [1, count], [count, 1], [1, 1, count]])))
    elif kind == "shape":
        del t.shape[:]
        t.shape.extend(data.draw(st.lists(st.one_of(st.integers(0, 8), st.integers(0, 1 << 40)), max_size=5)))
    elif kind == "dtype":
        t.dtype = data.draw(st.integers(0, 12))
    elif kind == "data":
        t.data = data.draw(st.binary(max_size=256))
    elif t.dtype in (1, 2) and t.data:  # float32 / float64: poison some values
        a = np.frombuffer(t.data, dtype="<f4" if t.dtype == 1 else "<f8").copy()
        a[data.draw(st.integers(0, a.size - 1))] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        t.data = a.tobytes()
    return msg


def draw_payload(data, valid) -> bytes:
    """Random bytes, mutated valid bytes, a valid message with one corrupted tensor, or the valid one."""
    choice = data.draw(st.sampled_from(["random", "mutated", "tensor", "valid"]))
    if choice == "random":
        return data.draw(st.binary(max_size=512))
    msg = type(valid)()
    msg.CopyFrom(valid)
    if choice == "tensor":
        return corrupt_tensor(msg, data).SerializeToString()
    raw = bytearray(msg.SerializeToString())
    if choice == "mutated":
        for _ in range(data.draw(st.integers(1, 8))):
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    return bytes(raw)


def accepts_or_rejects(receive, payload: bytes) -> None:
    try:
        receive(payload)
    except WireError:
        pass


@pytest.mark.parametrize("algo", ["ppo", "sac"])
@SETTINGS
@given(data=st.data())
def test_buffer_survives_any_segment(algo, data):
    cfg = config(algo)
    store = store_with_critic(cfg)
    payload = draw_payload(data, valid_segment(cfg))
    accepts_or_rejects(lambda p: buffer_receives_segment(cfg, store, p), payload)


@pytest.mark.parametrize("algo", ["ppo", "ddpg"])
@SETTINGS
@given(data=st.data())
def test_learner_survives_any_batch(algo, data):
    cfg = config(algo)
    payload = draw_payload(data, VALID_BATCH[algo])
    accepts_or_rejects(lambda p: learner_receives_batch(cfg, p), payload)


@SETTINGS
@given(data=st.data())
def test_inference_survives_any_request(data):
    cfg = config("ppo")
    payload = draw_payload(data, valid_request(cfg))
    accepts_or_rejects(lambda p: inference_receives_request(cfg, POLICY, p), payload)


@SETTINGS
@given(data=st.data())
def test_inference_survives_any_weights(data):
    cfg = config("ppo")
    slot = PolicySlot(make_policy(cfg), JUMP)
    payload = draw_payload(data, VALID_WEIGHTS)
    accepts_or_rejects(lambda p: inference_receives_weights(cfg, slot, p), payload)
    assert all(torch.isfinite(p).all() for p in slot.policy.parameters())


@SETTINGS
@given(data=st.data())
def test_actor_survives_any_reply(data):
    cfg = config("ppo")
    payload = draw_payload(data, valid_reply(cfg))
    accepts_or_rejects(lambda p: actor_receives_reply(cfg, p), payload)


def test_the_cases_found_from_outside_are_rejections():
    """The single well-formed messages that once ended a run, each now a counted rejection."""
    cfg = config("ppo")
    nan_request = valid_request(cfg)
    nan_request.observation.data = np.full(np.prod(nan_request.observation.shape), np.nan, "<f4").tobytes()
    huge = valid_request(cfg)
    del huge.observation.shape[:]
    huge.observation.shape.extend([1 << 32, 1 << 32, 1 << 32])
    huge.observation.data = b""
    with pytest.raises(WireError, match="non_finite"):
        parse_request(encode(nan_request, MAX), Dims.of(cfg.scenario), MAX, RUN)
    with pytest.raises(WireError, match="do not fit"):
        parse_request(encode(huge, MAX), Dims.of(cfg.scenario), MAX, RUN)
    narrow = valid_segment(cfg)
    narrow.agent["observation"].CopyFrom(tensor(np.zeros((H * 3, 5), np.float32)))
    with pytest.raises(WireError, match="observation"):
        buffer_receives_segment(cfg, store_with_critic(cfg), encode(narrow, MAX))
    nan_reward = valid_segment(cfg)
    reward = np.zeros(tuple(nan_reward.agent["reward"].shape), np.float32)
    reward[4] = np.nan
    nan_reward.agent["reward"].CopyFrom(tensor(reward))
    with pytest.raises(WireError, match="non_finite"):
        buffer_receives_segment(cfg, store_with_critic(cfg), encode(nan_reward, MAX))
    not_safetensors = valid_weights(cfg)
    not_safetensors.version = 5
    not_safetensors.safetensors = b"\x00" * 64
    not_safetensors.sha256 = hashlib.sha256(not_safetensors.safetensors).hexdigest()
    slot = PolicySlot(make_policy(cfg), JUMP)
    with pytest.raises(WireError, match="not safetensors"):
        inference_receives_weights(cfg, slot, encode(not_safetensors, MAX))
    assert slot.version == -1  # nothing was swapped in
    from_an_actor = valid_weights(cfg)
    from_an_actor.header.service = "actor"  # versions come only from the learner
    with pytest.raises(WireError, match="wrong_sender"):
        inference_receives_weights(cfg, slot, encode(from_an_actor, MAX))
    batch_from_actor = valid_batch(cfg)
    batch_from_actor.header.service = "actor"
    with pytest.raises(WireError, match="wrong_sender"):
        learner_receives_batch(cfg, encode(batch_from_actor, MAX))
    wrong_digest = valid_weights(cfg)
    wrong_digest.sha256 = "0" * 64
    with pytest.raises(WireError, match="digest"):
        inference_receives_weights(cfg, slot, encode(wrong_digest, MAX))


def test_versions_that_no_learner_could_have_produced_are_rejections():
    """A version may not jump more than transport.max_version_jump past the newest a receiver has seen."""
    cfg = config("ppo")
    slot = PolicySlot(make_policy(cfg), JUMP)
    forged = valid_weights(cfg)
    forged.version = 1 << 62
    with pytest.raises(WireError, match="implausible_version"):
        inference_receives_weights(cfg, slot, encode(forged, MAX))
    real = valid_weights(cfg)
    real.version = 7
    inference_receives_weights(cfg, slot, encode(real, MAX))
    assert slot.version == 7
    forged.version = 7 + JUMP + 1
    with pytest.raises(WireError, match="implausible_version"):
        inference_receives_weights(cfg, slot, encode(forged, MAX))
    real.version = 8  # and the real learner's next version is still taken
    inference_receives_weights(cfg, slot, encode(real, MAX))
    assert slot.version == 8

    store, announced = store_with_critic(cfg), VersionGate(JUMP, "announced")
    announcement = messages_pb2.WeightsAnnouncement(header=Sender("learner", RUN, "l-0").header(), version=40)
    take_announcement(store, announced, announcement)
    announcement.version = 1 << 62
    with pytest.raises(WireError, match="implausible_version"):
        take_announcement(store, announced, announcement)
    assert store.learner_version == 40  # the freshness rule still runs against the real learner
    from_the_future = valid_segment(cfg)
    from_the_future.env["policy_version"].CopyFrom(tensor(np.full(H, 40 + JUMP + 1, np.int64)))
    with pytest.raises(WireError, match="implausible_version"):
        buffer_receives_segment(cfg, store, encode(from_the_future, MAX), announced)

    replies = VersionGate(JUMP, "reply")
    actor_receives_reply(cfg, encode(valid_reply(cfg), MAX), replies)
    jumped = valid_reply(cfg)
    jumped.policy_version = 1 << 40
    with pytest.raises(WireError, match="implausible_version"):
        actor_receives_reply(cfg, encode(jumped, MAX), replies)


def test_values_beyond_what_the_scenario_can_produce_are_rejections():
    """Finite but impossible values (a reward of 1e30, an observation of 1e30) would poison the statistics."""
    cfg = config("ppo")
    dims = Dims.of(cfg.scenario)
    assert 100 < dims.feature_bound < 1e4 and 10 < dims.reward_bound < 1e4
    huge_reward = valid_segment(cfg)
    reward = np.zeros(tuple(huge_reward.agent["reward"].shape), np.float32)  # [carried steps]
    reward[0] = 1e30
    huge_reward.agent["reward"].CopyFrom(tensor(reward))
    with pytest.raises(WireError, match="out_of_range"):
        buffer_receives_segment(cfg, store_with_critic(cfg), encode(huge_reward, MAX))
    huge_obs = valid_request(cfg)
    obs = np.zeros(tuple(huge_obs.observation.shape), np.float32)
    obs[0, 0] = -1e30
    huge_obs.observation.CopyFrom(tensor(obs))
    with pytest.raises(WireError, match="out_of_range"):
        parse_request(encode(huge_obs, MAX), dims, MAX, RUN)


def test_a_batchs_training_measures_outside_their_range_are_rejections():
    """The episode cost, success and travel time a batch carries move the constraints' multipliers: NaN (none
    measured yet) passes, a value no scene-episode could give is rejected by name."""
    cfg = config("ppo")
    learner_receives_batch(cfg, encode(valid_batch(cfg), MAX))
    for field, value in (("episode_success", 1.5), ("episode_success", -0.1), ("episode_cost", -1.0),
                         ("episode_cost", 1e30), ("episode_travel", -1.0), ("episode_travel", cfg.scenario.horizon + 1)):
        bad = valid_batch(cfg)
        setattr(bad, field, value)
        with pytest.raises(WireError, match=f"out_of_range.*{field}|{field}.*outside"):
            learner_receives_batch(cfg, encode(bad, MAX))
    unmeasured = valid_batch(cfg)
    unmeasured.episode_success = unmeasured.episode_cost = unmeasured.episode_travel = float("nan")
    learner_receives_batch(cfg, encode(unmeasured, MAX))


def test_the_bounds_hold_for_what_the_simulator_produces():
    """The bounds reject nothing real: a long random-action episode stays inside them."""
    from optima.sim.core import IntersectionVecEnv

    cfg = config("ppo")
    dims, env = Dims.of(cfg.scenario), IntersectionVecEnv(cfg.scenario, num_envs=4)
    res, rng = env.reset(seed=3), np.random.default_rng(3)
    for _ in range(60):
        res = env.step(rng.uniform(-1, 1, (4, 3, 2)))
        assert np.abs(res.observation).max() <= dims.feature_bound
        assert np.abs(res.global_state).max() <= dims.feature_bound
        assert np.abs(res.neighbours).max() <= dims.feature_bound
        assert np.abs(res.reward).max() <= dims.reward_bound


POLICY = make_policy(config("ppo")).eval()
VALID_BATCH = {algo: valid_batch(config(algo)) for algo in ("ppo", "ddpg")}
VALID_WEIGHTS = valid_weights(config("ppo"))
load_weights(make_policy(config("ppo")), VALID_WEIGHTS.safetensors)  # the valid example is valid


def test_a_producer_that_ignores_the_flow_flag_is_refused_beyond_capacity():
    """Valid segments past capacity + one boundary of every actor are rejected (counted by the service), so
    the queue's memory is bounded whatever an actor's credential sends; the queue still serves them in order."""
    cfg = config("ppo")
    store, payload = store_with_critic(cfg), encode(valid_segment(cfg), MAX)
    stored = 0
    for _ in range(200):
        try:
            take_segment(cfg, record_schema(cfg), Dims.of(cfg.scenario), store, VersionGate(JUMP, "announced"), payload)
            stored += 1
        except WireError as exc:
            assert exc.reason == "over capacity"
    bound = store.capacity + queue_slack(cfg)
    assert store.queued_sequences <= bound < 200 * cfg.scenario.num_vehicles
    assert stored == bound // cfg.scenario.num_vehicles and store.take_batch() is not None


def test_the_buffer_intake_drops_a_flood_and_counts_it():
    from optima.services.buffer.main import Intake

    intake = Intake(max_segments=3)
    assert [intake.put_segment(b"s") for _ in range(5)] == [True, True, True, False, False]
    intake.put_request("query")  # requests are never dropped
    assert intake.dropped == 2 and intake.get(0.1) == ("segment", b"s")
    assert intake.put_segment(b"s")  # room again once the loop took one


def test_one_version_forged_ahead_holds_no_receiver_for_good():
    """A learner credential's single message far ahead (within the jump) is taken, but the real learner's next
    versions, three in a row, bring inference and the buffer's freshness rule back (before: inference served the
    forged policy until the learner caught up, and the buffer saw every segment as stale)."""
    from optima.wire.codec import RESYNC

    cfg = config("ppo")
    slot, store, announced = PolicySlot(make_policy(cfg), JUMP), store_with_critic(cfg), VersionGate(JUMP, "announced")
    blob, announcement = valid_weights(cfg), messages_pb2.WeightsAnnouncement(header=Sender("learner", RUN).header())
    for version in (10, 10 + JUMP - 1, *range(11, 11 + RESYNC)):
        blob.version = announcement.version = version
        inference_receives_weights(cfg, slot, encode(blob, MAX))
        take_announcement(store, announced, announcement)
        if version == 10 + JUMP - 1:
            assert slot.version == store.learner_version == version  # plausible, so taken
    assert slot.version == store.learner_version == 10 + RESYNC and announced.resyncs == 1
    blob.version = announcement.version = 9  # an old one alone moves nothing, and says so (counted)
    assert slot.offer(blob.version, check_digest(blob)) is False
    inference_receives_weights(cfg, slot, encode(blob, MAX))
    take_announcement(store, announced, announcement)
    assert slot.version == store.learner_version == 10 + RESYNC
