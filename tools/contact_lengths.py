"""How long a checkpoint's contacts last: contact vehicle-steps and onsets per episode, the length of each
vehicle's uninterrupted contacts (median, 90th percentile, longest) and the share of contact-steps in contacts
longer than 50 steps. Deterministic actions, evaluation seeds from 2000, each environment's first episode.
Usage: python tools/contact_lengths.py CHECKPOINT_DIR [EPISODES]"""
import sys
from pathlib import Path

import numpy as np
import torch

from optima.policies import load_policy
from optima.rl.nets import act_on_arrays
from optima.sim.core import IntersectionVecEnv

checkpoint = Path(sys.argv[1])
episodes = int(sys.argv[2]) if len(sys.argv) > 2 else 10
torch.set_num_threads(1)
policy, _, config = load_policy(checkpoint)
env = IntersectionVecEnv(config.scenario, num_envs=episodes)
res = env.reset(seed=2000)
finished = np.zeros(episodes, bool)
touching = np.zeros(res.active.shape, bool)
length = np.zeros(res.active.shape, int)
lengths, onsets, steps = [], 0, 0
for _ in range(config.scenario.horizon):
    out = act_on_arrays(policy, res.observation, res.neighbours, res.global_state, res.active, deterministic=True)
    res = env.step(np.clip(out["action"], -1, 1))
    now = (res.events["crash"] > 0) & ~finished[:, None]
    onsets += int((now & ~touching).sum())
    steps += int(now.sum())
    length = np.where(now, length + 1, length)
    ended = touching & ~now
    lengths += list(length[ended])
    length[ended] = 0
    touching = now
    finished |= np.isin(np.arange(episodes), list(res.episode_metrics))
    if finished.all():
        break
lengths = np.array(lengths + list(length[length > 0]))
print(f"{episodes} episodes of {checkpoint}: {steps / episodes:.1f} contact vehicle-steps and {onsets / episodes:.1f} "
      f"onsets per episode")
if lengths.size:
    print(f"contact length: median {np.median(lengths):.0f}, 90th percentile {np.percentile(lengths, 90):.0f}, "
          f"longest {lengths.max()} steps; {lengths[lengths > 50].sum() / lengths.sum():.0%} of contact-steps in "
          "contacts longer than 50 steps")
