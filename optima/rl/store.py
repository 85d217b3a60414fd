"""The central buffer's data structure, free of transport: segments in, fresh training batches out.

Unit of storage: the agent-sequence (one vehicle slot over one segment). Every sequence received is, at
any time, exactly one of queued, served or discarded; the counters add up.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from optima.config import OptimaConfig
from optima.rl.gae import gae
from optima.rl.normalize import RewardScaler, RunningMeanStd
from optima.rl.staleness import version_gap

GAP_BUCKETS = (0, 1, 2, 4, 8, 16, 32, 64)


@dataclass
class Segment:
    """Decoded arrays of one TrajectorySegment, [H, N, ...]."""

    source: tuple  # (actor instance, env index): one ordered stream
    observation: np.ndarray
    neighbours: np.ndarray
    global_state: np.ndarray  # [H, G]
    action: np.ndarray
    log_prob: np.ndarray
    value: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    mask: np.ndarray
    version: np.ndarray  # [H]
    bootstrap_value: np.ndarray  # [N]


@dataclass
class Sequence:
    arrays: dict[str, np.ndarray]  # flattened active agent-steps
    versions: np.ndarray  # per active step
    steps: int


@dataclass
class BufferStore:
    config: OptimaConfig
    queue: deque = field(default_factory=deque)
    learner_version: int = 0
    counters: dict = field(default_factory=lambda: {k: 0.0 for k in (
        "segments_received", "sequences_received", "sequences_served", "sequences_discarded", "sequences_queued",
        "agent_steps_received", "agent_steps_served", "agent_steps_discarded", "batches_served")})
    gap_histogram: dict = field(default_factory=lambda: {b: 0 for b in GAP_BUCKETS})

    def __post_init__(self) -> None:
        self.advantage_stats = RunningMeanStd()
        self.reward_scaler = RewardScaler(self.config.learner.gamma)

    @property
    def share(self) -> int:
        """Agent-sequences per learner request: each learner gets a distinct share of the batch."""
        return max(1, self.config.buffer.batch_sequences // self.config.learner.instances)

    @property
    def capacity(self) -> int:
        return int(self.config.buffer.capacity_batches * self.config.buffer.batch_sequences)

    @property
    def accepting(self) -> bool:
        return len(self.queue) < self.capacity

    def add(self, seg: Segment) -> None:
        cfg, lcfg = self.config.buffer, self.config.learner
        reward = seg.reward
        if cfg.normalization in ("reward", "reward_and_advantage"):
            reward = self.reward_scaler.scale(seg.source, reward, seg.done, seg.mask)
        advantage, returns = gae(reward, seg.value, seg.done, seg.mask, seg.bootstrap_value, lcfg.gamma,
                                 lcfg.gae_lambda)
        if cfg.normalization in ("advantage", "reward_and_advantage"):
            self.advantage_stats.update(advantage[seg.mask])
            advantage = ((advantage - self.advantage_stats.mean) / self.advantage_stats.std).astype(np.float32)
        self.counters["segments_received"] += 1
        for n in range(seg.reward.shape[1]):
            m = seg.mask[:, n]
            if not m.any():
                continue
            arrays = {"observation": seg.observation[m, n], "neighbours": seg.neighbours[m, n],
                      "global_state": seg.global_state[m], "action": seg.action[m, n], "log_prob": seg.log_prob[m, n],
                      "value": seg.value[m, n], "advantage": advantage[m, n], "returns": returns[m, n],
                      "policy_version": seg.version[m]}
            self.queue.append(Sequence(arrays=arrays, versions=seg.version[m], steps=int(m.sum())))
            self.counters["sequences_received"] += 1
            self.counters["agent_steps_received"] += int(m.sum())
        self.counters["sequences_queued"] = len(self.queue)

    def evict_stale(self, learner_version: int) -> None:
        """Drop queued sequences older than max_version_gap (oldest first, they are at the front)."""
        kept = deque()
        for seq in self.queue:
            gap = version_gap(learner_version, seq.versions, np.ones(seq.versions.shape, bool))
            if gap > self.config.buffer.max_version_gap:
                self.counters["sequences_discarded"] += 1
                self.counters["agent_steps_discarded"] += seq.steps
            else:
                kept.append(seq)
        self.queue = kept
        self.counters["sequences_queued"] = len(self.queue)

    def take_batch(self) -> dict[str, np.ndarray] | None:
        """A learner's share of fresh sequences, flattened; None while not enough are queued.

        The learner version is read once: announcements arrive on another thread, and the freshness check and
        the reported gap must both be against the same version.
        """
        learner_version = self.learner_version
        self.evict_stale(learner_version)
        if len(self.queue) < self.share:
            return None
        chosen = [self.queue.popleft() for _ in range(self.share)]
        out = {k: np.concatenate([s.arrays[k] for s in chosen]) for k in chosen[0].arrays}
        out["learner_version"] = np.array(learner_version)
        gaps = learner_version - out["policy_version"]
        for g in gaps:
            bucket = max(b for b in GAP_BUCKETS if b <= max(int(g), 0))
            self.gap_histogram[bucket] += 1
        out["mean_version_gap"] = np.array(float(gaps.mean()))
        self.counters["sequences_served"] += len(chosen)
        self.counters["agent_steps_served"] += sum(s.steps for s in chosen)
        self.counters["batches_served"] += 1
        self.counters["sequences_queued"] = len(self.queue)
        return out

    def normalizer_state(self) -> dict[str, float]:
        adv, ret = self.advantage_stats.state(), self.reward_scaler.stats.state()
        return {**{f"advantage_{k}": v for k, v in adv.items()}, **{f"return_{k}": v for k, v in ret.items()}}

    def load_normalizer_state(self, state: dict[str, float]) -> None:
        self.advantage_stats.load({k: state[f"advantage_{k}"] for k in ("mean", "var", "count")})
        self.reward_scaler.stats.load({k: state[f"return_{k}"] for k in ("mean", "var", "count")})

    @property
    def discarded_fraction(self) -> float:
        total = self.counters["agent_steps_received"]
        return self.counters["agent_steps_discarded"] / total if total else 0.0
