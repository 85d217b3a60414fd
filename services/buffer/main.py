"""Buffer: receives segments, keeps the algorithm's store (PPO: the on-policy queue with freshness, GAE and
central normalization, its critic's values over the learner's newest weights; SAC, DDPG, TD3: the replay
store), serves each learner its share.

Segments arrive on a queue and are processed on this loop; learner requests wait (deferred replies) until
the store can serve them. The buffer publishes a flow flag: actors hold back while it is not accepting. It owns
its state: the store's statistics are saved under `<runs_dir>/<run>/buffer/` by the buffer itself and
restored when it restarts (no learner folder is read). What the store holds is in its journal (journal.py)
until the store lets go of it, so a buffer killed, or stopped with its launcher, leaves it to the run's next
buffer, which stores it again; `Ledger` counts what could not be (buffer.journal off) as lost.
"""

from __future__ import annotations

import json
import logging
import os
import queue
import threading
import time
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch

from optima.algos import algorithm_of, make_critic, make_policy, make_store, record_schema
from optima.algos.schema import Dims, RecordSchema, batch_message, parse_segment
from optima.config import OptimaConfig
from optima.files import write_atomic
from optima.policy_slot import PolicySlot, ask_latest, weights_receiver
from optima.runtime import PhaseClock, ServiceContext
from optima.wire.codec import VersionGate, WireError, decode, encode, messages_pb2
from optima.wire.keys import FLOW_WINDOW, publisher
from .journal import Journal, Recovered

log = logging.getLogger("optima.buffer")


def state_path(config: OptimaConfig) -> Path:
    return Path(config.run.runs_dir) / config.run.name / "buffer" / "state.json"


def save_state(path: Path, store) -> None:
    """Atomically write the store's statistics and the counters they go with."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps({"store": store.state(), "counters": store.counters}, indent=2))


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
        self.left = (int(self.values[0]), int(self.values[1]))  # what the previous buffer held when it stopped

    def settle(self, sequences: int, agent_steps: int) -> tuple[int, int]:
        """The previous buffer's data, of which this one stored (sequences, agent_steps) again: the rest is lost
        (counted); returns it."""
        lost = (max(0, self.left[0] - sequences), max(0, self.left[1] - agent_steps))
        self.values[2:] += lost
        self.values[:2] = 0.0
        return lost

    def hold(self, sequences: int, agent_steps: int) -> None:
        self.values[0], self.values[1] = sequences, agent_steps

    @property
    def lost(self) -> dict[str, float]:
        return {"sequences_lost": float(self.values[2]), "agent_steps_lost": float(self.values[3])}

    def close(self, run_ending: bool = True) -> None:
        """A clean stop at the run's end drops the queue on purpose: nothing held is counted as lost. Otherwise
        (the launcher died) what is held stays here, and the next buffer of the run (--resume) counts it."""
        if run_ending:
            self.values[:2] = 0.0
        self.values.flush()


CRITIC_THREADS = 1  # the critic's passes run beside the learner's update, which the cores are for


class CriticWeights:
    """The learner's newest weights for the store's critic (PPO): subscribed, asked for while none have
    arrived, swapped in by the loop before it values a batch's segments."""

    def __init__(self, config: OptimaConfig, ctx: ServiceContext, counters: dict):
        torch.set_num_threads(CRITIC_THREADS)
        self.config, self.ctx, self.counters = config, ctx, counters
        self.slot = PolicySlot(make_policy(config).eval(), config.transport.max_version_jump)
        counters.update(weights_not_newer=0.0, critic_version=-1.0)
        self.on_weights = weights_receiver(config, ctx, self.slot, counters)
        self.subscription = ctx.session.declare_subscriber(ctx.keys.key("weights"), self.on_weights)

    def refresh(self) -> bool:
        """Swap in what arrived; whether the critic has weights (what the store serves a batch with)."""
        if self.slot.swap():
            self.counters["critic_version"] = float(self.slot.version)
        return self.slot.ready.is_set()

    def ask_if_missing(self) -> None:
        """Periodic: a buffer started after the learner published asks for its latest weights, until some
        arrived (swapped in or waiting for the loop's next swap)."""
        if self.slot.gate.newest is None:
            ask_latest(self.config, self.ctx, self.on_weights)

    def close(self) -> None:
        self.subscription.undeclare()


def take_segment(config: OptimaConfig, schema: RecordSchema, dims: Dims, store, versions: VersionGate,
                 payload: bytes, took=lambda header: None, taken=lambda header: False,
                 journal: Journal | None = None, recovered: Recovered | None = None) -> None:
    """Decode, check and store one TrajectorySegment (raises WireError naming what is wrong). `took` hears its
    header once it is stored (in the journal too) or refused: either way the sender's window moves on.
    `taken(header)`: whether this segment was stored before (an actor re-sends what a killed buffer had not
    acknowledged; its successor may have it from the journal). `recovered`: a segment from the journal, stored
    again without the vehicle columns the store had released."""
    msg = decode(messages_pb2.TrajectorySegment, payload, config.transport.max_message_bytes, config.run.name)
    try:
        if taken(msg.header):
            raise WireError("duplicate", f"segment {msg.header.sequence} of {msg.header.instance} is stored already")
        agent, env, tail = parse_segment(msg, schema, dims, config.actor.segment_horizon, config.algo.name)
        if versions.newest is not None:  # steps cannot come from a policy far past the learner's
            versions.check(int(env["policy_version"].max()))
        if recovered is not None and recovered.released.size:
            agent["mask"] = agent["mask"].copy()
            agent["mask"][:, recovered.released] = False
        sequences = int(agent["mask"].any(axis=0).sum())
        if recovered is not None and not sequences:
            return  # released whole
        if recovered is None and store.refuses(sequences, queue_slack(config)):
            raise WireError("over capacity", f"the queue holds {store.queued_sequences} sequences, at most "
                            f"{store.capacity} + {queue_slack(config)} (a producer that ignores the flow flag)")
        tag = recovered.tag if recovered is not None else journal.append(payload) if journal is not None else None
        units = store.add((msg.header.instance, msg.env_index), agent, env, tail, tag)
        if journal is not None:
            journal.hold(tag, units)
    finally:
        took(msg.header)


def release(store, journal: Journal | None) -> None:
    """What the store let go of (served, discarded, evicted) leaves the journal."""
    if journal is not None:
        for tag, columns in store.released:
            journal.release(tag, columns)
    store.released.clear()


def store_again(config: OptimaConfig, schema: RecordSchema, dims: Dims, store, versions: VersionGate,
                journal: Journal, took=lambda header: None) -> None:
    """Store what the journal kept of the previous buffer's store, less what that store had released; `took`
    hears each header (its sender's window: what it re-sends is then a duplicate)."""
    for item in journal.recover():
        try:
            take_segment(config, schema, dims, store, versions, item.payload, took, journal=journal, recovered=item)
        except WireError as exc:  # cannot happen to what this run stored; counted lost if it does
            log.warning("journal segment %d not stored again: %s", item.tag, exc)
        release(store, journal)
    journal.recovered()


WAIT_BOUNDARIES = 2  # segment boundaries of every actor waiting in the intake at which the flow flag turns off
INTAKE_BOUNDARIES = 8  # what the intake holds at most; an honest actor holds at most its window there
assert FLOW_WINDOW + 1 < INTAKE_BOUNDARIES  # a window, and the boundary being published when it filled
ACK_INTERVAL_S = 0.02  # while the intake is busy, how often the flow flag acknowledges what the loop took


def queue_slack(config: OptimaConfig) -> int:
    """Agent-sequences the queue may hold past its capacity before it refuses a segment: what honest actors
    can still add once the flow flag has turned, the intake's INTAKE_BOUNDARIES boundaries of every actor
    and one more boundary each in flight."""
    actor = config.actor
    return (INTAKE_BOUNDARIES + 1) * actor.instances * actor.num_envs * config.scenario.num_vehicles


class Intake:
    """The loop's work queue: segments and batch requests in arrival order. Segments beyond `max_segments`
    waiting are dropped at arrival and counted (a flood cannot grow memory); requests are always queued."""

    def __init__(self, max_segments: int):
        self.max_segments, self.dropped = max_segments, 0
        self._queue: queue.Queue = queue.Queue()
        self._segments = 0
        self._lock = threading.Lock()

    def put_segment(self, payload) -> bool:
        with self._lock:
            if self._segments >= self.max_segments:
                self.dropped += 1
                return False
            self._segments += 1
        self._queue.put(("segment", payload))
        return True

    def put_request(self, query) -> None:
        self._queue.put(("request", query))

    @property
    def pending_segments(self) -> int:
        with self._lock:
            return self._segments

    def get(self, timeout: float):
        kind, item = self._queue.get(timeout=timeout)
        if kind == "segment":
            with self._lock:
                self._segments -= 1
        return kind, item


def take_announcement(store, versions: VersionGate, msg) -> None:
    """The learner's version from a decoded WeightsAnnouncement (raises WireError for an implausible one)."""
    if versions.admit(int(msg.version)):  # the newest, or the learner's stream after one forged far ahead
        store.learner_version = versions.newest


class Flow:
    """The flow flag: accepting while the store has room and the loop keeps up with its intake, with each actor's
    latest segment taken off the intake (its window's acknowledgement: an actor cannot outrun the flag, however
    late the flag arrives). Sent as it is at the moment it is sent (so a stale 'accepting' can never overtake a
    'wait'), from the arrival that fills the intake to WAIT_BOUNDARIES (not after the loop's current item), by the
    loop when it changes, and by the loop when it took segments (at once when the intake is empty, else every
    ACK_INTERVAL_S)."""

    def __init__(self, ctx: ServiceContext, store, work: Intake, boundary: int, actors: int):
        self.ctx, self.store, self.work, self.wait_at = ctx, store, work, WAIT_BOUNDARIES * boundary
        self.publisher = publisher(ctx.session, ctx.keys, "flow")
        self._lock, self._told_to_wait, self._was = threading.Lock(), threading.Event(), True
        self.taken: OrderedDict[str, int] = OrderedDict()  # the most recently heard first out when full
        self.max_actors, self._unsent, self._sent_at = 4 * actors, False, 0.0  # restarted actors are new ones

    def accepting(self) -> bool:
        return self.store.accepting and self.work.pending_segments < self.wait_at

    def send(self) -> bool:
        with self._lock:
            now = self.accepting()
            flow = messages_pb2.BufferFlow(header=self.ctx.sender.header(), accepting=now, taken=self.taken)
            self.publisher.put(encode(flow, self.ctx.max_bytes))
            self._unsent, self._sent_at = False, time.monotonic()
        return now

    def took(self, header) -> None:
        """The loop took a segment off the intake: its sender's window moves on."""
        with self._lock:
            self.taken[header.instance] = max(header.sequence, self.taken.get(header.instance, 0))
            self.taken.move_to_end(header.instance)
            while len(self.taken) > self.max_actors:
                self.taken.popitem(last=False)
            self._unsent = True

    def stored_before(self, header) -> bool:
        """A segment at or below its sender's newest taken one: already stored (an actor re-sends its window to a
        successor buffer, which may have stored it from the journal)."""
        with self._lock:
            return header.sequence <= self.taken.get(header.instance, -1)

    def acks_due(self) -> bool:
        with self._lock:
            return self._unsent and (self.work.pending_segments == 0
                                     or time.monotonic() - self._sent_at >= ACK_INTERVAL_S)

    def arrived(self) -> None:
        """After a segment joined the intake: tell actors to wait once it holds WAIT_BOUNDARIES."""
        if self.work.pending_segments >= self.wait_at and not self._told_to_wait.is_set():
            self._told_to_wait.set()  # the loop says when to go on
            self.send()

    def changed(self) -> bool:
        """After the loop's item: whether the flag is due (it changed, or actors wait on a told 'wait')."""
        now = self.accepting()
        due = now != self._was or (now and self._told_to_wait.is_set())
        if due:
            self._was = now
            self._told_to_wait.clear()
        return due


class Requests:
    """Learner batch requests, answered in arrival order once the store can serve them (deferred replies)."""

    def __init__(self, config: OptimaConfig, ctx: ServiceContext, store, clock: PhaseClock, counters: dict):
        self.config, self.ctx, self.store, self.clock, self.counters = config, ctx, store, clock, counters
        self.waiting: list = []

    def add(self, query) -> None:
        self.waiting.append((time.monotonic(), query))

    def expire(self) -> None:
        """A request older than most of the learner's timeout may be gone: answering it would lose the data."""
        expiry = time.monotonic() - 0.8 * self.config.transport.query_timeout_s
        while self.waiting and self.waiting[0][0] < expiry:
            _, query = self.waiting.pop(0)
            query.reply_err(b"request expired")
            query.drop()

    def serve(self) -> None:
        while self.waiting:
            with self.clock("batch"):
                taken = self.store.take_batch()
                if taken is None:
                    return
                _, query = self.waiting.pop(0)
                payload = encode(batch_message(messages_pb2, self.ctx.sender.header(), self.config.algo.name,
                                               *taken), self.ctx.max_bytes)
                self.counters["batch_bytes"] += len(payload)
                query.reply(query.key_expr, payload)
                query.drop()

    def close(self) -> None:
        for _, query in self.waiting:
            query.reply_err(b"buffer stopping")
            query.drop()


class Buffer:
    """The buffer's state and the steps of its loop. One work queue holds both inputs in arrival order (the
    flow flag keeps honest actors below its bound); each item, and each status or save, runs under one lock,
    since an item changes several counters at once."""

    def __init__(self, config: OptimaConfig, ctx: ServiceContext):
        self.config, self.ctx = config, ctx
        self.counters = {"batch_bytes": 0.0}
        self.weights = CriticWeights(config, ctx, self.counters) if algorithm_of(config).critic else None
        critic = None if self.weights is None else make_critic(config, self.weights.slot.policy, self.weights.refresh)
        self.store = make_store(config, critic)
        self.schema, self.dims = record_schema(config), Dims.of(config.scenario)
        self.path = state_path(config)
        self.counters["state_restored"] = float(load_state(self.path, self.store))
        self.clock = PhaseClock(self.counters, "segment", "batch")
        if self.counters["state_restored"]:
            log.info("statistics restored from %s", self.path)
        producers = config.actor.instances * config.actor.num_envs
        self.work = Intake(INTAKE_BOUNDARIES * producers)
        self.flow = Flow(ctx, self.store, self.work, producers, config.actor.instances)
        self.requests = Requests(config, ctx, self.store, self.clock, self.counters)
        self.versions = VersionGate(config.transport.max_version_jump, "announced")
        self.journal = Journal(self.path.with_name("journal")) if config.buffer.journal else None
        self.ledger = Ledger(self.path.with_name("held.f64"))
        self.recover()
        self.lock = threading.Lock()
        self.parent = os.getppid()  # the launcher, under optima train: if it dies, the run has not ended

    def recover(self) -> None:
        """Store again what the journal kept of the previous buffer's store; count the rest of what it held."""
        before = self.store.held()
        if self.journal is not None:
            store_again(self.config, self.schema, self.dims, self.store, self.versions, self.journal, self.flow.took)
        again = tuple(now - was for now, was in zip(self.store.held(), before))
        self.counters["sequences_recovered"], self.counters["agent_steps_recovered"] = map(float, again)
        lost = self.ledger.settle(*again)
        if any(self.ledger.left):
            log.warning("the previous buffer held %d sequences (%d agent-steps) when it stopped: %d stored again "
                        "from the journal, %d counted as lost", *self.ledger.left, again[0], lost[0])

    def on_segment(self, sample) -> None:
        if self.work.put_segment(sample.payload):
            self.flow.arrived()
        else:
            self.ctx.rejections.record("TrajectorySegment", WireError("intake full", "the buffer's loop is behind "
                                                                      "a flood of segments"))

    def on_announce(self, sample) -> None:
        msg = self.ctx.receive(messages_pb2.WeightsAnnouncement, sample)
        if msg is None:
            return
        try:
            take_announcement(self.store, self.versions, msg)
        except WireError as exc:
            self.ctx.rejections.record("WeightsAnnouncement", exc)

    def publish(self) -> None:
        accepting = self.flow.send()  # first: the flag must not wait for the loop's item (the lock) to be told
        with self.lock:
            store = self.store
            status = {**store.counters, **self.counters, **self.ledger.lost,
                      "discarded_fraction": store.discarded_fraction, "learner_version": float(store.learner_version),
                      "accepting": float(accepting)}
        self.ctx.publish_status("serving", status, policy_version=int(status["learner_version"]))

    def save(self) -> None:
        with self.lock:
            save_state(self.path, self.store)

    def step(self, timeout: float) -> None:
        """One item from the work queue (a segment to store, or a learner's request to queue), then every
        request that can be served or has expired."""
        try:
            kind, item = self.work.get(timeout=timeout)
        except queue.Empty:
            return
        with self.lock:
            if kind == "request":
                self.requests.add(item)
            else:
                try:
                    with self.clock("segment"):
                        take_segment(self.config, self.schema, self.dims, self.store, self.versions, item.to_bytes(),
                                     self.flow.took, self.flow.stored_before, self.journal)
                except WireError as exc:
                    self.ctx.rejections.record("TrajectorySegment", exc)
            self.requests.expire()
            self.requests.serve()
            release(self.store, self.journal)
            self.ledger.hold(*self.store.held())
        if self.flow.changed():
            self.publish()
        elif self.flow.acks_due():
            self.flow.send()

    def close(self) -> None:
        self.requests.close()
        save_state(self.path, self.store)
        held, _ = self.store.held()
        orphaned = os.getppid() != self.parent
        if held and orphaned:
            log.warning("the launcher is gone: stopping with %d sequences queued, %s when the run resumes", held,
                        "kept in the journal" if self.journal is not None else "counted as lost")
        elif held:
            log.info("stopping with %d sequences queued (the run is ending; not kept)", held)
        if self.journal is not None:
            self.journal.close(keep=orphaned)
        self.ledger.close(run_ending=not orphaned)
        if self.weights is not None:
            self.weights.close()


def main(config: OptimaConfig, ctx: ServiceContext) -> None:
    buffer = Buffer(config, ctx)
    declared = [ctx.session.declare_subscriber(ctx.keys.key("segments"), buffer.on_segment),
                ctx.session.declare_queryable(ctx.keys.key("batch"), buffer.work.put_request),
                ctx.session.declare_subscriber(ctx.keys.key("announce"), buffer.on_announce)]
    ctx.every(config.transport.status_interval_s, buffer.publish)
    ctx.every(config.buffer.state_every_s, buffer.save)
    if buffer.weights is not None:
        ctx.every(1.0, buffer.weights.ask_if_missing)
    ctx.health.ready()  # subscribed and answering batch requests
    while not ctx.stop.is_set():
        ctx.health.beat()
        buffer.step(timeout=0.5)
    buffer.close()
    for subscription in declared:
        subscription.undeclare()
