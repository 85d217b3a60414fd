"""Learner: PPO-CTDE updates on batches from the buffer; rank 0 publishes each new policy version.

Several learners (`learner.instances`) form a torch.distributed group (gloo on CPU, nccl on GPU), each
asks the buffer for its own share and gradients are summed across ranks (see optima/rl/ppo.py). Every
rank agrees on stopping before each update, so a SIGTERM to any of them ends the group cleanly.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from pathlib import Path

import numpy as np
import prometheus_client as prom
import torch
import torch.distributed as dist
import zenoh

from optima.config import OptimaConfig, dump_config, parse_duration
from optima.rl.checkpoint import latest_checkpoint, load_model, load_optimizer, save_checkpoint
from optima.rl.model import ActorCritic, resolve_device
from optima.rl.ppo import batch_from_arrays, ppo_update
from optima.runtime import ServiceContext
from optima.weights import spec_for, weights_messages
from optima.wire.codec import WireError, array, decode, encode, messages_pb2

log = logging.getLogger("optima.learner")
BATCH_FIELDS = {"observation": 2, "neighbours": 3, "global_state": 2, "action": 2, "log_prob": 1, "value": 1,
                "advantage": 1, "return_": 1}


def run_dir(config: OptimaConfig) -> Path:
    return Path(config.run.runs_dir) / config.run.name


def fetch_batch(ctx: ServiceContext, rank: int) -> dict | None:
    """Ask the buffer for this rank's share; waits (bounded by the query timeout) until it is ready."""
    for reply in ctx.session.get(ctx.keys.batch(rank), timeout=ctx.config.transport.query_timeout_s):
        if reply.ok is None:
            return None
        try:
            msg = decode(messages_pb2.TrainingBatch, reply.ok.payload.to_bytes(), ctx.max_bytes, ctx.keys.run)
            out = {("returns" if k == "return_" else k): array(getattr(msg, k), k, np.float32, nd)
                   for k, nd in BATCH_FIELDS.items()}
            out["mean_version_gap"] = msg.mean_version_gap
            return out
        except WireError as exc:
            ctx.rejections.record("TrainingBatch", exc)
    return None


def agree(flag: bool, op=dist.ReduceOp.MAX) -> bool:
    if not (dist.is_available() and dist.is_initialized()):
        return flag
    t = torch.tensor([1.0 if flag else 0.0])
    dist.all_reduce(t, op=op)
    return bool(t.item())


def main(config: OptimaConfig, ctx: ServiceContext) -> None:
    cfg, rank, world = config.learner, ctx.index, config.learner.instances
    device = resolve_device(cfg.device)
    if device.type == "cpu":
        torch.set_num_threads(cfg.threads)
    if world > 1:
        backend = "nccl" if device.type == "cuda" else "gloo"
        host = os.environ.get("OPTIMA_LEARNER_HOST", "127.0.0.1")
        dist.init_process_group(backend, init_method=f"tcp://{host}:{cfg.dist_port}", rank=rank, world_size=world)
    torch.manual_seed(config.run.seed)
    out_dir = run_dir(config)
    checkpoints = out_dir / "checkpoints"
    model = ActorCritic(spec_for(config)).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr, eps=1e-5)
    version = 0
    resume_from = latest_checkpoint(checkpoints) if ctx.resume else None
    if resume_from is not None:
        loaded, meta = load_model(resume_from, device)
        model.load_state_dict(loaded.state_dict())
        load_optimizer(resume_from, optimizer, device)
        version = int(meta["version"])
        log.info("resumed from %s at version %d", resume_from, version)
    if world > 1:
        for p in model.parameters():
            dist.broadcast(p.data, src=0)
    latest = {"blob": b""}
    publishers = {}
    if rank == 0:
        publishers["blob"] = ctx.session.declare_publisher(ctx.keys.weights,
                                                           congestion_control=zenoh.CongestionControl.BLOCK)
        publishers["announce"] = ctx.session.declare_publisher(ctx.keys.weights_announce)
        publishers["latest"] = ctx.session.declare_queryable(
            ctx.keys.weights_latest, lambda q: (q.reply(q.key_expr, latest["blob"]) if latest["blob"]
                                                else q.reply_err(b"no weights yet"), q.drop()))
    writer = None
    if rank == 0:
        from torch.utils.tensorboard import SummaryWriter

        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "config.yaml").write_text(dump_config(config))
        writer = SummaryWriter(str(out_dir / "tensorboard"))

    def publish_weights() -> None:
        blob, announcement = weights_messages(model, version, ctx.sender)
        latest["blob"] = encode(blob, ctx.max_bytes)
        publishers["blob"].put(latest["blob"])
        publishers["announce"].put(encode(announcement, ctx.max_bytes))

    counters = {"updates": 0.0, "samples": 0.0, "policy_version": float(version), "mean_version_gap": 0.0}
    normalizer: dict[str, float] = {}

    def on_buffer_status(sample) -> None:
        status = ctx.receive(messages_pb2.ServiceStatus, sample)
        if status is not None:
            normalizer.update({k: v for k, v in status.counters.items() if k.startswith(("advantage_", "return_"))})

    buffer_status = ctx.session.declare_subscriber(ctx.keys.status_of("buffer"), on_buffer_status)

    def checkpoint():
        return save_checkpoint(checkpoints, model, optimizer, version,
                               {"config": dump_config(config), "normalizer": dict(normalizer)})
    updates_total = prom.Counter("optima_learner_updates", "PPO updates", registry=ctx.registry)
    version_gauge = prom.Gauge("optima_learner_policy_version", "latest policy version", registry=ctx.registry)
    lock = threading.Lock()
    ctx.every(config.transport.status_interval_s,
              lambda: ctx.publish_status("serving", dict(counters), policy_version=version))
    if rank == 0:
        publish_weights()
    generator = torch.Generator().manual_seed(config.run.seed + rank)
    budget, started = parse_duration(config.run.budget), time.monotonic()
    log.info("rank %d/%d on %s, version %d", rank, world, device, version)
    while not agree(ctx.stop.is_set()):
        arrays = fetch_batch(ctx, rank)
        if not agree(arrays is not None, dist.ReduceOp.MIN):
            continue
        if cfg.anneal_lr:
            remaining = torch.tensor([max(0.1, 1.0 - (time.monotonic() - started) / budget)])
            if world > 1:
                dist.broadcast(remaining, src=0)  # rank 0's clock, so the ranks stay identical
            for group in optimizer.param_groups:
                group["lr"] = cfg.lr * float(remaining)
        stats = ppo_update(model, optimizer, batch_from_arrays(arrays, device), cfg, generator)
        stats["lr"] = optimizer.param_groups[0]["lr"]
        with lock:
            version += 1
            counters["updates"] += 1
            counters["samples"] += len(arrays["log_prob"])
            counters["policy_version"] = float(version)
            counters["mean_version_gap"] = float(arrays["mean_version_gap"])
            # ranks must stay identical; a cheap fingerprint lets monitors and tests check it
            counters["weights_checksum"] = float(sum(p.detach().double().abs().sum() for p in model.parameters()))
        updates_total.inc()
        version_gauge.set(version)
        if rank == 0:
            publish_weights()
            for key, value in stats.items():
                writer.add_scalar(f"ppo/{key}", value, version)
            writer.add_scalar("buffer/mean_version_gap", arrays["mean_version_gap"], version)
            if version % cfg.checkpoint_every == 0:
                checkpoint()
    buffer_status.undeclare()
    if rank == 0:
        path = checkpoint()
        log.info("final checkpoint %s", path)
        writer.close()
        publishers["latest"].undeclare()
    ctx.publish_status("stopping", dict(counters), policy_version=version)
    if world > 1:
        dist.destroy_process_group()
