"""Actor: steps E environments; one inference request per step; trajectory segments to the buffer.

Dumb and restartable (SEED RL): it holds no policy. Its environments' segments end in `segment_stagger`
groups at evenly spaced steps, so its data reaches the buffer in pieces that stay fresh rather than in one lump
that the learner takes several versions to consume. It spreads requests over the live inference replicas
(liveliness) and fails over when one disappears; it waits while the buffer reports it is full
(backpressure) instead of producing data only to have it discarded, and while no buffer is alive (its
liveliness token is gone), so segments are never sent into a restart.
"""

from __future__ import annotations

import logging
import threading
import time
import zlib
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import zenoh

from optima.algos import policy_outputs, record_schema
from optima.algos.schema import (Field, SegmentRecorder, decode_fields, segment_message, staggered_groups,
                                 step_values)
from optima.config import OptimaConfig
from optima.runtime import Backoff, PhaseClock, ServiceContext
from optima.sim.core import IntersectionVecEnv, StepResult
from optima.wire.codec import VersionGate, WireError, decode, encode, messages_pb2, tensor
from optima.wire.keys import every_reply, publisher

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


class Backpressure:
    """The buffer's latest flow flag; actors wait on it at segment boundaries."""

    def __init__(self):
        self.accepting = False
        self.cond = threading.Condition()

    def on_flow(self, ctx: ServiceContext, sample) -> None:
        flow = ctx.receive(messages_pb2.BufferFlow, sample)
        if flow is None:
            return
        with self.cond:
            self.accepting = flow.accepting
            self.cond.notify_all()

    def on_buffer_token(self, sample) -> None:
        """A buffer that is gone accepts nothing: hold segments until its successor reports its flow."""
        if sample.kind == zenoh.SampleKind.DELETE:
            with self.cond:
                self.accepting = False

    def wait(self, ctx: ServiceContext) -> None:
        with self.cond:
            while not self.accepting and not ctx.stop.is_set():
                ctx.health.beat()  # held back, not stuck
                self.cond.wait(timeout=0.5)


def parse_reply(config: OptimaConfig, payload: bytes, expected: dict[str, tuple[int, ...]],
                versions: VersionGate) -> dict:
    """An ActionReply's outputs (each float32 of its expected shape, finite) and its plausible policy version
    (raises WireError naming what is wrong)."""
    answer = decode(messages_pb2.ActionReply, payload, config.transport.max_message_bytes, config.run.name)
    fields = tuple(Field(name, "float32") for name in expected)
    arrays = decode_fields(answer.outputs, fields, lambda f: expected[f.name], "reply")
    versions.admit(answer.policy_version)
    return {"outputs": arrays, "version": answer.policy_version}


def observation_request(header, res: StepResult, max_bytes: int) -> bytes:
    """The ObservationBatch of one step of the actor's environments, encoded: the active slots' observations
    and neighbours, every environment's global state, and which slots are active."""
    return encode(messages_pb2.ObservationBatch(
        header=header, observation=tensor(res.observation[res.active]), neighbours=tensor(res.neighbours[res.active]),
        global_state=tensor(res.global_state), active=tensor(res.active)), max_bytes)


def expected_outputs(res: StepResult, outputs: tuple[str, ...]) -> dict[str, tuple[int, ...]]:
    """The shape of each output a reply to that request must carry: the action and the algorithm's others."""
    return {"action": (*res.active.shape, 2), **{name: res.active.shape for name in outputs}}


def request_actions(ctx: ServiceContext, replicas: Replicas, res: StepResult, outputs: tuple[str, ...],
                    counters: dict, versions: VersionGate) -> dict | None:
    """One ObservationBatch to a live replica, failing over to the others; None if stopping."""
    payload = observation_request(ctx.sender.header(), res, ctx.max_bytes)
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


def main(config: OptimaConfig, ctx: ServiceContext) -> None:
    cfg = config.actor
    schema, outputs = record_schema(config), policy_outputs(config)
    env = IntersectionVecEnv(config.scenario, num_envs=cfg.num_envs)
    seed = np.random.SeedSequence([cfg.seed, ctx.index, zlib.crc32(ctx.sender.instance.encode())])
    res = env.reset(seed=int(seed.generate_state(1)[0]))
    replicas, backpressure = Replicas(), Backpressure()
    live_sub = ctx.session.liveliness().declare_subscriber(ctx.keys.key("alive", service="inference"),
                                                           replicas.on_token, history=True)
    flow_sub = ctx.session.declare_subscriber(ctx.keys.key("flow"), lambda s: backpressure.on_flow(ctx, s))
    buffer_sub = ctx.session.liveliness().declare_subscriber(ctx.keys.key("alive", service="buffer"),
                                                             backpressure.on_buffer_token)
    segments_pub = publisher(ctx.session, ctx.keys, "segments")
    metrics_pub = publisher(ctx.session, ctx.keys, "episode")
    counters = {"env_steps": 0.0, "agent_steps": 0.0, "segments_published": 0.0, "sequences_published": 0.0,
                "segment_bytes": 0.0, "episodes": 0.0, "inference_errors": 0.0, "failovers": 0.0,
                "policy_version": 0.0}
    clock = PhaseClock(counters, "request", "segments", "sim", "record")
    ctx.every(config.transport.status_interval_s, lambda: ctx.publish_status("serving", dict(counters)))
    groups = staggered_groups(cfg.num_envs, cfg.segment_horizon, cfg.segment_stagger)
    recorders = [SegmentRecorder(schema, envs) for envs, _ in groups]
    steps_taken = 0
    versions = VersionGate(config.transport.max_version_jump, "reply")
    returns = np.zeros(res.active.shape)
    vehicles = env.spawned.copy()  # of each environment's current episode, for its mean return
    latencies: deque = deque(maxlen=2000)
    ctx.health.not_ready("a first action from an inference replica")
    backpressure.wait(ctx)  # then again at every segment boundary
    while not ctx.stop.is_set():
        started = time.perf_counter()
        with clock("request"):
            reply = request_actions(ctx, replicas, res, outputs, counters, versions)
        if reply is None:
            break
        if not latencies:
            ctx.health.ready()  # stepping: the first action came back
        latencies.append(time.perf_counter() - started)
        if len(latencies) >= 20 and steps_taken % 50 == 0:  # every step, they cost 4 % of the actor
            counters["rpc_p50_ms"], counters["rpc_p99_ms"] = (1000 * float(q) for q in
                                                              np.percentile(latencies, [50, 99]))
        action = reply["outputs"]["action"]
        env.spawn_vehicles = cfg.vehicles_at(reply["version"], config.scenario.num_vehicles)  # from next resets
        full = [g for g, recorder in enumerate(recorders) if len(recorder) == cfg.segment_horizon]
        if full:
            with clock("segments"):
                tail = step_values(res, reply["outputs"], reply["version"])
                for g in full:
                    for e, steps, tail_e in recorders[g].segments(tail):
                        payload = encode(segment_message(messages_pb2, ctx.sender.header(), config.algo.name, e,
                                                         steps, tail_e, schema), ctx.max_bytes)
                        segments_pub.put(payload)
                        counters["segments_published"] += 1
                        counters["sequences_published"] += int(steps["mask"].any(axis=0).sum())
                        counters["segment_bytes"] += len(payload)
                    recorders[g] = SegmentRecorder(schema, groups[g][0])
            backpressure.wait(ctx)
        with clock("sim"):
            after = env.step(np.clip(action, -1.0, 1.0))
        with clock("record"):
            values = step_values(res, reply["outputs"], reply["version"], after)
            for recorder, (_, first_step) in zip(recorders, groups):
                if steps_taken >= first_step:  # a group's first steps are not recorded: that is its offset
                    recorder.record(values)
        steps_taken += 1
        acted = int(res.active.sum())
        counters["env_steps"] += cfg.num_envs
        counters["agent_steps"] += acted
        counters["policy_version"] = float(reply["version"])
        returns += after.reward
        for e, metrics in after.episode_metrics.items():
            counters["episodes"] += 1
            message = messages_pb2.EpisodeMetrics(header=ctx.sender.header(), policy_version=reply["version"],
                                                  metrics=metrics, episode_return=float(returns[e].sum() / vehicles[e]))
            metrics_pub.put(encode(message, ctx.max_bytes))
            returns[e] = 0.0
            vehicles[e] = env.spawned[e]
        res = after
    ctx.publish_status("stopping", dict(counters))
    for sub in (live_sub, flow_sub, buffer_sub):
        sub.undeclare()
