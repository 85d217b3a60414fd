"""Running statistics for central reward and advantage normalization (merged over all actors)."""

from __future__ import annotations

import numpy as np

from optima.rl.gae import running_sums


class RunningMeanStd:
    """Parallel-merge running mean and variance (Chan et al.), float64."""

    def __init__(self, epsilon: float = 1e-4):
        self.mean, self.var, self.count = 0.0, 1.0, epsilon

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64).ravel()
        if x.size == 0:
            return
        batch_mean, batch_var, n = float(x.mean()), float(x.var()), x.size
        delta, total = batch_mean - self.mean, self.count + n
        self.mean += delta * n / total
        m2 = self.var * self.count + batch_var * n + delta * delta * self.count * n / total
        self.var, self.count = m2 / total, total

    @property
    def std(self) -> float:
        return float(np.sqrt(self.var + 1e-8))

    def state(self) -> dict[str, float]:
        return {"mean": self.mean, "var": self.var, "count": self.count}

    def load(self, state: dict[str, float]) -> None:
        self.mean, self.var, self.count = float(state["mean"]), float(state["var"]), float(state["count"])


class RewardScaler:
    """Divides rewards by the running std of discounted returns, one return stream per agent slot."""

    def __init__(self, gamma: float):
        self.gamma = gamma
        self.stats = RunningMeanStd()
        self._returns: dict[tuple, np.ndarray] = {}

    def scale(self, stream: tuple, reward: np.ndarray, done: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """reward, done, mask [T, N] of one stream of segments (in order); returns scaled rewards."""
        returns, self._returns[stream] = running_sums(reward, mask, done, self._returns.get(
            stream, np.zeros(reward.shape[1])), self.gamma)
        self.stats.update(returns[mask])
        return (reward / self.stats.std).astype(np.float32)
