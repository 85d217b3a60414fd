"""Inference: dynamic batching of observation requests from many actors, forward pass on its device.

Requests are queued by a Zenoh callback; the loop takes the first, waits up to max_wait_ms for up to
max_batch, answers all with one forward pass and the policy version used. New weights are decoded on the
subscriber's thread and swapped in between batches, so a swap never pauses more than one batch.
"""

from __future__ import annotations

import logging
import queue
import threading
import time

import numpy as np
import prometheus_client as prom
import torch

from optima.config import OptimaConfig
from optima.rl.model import ActorCritic, load_weights, resolve_device
from optima.runtime import ServiceContext
from optima.wire.codec import WireError, array, decode, encode, messages_pb2, tensor
from optima.weights import spec_for

log = logging.getLogger("optima.inference")


class PolicySlot:
    """The model in use plus the newest weights waiting to be swapped in."""

    def __init__(self, model: ActorCritic):
        self.model, self.version = model, -1
        self._pending: tuple[int, bytes] | None = None
        self._lock = threading.Lock()
        self.ready = threading.Event()

    def offer(self, version: int, blob: bytes) -> None:
        with self._lock:
            newest = self._pending[0] if self._pending else self.version
            if version > newest:
                self._pending = (version, blob)

    def swap(self) -> bool:
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is None:
            return False
        load_weights(self.model, pending[1])
        self.version = pending[0]
        self.ready.set()
        return True


def main(config: OptimaConfig, ctx: ServiceContext) -> None:
    cfg = config.inference
    device = resolve_device(cfg.device)
    if device.type == "cpu":
        torch.set_num_threads(cfg.threads)
    slot = PolicySlot(ActorCritic(spec_for(config)).to(device).eval())
    requests_total = prom.Counter("optima_inference_requests", "requests answered", registry=ctx.registry)
    batch_hist = prom.Histogram("optima_inference_batch_requests", "requests per forward pass",
                                buckets=(1, 2, 4, 8, 16, 32, 64), registry=ctx.registry)
    version_gauge = prom.Gauge("optima_inference_policy_version", "policy version in use", registry=ctx.registry)

    def on_weights(sample) -> None:
        blob = ctx.receive(messages_pb2.WeightsBlob, sample)
        if blob is not None:
            slot.offer(blob.version, blob.safetensors)

    weights_sub = ctx.session.declare_subscriber(ctx.keys.weights, on_weights)
    pending: queue.Queue = queue.Queue()
    queryable = ctx.session.declare_queryable(ctx.keys.infer(ctx.index), pending.put)
    counters = {"requests": 0.0, "batches": 0.0, "swaps": 0.0}
    ctx.every(config.transport.status_interval_s,
              lambda: ctx.publish_status("serving" if slot.ready.is_set() else "starting", dict(counters),
                                         policy_version=max(slot.version, 0)))
    log.info("device %s, waiting for weights", device)
    while not ctx.stop.is_set() and not slot.ready.is_set():
        for reply in ctx.session.get(ctx.keys.weights_latest, timeout=config.transport.query_timeout_s):
            if reply.ok is not None:
                on_weights(reply.ok)
        slot.swap()
    log.info("serving policy version %d on %s", slot.version, ctx.keys.infer(ctx.index))
    while not ctx.stop.is_set():
        try:
            first = pending.get(timeout=0.2)
        except queue.Empty:
            continue
        batch = [first]
        deadline = time.perf_counter() + cfg.max_wait_ms / 1000
        while len(batch) < cfg.max_batch:
            remaining = deadline - time.perf_counter()
            try:
                batch.append(pending.get(timeout=remaining) if remaining > 0 else pending.get_nowait())
            except queue.Empty:
                break
        if slot.swap():
            counters["swaps"] += 1
            version_gauge.set(slot.version)
        answer(ctx, slot, batch, device)
        counters["requests"] += len(batch)
        counters["batches"] += 1
        requests_total.inc(len(batch))
        batch_hist.observe(len(batch))
    queryable.undeclare()
    weights_sub.undeclare()


def answer(ctx: ServiceContext, slot: PolicySlot, queries: list, device: torch.device) -> None:
    """Decode every request (dropping bad ones with an error reply), one forward pass, one reply each."""
    good, parsed = [], []
    for query in queries:
        try:
            if query.payload is None:
                raise WireError("malformed", "request without payload")
            request = decode(messages_pb2.ObservationBatch, query.payload.to_bytes(), ctx.max_bytes, ctx.keys.run)
            obs = array(request.observation, "observation", np.float32, 3)
            nbr = array(request.neighbours, "neighbours", np.float32, 4)
            glob = array(request.global_state, "global_state", np.float32, 2)
            spec = slot.model.spec
            fits = (obs.shape[2] == spec.observation_size and nbr.shape[:2] == obs.shape[:2]
                    and nbr.shape[2] * nbr.shape[3] == spec.neighbour_size
                    and glob.shape == (obs.shape[0], spec.global_size))
            if not fits:
                raise WireError("malformed", f"shapes {obs.shape}, {nbr.shape}, {glob.shape} do not fit the policy")
        except WireError as exc:
            ctx.rejections.record("ObservationBatch", exc)
            query.reply_err(str(exc).encode())
            query.drop()
            continue
        good.append((query, request, obs.shape[:2]))
        parsed.append((obs, nbr, glob))
    if not good:
        return
    obs = np.concatenate([p[0].reshape(-1, p[0].shape[-1]) for p in parsed])
    nbr = np.concatenate([p[1].reshape(-1, *p[1].shape[2:]) for p in parsed])
    glob = np.concatenate([np.repeat(p[2], p[0].shape[1], axis=0) for p in parsed])
    with torch.no_grad():
        action, log_prob, value = slot.model.act(torch.as_tensor(obs, device=device),
                                                 torch.as_tensor(nbr, device=device),
                                                 torch.as_tensor(glob, device=device))
    action, log_prob, value = (t.cpu().numpy().astype(np.float32) for t in (action, log_prob, value))
    start = 0
    for query, request, (envs, agents) in good:
        stop = start + envs * agents
        reply = messages_pb2.ActionReply(
            header=ctx.sender.header(), request_sequence=request.header.sequence, policy_version=slot.version,
            action=tensor(action[start:stop].reshape(envs, agents, -1)),
            log_prob=tensor(log_prob[start:stop].reshape(envs, agents)),
            value=tensor(value[start:stop].reshape(envs, agents)))
        query.reply(query.key_expr, encode(reply, ctx.max_bytes))
        query.drop()
        start = stop
