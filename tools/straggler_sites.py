"""Where a checkpoint's stragglers are: the vehicles still driving when the horizon ends (neither arrived nor off
the road), by zone (approach, box, exit arm), with their speed, the distance to the nearest other present vehicle
and whether it stands (below 0.1 m/s) for the last 100 steps. Deterministic actions (or --stochastic),
evaluation seeds from 2000, each environment's first episode only.
Usage: python tools/straggler_sites.py CHECKPOINT_DIR [EPISODES] [--stochastic]"""
import collections

import numpy as np
from episodes import ZONES, open_episodes, zone

from optima.rl.nets import act_on_arrays

checkpoint, episodes, stochastic, policy, config, env, res = open_episodes()
horizon, box = config.scenario.horizon, env.geo.box_half
standing = np.zeros(res.active.shape, int)  # consecutive steps below 0.1 m/s
finished = np.zeros(episodes, bool)  # every vehicle arrived or left before the horizon: no stragglers
for t in range(1, horizon):  # the horizon's own step resets the scenes: look one step before it
    out = act_on_arrays(policy, res.observation, res.neighbours, res.global_state, res.active,
                        deterministic=not stochastic)
    res = env.step(np.clip(out["action"], -1, 1))
    finished |= res.env_done
    standing = np.where(np.abs(env.state.speed) < 0.1, standing + 1, 0)
st = env.state
left = st.present & st.alive & ~finished[:, None]
by_zone, stood = collections.Counter(), collections.Counter()
speeds, gaps = collections.defaultdict(list), collections.defaultdict(list)
for e, i in zip(*np.nonzero(left)):
    z = zone(st.x[e, i], st.y[e, i], st.heading[e, i], box)
    by_zone[z] += 1
    stood[z] += int(standing[e, i] >= 100)
    speeds[z].append(st.speed[e, i])
    others = np.flatnonzero(st.present[e] & (np.arange(st.present.shape[1]) != i))
    if others.size:
        gaps[z].append(float(np.min(np.hypot(st.x[e, others] - st.x[e, i], st.y[e, others] - st.y[e, i]))))
total = int(left.sum())
print(f"{checkpoint}: {episodes} episodes ({'sampled' if stochastic else 'deterministic'} actions), "
      f"{total} vehicles still driving at step {horizon - 1} ({total / episodes:.2f} an episode, in "
      f"{int(left.any(axis=1).sum())} of the episodes)")
print(f"{'zone':<9} {'vehicles':>8} {'standing 100+ steps':>19} {'median m/s':>10} {'median gap m':>12}")
for z in ZONES:
    if by_zone[z]:
        print(f"{z:<9} {by_zone[z]:>8} {stood[z]:>19} {np.median(speeds[z]):>10.2f} {np.median(gaps[z]):>12.1f}")
