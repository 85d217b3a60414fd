"""Learner: the configured algorithm's updates on batches from the buffer; rank 0 publishes each new version.

Several learners (`learner.instances`) form a torch.distributed group (gloo on CPU, nccl on GPU); each asks
the buffer for its own share and gradients are summed across ranks (optima/algos/common.py). Every rank
agrees on stopping before each update, so a SIGTERM to any of them ends the group cleanly. The learner reads
nothing but batches and announcements of its own: the buffer's statistics are the buffer's.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from concurrent.futures import Future
from pathlib import Path

import torch
import torch.distributed as dist

from optima.algos import batch_schema, make_learner, spec_for
from optima.algos.common import batch_from_arrays, broadcast_parameters
from optima.algos.schema import Dims, parse_batch
from optima.budget import parse_budget
from optima.config import OptimaConfig, dump_config
from optima.rl.checkpoint import (CheckpointError, latest_checkpoint, load_networks, read_published,
                                  record_published, restore, save_checkpoint)
from optima.rl.nets import cpu_has_bf16_units, resolve_device
from optima.runtime import Backoff, PhaseClock, ServiceContext
from optima.weights import weights_messages
from optima.wire.codec import WireError, decode, encode, messages_pb2
from optima.wire.keys import every_reply, publisher

log = logging.getLogger("optima.learner")


def run_dir(config: OptimaConfig) -> Path:
    return Path(config.run.runs_dir) / config.run.name


def fetch_batch(ctx: ServiceContext, rank: int, schema, dims: Dims) -> tuple[dict, dict, float, float] | None:
    """Ask the buffer for this rank's share; waits (bounded by the query timeout) until it is ready. Returns
    (agent rows, env rows, mean version gap, episode cost)."""
    for reply in ctx.session.get(ctx.keys.batch(rank), timeout=ctx.config.transport.query_timeout_s,
                                 consolidation=every_reply()):
        if reply.ok is None:
            return None
        try:
            msg = decode(messages_pb2.TrainingBatch, reply.ok.payload.to_bytes(), ctx.max_bytes, ctx.keys.run)
            agent, env = parse_batch(msg, schema, dims, ctx.config.algo.name)
            return agent, env, msg.mean_version_gap, checked_episode_cost(msg.episode_cost, ctx.config, dims)
        except WireError as exc:
            ctx.rejections.record("TrainingBatch", exc)
    return None


def checked_episode_cost(cost: float, config: OptimaConfig, dims: Dims) -> float:
    """The batch's episode cost, NaN (none measured yet) or within what a scene-episode can cost."""
    largest = dims.N * config.scenario.horizon * dims.cost_bound
    if not (math.isnan(cost) or 0.0 <= cost <= largest):
        raise WireError("out_of_range", f"batch.episode_cost {cost:.3g} is outside [0, {largest:.3g}]")
    return cost


def shared_episode_cost(cost: float, world: int) -> float:
    """The mean of the ranks' episode costs (NaN where none has one), so every rank's multiplier takes the
    same step."""
    if world == 1:
        return cost
    t = torch.tensor([0.0 if math.isnan(cost) else cost, 0.0 if math.isnan(cost) else 1.0], dtype=torch.float64)
    dist.all_reduce(t)
    return float(t[0] / t[1]) if t[1] > 0 else math.nan


def in_background(function, *args) -> Future:
    """`function(*args)` on a daemon thread of its own: a fetch still waiting when the learner stops does not
    hold the process up (a pool's worker would be joined at exit)."""
    future: Future = Future()

    def run() -> None:
        try:
            future.set_result(function(*args))
        except BaseException as exc:  # handed to whoever takes the result
            future.set_exception(exc)

    threading.Thread(target=run, daemon=True, name="fetch").start()
    return future


def resume(learner, checkpoints: Path, device) -> dict[str, int]:
    """Where to continue: the newest checkpoint's state (loaded into `learner`), numbered past every version
    published before; the updates published after that checkpoint are lost, and counted."""
    published = read_published(checkpoints)
    try:
        found = latest_checkpoint(checkpoints)
        meta = restore(found, learner.modules, learner.optimizers, device) if found is not None else {"version": 0}
    except CheckpointError as exc:
        raise SystemExit(f"error: learner cannot resume: {exc}") from None
    version = int(meta["version"])
    updates = int(meta.get("updates", version))
    lost, renumbered = published["updates_lost"], published["version"] > version
    if renumbered:
        lost += published["version"] - version
        log.warning("resumed from %s (version %d): %d updates published after it were lost; continuing at "
                    "version %d", found, version, published["version"] - version, published["version"] + 1)
        version = published["version"] + 1
    elif found is not None:
        log.info("resumed from %s at version %d", found, version)
    return {"version": version, "updates": updates, "lost": lost, "renumbered": int(renumbered),
            "found": int(found is not None)}


def start_from(learner, source: str, device) -> None:
    """A run without checkpoints of its own starts from another run's networks (learner.init_from): the modules
    with parameters; its optimizers, version, counters and parameter-free state (PPO's constraint multiplier,
    which follows this run's settings) start afresh."""
    networks = {name: m for name, m in learner.modules.items() if any(True for _ in m.parameters())}
    try:
        meta = load_networks(Path(source), networks, device)
    except CheckpointError as exc:
        raise SystemExit(f"error: learner.init_from: {exc}") from None
    log.info("networks from %s (its version %d); optimizers and versions start afresh", source, meta["version"])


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
        ctx.health.not_ready(f"the other learner ranks at {cfg.dist_host}:{cfg.dist_port}")
        dist.init_process_group(backend, init_method=f"tcp://{cfg.dist_host}:{cfg.dist_port}", rank=rank,
                                world_size=world)
    torch.manual_seed(config.run.seed)
    out_dir = run_dir(config)
    checkpoints = out_dir / "checkpoints"
    learner = make_learner(config, device, seed=config.run.seed + rank)
    schema, dims = batch_schema(config), Dims.of(config.scenario)
    start = resume(learner, checkpoints, device) if ctx.resume else {}
    if rank == 0 and config.learner.init_from and not start.get("found"):
        start_from(learner, config.learner.init_from, device)
    broadcast_parameters(learner.modules.values())
    shared = torch.tensor([start.get(k, 0) for k in ("version", "updates", "lost", "renumbered")])
    if world > 1:
        dist.broadcast(shared, src=0)  # rank 0 holds the run's folder; the ranks agree on its numbering
    version, updates, lost, renumbered = (int(v) for v in shared)
    latest = {"blob": b""}
    publishers = {}
    writer = None
    if rank == 0:
        from torch.utils.tensorboard import SummaryWriter

        publishers["blob"] = publisher(ctx.session, ctx.keys, "weights")
        publishers["announce"] = publisher(ctx.session, ctx.keys, "announce")
        publishers["latest"] = ctx.session.declare_queryable(
            ctx.keys.key("weights_latest"), lambda q: (q.reply(q.key_expr, latest["blob"]) if latest["blob"]
                                                       else q.reply_err(b"no weights yet"), q.drop()))
        out_dir.mkdir(parents=True, exist_ok=True)
        if not (out_dir / "config.yaml").exists():  # the launcher wrote it; under compose or Kubernetes nobody did
            (out_dir / "config.yaml").write_text(dump_config(config))
        writer = SummaryWriter(str(out_dir / "tensorboard"))

    def publish_weights() -> None:
        record_published(checkpoints, version, lost)  # before the weights leave: a restart never reuses it
        blob, announcement = weights_messages(learner.policy, version, ctx.sender, config.algo.name)
        latest["blob"] = encode(blob, ctx.max_bytes)
        publishers["blob"].put(latest["blob"])
        publishers["announce"].put(encode(announcement, ctx.max_bytes))

    counters = {"updates": float(updates), "samples": 0.0, "policy_version": float(version),
                "mean_version_gap": 0.0, "version_gap_sum": 0.0, "updates_lost": float(lost),
                "batch_wait_s": 0.0, "update_s": 0.0}
    clock = PhaseClock(counters, "update", "publish")  # this thread's; batches are decoded on another
    saved = {"updates": updates, "at": time.monotonic()}

    def checkpoint():
        saved.update(updates=int(counters["updates"]), at=time.monotonic())
        return save_checkpoint(checkpoints, learner.modules, learner.optimizers, version,
                               {"algo": config.algo.name, "policy": config.algo.policy, "updates": saved["updates"],
                                "spec": {**spec_for(config).__dict__}, "config": dump_config(config)})

    def checkpoint_due() -> bool:
        return (counters["updates"] - saved["updates"] >= cfg.checkpoint_every
                or time.monotonic() - saved["at"] >= cfg.checkpoint_every_s)

    lock = threading.Lock()  # a status is one update's counters, never half of the next one's

    def publish_status() -> None:
        with lock:
            snapshot, published_version = dict(counters), version
        ctx.publish_status("serving", snapshot, policy_version=published_version)

    ctx.every(config.transport.status_interval_s, publish_status)
    if rank == 0:
        if renumbered:
            checkpoint()  # the resumed weights under their new version, so a second fault counts from here
        publish_weights()
    budget, started = parse_budget(config.run.budget), time.monotonic()
    precision = getattr(learner, "precision", "fp32")
    log.info("%s-%s rank %d/%d on %s (%s matrix products), version %d", config.algo.name, config.algo.policy, rank,
             world, device, precision, version)
    if precision == "bf16" and device.type == "cpu" and not cpu_has_bf16_units():
        log.warning("learner.precision bf16 on a CPU without bf16 matrix units (AMX or AVX-512 bf16): torch "
                    "emulates the products, many times slower than fp32; auto picks fp32 here")
    retry = Backoff(ctx.stop)
    # the next batch is asked for as soon as one is taken: the buffer assembles and sends it, and a thread here
    # decodes it, while this one trains (one batch ahead, so one more version of gap)
    pending = in_background(fetch_batch, ctx, rank, schema, dims)
    ctx.health.ready()  # ranks joined and (rank 0) the first weights published
    while not agree(ctx.stop.is_set()):
        ctx.health.beat()
        waited = time.monotonic()
        fetched = pending.result()
        pending = in_background(fetch_batch, ctx, rank, schema, dims)
        waited = time.monotonic() - waited
        if not agree(fetched is not None, dist.ReduceOp.MIN):
            retry.wait()  # a get with no route returns at once: never a busy loop while the buffer is away
            continue
        retry.reset()
        agent, env, gap, episode_cost = fetched
        episode_cost = shared_episode_cost(episode_cost, world)
        # the learning-rate schedule follows the budget: wall-clock, or the samples all ranks consumed
        progress = torch.tensor([budget.fraction(time.monotonic() - started, counters["samples"] * world)])
        if world > 1:
            dist.broadcast(progress, src=0)  # rank 0's clock, so the ranks stay identical
        updating = time.monotonic()
        with clock("update"):
            stats = learner.update(batch_from_arrays(agent, env, device), float(progress), episode_cost=episode_cost)
        updating = time.monotonic() - updating
        with lock:
            counters["batch_wait_s"] += waited
            counters["update_s"] += updating
            version += 1
            counters["updates"] += 1
            counters["samples"] += len(agent["env_row"])
            counters["policy_version"] = float(version)
            counters["mean_version_gap"] = float(gap)
            counters["version_gap_sum"] += float(gap) * len(agent["env_row"])  # a window's mean: per sample
            counters.update({f"loss_{k}": float(v) for k, v in stats.items()})
            # ranks must stay identical; a cheap fingerprint lets monitors and tests check it
            counters["weights_checksum"] = float(sum(p.detach().double().abs().sum()
                                                     for m in learner.modules.values() for p in m.parameters()))
        if rank == 0:
            with clock("publish"):
                publish_weights()
                consumed = int(counters["samples"]) * world  # the x-axis is samples consumed (the RL convention)
                for key, value in stats.items():
                    writer.add_scalar(f"{config.algo.name}/{key}", value, consumed)
                writer.add_scalar("buffer/mean_version_gap", gap, consumed)
                writer.add_scalar("learner/policy_version", version, consumed)
                if checkpoint_due():
                    checkpoint()
    if rank == 0:
        path = checkpoint()
        log.info("final checkpoint %s", path)
        writer.close()
        publishers["latest"].undeclare()
    ctx.publish_status("stopping", dict(counters), policy_version=version)
    if world > 1:
        dist.destroy_process_group()
