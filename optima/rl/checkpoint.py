"""Checkpoints without pickle: every module's and optimizer's tensors in safetensors, the rest in JSON.

A checkpoint is a folder `update-<version>/` (the run's history) or `resume-<version>/` (the newest state, which
the learner writes before it publishes that version; only the newest is kept) with `model.safetensors` (tensors
named `<module>.<param>`), `optimizer.safetensors` (`<optimizer>.<index>.<state>`) and `meta.json` (version,
algorithm, policy spec, the resolved config, optimizer scalars, the sha256 of both tensor files, checked on every
load), written to a temporary folder and renamed into place (atomic); `latest` names the newest. Any
algorithm's checkpoint holds a module named `policy`: what inference serves.
`published.json` beside them notes the newest version the learner published: should a version ever be published
past the newest checkpoint, the resumed learner numbers its policies past it (so no version number names two
different policies) and counts the updates between as lost.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors.torch import load as load_safetensors
from safetensors.torch import save_file
from torch import nn

from optima.files import write_atomic

PUBLISHED = "published.json"
TENSOR_FILES = ("model.safetensors", "optimizer.safetensors")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used; the message says which and why."""


@dataclass
class State:
    """A learner's tensors and optimizer scalars, copied: written on another thread while training goes on."""
    model: dict[str, torch.Tensor]
    optimizer: dict[str, torch.Tensor]
    scalars: dict
    modules: list[str]


def capture(modules: dict[str, nn.Module], optimizers: dict[str, torch.optim.Optimizer]) -> State:
    model = {f"{name}.{k}": v.detach().to("cpu", copy=True).contiguous() for name, m in modules.items()
             for k, v in m.state_dict().items()}
    tensors, scalars = {}, {}
    for name, optimizer in optimizers.items():
        t, s = _flatten_optimizer(optimizer)
        tensors.update({f"{name}.{k}": v for k, v in t.items()})
        scalars[name] = s
    return State(model, tensors, scalars, sorted(modules))


def write_checkpoint(directory: Path, state: State, version: int, extra: dict, kind: str = "update") -> Path:
    """`state` as the folder `<kind>-<version>` (kind update: the run's history; resume: kept until a newer
    checkpoint replaces it), renamed into place, then named by `latest`; older resume folders are removed."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    final = directory / f"{kind}-{version:07d}"
    tmp = directory / f".tmp-{version:07d}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    save_file(state.model, tmp / "model.safetensors")
    save_file(state.optimizer, tmp / "optimizer.safetensors")
    digests = {name: hashlib.sha256((tmp / name).read_bytes()).hexdigest() for name in TENSOR_FILES}
    meta = {"version": version, "modules": state.modules, "optimizers": state.scalars, "sha256": digests, **extra}
    (tmp / "meta.json").write_text(json.dumps(meta, indent=2))
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    write_atomic(directory / "latest", final.name)
    for old in directory.glob("resume-*"):
        if old != final:
            shutil.rmtree(old, ignore_errors=True)
    return final


def save_checkpoint(directory: Path, modules: dict[str, nn.Module], optimizers: dict[str, torch.optim.Optimizer],
                    version: int, extra: dict) -> Path:
    return write_checkpoint(directory, capture(modules, optimizers), version, extra)


def record_published(directory: Path, version: int, updates_lost: int) -> None:
    """Note the newest policy version published and the updates lost to restarts so far (atomic; written before
    each publish, so a restarted learner knows which versions exist beyond its newest checkpoint)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    write_atomic(directory / PUBLISHED, json.dumps({"version": int(version), "updates_lost": int(updates_lost)}))


def read_published(directory: Path) -> dict[str, int]:
    """What `record_published` last wrote; zeros when nothing was published (or the note is unreadable)."""
    try:
        saved = json.loads((Path(directory) / PUBLISHED).read_text())
        return {"version": int(saved["version"]), "updates_lost": int(saved["updates_lost"])}
    except (OSError, ValueError, KeyError, TypeError):
        return {"version": 0, "updates_lost": 0}


def latest_checkpoint(directory: Path) -> Path | None:
    """The checkpoint `latest` names; None when there is none yet; CheckpointError when it names nothing."""
    pointer = Path(directory) / "latest"
    if not pointer.exists():
        return None
    name = pointer.read_text().strip()
    path = Path(directory) / name
    if not name or "/" in name or not (path / "meta.json").exists():
        raise CheckpointError(f"{pointer} names {name!r}, which is not a checkpoint there (dangling pointer)")
    return path


def resolve_checkpoint(path: Path) -> Path:
    """A checkpoint folder, a checkpoints folder (its latest) or a run folder (its checkpoints' latest)."""
    path = Path(path)
    for candidate in (path, path / "checkpoints"):
        if (candidate / "meta.json").exists():
            return candidate
        found = latest_checkpoint(candidate)
        if found is not None:
            return found
    raise CheckpointError(f"no checkpoint at {path} (expected a run, checkpoints or update-N folder)")


def read_meta(path: Path) -> dict:
    path = resolve_checkpoint(path)
    try:
        meta = json.loads((path / "meta.json").read_text())
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{path}/meta.json is unreadable ({exc})") from None
    if not isinstance(meta, dict) or not isinstance(meta.get("version"), int) or meta["version"] < 0:
        raise CheckpointError(f"{path}/meta.json is not a checkpoint's meta (no non-negative integer version)")
    return meta


def load_tensors(path: Path, filename: str, meta: dict,
                 device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
    """The tensors of one file of checkpoint `path`, after checking its sha256 against the one in `meta`."""
    digests = meta.get("sha256")
    expected = digests.get(filename) if isinstance(digests, dict) else None
    if not isinstance(expected, str):
        raise CheckpointError(f"{path}/meta.json has no sha256 of {filename} (not written by this optima, or "
                              "edited); refusing to load unverified tensors")
    try:
        data = (path / filename).read_bytes()
    except OSError as exc:
        raise CheckpointError(f"{path}/{filename} is unreadable ({exc.strerror})") from None
    if hashlib.sha256(data).hexdigest() != expected:
        raise CheckpointError(f"{path}/{filename} is damaged: its sha256 does not match meta.json "
                              f"({len(data)} bytes)")
    try:
        tensors = load_safetensors(data)
    except Exception as exc:  # safetensors raises its own error types for damaged bytes
        raise CheckpointError(f"{path}/{filename} is not safetensors ({exc})") from None
    return {k: v.to(device) for k, v in tensors.items()}


def load_module(module: nn.Module, state: dict[str, torch.Tensor], where: str) -> None:
    """load_state_dict, with a mismatch as one line naming the checkpoint and the first differing tensor. A
    module's `added_state` (buffers added since earlier checkpoints, whose initial value is what those meant)
    may be absent: it keeps that value."""
    own = module.state_dict()
    added = set(getattr(module, "added_state", ()))
    missing, extra = sorted(set(own) - set(state) - added), sorted(set(state) - set(own))
    if missing or extra:
        raise CheckpointError(f"{where} does not fit this model: missing {missing[:3]}, unexpected {extra[:3]} "
                              "(another architecture; the run's own config.yaml has the one it was trained with)")
    for key, value in state.items():
        if value.shape != own[key].shape:
            raise CheckpointError(f"{where} does not fit this model: {key} is {tuple(value.shape)}, the model's "
                                  f"is {tuple(own[key].shape)} (another architecture)")
    module.load_state_dict({**{k: own[k] for k in added}, **state})


def module_state(path: Path, name: str, device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
    """The saved state dict of module `name`."""
    path = resolve_checkpoint(path)
    return _module_of(load_tensors(path, "model.safetensors", read_meta(path), device), name, path)


def _module_of(tensors: dict[str, torch.Tensor], name: str, path: Path) -> dict[str, torch.Tensor]:
    """Module `name`'s state from a checkpoint's model tensors (named `<module>.<param>`)."""
    prefix = f"{name}."
    state = {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}
    if not state:
        raise CheckpointError(f"{path} holds no module {name!r}")
    return state


def load_networks(path: Path, modules: dict[str, nn.Module], device: torch.device | str = "cpu") -> dict:
    """Load every module saved in the checkpoint at `path` (a checkpoint, checkpoints or run folder) into the
    given ones, each checked against its shapes; returns the meta. Optimizer state is not read."""
    path = resolve_checkpoint(path)
    meta = read_meta(path)
    model = load_tensors(path, "model.safetensors", meta, device)  # read and verified once for every module
    for name, module in modules.items():
        load_module(module, _module_of(model, name, path), f"{path} ({name})")
    return meta


def restore(path: Path, modules: dict[str, nn.Module], optimizers: dict[str, torch.optim.Optimizer],
            device: torch.device | str = "cpu") -> dict:
    """Load every module and optimizer saved in `path` into the given ones; returns the meta."""
    path = resolve_checkpoint(path)
    meta = load_networks(path, modules, device)
    tensors = load_tensors(path, "optimizer.safetensors", meta, device)
    try:
        _load_optimizers(optimizers, tensors, meta)
    except (KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: optimizer state does not fit ({type(exc).__name__}: {exc})") from None
    return meta


def _load_optimizers(optimizers: dict[str, torch.optim.Optimizer], tensors: dict, meta: dict) -> None:
    for name, optimizer in optimizers.items():
        prefix = f"{name}."
        state: dict = {}
        for key, value in tensors.items():
            if key.startswith(prefix):
                index, field = key[len(prefix):].split(".", 1)
                state.setdefault(int(index), {})[field] = value
        scalars = meta["optimizers"][name]
        for index, values in scalars["state"].items():
            for field, v in values.items():
                state.setdefault(int(index), {})[field] = torch.tensor(v) if field == "step" else v
        optimizer.load_state_dict({"state": state, "param_groups": scalars["param_groups"]})


def _flatten_optimizer(optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    sd = optimizer.state_dict()
    tensors, scalar_state = {}, {}
    for index, values in sd["state"].items():
        for name, v in values.items():
            if torch.is_tensor(v) and (v.dim() > 0 or name != "step"):
                tensors[f"{index}.{name}"] = v.detach().to("cpu", copy=True).contiguous()  # a copy: Adam steps on
            else:
                scalar_state.setdefault(str(index), {})[name] = float(v)
    return tensors, {"state": scalar_state, "param_groups": sd["param_groups"]}
