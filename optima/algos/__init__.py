"""Algorithms as plug-ins over the same services. Each is a folder you can read top to bottom:

    ppo/    config, record (per-step fields), store (on-policy queue), policy (actor-critic), learner
    sac/    config, policy (squashed Gaussian actor), learner      record + store: replay.py
    ddpg/   config, policy (deterministic actor), learner          record + store: replay.py
    td3/    config, learner (twin critics)                         policy: ddpg's; record + store: replay.py

Each folder's `__init__` declares its `ALGORITHM` (optima/algos/plugin.py); REGISTERED below is the one list
of them, and this module is the one place that wires them: the services ask it for the selected algorithm's
record schema, buffer store (with its critic), inference policy and learner. Only `learner`, `policy` and
`critic` import torch, so the actor stays free of it.
"""

from __future__ import annotations

import importlib
from dataclasses import replace

import numpy as np

from optima.algos.plugin import Algorithm
from optima.algos.schema import Dims, Field, RecordSchema

ENV_ROW = Field("env_row", "int64")


REGISTERED = ("ppo", "sac", "ddpg", "td3")
"""the registry: adding an algorithm is its folder and its name here"""

ALGORITHMS: dict[str, Algorithm] = {name: importlib.import_module(f"optima.algos.{name}").ALGORITHM
                                    for name in REGISTERED}


def algorithm_of(config) -> Algorithm:
    """The selected algorithm's declaration."""
    return ALGORITHMS[config.algo.name]


def _module(config, part: str):
    return importlib.import_module(getattr(algorithm_of(config), part))


def record_schema(config) -> RecordSchema:
    """What the actor records per step for the configured algorithm."""
    return _module(config, "record").RECORD


def policy_outputs(config) -> tuple[str, ...]:
    """Names the inference reply carries besides "action" (PPO: log_prob)."""
    return _module(config, "record").POLICY_OUTPUTS


def batch_schema(config, record: RecordSchema | None = None) -> RecordSchema:
    """What a TrainingBatch carries, derived from the record: its fields minus those the buffer consumes, plus
    the ones it derives (PPO: advantage and returns; replay: next-step fields) and the env-row index."""
    mod = _module(config, "record")
    record = record or mod.RECORD
    kept = tuple(replace(f, tail=False) for f in record if f.name not in mod.CONSUMED)
    return RecordSchema(kept + tuple(mod.DERIVED) + (ENV_ROW,))


def make_store(config, critic=None):
    """The buffer's strategy: PPO's on-policy queue (which serves once its `critic` has weights) or the replay
    store."""
    return _module(config, "store").make_store(config, critic)


def make_critic(config, policy, refresh=lambda: True):
    """The buffer's critic for the algorithm's store, over `policy` (PPO's SegmentCritic), None where the
    store needs none; `refresh()` swaps in the newest weights and says whether there are any."""
    module = algorithm_of(config).critic
    return importlib.import_module(module).SegmentCritic(policy, refresh) if module else None


def spec_for(config):
    from optima.rl.nets import PolicySpec  # torch only where a policy is built: the actor and buffer import this module

    d = Dims.of(config.scenario)
    return PolicySpec(observation_size=d.O, neighbour_size=d.K * d.F, global_size=d.G, hidden=config.algo.hidden,
                      policy=config.algo.policy, action_size=d.A)


def serving_precision(config, device) -> str:
    """inference.precision as a replica on `device` runs it: the learner's rule (resolve_precision) for an
    algorithm that implements bf16, fp32 for the others."""
    from optima.rl.nets import resolve_precision  # torch only where a policy is built, as in spec_for

    return resolve_precision(config.inference.precision, device) if algorithm_of(config).bf16 else "fp32"


def make_policy(config):
    """The inference-side policy (what weights messages carry): `.act(rows, deterministic) -> {name: tensor}`."""
    return _module(config, "policy").make_policy(config, spec_for(config))


def synthetic_batch(config, rows: int, seed: int = 0) -> tuple[dict, dict]:
    """Random arrays of the algorithm's batch schema: `rows` agent-steps, every vehicle of an environment-step
    together, so there are rows / num_vehicles environment rows (for tests of every field's path)."""
    rng = np.random.default_rng(seed)
    dims = Dims.of(config.scenario)
    env_rows = max(1, -(-rows // dims.N))
    agent, env = {}, {}
    for f in batch_schema(config):
        count = rows if f.per == "agent" else env_rows
        shape = (count, *dims.resolve(f.shape))
        if f.name.endswith("env_row"):
            a = np.minimum(np.arange(rows) // dims.N + (1 if f.name.startswith("next_") else 0), env_rows - 1)
        elif f.dtype == "bool":
            a = rng.random(shape) < 0.01
        elif f.dtype == "int64":
            a = np.zeros(shape, np.int64)
        else:
            a = rng.normal(size=shape).astype(f.dtype)
        (agent if f.per == "agent" else env)[f.name] = a
    if "action" in agent and algorithm_of(config).squashed_actions:
        agent["action"] = np.tanh(agent["action"])
    return agent, env


def make_learner(config, device, seed: int = 0):
    return _module(config, "learner").Learner(config, spec_for(config), device, seed)


__all__ = ["Dims", "Field", "RecordSchema", "record_schema", "batch_schema", "policy_outputs", "make_store",
           "make_critic", "make_policy", "make_learner", "synthetic_batch", "spec_for", "ALGORITHMS", "REGISTERED", "Algorithm", "algorithm_of"]
