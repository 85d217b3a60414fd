"""The one Zenoh key space of OPTIMA. No service spells a key expression itself."""

from __future__ import annotations

import re
from dataclasses import dataclass

_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
SERVICES = ("actor", "inference", "buffer", "learner", "launcher")


@dataclass(frozen=True)
class KeySpace:
    """Keys of one training run: `optima/<run>/...`."""

    run: str

    def __post_init__(self) -> None:
        if not _NAME.match(self.run):
            raise ValueError(f"run id {self.run!r} must match [A-Za-z0-9_-]+ (it becomes a key chunk)")

    @property
    def root(self) -> str:
        return f"optima/{self.run}"

    def infer(self, replica: int) -> str:
        """Queryable of inference replica `replica`: ObservationBatch -> ActionReply."""
        return f"{self.root}/infer/{replica}"

    @property
    def segments(self) -> str:
        """Actors publish TrajectorySegments here (reliable, congestion control BLOCK)."""
        return f"{self.root}/segments"

    def batch(self, rank: int) -> str:
        """Learner `rank` asks the buffer for its share of a TrainingBatch here."""
        return f"{self.root}/batch/{rank}"

    @property
    def batch_any(self) -> str:
        return f"{self.root}/batch/*"

    @property
    def weights(self) -> str:
        """WeightsBlob of each new version (pub/sub)."""
        return f"{self.root}/weights/blob"

    @property
    def weights_latest(self) -> str:
        """Queryable: the latest WeightsBlob, for services that start after it was published."""
        return f"{self.root}/weights/latest"

    @property
    def weights_announce(self) -> str:
        return f"{self.root}/weights/announce"

    @property
    def episode_metrics(self) -> str:
        return f"{self.root}/metrics/episode"

    def status(self, service: str, instance: str) -> str:
        return f"{self.root}/status/{_check(service)}/{instance}"

    def status_of(self, service: str = "*") -> str:
        return f"{self.root}/status/{service}/*"

    def alive(self, service: str, index: int, instance: str) -> str:
        """Liveliness token of one service instance (index = replica, rank or actor number)."""
        return f"{self.root}/alive/{_check(service)}/{index}/{instance}"

    def alive_of(self, service: str = "*") -> str:
        return f"{self.root}/alive/{service}/*/*"

    @staticmethod
    def instance_of(key: str) -> str:
        return str(key).rsplit("/", 1)[-1]

    @staticmethod
    def index_of(alive_key: str) -> int:
        """The replica/rank/actor index in a liveliness key."""
        return int(str(alive_key).rsplit("/", 2)[-2])


def _check(service: str) -> str:
    if service not in SERVICES:
        raise ValueError(f"unknown service {service!r} (known: {SERVICES})")
    return service
