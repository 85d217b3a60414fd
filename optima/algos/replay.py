"""The off-policy record and the buffer's replay store (SAC, DDPG and TD3 declare them as theirs).

The actor records observations, actions, rewards and dones; the observation fields and the global state once
more after a segment's last step, so every stored step has its next state. The store keeps whole segments
(environment rows once per step), evicts the oldest beyond `buffer.replay_capacity` agent-steps and samples
agent-steps uniformly (CTCE: environment-steps uniformly, with all their active vehicles, so the pool sees
what execution saw). There is no staleness discard (replay is off-policy by design); the policy version of
every served step is still reported. A rate limiter keeps the agent-steps served to `replay_ratio` x the
agent-steps collected: learners wait for data, and actors are held back when learners fall behind.
Episode ends, the horizon included, are terminal (no bootstrap), as in the on-policy queue.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from optima.algos.schema import GLOBAL_STATE, NEIGHBOURS, OBSERVATION, REWARD, Field, RecordSchema

RECORD = RecordSchema((
    replace(OBSERVATION, tail=True),
    replace(NEIGHBOURS, tail=True),
    Field("action", "float32", ("A",)),
    REWARD,
    Field("done", "bool"),
    Field("mask", "bool"),
    replace(GLOBAL_STATE, tail=True),
    Field("policy_version", "int64", per="env"),
))
CONSUMED = ("mask",)
NEXT = tuple(replace(f, name=f"next_{f.name}", tail=False) for f in RECORD.tail_fields if f.per == "agent")
DERIVED = NEXT + (Field("next_env_row", "int64"),)
POLICY_OUTPUTS: tuple[str, ...] = ()


@dataclass
class Stored:
    agent: dict  # [H, N, ...]; tail fields [H + 1, N, ...]
    env: dict  # [H + 1, ...]
    t: np.ndarray  # active agent-steps (or, grouped, active environment-steps)
    n: np.ndarray
    steps: int  # active agent-steps
    sequences: int  # vehicle columns with at least one active step
    tag: int | None = None  # the buffer's journal entry


@dataclass
class ReplayStore:
    config: object  # OptimaConfig
    segments: deque = field(default_factory=deque)
    learner_version: int = 0
    counters: dict = field(default_factory=lambda: {k: 0.0 for k in (
        "segments_received", "agent_steps_received", "agent_steps_stored", "agent_steps_evicted",
        "agent_steps_served", "env_rows_served", "batches_served")})
    released: list = field(default_factory=list)  # (tag, columns) of tagged segments evicted since read

    def __post_init__(self) -> None:
        self._sequences = 0  # vehicle columns of the stored segments (what held() reports)
        algo = self.config.algorithm
        self.grouped = self.config.algo.policy == "ctce"
        self.share = algo.batch_size * algo.updates_per_batch
        self.ratio = algo.replay_ratio
        self.rng = np.random.default_rng(self.config.run.seed)

    @property
    def stored(self) -> int:
        return int(self.counters["agent_steps_stored"])

    def _debt(self) -> float:
        """Agent-steps the learners are owed under the replay ratio (negative: they are ahead)."""
        collected = self.counters["agent_steps_received"] - self.config.buffer.replay_min
        return self.ratio * collected - self.counters["agent_steps_served"]

    @property
    def ready(self) -> bool:
        return self.stored >= max(self.config.buffer.replay_min, 1) and self._debt() >= self.share

    @property
    def accepting(self) -> bool:
        return self._debt() <= self.config.buffer.capacity_batches * self.share * self.config.learner.instances

    def refuses(self, sequences: int, slack: int) -> bool:
        """Never: the store evicts its oldest segments beyond buffer.replay_capacity, so its memory is bounded
        whatever producers send (the rate limiter holds honest actors back)."""
        return False

    def add(self, source: tuple, agent: dict, env: dict, tail: dict, tag: int | None = None) -> int:
        """Store a segment whole: one unit (what `released` names under `tag` once it is evicted)."""
        mask = agent["mask"]
        a = {k: (np.concatenate([v, tail[k][None]]) if k in tail else v) for k, v in agent.items()}
        # every environment field gets H + 1 rows (a field without a tail repeats its last row) so that one
        # row index addresses them all
        e = {k: np.concatenate([v, tail[k][None] if k in tail else v[-1:]]) for k, v in env.items()}
        if self.grouped:
            t = np.flatnonzero(mask.any(axis=1))
            n = np.zeros_like(t)
        else:
            t, n = np.nonzero(mask)
        seg = Stored(a, e, t, n, int(mask.sum()), int(mask.any(axis=0).sum()), tag)
        capacity = self.config.buffer.replay_capacity
        while self.segments and self.stored + seg.steps > capacity:
            old = self.segments.popleft()
            self.counters["agent_steps_stored"] -= old.steps
            self.counters["agent_steps_evicted"] += old.steps
            self._sequences -= old.sequences
            if old.tag is not None:
                self.released.append((old.tag, np.arange(old.agent["mask"].shape[1])))
        self.segments.append(seg)
        self._sequences += seg.sequences
        self.counters["segments_received"] += 1
        self.counters["agent_steps_received"] += seg.steps
        self.counters["agent_steps_stored"] += seg.steps
        return 1

    def sample_index(self, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(segment, t, n) of `count` uniform draws over the stored agent-steps (grouped: env-steps)."""
        sizes = np.array([len(s.t) for s in self.segments])
        cum = np.cumsum(sizes)
        draw = self.rng.integers(0, cum[-1], size=count)
        seg = np.searchsorted(cum, draw, side="right")
        within = draw - (cum[seg] - sizes[seg])
        t = np.array([self.segments[s].t[w] for s, w in zip(seg, within)], dtype=np.int64)
        n = np.array([self.segments[s].n[w] for s, w in zip(seg, within)], dtype=np.int64)
        return seg, t, n

    def take_batch(self) -> tuple[dict, dict, dict] | None:
        if not self.ready:
            return None
        learner_version = self.learner_version
        seg, t, n = self.sample_index(self.share if not self.grouped else
                                      max(1, self.share // self.config.scenario.num_vehicles))
        agent_parts: dict[str, list] = {}
        env_parts: dict[str, list] = {}
        rows = 0
        env_row, next_row = [], []
        for s in np.unique(seg):
            stored = self.segments[s]
            pick = seg == s
            ts, ns = t[pick], n[pick]
            if self.grouped:  # every active vehicle of each drawn environment-step
                mask = stored.agent["mask"][ts]
                k, ns = np.nonzero(mask)
                ts = ts[k]
            steps = stored.agent["mask"].shape[0]
            for name, a in stored.agent.items():
                if name in CONSUMED:
                    continue
                agent_parts.setdefault(name, []).append(a[ts, ns])
                if a.shape[0] == steps + 1:
                    agent_parts.setdefault(f"next_{name}", []).append(a[ts + 1, ns])
            for name, a in stored.env.items():
                env_parts.setdefault(name, []).append(a)
            env_row.append(rows + ts)
            next_row.append(rows + ts + 1)
            rows += stored.env["global_state"].shape[0]
        env = {k: np.concatenate(v) for k, v in env_parts.items()}
        agent = {k: np.concatenate(v) for k, v in agent_parts.items()}
        both = np.concatenate(env_row + next_row)
        used, compact = np.unique(both, return_inverse=True)
        m = len(agent["action"])
        agent["env_row"], agent["next_env_row"] = compact[:m].astype(np.int64), compact[m:].astype(np.int64)
        env = {k: v[used] for k, v in env.items()}
        gaps = learner_version - env["policy_version"][agent["env_row"]]
        self.counters["agent_steps_served"] += m
        self.counters["env_rows_served"] += len(used)
        self.counters["batches_served"] += 1
        return agent, env, {"learner_version": learner_version, "mean_version_gap": float(gaps.mean())}

    def held(self) -> tuple[int, int]:
        """(sequences, agent-steps) in memory now: what a buffer fault would lose."""
        return self._sequences, self.stored

    def state(self) -> dict:
        return {}

    def load_state(self, state: dict) -> None:
        pass

    @property
    def discarded_fraction(self) -> float:
        return 0.0


def make_store(config, critic=None) -> ReplayStore:
    """The replay store (it needs no critic: its learners evaluate their own critics)."""
    return ReplayStore(config)
