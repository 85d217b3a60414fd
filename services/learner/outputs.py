"""What rank 0 of the learners leaves behind: the weights it publishes (and serves to whoever joins late),
TensorBoard, checkpoints, and the resolved config where nobody wrote it."""

from __future__ import annotations

import time
from pathlib import Path

from optima.algos import spec_for
from optima.config import OptimaConfig, dump_config, save_config
from optima.rl.checkpoint import record_published, save_checkpoint
from optima.runtime import ServiceContext
from optima.weights import weights_messages
from optima.wire.codec import encode
from optima.wire.keys import publisher
from optima.wire.telemetry import board_scalars


class RankZero:
    def __init__(self, config: OptimaConfig, ctx: ServiceContext, learner, out_dir: Path, updates: int):
        from torch.utils.tensorboard import SummaryWriter  # tensorboard's import is slow; rank 0 alone needs it

        self.config, self.ctx, self.learner = config, ctx, learner
        self.checkpoints = out_dir / "checkpoints"
        self.latest = b""
        self.blobs = publisher(ctx.session, ctx.keys, "weights")
        self.announcements = publisher(ctx.session, ctx.keys, "announce")
        self.queryable = ctx.session.declare_queryable(ctx.keys.key("weights_latest"), self._serve_latest)
        out_dir.mkdir(parents=True, exist_ok=True)
        if not (out_dir / "config.yaml").exists():  # the launcher wrote it; under compose or Kubernetes nobody did
            save_config(out_dir / "config.yaml", config)
        self.board = SummaryWriter(str(out_dir / "tensorboard"))
        self.saved_updates, self.saved_at = updates, time.monotonic()  # the last checkpoint's

    def _serve_latest(self, query) -> None:
        if self.latest:
            query.reply(query.key_expr, self.latest)
        else:
            query.reply_err(b"no weights yet")
        query.drop()

    def publish(self, version: int, lost: int) -> None:
        record_published(self.checkpoints, version, lost)  # before the weights leave: a restart never reuses it
        blob, announcement = weights_messages(self.learner.policy, version, self.ctx.sender, self.config.algo.name)
        self.latest = encode(blob, self.ctx.max_bytes)
        self.blobs.put(self.latest)
        self.announcements.put(encode(announcement, self.ctx.max_bytes))

    def plot(self, counters: dict[str, float], consumed: int) -> None:
        """The learner's numbers its telemetry marks for the board, against samples consumed (the RL x-axis)."""
        for tag, value in board_scalars("learner", counters):
            self.board.add_scalar(tag, value, consumed)

    def checkpoint(self, version: int, updates: int) -> Path:
        self.saved_updates, self.saved_at = updates, time.monotonic()
        extra = {"algo": self.config.algo.name, "policy": self.config.algo.policy, "updates": updates,
                 "spec": {**spec_for(self.config).__dict__}, "config": dump_config(self.config)}
        return save_checkpoint(self.checkpoints, self.learner.modules, self.learner.optimizers, version, extra)

    def checkpoint_if_due(self, version: int, updates: int) -> None:
        cfg = self.config.learner
        if (updates - self.saved_updates >= cfg.checkpoint_every
                or time.monotonic() - self.saved_at >= cfg.checkpoint_every_s):
            self.checkpoint(version, updates)

    def close(self) -> None:
        self.board.close()
        self.queryable.undeclare()
