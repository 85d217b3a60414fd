"""The buffer's on-policy queue for PPO: segments in, fresh training batches out.

GAE and normalization are computed here, centrally, over every actor's data: the rewards, costs and travel
times are scaled as segments arrive (the running returns follow each stream in order), and a segment's values
(the `critic`, critic.py) and advantages are computed when its first unit is served, in one pass over the
batch's new segments. The unit of freshness is the agent-sequence (one vehicle over one segment; a whole
segment for CTCE, whose pool needs every vehicle of an environment-step): a unit whose mean policy-version gap
to the learner exceeds `buffer.max_version_gap` is discarded. The global state is stored once per environment-step and a
batch carries only the environment rows its agent-steps use. Every sequence received is, at any time,
exactly one of queued, served or discarded; the counters add up.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from optima.algos.ppo.record import CONSUMED
from optima.algos.schema import Measured
from optima.rl.gae import gae, running_sums
from optima.rl.normalize import RewardScaler, RunningMeanStd

GAP_BUCKETS = (0, 1, 2, 4, 8, 16, 32, 64)


def version_gap(learner_version: int, step_versions: np.ndarray) -> float:
    """Mean gap between the learner's version and the versions that produced the given steps."""
    return float(learner_version - step_versions.mean()) if step_versions.size else 0.0


def is_stale(learner_version: int, step_versions: np.ndarray, max_gap: float) -> bool:
    """The freshness rule the queue applies (tested as it runs)."""
    return version_gap(learner_version, step_versions) > max_gap


def gap_bucket_counts(gaps: np.ndarray) -> np.ndarray:
    """How many version gaps fall in each of GAP_BUCKETS: a gap counts in the largest bucket at or below it,
    a negative one in the first."""
    bucket = np.searchsorted(GAP_BUCKETS, np.maximum(np.asarray(gaps).astype(np.int64), 0), side="right") - 1
    return np.bincount(bucket, minlength=len(GAP_BUCKETS))


@dataclass
class Unit:
    """Queued data: some vehicle columns of one stored segment."""

    segment: dict  # {"agent": {name: [H, N, ...]}, "env": {name: [H, ...]}, "tail"/"scaled" until valued}
    columns: np.ndarray  # vehicle slots of this unit
    versions: np.ndarray  # policy version of each active agent-step
    sequences: int
    steps: int
    tag: int | None = None  # the buffer's journal entry of its segment


SIGNALS = (("reward", "value", "advantage", "returns"), ("cost", "cost_value", "cost_advantage", "cost_returns"),
           ("travel", "travel_value", "travel_advantage", "travel_returns"))
"""each per-step signal with its value column and the advantage and returns derived from them"""


@dataclass
class OnPolicyStore:
    config: object  # OptimaConfig
    critic: Callable | None = None  # segments -> their values (critic.SegmentCritic); `.ready`: weights are in
    queue: deque = field(default_factory=deque)
    learner_version: int = 0
    counters: dict = field(default_factory=lambda: {k: 0.0 for k in (
        "segments_received", "sequences_received", "sequences_served", "sequences_discarded", "sequences_queued",
        "agent_steps_received", "agent_steps_served", "agent_steps_discarded", "batches_served", "env_rows_served")})
    gap_histogram: dict = field(default_factory=lambda: {b: 0 for b in GAP_BUCKETS})
    released: list = field(default_factory=list)  # (tag, columns) of tagged units served or discarded since read

    def __post_init__(self) -> None:
        self.advantage_stats = RunningMeanStd()
        self.reward_scaler = RewardScaler(self.config.ppo.gamma)
        self.cost_advantage_stats = RunningMeanStd()
        self.cost_scaler = RewardScaler(self.config.ppo.gamma)
        self.travel_advantage_stats = RunningMeanStd()
        self.travel_scaler = RewardScaler(self.config.ppo.gamma)
        self.travel = self.config.ppo.travel_limit > 0  # its advantage is computed only for its constraint
        self.episodes = EpisodeMeasures(self.config.scenario.num_vehicles,
                                          self.config.buffer.cost_window_episodes)
        self.grouped = self.config.algo.policy == "ctce"

    @property
    def share(self) -> int:
        """Agent-sequences per learner request: each learner gets a distinct share of the batch."""
        return max(1, self.config.buffer.batch_sequences // self.config.learner.instances)

    @property
    def capacity(self) -> int:
        return int(self.config.buffer.capacity_batches * self.config.buffer.batch_sequences)

    @property
    def queued_sequences(self) -> int:
        return int(self.counters["sequences_queued"])

    @property
    def accepting(self) -> bool:
        return self.queued_sequences < self.capacity

    def refuses(self, sequences: int, slack: int) -> bool:
        """Whether storing a segment of `sequences` agent-sequences would take the queue past capacity + `slack`
        (what honest actors can still send once the flow flag turns; the buffer knows how much): a producer
        that ignores the flag cannot grow the buffer's memory or crowd out the others."""
        return self.queued_sequences + sequences > self.capacity + slack

    def add(self, source: tuple, agent: dict, env: dict, tail: dict, tag: int | None = None) -> int:
        """Queue a segment's agent-sequences; the units made of it (what `released` will name under `tag`)."""
        mask, done = agent["mask"], agent["done"]
        self.episodes.add(source, agent["cost"], agent["travel"], done, mask, agent["arrived"])
        scalers = {"reward": self.reward_scaler, "cost": self.cost_scaler, "travel": self.travel_scaler}
        scaled = {signal: self._scaled(source, agent, signal, scalers[signal]) for signal, *_ in self._signals}
        segment = {"agent": dict(agent), "env": env, "tail": tail, "scaled": scaled}  # valuing adds to its agent
        self.counters["segments_received"] += 1
        active = np.flatnonzero(mask.any(axis=0))
        groups = [active] if self.grouped and active.size else [np.array([n]) for n in active]
        version = env["policy_version"]
        for columns in groups:
            m = mask[:, columns]
            versions = np.broadcast_to(version[:, None], m.shape)[m]
            unit = Unit(segment, columns, versions, sequences=len(columns), steps=int(m.sum()), tag=tag)
            self.queue.append(unit)
            self.counters["sequences_received"] += unit.sequences
            self.counters["agent_steps_received"] += unit.steps
            self.counters["sequences_queued"] += unit.sequences
        return len(groups)

    @property
    def _signals(self) -> tuple:
        """The signals whose advantages are computed: the travel time's only for its constraint."""
        return SIGNALS if self.travel else SIGNALS[:2]

    def _scaled(self, source: tuple, agent: dict, signal: str, scaler: RewardScaler) -> np.ndarray:
        """A per-step signal scaled by its stream's running return's std, as buffer.normalization says."""
        if self.config.buffer.normalization in ("reward", "reward_and_advantage"):
            return scaler.scale(source, agent[signal], agent["done"], agent["mask"])
        return agent[signal]

    def _value(self, segments: list[dict]) -> None:
        """The critic's values, then each signal's (advantage, returns) of the segments not yet valued, in place:
        advantages standardized by running statistics as buffer.normalization says, each signal with its own."""
        cfg, ppo = self.config.buffer, self.config.ppo
        stats = {"reward": self.advantage_stats, "cost": self.cost_advantage_stats,
                 "travel": self.travel_advantage_stats}
        for segment, values in zip(segments, self.critic(segments)):
            agent = segment["agent"]
            mask, done = agent["mask"], agent["done"]
            for signal, value_name, advantage_name, returns_name in SIGNALS:
                value, tail_value = values[value_name]
                agent[value_name] = value
                if signal not in segment["scaled"]:
                    agent[advantage_name] = agent[returns_name] = np.zeros_like(value)
                    continue
                advantage, returns = gae(segment["scaled"][signal], value, done, mask, tail_value, ppo.gamma,
                                         ppo.gae_lambda)
                if cfg.normalization in ("advantage", "reward_and_advantage"):
                    advantage = standardize(stats[signal], advantage, mask)
                agent[advantage_name], agent[returns_name] = advantage, returns
            del segment["tail"], segment["scaled"]  # valued: what is left is what batches carry

    def _release(self, unit: Unit) -> None:
        if unit.tag is not None:
            self.released.append((unit.tag, unit.columns))

    def evict_stale(self, learner_version: int) -> None:
        """Drop queued units older than max_version_gap."""
        kept = deque()
        for unit in self.queue:
            if is_stale(learner_version, unit.versions, self.config.buffer.max_version_gap):
                self.counters["sequences_discarded"] += unit.sequences
                self.counters["agent_steps_discarded"] += unit.steps
                self.counters["sequences_queued"] -= unit.sequences
                self._release(unit)
            else:
                kept.append(unit)
        self.queue = kept

    def take_batch(self) -> tuple[dict, dict, dict] | None:
        """(agent rows, env rows, info) of one learner's share of fresh data; None while too little is queued.

        The learner version is read once: announcements arrive on another thread, and the freshness check and
        the reported gap must both be against the same version.
        """
        if self.critic is None:
            raise RuntimeError("PPO's on-policy store serves batches valued by its critic: make_store(config, "
                               "make_critic(config, policy))")
        learner_version = self.learner_version
        self.evict_stale(learner_version)
        if self.queued_sequences < self.share or not self.critic.ready:
            return None
        chosen, sequences = [], 0
        while sequences < self.share:
            unit = self.queue.popleft()
            chosen.append(unit)
            sequences += unit.sequences
            self._release(unit)
        fresh = {id(u.segment): u.segment for u in chosen if "tail" in u.segment}
        if fresh:
            self._value(list(fresh.values()))
        agent, env = assemble(chosen)
        gaps = learner_version - env["policy_version"][agent["env_row"]]
        for b, count in zip(GAP_BUCKETS, gap_bucket_counts(gaps)):
            self.gap_histogram[b] += int(count)
        self.counters["sequences_served"] += sequences
        self.counters["sequences_queued"] -= sequences
        self.counters["agent_steps_served"] += len(gaps)
        self.counters["env_rows_served"] += len(env["policy_version"])
        self.counters["batches_served"] += 1
        return agent, env, {"learner_version": learner_version, "mean_version_gap": float(gaps.mean()),
                            "measured": self.episodes.measured()}

    def state(self) -> dict:
        """What a restarted buffer continues from (saved by the buffer itself)."""
        return {"advantage": self.advantage_stats.state(), "return": self.reward_scaler.stats.state(),
                "cost_advantage": self.cost_advantage_stats.state(), "cost_return": self.cost_scaler.stats.state(),
                "travel_advantage": self.travel_advantage_stats.state(),
                "travel_return": self.travel_scaler.stats.state()}

    def load_state(self, state: dict) -> None:
        """A state saved before the travel time's statistics existed starts those afresh."""
        self.advantage_stats.load(state["advantage"])
        self.reward_scaler.stats.load(state["return"])
        self.cost_advantage_stats.load(state["cost_advantage"])
        self.cost_scaler.stats.load(state["cost_return"])
        if "travel_advantage" in state:
            self.travel_advantage_stats.load(state["travel_advantage"])
            self.travel_scaler.stats.load(state["travel_return"])

    def held(self) -> tuple[int, int]:
        """(sequences, agent-steps) queued now: what a buffer fault would lose."""
        c = self.counters
        return int(c["sequences_queued"]), int(c["agent_steps_received"] - c["agent_steps_served"]
                                               - c["agent_steps_discarded"])

    @property
    def discarded_fraction(self) -> float:
        total = self.counters["agent_steps_received"]
        return self.counters["agent_steps_discarded"] / total if total else 0.0


def standardize(stats: RunningMeanStd, advantage: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Advantages centred and scaled by running statistics over every actor's active steps."""
    stats.update(advantage[mask])
    return ((advantage - stats.mean) / stats.std).astype(np.float32)


class EpisodeMeasures:
    """The safety cost per scene-episode on recent training episodes: each vehicle's cost summed until its
    episode ends (one running sum per agent slot of each actor environment), and the mean over the last
    `window` scene-episodes' worth of finished vehicle-episodes, times the vehicles per scene. A scene's
    vehicles each finish one vehicle-episode per scene-episode, so this is the scene's expected cost, in the
    unit ppo.cost_limit is stated in. Over the same vehicle-episodes, the fraction that arrived: the training
    success a constraint can wait for (ppo.constraint_start_success); and the mean travel time, summed the
    same way (ppo.travel_limit's unit: steps per vehicle-episode)."""

    def __init__(self, vehicles: int, window: int):
        self.vehicles = vehicles
        self.finished: deque = deque(maxlen=vehicles * window)
        self.arrived: deque = deque(maxlen=vehicles * window)
        self.travelled: deque = deque(maxlen=vehicles * window)
        self._running: dict[tuple, np.ndarray] = {}
        self._running_travel: dict[tuple, np.ndarray] = {}

    def add(self, stream: tuple, cost: np.ndarray, travel: np.ndarray, done: np.ndarray, mask: np.ndarray,
            arrived: np.ndarray) -> None:
        """cost, travel, done, mask, arrived [T, N] of one stream of segments, in order."""
        ended = done & mask
        for values, running, ends in ((cost, self._running, self.finished),
                                      (travel, self._running_travel, self.travelled)):
            sums, running[stream] = running_sums(values, mask, ended, running.get(stream, np.zeros(values.shape[1])),
                                                 1.0)
            ends.extend(sums[ended].tolist())
        self.arrived.extend(arrived[ended].tolist())

    def measured(self) -> Measured:
        return Measured(cost=self.mean(), success=self.success(), travel=self.travel())

    def travel(self) -> float:
        """The window's mean travel steps per vehicle-episode; NaN until one has ended."""
        return float(np.mean(self.travelled)) if self.travelled else float("nan")

    def mean(self) -> float:
        """NaN until a vehicle-episode has ended."""
        return float(np.mean(self.finished)) * self.vehicles if self.finished else float("nan")

    def success(self) -> float:
        """The fraction of the window's vehicle-episodes that ended in an arrival; NaN until one has ended."""
        return float(np.mean(self.arrived)) if self.arrived else float("nan")


def assemble(units: list[Unit]) -> tuple[dict, dict]:
    """Flatten the active agent-steps of the units (each sequence in time order) and the environment rows
    they use; `env_row` points each agent-step at its row."""
    agent_parts: dict[str, list] = {}
    env_parts: dict[str, list] = {}
    env_rows, offsets = [], {}
    for unit in units:
        seg = unit.segment
        key = id(seg)
        if key not in offsets:
            offsets[key] = sum(len(p) for p in env_parts.get("policy_version", []))
            for name, a in seg["env"].items():
                env_parts.setdefault(name, []).append(a)
        mask = seg["agent"]["mask"][:, unit.columns]
        col, t = np.nonzero(mask.T)
        slots = unit.columns[col]
        for name, a in seg["agent"].items():
            if name not in CONSUMED:
                agent_parts.setdefault(name, []).append(a[t, slots])
        env_rows.append(offsets[key] + t)
    env_row = np.concatenate(env_rows)
    env = {k: np.concatenate(v) for k, v in env_parts.items()}
    used, compact = np.unique(env_row, return_inverse=True)
    agent = {k: np.concatenate(v) for k, v in agent_parts.items()}
    agent["env_row"] = compact.astype(np.int64)
    return agent, {k: v[used] for k, v in env.items()}


def make_store(config, critic: Callable | None = None) -> OnPolicyStore:
    """PPO's queue; it serves no batch until it has a `critic` whose weights are in (critic.SegmentCritic)."""
    return OnPolicyStore(config, critic)


__all__ = ["OnPolicyStore", "make_store", "version_gap", "is_stale", "assemble"]
