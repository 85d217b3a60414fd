"""Actor: steps E environments; one inference request per step; trajectory segments to the buffer.

Dumb and restartable (SEED RL): it holds no policy. Its environments' segments end in `segment_stagger`
groups at evenly spaced steps, so its data reaches the buffer in pieces that stay fresh rather than in one lump
that the learner takes several versions to consume. It spreads requests over the live inference replicas
(liveliness) and fails over when one disappears; it waits while the buffer reports it is full
(backpressure) instead of producing data only to have it discarded, while the buffer has not yet taken
FLOW_WINDOW boundaries of its segments (so it cannot flood a buffer whose loop is behind; it keeps them and sends
them again to a successor buffer), and while no buffer is alive (its liveliness token is gone), so segments are
never sent into a restart.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
import zlib
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import zenoh

from optima.algos import policy_outputs, record_schema
from optima.algos.schema import (Field, SegmentRecorder, decode_fields, segment_message, staggered_groups,
                                 step_values)
from optima.config import OptimaConfig
from optima.runtime import Backoff, PhaseClock, ServiceContext
from optima.sim.core import IntersectionVecEnv, StepResult
from optima.wire.codec import VersionGate, WireError, decode, encode, messages_pb2, tensor
from optima.wire.keys import FLOW_WINDOW, every_reply, publisher

log = logging.getLogger("optima.actor")


@dataclass
class Replicas:
    """Live inference replicas, from liveliness tokens; round-robin choice."""

    live: dict[str, int] = field(default_factory=dict)
    changed: threading.Condition = field(default_factory=threading.Condition)
    turn: int = 0

    def on_token(self, sample) -> None:
        key = str(sample.key_expr)
        with self.changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self.live[key] = 1
            else:
                self.live.pop(key, None)
            self.changed.notify_all()

    def wait_any(self, stop: threading.Event, timeout: float = 0.5) -> bool:
        with self.changed:
            self.changed.wait_for(lambda: bool(self.live) or stop.is_set(), timeout=timeout)
            return bool(self.live)

    def order(self, replica_of) -> list[int]:
        with self.changed:
            ids = sorted({replica_of(k) for k in self.live})
        self.turn += 1
        return ids[self.turn % len(ids):] + ids[:self.turn % len(ids)] if ids else []


STALL_S = 30.0  # a full window with no segment taken this long while the buffer accepts: the segments are lost


class Backpressure:
    """The buffer's latest flow flag and this actor's window of segments: it sends them, and waits at segment
    boundaries while the buffer is not accepting or while FLOW_WINDOW boundaries of them are not yet taken off
    the buffer's intake (the flag acknowledges them), so however late the flag arrives it cannot flood the
    intake. A successor buffer (another instance in the flag) is sent again what the previous one had not taken,
    headers unchanged, so a buffer restart loses none of what was in flight or waiting in its intake."""

    def __init__(self, instance: str, window: int, counters: dict, publish: Callable[[bytes], None]):
        self.instance, self.window, self.counters, self.publish = instance, window, counters, publish
        self.accepting, self.buffer, self.acked, self.resend_due = False, "", -1, False
        self.in_flight: deque[tuple[int, bytes]] = deque()  # (header sequence, payload) of segments not yet taken
        self.progress_at = time.monotonic()
        self.cond = threading.Condition()

    def on_flow(self, ctx: ServiceContext, sample) -> None:
        flow = ctx.receive(messages_pb2.BufferFlow, sample)
        if flow is None:
            return
        with self.cond:
            if flow.header.instance != self.buffer:  # a successor: it gets what the previous one had not taken
                self.buffer, self.resend_due = flow.header.instance, bool(self.in_flight)
            self.accepting = flow.accepting
            if self.instance in flow.taken:
                self.acked = max(self.acked, flow.taken[self.instance])
                while self.in_flight and self.in_flight[0][0] <= self.acked:
                    self.in_flight.popleft()
                    self.progress_at = time.monotonic()
            self.cond.notify_all()

    def on_buffer_token(self, sample) -> None:
        """A buffer that is gone accepts nothing: hold segments until its successor reports its flow."""
        if sample.kind == zenoh.SampleKind.DELETE:
            with self.cond:
                self.accepting = False

    def send(self, sequence: int, payload: bytes) -> None:
        with self.cond:
            if sequence > self.acked:  # (its acknowledgement may already be here)
                if not self.in_flight:
                    self.progress_at = time.monotonic()
                self.in_flight.append((sequence, payload))
        self.publish(payload)

    def wait(self, ctx: ServiceContext) -> None:
        with self.cond:
            while not ctx.stop.is_set():
                if self.accepting and self.resend_due:
                    self._resend()
                if self.accepting and len(self.in_flight) < self.window:
                    return
                ctx.health.beat()  # held back, not stuck
                if self.accepting and time.monotonic() - self.progress_at > STALL_S:
                    log.warning("the buffer took none of %d segments in %.0f s: counted as unacknowledged, "
                                "going on", len(self.in_flight), STALL_S)
                    self.counters["segments_unacknowledged"] += len(self.in_flight)
                    self.in_flight.clear()
                self.cond.wait(timeout=0.5)

    def _resend(self) -> None:
        """(Holding the condition.) The window again, to a successor; the lock is let go while sending."""
        payloads, self.resend_due = [p for _, p in self.in_flight], False
        self.cond.release()
        try:
            for payload in payloads:
                self.publish(payload)
        finally:
            self.cond.acquire()
        self.counters["segments_resent"] += len(payloads)
        self.progress_at = time.monotonic()


def parse_reply(config: OptimaConfig, payload: bytes, expected: dict[str, tuple[int, ...]],
                versions: VersionGate) -> dict:
    """An ActionReply's outputs (each float32 of its expected shape, finite) and its plausible policy version
    (raises WireError naming what is wrong)."""
    answer = decode(messages_pb2.ActionReply, payload, config.transport.max_message_bytes, config.run.name)
    fields = tuple(Field(name, "float32") for name in expected)
    arrays = decode_fields(answer.outputs, fields, lambda f: expected[f.name], "reply")
    versions.admit(answer.policy_version)
    return {"outputs": arrays, "version": answer.policy_version}


def observation_request(header, res: StepResult, max_bytes: int, groups: np.ndarray | None = None) -> bytes:
    """The ObservationBatch of one step of the actor's environments, encoded: the active slots' observations
    and neighbours, every environment's global state, which slots are active and, with partner policies in the
    scene, each active slot's policy group (`groups` [E, N], 0 the learning one)."""
    message = messages_pb2.ObservationBatch(
        header=header, observation=tensor(res.observation[res.active]), neighbours=tensor(res.neighbours[res.active]),
        global_state=tensor(res.global_state), active=tensor(res.active))
    if groups is not None:
        message.policy.CopyFrom(tensor(groups[res.active].astype(np.uint8)))
    return encode(message, max_bytes)


def expected_outputs(res: StepResult, outputs: tuple[str, ...]) -> dict[str, tuple[int, ...]]:
    """The shape of each output a reply to that request must carry: the action and the algorithm's others."""
    return {"action": (*res.active.shape, 2), **{name: res.active.shape for name in outputs}}


def request_actions(ctx: ServiceContext, replicas: Replicas, res: StepResult, outputs: tuple[str, ...],
                    counters: dict, versions: VersionGate, groups: np.ndarray | None = None) -> dict | None:
    """One ObservationBatch to a live replica, failing over to the others; None if stopping."""
    payload = observation_request(ctx.sender.header(), res, ctx.max_bytes, groups)
    expected = expected_outputs(res, outputs)
    retry, failed_rounds = Backoff(ctx.stop), 0
    while not ctx.stop.is_set():
        ctx.health.beat()
        if not replicas.wait_any(ctx.stop):
            continue
        if failed_rounds:
            retry.wait()  # every replica failed the last round (a restart, or no router): back off, then retry
        failed_rounds += 1
        for replica in replicas.order(ctx.keys.index_of):
            for reply in ctx.session.get(ctx.keys.infer(replica), payload=payload,
                                         timeout=ctx.config.transport.query_timeout_s, consolidation=every_reply()):
                if reply.ok is None:
                    counters["inference_errors"] += 1
                    continue
                try:
                    return parse_reply(ctx.config, reply.ok.payload.to_bytes(), expected, versions)
                except WireError as exc:
                    ctx.rejections.record("ActionReply", exc)
            counters["failovers"] += 1
    return None


class Segments:
    """The trajectory recorders, one per staggered group of environments, and the segments they publish: a
    group's segment leaves when it holds segment_horizon steps (its first steps are not recorded: that is its
    offset, so the groups' segments leave at different steps)."""

    def __init__(self, config: OptimaConfig, ctx: ServiceContext, counters: dict, backpressure: Backpressure):
        cfg = config.actor
        self.config, self.ctx, self.counters, self.horizon = config, ctx, counters, cfg.segment_horizon
        self.backpressure = backpressure
        self.schema = record_schema(config)
        self.groups = staggered_groups(cfg.num_envs, cfg.segment_horizon, cfg.segment_stagger)
        self.recorders = [SegmentRecorder(self.schema, envs) for envs, _ in self.groups]

    def full(self) -> list[int]:
        return [g for g, recorder in enumerate(self.recorders) if len(recorder) == self.horizon]

    def publish(self, groups: list[int], res: StepResult, reply: dict) -> None:
        """The full groups' segments, closed with the values of the step about to be taken (the bootstrap)."""
        tail = step_values(res, reply["outputs"], reply["version"])
        for g in groups:
            for e, steps, tail_e in self.recorders[g].segments(tail):
                header = self.ctx.sender.header()
                payload = encode(segment_message(messages_pb2, header, self.config.algo.name, e, steps, tail_e,
                                                 self.schema), self.ctx.max_bytes)
                self.backpressure.send(header.sequence, payload)
                self.counters["segments_published"] += 1
                self.counters["sequences_published"] += int(steps["mask"].any(axis=0).sum())
                self.counters["segment_bytes"] += len(payload)
            self.recorders[g] = SegmentRecorder(self.schema, self.groups[g][0])

    def record(self, values: dict, steps_taken: int) -> None:
        for recorder, (_, first_step) in zip(self.recorders, self.groups):
            if steps_taken >= first_step:
                recorder.record(values)


class Episodes:
    """Each environment's return so far; a finished episode's metrics go out with its mean return per vehicle."""

    def __init__(self, ctx: ServiceContext, env: IntersectionVecEnv, res: StepResult, counters: dict):
        self.ctx, self.env, self.counters = ctx, env, counters
        self.returns = np.zeros(res.active.shape)
        # of each environment's current episode: its vehicles, or with partner policies its learning group's
        self.vehicles = (env.groups == 0).sum(axis=1) if env.policy_groups else env.spawned.copy()
        self.publisher = publisher(ctx.session, ctx.keys, "episode")

    def after(self, step: StepResult, version: int, learning: np.ndarray | None = None) -> None:
        """`learning`: the learning group's slots of the step (partner policies' rewards are not its return)."""
        self.returns += step.reward if learning is None else np.where(learning, step.reward, 0.0)
        for e, metrics in step.episode_metrics.items():
            self.counters["episodes"] += 1
            message = messages_pb2.EpisodeMetrics(header=self.ctx.sender.header(), policy_version=version,
                                                  metrics=metrics,
                                                  episode_return=float(self.returns[e].sum() / self.vehicles[e]))
            self.publisher.put(encode(message, self.ctx.max_bytes))
            self.returns[e] = 0.0
            self.vehicles[e] = self.env.spawned[e] if learning is None else max(int((self.env.groups[e] == 0).sum()), 1)


class RoundTrips:
    """Inference round trips: the recent ones' median and 99th percentile in the counters."""

    def __init__(self, counters: dict):
        self.counters, self.recent = counters, deque(maxlen=2000)

    def add(self, seconds: float, steps_taken: int) -> None:
        self.recent.append(seconds)
        if len(self.recent) >= 20 and steps_taken % 50 == 0:  # every step, they cost 4 % of the actor
            self.counters["rpc_p50_ms"], self.counters["rpc_p99_ms"] = (
                1000 * float(q) for q in np.percentile(self.recent, [50, 99]))


def learning_only(res: StepResult, learning: np.ndarray | None) -> StepResult:
    """The step as training data sees it: with partner policies in the scene, only the learning group's slots
    act in it (the partners' vehicles are traffic to the learner)."""
    return res if learning is None else dataclasses.replace(res, active=res.active & learning)


def main(config: OptimaConfig, ctx: ServiceContext) -> None:
    cfg = config.actor
    outputs = policy_outputs(config)
    env = IntersectionVecEnv(config.scenario, num_envs=cfg.num_envs)
    env.policy_groups = config.policy_groups  # (): one policy; else the learning group and inference.partners'
    partnered = bool(env.policy_groups)
    seed = np.random.SeedSequence([cfg.seed, ctx.index, zlib.crc32(ctx.sender.instance.encode())])
    res = env.reset(seed=int(seed.generate_state(1)[0]))
    counters = {"env_steps": 0.0, "agent_steps": 0.0, "segments_published": 0.0, "sequences_published": 0.0,
                "segment_bytes": 0.0, "episodes": 0.0, "inference_errors": 0.0, "failovers": 0.0,
                "segments_resent": 0.0, "segments_unacknowledged": 0.0, "policy_version": 0.0}
    replicas = Replicas()
    backpressure = Backpressure(ctx.sender.instance, FLOW_WINDOW * cfg.num_envs, counters,
                                publisher(ctx.session, ctx.keys, "segments").put)
    subscriptions = [
        ctx.session.liveliness().declare_subscriber(ctx.keys.key("alive", service="inference"), replicas.on_token,
                                                    history=True),
        ctx.session.declare_subscriber(ctx.keys.key("flow"), lambda s: backpressure.on_flow(ctx, s)),
        ctx.session.liveliness().declare_subscriber(ctx.keys.key("alive", service="buffer"),
                                                    backpressure.on_buffer_token)]
    clock = PhaseClock(counters, "request", "segments", "sim", "record")
    ctx.every(config.transport.status_interval_s, lambda: ctx.publish_status("serving", dict(counters)))
    segments, episodes = Segments(config, ctx, counters, backpressure), Episodes(ctx, env, res, counters)
    round_trips = RoundTrips(counters)
    versions = VersionGate(config.transport.max_version_jump, "reply")
    steps_taken = 0
    ctx.health.not_ready("a first action from an inference replica")
    backpressure.wait(ctx)  # then again at every segment boundary
    while not ctx.stop.is_set():
        started = time.perf_counter()
        learning = (env.groups == 0) if partnered else None  # this episode's deal, before a reset redraws it
        with clock("request"):
            reply = request_actions(ctx, replicas, res, outputs, counters, versions,
                                    env.groups if partnered else None)
        if reply is None:
            break
        if not round_trips.recent:
            ctx.health.ready()  # stepping: the first action came back
        round_trips.add(time.perf_counter() - started, steps_taken)
        env.spawn_vehicles = cfg.vehicles_at(reply["version"], config.scenario.num_vehicles)  # from next resets
        full = segments.full()
        own = learning_only(res, learning)
        if full:
            with clock("segments"):
                segments.publish(full, own, reply)
            backpressure.wait(ctx)
        with clock("sim"):
            after = env.step(np.clip(reply["outputs"]["action"], -1.0, 1.0))
        with clock("record"):
            segments.record(step_values(own, reply["outputs"], reply["version"], after), steps_taken)
        steps_taken += 1
        counters["env_steps"] += cfg.num_envs
        counters["agent_steps"] += int(own.active.sum())
        counters["policy_version"] = float(reply["version"])
        episodes.after(after, reply["version"], learning)
        res = after
    ctx.publish_status("stopping", dict(counters))
    for subscription in subscriptions:
        subscription.undeclare()
