"""Generalized advantage estimation over [T, N] agent streams with done and activity masks."""

from __future__ import annotations

import numpy as np


def gae(reward, value, done, mask, bootstrap_value, gamma: float, lam: float):
    """Advantages and returns, [T, N] each (float32).

    `done[t]`: the agent's episode ended at step t (no bootstrap past it); `mask[t]`: the agent acted at t
    (inactive steps get 0 and cut the recursion). After the last step the stream continues from
    `bootstrap_value` unless it is done.
    """
    reward, value = np.asarray(reward, np.float64), np.asarray(value, np.float64)
    done, mask = np.asarray(done, bool), np.asarray(mask, bool)
    steps = reward.shape[0]
    advantage = np.zeros_like(reward)
    next_value = np.asarray(bootstrap_value, np.float64).copy()
    next_advantage = np.zeros_like(next_value)
    for t in range(steps - 1, -1, -1):
        cont = (~done[t]).astype(np.float64)
        delta = reward[t] + gamma * next_value * cont - value[t]
        adv = delta + gamma * lam * cont * next_advantage
        advantage[t] = np.where(mask[t], adv, 0.0)
        next_value = np.where(mask[t], value[t], 0.0)
        next_advantage = advantage[t]
    returns = np.where(mask, advantage + value, 0.0)
    return advantage.astype(np.float32), returns.astype(np.float32)


def gae_reference(reward, value, done, mask, bootstrap_value, gamma: float, lam: float):
    """The same, one agent and one step at a time: the slow reference the fast version is tested against."""
    steps, agents = np.shape(reward)
    advantage = np.zeros((steps, agents))
    for i in range(agents):
        for t in range(steps):
            if not mask[t][i]:
                continue
            total, discount = 0.0, 1.0
            for u in range(t, steps):
                nxt = bootstrap_value[i] if u == steps - 1 else (value[u + 1][i] if mask[u + 1][i] else 0.0)
                nxt = 0.0 if done[u][i] else nxt
                total += discount * (reward[u][i] + gamma * nxt - value[u][i])
                if done[u][i] or (u < steps - 1 and not mask[u + 1][i]):
                    break
                discount *= gamma * lam
            advantage[t, i] = total
    returns = np.where(mask, advantage + np.asarray(value), 0.0)
    return advantage, returns
