"""Training budgets: wall-clock time or samples consumed by the learners (`run.budget`, `--budget`)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from optima.configtools import ConfigError


def parse_duration(text: str) -> float:
    """'90s', '2m', '1.5h', '3600' -> seconds."""
    value = _duration(text)
    if value is None:
        raise ConfigError(f"budget {text!r} is not a duration like 90s, 2m or 1h")
    return _positive(text, value)


def _duration(text: str) -> float | None:
    units = {"s": 1.0, "m": 60.0, "h": 3600.0}
    t = str(text).strip().lower()
    try:
        return float(t[:-1]) * units[t[-1]] if t and t[-1] in units else float(t)
    except ValueError:
        return None


def _positive(text: str, value: float) -> float:
    if not 0 < value < math.inf:
        raise ConfigError(f"budget {text!r} must be positive and finite")
    return value


_SAMPLES = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:e[0-9]+)?)\s*([KMG])\s*(?:samples)?\s*$")
_SAMPLE_UNITS = {"K": 1e3, "M": 1e6, "G": 1e9}


@dataclass(frozen=True)
class Budget:
    """A training budget: wall-clock seconds (`90s`, `20m`, `1h`) or samples consumed by the learners
    (`500K`, `8M`, `1.5G`: upper-case K/M/G, optionally followed by `samples`). Samples make runs comparable
    on a shared machine whose speed drifts; time is what a person plans a day by."""

    seconds: float = math.inf
    samples: float = math.inf

    @property
    def in_samples(self) -> bool:
        return self.samples < math.inf

    def fraction(self, elapsed_s: float, samples: float) -> float:
        """How much of the budget is spent, in [0, 1] (the learning-rate schedule and the display use it)."""
        spent = samples / self.samples if self.in_samples else elapsed_s / self.seconds
        return min(1.0, max(0.0, spent))

    def describe(self) -> str:
        return f"{self.samples:,.0f} samples" if self.in_samples else f"{self.seconds / 60:g} minutes"


def schedule_fraction(budget: Budget, horizon: Budget | None, elapsed_s: float, samples: float) -> float:
    """How far the schedules (learning rate, the constraint's stages) are, in [0, 1]: the budget's fraction, or
    the horizon's (run.schedule) where that is spent first; past the horizon they stay at their end."""
    spent = budget.fraction(elapsed_s, samples)
    return spent if horizon is None else max(spent, horizon.fraction(elapsed_s, samples))


def parse_budget(text: str) -> Budget:
    """'8M' / '500K samples' -> a sample budget; anything parse_duration takes -> a time budget."""
    match = _SAMPLES.match(str(text))
    if match:
        return Budget(samples=_positive(text, float(match.group(1)) * _SAMPLE_UNITS[match.group(2)]))
    seconds = _duration(text)
    if seconds is None:
        raise ConfigError(f"budget {text!r} is neither a duration (90s, 20m, 1h) nor a number of samples "
                          "(500K, 8M: upper-case K, M or G)")
    return Budget(seconds=_positive(text, seconds))
