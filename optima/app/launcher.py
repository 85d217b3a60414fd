"""The embedded default deployment: every service a local process, a Zenoh router in this process.

`LocalDeployment` starts, stops and supervises service processes (a service that exits is restarted with
backoff, as compose and Kubernetes would; each is told to exit when this process dies); `Monitor` follows
their status and episode metrics over Zenoh (the same messages a compose or Kubernetes deployment would show).
"""

from __future__ import annotations

import csv
import dataclasses
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import zenoh

from optima.algos import algorithm_of
from optima.algos.plugin import CURVES
from optima.config import ConfigError, OptimaConfig, save_config
from optima.wire.codec import WireError, decode, messages_pb2
from optima.wire.keys import SERVICES, KeySpace
from optima.wire.access import generate_credentials
from optima.wire.session import open_router, open_session
from optima.wire.telemetry import RUN_VIEW, undeclared

START_ORDER = ("inference", "buffer", "learner", "actor")
STOP_ORDER = ("actor", "learner", "buffer", "inference")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]



@dataclass
class ServiceProcess:
    service: str
    index: int
    popen: subprocess.Popen
    log_path: Path

    @property
    def name(self) -> str:
        return f"{self.service}-{self.index}"

    @property
    def running(self) -> bool:
        return self.popen.poll() is None


class ServiceFailed(RuntimeError):
    """A service kept failing after its restarts; the message names it and its log."""


class LocalDeployment:
    """The four services as separate processes of this machine, talking through a local router."""

    def __init__(self, config: OptimaConfig, run_dir: Path):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.run_dir.chmod(0o700)  # checkpoints, logs and config are the owner's, as the transport's credentials are
        (self.run_dir / "logs").mkdir(exist_ok=True)
        if config.transport.credentials == "generate":  # a closed transport by default: fresh passwords per run
            folder = generate_credentials(self.run_dir / "credentials")
            config = dataclasses.replace(config, transport=dataclasses.replace(config.transport,
                                                                               credentials=str(folder.resolve())))
        self.config = config
        """the run's resolved config (with its credentials folder): what services and monitors must use"""
        self.config_path = self.run_dir / "config.yaml"
        save_config(self.config_path, config)
        try:
            self.router = open_router(config.transport, config.run.name)
        except zenoh.ZError as exc:
            raise ConfigError(f"transport.router {config.transport.router}: cannot listen there ({exc}); choose a "
                              "free port, or port 0 to let optima train pick one") from None
        self.processes: dict[tuple[str, int], ServiceProcess] = {}
        self.restarts: dict[str, int] = {}
        """restarts after a failure, by instance name ('learner-0')"""
        self.exited = threading.Event()
        """set when any service process exits (the supervisor waits on it)"""
        self._due: dict[tuple[str, int], float] = {}

    def counts(self) -> dict[str, int]:
        c = self.config
        return {"inference": c.inference.replicas, "buffer": 1, "learner": c.learner.instances,
                "actor": c.actor.instances}

    def spawn(self, service: str, index: int = 0, resume: bool = False) -> ServiceProcess:
        """Start one service process; it exits by itself when this process dies (`--parent`). Call it from
        the thread that will outlive the deployment (the kernel's parent-death signal follows that thread)."""
        log_path = self.run_dir / "logs" / f"{service}-{index}.log"
        cmd = [sys.executable, "-m", "optima.cli", "serve", service, "--config", str(self.config_path),
               "--instance", str(index), "--parent", str(os.getpid())] + (["--resume"] if resume else [])
        if self.config.metrics.port > 0:  # one host: the k-th process in start order gets metrics.port + k
            slots = [(s, i) for s in START_ORDER for i in range(self.counts()[s])]
            cmd += ["--set", f"metrics.port={self.config.metrics.port + slots.index((service, index))}"]
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
        with open(log_path, "a") as log_file:
            popen = subprocess.Popen(cmd, stdout=log_file, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True)
        proc = ServiceProcess(service, index, popen, log_path)
        self.processes[(service, index)] = proc
        threading.Thread(target=lambda: (popen.wait(), self.exited.set()), daemon=True,
                         name=f"wait-{proc.name}").start()
        return proc

    def supervise(self, say=print) -> None:
        """Restart every service that exited, after a backoff that doubles per restart of it; a learner rank
        that exits takes its group down and up with it (ranks cannot continue without each other). Raises
        ServiceFailed when an instance exits more than run.max_restarts times."""
        self.exited.clear()
        run, now = self.config.run, time.monotonic()
        for key, proc in list(self.processes.items()):
            if proc.running or key in self._due:
                continue
            count = self.restarts.get(proc.name, 0)
            if count >= run.max_restarts:
                raise ServiceFailed(f"{proc.name} exited {count + 1} times (last exit code {proc.popen.returncode}"
                                    f", run.max_restarts={run.max_restarts}); see {proc.log_path}")
            self.restarts[proc.name] = count + 1
            delay = min(30.0, run.restart_backoff_s * 2 ** count)
            group = [key]
            if proc.service == "learner" and self.config.learner.instances > 1:
                group = [k for k in self.processes if k[0] == "learner"]
                for other in group:
                    self.stop(*other, timeout=5.0)
            for member in group:
                self._due[member] = now + delay
            say(f"{proc.name} exited ({proc.popen.returncode}); restart {count + 1}/{run.max_restarts} in "
                f"{delay:.1f} s (log: {proc.log_path.relative_to(self.run_dir)})")
        for key, due in list(self._due.items()):
            if due <= now:
                del self._due[key]
                self.spawn(*key, resume=key[0] == "learner")

    def next_restart_in(self) -> float | None:
        """Seconds until the next scheduled restart, None when none is scheduled."""
        return max(0.0, min(self._due.values()) - time.monotonic()) if self._due else None

    def start_all(self, resume: bool = False) -> None:
        for service in START_ORDER:
            for index in range(self.counts()[service]):
                self.spawn(service, index, resume=resume and service == "learner")

    def stop(self, service: str, index: int, timeout: float = 60.0, kill: bool = False) -> int | None:
        proc = self.processes.get((service, index))
        if proc is None or not proc.running:
            return None if proc is None else proc.popen.returncode
        proc.popen.send_signal(signal.SIGKILL if kill else signal.SIGTERM)
        try:
            return proc.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.popen.kill()
            return proc.popen.wait()

    def stop_all(self, timeout: float = 60.0) -> None:
        """SIGTERM to every service at once (the buffer then releases a learner's pending request at once),
        then wait for each; what has not exited after `timeout` is killed."""
        self._due.clear()
        ordered = [p for service in STOP_ORDER for p in self.processes.values() if p.service == service]
        for proc in ordered:
            if proc.running:
                proc.popen.send_signal(signal.SIGTERM)
        for proc in ordered:
            self.stop(proc.service, proc.index, timeout=timeout)

    def failed(self) -> list[ServiceProcess]:
        return [p for p in self.processes.values() if not p.running and p.popen.returncode not in (0, -15)]

    def close(self) -> None:
        self.stop_all()
        self.router.close()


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
        # number must be one the telemetry table declares for that service
        author = self._keys.parts("status", sample.key_expr)
        if author is None or (author["service"], author["instance"]) != (msg.header.service, msg.header.instance) \
                or msg.header.service not in SERVICES or not all(np.isfinite(v) for v in msg.counters.values()) \
                or undeclared(msg.header.service, msg.counters):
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
            **{t.key: (self.total if t.over == "sum" else self.largest)(t.service, t.name) for t in RUN_VIEW},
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


class CurveLog:
    """curves.csv: one row per progress tick, the source of the learning-curve plot."""

    COLUMNS = ("seconds", "samples", "generated", "updates", "version", "version_gap", "discarded", "success_rate",
               "crash_vehicle", "episode_return", "episodes") + CURVES

    def __init__(self, path: Path):
        self.path = path
        with open(path, "w", newline="") as f:
            csv.writer(f).writerow(self.COLUMNS)

    def append(self, seconds: float, summary: dict[str, float]) -> None:
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([f"{seconds:.1f}"] + [summary[c] for c in self.COLUMNS[1:]])


def smooth(values: np.ndarray, weight: float = 0.9) -> np.ndarray:
    """TensorBoard-style exponential moving average, skipping NaN points."""
    out, last = np.full(len(values), np.nan), np.nan
    for i, v in enumerate(values):
        if np.isfinite(v):
            last = v if not np.isfinite(last) else weight * last + (1 - weight) * v
        out[i] = last
    return out


PANELS = (("success_rate", "success rate (last 50 episodes)"),
          ("crash_vehicle", "crash vehicle-steps per episode"),
          ("episode_return", "episode return per vehicle"),
          ("episode_cost", "episode cost (limit dashed)"), ("policy_loss", "policy loss"),
          ("critic_loss", "value / critic loss"), ("entropy", "policy entropy"),
          ("cost_multiplier", "cost multiplier (constraint)"))


def plot_curves(csv_path: Path, png_path: Path, title: str = "") -> None:
    """learning_curves.png: each panel smoothed, the raw points faint, samples consumed on the x-axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    col = lambda name: np.array([float(r.get(name) or "nan") for r in rows])
    samples = col("samples")
    fig, axes = plt.subplots(2, 4, figsize=(17, 6.5))
    for ax, (name, label) in zip(axes.ravel(), PANELS):
        values = col(name)
        if not np.isfinite(values).any():  # e.g. DDPG has no entropy
            ax.text(0.5, 0.5, "not reported", transform=ax.transAxes, ha="center", color="gray")
            values = np.zeros_like(samples)
            ax.set_yticks([])
        ax.plot(samples, values, color="tab:blue", alpha=0.25, linewidth=0.8)
        ax.plot(samples, smooth(values), color="tab:blue", linewidth=1.8)
        if name == "episode_cost" and np.isfinite(col("cost_limit")).any():
            ax.plot(samples, col("cost_limit"), color="tab:red", linestyle="--", linewidth=1.2)
        ax.set_title(label, fontsize=10)
        ax.xaxis.set_major_formatter(EngFormatter())
        ax.xaxis.set_major_locator(plt.MaxNLocator(5))
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("training samples consumed (agent-steps)", fontsize=9)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
