"""Where a learner starts: its device and group, then its own newest checkpoint, or another run's networks."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.distributed as dist

from optima.algos.common import broadcast_parameters
from optima.config import OptimaConfig
from optima.rl.checkpoint import CheckpointError, latest_checkpoint, load_networks, read_published, restore
from optima.rl.nets import cpu_has_bf16_units, resolve_device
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
