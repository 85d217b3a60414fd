"""Generalized advantage estimation over [T, N] agent streams with done and activity masks."""

from __future__ import annotations

import numpy as np
from numba import njit


def gae(reward, value, done, mask, bootstrap_value, gamma: float, lam: float):
    """Advantages and returns, [T, N] each (float32).

    `done[t]`: the agent's episode ended at step t (no bootstrap past it); `mask[t]`: the agent acted at t
    (inactive steps get 0 and cut the recursion). After the last step the stream continues from
    `bootstrap_value` unless it is done. Compiled (the buffer runs it on every segment, twice for PPO's
    reward and cost), and pinned to `gae_reference` by a test.
    """
    value = np.ascontiguousarray(value, np.float64)
    mask = np.ascontiguousarray(mask, bool)
    advantage = np.zeros(value.shape)
    _gae(np.ascontiguousarray(reward, np.float64), value, np.ascontiguousarray(done, bool), mask,
         np.ascontiguousarray(bootstrap_value, np.float64), float(gamma), float(lam), advantage)
    returns = np.where(mask, advantage + value, 0.0)
    return advantage.astype(np.float32), returns.astype(np.float32)


@njit(cache=True)
def _gae(reward, value, done, mask, bootstrap, gamma, lam, advantage):
    steps, agents = reward.shape
    for i in range(agents):
        next_value, next_advantage = bootstrap[i], 0.0
        for t in range(steps - 1, -1, -1):
            if mask[t, i]:
                cont = 0.0 if done[t, i] else 1.0
                delta = reward[t, i] + gamma * next_value * cont - value[t, i]
                next_advantage = delta + gamma * lam * cont * next_advantage
                next_value = value[t, i]
                advantage[t, i] = next_advantage
            else:
                next_value, next_advantage = 0.0, 0.0


def running_sums(x, mask, reset, start, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Per agent slot, s <- gamma s + x[t] at the steps it acted (`mask`), then s <- 0 after a `reset` step:
    the sum after each acted step ([T, N], 0 elsewhere) and the sums after the last step ([N], where the next
    segment of the stream starts). The running discounted return of reward scaling (gamma) and the per-episode
    cost sums (gamma 1), compiled; pinned to `running_sums_reference` by a test."""
    out = np.zeros(np.shape(x))
    end = np.array(start, np.float64)
    _running_sums(np.ascontiguousarray(x, np.float64), np.ascontiguousarray(mask, bool),
                  np.ascontiguousarray(reset, bool), end, float(gamma), out)
    return out, end


@njit(cache=True)
def _running_sums(x, mask, reset, s, gamma, out):
    steps, agents = x.shape
    for t in range(steps):
        for i in range(agents):
            if mask[t, i]:
                s[i] = s[i] * gamma + x[t, i]
                out[t, i] = s[i]
            if reset[t, i]:
                s[i] = 0.0


def running_sums_reference(x, mask, reset, start, gamma: float):
    """The same, one step of all slots at a time with numpy (the loop it replaced)."""
    s, out = np.array(start, np.float64), np.zeros(np.shape(x))
    for t in range(np.shape(x)[0]):
        s = np.where(mask[t], s * gamma + x[t], s)
        out[t] = np.where(mask[t], s, 0.0)
        s = np.where(reset[t], 0.0, s)
    return out, s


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
