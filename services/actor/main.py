"""Actor: steps E environments; one inference request per step; trajectory segments to the buffer.

Dumb and restartable (SEED RL): it holds no policy. It spreads requests over the live inference replicas
(liveliness) and fails over when one disappears; it waits while the buffer reports it is full
(backpressure) instead of producing data only to have it discarded.
"""

from __future__ import annotations

import logging
import threading
import time
import zlib
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import prometheus_client as prom
import zenoh

from optima.config import OptimaConfig
from optima.runtime import ServiceContext
from optima.sim.core import IntersectionVecEnv, StepResult
from optima.wire.codec import WireError, array, decode, encode, messages_pb2, tensor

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
    """The buffer's latest `accepting` flag; actors wait on it at segment boundaries."""

    def __init__(self):
        self.accepting = False
        self.cond = threading.Condition()

    def on_status(self, ctx: ServiceContext, sample) -> None:
        status = ctx.receive(messages_pb2.ServiceStatus, sample)
        if status is None:
            return
        with self.cond:
            self.accepting = status.accepting
            self.cond.notify_all()

    def wait(self, stop: threading.Event) -> None:
        with self.cond:
            while not self.accepting and not stop.is_set():
                self.cond.wait(timeout=0.5)


class SegmentRecorder:
    """Per-step arrays of all E environments for one segment; cut into one message per environment."""

    FIELDS = ("observation", "neighbours", "global_state", "neighbour_index", "action", "log_prob", "value",
              "reward", "done", "mask", "version")

    def __init__(self):
        self.steps: dict[str, list[np.ndarray]] = {f: [] for f in self.FIELDS}
        self.terms: dict[str, list[np.ndarray]] = {}

    def __len__(self) -> int:
        return len(self.steps["reward"])

    def record(self, before: StepResult, reply, action, after: StepResult) -> None:
        s = self.steps
        s["observation"].append(before.observation)
        s["neighbours"].append(before.neighbours)
        s["global_state"].append(before.global_state)
        s["neighbour_index"].append(before.neighbour_index.astype(np.int32))
        s["action"].append(action)
        s["log_prob"].append(reply["log_prob"])
        s["value"].append(reply["value"])
        s["reward"].append(after.reward)
        s["done"].append(after.terminated | after.truncated)
        s["mask"].append(before.active)
        s["version"].append(np.full(before.active.shape[0], reply["version"], dtype=np.int64))
        for name, value in after.reward_terms.items():
            self.terms.setdefault(name, []).append(value)

    def messages(self, ctx: ServiceContext, bootstrap_value: np.ndarray):
        stacked = {k: np.stack(v) for k, v in self.steps.items()}  # [H, E, ...]
        terms = {k: np.stack(v) for k, v in self.terms.items()}
        for e in range(stacked["reward"].shape[1]):
            yield messages_pb2.TrajectorySegment(
                header=ctx.sender.header(), env_index=e,
                observation=tensor(stacked["observation"][:, e]), neighbours=tensor(stacked["neighbours"][:, e]),
                global_state=tensor(stacked["global_state"][:, e]),
                neighbour_index=tensor(stacked["neighbour_index"][:, e]), action=tensor(stacked["action"][:, e]),
                log_prob=tensor(stacked["log_prob"][:, e]), value=tensor(stacked["value"][:, e]),
                reward=tensor(stacked["reward"][:, e]),
                reward_terms={k: tensor(v[:, e]) for k, v in terms.items()},
                done=tensor(stacked["done"][:, e]), mask=tensor(stacked["mask"][:, e]),
                policy_version=tensor(stacked["version"][:, e]), bootstrap_value=tensor(bootstrap_value[e]),
            ), int(stacked["mask"][:, e].any(axis=0).sum())


def request_actions(ctx: ServiceContext, replicas: Replicas, res: StepResult, counters: dict) -> dict | None:
    """One ObservationBatch to a live replica, failing over to the others; None if stopping."""
    message = messages_pb2.ObservationBatch(
        header=ctx.sender.header(), observation=tensor(res.observation), neighbours=tensor(res.neighbours),
        global_state=tensor(res.global_state), active=tensor(res.active))
    payload = encode(message, ctx.max_bytes)
    while not ctx.stop.is_set():
        if not replicas.wait_any(ctx.stop):
            continue
        for replica in replicas.order(ctx.keys.index_of):
            for reply in ctx.session.get(ctx.keys.infer(replica), payload=payload,
                                         timeout=ctx.config.transport.query_timeout_s):
                if reply.ok is None:
                    counters["inference_errors"] += 1
                    continue
                try:
                    answer = decode(messages_pb2.ActionReply, reply.ok.payload.to_bytes(), ctx.max_bytes,
                                    ctx.keys.run)
                    action = array(answer.action, "action", np.float32, 3)
                    if action.shape[:2] != res.active.shape:
                        raise WireError("malformed", f"action shape {action.shape} for {res.active.shape}")
                    return {"action": action, "log_prob": array(answer.log_prob, "log_prob", np.float32, 2),
                            "value": array(answer.value, "value", np.float32, 2), "version": answer.policy_version}
                except WireError as exc:
                    ctx.rejections.record("ActionReply", exc)
            counters["failovers"] += 1
    return None


def main(config: OptimaConfig, ctx: ServiceContext) -> None:
    cfg = config.actor
    env = IntersectionVecEnv(config.scenario, num_envs=cfg.num_envs)
    seed = np.random.SeedSequence([cfg.seed, ctx.index, zlib.crc32(ctx.sender.instance.encode())])
    res = env.reset(seed=int(seed.generate_state(1)[0]))
    replicas, backpressure = Replicas(), Backpressure()
    live_sub = ctx.session.liveliness().declare_subscriber(ctx.keys.alive_of("inference"), replicas.on_token,
                                                           history=True)
    status_sub = ctx.session.declare_subscriber(ctx.keys.status_of("buffer"),
                                                lambda s: backpressure.on_status(ctx, s))
    segments_pub = ctx.session.declare_publisher(ctx.keys.segments, congestion_control=zenoh.CongestionControl.BLOCK,
                                                 reliability=zenoh.Reliability.RELIABLE)
    metrics_pub = ctx.session.declare_publisher(ctx.keys.episode_metrics)
    counters = {"env_steps": 0.0, "agent_steps": 0.0, "segments_published": 0.0, "sequences_published": 0.0,
                "episodes": 0.0, "inference_errors": 0.0, "failovers": 0.0, "policy_version": 0.0}
    agent_steps = prom.Counter("optima_actor_agent_steps", "agent-steps generated", registry=ctx.registry)
    ctx.every(config.transport.status_interval_s, lambda: ctx.publish_status("serving", dict(counters)))
    recorder = SegmentRecorder()
    returns = np.zeros(res.active.shape)
    latencies: deque = deque(maxlen=2000)
    backpressure.wait(ctx.stop)  # then again at every segment boundary
    while not ctx.stop.is_set():
        started = time.perf_counter()
        reply = request_actions(ctx, replicas, res, counters)
        if reply is None:
            break
        latencies.append(time.perf_counter() - started)
        if len(latencies) >= 20:
            counters["rpc_p50_ms"], counters["rpc_p99_ms"] = (1000 * float(q) for q in
                                                              np.percentile(latencies, [50, 99]))
        if len(recorder) == cfg.segment_horizon:
            for message, sequences in recorder.messages(ctx, reply["value"]):
                segments_pub.put(encode(message, ctx.max_bytes))
                counters["segments_published"] += 1
                counters["sequences_published"] += sequences
            recorder = SegmentRecorder()
            backpressure.wait(ctx.stop)
        action = reply["action"]
        after = env.step(np.clip(action, -1.0, 1.0))
        recorder.record(res, reply, action, after)
        acted = int(res.active.sum())
        counters["env_steps"] += cfg.num_envs
        counters["agent_steps"] += acted
        counters["policy_version"] = float(reply["version"])
        agent_steps.inc(acted)
        returns += after.reward
        for e, metrics in after.episode_metrics.items():
            counters["episodes"] += 1
            message = messages_pb2.EpisodeMetrics(header=ctx.sender.header(), policy_version=reply["version"],
                                                  metrics=metrics, episode_return=float(returns[e].mean()))
            metrics_pub.put(encode(message, ctx.max_bytes))
            returns[e] = 0.0
        res = after
    ctx.publish_status("stopping", dict(counters))
    for sub in (live_sub, status_sub):
        sub.undeclare()
