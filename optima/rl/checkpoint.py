"""Checkpoints without pickle: tensors (model and Adam state) in safetensors, the rest in JSON.

A checkpoint is a folder `update-<version>/` with `model.safetensors`, `optimizer.safetensors` and
`meta.json`, written to a temporary folder and renamed into place (atomic); `latest` names the newest.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import asdict
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from optima.rl.model import ActorCritic, PolicySpec


def save_checkpoint(directory: Path, model: ActorCritic, optimizer: torch.optim.Optimizer, version: int,
                    extra: dict) -> Path:
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    final = directory / f"update-{version:07d}"
    tmp = directory / f".tmp-{version:07d}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    save_file({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}, tmp / "model.safetensors")
    tensors, scalars = _flatten_optimizer(optimizer)
    save_file(tensors, tmp / "optimizer.safetensors")
    meta = {"version": version, "spec": asdict(model.spec), "optimizer": scalars, **extra}
    (tmp / "meta.json").write_text(json.dumps(meta, indent=2))
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    latest_tmp = directory / ".latest.tmp"
    latest_tmp.write_text(final.name)
    os.replace(latest_tmp, directory / "latest")
    return final


def latest_checkpoint(directory: Path) -> Path | None:
    pointer = Path(directory) / "latest"
    if not pointer.exists():
        return None
    path = Path(directory) / pointer.read_text().strip()
    return path if path.exists() else None


def resolve_checkpoint(path: Path) -> Path:
    """A checkpoint folder, a checkpoints folder (its latest) or a run folder (its checkpoints' latest)."""
    path = Path(path)
    for candidate in (path, path / "checkpoints"):
        if (candidate / "meta.json").exists():
            return candidate
        found = latest_checkpoint(candidate)
        if found is not None:
            return found
    raise FileNotFoundError(f"no checkpoint at {path}")


def load_model(path: Path, device: torch.device | str = "cpu") -> tuple[ActorCritic, dict]:
    path = resolve_checkpoint(path)
    meta = json.loads((path / "meta.json").read_text())
    spec = meta["spec"]
    model = ActorCritic(PolicySpec(**{**spec, "hidden": tuple(spec["hidden"])})).to(device)
    model.load_state_dict(load_file(path / "model.safetensors", device=str(device)))
    return model, meta


def load_optimizer(path: Path, optimizer: torch.optim.Optimizer, device: torch.device | str = "cpu") -> None:
    path = resolve_checkpoint(path)
    meta = json.loads((path / "meta.json").read_text())
    tensors = load_file(path / "optimizer.safetensors", device=str(device))
    scalars = meta["optimizer"]
    state = {}
    for key, value in tensors.items():
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    for index, values in scalars["state"].items():
        for name, v in values.items():
            state.setdefault(int(index), {})[name] = torch.tensor(v) if name == "step" else v
    optimizer.load_state_dict({"state": state, "param_groups": scalars["param_groups"]})


def _flatten_optimizer(optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    sd = optimizer.state_dict()
    tensors, scalar_state = {}, {}
    for index, values in sd["state"].items():
        for name, v in values.items():
            if torch.is_tensor(v) and (v.dim() > 0 or name != "step"):
                tensors[f"{index}.{name}"] = v.detach().cpu().contiguous()
            else:
                scalar_state.setdefault(str(index), {})[name] = float(v)
    return tensors, {"state": scalar_state, "param_groups": sd["param_groups"]}
