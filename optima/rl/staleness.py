"""The freshness rule of the buffer: data older than max_version_gap policy versions is discarded."""

from __future__ import annotations

import numpy as np


def version_gap(learner_version: int, step_versions: np.ndarray, mask: np.ndarray) -> float:
    """Mean gap between the learner's version and the versions that produced the active steps."""
    active = step_versions[mask] if mask.any() else step_versions
    return float(learner_version - active.mean()) if active.size else 0.0


def is_fresh(learner_version: int, step_versions: np.ndarray, mask: np.ndarray, max_gap: float) -> bool:
    return version_gap(learner_version, step_versions, mask) <= max_gap
