"""What rank 0 of the learners leaves behind: the weights it publishes (and serves to whoever joins late),
TensorBoard, checkpoints, and the resolved config where nobody wrote it."""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from optima.algos import spec_for
from optima.config import OptimaConfig, dump_config, save_config
from optima.rl.checkpoint import State, capture, record_published, write_checkpoint
from optima.runtime import ServiceContext
from optima.weights import weights_messages
from optima.wire.codec import encode
from optima.wire.keys import publisher
from optima.wire.telemetry import board_scalars

log = logging.getLogger("optima.learner")


SAVE_SHARE = 0.1  # of one core, at most, for the saves before publishing (newer versions replace a waiting one)


@dataclass
class Pending:
    """A version waiting for the writer: its state, then its weights to publish once that state is on disk."""
    state: State
    version: int
    spent: dict[str, float]  # updates, samples, seconds (Progress.spent)
    lost: int
    history: bool  # written as update-N (the run's history) rather than resume-N
    blob: bytes
    announcement: bytes


class RankZero:
    def __init__(self, config: OptimaConfig, ctx: ServiceContext, learner, out_dir: Path, updates: int,
                 on_published=lambda version: None):
        from torch.utils.tensorboard import SummaryWriter  # tensorboard's import is slow; rank 0 alone needs it

        self.config, self.ctx, self.learner, self.on_published = config, ctx, learner, on_published
        self.checkpoints = out_dir / "checkpoints"
        self.latest = b""
        self.blobs = publisher(ctx.session, ctx.keys, "weights")
        self.announcements = publisher(ctx.session, ctx.keys, "announce")
        self.queryable = ctx.session.declare_queryable(ctx.keys.key("weights_latest"), self._serve_latest)
        out_dir.mkdir(parents=True, exist_ok=True)
        if not (out_dir / "config.yaml").exists():  # the launcher wrote it; under compose or Kubernetes nobody did
            save_config(out_dir / "config.yaml", config)
        self.board = SummaryWriter(str(out_dir / "tensorboard"))
        self._meta = {"algo": config.algo.name, "policy": config.algo.policy,  # what every checkpoint's meta.json
                      "spec": {**spec_for(config).__dict__}, "config": dump_config(config)}  # repeats
        self.saved_updates, self.saved_at = updates, time.monotonic()  # the last history checkpoint's
        self._pending: Pending | None = None
        self._wake, self._closing = threading.Condition(), threading.Event()
        self._writer = threading.Thread(target=self._write_loop, daemon=True, name="checkpoints")
        self._writer.start()

    def _serve_latest(self, query) -> None:
        if self.latest:
            query.reply(query.key_expr, self.latest)
        else:
            query.reply_err(b"no weights yet")
        query.drop()

    def publish(self, version: int, lost: int, spent: dict[str, float]) -> None:
        """Save `version`, then publish it: its state is on disk before its weights leave, so a learner killed at
        any moment has lost no published update. Both run on the writer thread; a newer version replaces one
        still waiting there (and inherits its place in the history)."""
        cfg = self.config.learner
        history = (spent["updates"] - self.saved_updates >= cfg.checkpoint_every
                   or time.monotonic() - self.saved_at >= cfg.checkpoint_every_s)
        if history:
            self.saved_updates, self.saved_at = spent["updates"], time.monotonic()
        blob, announcement = weights_messages(self.learner.policy, version, self.ctx.sender, self.config.algo.name)
        item = Pending(capture(self.learner.modules, self.learner.optimizers), version, spent, lost, history,
                       encode(blob, self.ctx.max_bytes), encode(announcement, self.ctx.max_bytes))
        with self._wake:
            if self._pending is not None:
                item.history |= self._pending.history
            self._pending = item
            self._wake.notify()

    def _write_loop(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._closing.is_set():
                    self._wake.wait()
                if self._closing.is_set():
                    return
                item, self._pending = self._pending, None
            started = time.thread_time()  # CPU, not wall-clock: on a busy machine a save waits, it does not cost
            try:
                self._save_and_publish(item)
            except Exception as exc:  # a learner that cannot save must not go on publishing nothing
                log.exception("checkpoint writer")
                self.ctx.failure = f"cannot write the checkpoint of version {item.version}: {exc}"
                self.ctx.stop.set()
                return
            self._closing.wait((time.thread_time() - started) * (1 / SAVE_SHARE - 1))

    def _save_and_publish(self, item: Pending) -> None:
        write_checkpoint(self.checkpoints, item.state, item.version, {**self._meta, **item.spent},
                         "update" if item.history else "resume")
        record_published(self.checkpoints, item.version, item.lost)  # a restart never reuses the number
        self.latest = item.blob
        self.blobs.put(item.blob)
        self.announcements.put(item.announcement)
        self.on_published(item.version)

    def plot(self, counters: dict[str, float], consumed: int) -> None:
        """The learner's numbers its telemetry marks for the board, against samples consumed (the RL x-axis)."""
        for tag, value in board_scalars("learner", counters):
            self.board.add_scalar(tag, value, consumed)

    def checkpoint(self, version: int, spent: dict[str, float]) -> Path:
        """A history checkpoint now, on the caller's thread (at the start; the writer has nothing yet)."""
        self.saved_updates, self.saved_at = spent["updates"], time.monotonic()
        return write_checkpoint(self.checkpoints, capture(self.learner.modules, self.learner.optimizers), version,
                                {**self._meta, **spent})

    def close(self, version: int, spent: dict[str, float]) -> Path:
        """Stop the writer (a version still waiting is dropped: it was never published), then the final
        checkpoint."""
        with self._wake:
            self._closing.set()
            self._pending = None
            self._wake.notify()
        self._writer.join()
        final = self.checkpoint(version, spent)
        self.board.close()
        self.queryable.undeclare()
        return final
