"""The buffer's critic: the values of queued segments, computed when the buffer serves them.

GAE needs each active step's value and the value after the segment's last step (the bootstrap); the clipped
value losses need them as their anchors. Computed at acting time they were 55-60 % of an inference replica's
forward, on the path every actor step waits on (docs/performance.md); here they are one batched pass over the
segments of a batch, with the newest weights the buffer has (no older than the behaviour policy's), beside the
learner's update. Only active rows are evaluated, as inference evaluates them (a CTCE pool reads the active
vehicles of its environment-step); inactive ones get 0, which GAE never reads.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from optima.algos.ppo.record import VALUES
from optima.rl.nets import Rows


class SegmentCritic:
    def __init__(self, policy: torch.nn.Module, refresh: Callable[[], bool] = lambda: True):
        """`policy`: PPO's policy, whose `values(rows)` are used; `refresh()` swaps the newest weights in and
        says whether there are any (the buffer's weights slot; a given policy always has them)."""
        self.policy, self.refresh = policy, refresh

    @property
    def ready(self) -> bool:
        return self.refresh()

    @torch.no_grad()
    def __call__(self, segments: list[dict]) -> list[dict[str, tuple[np.ndarray, np.ndarray]]]:
        """For each segment {"agent": {name: [H, N, ...]}, "env": {name: [H, ...]}, "tail": {name: [N, ...]}},
        {value name: ([H, N] at its steps, [N] after its last)}, all from one forward pass."""
        masks, observations, neighbours, states, env_rows = [], [], [], [], []
        offset = 0
        for seg in segments:
            agent, env, tail = seg["agent"], seg["env"], seg["tail"]
            mask = np.concatenate([agent["mask"], tail["mask"][None]]).astype(bool)  # [H + 1, N]
            steps, index = np.nonzero(mask)
            masks.append(mask)
            observations.append(np.concatenate([agent["observation"], tail["observation"][None]])[steps, index])
            neighbours.append(np.concatenate([agent["neighbours"], tail["neighbours"][None]])[steps, index])
            states.append(np.concatenate([env["global_state"], tail["global_state"][None]]))
            env_rows.append(offset + steps)
            offset += len(mask)
        count = sum(len(r) for r in env_rows)
        tensor = lambda parts, dtype: torch.as_tensor(np.concatenate(parts)).to(dtype)
        rows = Rows(tensor(observations, torch.float32), tensor(neighbours, torch.float32),
                    tensor(env_rows, torch.int64), torch.ones(count, dtype=torch.bool), tensor(states, torch.float32))
        values = [v.float().numpy() for v in self.policy.values(rows)] if count else [np.zeros(0, np.float32)] * 3
        out, start = [], 0
        for mask in masks:
            active = int(mask.sum())
            seg_out = {}
            for name, v in zip(VALUES, values):
                full = np.zeros(mask.shape, np.float32)
                full[mask] = v[start:start + active]
                seg_out[name] = (full[:-1], full[-1])
            out.append(seg_out)
            start += active
        return out
