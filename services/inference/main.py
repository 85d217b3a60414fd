"""Inference: dynamic batching of observation requests from many actors, forward pass on its device.

Requests are queued by a Zenoh callback; the loop takes the first and whatever else is queued, up to max_batch,
and waits up to max_wait_ms for more only while an actor seen in the last second has no request in the batch
(one actor never waits for a second request that cannot come); it answers all with one forward pass and the
policy version used. A request is always answered
whole: its E environments become E environment rows of the pass, so a CTCE pool never mixes or splits
environments (`batch_rows`); it carries only its active vehicles, the rows the pass computes. The policy is
the algorithm's inference side (its actor: PPO's critic values the segments in the buffer, off the acting path),
and beside it the frozen partner policies of inference.partners for the rows a request names. New weights are
checked on the subscriber's thread and swapped in between batches (optima/policy_slot.py).
"""

from __future__ import annotations

import logging
import queue
import time
from dataclasses import dataclass

import numpy as np
import prometheus_client as prom
import torch

from optima.algos import make_policy, serving_precision
from optima.algos.schema import GLOBAL_STATE, NEIGHBOURS, OBSERVATION, Dims, Field, check_array, encode_fields
from optima.config import OptimaConfig
from optima.policies import load_partners
from optima.policy_slot import PolicySlot, first_weights, weights_receiver
from optima.rl.nets import Rows, act_rows, matmul_precision, resolve_device
from optima.runtime import PhaseClock, ServiceContext
from optima.wire.codec import WireError, array, decode, encode, messages_pb2

log = logging.getLogger("optima.inference")


@dataclass
class Request:
    """One checked ObservationBatch: its arrays (`policy` among them: who acts for each active slot, zeros when
    the request named none) and who sent it."""

    arrays: dict[str, np.ndarray]
    sender: str


class Requesters:
    """The actors heard from lately: a batch waits for a straggler only while one of them is missing."""

    def __init__(self, horizon_s: float = 1.0):
        self.horizon_s = horizon_s
        self.last_seen: dict[str, float] = {}

    def heard(self, sender: str, now: float) -> None:
        self.last_seen[sender] = now

    def missing_from(self, senders: set[str], now: float) -> bool:
        self.last_seen = {k: t for k, t in self.last_seen.items() if now - t < self.horizon_s}
        return not self.last_seen.keys() <= senders


class Intake:
    """The requests queued on this replica's queryable (by Zenoh's callback), checked one by one and gathered
    into the batches of one forward pass each."""

    def __init__(self, config: OptimaConfig, ctx: ServiceContext, clock: PhaseClock):
        self.cfg, self.ctx, self.clock, self.dims = config.inference, ctx, clock, Dims.of(config.scenario)
        self.policies = 1 + len(config.inference.partners)
        self.pending: queue.Queue = queue.Queue()
        self.queryable = ctx.session.declare_queryable(ctx.keys.infer(ctx.index), self.pending.put)
        self.requesters = Requesters()

    def take(self, query, batch: list) -> None:
        """Check one request: a good one joins the batch, a bad one gets its error reply now."""
        with self.clock("decode"):
            try:
                request = parse_request(query.payload.to_bytes() if query.payload is not None else None, self.dims,
                                        self.ctx.max_bytes, self.ctx.keys.run, self.policies)
            except WireError as exc:
                self.ctx.rejections.record("ObservationBatch", exc)
                query.reply_err(str(exc).encode())
                query.drop()
                return
            self.requesters.heard(request.sender, time.perf_counter())
            batch.append((query, request))

    def next_batch(self) -> list | None:
        """The first request and whatever else is queued, up to max_batch; up to max_wait_ms more while an actor
        heard from lately has none in it. None when nothing came within 0.2 s; [] when what came was bad."""
        try:
            first = self.pending.get(timeout=0.2)
        except queue.Empty:
            return None
        batch: list = []
        self.take(first, batch)
        deadline = time.perf_counter() + self.cfg.max_wait_ms / 1000
        while len(batch) < self.cfg.max_batch:
            try:
                self.take(self.pending.get_nowait(), batch)
                continue
            except queue.Empty:
                pass
            now = time.perf_counter()
            if now >= deadline or not self.requesters.missing_from({r.sender for _, r in batch}, now):
                break
            try:
                self.take(self.pending.get(timeout=deadline - now), batch)
            except queue.Empty:
                break
        return batch

    def close(self) -> None:
        self.queryable.undeclare()


def main(config: OptimaConfig, ctx: ServiceContext) -> None:
    cfg = config.inference
    device = resolve_device(cfg.device)
    precision = serving_precision(config, device)
    if device.type == "cpu":
        torch.set_num_threads(cfg.threads)
    slot = PolicySlot(make_policy(config).to(device).eval(), config.transport.max_version_jump)
    partners = load_partners(config, device)  # frozen: never swapped
    batch_sizes = prom.Histogram("optima_inference_batch_requests", "requests per forward pass",
                                 buckets=(1, 2, 4, 8, 16, 32, 64), registry=ctx.registry)
    counters = {"requests": 0.0, "batches": 0.0, "swaps": 0.0, "weights_not_newer": 0.0, "policy_version": 0.0,
                "partner_rows": 0.0}
    on_weights = weights_receiver(config, ctx, slot, counters)
    weights_sub = ctx.session.declare_subscriber(ctx.keys.key("weights"), on_weights)
    clock = PhaseClock(counters, "decode", "forward", "reply")
    intake = Intake(config, ctx, clock)
    ctx.every(config.transport.status_interval_s,
              lambda: ctx.publish_status("serving" if slot.ready.is_set() else "starting", dict(counters),
                                         policy_version=max(slot.version, 0)))
    log.info("device %s, %s forward, waiting for weights", device, precision)
    first_weights(config, ctx, slot, on_weights)
    log.info("serving policy version %d on %s%s", slot.version, ctx.keys.infer(ctx.index),
             "".join(f", beside partner {name} ({count} vehicles)" for name, count in config.policy_groups[1:]))
    ctx.health.ready()
    while not ctx.stop.is_set():
        ctx.health.beat()
        batch = intake.next_batch()
        if batch is None:
            continue
        if slot.swap():  # between passes: a batch is answered by one version
            counters["swaps"] += 1
            counters["policy_version"] = float(slot.version)
        if batch:
            counters["partner_rows"] += answer(ctx, [slot.policy, *partners], slot.version, batch, device, precision,
                                               clock)
        counters["requests"] += len(batch)
        counters["batches"] += 1
        batch_sizes.observe(len(batch))
    intake.close()
    weights_sub.undeclare()


def parse_request(payload: bytes | None, dims: Dims, max_bytes: int, run: str, policies: int = 1) -> Request:
    """One ObservationBatch, its arrays checked against the scenario's sizes (raises WireError): `active`
    [E, N] first, then the A = active.sum() rows of observations and neighbours it announces, and which of the
    `policies` served acts for each (absent: the learning policy, 0)."""
    if payload is None:
        raise WireError("malformed", "request without payload")
    request = decode(messages_pb2.ObservationBatch, payload, max_bytes, run)
    active = array(request.active, "active")
    if active.ndim != 2 or active.shape[0] < 1:
        raise WireError("schema", f"request.active: expected [E, {dims.N}] with E >= 1, got {active.shape}")
    envs, count = active.shape[0], int(np.count_nonzero(active)) if active.dtype == np.bool_ else -1
    shapes = {"active": (envs, dims.N), "global_state": (envs, dims.G), "observation": (count, dims.O),
              "neighbours": (count, dims.K, dims.F)}
    fields = (Field("active", "bool"), OBSERVATION, NEIGHBOURS, GLOBAL_STATE)
    arrays = {f.name: check_array(f, array(getattr(request, f.name), f.name), shapes[f.name], "request", dims)
              for f in fields}
    if request.HasField("policy"):
        who = check_array(Field("policy", "uint8"), array(request.policy, "policy"), (count,), "request", dims)
        if who.size and int(who.max()) >= policies:
            raise WireError("schema", f"request.policy: policy {int(who.max())} named, this replica serves "
                                      f"{policies} (the learning one and inference.partners)")
        arrays["policy"] = who
    else:
        arrays["policy"] = np.zeros(count, np.uint8)
    return Request(arrays, request.header.instance)


def batch_rows(requests: list[dict[str, np.ndarray]], device) -> tuple[Rows, list[np.ndarray], np.ndarray]:
    """One forward pass's rows from whole requests: request i's active vehicles, pointing at environment rows
    of their own, so no environment is split or merged with another; returns the rows, each request's
    active mask [E, N] (where its outputs go) and which policy acts for each row."""
    obs = np.concatenate([r["observation"] for r in requests])
    nbr = np.concatenate([r["neighbours"] for r in requests])
    glob = np.concatenate([r["global_state"] for r in requests])
    layouts = [r["active"] for r in requests]
    offsets = np.cumsum([0] + [a.shape[0] for a in layouts[:-1]])
    env_row = np.concatenate([np.nonzero(a)[0] + offset for a, offset in zip(layouts, offsets)])
    t = lambda a: torch.as_tensor(a, device=device)
    who = np.concatenate([r["policy"] for r in requests])
    return (Rows(t(obs), t(nbr), t(env_row), torch.ones(len(obs), dtype=torch.bool, device=device), t(glob)),
            layouts, who)


def forward(policies: list[torch.nn.Module], rows: Rows, who: np.ndarray) -> dict[str, np.ndarray]:
    """The outputs for the rows of one pass, as numpy [M, ...]: the learning policy's (policies[0]) where `who`
    is 0; elsewhere the deterministic action (as evaluated) of the partner it names, each policy on its own rows
    (a CTCE pool over its own group's vehicles), the learner's other outputs zero there: those vehicles are
    nobody's training data."""
    learning = policies[0]
    if not who.any():
        return {k: v.float().cpu().numpy() for k, v in act_rows(learning, rows).items()}
    out: dict[str, np.ndarray] = {}
    for k in np.unique(who):
        index = np.flatnonzero(who == k)
        part = act_rows(policies[k], rows.select(torch.as_tensor(index, device=rows.env_row.device)), bool(k))
        for name, v in part.items():
            if k == 0 or name == "action":
                out.setdefault(name, np.zeros((len(who), *v.shape[1:]), np.float32))[index] = v.float().cpu().numpy()
    if 0 not in who:  # no learning row in the pass: its outputs' names and shapes from an empty pass of its own
        empty = learning.act(rows.select(torch.zeros(0, dtype=torch.long, device=rows.env_row.device)))
        for name, v in empty.items():
            out.setdefault(name, np.zeros((len(who), *v.shape[1:]), np.float32))
    return out


def replies(sender, version: int, outputs: dict[str, np.ndarray], layouts: list[np.ndarray],
            max_bytes: int) -> list[bytes]:
    """One encoded ActionReply per request of a pass: each output [E, N, ...] with request i's rows of the
    pass in its active slots and zeros in the others."""
    encoded, start = [], 0
    for active in layouts:
        stop = start + int(active.sum())
        reply = messages_pb2.ActionReply(header=sender.header(), policy_version=version)
        arrays = {}
        for name, v in outputs.items():
            arrays[name] = np.zeros((*active.shape, *v.shape[1:]), v.dtype)
            arrays[name][active] = v[start:stop]
        encode_fields(reply.outputs, arrays)
        encoded.append(encode(reply, max_bytes))
        start = stop
    return encoded


def answer(ctx: ServiceContext, policies: list[torch.nn.Module], version: int, batch: list[tuple],
           device: torch.device, precision: str, clock: PhaseClock) -> int:
    """One forward pass over the (query, Request) pairs of a batch in `precision`, one reply each; returns the
    rows a partner policy answered."""
    with clock("forward"):
        rows, layouts, who = batch_rows([request.arrays for _, request in batch], device)
        with matmul_precision(precision, device):
            outputs = forward(policies, rows, who)
    with clock("reply"):
        for (query, _), payload in zip(batch, replies(ctx.sender, version, outputs, layouts, ctx.max_bytes)):
            query.reply(query.key_expr, payload)
            query.drop()
    return int(np.count_nonzero(who))
