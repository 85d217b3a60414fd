"""The buffer's journal: every segment its store holds, kept on disk until the store lets go of it (served,
discarded as stale, evicted from replay), so the buffer that follows a killed one stores it again.

Files under `<runs_dir>/<run>/buffer/journal/`, in pairs named by their first tag: `<first>.seg` holds
records (tag u64, length u32, the segment message as received) and `<first>.rel` records (tag u64, count
u16, count x vehicle column u16) of units the store released. A pair is deleted once every unit stored from
it is released; a new pair starts past `rotate_bytes`. Both are written with os.write: the data is in the
kernel's page cache when the call returns, so it outlives a kill -9 of the buffer (not a host crash). A
record torn by a kill in mid-write can only be the last of its file, and is ignored.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SEGMENT = struct.Struct("<QI")
RELEASE = struct.Struct("<QH")
ROTATE_BYTES = 64 << 20


@dataclass
class Recovered:
    """A segment an earlier buffer stored, with the vehicle columns its store had already released."""

    tag: int
    payload: bytes
    released: np.ndarray


def read_segments(path: Path) -> list[tuple[int, bytes]]:
    data, records, at = path.read_bytes(), [], 0
    while at + SEGMENT.size <= len(data):
        tag, length = SEGMENT.unpack_from(data, at)
        if at + SEGMENT.size + length > len(data):
            break  # torn by a kill mid-write
        records.append((tag, data[at + SEGMENT.size:at + SEGMENT.size + length]))
        at += SEGMENT.size + length
    return records


def read_releases(path: Path) -> dict[int, list[int]]:
    released: dict[int, list[int]] = {}
    data, at = (path.read_bytes() if path.exists() else b""), 0
    while at + RELEASE.size <= len(data):
        tag, count = RELEASE.unpack_from(data, at)
        end = at + RELEASE.size + 2 * count
        if end > len(data):
            break
        released.setdefault(tag, []).extend(np.frombuffer(data, "<u2", count, at + RELEASE.size).tolist())
        at = end
    return released


class Journal:
    """Append a segment before the store takes it (`append`, then `hold` with the units the store made of it);
    `release` each unit the store lets go of. `recover` reads what earlier buffers of the run left."""

    def __init__(self, folder: Path, rotate_bytes: int = ROTATE_BYTES):
        self.folder, self.rotate_bytes = folder, rotate_bytes
        folder.mkdir(parents=True, exist_ok=True)
        self.next_tag = 0
        self.current: int | None = None  # the pair appended to
        self.size = 0
        self.units: dict[int, int] = {}  # tag -> units the store holds of it
        self.pair_of: dict[int, int] = {}  # tag -> its pair
        self.open_units: dict[int, int] = {}  # pair -> units the store holds of it
        self.fds: dict[tuple[int, str], int] = {}

    def recover(self) -> list[Recovered]:
        """What earlier buffers stored and did not release, in the order they stored it. Their pairs stay until
        what is stored again from them (`hold`) is released; call `recovered()` once that is done."""
        found = []
        for seg in sorted(self.folder.glob("*.seg"), key=lambda p: int(p.stem)):
            pair = int(seg.stem)
            self.open_units.setdefault(pair, 0)
            released = read_releases(seg.with_suffix(".rel"))
            for tag, payload in read_segments(seg):
                self.next_tag = max(self.next_tag, tag + 1)
                self.pair_of[tag] = pair
                found.append(Recovered(tag, payload, np.array(released.get(tag, []), dtype=np.int64)))
        return found

    def recovered(self) -> None:
        """After the recovered segments were stored again: pairs that hold nothing the store keeps go."""
        for pair in [p for p, units in self.open_units.items() if units == 0]:
            self._delete(pair)
        self.pair_of = {tag: pair for tag, pair in self.pair_of.items() if tag in self.units}

    def append(self, payload: bytes) -> int:
        if self.current is None or self.size >= self.rotate_bytes:
            self._rotate()
        tag, self.next_tag = self.next_tag, self.next_tag + 1
        os.write(self._fd(self.current, "seg"), SEGMENT.pack(tag, len(payload)) + payload)
        self.size += SEGMENT.size + len(payload)
        self.pair_of[tag] = self.current
        return tag

    def hold(self, tag: int, units: int) -> None:
        """The store made `units` units of segment `tag` (none: nothing of it to keep)."""
        if units:
            self.units[tag] = units
            self.open_units[self.pair_of[tag]] += units
        else:
            self.pair_of.pop(tag, None)

    def release(self, tag: int, columns: np.ndarray) -> None:
        pair = self.pair_of[tag]
        os.write(self._fd(pair, "rel"), RELEASE.pack(tag, len(columns)) + np.asarray(columns, "<u2").tobytes())
        self.units[tag] -= 1
        if not self.units[tag]:
            del self.units[tag], self.pair_of[tag]
        self.open_units[pair] -= 1
        if not self.open_units[pair] and pair != self.current:
            self._delete(pair)

    @property
    def pairs(self) -> int:
        return len(self.open_units)

    def close(self, keep: bool) -> None:
        """keep: leave what is held for the run's next buffer; else (the run is ending) delete everything."""
        for fd in self.fds.values():
            os.close(fd)
        self.fds.clear()
        if not keep:
            for pair in list(self.open_units):
                self._delete(pair)

    def _rotate(self) -> None:
        old, self.current, self.size = self.current, self.next_tag, 0
        self.open_units[self.current] = 0
        self._fd(self.current, "seg")
        if old is not None and not self.open_units.get(old):
            self._delete(old)

    def _fd(self, pair: int, kind: str) -> int:
        if (pair, kind) not in self.fds:
            self.fds[pair, kind] = os.open(self.folder / f"{pair:012d}.{kind}",
                                           os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
        return self.fds[pair, kind]

    def _delete(self, pair: int) -> None:
        for kind in ("seg", "rel"):
            fd = self.fds.pop((pair, kind), None)
            if fd is not None:
                os.close(fd)
            (self.folder / f"{pair:012d}.{kind}").unlink(missing_ok=True)
        self.open_units.pop(pair, None)
