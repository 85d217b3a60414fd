"""Buffer: receives segments, keeps the algorithm's store (PPO: the on-policy queue with freshness, GAE and
central normalization; SAC/DDPG: the replay store), serves each learner its share.

Segments arrive on a queue and are processed on this loop; learner requests wait (deferred replies) until
the store can serve them. The buffer publishes a flow flag: actors hold back while it is not accepting. It owns
its state: the store's statistics are saved under `<runs_dir>/<run>/buffer/` by the buffer itself and
restored when it restarts (no learner folder is read). What it holds in memory is lost when it is killed;
`Ledger` keeps that amount where a kill cannot erase it, so the next buffer counts it as lost.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import threading
import time
from pathlib import Path

import numpy as np
import prometheus_client as prom

from optima.algos import make_store, record_schema
from optima.algos.schema import Dims, RecordSchema, batch_message, parse_segment
from optima.config import OptimaConfig
from optima.runtime import PhaseClock, ServiceContext
from optima.wire.codec import VersionGate, WireError, decode, encode, messages_pb2
from optima.wire.keys import publisher

log = logging.getLogger("optima.buffer")


def state_path(config: OptimaConfig) -> Path:
    return Path(config.run.runs_dir) / config.run.name / "buffer" / "state.json"


def save_state(path: Path, store) -> None:
    """Atomically write the store's statistics and the counters they go with."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp-{os.getpid()}")
    tmp.write_text(json.dumps({"store": store.state(), "counters": store.counters}, indent=2))
    os.replace(tmp, path)


def load_state(path: Path, store) -> bool:
    if not path.exists():
        return False
    try:
        saved = json.loads(path.read_text())
        store.load_state(saved["store"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        log.warning("buffer state %s not restored (%s); starting fresh statistics", path, exc)
        return False
    return True


class Ledger:
    """Data held now and data lost by earlier buffers of this run, in a memory-mapped file: every store lands
    in the kernel's page cache at once, so the numbers outlive a kill -9 of this process (not a host crash)."""

    FIELDS = ("held_sequences", "held_agent_steps", "sequences_lost", "agent_steps_lost")

    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.stat().st_size != 8 * len(self.FIELDS):
            path.write_bytes(bytes(8 * len(self.FIELDS)))
        self.values = np.memmap(path, dtype="<f8", mode="r+", shape=(len(self.FIELDS),))
        if not np.isfinite(self.values).all() or (self.values < 0).any():
            self.values[:] = 0.0
        self.recovered = (int(self.values[0]), int(self.values[1]))
        self.values[2:] += self.values[:2]  # what the previous buffer held when it died is gone: count it
        self.values[:2] = 0.0

    def hold(self, sequences: int, agent_steps: int) -> None:
        self.values[0], self.values[1] = sequences, agent_steps

    @property
    def lost(self) -> dict[str, float]:
        return {"sequences_lost": float(self.values[2]), "agent_steps_lost": float(self.values[3])}

    def close(self) -> None:
        """A clean stop drops the queue on purpose (the run is ending): nothing held is counted as lost."""
        self.values[:2] = 0.0
        self.values.flush()


def take_segment(config: OptimaConfig, schema: RecordSchema, dims: Dims, store, versions: VersionGate,
                 payload: bytes) -> None:
    """Decode, check and store one TrajectorySegment (raises WireError naming what is wrong)."""
    msg = decode(messages_pb2.TrajectorySegment, payload, config.transport.max_message_bytes, config.run.name)
    agent, env, tail = parse_segment(msg, schema, dims, config.actor.segment_horizon, config.algo.name)
    if versions.newest is not None:  # steps cannot come from a policy far past the learner's
        versions.check(int(env["policy_version"].max()))
    store.add((msg.header.instance, msg.env_index), agent, env, tail)


def take_announcement(store, versions: VersionGate, msg) -> None:
    """The learner's version from a decoded WeightsAnnouncement (raises WireError for an implausible one)."""
    versions.admit(int(msg.version))
    store.learner_version = max(store.learner_version, int(msg.version))


def main(config: OptimaConfig, ctx: ServiceContext) -> None:
    store = make_store(config)
    schema, dims, algo = record_schema(config), Dims.of(config.scenario), config.algo.name
    path = state_path(config)
    counters = {"batch_bytes": 0.0, "state_restored": float(load_state(path, store))}
    clock = PhaseClock(counters, "segment", "batch")
    if counters["state_restored"]:
        log.info("statistics restored from %s", path)
    ledger = Ledger(path.with_name("held.f64"))
    if any(ledger.recovered):
        log.warning("the previous buffer held %d sequences (%d agent-steps) when it stopped: counted as lost",
                    *ledger.recovered)
    # one queue for both inputs, in arrival order; its depth is bounded by the flow flag
    work: queue.Queue = queue.Queue()
    segments = ctx.session.declare_subscriber(ctx.keys.key("segments"), lambda s: work.put(("segment", s.payload)))
    batches = ctx.session.declare_queryable(ctx.keys.key("batch"), lambda q: work.put(("request", q)))
    flow_pub = publisher(ctx.session, ctx.keys, "flow")

    versions = VersionGate(config.transport.max_version_jump, "announced")

    def on_announce(sample) -> None:
        msg = ctx.receive(messages_pb2.WeightsAnnouncement, sample)
        if msg is None:
            return
        try:
            take_announcement(store, versions, msg)
        except WireError as exc:
            ctx.rejections.record("WeightsAnnouncement", exc)

    announcements = ctx.session.declare_subscriber(ctx.keys.key("announce"), on_announce)
    gauges = {name: prom.Gauge(f"optima_buffer_{name}", name.replace("_", " "), registry=ctx.registry)
              for name in store.counters}

    # the loop changes several counters per segment or batch: a status shows them between two items only
    lock = threading.Lock()

    def publish() -> None:
        with lock:
            status = {**store.counters, **counters, **ledger.lost, "discarded_fraction": store.discarded_fraction,
                      "learner_version": float(store.learner_version), "accepting": float(store.accepting)}
        for name in store.counters:
            gauges[name].set(status[name])
        flow_pub.put(encode(messages_pb2.BufferFlow(header=ctx.sender.header(), accepting=bool(status["accepting"])),
                            ctx.max_bytes))
        ctx.publish_status("serving", status, policy_version=int(status["learner_version"]))

    ctx.every(config.transport.status_interval_s, publish)
    def save() -> None:
        with lock:
            save_state(path, store)

    ctx.every(config.buffer.state_every_s, save)
    waiting: list = []
    was_accepting = True
    ctx.health.ready()  # subscribed and answering batch requests
    while not ctx.stop.is_set():
        ctx.health.beat()
        try:
            kind, item = work.get(timeout=0.5)
        except queue.Empty:
            continue
        with lock:
            if kind == "segment":
                try:
                    with clock("segment"):
                        take_segment(config, schema, dims, store, versions, item.to_bytes())
                except WireError as exc:
                    ctx.rejections.record("TrajectorySegment", exc)
            else:
                waiting.append((time.monotonic(), item))
            # a request older than most of the learner's timeout may be gone: answering it would lose the data
            expiry = time.monotonic() - 0.8 * config.transport.query_timeout_s
            while waiting and waiting[0][0] < expiry:
                _, query = waiting.pop(0)
                query.reply_err(b"request expired")
                query.drop()
            while waiting:
                with clock("batch"):
                    taken = store.take_batch()
                    if taken is None:
                        break
                    _, query = waiting.pop(0)
                    payload = encode(batch_message(messages_pb2, ctx.sender.header(), algo, *taken), ctx.max_bytes)
                    counters["batch_bytes"] += len(payload)
                    query.reply(query.key_expr, payload)
                    query.drop()
            ledger.hold(*store.held())
        if store.accepting != was_accepting:
            was_accepting = store.accepting
            publish()
    for _, query in waiting:
        query.reply_err(b"buffer stopping")
        query.drop()
    save_state(path, store)
    held, _ = store.held()
    if held:
        log.info("stopping with %d sequences queued (the run is ending; not kept)", held)
    ledger.close()
    for declared in (segments, batches, announcements):
        declared.undeclare()

