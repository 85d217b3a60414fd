"""Algorithms as plug-ins over the same services. Each is a folder you can read top to bottom:

    ppo/    config, record (per-step fields), store (on-policy queue), policy (actor-critic), learner
    sac/    config, policy (squashed Gaussian actor), learner      record + store: replay.py
    ddpg/   config, policy (deterministic actor), learner          record + store: replay.py

This module is the one place that wires them: the services ask it for the selected algorithm's record
schema, buffer store, inference policy and learner. Only `learner`/`policy` import torch, so the actor and
buffer stay free of it.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, replace

from optima.algos.schema import Dims, Field, RecordSchema

ENV_ROW = Field("env_row", "int64")


@dataclass(frozen=True)
class Parts:
    record: str  # module with RECORD, CONSUMED, DERIVED, POLICY_OUTPUTS
    store: str  # module with make_store(config)
    policy: str  # module with make_policy(config, spec)
    learner: str  # module with Learner(config, spec, device, seed)


PARTS = {
    "ppo": Parts("optima.algos.ppo.record", "optima.algos.ppo.store", "optima.algos.ppo.policy",
                 "optima.algos.ppo.learner"),
    "sac": Parts("optima.algos.replay", "optima.algos.replay", "optima.algos.sac.policy", "optima.algos.sac.learner"),
    "ddpg": Parts("optima.algos.replay", "optima.algos.replay", "optima.algos.ddpg.policy",
                  "optima.algos.ddpg.learner"),
}


def _module(config, part: str):
    return importlib.import_module(getattr(PARTS[config.algo.name], part))


def record_schema(config) -> RecordSchema:
    """What the actor records per step for the configured algorithm."""
    return _module(config, "record").RECORD


def policy_outputs(config) -> tuple[str, ...]:
    """Names the inference reply carries besides "action" (PPO: log_prob, value)."""
    return _module(config, "record").POLICY_OUTPUTS


def batch_schema(config, record: RecordSchema | None = None) -> RecordSchema:
    """What a TrainingBatch carries, derived from the record: its fields minus those the buffer consumes, plus
    the ones it derives (PPO: advantage and returns; replay: next-step fields) and the env-row index."""
    mod = _module(config, "record")
    record = record or mod.RECORD
    kept = tuple(replace(f, tail=False) for f in record if f.name not in mod.CONSUMED)
    return RecordSchema(kept + tuple(mod.DERIVED) + (ENV_ROW,))


def make_store(config):
    """The buffer's strategy: PPO's on-policy queue or the replay store."""
    return _module(config, "store").make_store(config)


def spec_for(config):
    from optima.rl.nets import PolicySpec

    d = Dims.of(config.scenario)
    return PolicySpec(observation_size=d.O, neighbour_size=d.K * d.F, global_size=d.G, hidden=config.algo.hidden,
                      policy=config.algo.policy, action_size=d.A)


def make_policy(config):
    """The inference-side policy (what weights messages carry): `.act(rows, deterministic) -> {name: tensor}`."""
    return _module(config, "policy").make_policy(config, spec_for(config))


def make_learner(config, device, seed: int = 0):
    return _module(config, "learner").Learner(config, spec_for(config), device, seed)


__all__ = ["Dims", "Field", "RecordSchema", "record_schema", "batch_schema", "policy_outputs", "make_store",
           "make_policy", "make_learner", "spec_for", "PARTS"]


def load_policy(path, device="cpu", overrides: tuple[str, ...] = ()):
    """(policy, meta, config) of a checkpoint of any algorithm; the config is the run's own, saved with it."""
    from optima.config import ConfigError, load_config
    from optima.rl.checkpoint import CheckpointError, load_module, module_state, read_meta, resolve_checkpoint

    path = resolve_checkpoint(path)
    meta = read_meta(path)
    if not isinstance(meta.get("config"), str):
        raise CheckpointError(f"{path}/meta.json holds no run config (needed to rebuild the policy)")
    try:
        config = load_config(None, list(overrides), text=meta["config"])
    except ConfigError as exc:
        raise CheckpointError(f"{path}/meta.json: the saved config is invalid ({exc})") from None
    policy = make_policy(config).to(device)
    load_module(policy, module_state(path, "policy", device), f"{path} (policy)")
    return policy.eval(), meta, config
