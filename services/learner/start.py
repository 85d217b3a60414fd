"""Where a learner starts: its device and group, then its own newest checkpoint, or another run's networks."""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.distributed as dist

from optima.algos import algorithm_of, synthetic_batch
from optima.algos.common import batch_from_arrays, broadcast_parameters
from optima.budget import parse_budget
from optima.config import OptimaConfig
from optima.rl.checkpoint import CheckpointError, latest_checkpoint, load_networks, read_published, restore
from optima.rl.nets import cpu_has_bf16_units, resolve_compile, resolve_device
from optima.runtime import ServiceContext

log = logging.getLogger("optima.learner")


@dataclass
class Start:
    """Where a learner continues from (every rank holds rank 0's): its numbering, and how much of the budget
    its checkpoint had spent, so that the schedules that follow the budget (learning rate, the constraint's
    delay and limit) go on where they were instead of starting over after a restart."""
    version: int = 0
    updates: int = 0
    lost: int = 0  # updates published and never checkpointed, over all restarts
    renumbered: bool = False  # versions were published past the checkpoint: it continues past them
    found: bool = False  # a checkpoint of this run's own was loaded
    samples: float = 0.0  # agent-steps all ranks trained on, up to the checkpoint
    seconds: float = 0.0  # on the learner's budget clock, up to the checkpoint


def join(config: OptimaConfig, ctx: ServiceContext) -> torch.device:
    """The learner's device (and CPU threads); with several ranks, their torch.distributed group."""
    cfg = config.learner
    device = resolve_device(cfg.device)
    if device.type == "cpu":
        torch.set_num_threads(cfg.threads)
    if cfg.instances > 1:
        ctx.health.not_ready(f"the other learner ranks at {cfg.dist_host}:{cfg.dist_port}")
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo",
                                init_method=f"tcp://{cfg.dist_host}:{cfg.dist_port}", rank=ctx.index,
                                world_size=cfg.instances)
    return device


def resume(learner, checkpoints: Path, device) -> Start:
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
    samples, seconds = float(meta.get("samples", 0.0)), float(meta.get("seconds", 0.0))
    lost, renumbered = published["updates_lost"], published["version"] > version
    if renumbered:
        lost += published["version"] - version
        log.warning("resumed from %s (version %d): %d updates published after it were lost; continuing at "
                    "version %d", found, version, published["version"] - version, published["version"] + 1)
        version = published["version"] + 1
    elif found is not None:
        log.info("resumed from %s at version %d", found, version)
    return Start(version, updates, lost, renumbered, found is not None, samples, seconds)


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


def starting_point(config: OptimaConfig, ctx: ServiceContext, learner, checkpoints: Path, device) -> Start:
    """Rank 0 resumes (or starts from learner.init_from); every rank then holds its parameters and numbering."""
    start = resume(learner, checkpoints, device) if ctx.resume else Start()
    if ctx.index == 0 and config.learner.init_from and not start.found:
        start_from(learner, config.learner.init_from, device)
    broadcast_parameters(learner.modules.values())
    if config.learner.instances > 1:  # rank 0 holds the run's folder; the ranks agree on its numbering
        shared = torch.tensor([start.version, start.updates, start.lost, int(start.renumbered), int(start.found),
                               start.samples, start.seconds], dtype=torch.float64)
        dist.broadcast(shared, src=0)
        v = shared.tolist()
        start = Start(*(int(x) for x in v[:3]), *(bool(x) for x in v[3:5]), *v[5:])
    return start


def say_start(config: OptimaConfig, ctx: ServiceContext, learner, device, version: int) -> None:
    precision = getattr(learner, "precision", "fp32")
    log.info("%s-%s rank %d/%d on %s (%s matrix products), version %d", config.algo.name, config.algo.policy,
             ctx.index, config.learner.instances, device, precision, version)
    if precision == "bf16" and device.type == "cpu" and not cpu_has_bf16_units():
        log.warning("learner.precision bf16 on a CPU without bf16 matrix units (AMX or AVX-512 bf16): torch "
                    "emulates the products, many times slower than fp32; auto picks fp32 here")


def compile_update(config: OptimaConfig, ctx: ServiceContext, learner, device: torch.device) -> bool:
    """learner.compile: compile the update now, on a synthetic batch of this run's shapes, beating the liveness
    probe while it runs (30-60 s on 2 cores; not ready meanwhile). Under auto a compile that fails is logged
    and the learner trains uncompiled; under on the failure stops it. Every rank compiles (the warm-up sums
    its gradients over the ranks like an update)."""
    setting = config.learner.compile
    wanted, why = resolve_compile(setting, algorithm_of(config).compiled, parse_budget(config.run.budget), device)
    if not wanted:
        log.info("update not compiled (%s)", why)
        return False
    ctx.health.not_ready("compiling the update (learner.compile)")
    rows = max(64, config.batch_agent_steps // config.learner.instances)
    batch = batch_from_arrays(*synthetic_batch(config, rows), device)
    outcome: list[BaseException | None] = []
    started = time.monotonic()
    thread = threading.Thread(target=lambda: outcome.append(_attempt(learner.compile, batch)), daemon=True)
    thread.start()
    while thread.is_alive():
        ctx.health.beat()  # a bounded start-up step, not a stalled loop
        thread.join(timeout=1.0)
    error = outcome[0] if outcome else RuntimeError("the compile thread ended without a result")
    if error is None:
        log.info("update compiled in %.0f s (%s)", time.monotonic() - started, why)
        return True
    if setting == "on":
        raise SystemExit(f"error: learner.compile on: the update did not compile: {error}")
    learner.uncompile()
    log.warning("update not compiled: torch.compile failed (%s: %s); training uncompiled",
                type(error).__name__, str(error).splitlines()[0] if str(error) else "")
    return False


def _attempt(function, *args) -> BaseException | None:
    try:
        function(*args)
    except Exception as exc:  # any compiler failure: the caller decides whether it may train uncompiled
        return exc
    return None
