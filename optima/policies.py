"""Trained policies from their checkpoints, for whoever drives with them: evaluation, pictures, and the
inference service's partner policies (several policies in one scene). A checkpoint carries the config it was
trained with; the policy is rebuilt from it, and a scene that would feed it other input sizes is refused
naming the settings, not the tensor shapes."""

from __future__ import annotations

from optima.algos import make_policy, spec_for
from optima.algos.schema import Dims
from optima.config import ConfigError, OptimaConfig, load_config, to_dict, vehicles_entry
from optima.rl.checkpoint import CheckpointError, load_module, module_state, read_meta, resolve_checkpoint


def load_policy(path, device="cpu", overrides: tuple[str, ...] = ()):
    """(policy, meta, config) of a checkpoint of any algorithm; the config is the run's own, saved with it."""
    path = resolve_checkpoint(path)
    meta = read_meta(path)
    if not isinstance(meta.get("config"), str):
        raise CheckpointError(f"{path}/meta.json holds no run config (needed to rebuild the policy)")
    try:
        saved = load_config(None, [], text=meta["config"])
    except ConfigError as exc:
        raise CheckpointError(f"{path}/meta.json: the saved config is invalid ({exc})") from None
    config = load_config(None, list(overrides), text=meta["config"]) if overrides else saved
    if spec_for(config) != spec_for(saved):  # name the settings, not the tensor shapes they would mismatch
        was, now = to_dict(saved), to_dict(config)
        changed = [f"{section}.{key}={now[section][key]} (trained with {value})" for section, keys in was.items()
                   if isinstance(keys, dict) for key, value in keys.items() if now[section][key] != value]
        raise CheckpointError(f"{path}: {'; '.join(changed)} changes the policy's input or layer sizes; the "
                              "checkpoint runs only on the sizes it was trained with")
    policy = make_policy(config).to(device)
    load_module(policy, module_state(path, "policy", device), f"{path} (policy)")
    return policy.eval(), meta, config


def load_group(path: str, scene: OptimaConfig, device="cpu", where: str = "--mix"):
    """(policy, its own config) of one group's checkpoint, refused when it was trained on another
    observation than the scene's."""
    policy, _, own = load_policy(path, device)
    differ = Dims.of(own.scenario).observation_differences(Dims.of(scene.scenario), "scene")
    if differ:
        raise ConfigError(f"{where} {path}: trained on another observation: {', '.join(differ)}")
    return policy, own


def load_partners(config: OptimaConfig, device="cpu") -> list:
    """inference.partners' policies, in their order (each refused, naming it, unless it reads this scenario's
    observation)."""
    return [load_group(vehicles_entry(entry, "inference.partners")[0], config, device, "inference.partners")[0]
            for entry in config.inference.partners]


def with_partners(model, config: OptimaConfig, device="cpu"):
    """(policies, groups) of the scenes `config` trains in, for evaluating `model` there: `model` alone and no
    groups, or with inference.partners the list [model, partner, ...] and config.policy_groups (the learning
    group first), as `evaluate` takes them."""
    if not config.inference.partners:
        return model, ()
    return [model, *load_partners(config, device)], config.policy_groups
