"""Weights messages: the inference-side policy's tensors as safetensors bytes (never pickle), with a digest the
receiver checks before loading. Shared by the learner, inference and tests."""

from __future__ import annotations

import hashlib

from safetensors.torch import load as load_safetensors
from safetensors.torch import save as save_safetensors
from torch import nn

from optima.wire.codec import Sender, WireError, messages_pb2


def weights_to_bytes(model: nn.Module) -> bytes:
    return save_safetensors({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()})


def load_weights(model: nn.Module, blob: bytes) -> None:
    """Load safetensors bytes; a missing, extra or mis-shaped tensor is an error naming it (WireError)."""
    try:
        tensors = load_safetensors(blob)
    except Exception as exc:  # safetensors raises its own error types for damaged bytes
        raise WireError("malformed", f"weights are not safetensors ({exc})") from None
    own = model.state_dict()
    missing, extra = sorted(set(own) - set(tensors)), sorted(set(tensors) - set(own))
    if missing or extra:
        raise WireError("schema", f"weights do not fit the model: missing {missing}, unexpected {extra}")
    for name, t in tensors.items():
        if t.shape != own[name].shape or t.dtype != own[name].dtype:
            raise WireError("schema", f"weights: {name} is {t.dtype}{tuple(t.shape)}, the model expects "
                                      f"{own[name].dtype}{tuple(own[name].shape)}")
        if t.is_floating_point() and not t.isfinite().all():
            raise WireError("non_finite", f"weights: {name} has NaN or inf values")
    model.load_state_dict(tensors)


def check_digest(blob: messages_pb2.WeightsBlob) -> bytes:
    """The blob's bytes if their sha256 matches the one sent with them."""
    if hashlib.sha256(blob.safetensors).hexdigest() != blob.sha256:
        raise WireError("digest", f"weights of version {blob.version} do not match their sha256")
    return blob.safetensors


def weights_messages(policy: nn.Module, version: int, sender: Sender, algo: str):
    blob = weights_to_bytes(policy)
    return (messages_pb2.WeightsBlob(header=sender.header(), version=version, safetensors=blob,
                                     sha256=hashlib.sha256(blob).hexdigest(), algo=algo),
            messages_pb2.WeightsAnnouncement(header=sender.header(), version=version))
