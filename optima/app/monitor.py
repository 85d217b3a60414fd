"""The launcher's view of a run over Zenoh: the latest status of every service instance and a window of
episode metrics (the same messages a compose or Kubernetes deployment shows), and the run's totals read from
them through the telemetry table's view (RUN_VIEW)."""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from optima.algos import algorithm_of
from optima.algos.plugin import CURVES
from optima.config import OptimaConfig
from optima.wire.codec import WireError, decode, messages_pb2
from optima.wire.keys import SERVICES, KeySpace, instance_index
from optima.wire.session import open_session
from optima.wire.telemetry import RUN_VIEW, undeclared


@dataclass
class Monitor:
    """Latest status per service instance and a window of episode metrics, from Zenoh."""

    config: OptimaConfig
    status: dict[tuple[str, str], messages_pb2.ServiceStatus] = field(default_factory=dict)
    episodes: deque = field(default_factory=lambda: deque(maxlen=50))
    episode_count: int = 0
    rejected: int = 0
    changed: threading.Condition = field(default_factory=threading.Condition)

    def __post_init__(self) -> None:
        keys = self._keys = KeySpace(self.config.run.name)
        self.session = open_session(self.config.transport, user="launcher")
        self._subs = [self.session.declare_subscriber(keys.key("status"), self._on_status),
                      self.session.declare_subscriber(keys.key("episode"), self._on_episode)]
        self._read = {"sum": self.total, "largest": self.largest, "ranks": self.over_ranks}
        self._max = self.config.transport.max_message_bytes
        self._run = self.config.run.name

    def _receive(self, cls, sample):
        try:
            return decode(cls, sample.payload.to_bytes(), self._max, self._run)
        except WireError:
            self.rejected += 1
            return None

    def _on_status(self, sample) -> None:
        msg = self._receive(messages_pb2.ServiceStatus, sample)
        if msg is None:
            return
        # the author is the key's service: only that service's credential may write it (the header is the
        # sender's own word, so a report naming another service or instance than its key is a forgery); every
        # number must be one the telemetry table declares for that service, and the instance a process name
        # with its rank (over_ranks reads it)
        author, service, instance = self._keys.parts("status", sample.key_expr), msg.header.service, msg.header.instance
        if author is None or (author["service"], author["instance"]) != (service, instance) \
                or service not in SERVICES or instance_index(service, instance) is None \
                or not all(np.isfinite(v) for v in msg.counters.values()) or undeclared(service, msg.counters):
            self.rejected += 1  # a report the display and curves.csv cannot use is dropped and counted
            return
        with self.changed:
            self.status[msg.header.service, msg.header.instance] = msg
            self.changed.notify_all()

    def _on_episode(self, sample) -> None:
        msg = self._receive(messages_pb2.EpisodeMetrics, sample)
        if msg is None:
            return
        needed = ("success_rate", "crash_vehicle")
        if not all(k in msg.metrics and np.isfinite(msg.metrics[k]) for k in needed) \
                or not np.isfinite(msg.episode_return):
            self.rejected += 1  # a message without the metrics the display needs is dropped, not a crash
            return
        with self.changed:
            self.episodes.append({**dict(msg.metrics), "episode_return": msg.episode_return,
                                  "policy_version": msg.policy_version})
            self.episode_count += 1
            self.changed.notify_all()

    def of(self, service: str) -> list[messages_pb2.ServiceStatus]:
        with self.changed:
            return [s for s in self.status.values() if s.header.service == service]

    def total(self, service: str, counter: str) -> float:
        """Sum of a counter over the instances of a service (restarted instances keep their last report)."""
        return float(sum(s.counters.get(counter, 0.0) for s in self.of(service)))

    def over_ranks(self, service: str, counter: str) -> float:
        """Sum of a counter over the service's ranks, each read from its newest process (a process's first
        report comes after its predecessor's; _on_status admits only instance names with a rank)."""
        newest = {instance_index(service, s.header.instance): s for s in self.of(service)}
        return float(sum(s.counters.get(counter, 0.0) for s in newest.values()))

    def largest(self, service: str, counter: str) -> float:
        """The largest value of a counter over the instances of a service (0 when none reports it)."""
        return float(max((s.counters.get(counter, 0.0) for s in self.of(service)), default=0.0))

    def wait_for(self, predicate, timeout: float) -> bool:
        """Block until predicate(self) holds (re-checked on every message), or timeout."""
        deadline = time.monotonic() + timeout
        with self.changed:
            while not predicate(self):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self.changed.wait(timeout=min(remaining, 0.5))
        return True

    def summary(self) -> dict[str, float]:
        learners = self.of("learner")
        window = list(self.episodes)
        return {
            **{t.key: self._read[t.over](t.service, t.name) for t in RUN_VIEW},
            "version": max((s.policy_version for s in learners), default=0),
            "success_rate": float(np.mean([e["success_rate"] for e in window])) if window else float("nan"),
            "crash_vehicle": float(np.mean([e["crash_vehicle"] for e in window])) if window else float("nan"),
            "episode_return": float(np.mean([e["episode_return"] for e in window])) if window else float("nan"),
            "episodes": float(self.episode_count),
            "monitor_rejected": float(self.rejected),
            **self._losses(learners),
        }

    def _losses(self, learners) -> dict[str, float]:
        """The newest learner's loss parts under the launcher's algorithm-neutral curve names, as the algorithm
        maps them (NaN where it has none)."""
        newest = max(learners, key=lambda s: s.counters.get("updates", 0.0), default=None)
        c = newest.counters if newest is not None else {}
        mapped = algorithm_of(self.config).curves
        return {curve: c.get(f"loss_{mapped[curve]}", float("nan")) if curve in mapped else float("nan")
                for curve in CURVES}

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.session.close()
