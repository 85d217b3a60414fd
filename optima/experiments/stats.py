"""Decisions over seeds: each metric's mean with a 95 % bootstrap confidence interval, and whether two variants
differ (the bootstrap interval of the difference of their means excludes zero). scipy.stats.bootstrap does
the resampling; the percentile method, because BCa's jackknife degenerates at the 3-5 seeds a run has.

With n seeds the percentile interval of a mean lies within the seeds' range and is narrower than a t interval:
it undercovers at n = 3. It is a screen, reported with its seed count; a difference it calls is one to confirm
on more seeds, never the last word.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
RESAMPLES = 10_000


def _finite(values) -> np.ndarray:
    a = np.asarray(list(values), dtype=float)
    return a[np.isfinite(a)]


def interval(values, confidence: float = CONFIDENCE, seed: int = 0) -> dict[str, float]:
    """{mean, low, high, seeds} over the finite values; low and high NaN below two values, equal to the mean
    when every value is the same."""
    a = _finite(values)
    if a.size == 0:
        return {"mean": math.nan, "low": math.nan, "high": math.nan, "seeds": 0}
    mean = float(a.mean())
    if a.size < 2:
        return {"mean": mean, "low": math.nan, "high": math.nan, "seeds": 1}
    if np.all(a == a[0]):
        return {"mean": mean, "low": mean, "high": mean, "seeds": int(a.size)}
    res = stats.bootstrap((a,), np.mean, confidence_level=confidence, n_resamples=RESAMPLES, method="percentile",
                          rng=np.random.default_rng(seed))
    ci = res.confidence_interval
    return {"mean": mean, "low": float(ci.low), "high": float(ci.high), "seeds": int(a.size)}


def difference(baseline, variant, confidence: float = CONFIDENCE, seed: int = 0) -> dict[str, float | str]:
    """mean(variant) - mean(baseline) with its bootstrap interval (seeds resampled within each group) and a
    verdict: "higher" or "lower" when the interval excludes zero, "no difference" when it does not, "too few
    seeds" below two in either group."""
    a, b = _finite(baseline), _finite(variant)
    delta = float(b.mean() - a.mean()) if a.size and b.size else math.nan
    if a.size < 2 or b.size < 2:
        return {"difference": delta, "low": math.nan, "high": math.nan, "verdict": "too few seeds"}
    if np.all(a == a[0]) and np.all(b == b[0]):
        low = high = delta
    else:
        res = stats.bootstrap((a, b), lambda x, y, axis=-1: np.mean(y, axis=axis) - np.mean(x, axis=axis),
                              confidence_level=confidence, n_resamples=RESAMPLES, method="percentile",
                              rng=np.random.default_rng(seed))
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    verdict = "higher" if low > 0 else "lower" if high < 0 else "no difference"
    return {"difference": delta, "low": low, "high": high, "verdict": verdict}


def fmt(value: float) -> str:
    """A table's number: thousands grouped, one decimal from 100, two below; '–' for NaN."""
    if value != value:
        return "–"
    if abs(value) >= 1000:
        return f"{value:,.0f}"
    return f"{value:.1f}" if abs(value) >= 100 else f"{value:.2f}"


def cell(summary: dict[str, float]) -> str:
    """'mean [low, high]' of an `interval` (the 95 % interval over seeds), the mean alone for one seed."""
    if summary["mean"] != summary["mean"]:
        return "–"
    bounds = f" [{fmt(summary['low'])}, {fmt(summary['high'])}]" if summary["low"] == summary["low"] else ""
    return fmt(summary["mean"]) + bounds
