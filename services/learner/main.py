"""Learner: the configured algorithm's updates on batches from the buffer; rank 0 saves each new version, then
publishes it (services/learner/outputs.py: a learner killed at any moment has lost no published update).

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
from dataclasses import astuple
from pathlib import Path

import torch
import torch.distributed as dist

from optima.algos import batch_schema, make_learner
from optima.algos.common import batch_from_arrays
from optima.algos.schema import Dims, Measured, parse_batch
from optima.budget import parse_budget, schedule_fraction
from optima.config import OptimaConfig
from optima.runtime import Backoff, PhaseClock, ServiceContext
from .outputs import RankZero
from .start import Start, compile_update, join, say_start, starting_point
from optima.wire.codec import WireError, decode, messages_pb2
from optima.wire.keys import every_reply

log = logging.getLogger("optima.learner")


def run_dir(config: OptimaConfig) -> Path:
    return Path(config.run.runs_dir) / config.run.name


def fetch_batch(ctx: ServiceContext, rank: int, schema, dims: Dims) -> tuple[dict, dict, float, Measured] | None:
    """Ask the buffer for this rank's share; waits (bounded by the query timeout) until it is ready. Returns
    (agent rows, env rows, mean version gap, the buffer's episode measures, each checked)."""
    for reply in ctx.session.get(ctx.keys.batch(rank), timeout=ctx.config.transport.query_timeout_s,
                                 consolidation=every_reply()):
        if reply.ok is None:
            return None
        try:
            msg = decode(messages_pb2.TrainingBatch, reply.ok.payload.to_bytes(), ctx.max_bytes, ctx.keys.run)
            agent, env = parse_batch(msg, schema, dims, ctx.config.algo.name)
            return agent, env, msg.mean_version_gap, Measured.of_batch(msg).checked(dims, ctx.config.scenario.horizon)
        except WireError as exc:
            ctx.rejections.record("TrainingBatch", exc)
    return None


def shared_means(measured: Measured, world: int) -> Measured:
    """Each measure's mean over the ranks that have one (NaN where none has), in one all-reduce, so every
    rank's multipliers take the same step."""
    if world == 1:
        return measured
    values = astuple(measured)
    t = torch.tensor([[0.0, 0.0] if math.isnan(v) else [v, 1.0] for v in values], dtype=torch.float64)
    dist.all_reduce(t)
    return Measured(*(float(total / count) if count > 0 else math.nan for total, count in t.tolist()))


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


def agree(flag: bool, op=dist.ReduceOp.MAX) -> bool:
    if not (dist.is_available() and dist.is_initialized()):
        return flag
    t = torch.tensor([1.0 if flag else 0.0])
    dist.all_reduce(t, op=op)
    return bool(t.item())


class Progress:
    """This rank's counters (its telemetry), under the lock that keeps a status to one update's numbers."""

    def __init__(self, start: Start, publishes: bool, world: int):
        self.version, self.publishes, self.world = start.version, publishes, world  # rank 0's policy_version: the
        # latest published; the budget's clock and count go on from the checkpoint's
        self.started = time.monotonic() - start.seconds
        self.counters = {"updates": float(start.updates), "samples": start.samples / world,
                         "policy_version": float(start.version),
                         "mean_version_gap": 0.0, "version_gap_sum": 0.0, "updates_lost": float(start.lost),
                         "batch_wait_s": 0.0, "update_s": 0.0}
        self.clock = PhaseClock(self.counters, "update", "publish")  # the loop's thread; batches decode on another
        self.lock = threading.Lock()

    def updated(self, learner, samples: int, gap: float, waited: float, updating: float, stats: dict) -> None:
        # ranks must stay identical; a cheap fingerprint lets monitors and tests check it
        checksum = float(sum(p.detach().double().abs().sum() for m in learner.modules.values() for p in m.parameters()))
        with self.lock:
            c = self.counters
            self.version += 1
            c["batch_wait_s"] += waited
            c["update_s"] += updating
            c["updates"] += 1
            c["samples"] += samples
            if not self.publishes:
                c["policy_version"] = float(self.version)
            c["mean_version_gap"] = float(gap)
            c["version_gap_sum"] += float(gap) * samples  # a window's mean: per sample
            c.update({f"loss_{k}": float(v) for k, v in stats.items()})
            c["weights_checksum"] = checksum

    def snapshot(self) -> tuple[dict[str, float], int]:
        with self.lock:
            return dict(self.counters), self.version

    def spent(self) -> dict[str, float]:
        """How far the run is, as a checkpoint keeps it: updates, the agent-steps all ranks trained on, and the
        seconds on the budget's clock."""
        with self.lock:
            return {"updates": int(self.counters["updates"]), "samples": self.counters["samples"] * self.world,
                    "seconds": round(time.monotonic() - self.started, 3)}

    def schedule_fraction(self, budget, horizon) -> float:
        with self.lock:
            return schedule_fraction(budget, horizon, time.monotonic() - self.started,
                                     self.counters["samples"] * self.world)

    def published(self, version: int) -> None:
        with self.lock:
            self.counters["policy_version"] = float(version)

    def status(self) -> tuple[dict[str, float], int]:
        with self.lock:
            return dict(self.counters), int(self.counters["policy_version"])


def train(config: OptimaConfig, ctx: ServiceContext, learner, device, progress: Progress,
          outputs: RankZero | None, lost: int) -> None:
    """Update on every batch until all ranks agree to stop: take the batch fetched while the last update ran
    and ask for the next, agree every rank has one, update, count, and (rank 0) publish and record."""
    world = config.learner.instances
    schema, dims = batch_schema(config), Dims.of(config.scenario)
    budget = parse_budget(config.run.budget)
    horizon = config.run.horizon()
    retry = Backoff(ctx.stop)
    # the next batch is asked for as soon as one is taken: the buffer assembles and sends it, and a thread here
    # decodes it, while this one trains (one batch ahead, so one more version of gap)
    pending = in_background(fetch_batch, ctx, ctx.index, schema, dims)
    ctx.health.ready()  # ranks joined and (rank 0) the first weights published
    while not agree(ctx.stop.is_set()):
        ctx.health.beat()
        waited = time.monotonic()
        fetched = pending.result()
        pending = in_background(fetch_batch, ctx, ctx.index, schema, dims)
        waited = time.monotonic() - waited
        if not agree(fetched is not None, dist.ReduceOp.MIN):
            retry.wait()  # a get with no route returns at once: never a busy loop while the buffer is away
            continue
        retry.reset()
        agent, env, gap, measured = fetched
        # the schedules follow the budget (wall-clock, or the samples all ranks consumed) or run.schedule
        fraction = torch.tensor([progress.schedule_fraction(budget, horizon)])
        if world > 1:
            dist.broadcast(fraction, src=0)  # rank 0's clock, so the ranks stay identical
        updating = time.monotonic()
        measured = shared_means(measured, world)
        with progress.clock("update"):
            stats = learner.update(batch_from_arrays(agent, env, device), float(fraction), measured)
        progress.updated(learner, len(agent["env_row"]), gap, waited, time.monotonic() - updating, stats)
        if outputs is not None:
            with progress.clock("publish"):
                counters, version = progress.snapshot()
                outputs.publish(version, lost, progress.spent())
                outputs.plot(counters, int(counters["samples"]) * world)


def main(config: OptimaConfig, ctx: ServiceContext) -> None:
    device = join(config, ctx)
    torch.manual_seed(config.run.seed)
    out_dir = run_dir(config)
    learner = make_learner(config, device, seed=config.run.seed + ctx.index)
    start = starting_point(config, ctx, learner, out_dir / "checkpoints", device)
    progress = Progress(start, publishes=ctx.index == 0, world=config.learner.instances)
    outputs = RankZero(config, ctx, learner, out_dir, start.updates, progress.published) if ctx.index == 0 else None
    ctx.every(config.transport.status_interval_s, lambda: ctx.publish_status("serving", *progress.status()))
    if outputs is not None:
        if start.renumbered:  # a checkpoint under the new version: a second fault counts from here
            outputs.checkpoint(start.version, progress.spent())
        outputs.publish(start.version, start.lost, progress.spent())
    compile_update(config, ctx, learner, device)  # after the first weights left: the actors start meanwhile
    say_start(config, ctx, learner, device, start.version)
    train(config, ctx, learner, device, progress, outputs, start.lost)
    counters, version = progress.snapshot()
    if outputs is not None:
        log.info("final checkpoint %s", outputs.close(version, progress.spent()))
    ctx.publish_status("stopping", counters, policy_version=version)
    if config.learner.instances > 1:
        dist.destroy_process_group()
