"""Where a checkpoint's vehicles leave the road: on the approach, in the intersection box or on the exit arm, by
turn, and whether a contact came in the 10 steps before; for the approach, when (step), how fast, and whether
reversing or to the left of the lane's centre. Deterministic actions, evaluation seeds from 2000, each
environment's first episode only.
Usage: python tools/exit_sites.py CHECKPOINT_DIR [EPISODES] [--stochastic]"""
import collections

import numpy as np
from episodes import ZONES, open_episodes, zone

from optima.rl.nets import act_on_arrays
from optima.sim.geometry import TURN_LEFT, TURN_RIGHT, TURN_STRAIGHT
from optima.sim.obs import EGO_FEATURES

TURNS = {TURN_LEFT: "left", TURN_STRAIGHT: "straight", TURN_RIGHT: "right"}
checkpoint, episodes, stochastic, policy, config, env, res = open_episodes()
box = env.geo.box_half
last_contact = np.full(res.active.shape, -99)
exits, arrivals, distance = collections.Counter(), collections.Counter(), collections.defaultdict(list)
after_contact = 0
approach = []  # (step, speed before the step, lateral offset from the lane centre in lane widths)
lateral = env.layout.ego.start + list(EGO_FEATURES).index("lateral_offset")
finished = np.zeros(episodes, bool)
for t in range(1, config.scenario.horizon + 1):
    out = act_on_arrays(policy, res.observation, res.neighbours, res.global_state, res.active,
                        deterministic=not stochastic)
    st = env.state
    x, y, heading, route, speed = st.x.copy(), st.y.copy(), st.heading.copy(), st.route.copy(), st.speed.copy()
    offset = res.observation[..., lateral].copy()
    res = env.step(np.clip(out["action"], -1, 1))
    last_contact = np.where(res.events["crash"] > 0, t, last_contact)
    counted = ~finished[:, None]
    for e, i in zip(*np.nonzero(res.events["out_of_road"] & counted)):
        where = zone(x[e, i], y[e, i], heading[e, i], box)
        exits[where, TURNS[int(env.geo.routes.turn[route[e, i]])]] += 1
        distance[where].append(float(np.hypot(x[e, i], y[e, i])))
        if where == "approach":
            approach.append((t, float(speed[e, i]), float(offset[e, i])))
        after_contact += int(t - last_contact[e, i] <= 10)
    for e, i in zip(*np.nonzero(res.events["arrived"] & counted)):
        arrivals[TURNS[int(env.geo.routes.turn[route[e, i]])]] += 1
    finished |= np.isin(np.arange(episodes), list(res.episode_metrics))
    if finished.all():
        break
total = sum(exits.values())
print(f"{episodes} episodes of {checkpoint}: {total} exits, {sum(arrivals.values())} arrivals "
      f"({dict(arrivals)}); box half-width {box:.1f} m")
print("| where | left | straight | right | all | median distance from the centre |")
print("|---|---:|---:|---:|---:|---:|")
for place in ZONES:
    row = [exits[place, turn] for turn in TURNS.values()]
    median = f"{np.median(distance[place]):.1f} m" if distance[place] else "-"
    print(f"| {place} | {' | '.join(map(str, row))} | {sum(row)} | {median} |")
print(f"exits with a contact in the 10 steps before: {after_contact} of {total}")
if approach:
    steps, speeds, offsets = (np.array(c) for c in zip(*approach))
    print(f"approach exits: median step {np.median(steps):.0f}, median speed {np.median(speeds):.1f} m/s; "
          f"{int((speeds < 0).sum())} reversing, {int((offsets > 0).sum())} left of their lane's centre")
