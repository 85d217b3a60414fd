"""A synchronous, single-process training loop over the same pieces the services use, for any algorithm.

Environment -> policy -> SegmentRecorder -> the algorithm's store (GAE/normalization/freshness, or replay)
-> learner update, with the same record schema and batch assembly as the services and no transport in
between. Deterministic for a seed; used for laptops, debugging and the learning test.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch

from optima.algos import make_critic, make_learner, make_store, record_schema, serving_precision
from optima.algos.common import batch_from_arrays
from optima.algos.schema import Measured, SegmentRecorder, step_values
from optima.budget import Budget, schedule_fraction
from optima.config import OptimaConfig
from optima.rl.nets import act_on_arrays, matmul_precision
from optima.sim.core import IntersectionVecEnv


@dataclass
class SyncProgress:
    samples: int
    updates: int
    success_rate: float  # over the episodes finished since the last report


def train_sync(config: OptimaConfig, max_samples: int, on_update=None):
    """Train until `max_samples` agent-steps were consumed or `on_update(progress)` returns True; returns the
    inference-side policy."""
    torch.manual_seed(config.run.seed)
    env = IntersectionVecEnv(config.scenario, num_envs=config.actor.num_envs)
    learner = make_learner(config, torch.device("cpu"), seed=config.run.seed)
    acting = copy.deepcopy(learner.policy)  # what inference would hold; a copy keeps the RNG stream as it was
    cpu = torch.device("cpu")
    precision = serving_precision(config, cpu)  # and in the precision a replica here would run
    act = lambda r: act_on_arrays(acting, r.observation, r.neighbours, r.global_state, r.active)
    store, schema = make_store(config, make_critic(config, learner.policy)), record_schema(config)  # the newest
    res = env.reset(seed=config.run.seed)
    samples, version = 0, 0
    budget, horizon = Budget(samples=max_samples), config.run.horizon()
    finished: list[float] = []
    while samples < max_samples:
        acting.load_state_dict(learner.policy.state_dict())
        recorder = SegmentRecorder(schema)
        for _ in range(config.actor.segment_horizon):
            with matmul_precision(precision, cpu):
                outputs = act(res)
            after = env.step(np.clip(outputs["action"], -1.0, 1.0))
            recorder.record(step_values(res, outputs, version, after))
            finished += [m["success_rate"] for m in after.episode_metrics.values()]
            res = after
        with matmul_precision(precision, cpu):
            tail = step_values(res, act(res), version)
        for e, steps, tail_e in recorder.segments(tail):
            store.add(("sync", e), {f.name: steps[f.name] for f in schema.of("agent")},
                      {f.name: steps[f.name] for f in schema.of("env")}, tail_e)
        store.learner_version = version
        while (taken := store.take_batch()) is not None:
            agent, env_rows, info = taken
            learner.update(batch_from_arrays(agent, env_rows, torch.device("cpu")),
                           schedule_fraction(budget, horizon, 0.0, samples),  # the schedules, as a learner
                           info.get("measured", Measured()))
            samples += len(agent["env_row"])
            version += 1
            store.learner_version = version
        if on_update is not None and finished:
            if on_update(SyncProgress(samples, version, float(np.mean(finished)))):
                break
            finished = []
    acting.load_state_dict(learner.policy.state_dict())
    return acting.eval()
