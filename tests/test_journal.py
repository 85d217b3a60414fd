"""The buffer's journal: what a store holds survives the buffer's death and is stored again, value for value,
by the next buffer; what the store let go of is not stored twice. (The real kill -9 of a buffer in a live
run is tests/test_faults.py's drill.)"""

import numpy as np
import pytest

from conftest import store_with_critic
from optima.algos import record_schema
from optima.algos.schema import Dims, segment_message
from optima.config import OptimaConfig, from_dict
from optima.services.buffer.journal import Journal, read_segments
from optima.services.buffer.main import release, store_again, take_segment
from optima.wire.codec import Sender, VersionGate, WireError, messages_pb2

RUN, H, N = "journal", 4, 3


def config(algo: str) -> OptimaConfig:
    return from_dict(OptimaConfig, {"scenario": {"num_vehicles": N, "horizon": 20}, "algo": {"name": algo,
                     "hidden": [8, 8]}, "actor": {"segment_horizon": H}, "buffer": {"batch_sequences": 4,
                     "replay_capacity": 40, "replay_min": 1}, "run": {"name": RUN}})


def segment(cfg: OptimaConfig, sender: Sender, rng: np.random.Generator) -> bytes:
    """A valid segment of random values, each vehicle active at random steps."""
    schema, dims = record_schema(cfg), Dims.of(cfg.scenario)
    steps = {}
    for f in schema.of("agent") + schema.of("env"):
        shape = (H, *f.step_shape(dims))
        steps[f.name] = (rng.random(shape) < 0.7 if f.dtype == "bool" else
                         np.zeros(shape, f.dtype) if f.dtype.startswith("int") else rng.random(shape).astype(f.dtype))
    steps["done"][:] = False
    tail = {f.name: rng.random(f.step_shape(dims)).astype(f.dtype) for f in schema.tail_fields}
    return segment_message(messages_pb2, sender.header(), cfg.algo.name, 0, steps, tail, schema).SerializeToString()


class Buffer:
    """The buffer's storing and serving steps over a store and a journal, as services/buffer/main.py runs them."""

    def __init__(self, cfg: OptimaConfig, folder, rotate_bytes: int = 1 << 20):
        self.cfg, self.store = cfg, store_with_critic(cfg)
        self.journal = Journal(folder, rotate_bytes)
        self.taken: dict[str, int] = {}
        store_again(cfg, record_schema(cfg), Dims.of(cfg.scenario), self.store, VersionGate(100, "announced"),
                    self.journal, self.took)

    def took(self, header) -> None:
        self.taken[header.instance] = max(header.sequence, self.taken.get(header.instance, -1))

    def take(self, payload: bytes) -> None:
        take_segment(self.cfg, record_schema(self.cfg), Dims.of(self.cfg.scenario), self.store,
                     VersionGate(100, "announced"), payload, self.took,
                     lambda h: h.sequence <= self.taken.get(h.instance, -1), self.journal)
        release(self.store, self.journal)

    def batch(self):
        taken = self.store.take_batch()
        release(self.store, self.journal)
        return taken


def served(taken) -> dict:
    """A batch's recorded fields (advantages depend on the store's running statistics; its values, checked
    apart, on how the critic's passes grouped the segments)."""
    agent, env, _ = taken
    return {**{k: agent[k] for k in ("observation", "action", "log_prob")}, "version": env["policy_version"]}


def test_a_killed_buffers_queue_is_stored_again_and_serves_the_same_batches(tmp_path):
    cfg, rng = config("ppo"), np.random.default_rng(0)
    sender = Sender("actor", RUN)
    first, twin = Buffer(cfg, tmp_path / "journal", rotate_bytes=4096), store_with_critic(cfg)
    for _ in range(12):
        payload = segment(cfg, sender, rng)
        first.take(payload)
        take_segment(cfg, record_schema(cfg), Dims.of(cfg.scenario), twin, VersionGate(100, "announced"), payload)
        if rng.random() < 0.4:  # the two serve alike, a batch or none while too little is queued
            assert (first.batch() is None) == (twin.take_batch() is None)
    held = first.store.held()
    assert held[0] > 0 and first.journal.pairs > 1
    # killed here: nothing closed; the next buffer finds the journal
    second = Buffer(cfg, tmp_path / "journal", rotate_bytes=4096)
    assert second.store.held() == held
    while (expected := twin.take_batch()) is not None:
        got = second.batch()
        for name, value in served(expected).items():
            np.testing.assert_array_equal(served(got)[name], value, err_msg=name)
        np.testing.assert_allclose(got[0]["value"], expected[0]["value"], rtol=1e-5, atol=1e-6)  # one critic
    assert second.store.held() == twin.held()
    # what was served is gone from the journal: a third buffer stores only what the second still holds
    third = Buffer(cfg, tmp_path / "journal", rotate_bytes=4096)
    assert third.store.held() == second.store.held()


def test_pairs_whose_data_left_the_store_are_deleted_and_a_clean_stop_leaves_nothing(tmp_path):
    cfg, rng, sender = config("ppo"), np.random.default_rng(1), Sender("actor", RUN)
    buffer = Buffer(cfg, tmp_path / "journal", rotate_bytes=2048)
    for _ in range(30):
        buffer.take(segment(cfg, sender, rng))
        while buffer.batch() is not None:
            pass
    assert len(list((tmp_path / "journal").glob("*.seg"))) <= 3  # the current pair and what is still queued
    buffer.journal.close(keep=False)
    assert not list((tmp_path / "journal").iterdir())


def test_a_segment_sent_again_to_the_buffer_that_stored_it_is_refused_as_a_duplicate(tmp_path):
    cfg, rng, sender = config("ppo"), np.random.default_rng(2), Sender("actor", RUN)
    first = Buffer(cfg, tmp_path / "journal")
    payload = segment(cfg, sender, rng)
    first.take(payload)
    second = Buffer(cfg, tmp_path / "journal")  # stored it again from the journal; the actor re-sends it too
    with pytest.raises(WireError, match="duplicate"):
        second.take(payload)
    assert second.store.held() == first.store.held()


def test_a_record_torn_by_a_kill_mid_write_is_ignored(tmp_path):
    cfg, rng, sender = config("ppo"), np.random.default_rng(3), Sender("actor", RUN)
    first = Buffer(cfg, tmp_path / "journal")
    first.take(segment(cfg, sender, rng))
    held = first.store.held()
    (seg,) = (tmp_path / "journal").glob("*.seg")
    with seg.open("ab") as f:  # the next record's header and half its payload
        f.write(seg.read_bytes()[:40])
    assert len(read_segments(seg)) == 1
    assert Buffer(cfg, tmp_path / "journal").store.held() == held


def test_replay_keeps_what_it_had_not_evicted(tmp_path):
    cfg, rng, sender = config("sac"), np.random.default_rng(4), Sender("actor", RUN)
    first = Buffer(cfg, tmp_path / "journal", rotate_bytes=2048)
    for _ in range(20):
        first.take(segment(cfg, sender, rng))
    assert first.store.counters["agent_steps_evicted"] > 0
    second = Buffer(cfg, tmp_path / "journal", rotate_bytes=2048)
    assert second.store.held() == first.store.held()
    assert [s.tag for s in second.store.segments] == [s.tag for s in first.store.segments]
