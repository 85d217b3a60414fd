"""Where and how a checkpoint's vehicles touch: each contact's onset (a vehicle that was not touching starts to)
and its contact-steps, by where it happens (the approach, the intersection box, the exit arm) and by the angle
between the two vehicles' headings (same direction: rear-end or side by side; crossing; opposing), with the
speeds at onset and whether the one behind was reversing. The partner of a vehicle in contact is the nearest
other present vehicle. Deterministic actions (or --stochastic, the policy's own sampling, as in training),
evaluation seeds from 2000, each environment's first episode only.
Usage: python tools/contact_sites.py CHECKPOINT_DIR [EPISODES] [--stochastic]"""
import collections

import numpy as np
from episodes import ZONES, open_episodes, zone

from optima.rl.nets import act_on_arrays

KINDS = ("same direction", "crossing", "opposing")

checkpoint, episodes, stochastic, policy, config, env, res = open_episodes()
box = env.geo.box_half
touching = np.zeros(res.active.shape, bool)
onsets, steps = collections.Counter(), collections.Counter()
onset_speed, onset_step, reversing = collections.defaultdict(list), [], 0
finished = np.zeros(episodes, bool)
for t in range(1, config.scenario.horizon + 1):
    out = act_on_arrays(policy, res.observation, res.neighbours, res.global_state, res.active,
                        deterministic=not stochastic)
    res = env.step(np.clip(out["action"], -1, 1))
    st = env.state
    now = (res.events["crash"] > 0) & ~finished[:, None]
    for e, i in zip(*np.nonzero(now)):
        others = np.flatnonzero(st.present[e] & (np.arange(st.present.shape[1]) != i))
        if not others.size:
            continue
        j = others[np.argmin(np.hypot(st.x[e, others] - st.x[e, i], st.y[e, others] - st.y[e, i]))]
        angle = abs((st.heading[e, i] - st.heading[e, j] + np.pi) % (2 * np.pi) - np.pi)
        kind = KINDS[0] if angle < np.pi / 6 else KINDS[2] if angle > 5 * np.pi / 6 else KINDS[1]
        where = zone(st.x[e, i], st.y[e, i], st.heading[e, i], box)
        steps[where, kind] += 1
        if not touching[e, i]:
            onsets[where, kind] += 1
            onset_speed[kind].append(float(st.speed[e, i]))
            onset_step.append(t)
            reversing += int(st.speed[e, i] < 0)
    touching = now
    finished |= np.isin(np.arange(episodes), list(res.episode_metrics))
    if finished.all():
        break
print(f"{episodes} episodes of {checkpoint} ({'sampled' if stochastic else 'deterministic'} actions): "
      f"{sum(steps.values())} contact vehicle-steps, {sum(onsets.values())} onsets")
print("| where | " + " | ".join(f"{k}: onsets / steps" for k in KINDS) + " | all: onsets / steps |")
print("|---|" + "---:|" * (len(KINDS) + 1))
for place in ZONES:
    cells = [f"{onsets[place, k]} / {steps[place, k]}" for k in KINDS]
    print(f"| {place} | {' | '.join(cells)} | {sum(onsets[place, k] for k in KINDS)} / "
          f"{sum(steps[place, k] for k in KINDS)} |")
for kind in KINDS:
    if onset_speed[kind]:
        print(f"{kind}: median speed at onset {np.median(onset_speed[kind]):.1f} m/s "
              f"({len(onset_speed[kind])} onsets)")
if onset_step:
    edges = (0, 100, 200, 400, config.scenario.horizon + 1)
    counts = np.histogram(onset_step, bins=edges)[0]
    print(f"onsets: median step {np.median(onset_step):.0f}; {reversing} by a reversing vehicle; by step "
          + ", ".join(f"{a}-{b - 1}: {c}" for a, b, c in zip(edges, edges[1:], counts)))
