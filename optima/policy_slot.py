"""The learner's newest weights, kept by each service that evaluates the policy: the inference replicas (to act)
and the PPO buffer (its critic values the queued segments). Weights are checked (digest, names, shapes,
finiteness) on the subscriber's thread and swapped in by the service's own loop between its passes."""

from __future__ import annotations

import copy
import threading

import torch

from optima.config import OptimaConfig
from optima.runtime import Backoff, ServiceContext
from optima.weights import check_digest, load_weights
from optima.wire.codec import VersionGate, WireError, messages_pb2
from optima.wire.keys import every_reply


class PolicySlot:
    """The policy in use plus the newest checked weights waiting to be swapped in."""

    def __init__(self, policy: torch.nn.Module, max_version_jump: int):
        self.policy, self.version = policy, -1
        self.gate = VersionGate(max_version_jump, "weights")
        self._pending: tuple[int, dict] | None = None
        self._lock = threading.Lock()
        self.ready = threading.Event()
        self._scratch = copy.deepcopy(policy)

    def offer(self, version: int, blob: bytes) -> bool:
        """Check the weights now (raises WireError); they replace the policy's at the next swap. False for
        weights no newer than those held (a duplicate, or older than the stream): checked, counted, not used."""
        with self._lock:
            self.gate.check(version)
            if not self.gate.takes(version):  # newer, or the learner's stream after one forged far ahead
                self.gate.accept(version)  # not served, but part of the stream a re-synchronization follows
                return False
            load_weights(self._scratch, blob)  # raises before the gate counts a version it cannot serve
            self.gate.accept(version)
            self._pending = (version, {k: v.clone() for k, v in self._scratch.state_dict().items()})
            return True

    def swap(self) -> bool:
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is None:
            return False
        self.policy.load_state_dict(pending[1])
        self.version = pending[0]
        self.ready.set()
        return True


def weights_receiver(config: OptimaConfig, ctx: ServiceContext, slot: PolicySlot, counters: dict):
    """The callback that checks a WeightsBlob and offers it to the slot (a bad one is counted, never raised)."""
    def on_weights(sample) -> None:
        blob = ctx.receive(messages_pb2.WeightsBlob, sample)
        if blob is None:
            return
        try:
            if blob.algo != config.algo.name:
                raise WireError("wrong_algo", f"weights of {blob.algo!r}, this run serves {config.algo.name!r}")
            if not slot.offer(blob.version, check_digest(blob)):
                counters["weights_not_newer"] += 1
        except WireError as exc:
            ctx.rejections.record("WeightsBlob", exc)

    return on_weights


def ask_latest(config: OptimaConfig, ctx: ServiceContext, on_weights) -> None:
    """One query for the learner's latest weights, each reply handed to `on_weights` (none: no learner yet)."""
    for reply in ctx.session.get(ctx.keys.key("weights_latest"), timeout=config.transport.query_timeout_s,
                                 consolidation=every_reply()):
        if reply.ok is not None:
            on_weights(reply.ok)


def first_weights(config: OptimaConfig, ctx: ServiceContext, slot: PolicySlot, on_weights) -> None:
    """Ask the learner for its latest weights until some are in use (or the service stops)."""
    ctx.health.not_ready("the learner's first weights")
    retry = Backoff(ctx.stop, most=2.0)
    while not ctx.stop.is_set() and not slot.ready.is_set():
        ctx.health.beat()
        ask_latest(config, ctx, on_weights)
        if not slot.swap():
            retry.wait()  # no learner yet (or no router): ask again, never in a busy loop
