"""Buffer: receives segments, keeps data fresh, normalizes centrally, serves each learner its share.

Segments arrive on a bounded channel and are processed on this loop; learner requests wait (deferred
replies) until enough fresh data is queued. The buffer publishes `accepting` in its status: actors hold
back while it is full, so data is not produced only to be discarded.
"""

from __future__ import annotations

import json
import logging
import queue
import time
from pathlib import Path

import numpy as np
import prometheus_client as prom

from optima.config import OptimaConfig
from optima.rl.checkpoint import latest_checkpoint
from optima.runtime import ServiceContext
from optima.wire.codec import WireError, array, decode, encode, messages_pb2, tensor
from optima.rl.store import GAP_BUCKETS, BufferStore, Segment

log = logging.getLogger("optima.buffer")


def parse_segment(ctx: ServiceContext, payload: bytes) -> Segment:
    msg = decode(messages_pb2.TrajectorySegment, payload, ctx.max_bytes, ctx.keys.run)
    get = lambda name, dtype, ndim: array(getattr(msg, name), name, dtype, ndim)
    seg = Segment(source=(msg.header.instance, msg.env_index), observation=get("observation", np.float32, 3),
                  neighbours=get("neighbours", np.float32, 4), global_state=get("global_state", np.float32, 2),
                  action=get("action", np.float32, 3), log_prob=get("log_prob", np.float32, 2),
                  value=get("value", np.float32, 2), reward=get("reward", np.float32, 2),
                  done=get("done", np.bool_, 2), mask=get("mask", np.bool_, 2),
                  version=get("policy_version", np.int64, 1), bootstrap_value=get("bootstrap_value", np.float32, 1))
    horizon, agents = seg.reward.shape
    expected = {"observation": seg.observation.shape[:2], "action": seg.action.shape[:2],
                "neighbours": seg.neighbours.shape[:2], "log_prob": seg.log_prob.shape, "value": seg.value.shape,
                "done": seg.done.shape, "mask": seg.mask.shape}
    bad = [k for k, v in expected.items() if v != (horizon, agents)]
    if bad or seg.global_state.shape[0] != horizon or seg.version.shape != (horizon,) \
            or seg.bootstrap_value.shape != (agents,):
        raise WireError("malformed", f"segment arrays disagree on [H={horizon}, N={agents}]: {bad or 'global/version'}")
    return seg


def restore_normalizer(config: OptimaConfig, store: BufferStore):
    """A restarted buffer continues the running statistics saved with the run's latest checkpoint."""
    path = latest_checkpoint(Path(config.run.runs_dir) / config.run.name / "checkpoints")
    if path is None:
        return None
    state = json.loads((path / "meta.json").read_text()).get("normalizer")
    if not state:
        return None
    store.load_normalizer_state(state)
    return path


def batch_message(ctx: ServiceContext, arrays: dict) -> messages_pb2.TrainingBatch:
    return messages_pb2.TrainingBatch(
        header=ctx.sender.header(), observation=tensor(arrays["observation"]), neighbours=tensor(arrays["neighbours"]),
        global_state=tensor(arrays["global_state"]), action=tensor(arrays["action"]),
        log_prob=tensor(arrays["log_prob"]), value=tensor(arrays["value"]), advantage=tensor(arrays["advantage"]),
        return_=tensor(arrays["returns"]), policy_version=tensor(arrays["policy_version"]),
        learner_version=int(arrays["learner_version"]), mean_version_gap=float(arrays["mean_version_gap"]))


def main(config: OptimaConfig, ctx: ServiceContext) -> None:
    store = BufferStore(config)
    restored = restore_normalizer(config, store)
    if restored:
        log.info("normalizer statistics restored from %s", restored)
    # one queue for both inputs, in arrival order; its depth is bounded by the backpressure flag
    work: queue.Queue = queue.Queue()
    segments = ctx.session.declare_subscriber(ctx.keys.segments, lambda s: work.put(("segment", s.payload)))
    batches = ctx.session.declare_queryable(ctx.keys.batch_any, lambda q: work.put(("request", q)))

    def on_announce(sample) -> None:
        msg = ctx.receive(messages_pb2.WeightsAnnouncement, sample)
        if msg is not None:
            store.learner_version = max(store.learner_version, int(msg.version))

    announcements = ctx.session.declare_subscriber(ctx.keys.weights_announce, on_announce)
    gauges = {name: prom.Gauge(f"optima_buffer_{name}", name.replace("_", " "), registry=ctx.registry)
              for name in store.counters}
    discarded = prom.Gauge("optima_buffer_discarded_fraction", "agent-steps discarded / received",
                           registry=ctx.registry)
    gap_hist = prom.Gauge("optima_buffer_version_gap_steps", "served agent-steps by version gap bucket", ["gap"],
                          registry=ctx.registry)

    def publish() -> None:
        for name, value in store.counters.items():
            gauges[name].set(value)
        discarded.set(store.discarded_fraction)
        for bucket in GAP_BUCKETS:
            gap_hist.labels(str(bucket)).set(store.gap_histogram[bucket])
        ctx.publish_status("serving", {**store.counters, **store.normalizer_state(),
                                       "discarded_fraction": store.discarded_fraction,
                                       "learner_version": float(store.learner_version),
                                       "capacity_sequences": float(store.capacity),
                                       **{f"gap_{b}": float(n) for b, n in store.gap_histogram.items()}},
                           accepting=store.accepting, policy_version=store.learner_version)

    ctx.every(config.transport.status_interval_s, publish)
    waiting: list = []
    was_accepting = True
    while not ctx.stop.is_set():
        try:
            kind, item = work.get(timeout=0.5)
        except queue.Empty:
            continue
        if kind == "segment":
            try:
                store.add(parse_segment(ctx, item.to_bytes()))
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
            arrays = store.take_batch()
            if arrays is None:
                break
            _, query = waiting.pop(0)
            query.reply(query.key_expr, encode(batch_message(ctx, arrays), ctx.max_bytes))
            query.drop()
        if store.accepting != was_accepting:
            was_accepting = store.accepting
            publish()
    for _, query in waiting:
        query.reply_err(b"buffer stopping")
        query.drop()
    for declared in (segments, batches, announcements):
        declared.undeclare()
