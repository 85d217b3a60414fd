"""A synchronous, single-process PPO loop over the same pieces the services use.

Environment -> policy -> Segment -> BufferStore (GAE, normalization, freshness) -> ppo_update, with no
transport in between. Deterministic for a seed; used for laptops, debugging and the learning test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from optima.config import OptimaConfig
from optima.rl.model import ActorCritic, act_on_arrays
from optima.rl.ppo import batch_from_arrays, ppo_update
from optima.rl.store import BufferStore, Segment
from optima.sim.core import IntersectionVecEnv
from optima.weights import spec_for


@dataclass
class SyncProgress:
    samples: int
    updates: int
    success_rate: float  # over the episodes finished since the last report


def _act(model: ActorCritic, res):
    return act_on_arrays(model, res.observation, res.neighbours, res.global_state)


def train_sync(config: OptimaConfig, max_samples: int, on_update=None) -> ActorCritic:
    """Train until `max_samples` agent-steps were consumed or `on_update(progress)` returns True."""
    torch.manual_seed(config.run.seed)
    generator = torch.Generator().manual_seed(config.run.seed)
    env = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs)
    model = ActorCritic(spec_for(config))
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learner.lr, eps=1e-5)
    store = BufferStore(config)
    res = env.reset(seed=config.run.seed)
    horizon, samples, version = config.actor.segment_horizon, 0, 0
    finished: list[float] = []
    while samples < max_samples:
        steps = {k: [] for k in ("observation", "neighbours", "global_state", "action", "log_prob", "value",
                                 "reward", "done", "mask")}
        for _ in range(horizon):
            action, log_prob, value = _act(model, res)
            after = env.step(np.clip(action, -1.0, 1.0))
            for k, v in (("observation", res.observation), ("neighbours", res.neighbours),
                         ("global_state", res.global_state), ("action", action), ("log_prob", log_prob),
                         ("value", value), ("reward", after.reward), ("done", after.terminated | after.truncated),
                         ("mask", res.active)):
                steps[k].append(v)
            finished += [m["success_rate"] for m in after.episode_metrics.values()]
            res = after
        _, _, bootstrap = _act(model, res)
        stacked = {k: np.stack(v) for k, v in steps.items()}
        for e in range(env.num_envs):
            store.add(Segment(source=("sync", e), version=np.full(horizon, version, np.int64),
                              bootstrap_value=bootstrap[e].astype(np.float32),
                              **{k: v[:, e].astype(np.float32) if v.dtype != bool else v[:, e]
                                 for k, v in stacked.items()}))
        store.learner_version = version
        while (arrays := store.take_batch()) is not None:
            ppo_update(model, optimizer, batch_from_arrays(arrays, torch.device("cpu")), config.learner, generator)
            samples += len(arrays["log_prob"])
            version += 1
            store.learner_version = version
        if on_update is not None and finished:
            if on_update(SyncProgress(samples, version, float(np.mean(finished)))):
                break
            finished = []
    return model
