"""Encoding and checked decoding of the wire messages; tensors as dtype + shape + raw bytes."""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections import Counter
from typing import TypeVar

import numpy as np
from google.protobuf.message import DecodeError, Message

from optima.v1 import common_pb2, messages_pb2
from optima.wire.keys import AUTHORS

SCHEMA_VERSION = 3  # 2: named-tensor records (algorithm schemas), BufferFlow; 3: only active agents' data
M = TypeVar("M", bound=Message)
log = logging.getLogger("optima.wire")

_TO_PROTO = {np.dtype(np.float32): common_pb2.DTYPE_FLOAT32, np.dtype(np.float64): common_pb2.DTYPE_FLOAT64,
             np.dtype(np.int64): common_pb2.DTYPE_INT64, np.dtype(np.int32): common_pb2.DTYPE_INT32,
             np.dtype(np.bool_): common_pb2.DTYPE_BOOL, np.dtype(np.uint8): common_pb2.DTYPE_UINT8}
_FROM_PROTO = {v: k.newbyteorder("<") if k.itemsize > 1 else k for k, v in _TO_PROTO.items()}


class WireError(ValueError):
    """A received message that must be dropped; `reason` names why (a metric label)."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


def tensor(array: np.ndarray) -> common_pb2.Tensor:
    a = np.ascontiguousarray(array)
    if a.dtype not in _TO_PROTO:
        raise TypeError(f"no wire dtype for {a.dtype}")
    return common_pb2.Tensor(dtype=_TO_PROTO[a.dtype], shape=a.shape, data=a.astype(a.dtype.newbyteorder("<"),
                                                                                    copy=False).tobytes())


def array(t: common_pb2.Tensor, name: str = "tensor", dtype=None, ndim: int | None = None) -> np.ndarray:
    """Decode a Tensor, checking dtype, rank and byte count (raises WireError)."""
    if t.dtype not in _FROM_PROTO:
        raise WireError("malformed", f"{name}: unknown dtype {t.dtype}")
    dt = _FROM_PROTO[t.dtype]
    if dtype is not None and dt != np.dtype(dtype):
        raise WireError("malformed", f"{name}: expected {np.dtype(dtype)}, got {dt}")
    shape = tuple(t.shape)
    if ndim is not None and len(shape) != ndim:
        raise WireError("malformed", f"{name}: expected {ndim} dimensions, got shape {shape}")
    count = 1
    for s in shape:  # Python integers: a forged shape cannot overflow into a passing byte count
        count *= s
    if any(s < 0 for s in shape) or count * dt.itemsize != len(t.data):
        raise WireError("malformed", f"{name}: {len(t.data)} bytes do not fit shape {shape} of {dt}")
    return np.frombuffer(t.data, dtype=dt).reshape(shape)


class Sender:
    """Stamps headers for one service instance: schema version, identity, per-sender sequence numbers."""

    def __init__(self, service: str, run_id: str, instance: str | None = None):
        self.service, self.run_id = service, run_id
        self.instance = instance or f"{service}-{uuid.uuid4().hex[:8]}"
        self._sequence = 0
        self._lock = threading.Lock()

    def header(self) -> common_pb2.Header:
        with self._lock:
            seq, self._sequence = self._sequence, self._sequence + 1
        return common_pb2.Header(schema_version=SCHEMA_VERSION, service=self.service, instance=self.instance,
                                 run_id=self.run_id, sequence=seq, sent_unix_s=time.time())


def encode(message: Message, max_bytes: int) -> bytes:
    data = message.SerializeToString()
    if len(data) > max_bytes:
        raise ValueError(f"{type(message).__name__} of {len(data)} bytes exceeds transport.max_message_bytes="
                         f"{max_bytes}; lower the batch or segment size, or raise the limit")
    return data


def decode(cls: type[M], payload: bytes, max_bytes: int, run_id: str | None = None) -> M:
    """Parse and check a message; raises WireError('too_large' | 'malformed' | 'schema_version' | 'wrong_run' |
    'wrong_sender': a header naming a service the topology does not let author this message kind)."""
    if len(payload) > max_bytes:
        raise WireError("too_large", f"{cls.__name__} of {len(payload)} bytes > limit {max_bytes}")
    message = cls()
    try:
        message.ParseFromString(payload)
    except (DecodeError, RuntimeError, ValueError) as exc:
        raise WireError("malformed", f"{cls.__name__} does not parse ({exc})") from exc
    if not message.HasField("header"):
        raise WireError("malformed", f"{cls.__name__} has no header")
    if message.header.schema_version != SCHEMA_VERSION:
        raise WireError("schema_version", f"{cls.__name__} has schema version {message.header.schema_version}, "
                                          f"this build speaks {SCHEMA_VERSION}")
    if run_id is not None and message.header.run_id != run_id:
        raise WireError("wrong_run", f"{cls.__name__} from run {message.header.run_id!r}, expected {run_id!r}")
    authors = AUTHORS.get(cls.__name__)
    if authors is not None and message.header.service not in authors:
        raise WireError("wrong_sender", f"{cls.__name__} from a {message.header.service!r}; only "
                                        f"{sorted(authors)} send it")
    return message


MAX_VERSION = 2 ** 53  # versions also travel as float counters: beyond this they are not exact


RESYNC = 3  # versions in a row below a receiver's newest, each at or past the one before, that it follows


class VersionGate:
    """Policy versions come only from the learner and grow by one per update; a restarted learner goes on past
    every version it published. So a version may not jump more than `max_jump` past the newest one seen
    (transport.max_version_jump): such a message cannot have been produced, and is a rejection. The first
    version a receiver sees has no predecessor to bound it (only the learner may publish it: access control).

    One plausible message too far ahead (a forged one, within the jump) must not hold a receiver for good: when
    RESYNC versions in a row arrive below the newest, each at or past the previous one and within the jump of
    it, the stream the receiver follows is below what it took, and the gate re-synchronizes on it."""

    def __init__(self, max_jump: int, what: str):
        self.max_jump, self.what = max_jump, what
        self.newest: int | None = None
        self.resyncs = 0
        self._trail: int | None = None
        self._trail_length = 0

    def check(self, version: int) -> None:
        """Raises WireError('implausible_version') for a version that cannot come from the learner."""
        if not 0 <= version < MAX_VERSION:
            raise WireError("implausible_version", f"{self.what} version {version} is outside [0, 2^53)")
        if self.newest is not None and version > self.newest + self.max_jump:
            raise WireError("implausible_version", f"{self.what} version {version} jumps {version - self.newest} "
                                                   f"past {self.newest} (transport.max_version_jump="
                                                   f"{self.max_jump})")

    def _after(self, version: int) -> tuple[bool, int | None, int]:
        """(whether `version` becomes the newest, the trail and its length once it is recorded)."""
        if self.newest is None or version > self.newest:
            return True, None, 0
        if version == self.newest:
            return False, self._trail, self._trail_length
        follows = self._trail is not None and self._trail <= version <= self._trail + self.max_jump
        length = self._trail_length + 1 if follows else 1
        return (True, None, 0) if length >= RESYNC else (False, version, length)

    def takes(self, version: int) -> bool:
        """Whether accept(version) would make it the newest (nothing recorded): a receiver can skip work."""
        return self._after(version)[0]

    def accept(self, version: int) -> bool:
        """Record a checked version; True when it is now the newest (the receiver takes it), by being past the
        newest or by completing a re-synchronization."""
        taken, self._trail, self._trail_length = self._after(version)
        if taken:
            self.resyncs += self.newest is not None and version <= self.newest
            self.newest = version
        return taken

    def admit(self, version: int) -> bool:
        """check, then accept: for receivers that take every plausible version."""
        self.check(version)
        return self.accept(version)


class Rejections:
    """Counts dropped messages per (kind, reason); logs the first of each, then keeps serving."""

    def __init__(self, service: str, on_reject=None):
        self.service = service
        self.counts: Counter[tuple[str, str]] = Counter()
        self._on_reject = on_reject
        self._lock = threading.Lock()

    def record(self, kind: str, error: WireError) -> None:
        with self._lock:
            self.counts[kind, error.reason] += 1
            first = self.counts[kind, error.reason] == 1
        if first:
            log.warning("%s dropped a %s message (%s); counting further ones silently", self.service, kind, error)
        if self._on_reject is not None:
            self._on_reject(kind, error.reason)

    @property
    def total(self) -> int:
        with self._lock:
            return sum(self.counts.values())


__all__ = ["SCHEMA_VERSION", "MAX_VERSION", "VersionGate", "WireError", "Sender", "Rejections", "tensor", "array",
           "encode", "decode", "messages_pb2", "common_pb2"]
