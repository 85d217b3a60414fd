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

from optima.algos import batch_schema, make_policy, make_store, policy_outputs, record_schema
from optima.algos.common import batch_from_arrays
from optima.algos.schema import Dims, Field, batch_message, decode_fields, parse_batch, parse_segment, segment_message
from optima.config import OptimaConfig, from_dict
from optima.weights import check_digest, load_weights, weights_to_bytes
from optima.wire.codec import Sender, WireError, decode, encode, messages_pb2, tensor
from services.inference.main import PolicySlot, batch_rows, parse_request

RUN, H, E = "fuzz", 4, 2
MAX = 1 << 20
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))


def config(algo: str) -> OptimaConfig:
    return from_dict(OptimaConfig, {"scenario": {"num_vehicles": 3, "horizon": 20}, "algo": {"name": algo,
                     "hidden": [8, 8]}, "actor": {"segment_horizon": H}, "buffer": {"batch_sequences": 3},
                     "run": {"name": RUN}})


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
    store, schema, dims = make_store(cfg), record_schema(cfg), Dims.of(cfg.scenario)
    while (taken := store.take_batch()) is None:
        msg = valid_segment(cfg)
        store.add(("a", 0), *parse_segment(msg, schema, dims, H, cfg.algo.name))
    return batch_message(messages_pb2, Sender("buffer", RUN).header(), cfg.algo.name, *taken)


def valid_request(cfg: OptimaConfig) -> messages_pb2.ObservationBatch:
    dims = Dims.of(cfg.scenario)
    return messages_pb2.ObservationBatch(
        header=Sender("actor", RUN).header(), observation=tensor(np.zeros((E, dims.N, dims.O), np.float32)),
        neighbours=tensor(np.zeros((E, dims.N, dims.K, dims.F), np.float32)),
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

def buffer_receives_segment(cfg, store, payload: bytes) -> None:
    msg = decode(messages_pb2.TrajectorySegment, payload, MAX, RUN)
    store.add(("fuzz", msg.env_index), *parse_segment(msg, record_schema(cfg), Dims.of(cfg.scenario), H,
                                                      cfg.algo.name))
    store.take_batch()  # what once failed on a well-formed segment of the wrong width


def learner_receives_batch(cfg, payload: bytes) -> None:
    msg = decode(messages_pb2.TrainingBatch, payload, MAX, RUN)
    agent, env = parse_batch(msg, batch_schema(cfg), Dims.of(cfg.scenario), cfg.algo.name)
    batch_from_arrays(agent, env, torch.device("cpu"))


def inference_receives_request(cfg, policy, payload: bytes) -> None:
    rows, _ = batch_rows([parse_request(payload, Dims.of(cfg.scenario), MAX, RUN)], "cpu")
    with torch.no_grad():
        outputs = policy.act(rows)
    assert all(torch.isfinite(v).all() for v in outputs.values())


def inference_receives_weights(cfg, slot, payload: bytes) -> None:
    blob = decode(messages_pb2.WeightsBlob, payload, MAX, RUN)
    slot.offer(blob.version, check_digest(blob))
    slot.swap()


def actor_receives_reply(cfg, payload: bytes) -> None:
    answer = decode(messages_pb2.ActionReply, payload, MAX, RUN)
    n = cfg.scenario.num_vehicles
    expected = {"action": (E, n, 2), **{name: (E, n) for name in policy_outputs(cfg)}}
    decode_fields(answer.outputs, tuple(Field(k, "float32") for k in expected), lambda f: expected[f.name], "reply")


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
    store = make_store(cfg)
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
    slot = PolicySlot(make_policy(cfg))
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
    narrow.agent["observation"].CopyFrom(tensor(np.zeros((H, 3, 5), np.float32)))
    with pytest.raises(WireError, match="observation"):
        buffer_receives_segment(cfg, make_store(cfg), encode(narrow, MAX))
    nan_reward = valid_segment(cfg)
    reward = np.zeros((H, 3), np.float32)
    reward[1, 1] = np.nan
    nan_reward.agent["reward"].CopyFrom(tensor(reward))
    with pytest.raises(WireError, match="non_finite"):
        buffer_receives_segment(cfg, make_store(cfg), encode(nan_reward, MAX))
    not_safetensors = valid_weights(cfg)
    not_safetensors.version = 1 << 62
    not_safetensors.safetensors = b"\x00" * 64
    not_safetensors.sha256 = hashlib.sha256(not_safetensors.safetensors).hexdigest()
    slot = PolicySlot(make_policy(cfg))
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


POLICY = make_policy(config("ppo")).eval()
VALID_BATCH = {algo: valid_batch(config(algo)) for algo in ("ppo", "ddpg")}
VALID_WEIGHTS = valid_weights(config("ppo"))
load_weights(make_policy(config("ppo")), VALID_WEIGHTS.safetensors)  # the valid example is valid
